//! The plant role of `conform`: one connection to one run of the plant, as the controller and
//! the supervisor, and the rules of READY (the played run is in [`play`]).

use super::{rule, timing_rule, Args, Commander, Rule};
use crate::run::collect::Seen;
use contract::ipc::{self, Heartbeat, Services};
use contract::names::{self, service as s};
use contract::rt::{now_ns, sleep_until_ns};
use contract::{phase, role, timing, State, Torque};

/// One connection to one run of the plant.
pub(super) struct Phase {
    _node: ipc::IpcNode,
    hb: Heartbeat,
    cmd: Commander,
    torque: ipc::Pub<Torque>,
    torque_notify: ipc::Notifier,
    state_sub: ipc::Sub<State>,
    state_listen: ipc::Listener,
    status: ipc::Sub<contract::Status>,
    seen: Seen,
    /// READY beats: count and the longest gap between two [ns].
    ready: (u64, u64),
}

impl Phase {
    pub(super) fn connect(a: &Args, _scn: &common::scenario::Scenario) -> anyhow::Result<Phase> {
        let node = ipc::node(&a.run_id, names::node_name::SUPERVISOR)?;
        let svc = Services::open(&node, "supervisor conform")?;
        let mut p = Phase {
            hb: Heartbeat::new(&svc.status_supervisor, role::SUPERVISOR, s::STATUS_SUPERVISOR)?,
            cmd: Commander::open(&svc)?,
            torque: ipc::publisher(&svc.torque, s::TORQUE)?,
            torque_notify: ipc::notifier(&svc.torque_event, s::TORQUE_EVENT)?,
            state_sub: ipc::subscriber(&svc.state, names::MONITOR_BUFFER, s::STATE)?,
            state_listen: ipc::listener(&svc.state_event, s::STATE_EVENT)?,
            status: ipc::subscriber(&svc.status_plant, 64, s::STATUS_PLANT)?,
            _node: node,
            seen: Seen::default(),
            ready: (0, 0),
        };
        // READY, then watch the beats for 200 ms
        let give_up = now_ns() + a.connect_timeout_ms * 1_000_000;
        let mut last_ready = 0u64;
        let mut watch_until = None;
        loop {
            p.hb.beat(phase::READY);
            while let Some(st) = ipc::receive(&p.status) {
                p.seen.note(st, now_ns());
                if st.phase == phase::READY {
                    if last_ready > 0 {
                        p.ready.1 = p.ready.1.max(st.t_ns.saturating_sub(last_ready));
                    }
                    last_ready = st.t_ns;
                    p.ready.0 += 1;
                    watch_until.get_or_insert(now_ns() + 200_000_000);
                }
            }
            if watch_until.is_some_and(|t| now_ns() >= t) && svc.state.dynamic_config_publishers() {
                return Ok(p);
            }
            super::refused(&a.run_id)?;
            if now_ns() > give_up {
                anyhow::bail!("no plant announced READY on run `{}` within {} ms", a.run_id, a.connect_timeout_ms);
            }
            sleep_until_ns(now_ns() + 1_000_000);
        }
    }

    fn command(&mut self, kind: u32, t0_ns: u64, ticks: u64) {
        self.cmd.send(kind, t0_ns, ticks);
    }

    pub(super) fn ready_rules(&self, rules: &mut Vec<Rule>) {
        let st = self.seen.status.unwrap_or_default();
        rule(
            rules,
            "status: role and version",
            st.role == role::PLANT && st.contract_version == contract::CONTRACT_VERSION,
            format!("role {} v{}", role::name(st.role), st.contract_version),
            format!("plant v{}", contract::CONTRACT_VERSION),
        );
        rule(rules, "READY announced", self.ready.0 >= 2, format!("{} beats in 200 ms", self.ready.0), "≥ 2 beats");
        timing_rule(
            rules,
            "READY beat period",
            self.ready.1 <= timing::READY_PERIOD_MAX_NS,
            format!("longest gap {:.1} ms", self.ready.1 as f64 / 1e6),
            format!("≤ {} ms", timing::READY_PERIOD_MAX_NS / 1_000_000),
        );
    }
}

trait Publishers {
    fn dynamic_config_publishers(&self) -> bool;
}
impl Publishers for ipc::PubSub<State> {
    fn dynamic_config_publishers(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        self.dynamic_config().number_of_publishers() >= 1
    }
}

#[path = "plant_play.rs"]
mod play;
