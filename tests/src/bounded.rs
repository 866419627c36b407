//! A command's output with a bound: no test waits for ever on a process of the rig.
//!
//! `Command::output` waits until the child exits and both its pipes close. A rig that hangs
//! (a deadlock, a peer that never exits) then holds the test, and the whole CI run, until CI's
//! own limit kills it with nothing said. [`Bounded::output_bounded`] waits at most
//! [`LIMIT`]; past it, it writes every thread's stack of the child and of its descendants (with
//! gdb, where installed), kills them and fails the test with what the child printed so far.
//! The limit is a safety net far above any test's run, never a timing check.

use std::io::Read;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// How long one command of a test may run (the longest, a suite or a bench, takes under a
/// minute here); WMR_TEST_COMMAND_LIMIT_S overrides it.
pub const LIMIT: Duration = Duration::from_secs(600);

fn limit() -> Duration {
    std::env::var("WMR_TEST_COMMAND_LIMIT_S").ok().and_then(|s| s.parse().ok()).map_or(LIMIT, Duration::from_secs)
}

/// `output()` with a bound.
pub trait Bounded {
    /// As [`Command::output`] (stdin closed, stdout and stderr captured), but a child
    /// still running after the limit is reported with its stacks, killed, and the test fails.
    fn output_bounded(&mut self) -> std::io::Result<Output> {
        self.output_within(limit())
    }
    /// [`Bounded::output_bounded`] with the limit given.
    fn output_within(&mut self, limit: Duration) -> std::io::Result<Output>;
}

impl Bounded for Command {
    fn output_within(&mut self, limit: Duration) -> std::io::Result<Output> {
        let child = self.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
        wait_with_output_within(child, limit)
    }
}

/// `wait()` and `wait_with_output()` of a spawned child, with the same bound.
pub trait BoundedChild {
    fn wait_bounded(&mut self) -> std::io::Result<ExitStatus>;
    fn wait_with_output_bounded(self) -> std::io::Result<Output>;
}

impl BoundedChild for Child {
    fn wait_bounded(&mut self) -> std::io::Result<ExitStatus> {
        let until = Instant::now() + limit();
        loop {
            if let Some(st) = self.try_wait()? {
                return Ok(st);
            }
            if Instant::now() >= until {
                let stacks = stacks_of(self.id());
                kill_tree(self);
                panic!("pid {} still ran after {:?}: killed.\n--- stacks ---\n{stacks}", self.id(), limit());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn wait_with_output_bounded(self) -> std::io::Result<Output> {
        wait_with_output_within(self, limit())
    }
}

fn wait_with_output_within(mut child: Child, limit: Duration) -> std::io::Result<Output> {
    let out = reader(child.stdout.take());
    let err = reader(child.stderr.take());
    let until = Instant::now() + limit;
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        if Instant::now() >= until {
            let stacks = stacks_of(child.id());
            kill_tree(&mut child);
            let err = err.join().unwrap_or_default();
            panic!(
                "pid {} still ran after {:?}: killed.\n--- its stderr ---\n{}\n--- stacks ---\n{stacks}",
                child.id(),
                limit,
                String::from_utf8_lossy(&err)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // a descendant that holds a pipe open keeps its reader going: bounded as well
    let rest = until.saturating_duration_since(Instant::now()).max(Duration::from_secs(5));
    let stdout = join_within(out, rest, "stdout");
    let stderr = join_within(err, rest, "stderr");
    Ok(Output { status, stdout, stderr })
}

fn reader(pipe: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut buf = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut buf);
        }
        buf
    })
}

fn join_within(h: std::thread::JoinHandle<Vec<u8>>, within: Duration, what: &str) -> Vec<u8> {
    let until = Instant::now() + within;
    while !h.is_finished() {
        assert!(
            Instant::now() < until,
            "the child exited but its {what} stayed open for {within:?} (a process it started still holds it)"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    h.join().unwrap_or_default()
}

/// The pids of `pid`'s descendants, read from /proc (children before grandchildren).
pub fn descendants(pid: u32) -> Vec<u32> {
    let mut all = Vec::new();
    let mut frontier = vec![pid];
    while let Some(p) = frontier.pop() {
        let kids: Vec<u32> = std::fs::read_dir(format!("/proc/{p}/task"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
            .flat_map(|s| s.split_whitespace().filter_map(|w| w.parse().ok()).collect::<Vec<u32>>())
            .collect();
        all.extend(&kids);
        frontier.extend(kids);
    }
    all
}

/// Every thread's stack of `pid` and its descendants, by gdb (or why not).
fn stacks_of(pid: u32) -> String {
    let mut text = String::new();
    for p in std::iter::once(pid).chain(descendants(pid)) {
        let cmdline = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        text.push_str(&format!("=== pid {p}: {cmdline}\n"));
        let gdb = Command::new("timeout")
            .args(["30", "gdb", "-p", &p.to_string(), "-batch", "-ex", "thread apply all bt"])
            .stdin(Stdio::null())
            .output();
        match gdb {
            Ok(o) => text.push_str(&String::from_utf8_lossy(&o.stdout)),
            Err(e) => text.push_str(&format!("(no stacks: {e})\n")),
        }
    }
    text
}

fn kill_tree(child: &mut Child) {
    for p in descendants(child.id()) {
        // SAFETY: kill(2) on a process this test started (or one it started).
        unsafe { libc::kill(p as i32, libc::SIGKILL) };
    }
    let _ = child.kill();
    let _ = child.wait();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A command past its limit fails the test, naming itself, instead of holding it.
    #[test]
    fn a_command_past_its_limit_is_killed_and_fails() {
        let r = std::panic::catch_unwind(|| Command::new("sleep").arg("60").output_within(Duration::from_millis(200)));
        let msg = r.expect_err("must fail");
        let msg = msg.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("still ran after") && msg.contains("sleep 60"), "{msg}");
    }

    #[test]
    fn a_command_within_its_limit_gives_its_output() {
        let o = Command::new("sh").args(["-c", "echo out; echo err >&2; exit 3"]).output_bounded().unwrap();
        assert_eq!((o.status.code(), &o.stdout[..], &o.stderr[..]), (Some(3), &b"out\n"[..], &b"err\n"[..]));
    }
}
