//! What the monitor's shell observes of the peers (the node list), does on their behalf
//! (scheduled stall and kill of the controller), and writes into the run's info when the state
//! machine notes a cause: the loss, the escalation, the drive fault, in words for the report.

use super::machine::{Cause, Gone, Step};
use super::signal;
use crate::output::report::{self, Loss, RunInfo, SupervisorFault};
use crate::run::collect::Collected;
use crate::run::launch::ChildProc;
use common::inject::InjectKind;
use contract::names;
use contract::{detail, ipc, phase, timing, Status};
use std::process::ExitStatus;
use verdict::catalogue::ev;

/// What the node list says of the peers (read every [`timing::DEAD_NODE_CHECK_NS`]).
#[derive(Default)]
pub(super) struct NodeWatch {
    pub plant_dead: bool,
    pub controller_dead: bool,
    plant_seen: bool,
    /// An attached plant (not our child: no exit to reap) whose node was listed and is gone:
    /// it exited.
    pub plant_vanished: bool,
    controller_seen: bool,
    /// The same for an attached controller.
    pub controller_vanished: bool,
}

impl NodeWatch {
    /// `plant_attached`, `controller_attached`: that peer is not our child, so its node is
    /// the only sign that it exited.
    pub fn check(&mut self, run_id: &str, plant_attached: bool, controller_attached: bool) {
        let Ok(nodes) = ipc::list_nodes(run_id) else { return };
        let plant = nodes.iter().find(|(n, _)| n == names::node_name::PLANT);
        let controller = nodes.iter().find(|(n, _)| n == names::node_name::CONTROLLER);
        self.plant_dead |= plant.is_some_and(|p| p.1);
        self.controller_dead |= controller.is_some_and(|c| c.1);
        if plant_attached {
            self.plant_vanished |= self.plant_seen && plant.is_none();
            self.plant_seen |= plant.is_some();
        }
        if controller_attached {
            self.controller_vanished |= self.controller_seen && controller.is_none();
            self.controller_seen |= controller.is_some();
        }
    }
}

/// Scheduled rig faults (stall, kill of the controller), keyed to the plant's simulation time.
pub(super) fn apply_faults(
    faults: &mut [SupervisorFault],
    col: &Collected,
    ctrl: Option<&ChildProc>,
    now: u64,
    event: &impl Fn(&Collected, &'static str, &str),
) {
    // an attached controller is not ours to signal: the rig refuses these faults with it
    let Some(ctrl) = ctrl else { return };
    let t_sim = col.last_state.map_or(0.0, |s| s.t_s);
    for f in faults.iter_mut() {
        if f.applied_ns.is_none() && t_sim >= f.spec.at_s && ctrl.exit.is_none() {
            f.applied_ns = Some(now);
            signal(ctrl.pid(), if f.spec.kind == InjectKind::Kill { libc::SIGKILL } else { libc::SIGSTOP });
            let kind = if f.spec.kind == InjectKind::Kill { ev::KILL } else { ev::STALL };
            event(col, kind, &format!("controller at t = {t_sim:.3} s"));
        }
        if let (Some(at), None, InjectKind::Stall) = (f.applied_ns, f.resumed_ns, f.spec.kind) {
            if now >= at + (f.spec.for_s.unwrap_or(0.0) * 1e9) as u64 {
                f.resumed_ns = Some(now);
                signal(ctrl.pid(), libc::SIGCONT);
                event(col, ev::RESUME, "controller SIGCONT");
            }
        }
    }
}

/// What the shell knows when a cause is noted, to write it into the run's info.
pub(super) struct Noted<'a> {
    pub step: &'a Step,
    pub now: u64,
    pub safe_stop_ns: Option<u64>,
    pub col: &'a Collected,
    pub ctrl_exit: Option<ExitStatus>,
    pub plant_exit: Option<ExitStatus>,
    pub remote: &'a Option<String>,
    pub run_id: &'a str,
}

/// Words for a lost controller (or the link to a remote one).
fn controller_how(gone: Gone, exit: Option<ExitStatus>, remote: &Option<String>) -> String {
    match (gone, exit, remote) {
        (Gone::Exited, Some(st), Some(_)) => {
            format!("the link to the remote controller is gone: wmr-gateway exited: {st}")
        }
        (Gone::Exited, Some(st), None) => format!("controller-proc exited: {st}"),
        (Gone::Exited, None, None) => "the attached controller's node is gone (it exited)".to_string(),
        (Gone::Silent, _, Some(ep)) => {
            format!("the link to the remote controller is lost: its heartbeat, carried by wmr-gateway ({ep}), silent for 1 s")
        }
        (Gone::Silent, _, None) => "controller heartbeat silent for 1 s".to_string(),
        _ => "controller node dead (iceoryx2)".to_string(),
    }
}

