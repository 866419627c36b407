//! A peer whose supervisor died before it asked to die with it, adopted by a subreaper (systemd,
//! tini, a CI runner) and not by pid 1, ends at once instead of waiting for a START that never
//! comes (issue 33). This test binary makes itself a subreaper (its own process: no other test
//! shares it) and plays the dead supervisor with a shell that starts the peer and exits.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// The tests here reap whatever this subreaper adopted: one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Starts `bin` from a shell that gives its own pid as the parent's and exits at once, and
/// returns the peer's pid (now our child: we are the subreaper).
fn orphan(bin: &str, id: &str) -> i32 {
    let script = format!(
        "WMR_PARENT_PID=$$ {} --run-id {id} --scenario {} --supervised >/dev/null 2>&1 & echo $!",
        bin_dir().join(bin).display(),
        scenario("u-shape.toml")
    );
    let o = Command::new("sh").args(["-c", &script]).stdin(Stdio::null()).output_bounded().unwrap();
    String::from_utf8_lossy(&o.stdout).trim().parse().expect("the peer's pid")
}

/// Reaps `pid` if it ends within `within`; kills it (and says so) if it does not.
fn ends_within(pid: i32, within: Duration) -> bool {
    let until = Instant::now() + within;
    loop {
        let mut st = 0;
        // SAFETY: waitpid on our own (adopted) child
        if unsafe { libc::waitpid(pid, &mut st, libc::WNOHANG) } == pid {
            return true;
        }
        if Instant::now() > until {
            // SAFETY: kill + waitpid on our own child
            unsafe {
                libc::kill(pid, libc::SIGKILL);
                libc::waitpid(pid, &mut st, 0);
            }
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_peer_adopted_by_a_subreaper_after_its_supervisor_died_ends_at_once() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // SAFETY: prctl on this process
    assert_eq!(unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) }, 0);
    for bin in ["plant-proc", "controller-proc"] {
        let id = run_id("reaper");
        let pid = orphan(bin, &id);
        // it would otherwise wait for START for as long as its ready timeout (minutes)
        assert!(ends_within(pid, Duration::from_secs(20)), "{bin} went on waiting for its dead supervisor");
        assert!(residue(&id).is_empty(), "{bin}: {:?}", residue(&id));
    }
}

/// The peers of `run_id` running now: (pid, binary name), from /proc.
fn peers_of(run_id: &str) -> Vec<(i32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).to_string()).collect();
        let name = args.first().and_then(|a| a.rsplit('/').next()).unwrap_or("").to_string();
        if (name == "plant-proc" || name == "controller-proc") && args.iter().any(|a| a == run_id) {
            out.push((pid, name));
        }
    }
    out
}

/// The supervisor SIGKILLed mid-run (real time): its peers get SIGTERM from the kernel
/// (PDEATHSIG), the controller ends at once and the plant once it has braked the robot to rest,
/// each with its documented exit code 0 — although the stderr they write to (the dead
/// supervisor's pipe) is gone: their last lines no longer end them by a panic (exit 101, or an
/// abort in release builds). This binary is the subreaper that reaps them; the times are printed
/// (the "lingering" peers were zombies that this VM's pid 1 reaps late), not asserted.
#[test]
fn peers_of_a_killed_supervisor_end_with_their_own_exit_codes() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // SAFETY: prctl on this process
    assert_eq!(unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) }, 0);
    let id = run_id("sk");
    let dir = temp_dir("sk");
    let mut sup = supervisor()
        .args(["run", "--run-id", &id, "--no-plots", "--escalate-after", "1000000", "--scenario"])
        .arg(scenario("u-shape.toml"))
        .arg("--out")
        .arg(dir.join("run"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    let peers = peers_of(&id);
    assert_eq!(peers.len(), 2, "{peers:?}");
    // the robot moving at speed: the supervisor's snapshot (report.partial.json, every second)
    // says the run is past t = 2 s (bounded: the run is 14 s)
    let partial = dir.join("run/report.partial.json");
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let t = std::fs::read(&partial)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v["last_t_s"].as_f64());
        if t.is_some_and(|t| t >= 2.0) {
            break;
        }
        assert!(Instant::now() < until, "the run never reached t = 2 s: {seen}");
        std::thread::sleep(Duration::from_millis(50));
    }
    let t0 = Instant::now();
    sup.kill().unwrap();
    sup.wait_bounded().unwrap();
    let mut left = peers.clone();
    while !left.is_empty() {
        let mut st = 0;
        // SAFETY: waitpid on the peers adopted by this subreaper, whichever ends first (they end
        // on PDEATHSIG's SIGTERM; a hung one fails the test runner's own limit)
        let pid = unsafe { libc::waitpid(-1, &mut st, 0) };
        assert!(pid > 0, "waitpid: {}", std::io::Error::last_os_error());
        let Some(i) = left.iter().position(|p| p.0 == pid) else { continue };
        let (_, name) = left.remove(i);
        let code = if libc::WIFEXITED(st) { libc::WEXITSTATUS(st) } else { -libc::WTERMSIG(st) };
        eprintln!(
            "{name} ended {:.0} ms after the supervisor's SIGKILL, exit {code}",
            t0.elapsed().as_secs_f64() * 1e3
        );
        assert_eq!(code, 0, "{name}: its documented exit code, not a panic on its closed stderr");
    }
    // the supervisor's own iceoryx2 files stay behind a SIGKILL (the next run of the id cleans
    // them as stale): swept here
    let _ = wmr_hil_tests::odrive::contract_clean(&id);
    let _ = std::fs::remove_dir_all(dir);
}
