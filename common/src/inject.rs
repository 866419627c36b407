//! Scheduled injections: physical disturbances layered on the scenario's own (extra force and
//! moment, extra wheel slip or skid, a payload that changes mass and inertia), and faults of the
//! rig itself (controller stalled, killed, its torque delayed, dropped or corrupted).
//!
//! Injections are keyed to simulation time t_k = k·h, not to the wall clock, so a run with
//! injections is deterministic: lockstep and `simulate` with the same injections give the same
//! `trace_sha256`. They come from `[[inject]]` entries of a scenario or from `--inject` strings
//! such as `"at=5s kind=force px=20 for=0.5s"`; a malformed one is an error naming the field.

use crate::disturbance::BodyInputs;
use crate::error::{Checker, ConfigError};
use crate::params::RobotParams;
use crate::plant::DisturbanceSource;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What an injection does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InjectKind {
    /// Extra P_x, P_y [N] and M_d [N·m], as a step or a pulse.
    Force,
    /// Extra longitudinal slip velocity of the wheels [m/s] (raised-cosine edges: the plant sees
    /// its derivative).
    Slip,
    /// Extra lateral skid velocity [m/s] (raised-cosine edges).
    Skid,
    /// A payload: extra mass [kg] and yaw inertia [kg·m²] from `at` (for `for`, or to the end).
    Payload,
    /// Fault: SIGSTOP the controller for `for`, then SIGCONT.
    Stall,
    /// Fault: SIGKILL the controller.
    Kill,
    /// Fault: the controller delays each torque by `us` µs.
    Delay,
    /// Fault: the controller drops `count` torque messages (or all within `for`).
    Drop,
    /// Fault: the controller sends a corrupt torque (`value` = nan, inf, -inf or a number).
    Corrupt,
}

impl InjectKind {
    /// Faults act on the rig, not on the robot; `simulate` refuses them.
    pub fn is_fault(self) -> bool {
        matches!(
            self,
            InjectKind::Stall | InjectKind::Kill | InjectKind::Delay | InjectKind::Drop | InjectKind::Corrupt
        )
    }
    /// The name of the kind in a scenario's `kind = "…"` and an inject spec.
    pub fn name(self) -> &'static str {
        match self {
            InjectKind::Force => "force",
            InjectKind::Slip => "slip",
            InjectKind::Skid => "skid",
            InjectKind::Payload => "payload",
            InjectKind::Stall => "stall",
            InjectKind::Kill => "kill",
            InjectKind::Delay => "delay",
            InjectKind::Drop => "drop",
            InjectKind::Corrupt => "corrupt",
        }
    }
    /// Faults the controller process carries out itself.
    pub fn in_controller(self) -> bool {
        matches!(self, InjectKind::Delay | InjectKind::Drop | InjectKind::Corrupt)
    }
}

/// One `[[inject]]` entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inject {
    /// Start time [s] (simulation time t_k).
    pub at_s: f64,
    pub kind: InjectKind,
    /// Duration [s]; absent = a step to the end of the run (a pulse otherwise).
    #[serde(default)]
    pub for_s: Option<f64>,
    /// force: extra P_x [N], P_y [N], M_d [N·m].
    #[serde(default)]
    pub px_n: f64,
    #[serde(default)]
    pub py_n: f64,
    #[serde(default)]
    pub md_nm: f64,
    /// slip: extra slip velocity of the left / right wheel [m/s].
    #[serde(default)]
    pub left_mps: f64,
    #[serde(default)]
    pub right_mps: f64,
    /// skid: extra lateral skid velocity [m/s].
    #[serde(default)]
    pub skid_mps: f64,
    /// slip/skid: edge duration of the raised-cosine ramps [s].
    #[serde(default = "default_ramp")]
    pub ramp_s: f64,
    /// payload: extra mass [kg] and yaw inertia [kg·m²].
    #[serde(default)]
    pub mass_kg: f64,
    #[serde(default)]
    pub iz_kgm2: f64,
    /// delay: µs per torque.
    #[serde(default)]
    pub us: f64,
    /// drop: how many torque messages (0 = all within `for`).
    #[serde(default)]
    pub count: u64,
    /// corrupt: the value sent as τ_L and τ_R (NaN, ±inf or out of range). JSON writes NaN as
    /// null, so a null reads back as NaN (a run report's specs read back as they were).
    #[serde(default = "default_corrupt", deserialize_with = "nan_if_null")]
    pub value: f64,
}