/// Words for a lost plant. `last` is its last status: a plant still READY that says it read
/// START late (`detail::START_LATE`) refused it, and the words say so, not "no state".
fn plant_how(gone: Gone, exit: Option<ExitStatus>, had_state: bool, last: Option<&Status>) -> String {
    let refused_start = last.is_some_and(|s| s.phase == phase::READY && s.detail == detail::START_LATE);
    match (gone, exit) {
        (Gone::Exited, Some(st)) => format!("plant-proc exited: {st}"),
        (Gone::Exited, None) => "the attached plant's node is gone (it exited)".to_string(),
        (Gone::NodeDead, _) => "plant node dead (iceoryx2)".to_string(),
        (Gone::Silent, _) if had_state => "no state for 2 s".to_string(),
        (Gone::Silent, _) if refused_start => format!(
            "the plant refused START: it read it more than one period after t_0 (this host stalled through the {} ms START lead)",
            timing::START_LEAD_NS / 1_000_000
        ),
        (Gone::Silent, _) => "no state in the 2 s after START".to_string(),
    }
}

/// Writes what a newly noted cause means into the run's info (the report's details); the
/// machine already decided what to send.
pub(super) fn record_cause(cause: Cause, n: &Noted, info: &mut RunInfo) {
    let last = n.col.last_state;
    match cause {
        Cause::ControllerLost => {
            let how = controller_how(n.step.controller_gone.unwrap_or(Gone::NodeDead), n.ctrl_exit, n.remote);
            let mut loss = Loss::new("controller", &how, n.now, n.col.last_torque_sent_ns);
            loss.safe_stop_commanded_ns = n.safe_stop_ns;
            // the robot was protected first; cleaning the dead node's resources takes milliseconds
            loss.stale_nodes_cleaned = ipc::clean_dead_nodes(n.run_id).unwrap_or_default();
            crate::say!("supervisor: controller lost ({how}): SAFE_STOP commanded");
            info.loss.get_or_insert(loss);
        }
        Cause::PlantLost => {
            let gone = n.step.plant_gone.unwrap_or(Gone::NodeDead);
            let how = plant_how(gone, n.plant_exit, n.col.last_state_ns > 0, n.col.plant.status.as_ref());
            let mut loss = Loss::new("plant", &how, n.now, n.col.last_state_published_ns.max(info.t0_ns));
            loss.stale_nodes_cleaned = ipc::clean_dead_nodes(n.run_id).unwrap_or_default();
            crate::say!("supervisor: plant lost ({how}): STOP sent, the run ends");
            info.loss.get_or_insert(loss);
        }
        Cause::Deadline => {
            crate::say!("supervisor: {} misses in a row: SAFE_STOP commanded", n.col.miss_run);
            let escalation = report::Escalation {
                at_s: last.map_or(0.0, |s| s.t_s),
                consecutive_misses: n.col.miss_run,
                commanded_ns: n.now,
            };
            info.escalated.get_or_insert(escalation);
        }
        Cause::DriveFault => {
            let at_s = *info.drive_fault_at_s.get_or_insert(last.map_or(0.0, |s| s.t_s));
            crate::say!("supervisor: the plant's drive failed at t = {at_s:.3} s: SAFE_STOP commanded");
        }
        Cause::ContractViolation => {
            let what = n.col.violations.first().map_or("?", |(v, _)| v.name());
            crate::say!("supervisor: contract violation ({what}): SAFE_STOP commanded");
        }
        Cause::Interrupted => crate::say!("supervisor: interrupted: STOP sent (a second signal ends at once)"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plant silent after START that says in its READY beats it read START late is named as
    /// having refused START; one that says nothing is a silent plant, as before.
    #[test]
    fn a_plant_that_read_start_late_is_named_not_silent() {
        let late = Status { phase: phase::READY, detail: detail::START_LATE, ..Default::default() };
        let how = plant_how(Gone::Silent, None, false, Some(&late));
        let lead = format!("{} ms START lead", timing::START_LEAD_NS / 1_000_000);
        assert!(how.contains("refused START") && how.contains(&lead), "{how}");
        let quiet = Status { phase: phase::READY, ..Default::default() };
        assert_eq!(plant_how(Gone::Silent, None, false, Some(&quiet)), "no state in the 2 s after START");
        assert_eq!(plant_how(Gone::Silent, None, false, None), "no state in the 2 s after START");
        // a plant that ran has no START to refuse
        let running = Status { phase: phase::RUNNING, detail: detail::START_LATE, ..Default::default() };
        assert_eq!(plant_how(Gone::Silent, None, true, Some(&running)), "no state for 2 s");
    }
}
