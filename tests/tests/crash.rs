//! The supervisor itself killed (SIGKILL: what an OOM kill, a panic in a release build or a
//! power cut does to it) at points of a run: before START, mid-run at a pseudo-random instant,
//! during safe-stop, and while it writes the report. Each time: its children end (they follow
//! their parent), the folder is readable by the project's tools (`supervisor report` rebuilds
//! report.json, `export` reads it) and by an independent MCAP reader (Python's `mcap`) up to
//! the recording's stated bound, and the next run on the same run id leaves nothing in shared
//! memory. The figures (ticks recovered, ms lost) are printed for the record, never asserted.

use std::io::BufRead;
use std::path::Path;
use std::process::Command;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

fn mono_ns() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// A pseudo-random number in [0, n) that differs between test processes (no sleeps decide
/// anything here: this only picks the instant of the kill).
fn pick(n: u64, salt: u64) -> u64 {
    let mut x = (std::process::id() as u64) ^ (salt.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x % n.max(1)
}

/// Waits (bounded: 10 s, a hang detector) until `pid` is gone.
fn gone(pid: u64) -> bool {
    for _ in 0..1000 {
        if !alive(pid) {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    false
}

/// The processes whose command line names run `id` (the rig's children carry `--run-id ID`).
fn peers_of(id: &str) -> Vec<u64> {
    let me = std::process::id() as u64;
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u64>().ok())
        .filter(|pid| *pid != me && alive(*pid))
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| c.split(|b| *b == 0).any(|w| w == id.as_bytes()))
                .unwrap_or(false)
        })
        .collect()
}

/// The states an independent reader (Python's `mcap` stream reader) finds in `run.mcap` before
/// the cut.
fn python_states(mcap: &Path) -> u64 {
    let script = r#"
import sys
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message
topics, n = {}, 0
try:
    for r in StreamReader(open(sys.argv[1], "rb"), skip_magic=False).records:
        if isinstance(r, Channel):
            topics[r.id] = r.topic
        elif isinstance(r, Message) and topics.get(r.channel_id) == "/wmr/state":
            n += 1
except Exception as e:
    print("cut:", type(e).__name__, e, file=sys.stderr)
print(n)
"#;
    let out = Command::new("python3").args(["-c", script]).arg(mcap).output_bounded().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().parse().expect("a count")
}

/// One trial: a 6 s real-time run killed when its stderr says `at` (plus `extra_ms` of run, for
/// a mid-run instant), then every check.
fn trial(tag: &str, at: &str, extra_ms: u64, args: &[&str]) {
    let id = run_id(tag);
    let dir = temp_dir(tag).join("run");
    let mut extra = vec!["--duration", "6", "--plant-watchdog-ticks", "1000000000", "--miss-policy", "warn"];
    extra.extend_from_slice(args);
    let mut sup = spawn_run(&id, &dir, &extra);
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    let mut pids = Vec::new();
    let mut line = read_until(&mut err, at, &mut seen);
    if !line.contains("started run") && at != "connecting" {
        // the pids were said on an earlier line
        line = seen.lines().find(|l| l.contains("started run")).unwrap_or("").to_string();
    }
    for w in ["plant pid ", "controller pid "] {
        if let Some(p) = line.split(w).nth(1).and_then(|r| r.split([',', ' ', '\n']).next()?.parse::<u64>().ok()) {
            pids.push(p);
        }
    }
    if extra_ms > 0 {
        std::thread::sleep(std::time::Duration::from_millis(extra_ms));
    }
    let killed_ns = mono_ns();
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(sup.id() as i32, libc::SIGKILL) };
    sup.wait_bounded().unwrap();
    let rest: Vec<String> = err.lines().map_while(Result::ok).collect();
    // every child of the run, whether it had said its pid or not (killed while connecting)
    pids.extend(peers_of(&id));
    for p in &pids {
        assert!(gone(*p), "{tag}: child {p} outlived its supervisor");
    }
    if at == "connecting" {
        // killed before START: nothing was recorded; the folder holds the resolved scenario
        assert!(!dir.join("report.json").exists(), "{tag}");
    } else {
        // the project's tools read the folder
        let out = supervisor().args(["report", "--no-plots"]).arg(&dir).output_bounded().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{tag}: report: {text}{}", String::from_utf8_lossy(&out.stderr));
        let rep: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
        if rep["recovered"] == true {
            assert!(text.contains("ENDED WITHOUT ITS SUPERVISOR"), "{tag}: {text}");
            assert_eq!(rep["outcome"], "supervisor_lost");
            let ours = rep["recording"]["states"].as_u64().unwrap();
            let python = python_states(&dir.join("run.mcap"));
            assert_eq!(ours, python, "{tag}: the project's reader and Python's disagree");
            let newest = rep["recording"]["newest_state_published_ns"].as_u64().unwrap();
            let lost_ms = killed_ns.saturating_sub(newest) as f64 / 1e6;
            eprintln!("{tag}: recovered {} ticks, {ours} states, lost {lost_ms:.0} ms before the kill", rep["cycles"]);
        } else {
            // killed after report.json was in place: a finished report
            assert!(rep["outcome"].is_string() && rep["recovered"].is_null(), "{tag}: {rep:#}");
        }
        let ex = supervisor().args(["export"]).arg(&dir).arg("--csv").output_bounded().unwrap();
        assert!(ex.status.code().is_some_and(|c| c <= 1), "{tag}: export: {}", String::from_utf8_lossy(&ex.stderr));
    }
    // the next run on the same id cleans the dead run's shared memory, and leaves none itself
    let (code, rep, stderr) =
        run_rig(&id, &["--scenario", &scenario("u-shape.toml"), "--lockstep", "--duration", "0.2"]);
    assert_eq!(code, 0, "{tag}: the next run: {stderr}\n{rest:?}\nits report: {rep:#}");
    assert_clean(&id, &rep);
}

#[test]
fn a_supervisor_killed_before_start_leaves_no_child_and_no_shared_memory() {
    trial("k-connect", "connecting", 0, &[]);
}

#[test]
fn a_supervisor_killed_mid_run_leaves_a_folder_the_tools_and_pythons_mcap_read() {
    for salt in 0..3 {
        trial("k-mid", "started run", 500 + pick(4000, salt), &[]);
    }
}

#[test]
fn a_supervisor_killed_during_safe_stop_leaves_a_readable_folder() {
    trial("k-safe", "SAFE_STOP commanded", pick(300, 7), &["--inject", "at=2s kind=kill"]);
}

#[test]
fn a_supervisor_killed_while_writing_its_report_leaves_one_report_or_the_other() {
    trial("k-write", ": writing ", 0, &[]);
}
