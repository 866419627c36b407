//! The settings agreed, not assumed: what the supervisor expects each peer to run (from its own
//! scenario, with its command line's overrides), compared with what each peer states in its
//! status ([`contract::Settings`]) before START. A difference refuses START (exit 2) naming
//! each setting and both values; a peer that states nothing is run and reported unverified.

use common::control::ControllerKind;
use common::scenario::Scenario;
use contract::{stated, Settings};

/// What the supervisor expects of the plant and of the controller.
#[derive(Debug, Clone, Copy)]
pub struct Expected {
    pub plant: Settings,
    pub controller: Settings,
}

/// From the scenario the supervisor runs (its overrides resolved into it) and its controller.
pub fn expected(scn: &Scenario, controller: ControllerKind) -> Expected {
    let cfg = peer::plant_config(scn);
    Expected {
        plant: peer::settings::plant(scn, &cfg, scn.initial.pose, None),
        controller: peer::settings::controller(scn, controller.id()),
    }
}

fn hex(d: &[u8; 32]) -> String {
    d.iter().take(8).map(|b| format!("{b:02x}")).collect::<String>() + "…"
}

fn policy(p: u32) -> &'static str {
    match p {
        1 => "warn",
        2 => "hold",
        3 => "zero",
        _ => "?",
    }
}

fn controller_name(id: u32) -> String {
    ControllerKind::from_id(id).map_or(format!("controller_id {id}"), |k| k.name().to_string())
}

/// Each setting both state and on which they differ: "deadline: the plant runs 400 µs, the
/// supervisor 500 µs".
pub fn differences(who: &str, exp: &Settings, got: &Settings) -> Vec<String> {
    let both = exp.stated & got.stated;
    let mut d = Vec::new();
    let mut diff = |bit: u32, name: &str, theirs: String, ours: String| {
        if both & bit != 0 && theirs != ours {
            d.push(format!("{name}: the {who} runs {theirs}, the supervisor {ours}"));
        }
    };
    diff(
        stated::SCENARIO,
        "scenario model (sha256 of robot, nominal, trajectory, disturbances, gains)",
        hex(&got.scenario_sha256),
        hex(&exp.scenario_sha256),
    );
    diff(stated::STEP, "step h", format!("{} µs", got.h_ns as f64 / 1e3), format!("{} µs", exp.h_ns as f64 / 1e3));
    diff(
        stated::DEADLINE,
        "deadline D",
        format!("{} µs", got.deadline_ns as f64 / 1e3),
        format!("{} µs", exp.deadline_ns as f64 / 1e3),
    );
    diff(
        stated::WATCHDOG,
        "plant watchdog",
        format!("{} ticks", got.watchdog_ticks),
        format!("{} ticks", exp.watchdog_ticks),
    );
    diff(stated::MISS_POLICY, "miss policy", policy(got.miss_policy).into(), policy(exp.miss_policy).into());
    diff(stated::INITIAL, "initial pose", format!("{:?}", got.initial_pose), format!("{:?}", exp.initial_pose));
    diff(stated::CONTROLLER, "controller", controller_name(got.controller_id), controller_name(exp.controller_id));
    d
}

/// What a peer said it ran, for the report (`peer_settings`).
pub fn view(s: &Settings) -> serde_json::Value {
    if s.stated == 0 {
        return serde_json::json!({ "stated": false });
    }
    let has = |b: u32| s.stated & b != 0;
    let fw_len = s.firmware.iter().position(|&b| b == 0).unwrap_or(s.firmware.len());
    serde_json::json!({
        "stated": true,
        "scenario_sha256": has(stated::SCENARIO).then(|| s.scenario_sha256.iter().map(|b| format!("{b:02x}")).collect::<String>()),
        "step_us": has(stated::STEP).then_some(s.h_ns as f64 / 1e3),
        "deadline_us": has(stated::DEADLINE).then_some(s.deadline_ns as f64 / 1e3),
        "plant_watchdog_ticks": has(stated::WATCHDOG).then_some(s.watchdog_ticks),
        "miss_policy": has(stated::MISS_POLICY).then(|| policy(s.miss_policy)),
        "initial": has(stated::INITIAL).then_some(s.initial_pose),
        "controller": has(stated::CONTROLLER).then(|| controller_name(s.controller_id)),
        "firmware": has(stated::FIRMWARE).then(|| String::from_utf8_lossy(&s.firmware[..fw_len]).to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scn() -> Scenario {
        Scenario::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/u-shape.toml"))).unwrap()
    }

    #[test]
    fn the_same_scenario_agrees_and_each_difference_is_named_with_both_values() {
        let e = expected(&scn(), ControllerKind::FppNftsmc);
        assert!(differences("plant", &e.plant, &e.plant).is_empty());
        let mut other = scn();
        other.rig.deadline_us = Some(400);
        other.robot.m_kg = 18.0;
        let got = expected(&other, ControllerKind::Smc);
        let d = differences("plant", &e.plant, &got.plant);
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(d.iter().any(|x| x == "deadline D: the plant runs 400 µs, the supervisor 500 µs"), "{d:?}");
        assert!(d.iter().any(|x| x.starts_with("scenario model")), "{d:?}");
        let d = differences("controller", &e.controller, &got.controller);
        assert!(d.iter().any(|x| x == "controller: the controller runs smc, the supervisor fpp-nftsmc"), "{d:?}");
    }

    #[test]
    fn a_peer_that_states_nothing_is_not_refused() {
        let e = expected(&scn(), ControllerKind::FppNftsmc);
        assert!(differences("plant", &e.plant, &Settings::default()).is_empty());
        assert_eq!(view(&Settings::default())["stated"], false);
    }
}
