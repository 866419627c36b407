//! Every way a run can end ends it, with its report: SIGINT and SIGTERM while connecting, while
//! running, during a safe-stop and after a loss; an attached plant that leaves after a loss.
//! The timing of each phase is the Monitor's unit tests on a virtual clock; these tests are
//! about the wiring (signals reach the run, the report is written, nothing is left running).
//! The plant is attached (a plant-proc the test starts, as a drive bridge would be), so the
//! test can freeze or kill it at the moment it needs. (Each test's own safety net is a bounded
//! wait in Drop; nothing waits on time to synchronise.)

use std::io::BufReader;
use std::path::Path;
use std::process::{Child, ChildStderr, Command, Stdio};
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// A supervisor run whose stderr the test reads line by line.
struct Run {
    child: Child,
    err: BufReader<ChildStderr>,
    seen: String,
}

impl Run {
    fn start(id: &str, dir: &Path, extra: &[&str]) -> Run {
        let mut child = spawn_run(id, dir, extra);
        let err = stderr_of(&mut child);
        // the safety net that turns a hung supervisor (the bug these tests are about) into a
        // failed test instead of a hung suite: killed if still running after 120 s
        let pid = child.id();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs(120));
            if alive(u64::from(pid)) {
                // SAFETY: plain kill(2); the pid is our unreaped child while it is alive
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }
        });
        Run { child, err, seen: String::new() }
    }
    /// Reads stderr until a line contains `pat` (no sleeps: the supervisor says where it is).
    fn wait_for(&mut self, pat: &str) -> String {
        read_until(&mut self.err, pat, &mut self.seen)
    }
    fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }
    /// The run to its end: (exit code, report printed, stderr).
    fn finish(mut self) -> (i32, serde_json::Value, String) {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut self.err, &mut rest).unwrap();
        let mut stdout = String::new();
        std::io::Read::read_to_string(self.child.stdout.as_mut().unwrap(), &mut stdout).unwrap();
        let status = self.child.wait_bounded().unwrap();
        let rep = serde_json::from_str(&stdout).unwrap_or(serde_json::Value::Null);
        (status.code().unwrap_or(-1), rep, self.seen.clone() + &rest)
    }
}

/// An attached plant: plant-proc started on the run id, as a drive bridge would be.
struct Plant(Child);

impl Plant {
    /// plant-proc with `extra` (the settings the supervisor is told, which START compares).
    fn start(id: &str, extra: &[&str]) -> Plant {
        let c = Command::new(bin_dir().join("plant-proc"))
            .args(["--run-id", id, "--scenario", &scenario("u-shape.toml")])
            .args(extra)
            .stderr(Stdio::null())
            .spawn()
            .expect("plant-proc");
        Plant(c)
    }
    fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child
        unsafe { libc::kill(self.0.id() as i32, sig) };
    }
}

