//! The report values a criterion may name (`metric = "…"`), and which modes measure each: the
//! control metrics both SIL and the rig report, the rig's own figures, and the timing figures
//! that only a run on a clock has. Paths are report.json's dotted paths; in a pattern `#` is an
//! array index, `*` one key, `**` any rest, and `a|b` either of two keys. The supervisor's
//! tests check every numeric leaf of a real SIL and rig report against this list.

use crate::suite::Mode;

/// Who measures a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Has {
    /// SIL and the rig (the control metrics, computed by the same code).
    All,
    /// The rig (lockstep, rt, bench).
    Rig,
    /// A run on a clock (rt, bench): wall-time figures. Lockstep measures them too, but with no
    /// clock to keep they say nothing of the rig's timing.
    Clock,
}

const HIST: &str = "count|p50|p90|p99|p999|max";

/// The known paths, most specific first.
const METRICS: &[(&str, Has)] = &[
    ("settling_time_s_10mm|settling_time_s_2mm|rms_error_m_after_1s|max_error_m_after_3s", Has::All),
    ("max_error_to_bound_ratio|torque_total_variation_after_1s|peak_torque_nm", Has::All),
    ("clamp_events|saturation_events|nonfinite_events", Has::All),
    ("final_state.#", Has::All),
    ("initial.#", Has::All),
    ("samples|exit_code|trace_complete|command_send_retries", Has::Rig),
    ("timing.cycles|step_us|deadline_us|ticks_per_s|torques_after_join", Has::Rig),
    ("timing.deadline_misses.rejected", Has::Rig),
    ("timing.deadline_misses.total|safe_stop_ticks|longest_consecutive|late_discarded", Has::Clock),
    ("timing.deadline_misses.per_second.#", Has::Clock),
    ("timing.wall_s", Has::Clock),
    ("timing.wake_lateness_us|loop_latency_us|controller_compute_us|plant_step_us.HIST", Has::Clock),
    ("pids.supervisor|plant|controller", Has::Rig),
    ("messages.*.received|used|violating", Has::Rig),
    ("monitor.**", Has::Rig),
    ("recording.**", Has::Rig),
    ("escalation.at_s|consecutive_misses|commanded_ns", Has::Rig),
    ("plant_watchdog_safe_stop_at_s|live_injections_overflow|warmup_ticks_discarded", Has::Rig),
    ("allocations.plant_loop|controller_loop|plant_loop_iceoryx2|controller_loop_iceoryx2", Has::Rig),
    ("loss.**", Has::Rig),
    ("drive_fault.**", Has::Rig),
    ("injections.#.**", Has::Rig),
    ("link.**", Has::Rig),
    ("run_end.**", Has::Rig),
    ("rt_in_effect.**", Has::Rig),
    ("peer_settings.**", Has::Rig),
    ("scenario_resolved.**", Has::Rig),
    ("versions.**", Has::Rig),
];

/// The pattern's segments, each a list of the keys it takes at its level (`timing.a|b.HIST` is
/// timing.a.p99, timing.b.count, …).
fn segments(pattern: &str) -> Vec<Vec<String>> {
    pattern.replace("HIST", HIST).split('.').map(|s| s.split('|').map(str::to_string).collect()).collect()
}

fn matches(pattern: &str, path: &str) -> bool {
    let segs = segments(pattern);
    let parts: Vec<&str> = path.split('.').collect();
    for (i, seg) in segs.iter().enumerate() {
        if seg.len() == 1 && seg[0] == "**" {
            return parts.len() > i;
        }
        let Some(p) = parts.get(i) else { return false };
        let ok = seg.iter().any(|s| match s.as_str() {
            "#" => p.parse::<usize>().is_ok(),
            "*" => !p.is_empty(),
            s => s == *p,
        });
        if !ok {
            return false;
        }
    }
    parts.len() == segs.len()
}

/// Who measures `path` (None: no report has it).
pub fn has(path: &str) -> Option<Has> {
    METRICS.iter().find(|(p, _)| matches(p, path)).map(|(_, h)| *h)
}

/// Every concrete path of the list (an index as 0, a key as `…`), for "did you mean".
fn examples() -> Vec<String> {
    let mut out = Vec::new();
    for (p, _) in METRICS {
        let mut paths = vec![String::new()];
        for seg in segments(p) {
            let mut next = Vec::new();
            for base in &paths {
                for s in &seg {
                    let s = match s.as_str() {
                        "#" => "0",
                        "*" | "**" => "…",
                        s => s,
                    };
                    next.push(if base.is_empty() { s.to_string() } else { format!("{base}.{s}") });
                }
            }
            paths = next;
        }
        out.extend(paths);
    }
    out
}

/// Whether some mode reports `path`; the problem's range if none does.
pub fn known(path: &str) -> Result<(), String> {
    if has(path).is_some() {
        return Ok(());
    }
    let ex = examples();
    Err(format!(
        "a value a report holds (docs/testing.md, \"Metrics\"){}",
        nearest(path, ex.iter().map(String::as_str))
    ))
}

/// Why `mode` cannot measure `path` (None: it can).
pub fn cannot(mode: Mode, path: &str) -> Option<String> {
    match (has(path)?, mode) {
        (Has::Rig | Has::Clock, Mode::Sil) => Some(format!("sil does not measure `{path}`")),
        (Has::Clock, Mode::Lockstep) => {
            Some(format!("lockstep has no clock: `{path}` is a wall-time figure, no measure of the rig's timing there"))
        }
        _ => None,
    }
}

/// `, did you mean `x`?` for the known name nearest to `name` (none when nothing is near).
pub fn nearest<'a>(name: &str, known: impl Iterator<Item = &'a str>) -> String {
    let best = known.map(|k| (edits(name, k), k)).min();
    match best {
        Some((d, k)) if d <= name.chars().count().max(3) / 2 + 1 => format!(", did you mean `{k}`?"),
        _ => String::new(),
    }
}

/// Levenshtein distance.
fn edits(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let keep = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(keep + 1);
            prev = keep;
        }
    }
    row[b.len()]
}
