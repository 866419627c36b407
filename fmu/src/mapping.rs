//! The mapping file (TOML, docs/fmu.md): which FMU variable carries which contract signal, with
//! a factor and an offset (`signal = factor · fmu + offset`, so an FMU in degrees maps with
//! factor π/180), the FMU's parameters to set, and what to do with the FMU's inputs and outputs
//! no entry names (`unmapped = "ignore"` or `"refuse"`). [`resolve`] checks it against the model
//! description: every required signal of the role mapped, each variable present, Real, of the
//! causality its direction needs, no signal or variable twice.

use crate::{Causality, Description};
use serde::Deserialize;
use std::collections::BTreeMap;

/// Which side of the contract the FMU plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Plant,
    Controller,
}

/// When a controller's torques are read: after its doStep(t, h) (an FMU that computes in its
/// step, as most do), or before it, right after its inputs are set (an FMU whose outputs depend
/// on its inputs directly, "feedthrough", as the exported controllers do).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ReadOutputs {
    #[default]
    AfterStep,
    BeforeStep,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Unmapped {
    #[default]
    Ignore,
    Refuse,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHead {
    role: Role,
    #[serde(default)]
    unmapped: Unmapped,
    /// A plant's parameters that take the run's initial pose X, Y, θ (the supervisor's
    /// `--initial`, else the scenario's).
    pose: Option<[String; 3]>,
    #[serde(default)]
    read_outputs: ReadOutputs,
    /// `"provided"`: the FMU's execution tool is there (needsExecutionTool="true" accepted).
    execution_tool: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMap {
    signal: String,
    variable: String,
    #[serde(default = "one")]
    factor: f64,
    #[serde(default)]
    offset: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    fmu: RawHead,
    #[serde(default)]
    map: Vec<RawMap>,
    #[serde(default)]
    parameters: BTreeMap<String, f64>,
}

/// The signals a role exchanges: (name, the rig feeds it to the FMU, required).
pub fn signals(role: Role) -> &'static [(&'static str, bool, bool)] {
    match role {
        Role::Plant => &[
            ("tau_l_nm", true, true),
            ("tau_r_nm", true, true),
            // 1 while the rig safe-stops (the model's own brake), 0 else
            ("brake", true, false),
            ("x_m", false, true),
            ("y_m", false, true),
            ("theta_rad", false, true),
            ("xdot_mps", false, true),
            ("ydot_mps", false, true),
            ("u_mps", false, true),
            ("r_radps", false, true),
            // the disturbances a model knows (zeros when absent: the contract's "unknown")
            ("skid_vs_mps", false, false),
            ("skid_dvs_mps2", false, false),
            ("slip_dul_mps2", false, false),
            ("slip_dur_mps2", false, false),
            ("px_n", false, false),
            ("py_n", false, false),
            ("md_nm", false, false),
        ],
        Role::Controller => &[
            ("x_m", true, false),
            ("y_m", true, false),
            ("xdot_mps", true, false),
            ("ydot_mps", true, false),
            ("theta_rad", true, false),
            ("u_mps", true, false),
            ("r_radps", true, false),
            ("t_s", true, false),
            ("xd_m", true, false),
            ("yd_m", true, false),
            ("vxd_mps", true, false),
            ("vyd_mps", true, false),
            ("axd_mps2", true, false),
            ("ayd_mps2", true, false),
            ("tau_l_nm", false, true),
            ("tau_r_nm", false, true),
            ("sigma_x", false, false),
            ("sigma_y", false, false),
        ],
    }
}

/// One mapped signal, resolved to its value reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub signal: &'static str,
    pub variable: String,
    pub vr: u32,
    pub factor: f64,
    pub offset: f64,
    /// The rig writes it (an FMU input); else it reads it (an FMU output).
    pub to_fmu: bool,
}

impl Link {
    /// An FMU output as the signal's value.
    #[inline]
    pub fn from_fmu(&self, v: f64) -> f64 {
        self.factor * v + self.offset
    }
    /// A signal's value as the FMU input.
    #[inline]
    pub fn to_fmu_value(&self, s: f64) -> f64 {
        (s - self.offset) / self.factor
    }
}

/// A mapping checked against a model description.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    pub role: Role,
    pub links: Vec<Link>,
    /// (value reference, value) of each parameter to set before initialisation.
    pub parameters: Vec<(u32, f64)>,
    /// The FMU's inputs and outputs no link names (ignored; with `unmapped = "refuse"` none).
    pub unmapped: Vec<String>,
    /// The parameters that take the run's initial pose (a plant's `pose`).
    pub pose_vr: Option<[u32; 3]>,
    pub read_outputs: ReadOutputs,
}

