//! Response-within, as HIL test tools define it: `event` within `within_ms` of the anchor
//! `after`. The anchor's occurrences: `t=SECONDS`; `name:K`, the K-th `name` from t = 0; `name`,
//! its first occurrence — or, with `each = true`, every one, each needing its own response (the
//! worst delay is kept). The response to an anchor at t_a: the first `event` at or after t_a, or
//! with `event = "name:K"` the K-th from t = 0 (so its delay can be negative: a measured value,
//! passed or failed by the bound like any other). `not_before = true`: any `event` before the
//! (first) anchor fails the criterion — the spurious safe-stop that came before the stall.
//!
//! A worked timeline (docs/testing.md has it too): stalls at 1.0 and 3.0 s, `safe_stop_sent` at
//! 0.5, 1.004 and 3.020 s; `safe_stop_sent within 10 ms of stall`: 4 ms, pass; with `each`: the
//! second stall's 20 ms fails; with `not_before`: the one at 0.5 s fails.

use super::{judged, Judgement, Recording, Verdict};
use crate::catalogue::{anchor, Anchor, EventRef};
use crate::suite::{Bound, Direction, Expect};

/// The times of every event named `name`, in time order.
fn times(rec: &Recording, name: &str) -> Vec<f64> {
    let mut v: Vec<f64> = rec.events.iter().filter(|x| x.name == name).map(|x| x.t_s).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The occurrences of an anchor (`each`: all of a plain name's).
pub(super) fn anchor_times(rec: &Recording, after: &str, each: bool) -> Result<Vec<f64>, String> {
    Ok(match anchor(after)? {
        Anchor::At(t) => vec![t],
        Anchor::Event(EventRef { name, nth: Some(k) }) => times(rec, &name).get(k - 1).copied().into_iter().collect(),
        Anchor::Event(EventRef { name, nth: None }) => {
            let all = times(rec, &name);
            if each {
                all
            } else {
                all.first().copied().into_iter().collect()
            }
        }
    })
}

/// The time of an anchor's (first) occurrence.
pub fn anchor_time(rec: &Recording, after: &str) -> Option<f64> {
    anchor_times(rec, after, false).ok()?.first().copied()
}

fn ordinal(i: usize) -> String {
    match i + 1 {
        1 => "1st".into(),
        2 => "2nd".into(),
        3 => "3rd".into(),
        n => format!("{n}th"),
    }
}

pub(super) fn judge(
    e: &Expect,
    rec: &Recording,
    event: &str,
    after: &str,
    within_ms: f64,
    each: bool,
    not_before: bool,
) -> Judgement {
    let limit = format!(
        "≤ {within_ms} ms after {}{after}{}",
        if each { "each " } else { "" },
        if not_before { ", none before it" } else { "" }
    );
    if !rec.mode.has_supervisor() {
        return judged(e, Verdict::Skipped, String::new(), limit, "sil has no supervisor: no events".into());
    }
    let bound = Bound { min: None, max: Some(within_ms) };
    let error = |why: String| judged(e, Verdict::Error, String::new(), limit.clone(), why);
    let anchors = match anchor_times(rec, after, each) {
        Ok(a) if !a.is_empty() => a,
        Ok(_) => return error(format!("`{after}` never happened: the case did not run as written")),
        Err(why) => return error(why),
    };
    let response = match crate::catalogue::event_ref(event) {
        Ok(r) => r,
        Err(why) => return error(why),
    };
    let all = times(rec, &response.name);
    let first_anchor = anchors[0];
    let window =
        |t_a: f64, j: Judgement| j.with_window(t_a, t_a + within_ms / 1e3).with_bound(bound, Direction::Inside);
    // the response to each anchor: the K-th from t = 0, or the first at or after it
    let answer = |t_a: f64| match response.nth {
        Some(k) => all.get(k - 1).copied(),
        None => all.iter().copied().find(|t| *t >= t_a),
    };
    if not_before {
        let early = match response.nth {
            Some(k) => all.get(k - 1).copied().filter(|t| *t < first_anchor),
            None => all.first().copied().filter(|t| *t < first_anchor),
        };
        if let Some(t) = early {
            let ms = (t - first_anchor) * 1e3;
            let why = format!("`{event}` at t = {t:.3} s came before `{after}` (t = {first_anchor:.3} s)");
            return window(
                first_anchor,
                judged(e, Verdict::Fail, format!("{ms:.3} ms"), limit, why).with_value(Some(ms)),
            );
        }
    }
    let mut worst: Option<(f64, f64)> = None;
    for (i, t_a) in anchors.iter().enumerate() {
        let Some(t) = answer(*t_a) else {
            let which = if anchors.len() > 1 { format!("the {} `{after}`", ordinal(i)) } else { format!("`{after}`") };
            let why = format!("no `{event}` after {which} (t = {t_a:.3} s)");
            return window(*t_a, judged(e, Verdict::Fail, "never".into(), limit, why));
        };
        let ms = (t - t_a) * 1e3;
        if worst.is_none_or(|(w, _)| ms > w) {
            worst = Some((ms, *t_a));
        }
    }
    let (ms, t_a) = worst.unwrap_or((f64::NAN, first_anchor));
    let verdict = if ms <= within_ms { Verdict::Pass } else { Verdict::Fail };
    let measured =
        if anchors.len() > 1 { format!("{ms:.3} ms (worst of {})", anchors.len()) } else { format!("{ms:.3} ms") };
    let why = if verdict == Verdict::Fail && anchors.len() > 1 {
        format!("late after `{after}` at t = {t_a:.3} s")
    } else {
        String::new()
    };
    window(t_a, judged(e, verdict, measured, limit, why).with_value(Some(ms)))
}