fn default_ramp() -> f64 {
    0.05
}
fn default_corrupt() -> f64 {
    f64::NAN
}
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Inject {
    fn blank(kind: InjectKind, at_s: f64) -> Inject {
        Inject {
            at_s,
            kind,
            for_s: None,
            px_n: 0.0,
            py_n: 0.0,
            md_nm: 0.0,
            left_mps: 0.0,
            right_mps: 0.0,
            skid_mps: 0.0,
            ramp_s: default_ramp(),
            mass_kg: 0.0,
            iz_kgm2: 0.0,
            us: 0.0,
            count: 0,
            value: default_corrupt(),
        }
    }

    /// A physical injection (force, slip, skid, payload) from its three values, in the order of
    /// [`Inject::physical_values`]; None for a fault kind.
    pub fn physical(kind: InjectKind, at_s: f64, for_s: Option<f64>, ramp_s: f64, v: [f64; 3]) -> Option<Inject> {
        let mut i = Inject::blank(kind, at_s);
        i.for_s = for_s;
        i.ramp_s = ramp_s;
        match kind {
            InjectKind::Force => (i.px_n, i.py_n, i.md_nm) = (v[0], v[1], v[2]),
            InjectKind::Slip => (i.left_mps, i.right_mps) = (v[0], v[1]),
            InjectKind::Skid => i.skid_mps = v[0],
            InjectKind::Payload => (i.mass_kg, i.iz_kgm2) = (v[0], v[1]),
            _ => return None,
        }
        Some(i)
    }

    /// The three values of a physical injection: force (P_x, P_y, M_d), slip (left, right, 0),
    /// skid (v_s, 0, 0), payload (mass, I_z, 0); zeros for a fault.
    pub fn physical_values(&self) -> [f64; 3] {
        match self.kind {
            InjectKind::Force => [self.px_n, self.py_n, self.md_nm],
            InjectKind::Slip => [self.left_mps, self.right_mps, 0.0],
            InjectKind::Skid => [self.skid_mps, 0.0, 0.0],
            InjectKind::Payload => [self.mass_kg, self.iz_kgm2, 0.0],
            _ => [0.0; 3],
        }
    }

    /// End time [s] (infinite for a step).
    pub fn end_s(&self) -> f64 {
        self.for_s.map_or(f64::INFINITY, |d| self.at_s + d)
    }

    /// Active at simulation time t (half-open window [at, at + for)).
    #[inline]
    pub fn active(&self, t: f64) -> bool {
        t >= self.at_s && t < self.end_s()
    }

    /// Raised-cosine envelope (value, derivative) in [0, 1] with edges of `ramp_s`.
    #[inline]
    fn envelope(&self, t: f64) -> (f64, f64) {
        let r = self.ramp_s;
        let end = self.end_s();
        if t <= self.at_s || t >= end + r {
            return (0.0, 0.0);
        }
        let w = PI / r;
        if t < self.at_s + r {
            let x = w * (t - self.at_s);
            (0.5 * (1.0 - x.cos()), 0.5 * w * x.sin())
        } else if t <= end {
            (1.0, 0.0)
        } else {
            let x = w * (t - end);
            (0.5 * (1.0 + x.cos()), -0.5 * w * x.sin())
        }
    }

    /// This injection's contribution to the plant inputs at t.
    #[inline]
    pub fn inputs(&self, t: f64) -> BodyInputs {
        let mut b = BodyInputs::default();
        match self.kind {
            InjectKind::Force if self.active(t) => {
                b.px = self.px_n;
                b.py = self.py_n;
                b.md = self.md_nm;
            }
            InjectKind::Slip => {
                let (_, de) = self.envelope(t);
                b.dul_s = self.left_mps * de;
                b.dur_s = self.right_mps * de;
            }
            InjectKind::Skid => {
                let (e, de) = self.envelope(t);
                b.vs = self.skid_mps * e;
                b.dvs = self.skid_mps * de;
            }
            _ => {}
        }
        b
    }

    pub fn validate(&self, file: &str, key: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: key };
        c.non_negative("at_s", self.at_s)?;
        if let Some(d) = self.for_s {
            c.positive("for_s", d)?;
        }
        for (k, v) in [
            ("px_n", self.px_n),
            ("py_n", self.py_n),
            ("md_nm", self.md_nm),
            ("left_mps", self.left_mps),
            ("right_mps", self.right_mps),
            ("skid_mps", self.skid_mps),
            ("iz_kgm2", self.iz_kgm2),
            ("mass_kg", self.mass_kg),
        ] {
            c.finite(k, v)?;
        }
        c.positive("ramp_s", self.ramp_s)?;
        match self.kind {
            InjectKind::Stall | InjectKind::Drop if self.kind == InjectKind::Stall || self.count == 0 => {
                c.rule("for_s", self.for_s.is_some(), "absent", "a duration > 0 (for=...)")?;
            }
            InjectKind::Delay => c.positive("us", self.us)?,
            InjectKind::Corrupt => c.rule(
                "value",
                !self.value.is_finite() || self.value.abs() > 0.0,
                self.value,
                "nan, inf, -inf or a non-zero number",
            )?,
            _ => {}
        }
        Ok(())
    }

    /// Parses `"at=5s kind=force px=20 for=0.5s"`: space-separated key=value; times take an
    /// optional `s` or `ms` suffix. Keys: at, kind, for, px, py, md, left, right, skid, ramp,
    /// mass, iz, us, count, value.
    pub fn parse(s: &str) -> Result<Inject, String> {
        let mut at = None;
        let mut kind = None;
        let mut fields = Vec::new();
        for tok in s.split_whitespace() {
            let (k, v) = tok.split_once('=').ok_or_else(|| format!("`{tok}`: expected key=value"))?;
            match k {
                "at" => at = Some(parse_time(v).map_err(|e| format!("at: {e}"))?),
                "kind" => {
                    kind = Some(match v {
                        "force" => InjectKind::Force,
                        "slip" => InjectKind::Slip,
                        "skid" => InjectKind::Skid,
                        "payload" => InjectKind::Payload,
                        "stall" => InjectKind::Stall,
                        "kill" => InjectKind::Kill,
                        "delay" => InjectKind::Delay,
                        "drop" => InjectKind::Drop,
                        "corrupt" => InjectKind::Corrupt,
                        o => {
                            return Err(format!(
                            "kind: `{o}` is not one of force, slip, skid, payload, stall, kill, delay, drop, corrupt"
                        ))
                        }
                    })
                }
                _ => fields.push((k, v)),
            }
        }
        let mut i = Inject::blank(
            kind.ok_or("kind: missing (kind=force|slip|skid|payload|stall|kill|delay|drop|corrupt)")?,
            at.ok_or("at: missing (at=<time>s)")?,
        );
        for (k, v) in fields {
            let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{k}: `{v}`: {e}"));
            match k {
                "for" => i.for_s = Some(parse_time(v).map_err(|e| format!("for: {e}"))?),
                "ramp" => i.ramp_s = parse_time(v).map_err(|e| format!("ramp: {e}"))?,
                "px" => i.px_n = num(v)?,
                "py" => i.py_n = num(v)?,
                "md" => i.md_nm = num(v)?,
                "left" => i.left_mps = num(v)?,
                "right" => i.right_mps = num(v)?,
                "skid" => i.skid_mps = num(v)?,
                "mass" => i.mass_kg = num(v)?,
                "iz" => i.iz_kgm2 = num(v)?,
                "us" => i.us = num(v)?,
                "count" => i.count = v.parse().map_err(|e| format!("count: `{v}`: {e}"))?,
                "value" => i.value = num(v)?,
                o => return Err(format!("`{o}` is not a field of an injection")),
            }
        }
        i.validate("--inject", "inject").map_err(|e| e.to_string())?;
        Ok(i)
    }
}

