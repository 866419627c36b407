//! Storage never touches the robot: a run whose folder sits on a small tmpfs (10 MiB, in a mount
//! namespace of its own that ends with it) fills it. The recorder stops when the disk has less
//! than its reserve left, the control loop and the deadline enforcement go on, the run passes,
//! report.json says from when the recording stopped and what it lost, the exit code is 8
//! (passed, recording incomplete), and the recording that was kept is readable.

use std::process::Command;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

#[test]
fn a_full_disk_stops_the_recording_not_the_run() {
    let id = run_id("disk");
    let base = temp_dir("disk");
    let mnt = base.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let run = mnt.join("run");
    // the supervisor inside a private mount namespace, on a tmpfs mounted there only
    let script = format!(
        "mount -t tmpfs -o size=10m tmpfs {m} && {sup} run --run-id {id} --json --no-plots --scenario {scn} --duration 10 \
         --plant-watchdog-ticks 1000000000 --miss-policy warn --out {r} > {b}/report.json; code=$?; \
         cp -r {r} {b}/kept 2>/dev/null; exit $code",
        m = mnt.display(),
        b = base.display(),
        sup = bin_dir().join("supervisor").display(),
        scn = scenario("u-shape.toml"),
        r = run.display(),
    );
    let out =
        Command::new("unshare").args(["-m", "--propagation", "private", "sh", "-c", &script]).output_bounded().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(base.join("report.json")).unwrap()).expect("a report");
    assert_eq!(out.status.code(), Some(8), "{err}\n{rep:#}");
    assert_eq!(rep["outcome"], "passed_recording_incomplete");
    assert_eq!(rep["trace_complete"], true, "the run went on to its end: {rep:#}");
    let rec = &rep["recording"];
    assert!(rec["stopped_at_s"].as_f64().unwrap() > 0.0, "{rec:#}");
    assert!(rec["records_lost"].as_u64().unwrap() > 0, "{rec:#}");
    assert!(rec["error"].as_str().unwrap().contains("MiB free"), "{rec:#}");
    assert!(err.contains("RECORDING INCOMPLETE") || err.contains("recording stopped"), "{err}");
    // what was kept is a whole MCAP file: export reads it (its trace is shorter than the run's)
    let kept = base.join("kept");
    let ex = supervisor().args(["export"]).arg(&kept).arg("--csv").output_bounded().unwrap();
    assert_eq!(
        ex.status.code(),
        Some(1),
        "the kept recording differs from the run: {}",
        String::from_utf8_lossy(&ex.stdout)
    );
    assert_clean(&id, &rep);
    // the tmpfs went with its namespace; the folder under it is empty
    let _ = std::fs::remove_dir_all(&base);
}
