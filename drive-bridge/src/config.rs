//! The bridge's config file (BRIDGE.toml): drive constants, CAN buses, one axis per wheel.
//! Unknown keys are errors; every error names the file, the key and the allowed range. The bus
//! load the config implies is computed here, and a config over 80 % on any bus is refused.

use crate::cansimple::Firmware;
use common::error::{Checker, ConfigError};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    /// The drives' firmware line: "0.5.6" (ODrive v3.6) or "0.6" (S1, Pro, Micro). Required:
    /// the two speak different CAN Simple protocols, and a wrong guess misreads every error.
    #[serde(default)]
    pub firmware: Option<Firmware>,
    /// Motor turns per wheel turn (n in docs/model.md).
    pub gear_ratio: f64,
    /// Motor-side torque clamp before sending [N·m].
    pub motor_torque_limit_nm: f64,
    /// An axis whose encoder estimates are silent this long is a fault [ms].
    pub feedback_timeout_ms: u64,
    /// Every axis in CLOSED_LOOP_CONTROL without error by then, or the bridge refuses to start [ms].
    pub startup_timeout_ms: u64,
    /// The drives' `encoder_rate_ms` (set on the ODrive; used for the bus load) [ms].
    #[serde(default = "one")]
    pub encoder_rate_ms: u64,
    /// The drives' `heartbeat_rate_ms` [ms].
    #[serde(default = "hundred")]
    pub heartbeat_rate_ms: u64,
    /// 0.6: the drives' `torques_msg_rate_ms` (Get_Torques; 0 = off, default 10) [ms].
    #[serde(default)]
    pub torques_rate_ms: Option<u64>,
    /// 0.6: the drives' `bus_voltage_msg_rate_ms` (Get_Bus_Voltage_Current; 0 = off, default 100) [ms].
    #[serde(default)]
    pub bus_voltage_rate_ms: Option<u64>,
    /// 0.6: the drives' `temperature_msg_rate_ms` (Get_Temperature; 0 = off, default 100) [ms].
    #[serde(default)]
    pub temperature_rate_ms: Option<u64>,
    /// A heartbeat silent this long is a fault [ms] (default 3 heartbeat periods).
    #[serde(default)]
    pub heartbeat_timeout_ms: Option<u64>,
    /// Safe-stop braking: deceleration asked of the wheels [m/s²] (contract: at most 2).
    #[serde(default = "two")]
    pub brake_decel_mps2: f64,
    /// Wheel speed under which the robot counts as at rest [m/s].
    #[serde(default = "rest")]
    pub at_rest_mps: f64,
    /// Armed and READY with no START this long: every axis IDLE and the bridge exits (4) [ms].
    #[serde(default = "minute")]
    pub ready_timeout_ms: u64,
    /// The drives' own watchdog timeout as set on them (`axis.config.watchdog_timeout`) [ms]:
    /// required unless `allow_no_watchdog` ([`crate::watchdog`]).
    #[serde(default)]
    pub watchdog_timeout_ms: Option<u64>,
    /// Arm drives without a watchdog as stated (a bench drive without one): said at start-up.
    #[serde(default)]
    pub allow_no_watchdog: bool,
    /// 0.6: the endpoint id of `axis0.config.enable_watchdog` in the drives' firmware's
    /// `flat_endpoints.json` (start-up reads it over RxSdo).
    #[serde(default)]
    pub sdo_enable_watchdog_id: Option<u16>,
    /// 0.6: the endpoint id of `axis0.config.watchdog_timeout`, from the same file.
    #[serde(default)]
    pub sdo_watchdog_timeout_id: Option<u16>,
}

fn one() -> u64 {
    1
}
fn hundred() -> u64 {
    100
}
fn two() -> f64 {
    2.0
}
fn rest() -> f64 {
    0.005
}
fn minute() -> u64 {
    60_000
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    Slcan,
    Socketcan,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    pub name: String,
    pub transport: Transport,
    /// slcan: the serial device; socketcan: the interface name (can0).
    pub device: String,
    pub bitrate: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    pub bus: String,
    pub node_id: u8,
    pub side: Side,
    /// +1 or −1: positive motor torque drives the wheel forward.
    pub direction: i8,
}