/// `5s`, `0.5s`, `50ms` or a bare number of seconds.
fn parse_time(v: &str) -> Result<f64, String> {
    let (num, scale) = if let Some(n) = v.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = v.strip_suffix('s') {
        (n, 1.0)
    } else {
        (v, 1.0)
    };
    num.parse::<f64>().map(|x| x * scale).map_err(|e| format!("`{v}`: {e}"))
}

/// The scenario's disturbances plus the physical injections (faults contribute nothing here).
pub struct WithInjections<'a, D: DisturbanceSource> {
    pub base: &'a D,
    pub injections: &'a [Inject],
}

impl<D: DisturbanceSource> DisturbanceSource for WithInjections<'_, D> {
    #[inline]
    fn inputs(&self, t: f64) -> BodyInputs {
        let mut b = self.base.inputs(t);
        for i in self.injections {
            b.add(&i.inputs(t));
        }
        b
    }
    #[inline]
    fn skid_mps(&self, t: f64) -> f64 {
        self.base.skid_mps(t)
            + self.injections.iter().filter(|i| i.kind == InjectKind::Skid).map(|i| i.inputs(t).vs).sum::<f64>()
    }
}

/// The true robot parameters at time t: the scenario's plus every active payload.
pub fn robot_params_at(base: &RobotParams, injections: &[Inject], t: f64) -> RobotParams {
    let mut p = *base;
    for i in injections.iter().filter(|i| i.kind == InjectKind::Payload && i.active(t)) {
        p.m_kg += i.mass_kg;
        p.iz_kgm2 += i.iz_kgm2;
    }
    p
}

