//! Service names, run ids and the per-run iceoryx2 prefix that isolates runs from each other.

use thiserror::Error;

/// Service names, all below the run's own iceoryx2 prefix.
pub mod service {
    pub const STATE: &str = "wmr/state";
    pub const STATE_EVENT: &str = "wmr/state/event";
    pub const TORQUE: &str = "wmr/torque";
    pub const TORQUE_EVENT: &str = "wmr/torque/event";
    pub const COMMAND: &str = "wmr/command";
    pub const COMMAND_EVENT: &str = "wmr/command/event";
    pub const STATUS_PLANT: &str = "wmr/status/plant";
    pub const STATUS_CONTROLLER: &str = "wmr/status/controller";
    pub const STATUS_SUPERVISOR: &str = "wmr/status/supervisor";
    /// Live injection requests, `supervisor inject` → the run's supervisor.
    pub const INJECT: &str = "wmr/inject";
    /// Drive telemetry, a plant-side peer → the supervisor (optional: only a drive bridge
    /// publishes it).
    pub const DRIVE: &str = "wmr/drive";
}

/// Node names of the three roles.
pub mod node_name {
    pub const PLANT: &str = "plant";
    pub const CONTROLLER: &str = "controller";
    pub const SUPERVISOR: &str = "supervisor";
}

/// Buffer of the supervisor's state and torque subscribers: it polls every millisecond and must
/// not lose a sample to overflow even when it is descheduled for a while (4 s at 1 kHz).
pub const MONITOR_BUFFER: usize = 4096;

/// Buffer of the plant's torque subscriber and of every command subscriber.
pub const PLANT_TORQUE_BUFFER: usize = 16;
pub const COMMAND_BUFFER: usize = 16;

#[derive(Debug, Error, PartialEq, Eq)]
#[error("run id `{0}`: expected 1–40 characters of A-Z a-z 0-9 -")]
pub struct BadRunId(pub String);

/// A run id: 1–40 characters of [A-Za-z0-9-]. It names the run's iceoryx2 prefix `wmr_<id>_`;
/// no `_` inside, so the prefix of one run is never the start of another's.
pub fn validate_run_id(id: &str) -> Result<(), BadRunId> {
    if !id.is_empty() && id.len() <= 40 && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
        Ok(())
    } else {
        Err(BadRunId(id.to_string()))
    }
}

/// The iceoryx2 file prefix of a run: every shared-memory file and every node and service of the
/// run carries it, so runs never see each other, and cleaning up a run is removing its prefix.
pub fn prefix(run_id: &str) -> String {
    format!("wmr_{run_id}_")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids() {
        assert!(validate_run_id("t-1x").is_ok());
        assert!(validate_run_id("a_b").is_err());
        assert!(validate_run_id("").is_err());
        assert!(validate_run_id("a/b").is_err());
        assert!(validate_run_id(&"x".repeat(41)).is_err());
        assert_eq!(prefix("abc"), "wmr_abc_");
    }
}
