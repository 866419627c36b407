//! controller-proc ↔ iceoryx2 ↔ drive-bridge ↔ SLCAN over pseudo-terminals ↔ drive-sim (four
//! emulated ODrive axes driving the WMR plant). Every test has its own devices, run id and
//! folders, reaps every process and checks that nothing is left in shared memory. Each rig test
//! runs for both firmware lines the bridge speaks, 0.5.6 (ODrive v3.6) and 0.6 (S1, Pro,
//! Micro): drive-sim emulates the one the config names.

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use wmr_hil_tests::odrive::*;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// The tracking transient through the bridge against `simulate`. The bridge adds at most two
/// ticks of delay (one encoder period of 1 ms, the deadline of 0.5 ms, the pty transit) and
/// quantises torque and encoder values to f32 (relative 6e-8); a delay of d ticks shifts the
/// funnel-driven transient by about d ticks, so t_s(10 mm) must agree within 10 ticks (5× that,
/// for VM stalls and the misses they cause), and the error stay inside the funnel. Odometry does
/// not see the skid of the U-turn, so the truth is held to the funnel, not to the odometry.
#[test]
fn the_u_shape_runs_through_drive_bridge_and_drive_sim() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        u_shape_through_the_bridge(fw);
    }
}

fn u_shape_through_the_bridge(fw: &str) {
    let id = run_id("odr");
    let dir = temp_dir("odr");
    let cfg = bridge_config(&dir, fw);
    let sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
    let mut br = bridge_with(&id, &cfg, &scenario_without_plant_watchdog(&dir));
    let bridge_log = bus_threads_are_fifo(&mut br);
    let (code, rep) = run_attached(&id, &dir, &["--duration", "4", "--plant-watchdog-ticks", NO_PLANT_WATCHDOG]);
    let bst = br.wait_bounded().unwrap();
    let rest = sim.stop();
    assert_eq!(code, 0, "{fw}: {rep:#}");
    assert!(bst.success());
    assert_eq!(rep["trace_complete"], true);
    let sim_ref = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &["--duration", "4"]);
    // what the run went through, for a failure's message: misses, the loop's timing, the drives
    let seen = format!(
        "misses {:#}\nloop latency {:#}\nwake lateness {:#}\ndrives {:#}\nbridge: {}",
        rep["timing"]["deadline_misses"],
        rep["timing"]["loop_latency_us"],
        rep["timing"]["wake_lateness_us"],
        rep["drives"],
        bridge_log.join().unwrap_or_default()
    );
    let ts = rep["settling_time_s_10mm"].as_f64().unwrap_or_else(|| panic!("{fw}: no settling; {seen}"));
    let ts_ref = sim_ref["settling_time_s_10mm"].as_f64().unwrap();
    // a torque discarded late (the loop missed its deadline under load) holds the one before:
    // the robot then runs on other inputs than simulate's, and only the funnel below holds it
    let late = rep["timing"]["deadline_misses"]["late_discarded"].as_u64().unwrap_or(0);
    if late == 0 {
        assert!((ts - ts_ref).abs() <= 0.010, "{fw}: t_s 10 mm {ts} against simulate {ts_ref}; {seen}");
    } else {
        eprintln!("{fw}: {late} torques discarded late: t_s 10 mm {ts} s (simulate {ts_ref} s) not compared");
    }
    assert!(rep["max_error_to_bound_ratio"].as_f64().unwrap() < 1.0);
    // the truth inside the funnel around the reference, tick by tick
    let trace = csv(&dir.join("run/trace.csv"));
    let truth = csv(&dir.join("truth.csv"));
    let moving: Vec<&Vec<f64>> = truth.iter().filter(|r| r[6] == 1.0).collect();
    assert!(moving.len() > 3000, "truth rows: {}", moving.len());
    for (tr, row) in moving.iter().zip(&trace) {
        let (ex, ey, p) = (tr[1] - row[1], tr[2] - row[2], row[16]);
        assert!(
            ex.abs() < p && ey.abs() < p,
            "{fw}: truth outside the funnel at t = {}: e = ({ex}, {ey}), P = {p}",
            row[0]
        );
    }
    assert!(!rest.contains("watchdog expired"), "the drives' watchdog fired: {rest}");
    drives_recorded(fw, &rep);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// Every axis's samples reached the record and the report; on 0.6 with the drive's torque
