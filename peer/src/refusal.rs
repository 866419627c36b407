//! A peer's refusal of its configuration for the supervisor to find
//! ([`contract::refusal`]): [`note`] the run id and role as soon as the arguments are parsed
//! (an old refusal of this role goes), [`report`] the error from `main` when it is a bad
//! configuration (exit 2).

use std::sync::OnceLock;

static RUN: OnceLock<(String, &'static str, &'static str)> = OnceLock::new();

/// This process is `program`, the run's `role` ("plant" or "controller"), on run `run_id`.
pub fn note(run_id: &str, role: &'static str, program: &'static str) {
    // a run id that names no run (refused as such later) has nowhere to leave a refusal
    if contract::names::validate_run_id(run_id).is_err() {
        return;
    }
    contract::refusal::clear(run_id, role);
    let _ = RUN.set((run_id.to_string(), role, program));
}

/// With exit code `code` 2 (a refused configuration), leaves `text` for the supervisor; a
/// failure to write it is said, never fatal (the exit code still says it).
pub fn report(code: u8, text: &str) {
    if code != 2 {
        return;
    }
    if let Some((run, role, program)) = RUN.get() {
        if let Err(e) = contract::refusal::write(run, role, program, text) {
            crate::say!("{program}: the refusal could not be left for the supervisor ({e})");
        }
    }
}
