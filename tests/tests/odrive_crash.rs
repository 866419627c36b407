//! The bridge's crash path on a real bus: a panic, an abort (as a release build's panic or an
//! allocation failure ends) and a SIGSEGV of the running bridge each put an Estop of every axis
//! on the bus, twice, before any other frame, and no frame after it. drive-sim logs every frame
//! the host sends (`--host-log`); the test reads that log once the drives have said Estop.

use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Stdio};
use wmr_hil_tests::odrive::*;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// How the bridge is made to die.
#[derive(Clone, Copy, Debug)]
enum Death {
    /// `--test-crash panic@1500`: a panic in the tick, 1.5 s into the run.
    Panic,
    /// `--test-crash abort@1500`: abort(), SIGABRT.
    Abort,
    /// SIGSEGV from outside once the robot moves (drive-sim's mark at 1 s).
    Segv,
}

/// The node ids of the config's axes.
fn nodes(cfg: &Path) -> Vec<u64> {
    let v: toml::Value = toml::from_str(&std::fs::read_to_string(cfg).unwrap()).unwrap();
    v["axis"].as_array().unwrap().iter().map(|a| a["node_id"].as_integer().unwrap() as u64).collect()
}

fn crash(fw: &str, death: Death) {
    let _serial = one_at_a_time();
    let id = run_id("odx");
    let dir = temp_dir("odx");
    let cfg = bridge_config(&dir, fw);
    let log = dir.join("host-frames.log");
    let log_arg = log.display().to_string();
    let mut sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &[], &["--host-log", &log_arg, "--mark-at", "1"]);
    let mut cmd = Command::new(bin_dir().join("drive-bridge"));
    cmd.args(["--rt", "--run-id", &id, "--scenario", &scenario("u-shape.toml"), "--config"]).arg(&cfg);
    match death {
        Death::Panic => cmd.args(["--test-crash", "panic@1500"]),
        Death::Abort => cmd.args(["--test-crash", "abort@1500"]),
        Death::Segv => &mut cmd,
    };
    let br = cmd.stderr(Stdio::piped()).spawn().expect("drive-bridge");
    let (mut sup, _err) = started_attached_run_with(&id, &dir, &[]);
    if let Death::Segv = death {
        sim.wait_for("drive-sim: mark", 1);
        // SAFETY: plain kill(2) on our child.
        unsafe { libc::kill(br.id() as i32, libc::SIGSEGV) };
    }
    let n = nodes(&cfg);
    sim.wait_for("Estop → IDLE", n.len());
    let out = br.wait_with_output_bounded().unwrap();
    let br_err = String::from_utf8_lossy(&out.stderr).to_string();
    let _ = sup.wait_bounded();
    let _ = sim.stop();
    match death {
        Death::Panic => {
            assert!(!out.status.success(), "{fw}: {br_err}");
            assert!(br_err.contains("panic: Estop written to the ports twice"), "{fw}: {br_err}");
        }
        Death::Abort => assert_eq!(out.status.signal(), Some(libc::SIGABRT), "{fw}: {br_err}"),
        Death::Segv => assert_eq!(out.status.signal(), Some(libc::SIGSEGV), "{fw}: {br_err}"),
    }
    if !matches!(death, Death::Panic) {
        assert!(br_err.contains("fatal signal: Estop written to the ports twice"), "{fw}: {br_err}");
    }
    let frames = std::fs::read_to_string(&log).unwrap();
    // per bus (the log interleaves the buses as drive-sim reads them, one after the other):
    // before the crash the run sent torques (the robot moved); from the bus's first Estop on,
    // Estops only, each of its axes' at least twice
    let mut estops = 0;
    for bus in 0..2 {
        let tag = format!("bus {bus} ");
        let lines: Vec<&str> = frames.lines().filter(|l| l.starts_with(&tag)).collect();
        let first = lines
            .iter()
            .position(|l| l.contains("Estop"))
            .unwrap_or_else(|| panic!("{fw} {death:?}: no Estop on bus {bus}: {frames}"));
        assert!(lines[..first].iter().any(|l| l.contains("Set_Input_Torque")), "{fw} {death:?}: {frames}");
        let after = &lines[first..];
        let other: Vec<&&str> = after.iter().filter(|l| !l.contains("Estop")).collect();
        assert!(other.is_empty(), "{fw} {death:?}: frames after bus {bus}'s Estop: {other:?}");
        estops += after.len();
    }
    for node in &n {
        let k = frames.lines().filter(|l| l.contains(&format!("Estop node {node}"))).count();
        assert!(k >= 2, "{fw} {death:?}: node {node} Estopped {k} times: {frames}");
    }
    eprintln!("{fw} {death:?}: {estops} Estops at the end of the two buses and nothing after them");
    let _ = contract_clean(&id);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_panic_in_the_running_bridge_estops_every_axis_and_sends_nothing_after() {
    crash("0.6", Death::Panic);
    crash("0.5.6", Death::Panic);
}

#[test]
fn an_abort_of_the_running_bridge_estops_every_axis_and_sends_nothing_after() {
    crash("0.5.6", Death::Abort);
}

#[test]
fn a_sigsegv_of_the_running_bridge_estops_every_axis_and_sends_nothing_after() {
    crash("0.6", Death::Segv);
}