/// estimate against the command and the bus voltage, on 0.5.6 (which measures neither over CAN
/// Simple) without.
fn drives_recorded(fw: &str, rep: &serde_json::Value) {
    assert!(rep["recording"]["messages"]["/wmr/drive"].as_u64().unwrap() > 0, "{fw}: {:#}", rep["recording"]);
    assert_eq!(rep["messages"]["drive_samples"]["violating"], 0, "{fw}");
    let axes = rep["drives"].as_array().unwrap();
    assert_eq!(axes.len(), 4, "{fw}: {axes:#?}");
    for (i, a) in axes.iter().enumerate() {
        assert_eq!(a["axis"], i);
        assert_eq!(a["protocol"], format!("ODrive CAN Simple {fw}"));
        if fw == "0.6" {
            let t = &a["torque_estimate_vs_target_nm"];
            assert!(t["p50"].as_f64().unwrap() <= t["p99"].as_f64().unwrap(), "{a:#}");
            assert!(a["torque_estimate_vs_commanded_nm"]["p99"].is_number(), "{a:#}");
            assert_eq!(a["min_bus_voltage_v"], 24.0, "drive-sim's bus: {a:#}");
            assert!(a["max_fet_temp_c"].is_number(), "{a:#}");
        } else {
            assert!(a["torque_estimate_vs_target_nm"].is_null() && a["min_bus_voltage_v"].is_null(), "{a:#}");
        }
    }
}

/// With `--rt` the bridge's bus threads run at SCHED_FIFO, as its tick thread does: reads the
/// bridge's stderr until it says so for both buses, then checks every `can-*` thread's policy
/// in /proc. Returns the thread that drains the rest of stderr.
fn bus_threads_are_fifo(br: &mut Child) -> std::thread::JoinHandle<String> {
    let mut err = BufReader::new(br.stderr.take().unwrap());
    let mut line = String::new();
    let mut said = 0;
    while said < 2 {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "drive-bridge ended before its bus threads were set");
        assert!(!line.contains("refused for bus"), "{line}");
        said += usize::from(line.contains("threads at SCHED_FIFO"));
    }
    let mut can = 0;
    for task in std::fs::read_dir(format!("/proc/{}/task", br.id())).unwrap() {
        let task = task.unwrap().path();
        let comm = std::fs::read_to_string(task.join("comm")).unwrap_or_default();
        if comm.starts_with("can-") {
            let stat = std::fs::read_to_string(task.join("stat")).unwrap();
            // fields after the ")" that closes comm start at field 3; policy is field 41
            let policy = stat.rsplit_once(')').unwrap().1.split_whitespace().nth(41 - 3).unwrap();
            assert_eq!(policy, "1", "{} is not SCHED_FIFO: {stat}", comm.trim());
            can += 1;
        }
    }
    assert_eq!(can, 4, "two buses, a receive and a send thread each");
    std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut rest);
        rest
    })
}

fn fault_run(fw: &str, fault: &str) -> (i32, serde_json::Value, String) {
    let id = run_id("odf");
    let dir = temp_dir("odf");
    let cfg = bridge_config(&dir, fw);
    let sim = Sim::start(&cfg, &dir.join("truth.csv"), &[fault]);
    let br = bridge(&id, &cfg);
    let (code, rep) = run_attached(&id, &dir, &["--duration", "4"]);
    let out = br.wait_with_output_bounded().unwrap();
    let rest = sim.stop();
    // the bridge ends on STOP with its drive fault's exit code, 7; or 8 where the bus could not
    // confirm the stop: a silent axis never sends the heartbeat that would say IDLE (named), and
    // a backlogged one may hold it past the wait
    let br_err = String::from_utf8_lossy(&out.stderr);
    let unconfirmed = out.status.code() == Some(8) && br_err.contains("stop: NOT CONFIRMED");
    if fault.contains("silent") {
        assert!(unconfirmed && br_err.contains("(node 2) last said"), "the silent axis is named: {br_err}");
    } else {
        assert!(
            out.status.code() == Some(7) || unconfirmed,
            "drive-bridge ends on STOP with its drive fault's exit code; drive-sim: {rest}\nreport: {}\n{br_err}",
            rep["run_end"]
        );
    }
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    // `supervisor report` on the folder prints what the run printed: the axis and the error;
    // its page names them too and draws the drives' samples per axis. A browser opens the
    // pages of the 0.6 runs (each test has one at least); the 0.5.6 pages, the same page with
    // other words, are read as text (a browser launch is ~2 s of a test of ~8 s)
    let again = supervisor().args(["report"]).arg(dir.join("run")).output_bounded().unwrap();
    let text = String::from_utf8_lossy(&again.stdout);
    let what = rep["drive_fault"]["what"].as_str().unwrap_or("?");
    assert!(text.contains("DRIVE FAULT at t = ") && text.contains(what), "{what}: {text}");
    let page = dir.join("run").join("report.html");
    let outcome = format!("id=\"outcome\">{}<", rep["outcome"].as_str().unwrap_or("?"));
    let expect = [outcome.as_str(), "drive fault", "axis 0: motor torque"];
    if fw == "0.6" {
        wmr_hil_tests::browser::assert_renders(&page, &expect);
    } else {
        let html = std::fs::read_to_string(&page).unwrap();
        assert!(expect.iter().all(|e| html.contains(e)), "{}: {expect:?}", page.display());
    }
    (code, rep, format!("{}\n{rest}", String::from_utf8_lossy(&out.stderr)))
}

