//! A signal criterion: `always`, `eventually` or `never` within a bound over a window, judged
//! only on evidence. The window is the one asked for (a whole-run or open window ends at the
//! run's planned end); the samples must *cover* it — one within the topic's edge tolerance of
//! each end (½h for a per-tick topic) and no gap inside longer than two periods — or `always`
//! and `never` fail ("recording covers [a, b] of [from, to]"; `eventually` passes on a sample
//! that satisfies it, wherever the recording stopped). Coverage is the topic's messages' (its
//! `seq`): an optional field a message leaves empty (a missed tick's latency) is not judged and
//! is no hole in the recording. The value kept: `always`, the sample of
//! least margin; `never`, the sample nearest the forbidden region; `eventually`, the time from
//! the window's start to the first sample that satisfies it (held to `max` = the window's
//! length).

use super::event::anchor_time;
use super::{judged, Judgement, Recording, Verdict};
use crate::catalogue::{self, Need, Topic};
use crate::suite::{Bound, Direction, Expect, Temporal, Window};

fn split(signal: &str) -> (&str, &str) {
    signal.rsplit_once('.').unwrap_or((signal, ""))
}

/// Why `rec`'s mode cannot have `topic.field` (a skip), or None.
fn cannot(rec: &Recording, t: Option<&Topic>, topic: &str, field: &str) -> Option<String> {
    let mode = rec.mode.name();
    let Some(t) = t else { return Some(format!("{mode} does not record {topic}")) };
    if !t.fields.contains(&field) {
        return Some(format!("{mode} does not record `{field}` of {topic}"));
    }
    if t.clock_fields.contains(&field) && !rec.mode.has_clock() {
        return Some(format!(
            "{mode} has no clock: {topic}.{field} is a wall-time figure, no measure of the rig there"
        ));
    }
    let written = crate::eval::lookup(&rec.report, "recording.messages").and_then(|m| m.get(topic)?.as_u64());
    if t.need == Need::WithDrive && !rec.topics.contains(topic) && written.unwrap_or(0) == 0 {
        return Some(format!("this run had no drive: report.json's recording holds no {topic} message"));
    }
    None
}

/// Why the folder does not hold a topic its mode must have (an error).
fn missing(rec: &Recording, topic: &str) -> String {
    if let Some(why) = rec.unreadable.get(topic) {
        return why.clone();
    }
    let written = crate::eval::lookup(&rec.report, "recording.messages").and_then(|m| m.get(topic)?.as_u64());
    match written {
        Some(n) if n > 0 => format!("the run wrote {n} {topic} messages and the folder holds none of them"),
        _ => format!("the folder holds no {topic}, which a {} run records", rec.mode.name()),
    }
}

/// The window asked for, in words too; Err: the judgement (its anchor never came).
fn window(e: &Expect, rec: &Recording, b: &Bound, w: &Window) -> Result<(f64, f64, String), Box<Judgement>> {
    Ok(match w {
        Window::Whole => (0.0, rec.end_s, "the whole run".to_string()),
        Window::Span { from_s, to_s } => (*from_s, *to_s, format!("[{from_s}, {to_s}] s")),
        Window::After { after, for_s } => {
            let Some(t) = anchor_time(rec, after) else {
                let limit = format!("{} over {for_s} s after {after}", b.describe());
                // SIL has its injections and its times, not the supervisor's events
                let sil_event =
                    !rec.mode.has_supervisor() && !after.starts_with("injection:") && !after.starts_with("t=");
                let (v, why) = if sil_event {
                    (Verdict::Skipped, format!("sil has no supervisor: no `{after}`"))
                } else {
                    (Verdict::Error, format!("`{after}` never happened: the case did not run as written"))
                };
                return Err(Box::new(judged(e, v, String::new(), limit, why)));
            };
            let to = if for_s.is_finite() { t + for_s } else { rec.end_s };
            (t, to, format!("{for_s} s after {after} (t = {t:.3} s)"))
        }
    })
}

/// Whether the samples cover [from, to]; the failure's words if not.
fn coverage(s: &[(f64, f64)], all_t: &[f64], from: f64, to: f64, edge_s: f64, gap_s: f64) -> Result<(), String> {
    let eps = 1e-9 * to.abs().max(1.0);
    let near = |x: f64| all_t.iter().any(|t| (t - x).abs() <= edge_s + eps);
    let (first, last) = (s.first().map(|p| p.0), s.last().map(|p| p.0));
    if !near(from) || !near(to) {
        return Err(match (first, last) {
            (Some(a), Some(b)) => format!("recording covers [{a:.3}, {b:.3}] of [{from:.3}, {to:.3}] s"),
            _ => format!("no sample in [{from:.3}, {to:.3}] s"),
        });
    }
    let gaps = s.windows(2).map(|p| (p[1].0 - p[0].0, p[0].0));
    if let Some((g, at)) = gaps.filter(|(g, _)| *g > gap_s + eps).max_by(|a, b| a.0.total_cmp(&b.0)) {
        return Err(format!("gap of {:.1} ms at t = {at:.3} s", g * 1e3));
    }
    Ok(())
}

