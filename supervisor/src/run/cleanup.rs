//! Leaving nothing behind: stale iceoryx2 resources of dead runs are removed at start, and every
//! file of this run's prefix in /dev/shm and /tmp/iceoryx2 is removed at the end, whatever the
//! exit path. A run's prefix is `wmr_<run id>_` (run ids have no `_`), so a prefix names exactly
//! one run.

use contract::ipc;
use contract::names as contract_names;
use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

use contract::ipc::{IOX_ROOT, SHM};

/// Run ids that have files in /dev/shm or under /tmp/iceoryx2.
pub fn runs_with_files() -> BTreeSet<String> {
    let mut ids = BTreeSet::new();
    let mut scan = |dir: &Path| {
        if let Ok(rd) = fs::read_dir(dir) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if let Some(rest) = name.strip_prefix("wmr_") {
                    if let Some((id, _)) = rest.split_once('_') {
                        ids.insert(id.to_string());
                    }
                }
            }
        }
    };
    scan(Path::new(SHM));
    scan(&Path::new(IOX_ROOT).join("services"));
    scan(&Path::new(IOX_ROOT).join("nodes"));
    ids
}

/// A run younger than this is never judged dead: it may be setting up (files before nodes).
const MIN_AGE_S: u64 = 10;

/// Seconds since the newest of run `id`'s files in /dev/shm was modified.
fn age_s(id: &str) -> u64 {
    let prefix = contract_names::prefix(id);
    let newest = fs::read_dir(SHM)
        .map(|rd| {
            rd.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .filter_map(|e| e.metadata().ok()?.modified().ok())
                .max()
        })
        .ok()
        .flatten();
    newest.and_then(|t| t.elapsed().ok()).map_or(u64::MAX, |d| d.as_secs())
}

/// Removes the resources of every other run whose nodes are all dead (none alive, none being set
/// up) and whose files are at least 10 s old. Returns the run ids cleaned.
pub fn clean_dead_runs(except: &str) -> Vec<String> {
    let mut cleaned = Vec::new();
    for id in runs_with_files() {
        if id == except || contract_names::validate_run_id(&id).is_err() || age_s(&id) < MIN_AGE_S {
            continue;
        }
        let all_dead = ipc::list_nodes(&id).map(|v| v.iter().all(|(_, dead)| *dead)).unwrap_or(false);
        if all_dead {
            let _ = ipc::clean_dead_nodes(&id);
            remove_prefix_files(&id);
            cleaned.push(id);
        }
    }
    cleaned
}

pub use contract::ipc::remove_prefix_files;

/// Waits up to `within` until no node of run `id` is alive (dead ones are cleaned); false if one
/// still is. The supervisor's own nodes are gone by then: what is left is an attached peer's.
pub fn wait_nodes_gone(id: &str, within: std::time::Duration) -> bool {
    let until = std::time::Instant::now() + within;
    loop {
        // a node listed but unreadable ("?": being set up or torn down) is not a live peer here
        let alive = ipc::list_nodes(id).map_or(0, |v| v.iter().filter(|(n, dead)| !dead && n != "?").count());
        if alive == 0 {
            return true;
        }
        if std::time::Instant::now() >= until {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Files of run `id` that still exist (for the report and the tests).
pub fn residue(id: &str) -> Vec<String> {
    let prefix = contract_names::prefix(id);
    let mut out = Vec::new();
    let mut walk = |dir: &Path, depth: usize| {
        fn go(dir: &Path, depth: usize, prefix: &str, out: &mut Vec<String>) {
            if let Ok(rd) = fs::read_dir(dir) {
                for e in rd.flatten() {
                    let p = e.path();
                    if p.is_dir() && depth > 0 {
                        go(&p, depth - 1, prefix, out);
                    } else if e.file_name().to_string_lossy().starts_with(prefix) {
                        out.push(p.display().to_string());
                    }
                }
            }
        }
        go(dir, depth, &prefix, &mut out);
    };
    walk(Path::new(SHM), 0);
    walk(Path::new(IOX_ROOT), 2);
    out
}
