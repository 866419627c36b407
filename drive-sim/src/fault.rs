//! drive-sim's fault modes (`--fault SPEC`, repeatable): words separated by spaces.
//!
//! - `at=2s axis=1 error=0x200`: an axis error (on 0.6 also the disarm reason) → IDLE;
//! - `at=2s axis=2 silent`: the axis stops sending;
//! - `axis=1 refuse`: never reaches closed loop (0.6: procedure result NOT_CALIBRATED);
//! - `at=1.5s axis=1 encoder=nan`: its encoder estimates turn NaN (also `inf`, and `absurd`, a
//!   speed far beyond any motor's);
//! - 0.6 only: `at=2s axis=2 undervoltage` (its bus voltage falls to 8 V: DC_BUS_UNDER_VOLTAGE
//!   disarm) and `at=2s axis=2 overtemp` (its FET temperature rises to 125 °C:
//!   INVERTER_OVER_TEMP disarm);
//! - `at=2s axis=1 bel`: from `at`, the adapter of that axis's bus refuses every frame the host
//!   sends with BEL (SLCAN's refusal; as an adapter does in bus-off) and passes none on;
//! - `at=2s axis=1 freeze`: from `at`, the axis repeats its last encoder estimate (frames keep
//!   coming, their values stand still: a frozen encoder, or a drive that lost its sensor);
//! - `at=2s axis=1 backlog=50ms`: from `at`, the adapter of the axis's bus holds every frame for
//!   the host and hands them over at once every 50 ms (a USB-CAN adapter's backlog);
//! - `axis=1 unanswered=2`: the axis's answers to its first 2 remote requests are lost (as a
//!   USB-CAN adapter that overflows loses them; the drive answered once);
//! - `axis=1 ignore-idle=2`: the axis ignores its first 2 requests for IDLE (a lost frame, as
//!   far as the host can tell: only its heartbeat says it is still armed);
//! - `close-drops`: the adapter drops the host's frames still queued when it reads `C` (close):
//!   as CANable's slcan firmware does, closing the channel the moment it parses the line;
//! - `axis=1 jitter`: at standstill the axis's encoder estimate jitters by one count
//!   (1/8192 rev) a tick, its speed estimate by that count per ms;
//! - `at=2s axis=1 bel-cmd=0x07 times=1`: from `at`, the adapter of the axis's bus refuses (BEL)
//!   the host's next frame of command 0x07 (Set_Axis_State) to that axis and passes it not on
//!   (`times=0` or none: every one): a refusal of one frame kind, as of the IDLE request itself;
//! - `axis=1 no-watchdog`: the axis's watchdog is disabled (it never trips; on 0.6 an RxSdo read
//!   of `enable_watchdog` answers False);
//! - `drop-every=N` / `corrupt-every=N`: outgoing frames.

use anyhow::{bail, Context, Result};

#[derive(Debug, Clone, Copy, Default)]
pub struct Fault {
    pub at_s: f64,
    pub axis: Option<usize>,
    pub error: u32,
    pub silent: bool,
    pub refuse: bool,
    pub undervoltage: bool,
    pub overtemp: bool,
    /// From `at`, the adapter of the axis's bus refuses every host frame (BEL).
    pub bel: bool,
    /// From `at`, the axis reports this position and velocity instead of its own.
    pub encoder: Option<f32>,
    /// From `at`, the axis repeats its last encoder estimate.
    pub freeze: bool,
    /// From `at`, the adapter of the axis's bus hands the host its frames every this many ms.
    pub backlog_ms: u64,
    /// The axis's answers to its first this many remote requests are lost.
    pub unanswered: u32,
    /// The axis ignores this many IDLE requests.
    pub ignore_idle: u32,
    /// The adapters drop the frames queued with a `C`.
    pub close_drops: bool,
    /// The axis's encoder jitters by one count at standstill.
    pub jitter: bool,
    /// The axis has its watchdog disabled (0.6: `enable_watchdog` reads False over RxSdo).
    pub no_watchdog: bool,
    /// From `at`, the adapter refuses (BEL) the host's frames of this command to the axis.
    pub bel_cmd: Option<u8>,
    /// With `bel_cmd`: this many of them (0: every one).
    pub times: u32,
    pub drop_every: u64,
    pub corrupt_every: u64,
    pub done: bool,
}

