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

/// Where a controller FMU's input comes from: a field of the state or of the reference at its
/// t_s (the controller role's inputs, `fmu::mapping::signals`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    X,
    Y,
    Xdot,
    Ydot,
    Theta,
    U,
    R,
    T,
    Xd,
    Yd,
    Vxd,
    Vyd,
    Axd,
    Ayd,
}

impl Source {
    fn of(signal: &str) -> Option<Source> {
        Some(match signal {
            "x_m" => Source::X,
            "y_m" => Source::Y,
            "xdot_mps" => Source::Xdot,
            "ydot_mps" => Source::Ydot,
            "theta_rad" => Source::Theta,
            "u_mps" => Source::U,
            "r_radps" => Source::R,
            "t_s" => Source::T,
            "xd_m" => Source::Xd,
            "yd_m" => Source::Yd,
            "vxd_mps" => Source::Vxd,
            "vyd_mps" => Source::Vyd,
            "axd_mps2" => Source::Axd,
            "ayd_mps2" => Source::Ayd,
            _ => return None,
        })
    }
}

pub struct FmuLaw {
    fmu: Fmu,
    traj: Trajectory,
    h_s: f64,
    id: u32,
    /// (where its value comes from, link) of every mapped input, their value references and a
    /// buffer.
    inputs: Vec<(Source, Link)>,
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
        // each input's source resolved once here, not by its name on every state
        let mut inputs: Vec<(Source, Link)> = Vec::new();
        for l in map.links.iter().filter(|l| l.to_fmu) {
            let src = Source::of(l.signal).ok_or_else(|| fmu::FmuError::Refused {
                file: fmu.file.clone(),
                reason: format!("input signal `{}`: not one controller-proc feeds", l.signal),
            })?;
            inputs.push((src, l.clone()));
        }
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

    /// The value of input `src` for this state and reference.
    fn value(st: &State, r: &common::trajectory::Reference, src: Source) -> f64 {
        match src {
            Source::X => st.x_m,
            Source::Y => st.y_m,
            Source::Xdot => st.xdot_mps,
            Source::Ydot => st.ydot_mps,
            Source::Theta => st.theta_rad,
            Source::U => st.u_mps,
            Source::R => st.r_radps,
            Source::T => st.t_s,
            Source::Xd => r.pos.x,
            Source::Yd => r.pos.y,
            Source::Vxd => r.vel.x,
            Source::Vyd => r.vel.y,
            Source::Axd => r.acc.x,
            Source::Ayd => r.acc.y,
        }
    }

    fn call(&mut self, st: &State) -> Option<()> {
        let r = self.traj.eval(st.t_s);
        for ((src, link), v) in self.inputs.iter().zip(self.in_buf.iter_mut()) {
            *v = link.to_fmu_value(Self::value(st, &r, *src));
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

#[cfg(test)]
mod tests {
    use super::Source;

    /// Every input of the controller role (the mapping accepts exactly these) has a source.
    #[test]
    fn every_controller_input_has_a_source() {
        for &(name, to_fmu, _) in fmu::mapping::signals(fmu::mapping::Role::Controller) {
            assert_eq!(Source::of(name).is_some(), to_fmu, "{name}");
        }
    }
}
