//! A peer's refusal of its configuration, left where the supervisor looks.
//!
//! A peer the supervisor spawns refuses a bad configuration with exit 2, and the supervisor sees
//! the exit code. A peer started by hand (`run --attach`, a drive bridge; `conform`) exits
//! before the supervisor ever sees it, and the supervisor could only time out waiting for it
//! ("lost peer", exit 4). So a peer that refuses its configuration for a run id also leaves one
//! small file in the run's namespace, `/dev/shm/wmr_<run id>_refusal_<role>`: its program name,
//! then its own words. The supervisor, waiting for the peer, reads it and ends with exit 2 in
//! those words. The file is the run's (its prefix), so the end of the run sweeps it; a peer
//! that starts on the run id removes its role's old one first.
//!
//! Untrusted input for the reader: at most [`MAX_BYTES`] are read, control characters are
//! dropped, and nothing in it sizes or indexes anything.

use std::io::Read;
use std::path::PathBuf;

/// The most bytes of a refusal written or read.
pub const MAX_BYTES: usize = 2000;

/// The roles a refusal can be of.
pub const ROLES: [&str; 2] = ["plant", "controller"];

fn path(run_id: &str, role: &str) -> Option<PathBuf> {
    crate::names::validate_run_id(run_id).ok()?;
    ROLES
        .contains(&role)
        .then(|| PathBuf::from(crate::ipc::SHM).join(format!("{}refusal_{role}", crate::names::prefix(run_id))))
}

/// Removes `role`'s refusal of run `run_id`, if there is one (a peer starting on the run id).
pub fn clear(run_id: &str, role: &str) {
    if let Some(p) = path(run_id, role) {
        let _ = std::fs::remove_file(p);
    }
}

/// Leaves `program`'s refusal `text` for run `run_id` (written whole: a temporary file
/// renamed over it).
pub fn write(run_id: &str, role: &str, program: &str, text: &str) -> std::io::Result<()> {
    let p = path(run_id, role).ok_or_else(|| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
    let mut body = format!("{program}\n{text}");
    if body.len() > MAX_BYTES {
        let mut cut = MAX_BYTES;
        while !body.is_char_boundary(cut) {
            cut -= 1;
        }
        body.truncate(cut);
    }
    let tmp = p.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, body)?;
    std::fs::rename(&tmp, &p)
}

/// A refusal found for run `run_id`: (program, its words), read as untrusted input.
pub fn read(run_id: &str) -> Option<(String, String)> {
    ROLES.iter().find_map(|role| {
        let mut buf = Vec::new();
        std::fs::File::open(path(run_id, role)?).ok()?.take(MAX_BYTES as u64).read_to_end(&mut buf).ok()?;
        let text: String = String::from_utf8_lossy(&buf).chars().filter(|c| !c.is_control() || *c == '\n').collect();
        let (program, words) = text.split_once('\n').unwrap_or(("a peer", &text));
        let program: String = program.chars().take(40).collect();
        Some((program, words.trim().replace('\n', " ")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_is_written_read_back_and_cleared() {
        let id = format!("refusaltest{}", std::process::id());
        assert_eq!(read(&id), None);
        write(&id, "plant", "drive-bridge", "bridge.toml: drive.gear_ratio = -1: must be > 0").unwrap();
        assert_eq!(read(&id), Some(("drive-bridge".into(), "bridge.toml: drive.gear_ratio = -1: must be > 0".into())));
        clear(&id, "plant");
        assert_eq!(read(&id), None);
    }

    /// What another process left is read within bounds: long texts cut, control characters
    /// (a terminal's escapes) dropped; a bad run id or role names no file.
    #[test]
    fn a_refusal_is_read_as_untrusted_input() {
        let id = format!("refusalbad{}", std::process::id());
        let p = path(&id, "controller").unwrap();
        let mut junk = b"evil\x1b[2J\n".to_vec();
        junk.extend(std::iter::repeat_n(b'x', 10 * MAX_BYTES));
        std::fs::write(&p, &junk).unwrap();
        let (program, words) = read(&id).unwrap();
        assert_eq!(program, "evil[2J");
        assert!(words.len() < MAX_BYTES && words.chars().all(|c| c == 'x'), "{}", words.len());
        std::fs::remove_file(&p).unwrap();
        assert!(write("bad/id", "plant", "x", "y").is_err());
        assert!(write(&id, "supervisor", "x", "y").is_err());
    }
}
