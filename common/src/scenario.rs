//! Scenario files (TOML): everything a run needs — duration and step, initial pose, robot and
//! nominal parameters, trajectory, disturbances, controller gains and rig settings. SPEC values
//! are the defaults where a key is absent; unknown keys are errors. Format: docs/scenario-format.md.

use crate::control::ControllerGains;
use crate::disturbance::Disturbance;
use crate::error::{Checker, ConfigError};
use crate::params::{NominalOverrides, RobotParams};
use crate::trajectory::TrajectoryConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `[sim]`: time base shared by plant and controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Run length [s].
    pub duration_s: f64,
    /// Controller and plant sample period h [s] (SPEC: 1 ms).
    #[serde(default = "default_step")]
    pub step_s: f64,
    /// RK4 sub-steps per sample (the torque is held over all of them).
    #[serde(default = "default_substeps")]
    pub plant_substeps: u32,
}

fn default_step() -> f64 {
    1e-3
}
fn default_substeps() -> u32 {
    1
}

/// `[initial]`: the robot starts at rest at this pose of T.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// [X_m, Y_m, theta_rad] of T.
    pub pose: [f64; 3],
}

/// What the plant does with a tick whose torque missed its deadline (or was rejected).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MissPolicy {
    /// Count only: the plant applies the last good torque and the supervisor never escalates.
    Warn,
    /// Apply the last good torque again; escalate to safe-stop after `escalate_after` misses in a row.
    #[default]
    Hold,
    /// Apply zero torque; escalate likewise.
    Zero,
}

impl MissPolicy {
    pub fn parse(s: &str) -> Result<MissPolicy, String> {
        match s {
            "warn" => Ok(MissPolicy::Warn),
            "hold" => Ok(MissPolicy::Hold),
            "zero" => Ok(MissPolicy::Zero),
            o => Err(format!("miss policy `{o}`: expected warn, hold or zero")),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            MissPolicy::Warn => "warn",
            MissPolicy::Hold => "hold",
            MissPolicy::Zero => "zero",
        }
    }
}

/// `[rig]`: settings of the three-process rig (ignored by `simulate`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigConfig {
    /// Deadline D after the tick's nominal time by which τ_k must reach the plant [µs];
    /// `None` means h/2.
    pub deadline_us: Option<u64>,
    /// Reaction to a missed or rejected torque.
    pub miss_policy: MissPolicy,
    /// Largest |τ_L|, |τ_R| the plant accepts [N·m]; a larger one is rejected like a NaN.
    pub max_torque_nm: f64,
    /// How long `supervisor run` waits for every service to connect [ms].
    pub connect_timeout_ms: u64,
    /// After this many consecutive misses the supervisor commands safe-stop and the run fails
    /// (policies hold and zero).
    pub escalate_after: u64,
    /// The plant's own watchdog: safe-stop after this many consecutive ticks without a valid torque.
    pub plant_watchdog_ticks: u64,
    /// Timing histograms discard this first part of the run [s] (reported as discarded).
    pub warmup_s: f64,
    /// The real-time profile (`[rig.rt]`); `supervisor run --rt` enables it too.
    pub rt: RtConfig,
}

impl Default for RigConfig {
    fn default() -> Self {
        RigConfig {
            deadline_us: None,
            miss_policy: MissPolicy::Hold,
            max_torque_nm: 1000.0,
            connect_timeout_ms: 10_000,
            escalate_after: 5,
            plant_watchdog_ticks: 100,
            warmup_s: 1.0,
            rt: RtConfig::default(),
        }
    }
}

/// `[rig.rt]`: the real-time profile asked for. Plain data; each process maps it onto the
/// contract's `rt::RtProfile` (`peer::rt_profile`, which names every field, so a field added on
/// one side only does not compile); the defaults are the contract's, tested equal in `peer`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// Use the real-time profile at all.
    pub enabled: bool,
    /// SCHED_FIFO priorities (1–99): plant loop > controller loop > supervisor monitor.
    pub plant_priority: u8,
    pub controller_priority: u8,
    pub supervisor_priority: u8,
    /// CPU for plant and controller (same CPU measured best on this machine kind); `None` = any.
    pub plant_cpu: Option<usize>,
    pub controller_cpu: Option<usize>,
    /// Hold /dev/cpu_dma_latency at 0 for the run.
    pub dma_latency_zero: bool,
    /// PR_SET_TIMERSLACK in ns.
    pub timer_slack_ns: u64,
}