/// What the scheduled controller faults do to the torque answering a state at time t.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct FaultEffects {
    pub drop: bool,
    pub delay_us: f64,
    pub corrupt: Option<f64>,
}

/// The controller-side faults of a scenario (delay, drop, corrupt) and how often each acted:
/// controller-proc carries them out, and `supervisor replay` replays them the same way.
#[derive(Debug, Clone, Default)]
pub struct ControllerFaults {
    faults: Vec<Inject>,
    hits: Vec<u64>,
}

impl ControllerFaults {
    pub fn of(inject: &[Inject]) -> Self {
        let faults: Vec<Inject> = inject.iter().copied().filter(|i| i.kind.in_controller()).collect();
        ControllerFaults { hits: vec![0; faults.len()], faults }
    }

    /// Whether a drop would swallow the answer to the state at t (without counting a hit).
    pub fn would_drop(&self, t: f64) -> bool {
        self.faults.iter().zip(&self.hits).any(|(f, &n)| {
            f.kind == InjectKind::Drop && if f.count > 0 { t >= f.at_s && n < f.count } else { f.active(t) }
        })
    }

    /// The effects on the torque answering the state of simulation time t. Faults are keyed to
    /// that time, so they hit the same ticks in every run; a drop with a count and a one-shot
    /// corrupt count their hits.
    pub fn effects(&mut self, t: f64) -> FaultEffects {
        let mut fx = FaultEffects::default();
        for (f, n) in self.faults.iter().zip(self.hits.iter_mut()) {
            let act = match (f.kind, f.for_s) {
                (InjectKind::Drop, _) if f.count > 0 => t >= f.at_s && *n < f.count,
                (InjectKind::Corrupt, None) => t >= f.at_s && *n == 0,
                _ => f.active(t),
            };
            if !act {
                continue;
            }
            *n += 1;
            match f.kind {
                InjectKind::Drop => fx.drop = true,
                InjectKind::Delay => fx.delay_us = fx.delay_us.max(f.us),
                InjectKind::Corrupt => fx.corrupt = Some(f.value),
                _ => {}
            }
        }
        fx
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_force_pulse() {
        let i = Inject::parse("at=5s kind=force px=20 for=0.5s").unwrap();
        assert_eq!((i.kind, i.at_s, i.for_s, i.px_n), (InjectKind::Force, 5.0, Some(0.5), 20.0));
        assert!(i.active(5.0) && i.active(5.4999) && !i.active(5.5) && !i.active(4.999));
        assert_eq!(Inject::parse("at=50ms kind=stall for=50ms").unwrap().for_s, Some(0.05));
    }

    /// Each malformed string is rejected naming the bad field.
    #[test]
    fn malformed_strings_name_the_field() {
        for (s, field) in [
            ("kind=force px=1", "at"),
            ("at=1s px=1", "kind"),
            ("at=1s kind=shove", "kind"),
            ("at=x kind=force", "at"),
            ("at=1s kind=force px=abc", "px"),
            ("at=1s kind=force colour=red", "colour"),
            ("at=-1s kind=force", "at_s"),
            ("at=1s kind=force for=0s", "for_s"),
            ("at=1s kind=stall", "for_s"),
            ("at=1s kind=delay", "us"),
            ("at=1s kind=force px", "px"),
        ] {
            let e = Inject::parse(s).unwrap_err();
            assert!(e.contains(field), "`{s}`: error `{e}` does not name {field}");
        }
    }

    /// The slip envelope's derivative is the derivative of its value (the plant sees only u̇ˢ).
    #[test]
    fn envelope_derivative_matches_finite_difference() {
        let i = Inject::parse("at=1s kind=skid skid=0.2 for=0.3s ramp=0.1s").unwrap();
        for k in 0..200 {
            let t = 0.9 + k as f64 * 0.0031;
            let h = 1e-7;
            let fd = (i.inputs(t + h).vs - i.inputs(t - h).vs) / (2.0 * h);
            assert!((fd - i.inputs(t).dvs).abs() < 1e-4, "t {t}: fd {fd} an {}", i.inputs(t).dvs);
        }
    }

    #[test]
    fn payload_changes_params_only_while_active() {
        let i = [Inject::parse("at=2s kind=payload mass=3 iz=0.1 for=1s").unwrap()];
        let base = RobotParams::default();
        assert_eq!(robot_params_at(&base, &i, 1.0), base);
        assert_eq!(robot_params_at(&base, &i, 2.5).m_kg, base.m_kg + 3.0);
        assert_eq!(robot_params_at(&base, &i, 3.0), base);
    }
}

#[cfg(test)]
mod physical_tests {
    use super::*;

    /// Every physical kind survives values → Inject → values, and is the spec the text gives.
    #[test]
    fn physical_values_round_trip_and_match_the_parser() {
        for text in [
            "at=1 kind=force px=20 py=-3 md=1.5 for=0.5",
            "at=1 kind=slip left=0.2 right=-0.1 for=1 ramp=0.1",
            "at=1 kind=skid skid=0.3 for=1",
            "at=1 kind=payload mass=5 iz=0.4",
        ] {
            let i = Inject::parse(text).expect(text);
            let back = Inject::physical(i.kind, i.at_s, i.for_s, i.ramp_s, i.physical_values()).expect("physical");
            // `value` (corrupt only) is NaN in both, so compare the printed form
            assert_eq!(format!("{back:?}"), format!("{i:?}"), "{text}");
            // and through a report's JSON (NaN written as null)
            let json: Inject = serde_json::from_str(&serde_json::to_string(&i).unwrap()).unwrap();
            assert_eq!(format!("{json:?}"), format!("{i:?}"), "{text}");
        }
        assert!(Inject::physical(InjectKind::Drop, 1.0, None, 0.0, [0.0; 3]).is_none());
    }
}
