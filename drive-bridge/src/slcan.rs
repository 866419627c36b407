//! SLCAN (Lawicel ASCII) framing for serial CAN adapters (CANable, USBtin class): `tIIIL<data>\r`
//! for standard frames, `rIIIL\r` for a remote request (RTR: how a host asks a 0.6 ODrive for
//! Get_Version or Get_Error), `Sn\r` bitrate, `O\r` open, `C\r` close. A host never waits for an
//! acknowledgement (CANable sends none; Lawicel sends `\r`, BEL or `z\r`), so the parser skips
//! them. The parser is a fixed buffer: a peer's bytes size nothing.

use crate::cansimple::Frame;

/// `Sn` code of a bitrate; None if SLCAN has none for it.
pub fn bitrate_code(bitrate: u32) -> Option<u8> {
    match bitrate {
        10_000 => Some(0),
        20_000 => Some(1),
        50_000 => Some(2),
        100_000 => Some(3),
        125_000 => Some(4),
        250_000 => Some(5),
        500_000 => Some(6),
        800_000 | 750_000 => Some(7),
        1_000_000 => Some(8),
        _ => None,
    }
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Writes `tIIIL<data>\r` into `out`; returns the length (at most 22).
pub fn encode(f: &Frame, out: &mut [u8; 22]) -> usize {
    out[0] = if f.rtr { b'r' } else { b't' };
    out[1] = HEX[usize::from((f.id >> 8) & 0x7)];
    out[2] = HEX[usize::from((f.id >> 4) & 0xF)];
    out[3] = HEX[usize::from(f.id & 0xF)];
    let n = usize::from(f.len.min(8));
    out[4] = b'0' + n as u8;
    if f.rtr {
        // a remote frame: the DLC asked for, no data
        out[5] = b'\r';
        return 6;
    }
    for i in 0..n {
        out[5 + 2 * i] = HEX[usize::from(f.data[i] >> 4)];
        out[6 + 2 * i] = HEX[usize::from(f.data[i] & 0xF)];
    }
    out[5 + 2 * n] = b'\r';
    6 + 2 * n
}

fn hex(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// What one line of the adapter's output was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    Frame(Frame),
    /// `\r` OK, `z`/`Z` transmit acknowledgement, or a command echo: nothing to do.
    Ack,
    /// BEL: the adapter refused a command.
    Error,
    /// Anything else (extended frames, garbage, a corrupted frame): counted, ignored.
    Bad,
}

/// Parses a line (without its terminator).
pub fn parse_line(l: &[u8]) -> Line {
    match l.first() {
        None | Some(b'z') | Some(b'Z') => Line::Ack,
        Some(&kind @ (b't' | b'r')) if l.len() >= 5 => {
            let id = match (hex(l[1]), hex(l[2]), hex(l[3])) {
                (Some(a), Some(b), Some(c)) if a <= 7 => (u16::from(a) << 8) | (u16::from(b) << 4) | u16::from(c),
                _ => return Line::Bad,
            };
            let n = match l[4] {
                b'0'..=b'8' => usize::from(l[4] - b'0'),
                _ => return Line::Bad,
            };
            if kind == b'r' {
                return if l.len() == 5 { Line::Frame(Frame::remote(id, n as u8)) } else { Line::Bad };
            }
            if l.len() != 5 + 2 * n {
                return Line::Bad;
            }
            let mut d = [0u8; 8];
            for (i, slot) in d.iter_mut().enumerate().take(n) {
                match (hex(l[5 + 2 * i]), hex(l[6 + 2 * i])) {
                    (Some(h), Some(lo)) => *slot = (h << 4) | lo,
                    _ => return Line::Bad,
                }
            }
            Line::Frame(Frame { id, len: n as u8, data: d, rtr: false })
        }
        // commands (an emulator reads the host's lines with the same parser)
        Some(b'S') | Some(b'O') | Some(b'C') | Some(b'L') | Some(b'V') | Some(b'N') => Line::Ack,
        _ => Line::Bad,
    }
}

/// A byte-stream splitter: feed bytes, get lines. Lines longer than the buffer are dropped.
pub struct Splitter {
    buf: [u8; 64],
    len: usize,
    overflow: bool,
}

impl Default for Splitter {
    fn default() -> Self {
        Splitter { buf: [0; 64], len: 0, overflow: false }
    }
}

impl Splitter {
    /// Feeds `bytes`, calling `f` with each complete line.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Line)) {
        for &b in bytes {
            match b {
                b'\r' | b'\n' => {
                    if self.overflow {
                        f(Line::Bad);
                    } else if self.len > 0 {
                        f(parse_line(&self.buf[..self.len]));
                    }
                    self.len = 0;
                    self.overflow = false;
                }
                0x07 => {
                    f(Line::Error);
                    self.len = 0;
                }
                _ if self.len < self.buf.len() => {
                    self.buf[self.len] = b;
                    self.len += 1;
                }
                _ => self.overflow = true,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_round_trips() {
        let f = Frame::new(0x06E, &[0, 0, 0x40, 0x3F]);
        let mut out = [0u8; 22];
        let n = encode(&f, &mut out);
        assert_eq!(&out[..n], b"t06E40000403F\r");
        let mut got = Vec::new();
        Splitter::default().feed(&out[..n], |l| got.push(l));
        assert_eq!(got, vec![Line::Frame(f)]);
    }

    /// A remote request (how a 0.6 host asks for Get_Error): `r`, id, DLC, no data.
    #[test]
    fn a_remote_request_round_trips_and_carries_no_data() {
        let f = Frame::remote(0x043, 8);
        let mut out = [0u8; 22];
        let n = encode(&f, &mut out);
        assert_eq!(&out[..n], b"r0438\r");
        let mut got = Vec::new();
        Splitter::default().feed(b"r0438\rr04380011\rr043\r", |l| got.push(l));
        assert_eq!(got, vec![Line::Frame(f), Line::Bad, Line::Bad]);
    }

    #[test]
    fn acks_errors_and_garbage_are_told_apart() {
        let mut got = Vec::new();
        Splitter::default().feed(b"\rz\r\x07t12\rT0000012300\rt1230\rt12325\rt06E10Z\r", |l| got.push(l));
        assert_eq!(
            got,
            vec![
                Line::Ack,
                Line::Error,
                Line::Bad,
                Line::Bad,
                Line::Frame(Frame::new(0x123, &[])),
                Line::Bad,
                Line::Bad
            ]
        );
    }

    #[test]
    fn an_overlong_line_is_dropped_not_stored() {
        let mut got = Vec::new();
        let mut s = Splitter::default();
        s.feed(&[b'x'; 500], |l| got.push(l));
        s.feed(b"\rt0010\r", |l| got.push(l));
        assert_eq!(got, vec![Line::Bad, Line::Frame(Frame::new(1, &[]))]);
    }

    #[test]
    fn bitrates() {
        assert_eq!(bitrate_code(1_000_000), Some(8));
        assert_eq!(bitrate_code(500_000), Some(6));
        assert_eq!(bitrate_code(123), None);
    }
}
