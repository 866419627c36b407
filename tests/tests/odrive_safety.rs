//! The bridge leaves no motor energised: what each exit of drive-bridge leaves the drives in,
//! against drive-sim with the drives' usual 50 ms watchdog (which any gap in the frames trips,
//! as a real ODrive's does). Each test reads drive-sim's own account of its axes (armed by the
//! host, IDLE asked by the host, Estop, watchdog expired): no sleeps, no timing thresholds.

use std::io::{BufRead, BufReader};

use std::process::Child;
use wmr_hil_tests::odrive::*;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// Reads the bridge's stderr until a line contains `pat`; returns all it read.
fn bridge_until(br: &mut Child, pat: &str) -> (BufReader<std::process::ChildStderr>, String) {
    let mut err = BufReader::new(br.stderr.take().unwrap());
    let mut seen = String::new();
    let mut line = String::new();
    loop {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "drive-bridge ended before `{pat}`: {seen}");
        seen += &line;
        if line.contains(pat) {
            return (err, seen);
        }
    }
}

fn rest_of(mut err: BufReader<std::process::ChildStderr>) -> String {
    let mut s = String::new();
    let _ = std::io::Read::read_to_string(&mut err, &mut s);
    s
}

fn sigint(c: &Child) {
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
}

/// SIGINT while start-up waits for an axis that never arms (axis 1 refuses closed loop): the
/// bridge ends at once, every axis it armed is set IDLE by the host, none by its watchdog.
#[test]
fn ctrl_c_during_start_up_sets_every_armed_axis_idle() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let dir = temp_dir("odi");
        let cfg = config_with(&dir, fw, &[("startup_timeout_ms", "60000")]);
        let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &["axis=1 refuse"]);
        let id = run_id("odi");
        let br = bridge(&id, &cfg);
        sim.wait_for("armed by the host", 3);
        sigint(&br);
        let idle = sim.wait_for("IDLE (asked by the host)", 3);
        let out = br.wait_with_output_bounded().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{fw}: {err}");
        assert!(err.contains("interrupted during start-up: every axis set IDLE"), "{fw}: {err}");
        let log = sim.log.clone() + &sim.stop();
        for n in [0, 2, 3] {
            assert!(idle.iter().any(|l| l.contains(&format!("node {n} IDLE"))), "{fw}: {idle:?}");
        }
        assert!(!log.contains("watchdog expired"), "{fw}: {log}");
        // a peer alone leaves the run's global management file, which a supervisor removes
        let _ = contract_clean(&id);
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// Armed and READY, and no supervisor ever comes: the watchdogs are fed throughout (50 ms),
/// and after `ready_timeout_ms` every axis is set IDLE by the host and the bridge exits 4.
#[test]
fn a_start_that_never_comes_ends_in_idle_and_not_in_a_watchdog_trip() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let dir = temp_dir("odn");
        let cfg = config_with(&dir, fw, &[("ready_timeout_ms", "1500")]);
        let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
        let id = run_id("odn");
        let br = bridge(&id, &cfg);
        sim.wait_for("armed by the host", 4);
        let idle = sim.wait_for("IDLE (asked by the host)", 4);
        let out = br.wait_with_output_bounded().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(4), "{fw}: {err}");
        assert!(err.contains("no START within ready_timeout_ms = 1500: every axis set IDLE"), "{fw}: {err}");
        assert_eq!(idle.len(), 4);
        let log = sim.log.clone() + &sim.stop();
        assert!(!log.contains("watchdog expired"), "{fw}: the drives' watchdog fired while READY: {log}");
        // a peer alone leaves the run's global management file, which a supervisor removes
        let _ = contract_clean(&id);
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// A second plant on a run id that has one (an error of the IPC set-up): refused before a
/// single axis is armed, since the bridge opens its services before start-up. The first
/// bridge, stopped by SIGINT while READY, sets its axes IDLE.
#[test]
fn a_second_plant_on_the_run_id_is_refused_before_any_axis_is_armed() {
    let _serial = one_at_a_time();
    let id = run_id("od2");
    let (dir_a, dir_b) = (temp_dir("od2a"), temp_dir("od2b"));
    let (cfg_a, cfg_b) = (bridge_config(&dir_a, "0.6"), bridge_config(&dir_b, "0.6"));
    let mut sim_a = Sim::start(&cfg_a, &dir_a.join("truth.csv"), &[]);
    let sim_b = Sim::start(&cfg_b, &dir_b.join("truth.csv"), &[]);
    let mut br_a = bridge(&id, &cfg_a);
    let (err_a, _) = bridge_until(&mut br_a, "axes in CLOSED_LOOP_CONTROL");
    let out = bridge(&id, &cfg_b).wait_with_output_bounded().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(5), "a second plant: {err}");
    assert!(!err.contains("CLOSED_LOOP_CONTROL"), "{err}");
    sigint(&br_a);
    let idle = sim_a.wait_for("IDLE (asked by the host)", 4);
    assert_eq!(idle.len(), 4);
    assert!(br_a.wait_bounded().unwrap().success(), "{}", rest_of(err_a));
    let log_a = sim_a.log.clone() + &sim_a.stop();
    let log_b = sim_b.log.clone() + &sim_b.stop();
    assert!(!log_b.contains("armed by the host"), "the second bridge armed an axis: {log_b}");
    assert!(!log_a.contains("watchdog expired"), "{log_a}");
    let _ = contract_clean(&id);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// An adapter that refuses every frame (BEL) from t = 1.5 s: a drive fault naming its bus,
