//! A peer's lines to stderr through a writer that never panics. `eprintln!` panics when stderr
//! is gone (EPIPE: the supervisor that read the peers' stderr died), and a peer's last line then
//! ended it by a panic (exit 101, or an abort in release builds) instead of its documented exit
//! code. [`say!`](crate::say) writes the line and, when that fails, counts it
//! ([`failed_writes`]) and goes on: the process keeps its exit code.

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};

static FAILED: AtomicU64 = AtomicU64::new(0);

/// Writes one line to stderr; a failed write is counted, never a panic.
pub fn line(args: std::fmt::Arguments) {
    let mut e = std::io::stderr().lock();
    if writeln!(e, "{args}").is_err() {
        FAILED.fetch_add(1, Ordering::Relaxed);
    }
}

/// Lines that could not be written (stderr closed).
pub fn failed_writes() -> u64 {
    FAILED.load(Ordering::Relaxed)
}

/// `say!("…", args)`: [`line`] of the formatted text.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { $crate::log::line(format_args!($($t)*)) };
}

#[cfg(test)]
mod tests {
    /// With stderr closed (as after the supervisor's death), a line is counted, not a panic.
    #[test]
    fn a_line_to_a_closed_stderr_is_counted_not_a_panic() {
        // SAFETY: this test's own process: fd 2 duplicated, closed, then put back
        let saved = unsafe { libc::dup(2) };
        let mut fds = [0; 2];
        // SAFETY: a pipe whose read end is closed at once: a write to it is EPIPE
        unsafe {
            assert_eq!(libc::pipe(fds.as_mut_ptr()), 0);
            libc::close(fds[0]);
            libc::dup2(fds[1], 2);
            libc::signal(libc::SIGPIPE, libc::SIG_IGN);
        }
        let before = super::failed_writes();
        crate::say!("a line nobody reads {}", 1);
        let after = super::failed_writes();
        // SAFETY: stderr back as it was
        unsafe {
            libc::dup2(saved, 2);
            libc::close(saved);
            libc::close(fds[1]);
        }
        assert_eq!(after, before + 1);
    }
}
