//! `report.partial.json`: what is known of a run while it goes, replaced atomically (written
//! beside, then renamed over) every [`PERIOD_MS`] by a thread of its own, so that a supervisor
//! that dies (SIGKILL, OOM, power) leaves a folder that says which run it was, how far it got and
//! when its supervisor was last alive. `report.json` replaces it at the end of a run.
//!
//! The monitor only `try_send`s a snapshot: a slow or full disk delays the file, never the
//! monitor.

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

pub const FILE: &str = "report.partial.json";
/// How often the monitor offers a snapshot [ms].
pub const PERIOD_MS: u64 = 1000;

/// What the monitor knows at one moment.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// Always true: this is not the run's report.
    pub partial: bool,
    pub run_id: String,
    pub controller: String,
    /// "lockstep" or "real-time".
    pub timing_mode: &'static str,
    pub ticks_planned: u64,
    pub t0_ns: u64,
    /// When this snapshot was taken: wall clock [ms since the Unix epoch] and CLOCK_MONOTONIC [ns].
    pub updated_unix_ms: u64,
    pub updated_mono_ns: u64,
    pub supervisor_pid: u32,
    pub plant_pid: Option<u32>,
    pub controller_pid: Option<u32>,
    /// The newest valid state: its tick, time and the plant's running totals.
    pub last_tick: Option<u64>,
    pub last_t_s: Option<f64>,
    pub misses_total: u64,
    pub rejected_total: u64,
    pub safe_stop: bool,
    /// Messages that broke the contract so far.
    pub violating_messages: u64,
    /// The recording, and the bound on what a cut of it loses (its flush period).
    pub recording: &'static str,
    pub recording_flush_period_ms: u64,
}

/// The writer thread.
pub struct Partial {
    tx: Option<SyncSender<Snapshot>>,
    handle: Option<JoinHandle<()>>,
    path: PathBuf,
}

impl Partial {
    /// Starts writing `report.partial.json` in `dir`.
    pub fn start(dir: &Path) -> std::io::Result<Partial> {
        let path = dir.join(FILE);
        let (tx, rx) = sync_channel::<Snapshot>(1);
        let p = path.clone();
        let handle = std::thread::Builder::new().name("partial-report".into()).spawn(move || {
            contract::rt::set_normal();
            let mut warned = false;
            for s in rx {
                if let Err(e) = write_atomically(&p, &s) {
                    if !warned {
                        crate::say!("supervisor: warning: {}: {e}", p.display());
                        warned = true;
                    }
                }
            }
        })?;
        Ok(Partial { tx: Some(tx), handle: Some(handle), path })
    }

    /// Hands a snapshot over; one still being written wins (never blocks).
    pub fn offer(&self, s: Snapshot) {
        if let Some(tx) = &self.tx {
            let _ = tx.try_send(s);
        }
    }

    /// Stops the thread after its last write.
    pub fn finish(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }

    /// The run's report is written: the partial one goes.
    pub fn remove(mut self) {
        self.finish();
        let _ = std::fs::remove_file(&self.path);
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        self.finish();
    }
}

/// Writes `v` as JSON to `path` so that a reader sees the old file or the new one, never half of
/// one: to `path.tmp`, synced, then renamed over `path`.
pub fn write_atomically(path: &Path, v: &impl Serialize) -> std::io::Result<()> {
    use std::io::Write;
    let tmp = path.with_extension("json.tmp");
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(&serde_json::to_vec_pretty(v).map_err(std::io::Error::other)?)?;
    f.sync_data()?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(tick: u64) -> Snapshot {
        Snapshot {
            partial: true,
            run_id: "r".into(),
            controller: "fpp-nftsmc".into(),
            timing_mode: "real-time",
            ticks_planned: 100,
            t0_ns: 1,
            updated_unix_ms: 2,
            updated_mono_ns: 3,
            supervisor_pid: 4,
            plant_pid: None,
            controller_pid: Some(5),
            last_tick: Some(tick),
            last_t_s: Some(tick as f64 * 1e-3),
            misses_total: 0,
            rejected_total: 0,
            safe_stop: false,
            violating_messages: 0,
            recording: "run.mcap",
            recording_flush_period_ms: 250,
        }
    }

    #[test]
    fn the_file_holds_the_last_snapshot_and_goes_with_the_report() {
        let dir = std::env::temp_dir().join(format!("wmr-partial-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut p = Partial::start(&dir).unwrap();
        p.offer(snap(7));
        p.finish();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(FILE)).unwrap()).unwrap();
        assert_eq!((v["partial"].as_bool(), v["last_tick"].as_u64()), (Some(true), Some(7)));
        assert!(!dir.join("report.partial.json.tmp").exists(), "renamed, not left beside");
        p.remove();
        assert!(!dir.join(FILE).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