/// the run safe-stopped (exit 7 from the supervisor and from the bridge).
#[test]
fn an_adapter_that_refuses_every_frame_is_a_fault_of_its_bus() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let id = run_id("odb");
        let dir = temp_dir("odb");
        let cfg = bridge_config(&dir, fw);
        let sim = Sim::start(&cfg, &dir.join("truth.csv"), &["at=1.5s axis=2 bel"]);
        let br = bridge(&id, &cfg);
        let (code, rep) = run_attached(&id, &dir, &["--duration", "4"]);
        let out = br.wait_with_output_bounded().unwrap();
        sim.stop();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code, 7, "{fw}: {rep:#}");
        let what = rep["drive_fault"]["what"].as_str().unwrap();
        assert_eq!(what, "bus 1: its CAN adapter refuses frames (BEL), sustained", "{fw}: the bus's, no axis's");
        assert!(err.contains("bus `right`: the CAN adapter refuses frames (BEL), sustained"), "{fw}: {err}");
        assert_eq!(out.status.code(), Some(7), "{fw}: {err}");
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// What a Ctrl-C of the supervisor mid-run (the robot moving, drive-sim's mark at 1 s) left.
struct CtrlC {
    /// The supervisor's exit code, its report (stdout) and its stderr.
    code: Option<i32>,
    report: String,
    sup_err: String,
    /// The bridge's exit code and stderr.
    bridge_code: Option<i32>,
    bridge_err: String,
    run_id: String,
}

/// A run through drive-sim (with `faults`) and the bridge on `fw`, Ctrl-C'd once the robot
/// moves; every axis's IDLE checked at rest on drive-sim's truth (`idle_at_rest`).
fn ctrl_c_mid_run(fw: &str, tag: &str, faults: &[&str]) -> CtrlC {
    let id = run_id(tag);
    let dir = temp_dir(tag);
    let cfg = bridge_config(&dir, fw);
    let mut sim = Sim::start_with(&cfg, &dir.join("truth.csv"), faults, &["--mark-at", "1"]);
    let br = bridge(&id, &cfg);
    let (mut sup, err) = started_attached_run_with(&id, &dir, &["--rt", "--escalate-after", "1000000"]);
    let moving = sim.wait_for("drive-sim: mark", 1);
    moving_at_mark(&moving[0]);
    sigint(&sup);
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    let sup_err = rest_of(err);
    let mut report = String::new();
    std::io::Read::read_to_string(sup.stdout.as_mut().unwrap(), &mut report).unwrap();
    let code = sup.wait_bounded().unwrap().code();
    let out = br.wait_with_output_bounded().unwrap();
    let log = sim.log.clone() + &sim.stop();
    let t_idle_s = idle_at_rest(fw, &log, &idle);
    eprintln!("{fw}: Ctrl-C after `{}`, every axis IDLE at t = {t_idle_s:.3} s; {idle:?}", moving[0]);
    CtrlC {
        code,
        report,
        sup_err,
        bridge_code: out.status.code(),
        bridge_err: String::from_utf8_lossy(&out.stderr).to_string(),
        run_id: id,
    }
}

