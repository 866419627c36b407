//! An FMI 2.0 co-simulation FMU as the controller (`controller-proc --fmu CONTROLLER.fmu --map
//! MAP.toml`): the endpoint's [`ControlLaw`] over `fmu`. Each state (checked by the endpoint
//! before it gets here) and the scenario's reference at its t_s go to the mapped inputs; the
//! FMU steps [t_s, t_s + h]; the mapped torques come back, read after the step or before it (the
//! mapping's `read_outputs`). A failed call or a non-finite torque is no answer for that state
//! (the plant counts a miss and reacts by its policy) and is counted, with the FMU named, in
//! what the process prints at its end. doStep's wall time per state is kept in a histogram.

use common::trajectory::Trajectory;
use contract::controller::{ControlLaw, LawOutput};
use contract::State;
use fmu::mapping::{Link, Mapping, ReadOutputs};
use fmu::{CoSim, Fmu};

pub struct FmuLaw {
    fmu: Fmu,
    traj: Trajectory,
    h_s: f64,
    id: u32,
    /// (signal, link) of every mapped input, their value references and a buffer.
    inputs: Vec<(&'static str, Link)>,
    in_vr: Vec<u32>,
    in_buf: Vec<f64>,
    /// τ_L, τ_R, then σ_x, σ_y where mapped.
    outputs: Vec<Link>,
    out_vr: Vec<u32>,
    out_buf: Vec<f64>,
    read: ReadOutputs,
    /// Calls that failed and torques that were not finite: states left without an answer.
    pub refused: u64,
    /// doStep's wall time per state [ns], 1 ns to 10 s at 3 significant digits.
    pub do_step_ns: hdrhistogram::Histogram<u64>,
}

impl FmuLaw {
    pub fn new(mut fmu: Fmu, map: Mapping, traj: Trajectory, h_s: f64, id: u32) -> Result<FmuLaw, fmu::FmuError> {
        fmu.initialise(&map.parameters, 0.0)?;
        let inputs: Vec<(&'static str, Link)> =
            map.links.iter().filter(|l| l.to_fmu).map(|l| (l.signal, l.clone())).collect();
        let mut outputs: Vec<Link> = Vec::new();
        for s in ["tau_l_nm", "tau_r_nm", "sigma_x", "sigma_y"] {
            outputs.extend(map.link(s).cloned());
        }
        let do_step_ns = hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds");
        Ok(FmuLaw {
            in_vr: inputs.iter().map(|(_, l)| l.vr).collect(),
            in_buf: vec![0.0; inputs.len()],
            out_vr: outputs.iter().map(|l| l.vr).collect(),
            out_buf: vec![0.0; outputs.len()],
            inputs,
            outputs,
            read: map.read_outputs,
            fmu,
            traj,
            h_s,
            id,
            refused: 0,
            do_step_ns,
        })
    }

    fn signal(st: &State, r: &common::trajectory::Reference, name: &str) -> f64 {
        match name {
            "x_m" => st.x_m,
            "y_m" => st.y_m,
            "xdot_mps" => st.xdot_mps,
            "ydot_mps" => st.ydot_mps,
            "theta_rad" => st.theta_rad,
            "u_mps" => st.u_mps,
            "r_radps" => st.r_radps,
            "t_s" => st.t_s,
            "xd_m" => r.pos.x,
            "yd_m" => r.pos.y,
            "vxd_mps" => r.vel.x,
            "vyd_mps" => r.vel.y,
            "axd_mps2" => r.acc.x,
            _ => r.acc.y,
        }
    }

    fn call(&mut self, st: &State) -> Option<()> {
        let r = self.traj.eval(st.t_s);
        for ((name, link), v) in self.inputs.iter().zip(self.in_buf.iter_mut()) {
            *v = link.to_fmu_value(Self::signal(st, &r, name));
        }
        self.fmu.set_real(&self.in_vr, &self.in_buf).ok()?;
        if self.read == ReadOutputs::BeforeStep {
            self.fmu.get_real(&self.out_vr, &mut self.out_buf).ok()?;
        }
        let t0 = contract::rt::now_ns();
        let stepped = self.fmu.do_step(st.t_s, self.h_s);
        let _ = self.do_step_ns.record(contract::rt::now_ns().saturating_sub(t0).max(1));
        stepped.ok()?;
        if self.read == ReadOutputs::AfterStep {
            self.fmu.get_real(&self.out_vr, &mut self.out_buf).ok()?;
        }
        Some(())
    }
}

impl ControlLaw for FmuLaw {
    fn id(&self) -> u32 {
        self.id
    }

    fn step(&mut self, st: &State) -> Option<LawOutput> {
        if self.call(st).is_none() {
            self.refused += 1;
            return None;
        }
        let v: [f64; 4] = std::array::from_fn(|i| self.outputs.get(i).map_or(0.0, |l| l.from_fmu(self.out_buf[i])));
        if !(v[0].is_finite() && v[1].is_finite()) {
            self.refused += 1;
            return None;
        }
        Some(LawOutput { wheel_nm: [v[0], v[1]], sigma: [v[2], v[3]], flags: 0 })
    }
}

impl FmuLaw {
    /// What the process prints at its end: the FMU, doStep's percentiles, what it refused.
    pub fn summary(&self) -> String {
        let h = &self.do_step_ns;
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        format!(
            "controller-proc: the FMU {}: doStep µs p50 {:.1} p99 {:.1} max {:.1} over {} states; {} states left without a torque (a failed call or a non-finite torque)",
            self.fmu.file.display(),
            us(0.5),
            us(0.99),
            h.max() as f64 / 1000.0,
            h.len(),
            self.refused
        )
    }
}