pub(super) fn judge(e: &Expect, rec: &Recording, name: &str, temporal: Temporal, b: &Bound, w: &Window) -> Judgement {
    let (from_s, to_s, wtext) = match window(e, rec, b, w) {
        Ok(x) => x,
        Err(j) => return *j,
    };
    let limit = format!("{} {} over {wtext}", temporal.word(), b.describe());
    let (topic, field) = split(name);
    let t = catalogue::topic(rec.mode, topic);
    if let Some(why) = cannot(rec, t, topic, field) {
        return judged(e, Verdict::Skipped, String::new(), limit, why);
    }
    let err = |why: String| judged(e, Verdict::Error, String::new(), limit.clone(), why);
    if let Some(l) = rec.lost.iter().find(|l| l.from_s < to_s && l.to_s > from_s) {
        return err(format!("the recording lost [{:.3}, {:.3}] s of the window: {}", l.from_s, l.to_s, l.why));
    }
    if !rec.topics.contains(topic) {
        return err(missing(rec, topic));
    }
    let Some(s) = rec.signals.get(name) else {
        return err(format!("{topic} has no field `{field}` in this folder"));
    };
    let (edge_s, gap_s) = t.map_or((rec.step_s / 2.0, 2.0 * rec.step_s), |t| t.coverage_s(rec.step_s));
    // a window to the run's end ends, for a per-tick topic, at its last tick: nothing is after it
    let last_s = rec.end_s - if t.is_some_and(|t| t.last_tick) { rec.step_s } else { 0.0 };
    let to_s = if to_s > last_s && to_s <= rec.end_s + 1e-9 * rec.end_s.abs().max(1.0) { last_s } else { to_s };
    let inside: Vec<(f64, f64)> =
        s.t_s.iter().zip(&s.v).filter(|(t, _)| **t >= from_s && **t <= to_s).map(|(t, v)| (*t, *v)).collect();
    let mut j = values(e, &inside, temporal, b, from_s, to_s, limit.clone());
    // coverage is the topic's: its messages' times (an optional field without a value at a tick,
    // a missed tick's latency, is no hole in the recording)
    let times = rec.signals.get(&format!("{topic}.seq")).map_or(&s.t_s, |q| &q.t_s);
    let msgs: Vec<(f64, f64)> = times.iter().filter(|t| **t >= from_s && **t <= to_s).map(|t| (*t, 0.0)).collect();
    let covered = coverage(&msgs, times, from_s, to_s, edge_s, gap_s);
    if let Err(why) = covered {
        // an `eventually` already satisfied stands on its sample; nothing else passes on a part
        if !(temporal == Temporal::Eventually && j.verdict == Verdict::Pass) {
            j.verdict = Verdict::Fail;
            j.why = if j.why.is_empty() || inside.is_empty() { why } else { format!("{why}; {}", j.why) };
        }
    }
    j.covered_s = inside.first().zip(inside.last()).map(|(a, b)| [a.0, b.0]);
    j.signal = Some(name.to_string());
    j.with_window(from_s, to_s)
}

/// The verdict on the samples alone, with the value the trends keep.
fn values(
    e: &Expect,
    inside: &[(f64, f64)],
    temporal: Temporal,
    b: &Bound,
    from_s: f64,
    to_s: f64,
    limit: String,
) -> Judgement {
    let n = inside.len();
    if n == 0 {
        return judged(e, Verdict::Fail, "no samples".into(), limit, String::new());
    }
    if temporal != Temporal::Eventually {
        if let Some((t, _)) = inside.iter().find(|(_, v)| v.is_nan()) {
            return judged(e, Verdict::Fail, "NaN".into(), limit, format!("NaN at t = {t:.3} s"));
        }
    }
    let by_margin = |worst_is_least: bool| {
        inside.iter().copied().filter(|(_, v)| !v.is_nan()).reduce(|a, x| {
            let (ma, mx) = (b.margin(a.1), b.margin(x.1));
            if (worst_is_least && mx < ma) || (!worst_is_least && mx > ma) {
                x
            } else {
                a
            }
        })
    };
    let at = |(t, v): (f64, f64)| format!("{v} at t = {t:.3} s");
    match temporal {
        Temporal::Always => {
            let worst = by_margin(true);
            let measured = worst.map_or("NaN".into(), |w| format!("worst {}", at(w)));
            let j = match inside.iter().find(|(_, v)| !b.holds(*v)) {
                None => judged(e, Verdict::Pass, measured, limit, format!("{n} samples")),
                Some(first) => judged(e, Verdict::Fail, measured, limit, format!("first outside: {}", at(*first))),
            };
            j.with_value(worst.map(|w| w.1)).with_bound(*b, Direction::Inside)
        }
        Temporal::Never => {
            let nearest = by_margin(false);
            let measured = nearest.map_or("NaN".into(), |w| format!("nearest {}", at(w)));
            let j = match inside.iter().find(|(_, v)| b.holds(*v)) {
                None => judged(e, Verdict::Pass, measured, limit, format!("{n} samples")),
                Some(first) => judged(e, Verdict::Fail, measured, limit, format!("first within: {}", at(*first))),
            };
            j.with_value(nearest.map(|w| w.1)).with_bound(*b, Direction::Outside)
        }
        Temporal::Eventually => {
            let length = Bound { min: None, max: Some(to_s - from_s) };
            let mut j = match inside.iter().find(|(_, v)| b.holds(*v)) {
                Some((t, v)) => judged(e, Verdict::Pass, format!("{v} at t = {t:.3} s"), limit, String::new())
                    .with_value(Some(t - from_s)),
                None => {
                    let best = by_margin(false).map_or("NaN".into(), |w| format!("nearest {}", at(w)));
                    judged(e, Verdict::Fail, best, limit, format!("none of {n} samples within"))
                }
            };
            j.unit = Some("s".into());
            j.with_bound(length, Direction::Inside)
        }
    }
}
