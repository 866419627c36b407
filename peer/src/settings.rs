//! What a peer states it runs ([`contract::Settings`], in every status): the scenario's model
//! digest, the timing, the plant's watchdog, miss policy and initial pose, the controller's id,
//! a bridge's firmware. The supervisor computes the same from its own scenario
//! ([`scenario_digest`] is the one definition) and refuses START on a difference.

use common::scenario::Scenario;
use contract::endpoint::{MissPolicy, PlantConfig};
use contract::{stated, Settings};
use sha2::{Digest, Sha256};

/// SHA-256 of the scenario's model: the scenario as parsed, without what is stated on its own
/// or overridden per run (the run's length, the initial pose, the `[rig]` table, the scheduled
/// injections) and without its name and description. Two files that parse to the same model
/// have the same digest, however they are written.
pub fn scenario_digest(scn: &Scenario) -> [u8; 32] {
    let mut m = scn.clone();
    m.name.clear();
    m.description.clear();
    m.sim.duration_s = 0.0;
    m.initial.pose = [0.0; 3];
    m.rig = Default::default();
    m.inject.clear();
    let bytes = serde_json::to_vec(&m).unwrap_or_default();
    Sha256::digest(&bytes).into()
}

/// The miss policy's number in [`Settings::miss_policy`].
pub fn miss_policy_code(p: MissPolicy) -> u32 {
    match p {
        MissPolicy::Warn => 1,
        MissPolicy::Hold => 2,
        MissPolicy::Zero => 3,
    }
}

/// A plant's settings: what its endpoint runs (`cfg`), the scenario's model, the initial pose
/// it starts from (`initial`: the scenario's, or its own override), and a bridge's firmware.
pub fn plant(scn: &Scenario, cfg: &PlantConfig, initial: [f64; 3], firmware: Option<&str>) -> Settings {
    let mut s = Settings {
        scenario_sha256: scenario_digest(scn),
        h_ns: cfg.h_ns,
        deadline_ns: cfg.deadline_ns,
        watchdog_ticks: cfg.watchdog_ticks,
        initial_pose: initial,
        miss_policy: miss_policy_code(cfg.miss_policy),
        stated: stated::SCENARIO
            | stated::STEP
            | stated::DEADLINE
            | stated::WATCHDOG
            | stated::INITIAL
            | stated::MISS_POLICY,
        ..Default::default()
    };
    if let Some(fw) = firmware {
        let n = fw.len().min(s.firmware.len());
        s.firmware[..n].copy_from_slice(&fw.as_bytes()[..n]);
        s.stated |= stated::FIRMWARE;
    }
    s
}

/// A controller's settings: the scenario's model, the period and its id (the deadline is the
/// plant's: a controller answers as soon as it can).
pub fn controller(scn: &Scenario, controller_id: u32) -> Settings {
    Settings {
        scenario_sha256: scenario_digest(scn),
        h_ns: (scn.sim.step_s * 1e9).round() as u64,
        controller_id,
        stated: stated::SCENARIO | stated::STEP | stated::CONTROLLER,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scn() -> Scenario {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/u-shape.toml");
        Scenario::load(std::path::Path::new(p)).unwrap()
    }

    #[test]
    fn the_digest_ignores_what_is_stated_on_its_own_and_sees_the_model() {
        let a = scn();
        let mut b = a.clone();
        b.sim.duration_s = 2.0;
        b.initial.pose = [1.4, 1.4, 0.0];
        b.rig.escalate_after = 50;
        b.name = "other".into();
        assert_eq!(scenario_digest(&a), scenario_digest(&b));
        b.robot.m_kg += 1.0;
        assert_ne!(scenario_digest(&a), scenario_digest(&b), "a heavier robot is another model");
    }
}
