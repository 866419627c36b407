//! The latest feedback of one axis: written by its bus's receive thread, read by the tick and
//! by start-up. Every value is a [`Stamped`] pair with the time it arrived, read whole.

use crate::cansimple::{self, Firmware, Frame, Msg};
use crate::stamped::{join, split, Stamped};
use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;

/// One encoder estimate as it arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Encoder {
    pub pos_rev: f32,
    pub vel_revps: f32,
    /// When it arrived [ns]; 0 = never.
    pub at_ns: u64,
}

/// One heartbeat as it arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Heartbeat {
    pub axis_error: u32,
    pub state: u8,
    /// 0.6's procedure result (0 on 0.5.6).
    pub procedure_result: u8,
    /// When it arrived [ns]; 0 = never.
    pub at_ns: u64,
}

/// The latest feedback of one axis.
#[derive(Debug, Default)]
pub struct AxisShared {
    /// f32 position [rev] << 32 | f32 velocity [rev/s], as bits.
    pub encoder: Stamped,
    /// Procedure result << 40 | axis error << 8 | axis state (the procedure result is 0.6's).
    pub heartbeat: Stamped,
    /// 0.6 Get_Version: the frame's 8 bytes as the two words (bytes 0–3, 4–7).
    pub version: Stamped,
    /// 0.6 Get_Error: active errors, disarm reason.
    pub error: Stamped,
    /// 0.6 Get_Torques: target, estimate [N·m] as f32 bits.
    pub torques: Stamped,
    /// Get_Bus_Voltage_Current: [V], [A].
    pub bus: Stamped,
    /// 0.6 Get_Temperature: FET, motor [°C].
    pub temperature: Stamped,
    /// 0.6 TxSdo: the endpoint id, its value (the last answer to an RxSdo read).
    pub sdo: Stamped,
    /// When the last encoder estimate arrived [ns] (the receive thread's alone).
    encoder_last_ns: AtomicU64,
    /// The longest gap between two encoder estimates since the tick last took it [ns]: a gap
    /// the tick never saw as silence (it was held up too) still shows here.
    encoder_gap_max_ns: AtomicU64,
}

/// The two f32 of a value (as [`join`]ed bits).
pub fn floats(v: u64) -> (f32, f32) {
    let (a, b) = split(v);
    (f32::from_bits(a), f32::from_bits(b))
}

impl AxisShared {
    /// The last encoder estimate, read whole (`None`: a write tore every try: keep the last).
    pub fn encoder(&self) -> Option<Encoder> {
        let (v, at_ns) = self.encoder.read()?;
        let (pos_rev, vel_revps) = floats(v);
        Some(Encoder { pos_rev, vel_revps, at_ns })
    }
    /// The last heartbeat, read whole.
    pub fn heartbeat(&self) -> Option<Heartbeat> {
        let (v, at_ns) = self.heartbeat.read()?;
        Some(Heartbeat { axis_error: (v >> 8) as u32, state: v as u8, procedure_result: (v >> 40) as u8, at_ns })
    }
    /// Two words of a value and when it arrived, if one has.
    pub fn words(p: &Stamped) -> Option<(u32, u32, u64)> {
        p.read().filter(|&(_, t)| t != 0).map(|(v, t)| {
            let (a, b) = split(v);
            (a, b, t)
        })
    }
    /// The Get_Version answer, once one came, with its arrival time.
    pub fn version(&self) -> Option<(cansimple::Version, u64)> {
        let (a, b, t) = Self::words(&self.version)?;
        let [p, h0, h1, h2] = a.to_le_bytes();
        let [f0, f1, f2, u] = b.to_le_bytes();
        Some((cansimple::Version { protocol: p, hw: [h0, h1, h2], fw: [f0, f1, f2], fw_unreleased: u }, t))
    }
    /// Test helper and drive-sim-free set-up: an encoder estimate as if it had arrived at `now`.
    pub fn set_encoder(&self, pos_rev: f32, vel_revps: f32, now_ns: u64) {
        self.encoder.store(join(pos_rev.to_bits(), vel_revps.to_bits()), now_ns);
        let before = self.encoder_last_ns.swap(now_ns, Relaxed);
        if before != 0 {
            self.encoder_gap_max_ns.fetch_max(now_ns.saturating_sub(before), Relaxed);
        }
    }
    /// The longest gap between two encoder estimates since the last call [ns] (0: none).
    pub fn take_encoder_gap_ns(&self) -> u64 {
        self.encoder_gap_max_ns.swap(0, Relaxed)
    }
    /// A heartbeat as if it had arrived at `now`.
    pub fn set_heartbeat(&self, axis_error: u32, state: u8, procedure_result: u8, now_ns: u64) {
        let v = (u64::from(procedure_result) << 40) | (u64::from(axis_error) << 8) | u64::from(state);
        self.heartbeat.store(v, now_ns);
    }
}

/// A frame from the bus, to the axis it is for (the receive thread's one job besides counting).
pub fn deliver(fw: Firmware, f: &Frame, axes: &[(u8, Arc<AxisShared>)], now: u64) {
    let Some((_, a)) = axes.iter().find(|(n, _)| *n == f.node()) else { return };
    let fl = |x: f32, y: f32| join(x.to_bits(), y.to_bits());
    match cansimple::decode(fw, f) {
        Msg::Encoder { pos_rev, vel_revps, .. } => a.set_encoder(pos_rev, vel_revps, now),
        Msg::Heartbeat { axis_error, state, procedure_result, .. } => {
            a.set_heartbeat(axis_error, state, procedure_result.unwrap_or(0), now)
        }
        Msg::Version { version: v, .. } => a.version.store(
            join(
                u32::from_le_bytes([v.protocol, v.hw[0], v.hw[1], v.hw[2]]),
                u32::from_le_bytes([v.fw[0], v.fw[1], v.fw[2], v.fw_unreleased]),
            ),
            now,
        ),
        Msg::Error { active_errors, disarm_reason, .. } => a.error.store(join(active_errors, disarm_reason), now),
        Msg::Torques { target_nm, estimate_nm, .. } => a.torques.store(fl(target_nm, estimate_nm), now),
        Msg::BusVoltageCurrent { voltage_v, current_a, .. } => a.bus.store(fl(voltage_v, current_a), now),
        Msg::Temperature { fet_c, motor_c, .. } => a.temperature.store(fl(fet_c, motor_c), now),
        Msg::Sdo { endpoint_id, value, .. } => a.sdo.store(join(u32::from(endpoint_id), value), now),
        _ => {}
    }
}
