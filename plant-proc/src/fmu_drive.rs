//! An FMI 2.0 co-simulation FMU as the plant (`plant-proc --fmu MODEL.fmu --map MAP.toml`): the
//! endpoint's [`Drive`] over `fmu`. `read` gets the mapped outputs at t_k (a NaN or an absurd
//! value is the endpoint's FEEDBACK_INVALID fault, as for any drive), `write` sets the torques
//! and calls doStep(t_k, h) — its wall time is the report's plant step — and an FMU call that
//! fails is a drive fault naming the FMU and the call. Safe-stop zeroes the torques and sets the
//! mapped `brake` input to 1 (the model's own brake; an FMU without one only coasts, and the
//! endpoint's braking bound says so); the robot is at rest when u and r read exactly 0.

use contract::endpoint::drive::{fault_code, fault_kind, WHOLE_DRIVE};
use contract::endpoint::{Applied, Drive, DriveFault, Feedback};
use fmu::mapping::{Link, Mapping};
use fmu::{CoSim, Fmu};

/// The feedback fields in the order `read` fills them, the first 7 required.
const FIELDS: [&str; 14] = [
    "x_m",
    "y_m",
    "xdot_mps",
    "ydot_mps",
    "theta_rad",
    "u_mps",
    "r_radps",
    "skid_vs_mps",
    "skid_dvs_mps2",
    "slip_dul_mps2",
    "slip_dur_mps2",
    "px_n",
    "py_n",
    "md_nm",
];

pub struct FmuDrive {
    fmu: Fmu,
    name: String,
    /// (feedback field index, link) of every mapped output, and their value references.
    outputs: Vec<(usize, Link)>,
    out_vr: Vec<u32>,
    out_buf: Vec<f64>,
    torque: [Link; 2],
    torque_vr: [u32; 2],
    brake: Option<Link>,
    h_s: f64,
    /// A failed call, reported by the next `read` (write cannot return one).
    failed: Option<DriveFault>,
    last: Feedback,
    /// The fault words, made once at load (a fault's text is 'static and the tick allocates nothing).
    what_get: &'static str,
    what_step: &'static str,
}

impl FmuDrive {
    /// The FMU, initialised from t = 0 with the mapping's parameters and the run's initial pose
    /// (into the mapping's `pose` parameters, if it names them).
    pub fn new(mut fmu: Fmu, map: Mapping, h_s: f64, pose: [f64; 3]) -> Result<FmuDrive, fmu::FmuError> {
        let mut params = map.parameters.clone();
        if let Some(vr) = map.pose_vr {
            params.extend(vr.into_iter().zip(pose));
        }
        fmu.initialise(&params, 0.0)?;
        let link = |s: &str| map.link(s).cloned().expect("resolve() requires the torques");
        let torque = [link("tau_l_nm"), link("tau_r_nm")];
        let outputs: Vec<(usize, Link)> =
            FIELDS.iter().enumerate().filter_map(|(i, f)| map.link(f).map(|l| (i, l.clone()))).collect();
        let name = fmu.file.display().to_string();
        let leak = |s: String| -> &'static str { Box::leak(s.into_boxed_str()) };
        Ok(FmuDrive {
            out_vr: outputs.iter().map(|(_, l)| l.vr).collect(),
            out_buf: vec![0.0; outputs.len()],
            outputs,
            torque_vr: [torque[0].vr, torque[1].vr],
            torque,
            brake: map.link("brake").cloned(),
            h_s,
            failed: None,
            last: Feedback::default(),
            what_get: leak(format!("FMU {name}: fmi2GetReal failed")),
            what_step: leak(format!("FMU {name}: fmi2DoStep failed")),
            name,
            fmu,
        })
    }

    fn fault(what: &'static str) -> DriveFault {
        DriveFault { code: fault_code(WHOLE_DRIVE, fault_kind::OTHER, 0), what }
    }

    fn step(&mut self, t_s: f64, wheel_nm: [f64; 2], brake: bool) {
        let v = [self.torque[0].to_fmu_value(wheel_nm[0]), self.torque[1].to_fmu_value(wheel_nm[1])];
        let mut ok = self.fmu.set_real(&self.torque_vr, &v).is_ok();
        if let Some(b) = &self.brake {
            ok &= self.fmu.set_real(&[b.vr], &[b.to_fmu_value(f64::from(u8::from(brake)))]).is_ok();
        }
        ok = ok && self.fmu.do_step(t_s, self.h_s).is_ok();
        if !ok && self.failed.is_none() {
            self.failed = Some(Self::fault(self.what_step));
        }
    }
}

impl Drive for FmuDrive {
    fn name(&self) -> &str {
        &self.name
    }

    fn read(&mut self, _k: u64, _t_s: f64) -> Result<Feedback, DriveFault> {
        if let Some(f) = self.failed {
            return Err(f);
        }
        if self.fmu.get_real(&self.out_vr, &mut self.out_buf).is_err() {
            self.failed = Some(Self::fault(self.what_get));
            return Err(Self::fault(self.what_get));
        }
        let mut f = Feedback::default();
        for ((field, link), v) in self.outputs.iter().zip(&self.out_buf) {
            let x = link.from_fmu(*v);
            match field {
                0 => f.x_m = x,
                1 => f.y_m = x,
                2 => f.xdot_mps = x,
                3 => f.ydot_mps = x,
                4 => f.theta_rad = x,
                5 => f.u_mps = x,
                6 => f.r_radps = x,
                i => f.disturbance[i - 7] = x,
            }
        }
        self.last = f;
        Ok(f)
    }

    fn write(&mut self, _k: u64, t_s: f64, wheel_nm: [f64; 2]) -> Applied {
        self.step(t_s, wheel_nm, false);
        Applied { wheel_nm, saturated: false }
    }

    fn safe_stop(&mut self, _k: u64, t_s: f64) -> Applied {
        self.step(t_s, [0.0; 2], true);
        Applied::default()
    }

    fn at_rest(&self) -> bool {
        self.last.u_mps == 0.0 && self.last.r_radps == 0.0
    }
}
