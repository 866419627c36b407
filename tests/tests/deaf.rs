//! A supervisor nobody can make deaf (issue 33): held up for longer than its monitor's buffer
//! lasts, it reports its own overrun and never blames the plant; with a stderr nobody reads (a
//! terminal paused with Ctrl-S, a full pipe) the run still goes to its end and its report. (A
//! flooding controller is held to the endpoint's drain bound in contract's unit tests; a
//! subreaper in tests/tests/subreaper.rs.)

use std::io::Write;
use std::os::fd::{FromRawFd, OwnedFd};
use std::process::Stdio;
use std::time::Duration;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// The supervisor stopped (SIGSTOP) for 5 s mid-run at 1 kHz: its 4 096-state buffer
/// overflows. The lost states are the monitor's overrun; no contract violation is reported and
/// the run ends as it would have.
#[test]
fn a_stalled_monitor_reports_its_own_overrun_not_a_plant_gap() {
    let id = run_id("deafstall");
    let dir = temp_dir("deafstall");
    let mut sup = spawn_run(&id, &dir.join("run"), &[&["--duration", "8"][..], &NO_TIMING].concat());
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    let pid = sup.id() as i32;
    // SAFETY: signals to our own child
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    // the fault itself: a monitor held up for 5 s (longer than 4 096 ticks of 1 ms)
    std::thread::sleep(Duration::from_secs(5));
    // SAFETY: as above
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let out = sup.wait_with_output_bounded().unwrap();
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    let o = &rep["monitor"]["overruns"];
    assert!(o["events"].as_u64().unwrap_or(0) >= 1, "{:#}", rep["monitor"]);
    assert!(o["states_lost"].as_u64().unwrap_or(0) > 0, "{:#}", rep["monitor"]);
    assert_eq!(rep["contract_violations"], serde_json::json!([]), "the plant is not blamed");
    assert_ne!(rep["outcome"], "contract_violation");
    assert_eq!(rep["trace_complete"], false, "the lost states leave the trace incomplete");
    let text = supervisor().args(["report", "--no-plots"]).arg(dir.join("run")).output_bounded().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("MONITOR OVERRUN"), "the report says so");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let _ = std::fs::remove_dir_all(dir);
}

/// A pipe as stderr, filled to the brim once the run has started: every write to it blocks
/// from then on (a paused terminal). The run still ends, with its report on stdout.
#[test]
fn a_stderr_nobody_reads_holds_up_no_run() {
    let id = run_id("deafpipe");
    let dir = temp_dir("deafpipe");
    let mut fds = [0; 2];
    // SAFETY: pipe(2) into a local array; the fds are owned below
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: fresh fds from pipe(2), owned once each
    let (rd, wr) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    let mut sup = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--scenario", &scenario("u-shape.toml")])
        .args(["--duration", "4"])
        .args(NO_TIMING)
        .arg("--out")
        .arg(dir.join("run"))
        .stdout(Stdio::piped())
        .stderr(Stdio::from(wr.try_clone().unwrap()))
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(std::fs::File::from(rd));
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    // fill what is left of the pipe (blocking writes that fit: the shared file stays blocking)
    let mut w = std::fs::File::from(wr);
    let size = unsafe { libc::fcntl(fds[1], libc::F_GETPIPE_SZ) }.max(4096) as usize;
    let mut queued: libc::c_int = 0;
    // SAFETY: FIONREAD into a c_int we own
    unsafe { libc::ioctl(fds[0], libc::FIONREAD, &mut queued) };
    w.write_all(&vec![b'.'; size.saturating_sub(queued as usize)]).unwrap();
    // nobody reads `err` from here on; a supervisor blocked on it would never end: bounded
    let until = std::time::Instant::now() + Duration::from_secs(60);
    while sup.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > until {
            let _ = sup.kill();
            let _ = sup.wait();
            panic!("the supervisor hung on a stderr nobody reads");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = sup.wait_with_output_bounded().unwrap();
    drop(err);
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert_eq!(rep["outcome"], "passed", "{:#}", rep["run_end"]);
    assert_eq!(rep["trace_complete"], true);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let _ = std::fs::remove_dir_all(dir);
}
