//! The gateway's wire format: one contract message in an envelope, as one Zenoh sample.
//!
//! `magic "WG" | kind u8 | contract version u8 | gw_seq u64 LE | gw_send_ns u64 LE | payload`,
//! the payload being the message's own `#[repr(C)]` bytes (its layout pinned by the contract).
//! `gw_seq` counts the sender gateway's messages per kind, so the receiver sees a gap (lost) or a
//! step back (reordered or duplicated: dropped, never delivered out of order). `gw_send_ns` is the
//! sender gateway's clock when it put the sample on the wire.
//!
//! Every byte that arrives is untrusted: the length must be exactly the kind's, the magic and
//! version must match, and a payload is only ever copied into a plain-number struct (any bit
//! pattern is a valid value; the contract's checks judge the values afterwards).

use contract::{Command, State, Status, Torque, CONTRACT_VERSION};

pub const MAGIC: [u8; 2] = *b"WG";
pub const HEADER: usize = 2 + 1 + 1 + 8 + 8;

/// What a sample carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    State = 1,
    Torque = 2,
    Command = 3,
    StatusPlant = 4,
    StatusController = 5,
    StatusSupervisor = 6,
}

pub const KINDS: [Kind; 6] =
    [Kind::State, Kind::Torque, Kind::Command, Kind::StatusPlant, Kind::StatusController, Kind::StatusSupervisor];

impl Kind {
    pub fn from_u8(v: u8) -> Option<Kind> {
        KINDS.iter().copied().find(|k| *k as u8 == v)
    }

    /// The last part of its Zenoh key `wmr/<run id>/<name>`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::State => "state",
            Kind::Torque => "torque",
            Kind::Command => "command",
            Kind::StatusPlant => "status/plant",
            Kind::StatusController => "status/controller",
            Kind::StatusSupervisor => "status/supervisor",
        }
    }

    pub fn payload_len(self) -> usize {
        match self {
            Kind::State => size_of::<State>(),
            Kind::Torque => size_of::<Torque>(),
            Kind::Command => size_of::<Command>(),
            _ => size_of::<Status>(),
        }
    }
}

/// One decoded message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Msg {
    State(State),
    Torque(Torque),
    Command(Command),
    Status(Kind, Status),
}

impl Msg {
    pub fn kind(&self) -> Kind {
        match self {
            Msg::State(_) => Kind::State,
            Msg::Torque(_) => Kind::Torque,
            Msg::Command(_) => Kind::Command,
            Msg::Status(k, _) => *k,
        }
    }
}

/// The envelope's header fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope {
    pub gw_seq: u64,
    pub gw_send_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("{0} bytes: shorter than the header")]
    Short(usize),
    #[error("not a gateway sample (magic)")]
    Magic,
    #[error("contract v{0} on the wire, this gateway speaks v{CONTRACT_VERSION}")]
    Version(u8),
    #[error("unknown kind {0}")]
    Kind(u8),
    #[error("{kind:?}: {got} payload bytes, expected {want}")]
    Length { kind: Kind, got: usize, want: usize },
}

fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the contract's #[repr(C)] payloads (plain numbers, padding fields
    // explicit and zero), so all of its size_of::<T>() bytes are initialised.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

fn read<T: Copy>(b: &[u8]) -> T {
    assert_eq!(b.len(), size_of::<T>());
    // SAFETY: exactly size_of::<T>() bytes (asserted above; callers check the length first), and
    // every bit pattern is a valid value of a payload made only of integers and floats.
    unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
}

/// The sample for `m`, into `out` (cleared first; reused, so steady state allocates nothing).
pub fn encode(m: &Msg, env: Envelope, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.push(m.kind() as u8);
    out.push(CONTRACT_VERSION as u8);
    out.extend_from_slice(&env.gw_seq.to_le_bytes());
    out.extend_from_slice(&env.gw_send_ns.to_le_bytes());
    match m {
        Msg::State(s) => out.extend_from_slice(bytes_of(s)),
        Msg::Torque(t) => out.extend_from_slice(bytes_of(t)),
        Msg::Command(c) => out.extend_from_slice(bytes_of(c)),
        Msg::Status(_, s) => out.extend_from_slice(bytes_of(s)),
    }
}

