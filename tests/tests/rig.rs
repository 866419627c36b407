//! The three-process rig, end to end: real supervisor, plant-proc and controller-proc over
//! iceoryx2. Every test has its own run id (its own iceoryx2 namespace) and checks that nothing of
//! its run is left running or in shared memory. No timing thresholds: timing is in the reports.

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use wmr_hil_tests::*;

/// `supervisor run ... --json` to completion; returns (exit code, report, stderr).
fn run_rig(run_id: &str, args: &[&str]) -> (i32, serde_json::Value, String) {
    let dir = temp_dir("rig");
    let out = supervisor()
        .args(["run", "--run-id", run_id, "--json", "--no-plots", "--out"])
        .arg(&dir)
        .args(args)
        .output()
        .expect("run supervisor");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let code = out.status.code().unwrap_or(-1);
    let report = if out.stdout.is_empty() { serde_json::Value::Null } else { json_of(&out) };
    if !report.is_null() {
        // the report on stdout is the one in the run folder
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report.json")).unwrap();
        assert_eq!(on_disk["trace_sha256"], report["trace_sha256"]);
    }
    let _ = std::fs::remove_dir_all(dir);
    (code, report, stderr)
}

#[test]
fn lockstep_equals_simulate_for_every_controller_and_scenario() {
    let mut handles = Vec::new();
    for scn in ["u-shape.toml", "line.toml"] {
        for ctrl in ["fpp-nftsmc", "smc", "nftsmc", "ft-nftsmc"] {
            handles.push(std::thread::spawn(move || {
                let path = scenario(scn);
                let expected = simulate(&path, ctrl, &[]);
                let id = run_id("lock");
                let (code, rep, err) = run_rig(&id, &["--scenario", &path, "--controller", ctrl, "--lockstep"]);
                assert_eq!(code, 0, "{scn}/{ctrl}: {err}");
                assert_eq!(rep["outcome"], "passed");
                assert_eq!(rep["trace_complete"], true);
                assert_eq!(
                    rep["trace_sha256"], expected["trace_sha256"],
                    "{scn}/{ctrl}: lockstep differs from simulate"
                );
                assert_eq!(rep["final_state"], expected["final_state"]);
                assert_eq!(rep["timing"]["deadline_misses"]["total"], 0);
                assert_clean(&id, &rep);
            }));
        }
    }
    for h in handles {
        h.join().expect("lockstep run");
    }
}

#[test]
fn realtime_run_ends_with_a_complete_report() {
    let path = scenario("u-shape.toml");
    let id = run_id("rt");
    let (code, rep, err) = run_rig(&id, &["--scenario", &path, "--duration", "2"]);
    assert_eq!(code, 0, "{err}");
    let t = &rep["timing"];
    assert_eq!(t["mode"], "real-time");
    assert_eq!(t["cycles"], 2000);
    for h in ["wake_lateness_us", "loop_latency_us", "controller_compute_us", "plant_step_us"] {
        for p in ["p50", "p90", "p99", "p999", "max"] {
            assert!(t[h][p].as_f64().is_some(), "{h}.{p} missing");
        }
        assert!(t[h]["p50"].as_f64().unwrap() <= t[h]["max"].as_f64().unwrap());
    }
    for who in ["supervisor", "plant", "controller"] {
        assert!(rep["pids"][who].as_u64().is_some(), "pid of {who} missing");
    }
    // without a miss the plant integrated exactly the torques simulate computes: same trace
    if t["deadline_misses"]["total"] == 0 {
        let expected = simulate(&path, "fpp-nftsmc", &["--duration", "2"]);
        assert_eq!(rep["trace_sha256"], expected["trace_sha256"]);
    } else {
        // with misses, every miss is counted and the run still produced a whole trace
        assert_eq!(rep["trace_complete"], true);
        assert!(t["deadline_misses"]["longest_consecutive"].as_u64().unwrap() >= 1);
    }
    assert_clean(&id, &rep);
}

