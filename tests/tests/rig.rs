//! The three-process rig, end to end: real supervisor, plant-proc and controller-proc over
//! iceoryx2. Every test has its own run id (its own iceoryx2 namespace) and checks that nothing of
//! its run is left running or in shared memory. No timing thresholds: timing is in the reports.

use std::io::BufReader;
use std::process::{Child, Stdio};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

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
                assert_eq!(code, 0, "{scn}/{ctrl}: {err} {}", rep["loss"]);
                assert_eq!(rep["outcome"], "passed");
                assert_eq!(rep["trace_complete"], true);
                assert_eq!(
                    rep["trace_sha256"], expected["trace_sha256"],
                    "{scn}/{ctrl}: lockstep differs from simulate"
                );
                assert_eq!(rep["final_state"], expected["final_state"]);
                assert_eq!(rep["timing"]["deadline_misses"]["total"], 0);
                // counting allocator: our own tick code allocates nothing once running
                assert_eq!(rep["allocations"]["plant_loop"], 0, "{scn}/{ctrl}: plant loop allocated");
                assert_eq!(rep["allocations"]["controller_loop"], 0, "{scn}/{ctrl}: controller loop allocated");
                assert_clean(&id, &rep);
            }));
        }
    }
    for h in handles {
        h.join().expect("lockstep run");
    }
}