/// A sample as it came off the wire.
pub fn decode(b: &[u8]) -> Result<(Envelope, Msg), WireError> {
    if b.len() < HEADER {
        return Err(WireError::Short(b.len()));
    }
    if b[..2] != MAGIC {
        return Err(WireError::Magic);
    }
    let kind = Kind::from_u8(b[2]).ok_or(WireError::Kind(b[2]))?;
    if u32::from(b[3]) != CONTRACT_VERSION {
        return Err(WireError::Version(b[3]));
    }
    let u = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let env = Envelope { gw_seq: u(4), gw_send_ns: u(12) };
    let p = &b[HEADER..];
    if p.len() != kind.payload_len() {
        return Err(WireError::Length { kind, got: p.len(), want: kind.payload_len() });
    }
    let m = match kind {
        Kind::State => Msg::State(read(p)),
        Kind::Torque => Msg::Torque(read(p)),
        Kind::Command => Msg::Command(read(p)),
        k => Msg::Status(k, read(p)),
    };
    Ok((env, m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn every_kind_round_trips() {
        let env = Envelope { gw_seq: 7, gw_send_ns: 123_456 };
        let msgs = [
            Msg::State(State { seq: 3, x_m: 1.5, flags: 9, ..Default::default() }),
            Msg::Torque(Torque { seq: 3, tau_l_nm: -2.0, sigma: [f64::NAN, 1.0], ..Default::default() }),
            Msg::Command(Command { seq: 1, kind: 1, t0_ns: 42, ticks: 14_000, ..Default::default() }),
            Msg::Status(Kind::StatusController, Status { role: 2, beat: 5, ..Default::default() }),
        ];
        let mut buf = Vec::new();
        for m in msgs {
            encode(&m, env, &mut buf);
            assert_eq!(buf.len(), HEADER + m.kind().payload_len());
            let (e, back) = decode(&buf).unwrap();
            assert_eq!(e, env);
            // bit for bit (NaN included)
            let mut again = Vec::new();
            encode(&back, env, &mut again);
            assert_eq!(again, buf);
        }
    }

    #[test]
    fn a_wrong_length_magic_version_or_kind_is_refused() {
        let mut buf = Vec::new();
        encode(&Msg::Torque(Torque::default()), Envelope { gw_seq: 0, gw_send_ns: 0 }, &mut buf);
        assert!(matches!(decode(&buf[..buf.len() - 1]), Err(WireError::Length { .. })));
        let mut b = buf.clone();
        b.push(0);
        assert!(matches!(decode(&b), Err(WireError::Length { .. })));
        let mut b = buf.clone();
        b[0] = b'X';
        assert_eq!(decode(&b), Err(WireError::Magic));
        let mut b = buf.clone();
        b[3] = 99;
        assert_eq!(decode(&b), Err(WireError::Version(99)));
        let mut b = buf.clone();
        b[2] = 42;
        assert_eq!(decode(&b), Err(WireError::Kind(42)));
        assert_eq!(decode(&buf[..5]), Err(WireError::Short(5)));
    }

    proptest! {
        /// Whatever arrives never panics: it decodes (and then re-encodes to the same bytes) or
        /// is refused with a reason.
        #[test]
        fn arbitrary_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..300), kind in 1u8..7) {
            let mut b = b;
            if b.len() >= HEADER {
                b[..2].copy_from_slice(&MAGIC);
                b[2] = kind;
                b[3] = CONTRACT_VERSION as u8;
            }
            if let Ok((env, m)) = decode(&b) {
                let mut again = Vec::new();
                encode(&m, env, &mut again);
                prop_assert_eq!(again, b);
            }
        }
    }
}
