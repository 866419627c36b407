//! Exit codes of the supervisor and the mapping from errors to them.

use std::process::ExitCode;

/// The run passed (or the command succeeded).
pub const OK: u8 = 0;
/// `replay` (and `conform`): the comparison ran and found differences (a rule failed).
pub const REPLAY_DIFFERS: u8 = 1;
/// Bad configuration or command line: the message names the file, key and allowed range.
pub const CONFIG: u8 = 2;
/// The run ended as failed by the deadline policy (escalation to safe-stop).
pub const DEADLINE_FAILED: u8 = 3;
/// A peer process (plant or controller) was lost during the run.
pub const PEER_LOST: u8 = 4;
/// An internal error (IPC setup, I/O, a bug).
pub const INTERNAL: u8 = 5;
/// A peer broke the contract during the run (report.json `contract_violations` says how); the
/// rig was safe-stopped and stopped, the report written, the shared memory cleaned.
pub const CONTRACT_VIOLATION: u8 = 6;
/// The plant's drive reported a fault (a drive bridge: an axis error, a wrong axis state, an
/// axis gone silent, a bus error); the plant safe-stopped, the report names the axis.
pub const DRIVE_FAULT: u8 = 7;
/// The run passed, but its recording is incomplete: a write failed (a full disk, an I/O error)
/// and `run.mcap` stopped; report.json `recording` says from when and what was lost.
pub const RECORDING_INCOMPLETE: u8 = 8;
/// `test` / `check`: every case ran, and a criterion failed (the JUnit file says which).
pub const TEST_FAILED: u8 = 1;
/// `test` / `check`: a case could not run (no report: a bad scenario, a missing binary, a
/// plant that never came); an error of the suite, not a failure of the controller.
pub const TEST_ERROR: u8 = 9;
/// `test` / `check` / `test-merge`: nothing was checked — every criterion was skipped (the
/// modes asked for cannot measure them, or the stimulus was not applied), none failed, none
/// passed. As pytest's 5 ("no tests ran"); `--allow-all-skipped` makes it 0.
pub const NOTHING_CHECKED: u8 = 10;
/// Stopped by SIGINT/SIGTERM; the report was still written.
pub const INTERRUPTED: u8 = 130;

/// An error with the exit code it should produce.
#[derive(Debug)]
pub struct Failure {
    pub code: u8,
    pub error: anyhow::Error,
}

pub type Outcome = Result<u8, Failure>;

pub trait WithCode<T> {
    fn code(self, code: u8) -> Result<T, Failure>;
}

impl<T, E: Into<anyhow::Error>> WithCode<T> for Result<T, E> {
    fn code(self, code: u8) -> Result<T, Failure> {
        self.map_err(|e| Failure { code, error: e.into() })
    }
}

pub fn report(r: Outcome) -> ExitCode {
    match r {
        Ok(c) => ExitCode::from(c),
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

/// Every exit code of the supervisor, with its name: the README's table is checked against it
/// (`tests/tests/docs.rs`).
pub const ALL: [(u8, &str); 12] = [
    (OK, "OK"),
    (REPLAY_DIFFERS, "REPLAY_DIFFERS / TEST_FAILED"),
    (CONFIG, "CONFIG"),
    (DEADLINE_FAILED, "DEADLINE_FAILED"),
    (PEER_LOST, "PEER_LOST"),
    (INTERNAL, "INTERNAL"),
    (CONTRACT_VIOLATION, "CONTRACT_VIOLATION"),
    (DRIVE_FAULT, "DRIVE_FAULT"),
    (RECORDING_INCOMPLETE, "RECORDING_INCOMPLETE"),
    (TEST_ERROR, "TEST_ERROR"),
    (NOTHING_CHECKED, "NOTHING_CHECKED"),
    (INTERRUPTED, "INTERRUPTED"),
];

#[cfg(test)]
mod tests {
    /// The README's exit-code table lists exactly the codes the supervisor has.
    #[test]
    fn the_readme_table_lists_every_code_and_no_other() {
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
        let table = readme
            .split("## Exit codes")
            .nth(1)
            .expect("an exit-code section")
            .trim_start()
            .split("\n\n")
            .next()
            .unwrap();
        let mut listed: Vec<u8> =
            table.lines().filter_map(|l| l.strip_prefix("| ")?.split(" |").next()?.trim().parse().ok()).collect();
        listed.sort();
        let mut ours: Vec<u8> = super::ALL.iter().map(|c| c.0).collect();
        ours.sort();
        assert_eq!(listed, ours, "README.md's exit-code table against supervisor::exit::ALL");
    }
}