/// Every stop brakes (IEC 60204-1 stop category 1): Ctrl-C of the supervisor while the robot
/// moves at 0.3 m/s. The bridge brakes to rest, FINAL|STOPPED follows, and only then are the
/// axes set IDLE: the truth drive-sim prints beside each IDLE is at rest.
#[test]
fn ctrl_c_mid_run_brakes_to_rest_before_idle() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let r = ctrl_c_mid_run(fw, "odc", &[]);
        assert_eq!(r.code, Some(130), "{}", r.sup_err);
        let rep: serde_json::Value = serde_json::from_str(&r.report).expect("report");
        assert_eq!(rep["run_end"]["ending"], "final", "FINAL after the braking: {rep:#}");
        let br_err = &r.bridge_err;
        assert!(br_err.contains("braked") && br_err.contains("at rest at zero torque"), "{fw}: {br_err}");
        assert_eq!(r.bridge_code, Some(0), "{fw}: {br_err}");
        assert!(residue(&r.run_id).is_empty(), "{:?}", residue(&r.run_id));
    }
}

/// Every axis's encoder jitters by one count at standstill (drive-sim `jitter`, ≈ 0.006 m/s at
/// the ground, above `at_rest_mps`): Ctrl-C mid-run still ends at rest, found over the debounce
/// window, well inside the braking's bound, never at the bound with the robot "still moving".
#[test]
fn a_stop_with_standstill_jitter_ends_at_rest_within_its_bound() {
    let _serial = one_at_a_time();
    let jitter = ["axis=0 jitter", "axis=1 jitter", "axis=2 jitter", "axis=3 jitter"];
    let r = ctrl_c_mid_run("0.6", "odj", &jitter);
    assert_eq!(r.code, Some(130), "{}", r.sup_err);
    let br_err = &r.bridge_err;
    let line = br_err.lines().find(|l| l.contains(": stop at tick")).unwrap_or_else(|| panic!("{br_err}"));
    assert!(line.ends_with("at rest at zero torque"), "{line}");
    let braked_s: f64 = line.split("braked ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();
    let bound_s = contract::timing::STOP_BRAKE_MAX_NS as f64 * 1e-9;
    assert!(braked_s < bound_s, "braked {braked_s} s: the bound ({bound_s} s) ended it, not rest: {line}");
    assert_eq!(r.bridge_code, Some(0), "{br_err}");
    assert!(residue(&r.run_id).is_empty(), "{:?}", residue(&r.run_id));
}

/// `--duration 2`, shorter than the scenario: the run ends at tick N with the robot moving at
/// about 0.5 m/s. FINAL at N (the record is the scenario's), then the bridge brakes to rest
/// and only then sets the axes IDLE.
#[test]
fn a_run_shorter_than_its_scenario_brakes_to_rest_before_idle() {
    let _serial = one_at_a_time();
    let fw = "0.5.6";
    let id = run_id("odd");
    let dir = temp_dir("odd");
    let cfg = bridge_config(&dir, fw);
    let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
    let br = bridge(&id, &cfg);
    let (code, rep) = run_attached(&id, &dir, &["--duration", "2"]);
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    let out = br.wait_with_output_bounded().unwrap();
    let br_err = String::from_utf8_lossy(&out.stderr);
    let log = sim.log.clone() + &sim.stop();
    let t_idle = idle_at_rest(fw, &log, &idle);
    eprintln!("{fw}: --duration 2 ended at t = 2 s, every axis IDLE at t = {t_idle:.3} s; {idle:?}");
    assert_eq!(code, 0, "{rep:#}");
    assert_eq!(rep["run_end"]["ending"], "final");
    let last_u = rep["final_state"][3].as_f64().unwrap_or(f64::NAN);
    assert!(last_u.abs() > 0.1, "the test needs a robot moving at N: u = {last_u}");
    assert!(br_err.contains("the run ended moving: braked") && br_err.contains("at rest at zero torque"), "{br_err}");
    assert_eq!(out.status.code(), Some(0), "{br_err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// The settings agreed: a bridge started with another scenario than the supervisor's (a
/// heavier robot, a shorter deadline) is refused before START, exit 2, each setting named with
/// both values; the bridge, never started, sets its axes IDLE on SIGINT.
#[test]
fn a_bridge_with_another_scenario_is_refused_before_start() {
    let _serial = one_at_a_time();
    let id = run_id("ods");
    let dir = temp_dir("ods");
    let cfg = bridge_config(&dir, "0.6");
    let text = std::fs::read_to_string(scenario("u-shape.toml")).unwrap();
    let other = text.replacen("[rig]\n", "[rig]\ndeadline_us = 400\n", 1).replacen("m_kg = 15.0", "m_kg = 18.0", 1);
    assert!(other.contains("deadline_us = 400") && other.contains("m_kg = 18.0"), "u-shape.toml changed shape");
    let scn = dir.join("heavier.toml");
    std::fs::write(&scn, other).unwrap();
    let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
    let br = bridge_with(&id, &cfg, &scn);
    let out = {
        supervisor()
            .args([
                "run",
                "--run-id",
                &id,
                "--attach",
                "--no-plots",
                "--json",
                "--scenario",
                &scenario("u-shape.toml"),
                "--out",
            ])
            .arg(dir.join("run"))
            .output_bounded()
            .unwrap()
    };
    let (code, rep) = (out.status.code(), String::from_utf8_lossy(&out.stderr).to_string());
    sigint(&br);
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    assert_eq!(idle.len(), 4);
    let _ = br.wait_with_output_bounded();
    sim.stop();
    assert_eq!(code, Some(2), "{rep}");
    assert!(rep.contains("deadline D: the plant runs 400 µs, the supervisor 500 µs"), "{rep}");
    assert!(rep.contains("scenario model"), "{rep}");
    let _ = contract_clean(&id);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// The adapter drops the frames still queued when it reads `C` (CANable's slcan firmware closes
/// the channel as it parses it), and axis 1 ignores its first two IDLE requests (the one at rest
/// after the braking and the shutdown's): the bridge closes only after every axis said IDLE in a
/// heartbeat, asks axis 1 again, and says so; drive-sim's own
/// account has every axis IDLE by the host's request, none by its watchdog. Both firmwares.
#[test]
fn a_stop_is_confirmed_on_the_bus_before_the_adapter_closes() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let id = run_id("odq");
        let dir = temp_dir("odq");
        let cfg = bridge_config(&dir, fw);
        let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &["close-drops", "axis=1 ignore-idle=2"]);
        let br = bridge(&id, &cfg);
        let (code, rep) = run_attached(&id, &dir, &["--duration", "1"]);
        let out = br.wait_with_output_bounded().unwrap();
        let br_err = String::from_utf8_lossy(&out.stderr);
        sim.wait_for("IDLE (asked by the host)", 4);
        let log = sim.log.clone() + &sim.stop();
        assert_eq!(code, 0, "{fw}: {rep:#}");
        assert!(
            br_err.contains("every axis confirmed IDLE on the bus") && br_err.contains("IDLE asked again"),
            "{fw}: {br_err}"
        );
        assert_eq!(out.status.code(), Some(0), "{fw}: {br_err}");
        assert!(log.contains("ignored an IDLE request"), "{fw}: {log}");
        assert!(!log.contains("watchdog expired"), "{fw}: an axis was left to its watchdog: {log}");
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// SIGTERM of the bridge while a safe-stop (a stalled controller, escalated) is braking the robot
/// from speed: the braking goes on to rest before IDLE (it used to end at once, and the robot
/// rolled), and the bridge's stop is confirmed on the bus.
#[test]
fn sigterm_of_the_bridge_mid_safe_stop_brakes_to_rest() {
    let _serial = one_at_a_time();
    let fw = "0.6";
    let id = run_id("ods");
    let dir = temp_dir("ods");
    let cfg = bridge_config(&dir, fw);
    let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
    let br = bridge(&id, &cfg);
    let extra = ["--rt", "--escalate-after", "50", "--inject", "at=1.5s kind=stall for=3s"];
    let (mut sup, mut err) = started_attached_run_with(&id, &dir, &extra);
    let mut seen = String::new();
    read_until(&mut err, "SAFE_STOP commanded", &mut seen);
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(br.id() as i32, libc::SIGTERM) };
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    let out = br.wait_with_output_bounded().unwrap();
    let br_err = String::from_utf8_lossy(&out.stderr);
    let _ = sup.wait();
    let log = sim.log.clone() + &sim.stop();
    let t_idle = idle_at_rest(fw, &log, &idle);
    eprintln!("SIGTERM mid safe-stop: every axis IDLE at t = {t_idle:.3} s at rest; {idle:?}");
    assert!(br_err.contains("every axis confirmed IDLE on the bus"), "{br_err}");
    let _ = contract_clean(&id);
}

/// A run whose `max_torque_nm` (1 N·m) is below the braking torque the robot's mass asks
/// (1.2 N·m): Ctrl-C is a clean braked stop, not a false "applied torque out of range" fault.
#[test]
fn a_stop_within_a_low_max_torque_is_no_drive_fault() {
    let _serial = one_at_a_time();
    let fw = "0.5.6";
    let id = run_id("odm");
    let dir = temp_dir("odm");
    let cfg = bridge_config(&dir, fw);
    let text = std::fs::read_to_string(scenario("u-shape.toml")).unwrap();
    let scn = dir.join("u-shape-1nm.toml");
    assert!(text.contains("max_torque_nm = 1000.0") && text.contains("pose = [1.1, 1.1, 0.0]"), "u-shape.toml");
    // started on the reference, the controller's torques stay far below 1 N·m (SIL: 0.21 peak);
    // the braking from 0.5 m/s asks 15 kg × 2 m/s² × 0.08 m / 2 axes = 1.2 N·m a side
    let text = text.replacen("max_torque_nm = 1000.0", "max_torque_nm = 1.0", 1);
    std::fs::write(&scn, text.replacen("pose = [1.1, 1.1, 0.0]", "pose = [1.0, 1.0, 0.0]", 1)).unwrap();
    let mut sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &[], &["--mark-at", "1"]);
    let br = bridge_with(&id, &cfg, &scn);
    let mut sup = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--attach", "--duration", "10", "--rt"])
        .args(["--escalate-after", "1000000", "--scenario"])
        .arg(&scn)
        .arg("--out")
        .arg(dir.join("run"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    sim.wait_for("drive-sim: mark", 1);
    sigint(&sup);
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    let mut stdout = String::new();
    std::io::Read::read_to_string(sup.stdout.as_mut().unwrap(), &mut stdout).unwrap();
    let code = sup.wait_bounded().unwrap().code();
    let out = br.wait_with_output_bounded().unwrap();
    let br_err = String::from_utf8_lossy(&out.stderr);
    let log = sim.log.clone() + &sim.stop();
    idle_at_rest(fw, &log, &idle);
    let rep: serde_json::Value = serde_json::from_str(&stdout).expect("report");
    assert_eq!(code, Some(130), "{rep:#}");
    assert!(rep["drive_fault"].is_null(), "{rep:#}");
    assert_eq!(out.status.code(), Some(0), "{br_err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// The adapter refuses (BEL) the IDLE request of one axis, the frame kind itself: the bridge
/// asks again (1.25 heartbeat periods on) and the stop is confirmed on the bus all the same.
#[test]
fn a_refused_idle_frame_is_asked_again_and_the_stop_confirmed() {
    let _serial = one_at_a_time();
    let fw = "0.6";
    let id = run_id("odb");
    let dir = temp_dir("odb");
    let cfg = bridge_config(&dir, fw);
    let faults = ["at=0.5s axis=1 bel-cmd=0x07 times=1"];
    let mut sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &faults, &["--mark-at", "1"]);
    let br = bridge(&id, &cfg);
    let (mut sup, err) = started_attached_run_with(&id, &dir, &["--rt", "--escalate-after", "1000000"]);
    sim.wait_for("drive-sim: mark", 1);
    sigint(&sup);
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    let refused = sim.log.lines().find(|l| l.contains("cmd 0x07 (BEL)")).map(str::to_string);
    assert!(refused.is_some(), "the IDLE request was not refused: {}", sim.log);
    let _ = rest_of(err);
    let _ = sup.wait_bounded();
    let out = br.wait_with_output_bounded().unwrap();
    let br_err = String::from_utf8_lossy(&out.stderr);
    let _ = sim.stop();
    eprintln!("{refused:?} then {idle:?}");
    assert_eq!(out.status.code(), Some(0), "{br_err}");
    assert!(br_err.contains("every axis confirmed IDLE on the bus"), "{br_err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
