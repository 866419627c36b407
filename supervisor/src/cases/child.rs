//! The processes a suite starts for a case: the case's own run (this executable again), waited
//! for no longer than the case's timeout, and in bench mode the suite's plant command. Every one
//! is ended the way the rig ends its peers — SIGTERM first, so that a supervisor writes its
//! report and a drive bridge idles its axes, SIGKILL only after a grace — and reaped on every
//! path.

use std::io::Read;
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// How long a process is given to end after SIGTERM before SIGKILL: a supervisor's safe-stop,
/// STOP and report, a bridge's idle confirmation.
pub const GRACE: Duration = Duration::from_secs(15);

/// How often a wait looks whether the child has ended.
const POLL: Duration = Duration::from_millis(20);

/// How a waited-for child ended.
#[derive(Debug)]
pub struct Ended {
    pub status: Option<ExitStatus>,
    /// It ran past its limit and was stopped.
    pub timed_out: bool,
    pub stdout: Vec<u8>,
}

/// Waits until `until` for `child` to end on its own (None: it has not).
fn wait_until(child: &mut Child, until: Instant) -> Option<ExitStatus> {
    loop {
        match child.try_wait() {
            Ok(Some(st)) => return Some(st),
            Ok(None) if Instant::now() < until => std::thread::sleep(POLL),
            // still running past the limit, or no longer ours to wait on
            _ => return None,
        }
    }
}

/// SIGTERM, up to [`GRACE`] to end, then SIGKILL; reaped in every case.
pub fn stop(child: &mut Child) -> Option<ExitStatus> {
    if let Ok(Some(st)) = child.try_wait() {
        return Some(st);
    }
    if let Ok(pid) = i32::try_from(child.id()) {
        // SAFETY: kill(2) on our own child's pid, not yet reaped (try_wait above)
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }
    if let Some(st) = wait_until(child, Instant::now() + GRACE) {
        return Some(st);
    }
    let _ = child.kill();
    child.wait().ok()
}

/// Waits for `child` (its stdout piped) at most `limit`, collecting its stdout; past the limit
/// it is stopped ([`stop`]).
pub fn wait_bounded(mut child: Child, limit: Duration) -> Ended {
    let reader = child.stdout.take().map(|mut out| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = out.read_to_end(&mut buf);
            buf
        })
    });
    let (status, timed_out) = match wait_until(&mut child, Instant::now() + limit) {
        Some(st) => (Some(st), false),
        None => (stop(&mut child), true),
    };
    // the pipe closes when the child (and whatever inherited it) is gone
    let stdout = reader.and_then(|r| r.join().ok()).unwrap_or_default();
    Ended { status, timed_out, stdout }
}
