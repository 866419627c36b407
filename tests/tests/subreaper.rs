//! A peer whose supervisor died before it asked to die with it, adopted by a subreaper (systemd,
//! tini, a CI runner) and not by pid 1, ends at once instead of waiting for a START that never
//! comes (issue 33). This test binary makes itself a subreaper (its own process: no other test
//! shares it) and plays the dead supervisor with a shell that starts the peer and exits.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use wmr_hil_tests::*;

/// Starts `bin` from a shell that gives its own pid as the parent's and exits at once, and
/// returns the peer's pid (now our child: we are the subreaper).
fn orphan(bin: &str, id: &str) -> i32 {
    let script = format!(
        "WMR_PARENT_PID=$$ {} --run-id {id} --scenario {} --supervised >/dev/null 2>&1 & echo $!",
        bin_dir().join(bin).display(),
        scenario("u-shape.toml")
    );
    let o = Command::new("sh").args(["-c", &script]).stdin(Stdio::null()).output().unwrap();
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