/// The bounded spin wait (lockstep throughput) changes how the processes wait, never what
/// they compute: the same trace_sha256 as `simulate`; refused with the real-time profile.
#[test]
fn lockstep_with_spin_wait_equals_simulate_and_spin_is_refused_at_rt() {
    let path = scenario("u-shape.toml");
    for ctrl in ["fpp-nftsmc", "nftsmc"] {
        let expected = simulate(&path, ctrl, &["--duration", "3"]);
        let id = run_id("spin");
        let (code, rep, err) = run_rig(
            &id,
            &["--scenario", &path, "--controller", ctrl, "--lockstep", "--duration", "3", "--spin-us", "30"],
        );
        assert_eq!(code, 0, "{ctrl}: {err}");
        assert_eq!(rep["trace_sha256"], expected["trace_sha256"], "{ctrl}: spin lockstep differs from simulate");
        assert_eq!(rep["allocations"]["plant_loop"], 0);
        assert_eq!(rep["allocations"]["controller_loop"], 0);
        assert_clean(&id, &rep);
    }
    let id = run_id("spinrt");
    let (code, _, err) = run_rig(&id, &["--scenario", &path, "--lockstep", "--spin-us", "30", "--rt"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--spin-us") && err.contains("SCHED_FIFO"), "{err}");
    let (code, _, err) = run_rig(&id, &["--scenario", &path, "--lockstep", "--spin-us", "5000"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("0..=1000") || err.contains("1000"), "{err}");
}

#[test]
fn realtime_run_ends_with_a_complete_report() {
    let path = scenario("u-shape.toml");
    let id = run_id("rt");
    // a VM stall must not fail this timing-agnostic test: warn, and no plant watchdog
    let (code, rep, err) = run_rig(
        &id,
        &["--scenario", &path, "--duration", "2", "--miss-policy", "warn", "--plant-watchdog-ticks", "1000000"],
    );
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
    // real-time loops too: no allocation of our own per tick
    assert_eq!(rep["allocations"]["plant_loop"], 0);
    assert_eq!(rep["allocations"]["controller_loop"], 0);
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
    let mut child = spawn_run(id, dir, extra);
    let mut err = stderr_of(&mut child);
    let line = read_until(&mut err, "started run", &mut String::new());
    let ctrl_pid: u64 = line.rsplit("controller pid ").next().unwrap().trim().parse().unwrap();
    (child, ctrl_pid, err)
}

fn finish(mut child: Child, mut err: BufReader<std::process::ChildStderr>) -> (i32, serde_json::Value, String) {
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let mut stdout = String::new();
    std::io::Read::read_to_string(child.stdout.as_mut().unwrap(), &mut stdout).unwrap();
    let status = child.wait_bounded().unwrap();
    let rep = serde_json::from_str(&stdout).unwrap_or(serde_json::Value::Null);
    (status.code().unwrap_or(-1), rep, rest)
}

#[test]
fn sigint_stops_the_rig_and_still_writes_the_report() {
    let id = run_id("int");
    let dir = temp_dir("int");
    let (child, _, err) = start_running(&id, &dir, &["--miss-policy", "warn"]);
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
fn controller_killed_at_one_second_is_detected_safe_stopped_and_cleaned_up() {
    let id = run_id("kill");
    let (code, rep, stderr) = run_rig(
        &id,
        &[
            "--scenario",
            &scenario("u-shape.toml"),
            "--duration",
            "3",
            "--miss-policy",
            "warn",
            // the supervisor's SAFE_STOP on the loss is under test, not a VM stall's watchdog
            "--plant-watchdog-ticks",
            "1000000",
            "--inject",
            "at=1s kind=kill",
        ],
    );
    assert_eq!(code, 4, "{stderr}");
    assert_eq!(rep["outcome"], "peer_lost");
    assert_eq!(rep["loss"]["what"], "controller");
    assert!(rep["loss"]["detection_latency_us"].as_f64().unwrap() >= 0.0);
    assert!(rep["loss"]["safe_stop_commanded_ns"].as_u64().is_some());
    let inj = &rep["injections"][0];
    assert_eq!(inj["spec"]["kind"], "kill");
    // the plant reported safe-stop after the kill, and the robot ended at rest
    assert!(inj["safe_stop_at_s"].as_f64().unwrap() >= 1.0, "{inj}");
    let z = rep["final_state"].as_array().unwrap();
    assert_eq!((z[3].as_f64(), z[4].as_f64()), (Some(0.0), Some(0.0)), "robot not braked to rest: {z:?}");
    assert_clean(&id, &rep);
}

#[test]
fn stall_escalates_to_safe_stop_with_the_default_policy() {
    let id = run_id("stall");
    let (code, rep, stderr) = run_rig(
        &id,
        &["--scenario", &scenario("u-shape.toml"), "--duration", "3", "--inject", "at=1.5s kind=stall for=50ms"],
    );
    // 50 ms without torque is 50 misses in a row, far beyond the default N = 5
    assert_eq!(code, 3, "{stderr}");
    assert_eq!(rep["outcome"], "failed_deadline");
    let esc = &rep["escalation"];
    assert!(esc["consecutive_misses"].as_u64().unwrap() >= 5, "{esc}");
    assert!(rep["timing"]["deadline_misses"]["safe_stop_ticks"].as_u64().unwrap() > 0);
    assert_clean(&id, &rep);
}

#[test]
fn stall_with_hold_and_large_n_is_ridden_out_and_recovered() {
    let id = run_id("hold");
    let (code, rep, stderr) = run_rig(
        &id,
        &[
            "--scenario",
            &scenario("u-shape.toml"),
            "--duration",
            "4",
            "--miss-policy",
            "hold",
            "--escalate-after",
            "1000000",
            "--plant-watchdog-ticks",
            "1000000",
            "--inject",
            "at=1.5s kind=stall for=50ms",
        ],
    );
    assert_eq!(code, 0, "{stderr}");
    let inj = &rep["injections"][0];
    // the controller was stopped for at least 50 ms: every tick due in that time missed
    assert!(inj["misses_in_window"].as_u64().unwrap() >= 45, "{inj}");
    assert!(inj["resumed_ns"].as_u64().unwrap() >= inj["applied_ns"].as_u64().unwrap() + 50_000_000);
    assert!(inj["safe_stop_at_s"].is_null());
    // recovered: back inside the 1 cm band by the end
    assert!(rep["settling_time_s_10mm"].as_f64().is_some(), "did not recover: {}", rep["settling_time_s_10mm"]);
    assert_clean(&id, &rep);
}

#[test]
fn corrupt_torques_are_rejected_counted_and_never_integrated() {
    let mut hs = Vec::new();
    for value in ["nan", "inf", "-inf", "1e9"] {
        hs.push(std::thread::spawn(move || {
            let id = run_id("bad");
            let spec = format!("at=1s kind=corrupt value={value} for=20ms");
            let (code, rep, stderr) = run_rig(
                &id,
                // warn: 20 rejections are 20 misses in a row, which the default policy escalates
                &[
                    "--scenario",
                    &scenario("u-shape.toml"),
                    "--duration",
                    "2",
                    "--lockstep",
                    "--miss-policy",
                    "warn",
                    "--inject",
                    &spec,
                ],
            );
            assert_eq!(code, 0, "{value}: {stderr}");
            let m = &rep["timing"]["deadline_misses"];
            assert_eq!(m["rejected"], 20, "{value}: {m}");
            assert_eq!(rep["injections"][0]["rejected_in_window"], 20);
            for z in rep["final_state"].as_array().unwrap() {
                assert!(z.as_f64().is_some_and(f64::is_finite), "{value}: plant state not finite");
            }
            // the torques the plant applied are all finite and in range
            assert!(rep["peak_torque_nm"].as_f64().unwrap() < 100.0);
            assert_clean(&id, &rep);
        }));
    }
    for h in hs {
        h.join().unwrap();
    }
}

#[test]
fn force_pulse_is_a_transient_the_controller_rejects_and_lockstep_equals_simulate() {
    let path = scenario("u-shape.toml");
    let pulse = "at=5s kind=force px=40 py=-30 for=0.3s";
    let plain = simulate(&path, "fpp-nftsmc", &["--duration", "7"]);
    let with = simulate(&path, "fpp-nftsmc", &["--duration", "7", "--inject", pulse]);
    assert_ne!(plain["trace_sha256"], with["trace_sha256"], "the pulse changed nothing");
    let id = run_id("pulse");
    let (code, rep, stderr) = run_rig(&id, &["--scenario", &path, "--duration", "7", "--lockstep", "--inject", pulse]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(rep["trace_sha256"], with["trace_sha256"], "lockstep with the injection differs from simulate");
    // a transient: the error peaks inside the pulse window, above the pre-pulse level...
    let inj = &rep["injections"][0];
    let peak = inj["peak_error_m"].as_f64().unwrap();
    assert!(inj["peak_error_at_s"].as_f64().unwrap() >= 5.0);
    assert!(peak > 5.0 * plain["max_error_m_after_3s"].as_f64().unwrap(), "no visible transient: {peak}");
    // ...and is rejected: still inside the funnel, back in the 2 mm band before the end
    assert!(rep["max_error_to_bound_ratio"].as_f64().unwrap() < 1.0);
    assert!(rep["settling_time_s_2mm"].as_f64().unwrap() < 7.0);
    assert_clean(&id, &rep);
}

#[test]
fn hlog_files_read_back_with_hdrhistogram_give_the_report_counts() {
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    use hdrhistogram::serialization::Deserializer;
    let id = run_id("hlog");
    let dir = temp_dir("hlog");
    let out = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--miss-policy", "warn", "--duration", "3"])
        .args(["--plant-watchdog-ticks", "1000000"])
        .args(["--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(&dir)
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rep = json_of(&out);
    for (name, key) in [
        ("wake_lateness", "wake_lateness_us"),
        ("loop_latency", "loop_latency_us"),
        ("controller_compute", "controller_compute_us"),
        ("plant_step", "plant_step_us"),
    ] {
        let bytes = std::fs::read(dir.join(format!("{name}.hlog"))).unwrap();
        let mut de = Deserializer::new();
        let mut total = 0u64;
        let mut intervals = 0;
        for entry in IntervalLogIterator::new(&bytes) {
            if let LogEntry::Interval(h) = entry.expect("valid log entry") {
                assert_eq!(h.tag().map(|t| t.as_str()), Some(name));
                let decoded = base64_decode(h.encoded_histogram());
                let hist: hdrhistogram::Histogram<u64> = de.deserialize(&mut decoded.as_slice()).expect("V2 histogram");
                total += hist.len();
                intervals += 1;
            }
        }
        assert_eq!(total, rep["timing"][key]["count"].as_u64().unwrap(), "{name}");
        assert!(intervals >= 2, "{name}: one interval per second expected");
        let hgrm = std::fs::read_to_string(dir.join(format!("{name}.hgrm"))).unwrap();
        assert!(
            hgrm.contains(&format!("Total count    = {:>12}", total)),
            "{name}.hgrm:
{hgrm}"
        );
    }
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}

/// Standard base64 (the interval log's encoding), decoded here without another dependency.
fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let b: Vec<u8> = s.bytes().filter(|c| *c != b'=').collect();
    let mut out = Vec::with_capacity(b.len() * 3 / 4);
    for chunk in b.chunks(4) {
        let v: Vec<u32> = chunk.iter().map(|&c| u32::from(val(c))).collect();
        let n = v.iter().enumerate().fold(0u32, |acc, (i, x)| acc | (x << (18 - 6 * i)));
        out.push((n >> 16) as u8);
        if v.len() > 2 {
            out.push((n >> 8) as u8);
        }
        if v.len() > 3 {
            out.push(n as u8);
        }
    }
    out
}

#[test]
fn report_command_summarises_and_re_renders_a_run_folder() {
    let id = run_id("show");
    let dir = temp_dir("show");
    let out = supervisor()
        .args(["run", "--run-id", &id, "--lockstep", "--duration", "1", "--no-plots"])
        .args(["--scenario", &scenario("line.toml"), "--out"])
        .arg(&dir)
        .output_bounded()
        .unwrap();
    assert!(out.status.success());
    assert!(!dir.join("latency-nines.png").exists());
    let show = supervisor().arg("report").arg(&dir).output_bounded().unwrap();
    assert!(show.status.success(), "{}", String::from_utf8_lossy(&show.stderr));
    let text = String::from_utf8_lossy(&show.stdout);
    assert!(text.contains(&id) && text.contains("lockstep") && text.contains("trace_sha256"), "{text}");
    for p in ["latency-nines.png", "misses.png", "errors-fpp-nftsmc.png", "trajectory-fpp-nftsmc.png"] {
        assert!(std::fs::read(dir.join(p)).unwrap().starts_with(b"\x89PNG"), "{p}");
    }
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

#[test]
fn bench_measures_floor_and_rig_side_by_side() {
    let dir = temp_dir("bench");
    let out = supervisor()
        .args(["bench", "--scenario", &scenario("u-shape.toml"), "--seconds", "1", "--rounds", "1", "--json"])
        .args(["--rates", "1000,2000", "--rate-seconds", "0.5", "--out"])
        .arg(&dir)
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json_of(&out);
    let (f, g) = (&r["floor"]["wake_lateness_us"], &r["rig"]["wake_lateness_us"]);
    assert!(f["count"].as_u64().unwrap() > 0 && g["count"].as_u64().unwrap() > 0);
    // the ratios are the rig's percentiles over the floor's
    for p in ["p50", "p99", "p999", "max"] {
        let want = g[p].as_f64().unwrap() / f[p].as_f64().unwrap();
        let got = r["ratio_rig_to_floor"][p].as_f64().unwrap();
        assert!((want - got).abs() <= 1e-9 * want.abs().max(1.0), "{p}: {got} != {want}");
    }
    for share in [&r["floor"]["late_over_deadline_share"], &r["rig"]["late_over_deadline_share"]] {
        assert!((0.0..=1.0).contains(&share.as_f64().unwrap()));
    }
    // the ping-pong floor ran, and the loop-latency ratios are over its one-way latency
    let (pp, lp) = (&r["pingpong"]["one_way_latency_us"], &r["rig"]["loop_latency_us"]);
    assert!(pp["count"].as_u64().unwrap() > 0);
    for p in ["p50", "p99", "p999"] {
        let want = lp[p].as_f64().unwrap() / pp[p].as_f64().unwrap();
        let got = r["pingpong"]["ratio_rig_loop_to_one_way"][p].as_f64().unwrap();
        assert!((want - got).abs() <= 1e-9 * want.abs().max(1.0), "loop/one-way {p}: {got} != {want}");
    }
    // the lockstep floor: as many back-to-back rounds as the rig's lockstep ticks (1 s at 1 ms
    // after the warm-up) in each placement (as placed, and both on one CPU where there are two),
    // the floor the faster of them, and the ratio the rig's rate over the floor's
    let ls = &r["lockstep"];
    assert_eq!(ls["floor_rounds"], 1000, "{ls:#}");
    let placements = ls["placements"].as_array().unwrap();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(placements.len(), if cpus >= 2 { 2 } else { 1 }, "{ls:#}");
    assert!(placements[0]["cpu"].is_null() && (cpus < 2 || placements[1]["cpu"].is_u64()), "{ls:#}");
    let rates: Vec<f64> = placements.iter().map(|p| p["rounds_per_s"].as_f64().unwrap()).collect();
    let fastest = rates.iter().copied().fold(f64::MIN, f64::max);
    assert_eq!(ls["floor_rounds_per_s"].as_f64().unwrap(), fastest, "{ls:#}");
    let named = placements.iter().find(|p| p["rounds_per_s"].as_f64() == Some(fastest)).unwrap();
    assert_eq!(ls["floor_placement"], named["placement"], "{ls:#}");
    assert!(placements.iter().all(|p| p["rounds"] == 1000), "{ls:#}");
    assert!(ls["rig_ticks"].as_u64().unwrap() >= 1000, "{ls:#}");
    let (rig, floor) = (ls["rig_ticks_per_s"].as_f64().unwrap(), ls["floor_rounds_per_s"].as_f64().unwrap());
    assert!(rig > 0.0 && floor > 0.0, "{ls:#}");
    assert!((ls["ratio_rig_to_floor"].as_f64().unwrap() - rig / floor).abs() <= 1e-9 * (rig / floor), "{ls:#}");
    // each rate: the rig's miss rate beside the floor's share late by more than the same D
    let rates = r["rates"].as_array().unwrap();
    assert_eq!(rates.len(), 2);
    for (x, hz) in rates.iter().zip([1000u64, 2000]) {
        assert_eq!(x["rate_hz"], hz);
        assert_eq!(x["deadline_us"].as_f64().unwrap(), 1e6 / hz as f64 / 2.0, "D = h/2 at {hz} Hz");
        assert!(x["floor_wake_lateness_us"]["count"].as_u64().unwrap() > 0 && x["cycles"].as_u64().unwrap() > 0);
        let (m, f) = (x["miss_rate"].as_f64().unwrap(), x["floor_late_over_deadline_share"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&f) && (0.0..=1.0).contains(&m));
        if f > 0.0 {
            assert!((x["ratio_rig_to_floor"].as_f64().unwrap() - m / f).abs() <= 1e-9 * (m / f).max(1.0));
        }
    }
    for file in ["bench.json", "bench.hlog", "bench-nines.png"] {
        assert!(dir.join(file).exists(), "{file} missing");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A plant started by hand (the stand-in for a drive bridge) and `supervisor run --attach`.
#[test]
fn attach_connects_to_a_plant_started_by_hand() {
    let id = run_id("attach");
    let path = scenario("line.toml");
    let mut plant = std::process::Command::new(bin_dir().join("plant-proc"))
        .args(["--run-id", &id, "--scenario", &path, "--lockstep"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let (code, rep, err) = run_rig(&id, &["--scenario", &path, "--attach", "--lockstep"]);
    if code != 0 {
        // the supervisor gave up: the hand-started plant would wait for START for ever
        let _ = plant.kill();
    }
    let st = plant.wait_bounded().unwrap();
    assert_eq!(code, 0, "{err}");
    assert!(st.success(), "plant-proc: {st}");
    assert!(rep["pids"]["plant"].is_null(), "an attached plant is not the supervisor's child");
    // the attached plant ran the same scenario: same trace as simulate
    assert_eq!(rep["trace_sha256"], simulate(&path, "fpp-nftsmc", &[])["trace_sha256"]);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// With `warn` the supervisor never escalates, but the plant still protects the robot: after
/// `plant_watchdog_ticks` ticks without torque it safe-stops by itself, and the run fails.
#[test]
fn plant_watchdog_safe_stops_a_silent_controller_and_the_run_fails() {
    let id = run_id("pwd");
    let (code, rep, stderr) = run_rig(
        &id,
        &[
            "--scenario",
            &scenario("u-shape.toml"),
            "--duration",
            "3",
            "--miss-policy",
            "warn",
            "--plant-watchdog-ticks",
            "20",
            "--inject",
            "at=1s kind=drop for=0.2s",
        ],
    );
    assert_eq!(code, 3, "{stderr}\nloss: {}", rep["loss"]);
    assert_eq!(rep["outcome"], "failed_deadline");
    assert!(rep["escalation"].is_null(), "the supervisor must not have escalated under warn");
    // the drop guarantees the watchdog fires by 1 s + 20 ticks; a VM stall of 20 ms may fire it
    // earlier, which is the same behaviour
    let at = rep["plant_watchdog_safe_stop_at_s"].as_f64().expect("plant safe-stop reported");
    assert!(at <= 1.0 + 0.2, "safe-stop at {at} s, after the drop window");
    // (that torques ignored during safe-stop are not counted as late is the endpoint's unit test
    // on the virtual clock: here the count also holds torques a loaded machine made late)
    assert_clean(&id, &rep);
}

/// Every data service admits one publisher: a second plant on a running rig's run id fails at
/// once with a clear error instead of cross-talking, and the running rig is not disturbed.
#[test]
fn a_second_plant_on_the_same_run_fails_loudly() {
    let id = run_id("dup");
    let dir = temp_dir("dup");
    // the first plant's publisher exists once the supervisor says the run started
    let (child, _, err) = start_running(&id, &dir, &["--miss-policy", "warn", "--plant-watchdog-ticks", "1000000"]);
    let second = std::process::Command::new(bin_dir().join("plant-proc"))
        .args(["--run-id", &id, "--scenario", &scenario("u-shape.toml")])
        .output_bounded()
        .unwrap();
    // SAFETY: signalling our own child
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (code, rep, stderr) = finish(child, err);
    assert_eq!(second.status.code(), Some(5), "second plant: {}", String::from_utf8_lossy(&second.stderr));
    let msg = String::from_utf8_lossy(&second.stderr);
    // its first publisher (status, then state) is refused by iceoryx2
    assert!(msg.contains("ExceedsMaxSupportedPublishers") && msg.contains("another process of this run"), "{msg}");
    assert_eq!(code, 130, "{stderr}");
    assert_eq!(rep["trace_complete"], true, "the running rig lost samples");
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}
