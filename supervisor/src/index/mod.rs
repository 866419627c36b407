//! The run index: every run, suite and case verdict, registered in one SQLite database
//! (`runs/index.sqlite` by default, `WMR_RUN_INDEX` elsewhere, empty: none) so that what a run
//! measured outlives the next one. This module opens it (WAL, a bounded busy wait, foreign keys)
//! and brings its schema to this build's version by migrations, one transaction each; a database
//! from a newer build is refused by name, never rewritten. [`record`] writes, [`query`] reads.
//! Readers (`supervisor runs`, the trends) open it read-only ([`open_reader`]): they never
//! migrate it and never take its write lock, so a newer build's `runs` cannot lock an older rig
//! out of registering; an index of another schema version is refused with what to do.
//!
//! The index lives on a local disk: WAL needs shared memory between its users, which NFS does
//! not give (a Slurm job sets `WMR_RUN_INDEX=` empty: docs/cluster.md).
//!
//! Two rigs writing at once: WAL lets readers and one writer go together; a second writer waits
//! for the first (busy timeout) and each registration is one IMMEDIATE transaction, so nothing
//! is lost and no half of a suite is ever visible.

pub mod query;
pub mod record;

use anyhow::{bail, Context, Result};
use rusqlite::Connection;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The schema each version adds, in order: the database's `user_version` is how many are applied.
pub(crate) const MIGRATIONS: &[&str] = &[
    // 1: runs with their key metrics, suites with their case runs and every criterion
    "CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        run_id TEXT NOT NULL,
        folder TEXT NOT NULL,
        started_unix_s REAL NOT NULL,
        build TEXT NOT NULL,
        dirty INTEGER NOT NULL,
        host TEXT NOT NULL,
        scenario TEXT NOT NULL,
        controller TEXT NOT NULL,
        mode TEXT NOT NULL,
        outcome TEXT NOT NULL,
        exit_code INTEGER NOT NULL
     );
     CREATE INDEX runs_by_time ON runs(started_unix_s);
     CREATE TABLE run_metrics (
        run INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        name TEXT NOT NULL,
        value REAL,
        PRIMARY KEY (run, name)
     );
     CREATE TABLE suites (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        file TEXT NOT NULL,
        folder TEXT NOT NULL,
        started_unix_s REAL NOT NULL,
        build TEXT NOT NULL,
        dirty INTEGER NOT NULL,
        host TEXT NOT NULL,
        passed INTEGER NOT NULL,
        failed INTEGER NOT NULL,
        skipped INTEGER NOT NULL,
        errors INTEGER NOT NULL,
        exit_code INTEGER NOT NULL
     );
     CREATE TABLE case_runs (
        id INTEGER PRIMARY KEY,
        suite INTEGER NOT NULL REFERENCES suites(id) ON DELETE CASCADE,
        case_name TEXT NOT NULL,
        mode TEXT NOT NULL,
        folder TEXT NOT NULL,
        verdict TEXT NOT NULL,
        error TEXT,
        time_s REAL NOT NULL
     );
     CREATE INDEX case_runs_by_case ON case_runs(case_name, mode);
     CREATE TABLE criteria (
        case_run INTEGER NOT NULL REFERENCES case_runs(id) ON DELETE CASCADE,
        pos INTEGER NOT NULL,
        name TEXT NOT NULL,
        verdict TEXT NOT NULL,
        measured TEXT NOT NULL,
        value REAL,
        limit_text TEXT NOT NULL,
        bound_min REAL,
        bound_max REAL,
        why TEXT NOT NULL,
        PRIMARY KEY (case_run, pos)
     );
     CREATE INDEX criteria_by_name ON criteria(name);",
    // 2: a stable id and a direction per criterion (the trends' key, and which way is worse);
    // one row per run folder (a folder registered twice kept once: its first row)
    "ALTER TABLE criteria ADD COLUMN criterion_id TEXT NOT NULL DEFAULT '';
     ALTER TABLE criteria ADD COLUMN direction TEXT NOT NULL DEFAULT 'inside';
     UPDATE criteria SET criterion_id = name;
     UPDATE criteria SET direction = 'outside' WHERE name LIKE '% never %';
     CREATE INDEX criteria_by_id ON criteria(criterion_id);
     DELETE FROM runs WHERE id NOT IN (SELECT min(id) FROM runs GROUP BY folder);
     CREATE UNIQUE INDEX runs_by_folder ON runs(folder);",
];

/// The schema version this build writes and reads.
pub const SCHEMA_VERSION: i64 = MIGRATIONS.len() as i64;

/// The index a command uses: `WMR_RUN_INDEX` (empty: none), else `runs/index.sqlite`.
pub fn default_path() -> Option<PathBuf> {
    match std::env::var_os("WMR_RUN_INDEX") {
        Some(p) if p.is_empty() => None,
        Some(p) => Some(PathBuf::from(p)),
        None => Some(PathBuf::from("runs/index.sqlite")),
    }
}