/// The most axes a bridge drives (its fault codes and its priority lane are sized for them).
pub const MAX_AXES: usize = 16;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    pub drive: DriveConfig,
    pub bus: Vec<BusConfig>,
    pub axis: Vec<AxisConfig>,
}

/// Frames per second and load of one bus.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BusLoad {
    pub bus: String,
    pub axes: usize,
    pub frames_per_s: f64,
    pub bits_per_s: f64,
    /// Share of the bitrate, worst-case stuffing.
    pub load: f64,
}

/// Largest bus load the bridge accepts.
pub const MAX_BUS_LOAD: f64 = 0.8;

impl BridgeConfig {
    pub fn load(path: &Path) -> Result<BridgeConfig, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: file.clone(), source })?;
        let c: BridgeConfig =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { file: file.clone(), message: e.to_string() })?;
        c.validate(&file)?;
        Ok(c)
    }

    /// The firmware (validated: present).
    pub fn firmware(&self) -> Firmware {
        self.drive.firmware.unwrap_or(Firmware::V0_6)
    }

    /// The 0.6 cyclic telemetry rates [ms] (torques, bus voltage, temperature); 0 = off, and
    /// all 0 on 0.5.6 (which has none of these cyclic messages).
    pub fn telemetry_rates_ms(&self) -> [u64; 3] {
        let d = &self.drive;
        match self.firmware() {
            Firmware::V0_5_6 => [0; 3],
            Firmware::V0_6 => [
                d.torques_rate_ms.unwrap_or(10),
                d.bus_voltage_rate_ms.unwrap_or(100),
                d.temperature_rate_ms.unwrap_or(100),
            ],
        }
    }

    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let d = Checker { file, prefix: "drive" };
        d.rule(
            "firmware",
            self.drive.firmware.is_some(),
            "(missing)",
            "\"0.5.6\" (ODrive v3.6) or \"0.6\" (ODrive S1, Pro, Micro): the firmware the drives run",
        )?;
        for (key, v) in [
            ("torques_rate_ms", self.drive.torques_rate_ms),
            ("bus_voltage_rate_ms", self.drive.bus_voltage_rate_ms),
            ("temperature_rate_ms", self.drive.temperature_rate_ms),
        ] {
            if let Some(v) = v {
                if self.drive.firmware == Some(Firmware::V0_5_6) {
                    d.rule(key, false, v, "absent with firmware = \"0.5.6\" (a 0.6 cyclic message)")?;
                }
                d.rule(key, v <= 1000, v, "0 (off) ≤ value ≤ 1000")?;
            }
        }
        d.positive("gear_ratio", self.drive.gear_ratio)?;
        d.positive("motor_torque_limit_nm", self.drive.motor_torque_limit_nm)?;
        d.rule(
            "feedback_timeout_ms",
            (1..=1000).contains(&self.drive.feedback_timeout_ms),
            self.drive.feedback_timeout_ms,
            "1 ≤ value ≤ 1000",
        )?;
        d.rule(
            "startup_timeout_ms",
            (1..=60_000).contains(&self.drive.startup_timeout_ms),
            self.drive.startup_timeout_ms,
            "1 ≤ value ≤ 60000",
        )?;
        d.rule(
            "encoder_rate_ms",
            (1..=100).contains(&self.drive.encoder_rate_ms),
            self.drive.encoder_rate_ms,
            "1 ≤ value ≤ 100",
        )?;
        d.rule(
            "heartbeat_rate_ms",
            (1..=1000).contains(&self.drive.heartbeat_rate_ms),
            self.drive.heartbeat_rate_ms,
            "1 ≤ value ≤ 1000",
        )?;
        // 0 would fault at tick 0; a huge one overflows once multiplied into ns after arming
        if let Some(t) = self.drive.heartbeat_timeout_ms {
            let ok = (self.drive.heartbeat_rate_ms..=60_000).contains(&t);
            d.rule("heartbeat_timeout_ms", ok, t, "heartbeat_rate_ms ≤ value ≤ 60000")?;
        }
        d.open("brake_decel_mps2", self.drive.brake_decel_mps2, 0.0, contract::timing::BRAKE_DECEL_MPS2 + 1e-12)?;
        d.positive("at_rest_mps", self.drive.at_rest_mps)?;
        d.rule(
            "ready_timeout_ms",
            (100..=3_600_000).contains(&self.drive.ready_timeout_ms),
            self.drive.ready_timeout_ms,
            "100 ≤ value ≤ 3600000",
        )?;
        self.validate_watchdog(file)?;
        let b = Checker { file, prefix: "bus" };
        b.rule("name", !self.bus.is_empty(), "(none)", "at least one [[bus]]")?;
        for (i, bus) in self.bus.iter().enumerate() {
            let key = format!("{i}.bitrate");
            let ok = match bus.transport {
                Transport::Slcan => crate::slcan::bitrate_code(bus.bitrate).is_some(),
                Transport::Socketcan => (10_000..=1_000_000).contains(&bus.bitrate),
            };
            b.rule(
                &key,
                ok,
                bus.bitrate,
                "an SLCAN rate: 10000, 20000, 50000, 100000, 125000, 250000, 500000, 800000 or 1000000",
            )?;
            b.rule(
                &format!("{i}.name"),
                self.bus.iter().filter(|o| o.name == bus.name).count() == 1,
                &bus.name,
                "unique bus names",
            )?;
            b.rule(&format!("{i}.device"), !bus.device.is_empty(), "\"\"", "a device path or interface name")?;
        }
        self.validate_axes(file)
    }

    /// The drives' watchdog as the config states it ([`crate::watchdog`]).
    fn validate_watchdog(&self, file: &str) -> Result<(), ConfigError> {
        let d = Checker { file, prefix: "drive" };
        let dr = &self.drive;
        match dr.watchdog_timeout_ms {
            // longer than the 10 ms the bridge feeds the drives at while READY
            Some(ms) => d.rule("watchdog_timeout_ms", (20..=1000).contains(&ms), ms, "20 ≤ value ≤ 1000")?,
            None => d.rule(
                "watchdog_timeout_ms",
                dr.allow_no_watchdog,
                "(missing)",
                "the drives' axis.config.watchdog_timeout in ms (20 to 1000), or allow_no_watchdog = true for a bench drive without one",
            )?,
        }
        let ids = [
            ("sdo_enable_watchdog_id", dr.sdo_enable_watchdog_id),
            ("sdo_watchdog_timeout_id", dr.sdo_watchdog_timeout_id),
        ];
        for ((key, v), (other, o)) in ids.iter().zip(ids.iter().rev()) {
            if let Some(v) = v {
                d.rule(
                    key,
                    dr.firmware == Some(Firmware::V0_6),
                    v,
                    "absent with firmware = \"0.5.6\" (no endpoint reads over CAN Simple)",
                )?;
                d.rule(key, o.is_some(), v, &format!("given with {other}: both ids or neither"))?;
                d.rule(key, *o != Some(*v), v, &format!("another id than {other}'s"))?;
            }
        }
        Ok(())
    }

    /// The `[[axis]]` tables: each on a bus, its node id and direction, the count and the sides.
    fn validate_axes(&self, file: &str) -> Result<(), ConfigError> {
        let a = Checker { file, prefix: "axis" };
        for (i, ax) in self.axis.iter().enumerate() {
            a.rule(&format!("{i}.bus"), self.bus.iter().any(|b| b.name == ax.bus), &ax.bus, "the name of a [[bus]]")?;
            a.rule(&format!("{i}.node_id"), ax.node_id <= 63, ax.node_id, "0 ≤ value ≤ 63")?;
            a.rule(&format!("{i}.direction"), ax.direction == 1 || ax.direction == -1, ax.direction, "+1 or -1")?;
            let dup = self.axis.iter().filter(|o| o.bus == ax.bus && o.node_id == ax.node_id).count() > 1;
            a.rule(&format!("{i}.node_id"), !dup, ax.node_id, "unique per bus")?;
        }
        // a fault code keeps the axis's index in 6 bits, 63 meaning the whole drive; the priority
        // lane holds the stop frames of 16 axes twice over
        a.rule("count", self.axis.len() <= MAX_AXES, self.axis.len(), "at most 16 [[axis]] tables")?;
        for side in [Side::Left, Side::Right] {
            let n = self.axis.iter().filter(|x| x.side == side).count();
            a.rule(
                "side",
                n > 0,
                format!("no {} axis", if side == Side::Left { "left" } else { "right" }),
                "at least one axis per side",
            )?;
        }
        Ok(())
    }

    /// Frames per second the drives send the host on each bus (encoder estimates,
    /// heartbeats, and on 0.6 the cyclic telemetry): how fast a backlog on the host side of
    /// the bus is produced, so how old the frames waiting in it are.
    pub fn rx_frames_per_s(&self) -> Vec<f64> {
        let rate = |ms: u64| if ms == 0 { 0.0 } else { 1000.0 / ms as f64 };
        let per_axis = rate(self.drive.encoder_rate_ms)
            + rate(self.drive.heartbeat_rate_ms)
            + self.telemetry_rates_ms().iter().map(|&ms| rate(ms)).sum::<f64>();
        self.bus.iter().map(|b| per_axis * self.axis.iter().filter(|a| a.bus == b.name).count() as f64).collect()
    }

    /// Axes on each bus at a control period of `h_s`: 1 torque frame per axis and tick, the
    /// encoder estimates and heartbeats at their rates, and on 0.6 the cyclic Get_Torques,
    /// Get_Bus_Voltage_Current and Get_Temperature. (The remote requests — Get_Version at
    /// start-up, Get_Error on a fault — are one frame per axis, once.)
    pub fn bus_loads(&self, h_s: f64) -> Vec<BusLoad> {
        self.bus
            .iter()
            .map(|b| {
                let axes = self.axis.iter().filter(|a| a.bus == b.name).count();
                let rate = |ms: u64| if ms == 0 { 0.0 } else { 1000.0 / ms as f64 };
                let [torques, bus, temperature] = self.telemetry_rates_ms();
                let eight = crate::cansimple::frame_bits(8);
                let per_axis_fps = [
                    (1.0 / h_s, eight),
                    (rate(self.drive.encoder_rate_ms), eight),
                    (rate(self.drive.heartbeat_rate_ms), eight),
                    (rate(torques), eight),
                    (rate(bus), eight),
                    (rate(temperature), eight),
                ];
                let fps: f64 = per_axis_fps.iter().map(|(f, _)| f).sum::<f64>() * axes as f64;
                let bits: f64 = per_axis_fps.iter().map(|(f, b)| f * f64::from(*b)).sum::<f64>() * axes as f64;
                BusLoad {
                    bus: b.name.clone(),
                    axes,
                    frames_per_s: fps,
                    bits_per_s: bits,
                    load: bits / f64::from(b.bitrate),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(axes_per_bus: &[(&str, u8, Side)], buses: &[&str]) -> BridgeConfig {
        BridgeConfig {
            drive: DriveConfig {
                firmware: Some(Firmware::V0_5_6),
                torques_rate_ms: None,
                bus_voltage_rate_ms: None,
                temperature_rate_ms: None,
                gear_ratio: 10.0,
                motor_torque_limit_nm: 1.0,
                ready_timeout_ms: 60_000,
                watchdog_timeout_ms: Some(50),
                allow_no_watchdog: false,
                sdo_enable_watchdog_id: None,
                sdo_watchdog_timeout_id: None,
                feedback_timeout_ms: 5,
                startup_timeout_ms: 2000,
                encoder_rate_ms: 1,
                heartbeat_rate_ms: 100,
                heartbeat_timeout_ms: None,
                brake_decel_mps2: 2.0,
                at_rest_mps: 0.005,
            },
            bus: buses
                .iter()
                .map(|n| BusConfig {
                    name: n.to_string(),
                    transport: Transport::Slcan,
                    device: "/dev/x".into(),
                    bitrate: 1_000_000,
                })
                .collect(),
            axis: axes_per_bus
                .iter()
                .map(|(b, n, s)| AxisConfig { bus: b.to_string(), node_id: *n, side: *s, direction: 1 })
                .collect(),
        }
    }

    /// `heartbeat_timeout_ms` within [heartbeat_rate_ms, 60 s]: 0 faulted at tick 0, a huge one
    /// overflowed after arming.
    #[test]
    fn a_heartbeat_timeout_out_of_range_is_refused_by_name() {
        use Side::*;
        for (t, ok) in [(0, false), (99, false), (100, true), (60_000, true), (u64::MAX, false)] {
            let mut c = cfg(&[("a", 0, Left), ("a", 1, Right)], &["a"]);
            c.drive.heartbeat_timeout_ms = Some(t);
            let r = c.validate("b.toml");
            assert_eq!(r.is_ok(), ok, "{t}: {r:?}");
            if let Err(e) = r {
                assert!(e.to_string().contains("heartbeat_timeout_ms"), "{e}");
            }
        }
    }

    #[test]
    fn four_axes_on_one_bus_at_1khz_exceed_it_two_buses_do_not() {
        use Side::*;
        let one = cfg(&[("a", 0, Left), ("a", 1, Left), ("a", 2, Right), ("a", 3, Right)], &["a"]);
        let l = one.bus_loads(1e-3);
        // 4 × (1000 torque + 1000 encoder + 10 heartbeat) frames/s
        assert!((l[0].frames_per_s - 8040.0).abs() < 1e-6);
        // 8-byte frames (the DBC's DLC), worst-case stuffing: 8040 × 135 bit ≈ 1.09 Mbit/s
        assert!(l[0].load > 1.0, "{l:?}");
        let two = cfg(&[("l", 0, Left), ("l", 1, Left), ("r", 2, Right), ("r", 3, Right)], &["l", "r"]);
        for b in two.bus_loads(1e-3) {
            assert!(b.load < MAX_BUS_LOAD, "{b:?}");
            assert!((b.frames_per_s - 4020.0).abs() < 1e-6);
        }
    }

    /// On 0.6 the cyclic telemetry adds 100 + 10 + 10 frames/s per axis at the default rates.
    #[test]
    fn the_0_6_telemetry_counts_in_the_bus_load() {
        use Side::*;
        let mut c = cfg(&[("l", 0, Left), ("l", 1, Left), ("r", 2, Right), ("r", 3, Right)], &["l", "r"]);
        c.drive.firmware = Some(Firmware::V0_6);
        for b in c.bus_loads(1e-3) {
            assert!((b.frames_per_s - 2.0 * (1000.0 + 1000.0 + 10.0 + 100.0 + 10.0 + 10.0)).abs() < 1e-6, "{b:?}");
            assert!((b.bits_per_s - b.frames_per_s * f64::from(crate::cansimple::frame_bits(8))).abs() < 1e-6);
        }
        c.drive.torques_rate_ms = Some(0);
        assert!((c.bus_loads(1e-3)[0].frames_per_s - 2.0 * 2030.0).abs() < 1e-6, "0 turns Get_Torques off");
    }

    /// What the drives send the host: the bus load's frames less the host's torques.
    #[test]
    fn the_frames_the_drives_send_are_the_load_less_the_torques() {
        use Side::*;
        for fw in [Firmware::V0_5_6, Firmware::V0_6] {
            let mut c = cfg(&[("l", 0, Left), ("l", 1, Left), ("r", 2, Right)], &["l", "r"]);
            c.drive.firmware = Some(fw);
            let (loads, rx) = (c.bus_loads(1e-3), c.rx_frames_per_s());
            for (b, (l, fps)) in [2.0, 1.0].iter().zip(loads.iter().zip(&rx)) {
                assert!((l.frames_per_s - b * 1000.0 - fps).abs() < 1e-6, "{fw:?}: {l:?} {fps}");
            }
        }
    }

    #[test]
    fn the_firmware_is_required_and_its_messages_checked() {
        let mut c = cfg(&[("a", 0, Side::Left), ("a", 1, Side::Right)], &["a"]);
        c.drive.firmware = None;
        let e = c.validate("b.toml").unwrap_err().to_string();
        assert!(e.contains("drive.firmware") && e.contains("\"0.5.6\"") && e.contains("\"0.6\""), "{e}");
        c.drive.firmware = Some(Firmware::V0_5_6);
        c.drive.torques_rate_ms = Some(10);
        let e = c.validate("b.toml").unwrap_err().to_string();
        assert!(e.contains("drive.torques_rate_ms") && e.contains("0.6"), "{e}");
        let text = "[drive]\nfirmware = \"0.7\"\n";
        let e = toml::from_str::<BridgeConfig>(text).unwrap_err().to_string();
        assert!(e.contains("0.5.6") && e.contains("0.6"), "{e}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut c = cfg(&[("a", 0, Side::Left), ("a", 1, Side::Right)], &["a"]);
        c.axis[1].direction = 2;
        let e = c.validate("b.toml").unwrap_err().to_string();
        assert!(e.contains("b.toml") && e.contains("axis.1.direction"), "{e}");
        let mut c = cfg(&[("a", 0, Side::Left), ("a", 0, Side::Right)], &["a"]);
        assert!(c.validate("b.toml").unwrap_err().to_string().contains("unique per bus"));
        c.axis[1].node_id = 1;
        c.bus[0].bitrate = 12345;
        assert!(c.validate("b.toml").unwrap_err().to_string().contains("bus.0.bitrate"));
        let c = cfg(&[("a", 0, Side::Left)], &["a"]);
        assert!(c.validate("b.toml").unwrap_err().to_string().contains("no right axis"));
    }

    /// The watchdog is stated (or allowed away, loudly), and its endpoint ids come in pairs, on
    /// 0.6 only, each named when wrong.
    #[test]
    fn the_watchdog_is_stated_and_its_endpoint_ids_come_in_pairs() {
        let base = cfg(&[("a", 0, Side::Left), ("a", 1, Side::Right)], &["a"]);
        let err = |c: &BridgeConfig| c.validate("b.toml").unwrap_err().to_string();
        let mut c = base.clone();
        c.drive.watchdog_timeout_ms = None;
        assert!(err(&c).contains("drive.watchdog_timeout_ms") && err(&c).contains("allow_no_watchdog"), "{}", err(&c));
        c.drive.allow_no_watchdog = true;
        assert!(c.validate("b.toml").is_ok());
        c.drive.watchdog_timeout_ms = Some(5);
        assert!(err(&c).contains("20 ≤ value ≤ 1000"), "{}", err(&c));
        let mut c = base.clone();
        c.drive.sdo_enable_watchdog_id = Some(201);
        assert!(err(&c).contains("drive.sdo_enable_watchdog_id") && err(&c).contains("0.5.6"), "{}", err(&c));
        c.drive.firmware = Some(Firmware::V0_6);
        assert!(err(&c).contains("both ids or neither"), "{}", err(&c));
        c.drive.sdo_watchdog_timeout_id = Some(201);
        assert!(err(&c).contains("another id than"), "{}", err(&c));
        c.drive.sdo_watchdog_timeout_id = Some(200);
        assert!(c.validate("b.toml").is_ok(), "{:?}", c.validate("b.toml"));
    }

    /// 16 axes are taken, a 17th is refused by name (a fault code keeps the axis in 6 bits).
    #[test]
    fn more_than_sixteen_axes_are_refused() {
        let axes: Vec<(&str, u8, Side)> =
            (0..17u8).map(|n| ("a", n, if n % 2 == 0 { Side::Left } else { Side::Right })).collect();
        let c = cfg(&axes[..16], &["a"]);
        assert!(c.validate("b.toml").is_ok(), "{:?}", c.validate("b.toml"));
        let c = cfg(&axes, &["a"]);
        let e = c.validate("b.toml").unwrap_err().to_string();
        assert!(e.contains("axis.count") && e.contains("17") && e.contains("at most 16"), "{e}");
    }
}