impl Default for RtConfig {
    fn default() -> Self {
        RtConfig {
            enabled: false,
            plant_priority: 80,
            controller_priority: 70,
            supervisor_priority: 50,
            plant_cpu: Some(1),
            controller_cpu: Some(1),
            dma_latency_zero: true,
            timer_slack_ns: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub sim: SimConfig,
    pub initial: InitialConfig,
    #[serde(default)]
    pub robot: RobotParams,
    #[serde(default)]
    pub nominal: NominalOverrides,
    pub trajectory: TrajectoryConfig,
    #[serde(default)]
    pub disturbance: Disturbance,
    #[serde(default)]
    pub controller: ControllerGains,
    #[serde(default)]
    pub rig: RigConfig,
    /// Scheduled disturbances and faults (`[[inject]]`).
    #[serde(default)]
    pub inject: Vec<crate::inject::Inject>,
}

/// Largest number of samples a scenario may ask for (a week at 1 kHz); guards against a typo
/// such as `duration_s = 1e12` allocating the machine away.
pub const MAX_TICKS: u64 = 604_800_000;

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: file.clone(), source })?;
        Self::from_toml(&text, &file)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Scenario, ConfigError> {
        let s: Scenario =
            toml::from_str(text).map_err(|e| ConfigError::Parse { file: file.to_string(), message: e.to_string() })?;
        s.validate(file)?;
        Ok(s)
    }

    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "sim" };
        c.positive("duration_s", self.sim.duration_s)?;
        c.open("step_s", self.sim.step_s, 0.0, 1.0)?;
        c.rule(
            "plant_substeps",
            (1..=1000).contains(&self.sim.plant_substeps),
            self.sim.plant_substeps,
            "1 <= value <= 1000",
        )?;
        c.rule(
            "duration_s",
            self.ticks() <= MAX_TICKS,
            self.sim.duration_s,
            &format!("duration_s / step_s <= {MAX_TICKS}"),
        )?;
        self.robot.validate(file, "robot")?;
        self.nominal.apply(&self.robot).validate(file, "nominal")?;
        self.trajectory.validate(file)?;
        self.disturbance.validate(file)?;
        self.controller.validate(file)?;
        let r = Checker { file, prefix: "rig" };
        if let Some(d) = self.rig.deadline_us {
            let h_us = self.sim.step_s * 1e6;
            r.rule("deadline_us", d >= 1 && (d as f64) < h_us, d, &format!("1 <= deadline_us < step_s = {h_us} µs"))?;
        }
        r.positive("max_torque_nm", self.rig.max_torque_nm)?;
        r.rule("connect_timeout_ms", self.rig.connect_timeout_ms >= 1, self.rig.connect_timeout_ms, "value >= 1")?;
        r.rule("escalate_after", self.rig.escalate_after >= 1, self.rig.escalate_after, "value >= 1")?;
        r.rule(
            "plant_watchdog_ticks",
            self.rig.plant_watchdog_ticks >= 1,
            self.rig.plant_watchdog_ticks,
            "value >= 1",
        )?;
        r.non_negative("warmup_s", self.rig.warmup_s)?;
        for (k, i) in self.inject.iter().enumerate() {
            i.validate(file, &format!("inject[{k}]"))?;
        }
        let i = Checker { file, prefix: "initial" };
        for (k, v) in self.initial.pose.iter().enumerate() {
            i.finite(&format!("pose[{k}]"), *v)?;
        }
        self.check_initial_pose(file, self.initial.pose)
    }

    /// The PPF needs p₀ > |e₁(0)| per channel (SPEC §3.2).
    pub fn check_initial_pose(&self, file: &str, pose: [f64; 3]) -> Result<(), ConfigError> {
        let e = self.initial_error(pose);
        let p0 = self.controller.fpp_nftsmc.p0_m;
        Checker { file, prefix: "initial" }.rule(
            "pose",
            e < p0,
            format!("[{}, {}, {}] (initial error {e:.4} m per channel)", pose[0], pose[1], pose[2]),
            &format!("initial error max(|e_X|, |e_Y|) < controller.fpp_nftsmc.p0_m = {p0}"),
        )
    }

    /// max(|e_X(0)|, |e_Y(0)|) for a start at `pose`.
    pub fn initial_error(&self, pose: [f64; 3]) -> f64 {
        let r0 = self.trajectory.build().eval(0.0);
        (pose[0] - r0.pos.x).abs().max((pose[1] - r0.pos.y).abs())
    }

    /// The physical injections (forces, slip, skid, payload): what `simulate` and the plant apply.
    pub fn physical_injections(&self) -> Vec<crate::inject::Inject> {
        self.inject.iter().copied().filter(|i| !i.kind.is_fault()).collect()
    }

    /// Writes the scenario as TOML (the resolved scenario of a run, CLI overrides included).
    pub fn to_toml(&self) -> Result<String, String> {
        toml::to_string(self).map_err(|e| e.to_string())
    }

    /// Number of samples N = round(duration / h).
    pub fn ticks(&self) -> u64 {
        (self.sim.duration_s / self.sim.step_s).round() as u64
    }

    /// The deadline D in ns after each tick's nominal time.
    pub fn deadline_ns(&self) -> u64 {
        match self.rig.deadline_us {
            Some(us) => us * 1000,
            None => (self.sim.step_s * 1e9 / 2.0).round() as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn u_shape_text() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/u-shape.toml")).unwrap()
    }

    #[test]
    fn shipped_scenarios_load() {
        for f in ["u-shape.toml", "line.toml"] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(f);
            Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    #[test]
    fn unknown_key_is_an_error_naming_it() {
        let t = u_shape_text().replace("[robot]", "[robot]\nmass_typo = 3.0");
        let e = Scenario::from_toml(&t, "u.toml").unwrap_err().to_string();
        assert!(e.contains("u.toml") && e.contains("mass_typo"), "{e}");
    }

    /// Each bad value is rejected with its key named.
    #[test]
    fn each_bad_value_is_rejected_with_its_key() {
        let base = u_shape_text();
        let cases: &[(&str, &str, &str)] = &[
            ("[controller.fpp_nftsmc]", "p_inf_m = 0.6", "controller.fpp_nftsmc.p0_m"),
            ("[controller.fpp_nftsmc]", "p_inf_m = -0.1", "controller.fpp_nftsmc.p_inf_m"),
            ("[controller.fpp_nftsmc]", "alpha2 = 1.0", "controller.fpp_nftsmc.alpha2"),
            ("[controller.fpp_nftsmc]", "alpha3 = 1.2", "controller.fpp_nftsmc.alpha3"),
            ("[controller.fpp_nftsmc]", "epsilon = 0.0", "controller.fpp_nftsmc.epsilon"),
            ("[controller.fpp_nftsmc]", "p0_m = 0.05", "initial.pose"),
            ("[controller.nftsmc]", "nu1 = 2.5", "controller.nftsmc.nu1"),
            ("[controller.nftsmc]", "nu2 = 1.5", "controller.nftsmc.nu2"),
            ("[controller.ft_nftsmc]", "nu2 = 0.5", "controller.ft_nftsmc.nu2"),
            ("[controller.ft_nftsmc]", "nu = 1.0", "controller.ft_nftsmc.nu"),
            ("[controller.smc]", "mu = 0.0", "controller.smc.mu"),
            ("[robot]", "m_kg = -1.0", "robot.m_kg"),
            ("[robot]", "l_m = -0.05", "robot.l_m"),
            ("[robot]", "torque_limit_nm = 0.0", "robot.torque_limit_nm"),
            ("[sim]", "plant_substeps = 0", "sim.plant_substeps"),
            ("[rig]", "deadline_us = 5000", "rig.deadline_us"),
        ];
        for (table, line, key) in cases {
            assert!(base.contains(table), "{table} missing from u-shape.toml");
            // put the bad key first in its table so it overrides nothing but itself
            let t = strip_key(&base, table, line.split('=').next().unwrap().trim())
                .replace(table, &format!("{table}\n{line}"));
            let e = Scenario::from_toml(&t, "u.toml").unwrap_err().to_string();
            assert!(e.contains(key), "{line}: expected key {key} in error: {e}");
            assert!(e.contains("u.toml"), "{e}");
        }
    }

    /// Removes `key = ...` from `table` so a test can set it again.
    fn strip_key(text: &str, table: &str, key: &str) -> String {
        let mut out = String::new();
        let mut in_table = false;
        for l in text.lines() {
            if l.trim_start().starts_with('[') {
                in_table = l.trim() == table;
            }
            let k = l.split('=').next().unwrap_or("").trim();
            if in_table && k == key {
                continue;
            }
            out.push_str(l);
            out.push('\n');
        }
        out
    }
}