/// Registers the run folder `dir` (its report.json) in the default index unless it is there
/// already (`supervisor report` on a recovered folder); a failure is said, never fatal.
pub fn register_run_folder(dir: &Path) {
    let Some(path) = default_path() else { return };
    let go = || -> Result<bool> {
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json"))?)?;
        let mut c = open(&path)?;
        // a folder is registered once (UNIQUE(folder)): a `report` of it again changes nothing
        Ok(record::run(&mut c, dir, &report, &build())?.is_some())
    };
    if let Err(e) = go() {
        crate::say!("supervisor: the run is not in the index {}: {e:#}", path.display());
    }
}

/// Opens (creating it and its folder if need be) and migrates the index at `path`.
pub fn open(path: &Path) -> Result<Connection> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut c = Connection::open(path).with_context(|| format!("opening the run index {}", path.display()))?;
    // a writer waits this long for another (two rigs finishing at once), then fails by name
    c.busy_timeout(Duration::from_secs(10))?;
    set_wal(&c).with_context(|| format!("{}: WAL", path.display()))?;
    c.pragma_update(None, "foreign_keys", true)?;
    migrate(&mut c).with_context(|| format!("the run index {}", path.display()))?;
    Ok(c)
}

/// WAL mode, asked again while another connection holds the new file's lock: SQLite answers the
/// journal-mode change "database is locked" at once, without its busy handler, when waiting could
/// deadlock (two writers opening a new index at once: CI saw it once in the writers test).
/// Bounded by the busy timeout.
fn set_wal(c: &Connection) -> rusqlite::Result<()> {
    let until = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        match c.pragma_update(None, "journal_mode", "WAL") {
            Err(rusqlite::Error::SqliteFailure(e, _))
                if e.code == rusqlite::ErrorCode::DatabaseBusy && std::time::Instant::now() < until =>
            {
                std::thread::sleep(Duration::from_millis(5));
            }
            r => return r,
        }
    }
}

/// Opens an index for reading only: a missing file is an error naming it (never created), and
/// one of another schema version is refused (never migrated: a reader takes no write lock).
pub fn open_reader(path: &Path) -> Result<Connection> {
    if !path.exists() {
        bail!("no run index at {} (a run or suite writes it; WMR_RUN_INDEX names another)", path.display());
    }
    let c = Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
        .with_context(|| format!("opening the run index {} to read", path.display()))?;
    c.busy_timeout(Duration::from_secs(10))?;
    let v: i64 = c.pragma_query_value(None, "user_version", |r| r.get(0))?;
    if v < SCHEMA_VERSION {
        bail!(
            "the run index {} is schema version {v}, older than this build's ({SCHEMA_VERSION}): a run or suite of this build brings it up to date (a reader never writes it)",
            path.display()
        );
    }
    if v > SCHEMA_VERSION {
        bail!("the run index {} is schema version {v}, newer than this build's ({SCHEMA_VERSION}): use a newer supervisor", path.display());
    }
    Ok(c)
}

/// Applies the migrations above the database's version, each in its own IMMEDIATE transaction
/// (two processes opening a new index at once: the second finds the first's work done).
pub fn migrate(c: &mut Connection) -> Result<()> {
    loop {
        let tx = c.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let v: i64 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
        if v > SCHEMA_VERSION {
            bail!("schema version {v} is newer than this build's ({SCHEMA_VERSION}): use a newer supervisor");
        }
        if v == SCHEMA_VERSION {
            return Ok(());
        }
        let sql = MIGRATIONS[usize::try_from(v).context("a negative schema version")?];
        tx.execute_batch(sql).with_context(|| format!("migrating from schema version {v}"))?;
        tx.pragma_update(None, "user_version", v + 1)?;
        tx.commit()?;
    }
}

/// Which build wrote a record, and whether its tree had uncommitted changes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Build {
    pub name: String,
    pub dirty: bool,
}

/// The build this supervisor is: `WMR_BUILD` if set (a CI build number), else what `git describe`
/// said when it was compiled (build.rs), else the crate's version.
pub fn build() -> Build {
    if let Ok(b) = std::env::var("WMR_BUILD") {
        if !b.is_empty() {
            return Build { name: b, dirty: false };
        }
    }
    let described = env!("WMR_GIT_DESCRIBE");
    if described.is_empty() {
        return Build { name: concat!("v", env!("CARGO_PKG_VERSION")).to_string(), dirty: false };
    }
    match described.strip_suffix("-dirty") {
        Some(clean) => Build { name: clean.to_string(), dirty: true },
        None => Build { name: described.to_string(), dirty: false },
    }
}

/// This machine's name (the kernel's), or "?" where it cannot be read.
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map_or_else(|_| "?".into(), |h| h.trim().to_string())
}

/// Now as seconds since the Unix epoch.
pub fn now_unix_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests;