impl Fault {
    /// A fault that acts on one axis at a time in the run (the others act from the start).
    pub fn timed(&self) -> bool {
        self.error != 0
            || self.silent
            || self.encoder.is_some()
            || self.undervoltage
            || self.overtemp
            || self.bel
            || self.bel_cmd.is_some()
            || self.freeze
            || self.backlog_ms > 0
    }
}

pub fn parse(s: &str, v6: bool) -> Result<Fault> {
    let mut f = Fault::default();
    for w in s.split_whitespace() {
        let (k, v) = w.split_once('=').unwrap_or((w, ""));
        match k {
            "at" => f.at_s = v.trim_end_matches('s').parse().with_context(|| format!("--fault {s}: at"))?,
            "axis" => f.axis = Some(v.parse().with_context(|| format!("--fault {s}: axis"))?),
            "error" => {
                f.error = u32::from_str_radix(v.trim_start_matches("0x"), 16)
                    .with_context(|| format!("--fault {s}: error (hex)"))?
            }
            "silent" => f.silent = true,
            "undervoltage" | "overtemp" if !v6 => bail!("--fault {s}: `{k}` is a 0.6 fault (run with --firmware 0.6)"),
            "undervoltage" => f.undervoltage = true,
            "overtemp" => f.overtemp = true,
            "encoder" => {
                f.encoder = Some(match v {
                    "nan" => f32::NAN,
                    "inf" => f32::INFINITY,
                    // 1e9 turns/s: no motor turns this fast, and no position is this far
                    "absurd" => 1e9,
                    _ => bail!("--fault {s}: encoder={v}: one of nan, inf, absurd"),
                })
            }
            "refuse" => f.refuse = true,
            "freeze" => f.freeze = true,
            "backlog" => {
                let ms = v.strip_suffix("ms").unwrap_or(v);
                f.backlog_ms = ms.parse().ok().filter(|&m| (1..=1000).contains(&m)).with_context(|| {
                    format!("--fault {s}: backlog={v}: milliseconds 1-1000, e.g. backlog=50ms")
                })?;
            }
            "bel" => f.bel = true,
            "unanswered" => {
                f.unanswered = v.parse().with_context(|| format!("--fault {s}: unanswered={v}: a count of requests"))?
            }
            "ignore-idle" => {
                f.ignore_idle = v.parse().with_context(|| format!("--fault {s}: ignore-idle={v}: a count of requests"))?
            }
            "close-drops" => f.close_drops = true,
            "jitter" => f.jitter = true,
            "no-watchdog" => f.no_watchdog = true,
            "bel-cmd" => {
                let hex = v.trim_start_matches("0x");
                f.bel_cmd = Some(
                    u8::from_str_radix(hex, 16)
                        .ok()
                        .filter(|c| *c < 0x20)
                        .with_context(|| format!("--fault {s}: bel-cmd={v}: a CAN Simple command, 0x00-0x1F"))?,
                );
            }
            "times" => f.times = v.parse().with_context(|| format!("--fault {s}: times={v}: a count of frames"))?,
            "drop-every" => f.drop_every = v.parse()?,
            "corrupt-every" => f.corrupt_every = v.parse()?,
            _ => bail!(
                "--fault {s}: unknown word `{k}` (at=, axis=, error=0x…, silent, refuse, unanswered=N, ignore-idle=N, close-drops, jitter, no-watchdog, bel, bel-cmd=0xCC [times=N], encoder=nan|inf|absurd, freeze, backlog=MSms, undervoltage, overtemp, drop-every=, corrupt-every=)"
            ),
        }
    }
    Ok(f)
}