/// An axis error is named by its axis and, in the drive's own words, by each firmware's name
/// for bit 0x200: CONTROLLER_FAILED on 0.5.6, DC_BUS_UNDER_VOLTAGE on 0.6 with its disarm reason.
#[test]
fn an_axis_error_safe_stops_and_the_report_names_the_axis() {
    let _serial = one_at_a_time();
    for (fw, words) in
        [("0.5.6", "CONTROLLER_FAILED"), ("0.6", "DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE")]
    {
        let (code, rep, logs) = fault_run(fw, "at=2s axis=1 error=0x200");
        assert_eq!(code, 7, "drive fault exit code; {rep:#}");
        assert_eq!(rep["outcome"], "drive_fault");
        let what = rep["drive_fault"]["what"].as_str().unwrap();
        assert!(what.contains("axis 1") && what.contains("0x200") && what.contains(words), "{fw}: {what}");
        assert!(logs.contains("Estop"), "the bridge sends Estop on a drive fault: {logs}");
        assert!(logs.contains(words), "{fw}: the bridge names it too: {logs}");
    }
}

/// The 0.6 disarms the issue names: an undervoltage and an over-temperature of axis 2, each
/// named with its disarm reason in the report and in the bridge's log.
#[test]
fn a_0_6_undervoltage_or_overtemperature_is_named_with_its_disarm_reason() {
    let _serial = one_at_a_time();
    for (fault, name) in [("undervoltage", "DC_BUS_UNDER_VOLTAGE"), ("overtemp", "INVERTER_OVER_TEMP")] {
        let (code, rep, logs) = fault_run("0.6", &format!("at=2s axis=2 {fault}"));
        assert_eq!(code, 7, "{fault}: {rep:#}");
        let what = rep["drive_fault"]["what"].as_str().unwrap();
        let words = format!("{name}, disarm reason {name}");
        assert!(what.starts_with("axis 2") && what.contains(&words), "{fault}: {what}");
        assert_eq!(rep["drives"][2]["disarm_reason"], name, "{fault}: {:#}", rep["drives"][2]);
        assert!(logs.contains(&words), "{fault}: {logs}");
    }
}

/// The hostile bus: axis 1's encoder estimates turn NaN (or absurd) mid-run. The bridge judges
/// what it reads: a drive fault of axis 1 (exit 7, the axis and the cause named), Estop, and
/// not one state with the bad value published (the supervisor refused none).
#[test]
fn an_encoder_that_turns_nan_mid_run_is_a_drive_fault_of_its_axis_and_never_a_state() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        for (mode, words) in [("nan", "encoder estimate (position) NaN"), ("absurd", "out of any physical range")] {
            let (code, rep, logs) = fault_run(fw, &format!("at=1.5s axis=1 encoder={mode}"));
            assert_eq!(code, 7, "{fw} {mode}: {rep:#}");
            assert_eq!(rep["outcome"], "drive_fault");
            let what = rep["drive_fault"]["what"].as_str().unwrap();
            assert!(what.starts_with("axis 1: encoder estimate") && what.contains(words), "{mode}: {what}");
            assert_eq!(rep["contract_violations"], serde_json::json!([]), "{mode}: a bad state reached the supervisor");
            assert_eq!(rep["messages"]["states"]["violating"], 0, "{mode}");
            assert_eq!(rep["run_end"]["causes"][0]["cause"], "drive_fault", "{mode}: the first cause leads");
            assert!(logs.contains("Estop"), "{mode}: the bridge sends Estop on a drive fault: {logs}");
        }
    }
}

