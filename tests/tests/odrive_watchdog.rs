//! The drives' own watchdog, checked before any axis is armed (drive-bridge/src/watchdog.rs):
//! on 0.6 with the endpoint ids in the config, start-up reads `enable_watchdog` and
//! `watchdog_timeout` of every axis over RxSdo (drive-sim answers for the ids the config names)
//! and refuses an axis without the watchdog the config states; elsewhere the start-up line says
//! the watchdog is unchecked. Each test reads the bridge's stderr and drive-sim's account of its
//! axes (armed by the host or not).

use std::io::{BufRead, BufReader};
use wmr_hil_tests::odrive::*;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// Ids the tests give the config (drive-sim answers whatever ids the config names; a real
/// drive's are its firmware release's, from its flat_endpoints.json).
const IDS: [(&str, &str); 2] = [("sdo_enable_watchdog_id", "201"), ("sdo_watchdog_timeout_id", "200")];

/// The bridge's start-up with `[drive]` keys `set` against drive-sim with `faults`: its exit code
/// (None: it got through to closed loop and was stopped there), its stderr, and whether drive-sim
/// saw any axis armed.
fn start(fw: &str, set: &[(&str, &str)], faults: &[&str]) -> (Option<i32>, String, bool) {
    let _serial = one_at_a_time();
    let dir = temp_dir("odw");
    let cfg = config_with(&dir, fw, set);
    let sim = Sim::start_with(&cfg, &dir.join("truth.csv"), faults, &[]);
    let mut br = bridge(&run_id("odw"), &cfg);
    let mut err = BufReader::new(br.stderr.take().unwrap());
    let (mut all, mut line) = (String::new(), String::new());
    let through = loop {
        line.clear();
        if err.read_line(&mut line).unwrap() == 0 {
            break false;
        }
        all += &line;
        if line.contains("axes in CLOSED_LOOP_CONTROL") {
            // SAFETY: plain kill(2) on our child: SIGTERM, its clean stop
            unsafe { libc::kill(br.id() as i32, libc::SIGTERM) };
            break true;
        }
    };
    let st = br.wait_bounded().unwrap();
    let code = if through { None } else { st.code() };
    let log = sim.log.clone() + &sim.stop();
    let armed = log.contains("CLOSED_LOOP");
    let _ = std::fs::remove_dir_all(&dir);
    (code, all, armed)
}

#[test]
fn a_watchdog_disabled_0_6_axis_is_refused_before_any_axis_is_armed() {
    let (code, err, armed) = start("0.6", &IDS, &["axis=1 no-watchdog"]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("axis 1") && err.contains("watchdog is disabled"), "{err}");
    assert!(!err.contains("axis 0 ("), "only the axis without one is named: {err}");
    assert!(!armed, "an axis was armed: {err}");
}

#[test]
fn a_0_6_watchdog_other_than_the_configs_is_refused_naming_both() {
    // drive-sim's drives time out at 50 ms; the config states 100
    let set = [IDS[0], IDS[1], ("watchdog_timeout_ms", "100")];
    let (code, err, armed) = start("0.6", &set, &[]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("50.0 ms") && err.contains("watchdog_timeout_ms = 100"), "{err}");
    assert!(!armed, "{err}");
}

#[test]
fn a_0_6_watchdog_as_stated_is_read_on_every_axis_and_the_start_up_goes_through() {
    let (code, err, armed) = start("0.6", &IDS, &[]);
    assert_eq!(code, None, "{err}");
    assert!(
        err.contains("watchdog is checked on every axis over RxSdo (endpoints 201 and 200): enabled, 50 ms"),
        "{err}"
    );
    assert!(armed);
}

#[test]
fn allow_no_watchdog_arms_a_drive_without_one_and_says_so() {
    let set = [IDS[0], IDS[1], ("allow_no_watchdog", "true")];
    let (code, err, armed) = start("0.6", &set, &["axis=2 no-watchdog"]);
    assert_eq!(code, None, "{err}");
    assert!(err.contains("WARNING: allow_no_watchdog = true") && err.contains("axis 2"), "{err}");
    assert!(armed);
}

#[test]
fn without_endpoint_ids_or_on_0_5_6_the_watchdog_is_said_to_be_unchecked() {
    let (code, err, _) = start("0.6", &[], &[]);
    assert_eq!(code, None, "{err}");
    assert!(err.contains("watchdog is unchecked (no sdo_enable_watchdog_id"), "{err}");
    let (code, err, _) = start("0.5.6", &[], &[]);
    assert_eq!(code, None, "{err}");
    assert!(err.contains("watchdog is unchecked (firmware 0.5.6"), "{err}");
}

/// `--probe-round-trip` keeps every axis's watchdog fed while a pulse waits for its answer (the
/// others were fed once a pulse and the probed one not at all, up to 55 ms apart, past the
/// drives' 50 ms): with axis 0's encoder frozen every pulse waits its full 50 ms, and no
/// watchdog of drive-sim's expires.
#[test]
fn the_round_trip_probe_keeps_every_axis_fed() {
    let _serial = one_at_a_time();
    let dir = temp_dir("odp");
    let cfg = bridge_config(&dir, "0.6");
    let sim = Sim::start(&cfg, &dir.join("truth.csv"), &["at=0s axis=0 freeze"]);
    let out = std::process::Command::new(bin_dir().join("drive-bridge"))
        .args(["--run-id", &run_id("odp"), "--scenario", &scenario("u-shape.toml"), "--config"])
        .arg(&cfg)
        .args(["--probe-round-trip", "20"])
        .output_bounded()
        .unwrap();
    let log = sim.log.clone() + &sim.stop();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    // the frozen encoder answers no pulse after the first (which may come before the freeze)
    let lost: u32 = text
        .split(" lost")
        .next()
        .and_then(|h| h.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `N lost`: {text}"));
    assert!(lost >= 19, "{text}");
    assert!(!log.contains("watchdog expired"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}
