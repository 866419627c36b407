//! Reading a run back from its `run.mcap`: the `/wmr/state` and `/wmr/torque` channels decoded
//! (with prost-reflect, through the schemas this build writes: a file whose schema differs is
//! refused with an error, never parsed — prost-reflect panics on some damaged descriptors, found
//! by the `run_folder` fuzz target, and a release build aborts on a panic) into the contract's
//! `State` and `Torque`, streamed from the file and joined tick by tick — so `export`, `replay` and the
//! plots of `report` read an hour-long run in the memory of a few chunks.

use crate::run::join::{Joined, TickJoin};
use anyhow::{anyhow, Context, Result};
use contract::{State, Torque};
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};
use std::path::Path;

/// A field as f64 (NaN when absent: a reader of an older file sees the gap, never a zero).
fn f(m: &DynamicMessage, name: &str) -> f64 {
    m.get_field_by_name(name).and_then(|v| v.as_f64()).unwrap_or(f64::NAN)
}

/// An unsigned field of either width.
fn u(m: &DynamicMessage, name: &str) -> u64 {
    match m.get_field_by_name(name).as_deref() {
        Some(Value::U64(v)) => *v,
        Some(Value::U32(v)) => u64::from(*v),
        _ => 0,
    }
}

fn state_of(m: &DynamicMessage) -> State {
    State {
        seq: u(m, "seq"),
        t_nominal_ns: u(m, "t_nominal_ns"),
        t_wake_ns: u(m, "t_wake_ns"),
        t_publish_ns: u(m, "t_publish_ns"),
        t_s: f(m, "t_s"),
        x_m: f(m, "x_m"),
        y_m: f(m, "y_m"),
        xdot_mps: f(m, "xdot_mps"),
        ydot_mps: f(m, "ydot_mps"),
        theta_rad: f(m, "theta_rad"),
        u_mps: f(m, "u_mps"),
        r_radps: f(m, "r_radps"),
        disturbance: [
            f(m, "skid_vs_mps"),
            f(m, "skid_dvs_mps2"),
            f(m, "slip_dul_mps2"),
            f(m, "slip_dur_mps2"),
            f(m, "px_n"),
            f(m, "py_n"),
            f(m, "md_nm"),
        ],
        prev_applied_wheel_nm: [f(m, "prev_applied_left_nm"), f(m, "prev_applied_right_nm")],
        prev_step_ns: u(m, "prev_step_ns"),
        flags: u(m, "flags") as u32,
        _pad: 0,
        misses_total: u(m, "misses_total"),
        rejected_total: u(m, "rejected_total"),
        late_total: u(m, "late_total"),
        saturated_total: u(m, "saturated_total"),
    }
}

fn torque_of(m: &DynamicMessage) -> Torque {
    Torque {
        seq: u(m, "seq"),
        tau_l_nm: f(m, "tau_l_nm"),
        tau_r_nm: f(m, "tau_r_nm"),
        t_receive_ns: u(m, "t_receive_ns"),
        t_send_ns: u(m, "t_send_ns"),
        sigma: [f(m, "sigma_x"), f(m, "sigma_y")],
        flags: u(m, "flags") as u32,
        controller_id: u(m, "controller_id") as u32,
    }
}

/// A recorded state or torque, in file order.
#[derive(Debug, Clone, Copy)]
pub enum Msg {
    State(State),
    Torque(Torque),
}

/// The largest MCAP record a reader accepts [bytes].
pub const RECORD_LENGTH_LIMIT: usize = 64 << 20;

/// The descriptor of one of our own channels, from the schema this build writes for it.
pub(crate) struct Own {
    pub(crate) name: String,
    pub(crate) data: Vec<u8>,
    pub(crate) desc: MessageDescriptor,
}

pub(crate) fn own<T: foxglove::Encode>() -> Result<Own> {
    let s = T::get_schema().ok_or_else(|| anyhow!("no schema"))?;
    let pool = DescriptorPool::decode(s.data.as_ref()).context("this build's own schema")?;
    let desc = pool.get_message_by_name(&s.name).ok_or_else(|| anyhow!("no {}", s.name))?;
    Ok(Own { name: s.name, data: s.data.into_owned(), desc })
}

/// The Header record (the first after the magic) with string lengths that fit inside it. The
/// mcap crate's parser reserves as many bytes as a string's length claims (a u32: up to 4 GiB)
/// before it reads; the `run_folder` fuzz target found a damaged Header that asked for 4.2 GB.
/// A file too short to hold a header, or whose first record is something else, is left to the
/// reader to judge.
pub(crate) fn check_header(path: &Path) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut b = [0u8; 21];
    if f.read_exact(&mut b).is_err() || b[8] != 0x01 {
        return Ok(());
    }
    let len = u64::from_le_bytes(b[9..17].try_into().unwrap_or_default());
    let profile = u64::from(u32::from_le_bytes(b[17..21].try_into().unwrap_or_default()));
    let mut lib = [0u8; 4];
    let lib_len = match f.seek(SeekFrom::Start(21 + profile)).and_then(|_| f.read_exact(&mut lib)) {
        Ok(()) => u64::from(u32::from_le_bytes(lib)),
        Err(_) => u64::MAX,
    };
    if profile.saturating_add(4) > len || (profile + 4).saturating_add(4).saturating_add(lib_len) > len {
        return Err(anyhow!(
            "{}: not a readable MCAP file: its header's strings claim more than the {len} bytes it holds",
            path.display()
        ));
    }
    Ok(())
}