impl Mapping {
    pub fn link(&self, signal: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.signal == signal)
    }
}

/// Whether the mapping says the FMU's execution tool is provided (read before the FMU is
/// opened: the load-time check needs it). A value other than "provided" is an error.
pub fn execution_tool_provided(text: &str) -> Result<bool, String> {
    let raw: Raw = toml::from_str(text).map_err(|e| e.to_string())?;
    match raw.fmu.execution_tool.as_deref() {
        None => Ok(false),
        Some("provided") => Ok(true),
        Some(other) => Err(format!("fmu.execution_tool = {other:?}: expected \"provided\" (or leave it out)")),
    }
}

/// Parses the mapping text and resolves it against `d`; the reason it cannot serve.
pub fn resolve(text: &str, d: &Description) -> Result<Mapping, String> {
    let raw: Raw = toml::from_str(text).map_err(|e| e.to_string())?;
    let role = raw.fmu.role;
    let known = signals(role);
    let mut links: Vec<Link> = Vec::new();
    for (i, m) in raw.map.iter().enumerate() {
        let at = format!("map[{i}] (signal `{}`)", m.signal);
        let Some(&(signal, to_fmu, _)) = known.iter().find(|s| s.0 == m.signal) else {
            let names: Vec<&str> = known.iter().map(|s| s.0).collect();
            return Err(format!("{at}: not a signal of a {role:?} (one of {names:?})"));
        };
        if !(m.factor.is_finite() && m.factor != 0.0 && m.offset.is_finite()) {
            return Err(format!(
                "{at}: factor {} and offset {}: a finite, non-zero factor and a finite offset",
                m.factor, m.offset
            ));
        }
        if links.iter().any(|l| l.signal == signal) {
            return Err(format!("{at}: mapped twice"));
        }
        if links.iter().any(|l| l.variable == m.variable) {
            return Err(format!("{at}: variable `{}` carries another signal already", m.variable));
        }
        let v = d.variable(&m.variable).ok_or_else(|| format!("{at}: the FMU has no variable `{}`", m.variable))?;
        let want = if to_fmu { Causality::Input } else { Causality::Output };
        if v.causality != want {
            return Err(format!("{at}: variable `{}` is {:?}, the signal needs an {want:?}", m.variable, v.causality));
        }
        if !v.real {
            return Err(format!("{at}: variable `{}` is not a Real", m.variable));
        }
        links.push(Link { signal, variable: m.variable.clone(), vr: v.vr, factor: m.factor, offset: m.offset, to_fmu });
    }
    for (name, _, required) in known {
        if *required && !links.iter().any(|l| l.signal == *name) {
            return Err(format!("signal `{name}` is required of a {role:?} and no map entry gives it"));
        }
    }
    let mut parameters = Vec::new();
    for (name, value) in &raw.parameters {
        let v = d.variable(name).ok_or_else(|| format!("parameters.{name}: the FMU has no variable `{name}`"))?;
        if v.causality != Causality::Parameter || !v.real {
            return Err(format!("parameters.{name}: variable `{name}` is not a Real parameter"));
        }
        if !value.is_finite() {
            return Err(format!("parameters.{name} = {value}: not finite"));
        }
        parameters.push((v.vr, *value));
    }
    let mut pose_vr = None;
    if let Some(names) = &raw.fmu.pose {
        if role != Role::Plant {
            return Err("fmu.pose: only a plant takes the run's initial pose".into());
        }
        let mut vr = [0u32; 3];
        for (i, n) in names.iter().enumerate() {
            let v = d.variable(n).ok_or_else(|| format!("fmu.pose[{i}]: the FMU has no variable `{n}`"))?;
            if v.causality != Causality::Parameter || !v.real {
                return Err(format!("fmu.pose[{i}]: variable `{n}` is not a Real parameter"));
            }
            vr[i] = v.vr;
        }
        pose_vr = Some(vr);
    }
    let unmapped: Vec<String> = d
        .variables
        .iter()
        .filter(|v| matches!(v.causality, Causality::Input | Causality::Output))
        .filter(|v| !links.iter().any(|l| l.variable == v.name))
        .map(|v| v.name.clone())
        .collect();
    if raw.fmu.unmapped == Unmapped::Refuse && !unmapped.is_empty() {
        return Err(format!("unmapped = \"refuse\" and the FMU's {unmapped:?} are not mapped"));
    }
    Ok(Mapping { role, links, parameters, unmapped, pose_vr, read_outputs: raw.fmu.read_outputs })
}
