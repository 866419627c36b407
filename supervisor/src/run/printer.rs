//! The supervisor's terminal output during a run, on a thread of its own. Writing to stderr
//! blocks when nobody reads it: a terminal paused with Ctrl-S, a pipe whose reader stopped. The
//! watch loop (and the set-up and teardown around it) must never wait for that, so every line
//! and the progress bar go through a bounded queue to the printer thread; a full queue drops
//! the line and counts it (the report and the run folder carry everything that matters). Off a
//! run (no printer started) a line goes straight to stderr, as any command's.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::OnceLock;
use std::time::Duration;

/// Lines the queue holds before it drops (a run prints a few dozen).
const QUEUE: usize = 256;

enum Msg {
    Line(String),
    /// The progress bar: length, position, message.
    Bar(u64, u64, String),
    BarDone,
    Flush(SyncSender<()>),
}

struct Printer {
    tx: SyncSender<Msg>,
    dropped: AtomicU64,
}

static PRINTER: OnceLock<Printer> = OnceLock::new();

/// Starts the printer thread (once per process; later calls do nothing).
pub fn start() {
    PRINTER.get_or_init(|| {
        let (tx, rx) = sync_channel(QUEUE);
        let spawned = std::thread::Builder::new().name("printer".into()).spawn(move || print_all(rx));
        if spawned.is_err() {
            // no thread: lines are dropped (counted) rather than written on the caller's
            eprintln!("supervisor: warning: no printer thread; terminal output of this run is dropped");
        }
        Printer { tx, dropped: AtomicU64::new(0) }
    });
}

fn print_all(rx: Receiver<Msg>) {
    let mut bar: Option<ProgressBar> = None;
    for m in rx {
        match m {
            Msg::Line(l) => match &bar {
                Some(b) => b.println(&l),
                None => eprintln!("{l}"),
            },
            Msg::Bar(len, pos, msg) => {
                let b = bar.get_or_insert_with(|| new_bar(len));
                b.set_position(pos);
                b.set_message(msg);
            }
            Msg::BarDone => {
                if let Some(b) = bar.take() {
                    b.finish_and_clear();
                }
            }
            Msg::Flush(ack) => {
                let _ = ack.send(());
            }
        }
    }
}

fn new_bar(len: u64) -> ProgressBar {
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} ticks  {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b
}

fn send(m: Msg) {
    match PRINTER.get() {
        Some(p) => {
            if p.tx.try_send(m).is_err() {
                p.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        None => {
            if let Msg::Line(l) = m {
                eprintln!("{l}");
            }
        }
    }
}

/// A line for stderr; never waits.
pub fn say(line: String) {
    send(Msg::Line(line));
}

/// The progress bar (a terminal only): `pos` of `len` ticks, with `msg`.
pub fn bar(len: u64, pos: u64, msg: String) {
    if std::io::stderr().is_terminal() {
        send(Msg::Bar(len, pos, msg));
    }
}

/// The bar is done (cleared).
pub fn bar_done() {
    send(Msg::BarDone);
}

/// Waits up to `within` for what is queued to be written; false if stderr did not take it.
pub fn flush(within: Duration) -> bool {
    let Some(p) = PRINTER.get() else { return true };
    // the children's last lines first (their pipes close as they exit)
    let until = std::time::Instant::now() + within;
    while FORWARDING.load(Ordering::Relaxed) > 0 && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(2));
    }
    let (ack, done) = sync_channel(1);
    if p.tx.try_send(Msg::Flush(ack)).is_err() {
        return false;
    }
    done.recv_timeout(until.saturating_duration_since(std::time::Instant::now())).is_ok()
}

/// Forwarders of a child's stderr still reading.
static FORWARDING: AtomicU64 = AtomicU64::new(0);

/// The last `error` line of each named child (off the tick path: a peer's stderr thread).
static LAST_ERRORS: std::sync::Mutex<Vec<(&'static str, String)>> = std::sync::Mutex::new(Vec::new());

/// The last `error: …` line `who` printed, once its stderr is read to its end (waits at most
/// `within` for the forwarders to finish: an exited child's pipe closes).
pub fn last_error(who: &str, within: Duration) -> Option<String> {
    let until = std::time::Instant::now() + within;
    while FORWARDING.load(Ordering::Relaxed) > 0 && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(2));
    }
    let m = LAST_ERRORS.lock().ok()?;
    m.iter().rev().find(|(w, _)| *w == who).map(|(_, l)| l.clone())
}

/// A child's stderr, line by line through the printer, on a thread of its own until the child
/// closes it.
pub fn forward(err: impl std::io::Read + Send + 'static) {
    forward_as(err, "")
}

/// [`forward`], keeping the last `error: …` line of the child `who` for [`last_error`] (a peer
/// that refused its configuration: its own words lead the supervisor's).
pub fn forward_as(err: impl std::io::Read + Send + 'static, who: &'static str) {
    use std::io::BufRead;
    FORWARDING.fetch_add(1, Ordering::Relaxed);
    let spawned = std::thread::Builder::new().name("child-stderr".into()).spawn(move || {
        for line in std::io::BufReader::new(err).lines() {
            match line {
                Ok(l) => {
                    if !who.is_empty() && l.contains("error: ") {
                        if let Ok(mut m) = LAST_ERRORS.lock() {
                            m.retain(|(w, _)| *w != who);
                            m.push((who, l.clone()));
                        }
                    }
                    say(l)
                }
                Err(_) => break,
            }
        }
        FORWARDING.fetch_sub(1, Ordering::Relaxed);
    });
    if spawned.is_err() {
        FORWARDING.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Lines dropped because the queue was full (stderr not read).
pub fn dropped() -> u64 {
    PRINTER.get().map_or(0, |p| p.dropped.load(Ordering::Relaxed))
}

/// `say!("…", args)`: a formatted line for stderr through the printer.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { $crate::run::printer::say(format!($($t)*)) };
}