/// Streams every recorded state and torque of `path` to `each`, in file order. A file that ends
/// early (its writer killed: no footer, a chunk cut short) is read up to its last complete
/// record: the answer says where the readable part ended and why. One killed before its first
/// chunk was flushed (in its first [`crate::output::mcap::FLUSH_PERIOD_MS`]) holds its header and part of a
/// chunk: cut after 0 messages. A file whose start (magic and header) cannot be read is an error.
pub fn each_message(path: &Path, mut each: impl FnMut(Msg)) -> Result<Cut> {
    check_header(path)?;
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let (own_state, own_torque) =
        (own::<crate::output::mcap_msgs::StateMsg>()?, own::<crate::output::mcap_msgs::TorqueMsg>()?);
    // a damaged length field must not size an allocation: no record of ours comes near this
    // (chunks are flushed every 250 ms); the fuzzer found a file that asked for 1.4e18 bytes
    let options = mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(RECORD_LENGTH_LIMIT);
    let reader = mcap::io::MessageReader::new_with_options(std::io::BufReader::with_capacity(1 << 20, file), options);
    for (read, m) in reader.enumerate() {
        let m = match m {
            Ok(m) => m,
            // the header was checked: what follows it is a recording cut short, however early
            Err(e) => return Ok(Cut { after_messages: Some(read as u64), why: Some(e.to_string()) }),
        };
        let topic = m.channel.topic.as_str();
        let is_state = topic == "/wmr/state";
        if !is_state && topic != "/wmr/torque" {
            continue;
        }
        let schema = m.channel.schema.as_ref().ok_or_else(|| anyhow!("{topic}: no schema"))?;
        let ours = if is_state { &own_state } else { &own_torque };
        if schema.name != ours.name || schema.data.as_ref() != ours.data.as_slice() {
            return Err(anyhow!(
                "{}: the schema of {topic} is not the one this build writes (a damaged file, or one written by another version of wmr-hil: read it with that version)",
                path.display()
            ));
        }
        let msg = DynamicMessage::decode(ours.desc.clone(), m.data.as_ref())
            .with_context(|| format!("{topic}: a message does not decode"))?;
        each(if is_state { Msg::State(state_of(&msg)) } else { Msg::Torque(torque_of(&msg)) });
    }
    Ok(Cut::default())
}

/// Where a recording's readable part ended, if before its end.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Cut {
    /// Messages read before the damage (None: the file is whole).
    pub after_messages: Option<u64>,
    pub why: Option<String>,
}

/// What a joined read of a recording saw.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadCounts {
    pub states: u64,
    pub torques: u64,
    /// States and torques whose tick is beyond the run's last (seq > N): a damaged file; skipped,
    /// so that a damaged seq cannot make the join step through billions of missing ticks.
    pub beyond_run: u64,
    /// Torques whose tick was already joined, or far ahead of the states (see `TickJoin`).
    pub torques_unjoined: u64,
}

/// [`ReadCounts`] and where the file's readable part ended.
#[derive(Debug, Clone, Default)]
pub struct Read {
    pub counts: ReadCounts,
    pub cut: Cut,
}

/// Streams the recording of `path` through the tick join: `each` gets every tick below the
/// newest recorded state, in order (as the run's own analysis joined them); with `through_newest`
/// the newest state's tick too. `ticks` is the run's N (its scenario's): a state or torque whose
/// seq is beyond it is counted in [`ReadCounts::beyond_run`] and skipped, as the run's own checks
/// refuse it.
pub fn each_tick(path: &Path, through_newest: bool, ticks: u64, each: impl FnMut(&Joined)) -> Result<ReadCounts> {
    Ok(each_tick_of_cut(path, through_newest, ticks, each)?.counts)
}

/// As [`each_tick`], saying where an unfinished recording's readable part ended.
pub fn each_tick_of_cut(path: &Path, through_newest: bool, ticks: u64, mut each: impl FnMut(&Joined)) -> Result<Read> {
    let mut join = TickJoin::new(crate::run::join::JOIN_LAG);
    let mut c = ReadCounts::default();
    let cut = each_message(path, |m| match m {
        Msg::State(s) if s.seq > ticks => c.beyond_run += 1,
        Msg::Torque(t) if t.seq > ticks => c.beyond_run += 1,
        Msg::State(s) => {
            c.states += 1;
            join.push_state(s, &mut each);
        }
        Msg::Torque(t) => {
            c.torques += 1;
            join.push_torque(t);
        }
    })?;
    if through_newest {
        join.finish_all(&mut each);
    } else {
        join.finish(&mut each);
    }
    c.torques_unjoined = join.torques_unjoined;
    Ok(Read { counts: c, cut })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::mcap::{Rec, Recorder, RunClock};

    /// A state whose seq is beyond the run's N (a damaged file: found by the `run_folder` fuzz
    /// target, a seq near 2^30 in a 16 kB file) is skipped and counted; before, the join stepped
    /// through every tick up to it as missing and the analysis grew a 5 GB vector.
    #[test]
    fn a_state_beyond_the_runs_last_tick_is_skipped_and_counted() {
        let scn =
            common::scenario::Scenario::from_toml(include_str!("../../../scenarios/u-shape.toml"), "u-shape").unwrap();
        let dir = std::env::temp_dir().join(format!("wmr-beyond-run-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let _ = std::fs::remove_file(&path);
        let rec = Recorder::start(&path, &scn, RunClock { lockstep: true, h_ns: 1_000_000 }, None).unwrap();
        for seq in [0, 1, 2, 50_000, 3] {
            rec.tap.send(Rec::State(State { seq, ..Default::default() }, 0));
        }
        rec.finish();
        let mut joined = 0u64;
        let counts = each_tick(&path, true, scn.ticks(), |_| joined += 1).unwrap();
        assert_eq!(counts.beyond_run, 1);
        assert_eq!(counts.states, 4);
        assert_eq!(joined, 4, "ticks 0..=3, none of the damaged state's");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
