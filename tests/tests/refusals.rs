//! A peer started by hand that refuses its configuration (exit 2) makes the supervisor that
//! waits for it end with exit 2 in the peer's own words (`contract::refusal`), in `run --attach`
//! and in `conform` of either role; before, the supervisor timed out waiting (exit 4, "lost").
//! Each test starts the refusing peer first (it exits at once), then the supervisor.

use std::path::Path;
use std::process::Command;
use wmr_hil_tests::odrive::config_with;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// A scenario whose `[sim] step_s` is out of range: every peer refuses it (exit 2).
fn bad_scenario(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scenario("u-shape.toml")).unwrap();
    let line = text.lines().find(|l| l.starts_with("step_s")).expect("u-shape.toml has step_s").to_string();
    let p = dir.join("bad.toml");
    std::fs::write(&p, text.replacen(&line, "step_s = -1.0", 1)).unwrap();
    p
}

fn refusal_said(err: &str, program: &str) {
    assert!(err.contains(&format!("{program} refused its configuration")), "{err}");
}

#[test]
fn run_attach_to_a_bridge_that_refused_its_config_exits_2_in_its_words() {
    let id = run_id("rfb");
    let dir = temp_dir("rfb");
    let cfg = config_with(&dir, "0.6", &[("gear_ratio", "-1.0")]);
    let br = Command::new(bin_dir().join("drive-bridge"))
        .args(["--run-id", &id, "--scenario", &scenario("u-shape.toml"), "--config"])
        .arg(&cfg)
        .output_bounded()
        .unwrap();
    assert_eq!(br.status.code(), Some(2), "{}", String::from_utf8_lossy(&br.stderr));
    let out = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--attach", "--scenario", &scenario("u-shape.toml")])
        .arg("--out")
        .arg(dir.join("run"))
        .output_bounded()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    refusal_said(&err, "drive-bridge");
    assert!(err.contains("gear_ratio"), "the bridge's own words: {err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn conform_of_peers_that_refused_their_config_exits_2_in_their_words() {
    let dir = temp_dir("rfc");
    let bad = bad_scenario(&dir);
    for (role, bin) in [("plant", "plant-proc"), ("controller", "controller-proc")] {
        let id = run_id("rfc");
        let peer =
            Command::new(bin_dir().join(bin)).args(["--run-id", &id, "--scenario"]).arg(&bad).output_bounded().unwrap();
        assert_eq!(peer.status.code(), Some(2), "{bin}: {}", String::from_utf8_lossy(&peer.stderr));
        let out = supervisor()
            .args(["conform", "--role", role, "--run-id", &id, "--scenario", &scenario("u-shape.toml"), "--json"])
            .output_bounded()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{role}: {err}");
        refusal_said(&err, bin);
        assert!(err.contains("step_s"), "{role}: the peer's own words: {err}");
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A peer that starts on the run id again removes its old refusal: a later supervisor waits for
/// the peer as it is now, not as it was.
#[test]
fn a_peer_that_starts_again_takes_its_old_refusal_back() {
    let id = run_id("rfa");
    let dir = temp_dir("rfa");
    let bad = bad_scenario(&dir);
    let first = Command::new(bin_dir().join("plant-proc"))
        .args(["--run-id", &id, "--scenario"])
        .arg(&bad)
        .output_bounded()
        .unwrap();
    assert_eq!(first.status.code(), Some(2));
    assert!(!residue(&id).is_empty(), "the refusal is left in the run's namespace");
    // started again with a good scenario: the old refusal goes as it starts (bounded wait on
    // the file, then SIGTERM while it waits for START)
    let mut again = Command::new(bin_dir().join("plant-proc"))
        .args(["--run-id", &id, "--scenario", &scenario("u-shape.toml")])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while contract::refusal::read(&id).is_some() && std::time::Instant::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let gone = contract::refusal::read(&id).is_none();
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(again.id() as i32, libc::SIGTERM) };
    let _ = wmr_hil_tests::BoundedChild::wait_bounded(&mut again);
    // the run's files, removed as a supervisor's end of run would (this plant ran without one)
    let _ = wmr_hil_tests::odrive::contract_clean(&id);
    assert!(gone, "the old refusal is still there after the peer started again");
    let _ = std::fs::remove_dir_all(&dir);
}