impl Drop for Plant {
    /// SIGTERM (and SIGCONT, if the test froze it): plant-proc ends on its own and removes its
    /// iceoryx2 resources (a SIGKILL would leave them to the next run's clean-up). Bounded: a
    /// plant that has not exited after 20 s is killed.
    fn drop(&mut self) {
        self.signal(libc::SIGTERM);
        self.signal(libc::SIGCONT);
        for _ in 0..2000 {
            if self.0.try_wait().ok().flatten().is_some() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn causes(rep: &serde_json::Value) -> Vec<String> {
    rep["run_end"]["causes"]
        .as_array()
        .map(|a| a.iter().map(|c| c["cause"].as_str().unwrap_or("?").to_string()).collect())
        .unwrap_or_default()
}

/// The report on stdout is the one in the run folder, and the run left nothing behind.
fn written_and_clean(id: &str, dir: &Path, rep: &serde_json::Value, stderr: &str) {
    assert!(!rep.is_null(), "no report on stdout: {stderr}");
    let on_disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report.json")).unwrap();
    assert_eq!(on_disk["outcome"], rep["outcome"]);
    assert_clean(id, rep);
}

#[test]
fn sigint_and_sigterm_while_connecting_end_with_a_report() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let id = run_id("cint");
        let dir = temp_dir("cint");
        // attached, and no plant ever comes: the supervisor waits for it (10 s by default)
        let mut run = Run::start(&id, &dir, &["--attach"]);
        run.wait_for("connecting");
        run.signal(sig);
        let (code, rep, stderr) = run.finish();
        assert_eq!(code, 130, "{stderr}");
        assert_eq!(rep["outcome"], "interrupted");
        assert_eq!(rep["run_end"]["ending"], "interrupted_connecting");
        assert_eq!(rep["timing"]["cycles"], 0);
        written_and_clean(&id, &dir, &rep, &stderr);
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn sigterm_while_running_stops_the_rig_with_its_report() {
    let id = run_id("tint");
    let dir = temp_dir("tint");
    let mut run = Run::start(&id, &dir, &["--miss-policy", "warn", "--plant-watchdog-ticks", "1000000"]);
    run.wait_for("started run");
    run.signal(libc::SIGTERM);
    let (code, rep, stderr) = run.finish();
    assert_eq!(code, 130, "{stderr}");
    assert_eq!(rep["outcome"], "interrupted");
    assert_eq!(causes(&rep), ["interrupted"]);
    assert_eq!(rep["run_end"]["ending"], "final", "the plant ended on STOP with its FINAL state");
    written_and_clean(&id, &dir, &rep, &stderr);
    let _ = std::fs::remove_dir_all(dir);
}

/// The hostile-bus hang: a loss (the controller killed), then the attached plant leaves while
/// the supervisor brings the rig down. The run ends by itself, with its report, naming the
/// first cause; for a plant that exits with SIGTERM (its node vanishes) and with SIGKILL (its
/// node is left dead).
#[test]
fn the_attached_plant_leaving_after_a_loss_ends_the_run() {
    for sig in [libc::SIGTERM, libc::SIGKILL] {
        let id = run_id("leave");
        let dir = temp_dir("leave");
        let plant = Plant::start(&id, &["--miss-policy", "warn", "--watchdog-ticks", "1000000"]);
        let mut run = Run::start(
            &id,
            &dir,
            &[
                "--attach",
                "--miss-policy",
                "warn",
                "--plant-watchdog-ticks",
                "1000000",
                "--inject",
                "at=0.5s kind=kill",
            ],
        );
        run.wait_for("controller lost");
        plant.signal(sig);
        let (code, rep, stderr) = run.finish();
        assert_eq!(code, 4, "{stderr}");
        assert_eq!(rep["outcome"], "peer_lost");
        assert_eq!(rep["loss"]["what"], "controller", "the first loss leads");
        let c = causes(&rep);
        assert_eq!(c.first().map(String::as_str), Some("controller_lost"), "{c:?}");
        drop(plant);
        written_and_clean(&id, &dir, &rep, &stderr);
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// SIGINT or SIGTERM during a safe-stop (after escalation, and after a loss) ends the run with
/// exit 130 and the report, which still names the cause that came first. The attached plant is
/// frozen at the safe-stop, so it can neither come to rest nor answer STOP: the run ends on the
/// supervisor's own bounds.
#[test]
fn a_signal_during_a_safe_stop_ends_the_run_with_its_cause_named() {
    let cases: [(&str, &[&str], &str, i32); 2] = [
        (
            "escalation",
            &["--miss-policy", "hold", "--escalate-after", "5", "--inject", "at=0.5s kind=stall for=30s"],
            "misses in a row",
            libc::SIGINT,
        ),
        ("after a loss", &["--miss-policy", "warn", "--inject", "at=0.5s kind=kill"], "controller lost", libc::SIGTERM),
    ];
    for (name, extra, says, sig) in cases {
        let id = run_id("ssint");
        let dir = temp_dir("ssint");
        let policy = extra.iter().skip_while(|a| **a != "--miss-policy").nth(1).copied().unwrap_or("hold");
        let plant = Plant::start(&id, &["--watchdog-ticks", "1000000", "--miss-policy", policy]);
        let mut args = vec!["--attach", "--plant-watchdog-ticks", "1000000"];
        args.extend_from_slice(extra);
        let mut run = Run::start(&id, &dir, &args);
        run.wait_for(says);
        plant.signal(libc::SIGSTOP);
        run.signal(sig);
        let (code, rep, stderr) = run.finish();
        assert_eq!(code, 130, "{name}: {stderr}");
        assert_eq!(rep["outcome"], "interrupted", "{name}");
        let c = causes(&rep);
        let first = if name == "escalation" { "deadline" } else { "controller_lost" };
        assert_eq!(c.first().map(String::as_str), Some(first), "{name}: {c:?}");
        assert!(c.iter().any(|x| x == "interrupted"), "{name}: {c:?}");
        drop(plant);
        written_and_clean(&id, &dir, &rep, &stderr);
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// A second signal ends the run at once: the report is still written (without plots).
#[test]
fn a_second_sigint_ends_at_once_with_what_is_known() {
    let id = run_id("twice");
    let dir = temp_dir("twice");
    let plant = Plant::start(&id, &["--miss-policy", "warn", "--watchdog-ticks", "1000000"]);
    let mut run = Run::start(&id, &dir, &["--attach", "--miss-policy", "warn", "--plant-watchdog-ticks", "1000000"]);
    run.wait_for("started run");
    // a plant that will not answer STOP: the first signal alone would wait for it
    plant.signal(libc::SIGSTOP);
    run.signal(libc::SIGINT);
    run.wait_for("interrupted: STOP sent");
    run.signal(libc::SIGINT);
    let (code, rep, stderr) = run.finish();
    assert_eq!(code, 130, "{stderr}");
    assert_eq!(rep["run_end"]["ending"], "second_interrupt");
    drop(plant);
    written_and_clean(&id, &dir, &rep, &stderr);
    let _ = std::fs::remove_dir_all(dir);
}
