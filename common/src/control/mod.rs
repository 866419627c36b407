//! The four trajectory-tracking controllers of SPEC §5–6 behind one interface.
//!
//! Every controller has the outer structure τ = M₀⁻¹(θ)·a − Υ₀ (SPEC §5.1) and differs only in
//! the virtual acceleration `a` it computes per channel. Controllers are pure: they take time,
//! the measurement and the reference, and keep only their own integral states. They never
//! allocate, lock or panic in [`Controller::step`]; bad data is reported through [`flags`].

pub mod fpp_nftsmc;
pub mod ft_nftsmc;
pub mod nftsmc;
pub mod smc;

use crate::error::ConfigError;
use crate::nominal::NominalModel;
pub use crate::trajectory::Reference;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

pub use fpp_nftsmc::{FppGains, FppNftsmc, Reading};
pub use ft_nftsmc::{FtNftsmc, FtNftsmcGains};
pub use nftsmc::{Nftsmc, NftsmcGains};
pub use smc::{Smc, SmcGains};

/// What the controller sees at one sample (SPEC §10.5): the plant's output, defined beside the
/// plant that measures it (the controllers sit above the plant, never beside it).
pub use crate::plant::Measurement;

/// Event bits a controller raises on a step. They are counted by the caller, never ignored.
pub mod flags {
    /// |e₁/P| reached 1 − 10⁻⁶ on channel X and was clamped (a funnel exit, SPEC §10.1).
    pub const CLAMP_X: u32 = 1 << 0;
    /// As [`CLAMP_X`] for channel Y.
    pub const CLAMP_Y: u32 = 1 << 1;
    /// The measurement or reference was not finite: τ = 0 was returned, state untouched.
    pub const NONFINITE_INPUT: u32 = 1 << 2;
    /// An intermediate value or the torque came out non-finite: τ = 0 was returned, state untouched.
    pub const NONFINITE_INTERNAL: u32 = 1 << 3;
}

/// One controller step's result.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlOutput {
    /// τ = [τ_u, τ_r] = [τ_L + τ_R, τ_L − τ_R] [N·m].
    pub tau: Vector2<f64>,
    /// The sliding variable per channel (σ for FPP, s or s_r for the baselines).
    pub sigma: Vector2<f64>,
    /// [`flags`] bits.
    pub flags: u32,
}

impl ControlOutput {
    /// [τ_L, τ_R] for the drive.
    pub fn wheel_torques_nm(&self) -> [f64; 2] {
        crate::plant::body_to_wheel(self.tau)
    }
}

/// The integral states of a controller, for snapshot and restore (a restarted controller
/// process resumes where the old one stopped).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerSnapshot {
    pub kind: ControllerKind,
    /// The controller's integral state per channel (ϑ for FPP, s_I for NFTSMC, zero otherwise).
    pub integral: [f64; 2],
}

/// The interface every controller implements. `Send` so a controller can live on a loop thread.
pub trait Controller: Send {
    fn kind(&self) -> ControllerKind;
    /// One sample: returns τ for [t, t + h). Updates the integral state after using it.
    fn step(&mut self, t_s: f64, m: &Measurement, r: &Reference) -> ControlOutput;
    fn snapshot(&self) -> ControllerSnapshot;
    /// Restores a snapshot of the same kind; a snapshot of another kind is refused (false).
    fn restore(&mut self, s: &ControllerSnapshot) -> bool;
}

/// The four controllers of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    FppNftsmc,
    Smc,
    Nftsmc,
    FtNftsmc,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 4] =
        [ControllerKind::FppNftsmc, ControllerKind::Smc, ControllerKind::Nftsmc, ControllerKind::FtNftsmc];

    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::FppNftsmc => "fpp-nftsmc",
            ControllerKind::Smc => "smc",
            ControllerKind::Nftsmc => "nftsmc",
            ControllerKind::FtNftsmc => "ft-nftsmc",
        }
    }

    /// Stable numeric id, used on the IPC contract.
    pub fn id(self) -> u32 {
        match self {
            ControllerKind::FppNftsmc => 1,
            ControllerKind::Smc => 2,
            ControllerKind::Nftsmc => 3,
            ControllerKind::FtNftsmc => 4,
        }
    }

    pub fn from_id(id: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == id)
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown controller `{s}`: expected one of fpp-nftsmc, smc, nftsmc, ft-nftsmc"))
    }
}