/// An axis gone silent is the supervisor's drive fault (7); the bridge, which cannot hear that
/// axis say IDLE, ends with 8 and names it (fault_run).
#[test]
fn an_axis_gone_silent_trips_the_feedback_timeout() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let (code, rep, logs) = fault_run(fw, "at=2s axis=2 silent");
        assert_eq!(code, 7, "{fw}: {rep:#}");
        let what = rep["drive_fault"]["what"].as_str().unwrap();
        assert!(what.contains("axis 2") && what.contains("feedback silent"), "{fw}: {what}");
        // the silent axis's state is its last heartbeat's, with its age: never a stale
        // "CLOSED_LOOP_CONTROL" as if it were now; the Estop said as it went
        assert!(logs.contains("its last heartbeat, ") && logs.contains(" ms ago, said "), "{fw}: {logs}");
        assert!(!logs.contains("(node 2): state CLOSED_LOOP_CONTROL"), "{fw}: {logs}");
        assert!(logs.contains("Estop sent to every axis"), "{fw}: {logs}");
    }
}

/// Stale feedback (issue 33): axis 1's estimates keep coming with their values frozen while the
/// robot moves, or the right bus's adapter hands the host its frames 400 ms at a time. Either is
/// a drive fault that names the axis (exit 7, Estop), never a run steered on old odometry.
#[test]
fn frozen_or_backlogged_encoder_estimates_are_a_stale_fault_of_the_axis() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let (code, rep, logs) = fault_run(fw, "at=1.5s axis=1 freeze");
        assert_eq!(code, 7, "{fw} freeze: {rep:#}");
        let what = rep["drive_fault"]["what"].as_str().unwrap();
        assert_eq!(what, "axis 1: encoder estimates stale (frozen while the wheel moves)", "{fw}");
        assert!(
            logs.contains("axis 1 (node 1): encoder estimates stale (frozen while the wheel moves) for "),
            "{logs}"
        );
        assert!(logs.contains("Estop"), "{fw}: {logs}");
    }
    // a backlog in the adapter beyond the tests' 250 ms feedback timeout: the tick sees the
    // silence while the frames are held (or, held up itself, the gap after them)
    let (code, rep, logs) = fault_run("0.6", "at=1.5s axis=2 backlog=400ms");
    assert_eq!(code, 7, "backlog: {rep:#}");
    let what = rep["drive_fault"]["what"].as_str().unwrap();
    let named = ["axis 2: feedback silent", "axis 2: encoder estimates stale (a gap"];
    assert!(named.iter().any(|n| what.starts_with(n)), "{what}");
    assert!(logs.contains("holds the host's frames for 400 ms"), "{logs}");
}

#[test]
fn startup_is_refused_when_an_axis_does_not_reach_closed_loop() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let (code, err) = startup_only(fw, &["axis=1 refuse"], &[]);
        assert_eq!(code, Some(3), "{err}");
        assert!(err.contains("axis 1") && err.contains("IDLE"), "{err}");
        if fw == "0.6" {
            assert!(err.contains("procedure result NOT_CALIBRATED"), "{err}");
        }
    }
}

/// An answer lost on the host's side of the bus (an adapter that overflowed, a corrupted line)
/// does not refuse the start-up: the bridge asks again. Axis 1 loses the answers to its first
/// two requests (on 0.6 Get_Version; 0.5.6 answers none, and asks nothing it needs).
#[test]
fn a_lost_answer_is_asked_again_and_the_start_up_goes_through() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        match startup(fw, &["axis=1 unanswered=2"], &[]) {
            Startup::Through(_) => {}
            Startup::Ended(code, err) => panic!("{fw}: start-up refused ({code:?}): {err}"),
        }
    }
}