#[test]
fn two_runs_at_once_do_not_see_each_other() {
    let a = std::thread::spawn(|| {
        let id = run_id("twoA");
        let path = scenario("u-shape.toml");
        (
            id.clone(),
            run_rig(&id, &["--scenario", &path, "--controller", "smc", "--lockstep"]),
            simulate(&path, "smc", &[]),
        )
    });
    let b = std::thread::spawn(|| {
        let id = run_id("twoB");
        let path = scenario("line.toml");
        (
            id.clone(),
            run_rig(&id, &["--scenario", &path, "--controller", "fpp-nftsmc", "--lockstep"]),
            simulate(&path, "fpp-nftsmc", &[]),
        )
    });
    for h in [a, b] {
        let (id, (code, rep, err), expected) = h.join().unwrap();
        assert_eq!(code, 0, "{err}");
        assert_eq!(rep["trace_sha256"], expected["trace_sha256"]);
        assert_clean(&id, &rep);
    }
}

/// Starts a real-time run and returns it once the supervisor says it started, with the pids.
fn start_running(
    id: &str,
    dir: &std::path::Path,
    extra: &[&str],
) -> (Child, u64, BufReader<std::process::ChildStderr>) {
    let mut child = supervisor()
        .args(["run", "--run-id", id, "--json", "--no-plots", "--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn supervisor");
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "supervisor ended before starting the run");
        if line.contains("started run") {
            break;
        }
    }
    let ctrl_pid: u64 = line.rsplit("controller pid ").next().unwrap().trim().parse().unwrap();
    (child, ctrl_pid, err)
}

fn finish(mut child: Child, mut err: BufReader<std::process::ChildStderr>) -> (i32, serde_json::Value, String) {
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let mut stdout = String::new();
    std::io::Read::read_to_string(child.stdout.as_mut().unwrap(), &mut stdout).unwrap();
    let status = child.wait().unwrap();
    let rep = serde_json::from_str(&stdout).unwrap_or(serde_json::Value::Null);
    (status.code().unwrap_or(-1), rep, rest)
}

#[test]
fn sigint_stops_the_rig_and_still_writes_the_report() {
    let id = run_id("int");
    let dir = temp_dir("int");
    let (child, _, err) = start_running(&id, &dir, &[]);
    // SAFETY: signalling our own child
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (code, rep, stderr) = finish(child, err);
    assert_eq!(code, 130, "{stderr}");
    assert_eq!(rep["outcome"], "interrupted");
    assert!(dir.join("report.json").exists());
    assert!(rep["timing"]["cycles"].as_u64().unwrap() < 14_000);
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn killed_controller_is_detected_safe_stopped_and_cleaned_up() {
    let id = run_id("kill");
    let dir = temp_dir("kill");
    let (child, ctrl_pid, err) = start_running(&id, &dir, &[]);
    // SAFETY: the controller is a process of this test's own run
    unsafe { libc::kill(ctrl_pid as i32, libc::SIGKILL) };
    let (code, rep, stderr) = finish(child, err);
    assert_eq!(code, 4, "{stderr}");
    assert_eq!(rep["outcome"], "peer_lost");
    assert_eq!(rep["loss"]["what"], "controller");
    assert!(rep["loss"]["detection_latency_us"].as_f64().is_some());
    assert!(rep["loss"]["safe_stop_commanded_ns"].as_u64().is_some());
    assert!(dir.join("report.json").exists());
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn controller_of_another_contract_version_is_refused_clearly() {
    let id = run_id("ver");
    let (code, rep, err) =
        run_rig(&id, &["--scenario", &scenario("u-shape.toml"), "--controller-contract-version", "2"]);
    assert_eq!(code, 2, "{err}");
    assert!(rep.is_null());
    assert!(err.contains("contract") && err.contains("v2") && err.contains("v1"), "{err}");
    let left = residue(&id);
    assert!(left.is_empty(), "{left:?}");
}
