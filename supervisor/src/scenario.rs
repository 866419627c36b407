//! The scenario a command runs: loaded, with its command-line overrides applied and checked, and
//! the controller and pose arguments the commands share.

use crate::exit::{self, WithCode};
use common::control::ControllerKind;
use common::inject::Inject;
use common::scenario::Scenario;
use std::path::Path;

/// Which controllers to run: one, or `all`.
#[derive(Debug, Clone, Copy)]
pub enum Selection {
    One(ControllerKind),
    All,
}

impl Selection {
    pub fn kinds(self) -> Vec<ControllerKind> {
        match self {
            Selection::One(k) => vec![k],
            Selection::All => ControllerKind::ALL.to_vec(),
        }
    }
}

pub fn parse_selection(s: &str) -> Result<Selection, String> {
    if s == "all" {
        Ok(Selection::All)
    } else {
        s.parse().map(Selection::One)
    }
}

pub fn parse_kind(s: &str) -> Result<ControllerKind, String> {
    s.parse()
}

/// `X,Y,THETA` in metres and radians.
pub fn parse_pose(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, th] if v.iter().all(|x| x.is_finite()) => Ok([*x, *y, *th]),
        _ => Err(format!("expected X,Y,THETA (three finite numbers), got `{s}`")),
    }
}

/// Loads a scenario and applies `--initial`, `--duration` and `--inject` overrides, validating
/// the result; the returned scenario is the resolved one (its `initial.pose` is the pose used).
pub fn load_scenario(
    path: &Path,
    initial: Option<[f64; 3]>,
    duration: Option<f64>,
    inject: &[String],
) -> Result<(Scenario, [f64; 3]), exit::Failure> {
    let scn = Scenario::load(path).code(exit::CONFIG)?;
    resolve(scn, &path.display().to_string(), initial, duration, inject)
}

/// [`load_scenario`] of a scenario already read (`file` names it in errors).
pub fn resolve(
    mut scn: Scenario,
    file: &str,
    initial: Option<[f64; 3]>,
    duration: Option<f64>,
    inject: &[String],
) -> Result<(Scenario, [f64; 3]), exit::Failure> {
    if let Some(d) = duration {
        scn.sim.duration_s = d;
    }
    for s in inject {
        let i = Inject::parse(s).map_err(|e| anyhow::anyhow!("--inject \"{s}\": {e}")).code(exit::CONFIG)?;
        scn.inject.push(i);
    }
    let pose = initial.unwrap_or(scn.initial.pose);
    scn.check_initial_pose("--initial", pose).code(exit::CONFIG)?;
    scn.initial.pose = pose;
    scn.validate(file).code(exit::CONFIG)?;
    Ok((scn, pose))
}
