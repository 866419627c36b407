//! What every peer process of the rig (plant-proc, controller-proc, drive-bridge) does around
//! its endpoint, written once: the run arguments they share, the stop flag, the scenario's
//! `[rig.rt]` table and miss policy as the contract's, the real-time set-up before READY, the
//! lines a peer prints of what it refused, and its exit code.
//!
//! This is the one place where `common` (the scenario, the controllers' event bits) and
//! `contract` (the endpoints) meet: they never import each other, so what both describe is
//! plain data mapped here, field by field.

pub mod log;
pub mod refusal;
pub mod settings;

use common::scenario::{MissPolicy, RtConfig};
use contract::check::ViolationLog;
use contract::endpoint;
use contract::rt::{self, RtApplied, RtProfile};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The arguments every peer takes (flattened into its own).
#[derive(clap::Args, Debug, Clone)]
pub struct PeerArgs {
    /// Run id: the iceoryx2 namespace of this run.
    #[arg(long)]
    pub run_id: String,
    #[arg(long)]
    pub scenario: PathBuf,
    /// Apply the real-time profile of the scenario's [rig.rt] table.
    #[arg(long)]
    pub rt: bool,
    /// Started by the supervisor: exit when it dies.
    #[arg(long)]
    pub supervised: bool,
}

/// What can go wrong before the endpoint runs.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    #[error("installing the SIGINT/SIGTERM handler")]
    Signal(#[from] ctrlc::Error),
}

/// The stop flag: SIGINT and SIGTERM set it, the endpoint's loop reads it.
pub fn stop_flag() -> Result<Arc<AtomicBool>, StartupError> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))?;
    Ok(stop)
}

/// With `--supervised`, asks to be sent SIGTERM when the supervisor dies; false if it is
/// already gone (the process should exit at once).
pub fn follow_parent(a: &PeerArgs) -> bool {
    !a.supervised || rt::die_with_parent()
}

/// The scenario's `[rig.rt]` table as the contract's profile (`enabled` from the scenario or
/// `--rt`).
pub fn rt_profile(c: &RtConfig, enabled: bool) -> RtProfile {
    let RtConfig {
        enabled: _,
        plant_priority,
        controller_priority,
        supervisor_priority,
        plant_cpu,
        controller_cpu,
        dma_latency_zero,
        timer_slack_ns,
    } = *c;
    RtProfile {
        enabled,
        plant_priority,
        controller_priority,
        supervisor_priority,
        plant_cpu,
        controller_cpu,
        dma_latency_zero,
        timer_slack_ns,
    }
}

/// The scenario's miss policy as the plant endpoint's.
pub fn miss_policy(p: MissPolicy) -> endpoint::MissPolicy {
    match p {
        MissPolicy::Warn => endpoint::MissPolicy::Warn,
        MissPolicy::Hold => endpoint::MissPolicy::Hold,
        MissPolicy::Zero => endpoint::MissPolicy::Zero,
    }
}

/// Which of the profile's loops this process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loop {
    Plant,
    Controller,
}

/// The real-time set-up of `which` loop before READY (nothing of it may fall into the START
/// lead): SCHED_FIFO, affinity, mlockall and the rest of the profile, each refusal a warning on
/// stderr as `NAME: warning: …` (the process runs on without it), and a prefaulted stack.
pub fn apply_rt(name: &str, profile: &RtProfile, which: Loop) -> RtApplied {
    let (priority, cpu) = match which {
        Loop::Plant => (profile.plant_priority, profile.plant_cpu),
        Loop::Controller => (profile.controller_priority, profile.controller_cpu),
    };
    let applied = rt::apply(profile, priority, cpu);
    for w in &applied.warnings {
        say!("{name}: warning: {w}");
    }
    rt::prefault_stack(128 * 1024);
    applied
}

/// One stderr line per class of message a peer refused.
pub fn print_violations(name: &str, log: &ViolationLog) {
    for (v, e) in log.iter() {
        let tick = e.first_tick.map_or(String::new(), |k| format!(", first at tick {k}"));
        say!("{name}: refused from a peer: {} ×{}{tick} ({})", v.name(), e.count, v.rule());
    }
}