/// The `[controller]` table of a scenario: gains of all four (SPEC Table 3 by default).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerGains {
    pub fpp_nftsmc: FppGains,
    pub smc: SmcGains,
    pub nftsmc: NftsmcGains,
    pub ft_nftsmc: FtNftsmcGains,
}

impl ControllerGains {
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        self.fpp_nftsmc.validate(file)?;
        self.smc.validate(file)?;
        self.nftsmc.validate(file)?;
        self.ft_nftsmc.validate(file)
    }
}

/// Any of the four, statically dispatched (no box, no allocation).
#[derive(Debug, Clone)]
pub enum AnyController {
    FppNftsmc(FppNftsmc),
    Smc(Smc),
    Nftsmc(Nftsmc),
    FtNftsmc(FtNftsmc),
}

impl AnyController {
    /// Builds controller `kind` with its gains, the nominal model and the sample period h.
    pub fn new(kind: ControllerKind, gains: &ControllerGains, model: NominalModel, h_s: f64) -> Self {
        match kind {
            ControllerKind::FppNftsmc => AnyController::FppNftsmc(FppNftsmc::new(gains.fpp_nftsmc, model, h_s)),
            ControllerKind::Smc => AnyController::Smc(Smc::new(gains.smc, model)),
            ControllerKind::Nftsmc => AnyController::Nftsmc(Nftsmc::new(gains.nftsmc, model, h_s)),
            ControllerKind::FtNftsmc => AnyController::FtNftsmc(FtNftsmc::new(gains.ft_nftsmc, model)),
        }
    }

    fn inner(&self) -> &dyn Controller {
        match self {
            AnyController::FppNftsmc(c) => c,
            AnyController::Smc(c) => c,
            AnyController::Nftsmc(c) => c,
            AnyController::FtNftsmc(c) => c,
        }
    }
}

impl Controller for AnyController {
    fn kind(&self) -> ControllerKind {
        self.inner().kind()
    }
    #[inline]
    fn step(&mut self, t_s: f64, m: &Measurement, r: &Reference) -> ControlOutput {
        match self {
            AnyController::FppNftsmc(c) => c.step(t_s, m, r),
            AnyController::Smc(c) => c.step(t_s, m, r),
            AnyController::Nftsmc(c) => c.step(t_s, m, r),
            AnyController::FtNftsmc(c) => c.step(t_s, m, r),
        }
    }
    fn snapshot(&self) -> ControllerSnapshot {
        self.inner().snapshot()
    }
    fn restore(&mut self, s: &ControllerSnapshot) -> bool {
        match self {
            AnyController::FppNftsmc(c) => c.restore(s),
            AnyController::Smc(c) => c.restore(s),
            AnyController::Nftsmc(c) => c.restore(s),
            AnyController::FtNftsmc(c) => c.restore(s),
        }
    }
}

/// Shared guard of every controller: finite inputs in, finite torque out, or τ = 0 with a flag.
/// Returns the flag to raise, or 0 when the inputs are usable.
#[inline]
pub(crate) fn input_flags(t_s: f64, m: &Measurement, r: &Reference) -> u32 {
    let ok = t_s.is_finite()
        && m.theta.is_finite()
        && m.pos.iter().chain(m.vel.iter()).all(|v| v.is_finite())
        && r.pos.iter().chain(r.vel.iter()).chain(r.acc.iter()).all(|v| v.is_finite());
    if ok {
        0
    } else {
        flags::NONFINITE_INPUT
    }
}

/// The safe reaction to non-finite data: zero torque, the flag, and the sliding variable as NaN
/// so a trace shows where it happened.
#[inline]
pub(crate) fn safe_output(flag: u32) -> ControlOutput {
    ControlOutput { tau: Vector2::zeros(), sigma: Vector2::new(f64::NAN, f64::NAN), flags: flag }
}

/// Finishes a step: τ from the virtual acceleration, checked for finiteness.
#[inline]
pub(crate) fn finish(
    model: &NominalModel,
    a: Vector2<f64>,
    m: &Measurement,
    sigma: Vector2<f64>,
    flags: u32,
) -> Option<ControlOutput> {
    let tau = model.torque_from_accel(&a, &m.vel, m.theta);
    if tau.iter().chain(sigma.iter()).all(|v| v.is_finite()) {
        Some(ControlOutput { tau, sigma, flags })
    } else {
        None
    }
}
