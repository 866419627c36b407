//! `--trace-ms`: the first frames on the bus, both ways, as a bus analyser shows them.

use drive_bridge::cansimple::{self, decode, Firmware, Frame};
use drive_bridge::slcan;

/// The first frames on the bus, printed (`--trace-frames`).
/// From the host's first frame on; the drives' encoder estimates (one per axis and ms) are
/// left out, so what shows is the start-up exchange.
pub struct Trace {
    pub fw: Firmware,
    /// How long to trace [ns] (0: not at all).
    pub for_ns: u64,
    pub t0_ns: u64,
}

impl Trace {
    pub fn frame(&mut self, bus: usize, dir: &str, f: &Frame, now: u64) {
        let host = dir.starts_with("host");
        let over = self.t0_ns != 0 && now.saturating_sub(self.t0_ns) > self.for_ns;
        if self.for_ns == 0 || over || (self.t0_ns == 0 && !host) || f.cmd() == cansimple::cmd::GET_ENCODER_ESTIMATES {
            return;
        }
        if self.t0_ns == 0 {
            self.t0_ns = now;
        }
        let mut out = [0u8; 22];
        let n = slcan::encode(f, &mut out);
        let text = String::from_utf8_lossy(&out[..n - 1]);
        let what = match decode(self.fw, f) {
            cansimple::Msg::Other { .. } => String::new(),
            m => format!("  {}", m.words(self.fw)),
        };
        println!(
            "drive-sim: frame {:>9.3} ms bus {bus} {dir} node {:>2} cmd 0x{:02X} {text}{what}",
            now.saturating_sub(self.t0_ns) as f64 / 1e6,
            f.node(),
            f.cmd()
        );
    }
}