/// One stderr line on how the plant let go of the robot: how long a stop braked, and whether
/// it was at rest when torque went to zero (a stop whose bound cut it short says so).
pub fn print_stop(name: &str, h_s: f64, s: &contract::endpoint::Summary) {
    let rest = if s.at_rest_at_end { "at rest" } else { "still moving (the braking's bound was reached)" };
    match s.stop {
        Some(b) => {
            let braked_s = (b.final_tick - b.from_tick + s.brake_after_final_ticks) as f64 * h_s;
            say!(
                "{name}: stop at tick {}: braked {braked_s:.3} s (FINAL at tick {}), {rest} at zero torque",
                b.from_tick,
                b.final_tick
            );
        }
        None if s.brake_after_final_ticks > 0 => say!(
            "{name}: the run ended moving: braked {:.3} s after FINAL, {rest} at zero torque",
            s.brake_after_final_ticks as f64 * h_s
        ),
        None => {}
    }
}

/// The plant endpoint's settings as the scenario gives them, on the clock (no lockstep, no
/// spin): a drive bridge runs these, and the supervisor expects them of a plant.
pub fn plant_config(scn: &common::scenario::Scenario) -> endpoint::PlantConfig {
    let h_s = scn.sim.step_s;
    endpoint::PlantConfig {
        h_ns: (h_s * 1e9).round() as u64,
        h_s,
        deadline_ns: scn.deadline_ns(),
        max_torque_nm: scn.rig.max_torque_nm,
        miss_policy: miss_policy(scn.rig.miss_policy),
        watchdog_ticks: scn.rig.plant_watchdog_ticks,
        lockstep: false,
        lockstep_timeout_ns: contract::timing::LOCKSTEP_TORQUE_TIMEOUT_NS,
        spin_ns: 0,
    }
}

/// The documented exit code of a peer for an error (README, "Exit codes"): 2 a bad
/// configuration, 6 a contract-version mismatch, 5 anything else.
pub fn exit_code(e: &(dyn std::error::Error + 'static)) -> u8 {
    contract::ipc::child_exit_code::<common::ConfigError>(e)
}

/// The controllers' event bits (`common::control::flags`) as the contract's torque flags.
pub fn torque_flags(f: u32) -> u32 {
    use common::control::flags as cf;
    use contract::torque_flags as tf;
    [
        (cf::CLAMP_X, tf::CLAMP_X),
        (cf::CLAMP_Y, tf::CLAMP_Y),
        (cf::NONFINITE_INPUT, tf::NONFINITE_INPUT),
        (cf::NONFINITE_INTERNAL, tf::NONFINITE_INTERNAL),
    ]
    .iter()
    .filter(|(c, _)| f & c != 0)
    .fold(0, |acc, (_, t)| acc | t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_controller_flag_maps_to_its_torque_flag_and_nothing_else() {
        use common::control::flags as cf;
        use contract::torque_flags as tf;
        for (c, t) in [
            (cf::CLAMP_X, tf::CLAMP_X),
            (cf::CLAMP_Y, tf::CLAMP_Y),
            (cf::NONFINITE_INPUT, tf::NONFINITE_INPUT),
            (cf::NONFINITE_INTERNAL, tf::NONFINITE_INTERNAL),
        ] {
            assert_eq!(torque_flags(c), t);
        }
        assert_eq!(torque_flags(0), 0);
        assert_eq!(torque_flags(u32::MAX) & !tf::KNOWN, 0, "no bit outside the contract's");
    }

    #[test]
    fn the_profile_keeps_every_field_of_the_scenario() {
        let c = RtConfig {
            enabled: false,
            plant_priority: 81,
            controller_priority: 71,
            supervisor_priority: 61,
            plant_cpu: Some(1),
            controller_cpu: Some(0),
            dma_latency_zero: true,
            timer_slack_ns: 7,
        };
        let p = rt_profile(&c, true);
        assert!(p.enabled);
        assert_eq!((p.plant_priority, p.controller_priority, p.supervisor_priority), (81, 71, 61));
        assert_eq!((p.plant_cpu, p.controller_cpu, p.dma_latency_zero, p.timer_slack_ns), (Some(1), Some(0), true, 7));
    }

    /// The defaults are written twice (the scenario format's and the contract's; neither crate
    /// depends on the other): a scenario without `[rig.rt]` asks for exactly the contract's
    /// profile, so changing one side alone fails here.
    #[test]
    fn the_scenario_s_default_profile_is_the_contract_s() {
        for enabled in [false, true] {
            assert_eq!(rt_profile(&RtConfig::default(), enabled), RtProfile { enabled, ..RtProfile::default() });
        }
    }

    #[test]
    fn each_miss_policy_maps_to_its_namesake() {
        assert_eq!(miss_policy(MissPolicy::Warn), endpoint::MissPolicy::Warn);
        assert_eq!(miss_policy(MissPolicy::Hold), endpoint::MissPolicy::Hold);
        assert_eq!(miss_policy(MissPolicy::Zero), endpoint::MissPolicy::Zero);
    }
}