/// A drive of the other firmware line, or of a 0.6 successor, is refused at start-up, naming
/// the axis and both versions; the drives are never armed.
#[test]
fn a_firmware_mismatch_is_refused_at_startup_naming_both_versions() {
    let _serial = one_at_a_time();
    let cases: [(&str, &[&str], &str); 3] = [
        ("0.6", &["--firmware", "0.5.6"], "no Get_Version answer"),
        ("0.5.6", &["--firmware", "0.6"], "firmware 0.6.10 answers Get_Version, the config says firmware = \"0.5.6\""),
        ("0.6", &["--fw-version", "0.7.0"], "firmware 0.7.0 answers Get_Version, the config says firmware = \"0.6\""),
    ];
    for (fw, sim_args, words) in cases {
        let (code, err) = startup_only(fw, &[], sim_args);
        assert_eq!(code, Some(3), "{fw} {sim_args:?}: {err}");
        assert!(err.contains("axis 0 (bus left, node 0)") && err.contains(words), "{fw} {sim_args:?}: {err}");
        assert!(!err.contains("CLOSED_LOOP_CONTROL\n"), "{err}");
    }
}

/// The drive's torque estimate is what the motor applied after its limits: with a motor limit
/// of 0.01 N·m (the U-shape asks up to ~0.024 N·m of each motor) no estimate exceeds it, and
/// the drive's target (what the bridge asked) does.
#[test]
fn the_torque_estimate_is_the_torque_after_the_motors_limit() {
    let _serial = one_at_a_time();
    let id = run_id("odt");
    let dir = temp_dir("odt");
    let cfg = bridge_config(&dir, "0.6");
    let sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &[], &["--motor-limit-nm", "0.01"]);
    let br = bridge_with(&id, &cfg, &scenario_without_plant_watchdog(&dir));
    let (code, rep) = run_attached(&id, &dir, &["--duration", "2", "--plant-watchdog-ticks", NO_PLANT_WATCHDOG]);
    let out = br.wait_with_output_bounded().unwrap();
    let rest = sim.stop();
    let logs = format!("{}\n{rest}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(rep["trace_complete"], true, "exit {code}: {logs}");
    for a in rep["drives"].as_array().unwrap() {
        assert!(a["max_abs_torque_estimate_nm"].as_f64().unwrap() <= 0.01 + 1e-7, "{a:#}");
        assert!(a["torque_estimate_vs_target_nm"]["max"].as_f64().unwrap() > 0.0, "never limited? {a:#}");
    }
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// The bridge killed, or frozen: the supervisor reports the lost plant, and the drives protect
/// the robot by themselves: each axis's watchdog puts it in IDLE.
#[test]
fn a_killed_or_frozen_bridge_is_lost_and_the_drives_go_idle_by_themselves() {
    let _serial = one_at_a_time();
    for (fw, sig) in FIRMWARES.into_iter().flat_map(|fw| [(fw, libc::SIGKILL), (fw, libc::SIGSTOP)]) {
        let id = run_id("odk");
        let dir = temp_dir("odk");
        let cfg = bridge_config(&dir, fw);
        let mut sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
        let mut br = bridge(&id, &cfg);
        let (sup, _err) = started_attached_run(&id, &dir);
        // SAFETY: plain kill(2) on our child.
        unsafe { libc::kill(br.id() as i32, sig) };
        let idle = sim.wait_for("watchdog expired", 4);
        assert_eq!(idle.len(), 4, "{idle:?}");
        let out = sup.wait_with_output_bounded().unwrap();
        let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(out.status.code(), Some(4), "lost plant; {rep:#}");
        assert_eq!(rep["loss"]["what"], "plant");
        if sig == libc::SIGSTOP {
            // SAFETY: as above.
            unsafe { libc::kill(br.id() as i32, libc::SIGKILL) };
        }
        br.wait_bounded().unwrap();
        sim.stop();
        let _ = contract_clean(&id);
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

#[test]
fn drive_bridge_passes_conform() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let id = run_id("odc");
        let dir = temp_dir("odc");
        let cfg = bridge_config(&dir, fw);
        let sim = Sim::start(&cfg, &dir.join("truth.csv"), &[]);
        let c = supervisor()
            .args(["conform", "--run-id", &id, "--scenario", &scenario("u-shape.toml"), "--json"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        for _ in 0..2 {
            let st = bridge(&id, &cfg).wait_bounded().unwrap();
            assert!(st.success(), "{fw}: drive-bridge: {st}");
        }
        let out = c.wait_with_output_bounded().unwrap();
        sim.stop();
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("conform JSON");
        assert!(conform_failures(&v).is_empty(), "{fw}: {v:#}");
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// Corrupted and dropped frames on the adapter's line are counted and ridden out: the run
/// passes and the bridge reports the bad lines it skipped.
#[test]
fn corrupted_and_dropped_frames_are_counted_and_ridden_out() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let id = run_id("odx");
        let dir = temp_dir("odx");
        let cfg = bridge_config(&dir, fw);
        let sim = Sim::start(&cfg, &dir.join("truth.csv"), &["corrupt-every=97", "drop-every=89"]);
        let mut br = bridge_with(&id, &cfg, &scenario_without_plant_watchdog(&dir));
        let run = try_run_attached(&id, &dir, &["--duration", "2", "--plant-watchdog-ticks", NO_PLANT_WATCHDOG]);
        if run.is_err() {
            let _ = br.kill();
        }
        let out = br.wait_with_output_bounded().unwrap();
        sim.stop();
        let err = String::from_utf8_lossy(&out.stderr);
        let (code, rep) = run.unwrap_or_else(|e| panic!("{fw}: {e}\ndrive-bridge: {err}"));
        assert_eq!(code, 0, "{fw}: {rep:#}");
        let bad: u64 =
            err.lines().filter_map(|l| l.split(" in, ").nth(1)?.split(" ").next()?.parse::<u64>().ok()).sum();
        assert!(bad > 0, "{fw}: no bad line counted: {err}");
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// Four axes on one 1 Mbit/s bus at 1 kHz are more than it carries: refused with the numbers.
/// Per axis 1000 torque + 1000 encoder + 10 heartbeat frames/s, on 0.6 also 100 Get_Torques + 10
/// bus voltage + 10 temperature; 135 bits each, worst-case stuffing.
#[test]
fn a_bus_load_over_80_percent_is_refused_with_the_numbers() {
    let _serial = one_at_a_time();
    for (fw, pct, fps) in [("0.5.6", "108.5 %", "8040 frames/s"), ("0.6", "115.0 %", "8520 frames/s")] {
        let dir = temp_dir("odl");
        let text =
            std::fs::read_to_string(bridge_config(&dir, fw)).unwrap().replace("bus = \"right\"", "bus = \"left\"");
        let cfg = dir.join("one-bus.toml");
        std::fs::write(&cfg, text).unwrap();
        let out = bridge(&run_id("odl"), &cfg).wait_with_output_bounded().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("bus `left`") && err.contains(pct) && err.contains(fps), "{fw}: {err}");
    }
}

/// The supervisor itself killed mid-run (issue: nothing lost when the rig dies) while the robot
/// moves (t = 1 s): its controller follows it, the bridge's plant watchdog safe-stops the
/// robot, which brakes to rest, and only then is every axis set IDLE by the bridge (the truth
/// drive-sim prints beside each IDLE is at rest). The folder is rebuilt by `supervisor report`.
#[test]
fn a_killed_supervisor_leaves_the_drives_idle_and_its_folder_readable() {
    let _serial = one_at_a_time();
    let id = run_id("odk9");
    let dir = temp_dir("odk9");
    let cfg = bridge_config(&dir, "0.6");
    let mut sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &[], &["--mark-at", "1"]);
    let mut br = bridge(&id, &cfg);
    let (mut sup, _err) = started_attached_run(&id, &dir);
    let moving = sim.wait_for("drive-sim: mark", 1);
    moving_at_mark(&moving[0]);
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(sup.id() as i32, libc::SIGKILL) };
    sup.wait_bounded().unwrap();
    let idle = sim.wait_for("IDLE (asked by the host)", 4);
    unsafe { libc::kill(br.id() as i32, libc::SIGTERM) };
    br.wait_bounded().unwrap();
    let log = sim.log.clone() + &sim.stop();
    let t_idle = idle_at_rest("a killed supervisor", &log, &idle);
    eprintln!("supervisor killed after `{}`, every axis IDLE at t = {t_idle:.3} s; {idle:?}", moving[0]);
    let out = supervisor().args(["report", "--no-plots"]).arg(dir.join("run")).output_bounded().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("ENDED WITHOUT ITS SUPERVISOR"), "{out:?}");
    let _ = contract_clean(&id);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
