//! The bodies of the fuzz targets: each takes arbitrary bytes to one parser of outside input and
//! must neither panic nor hang, whatever the bytes. Included by the cargo-fuzz crate
//! (`fuzz/fuzz_targets/*.rs`, nightly) and by the stable test suite
//! (`tests/tests/fuzz_regressions.rs`), which replays every kept input of `fuzz/regressions/`
//! and `fuzz/seeds/` through the same functions.

use std::io::Write;

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// The scenario loader (TOML, then every range check).
pub fn scenario_toml(data: &[u8]) {
    if let Some(s) = text(data) {
        if let Ok(scn) = common::scenario::Scenario::from_toml(s, "fuzz.toml") {
            let _ = scn.deadline_ns();
            let _ = scn.physical_injections();
        }
    }
}

/// The drive bridge's config loader, and the bus load it implies.
pub fn bridge_toml(data: &[u8]) {
    if let Some(s) = text(data) {
        if let Ok(c) = toml::from_str::<drive_bridge::config::BridgeConfig>(s) {
            if c.validate("fuzz.toml").is_ok() {
                let _ = c.bus_loads(1e-3);
                let _ = c.telemetry_rates_ms();
            }
        }
    }
}

/// Inject specs: the scenario's and the command line's (`common`), and a live request's
/// (`supervisor inject`).
pub fn inject_spec(data: &[u8]) {
    if let Some(s) = text(data) {
        let _ = common::inject::Inject::parse(s);
        let _ = supervisor::run::live::parse(s);
    }
}

/// SLCAN lines as an adapter sends them, split and parsed, every frame then decoded as both
/// firmwares would.
pub fn slcan(data: &[u8]) {
    use drive_bridge::cansimple::{decode, Firmware};
    use drive_bridge::slcan::{Line, Splitter};
    let mut sp = Splitter::default();
    sp.feed(data, |l| {
        if let Line::Frame(f) = l {
            let _ = decode(Firmware::V0_5_6, &f);
            let _ = decode(Firmware::V0_6, &f);
            let mut out = [0u8; 22];
            let n = drive_bridge::slcan::encode(&f, &mut out);
            assert!(n <= out.len());
        }
    });
    let _ = drive_bridge::slcan::parse_line(data);
}

/// CAN Simple frames: id, length, remote flag and data from the bytes.
pub fn cansimple(data: &[u8]) {
    use drive_bridge::cansimple::{decode, Firmware, Frame};
    for c in data.chunks(11) {
        if c.len() < 3 {
            continue;
        }
        let mut f = Frame::new(u16::from_le_bytes([c[0], c[1]]), &c[3..]);
        f.len = c[2] & 0x0F; // a length a broken adapter could claim (up to 15)
        f.len = f.len.min(8);
        f.rtr = c[2] & 0x80 != 0;
        let _ = decode(Firmware::V0_5_6, &f);
        let _ = decode(Firmware::V0_6, &f);
    }
}

/// What crosses the link between two hosts: envelopes decoded and put through the order check,
/// one sample per 0xFF-separated piece, arrival times from the sample's own bytes.
pub fn gateway_envelope(data: &[u8]) {
    use gateway::{order::Order, wire};
    let mut order = Order::default();
    let mut t = 0u64;
    for piece in data.split(|b| *b == 0xFF) {
        t = t.saturating_add(u64::from(piece.first().copied().unwrap_or(1)) * 100_000);
        if let Ok((env, _msg)) = wire::decode(piece) {
            let _ = order.admit(env.gw_seq, t);
        }
    }
}

fn payload<T: Copy + Default>(data: &[u8]) -> T {
    let mut v = T::default();
    let n = std::mem::size_of::<T>().min(data.len());
    // SAFETY: T is one of the contract's #[repr(C)] payloads of plain integers and floats, for
    // which every bit pattern is a value; at most size_of::<T>() bytes are written into it.
    unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), (&mut v as *mut T).cast::<u8>(), n) };
    v
}

/// The contract's checks, on messages made of the bytes: a stream of states, torques, statuses
/// and drive samples through the checkers the supervisor runs.
pub fn contract_checks(data: &[u8]) {
    use contract::check::DriveSampleChecker;
    use contract::check::{RunShape, StateChecker, StatusChecker, TorqueChecker};
    use contract::telemetry::DriveSample;
    use contract::{State, Status, Torque};
    let shape = RunShape { ticks: 1000, h_ns: 1_000_000, t0_ns: Some(1_000_000_000), max_torque_nm: 10.0 };
    let mut states = StateChecker::new(shape);
    let mut torques = TorqueChecker::new(shape.ticks);
    let mut status = StatusChecker::new(contract::role::PLANT, contract::CONTRACT_VERSION);
    let now = 2_000_000_000u64;
    for c in data.chunks(224) {
        match c.first().map(|b| b % 4) {
            Some(0) => drop(states.check(&payload::<State>(&c[1..]), now)),
            Some(1) => drop(torques.check(&payload::<Torque>(&c[1..]), Some(500), now)),
            Some(2) => drop(status.check(&payload::<Status>(&c[1..]), now)),
            Some(_) => drop(DriveSampleChecker.check(&payload::<DriveSample>(&c[1..]), now)),
            None => {}
        }
    }
}

/// A run folder read back: `run.mcap` and `report.json` from the bytes (the first byte says how
/// many of the rest are the report), the U-shape scenario beside them; then what `report`,
/// `export` and `replay` read of it.
pub fn run_folder(data: &[u8]) {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "wmr-fuzz-folder-{}-{}",
        std::process::id(),
        N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::create_dir_all(&dir);
    let split = (usize::from(data.first().copied().unwrap_or(0)) * 4).min(data.len().saturating_sub(1));
    let (report, mcap) = data.get(1..).unwrap_or(&[]).split_at(split.min(data.len().saturating_sub(1)));
    let write = |name: &str, b: &[u8]| {
        if let Ok(mut f) = std::fs::File::create(dir.join(name)) {
            let _ = f.write_all(b);
        }
    };
    let scenario = include_str!("../scenarios/u-shape.toml");
    write("scenario.resolved.toml", scenario.as_bytes());
    write("run.mcap", mcap);
    if !report.is_empty() {
        write("report.json", report);
    }
    let _ = supervisor::runfile::recover::rebuild_report(&dir);
    let _ = supervisor::runfile::folder::shape_of(&dir);
    // the run's N, as the readers take it from the folder's scenario
    let ticks = common::scenario::Scenario::from_toml(scenario, "u-shape.toml").map_or(0, |s| s.ticks());
    let _ = supervisor::runfile::mcap::each_tick_of_cut(&dir.join("run.mcap"), true, ticks, |_| {});
    let _ = std::fs::remove_dir_all(&dir);
}

/// A target's body.
pub type Target = fn(&[u8]);

/// Every target by name (the regression replay walks `fuzz/regressions/<name>/`).
pub const TARGETS: [(&str, Target); 8] = [
    ("scenario_toml", scenario_toml),
    ("bridge_toml", bridge_toml),
    ("inject_spec", inject_spec),
    ("slcan", slcan),
    ("cansimple", cansimple),
    ("gateway_envelope", gateway_envelope),
    ("contract_checks", contract_checks),
    ("run_folder", run_folder),
];
