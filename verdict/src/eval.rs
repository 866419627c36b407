//! The evaluation: every criterion of a case judged on what one run recorded, handed in as
//! plain data ([`Recording`]): the report as JSON, the signals as (t, value) series, the events
//! as named instants. Pure: no files, no clock. A criterion a mode cannot have (a signal of a
//! topic it does not record, an event of the supervisor in SIL) is *skipped* with the reason,
//! never passed; a window with no samples, a NaN where the bound is judged and an event that
//! never comes fail; an anchor that never happened, or a value the report should hold and
//! does not, is an *error* (the case did not run as written).

use crate::suite::{Bound, Criterion, Expect, Mode, Temporal, Window};
use std::collections::{BTreeMap, BTreeSet};

/// A recorded signal: sample times [s from t_0] and values, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Signal {
    pub t_s: Vec<f64>,
    pub v: Vec<f64>,
}

/// An instant the rig recorded (docs/testing.md lists them), `name` or `name:detail`.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub name: String,
    pub t_s: f64,
}

/// What one run left, as the evaluation reads it.
#[derive(Debug, Clone)]
pub struct Recording {
    pub mode: Mode,
    /// report.json (SIL: the simulator's result with `outcome`).
    pub report: serde_json::Value,
    /// `/topic.field` → series.
    pub signals: BTreeMap<String, Signal>,
    /// The topics this recording holds (a signal of another topic is skipped).
    pub topics: BTreeSet<String>,
    pub events: Vec<Event>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
    Skipped,
    Error,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
            Verdict::Skipped => "skipped",
            Verdict::Error => "ERROR",
        }
    }
}

/// One criterion judged.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Judgement {
    pub name: String,
    pub verdict: Verdict,
    /// What was measured ("" when nothing could be).
    pub measured: String,
    /// The limit, in words.
    pub limit: String,
    /// Why, for a skip, an error, or a failure that is not a number.
    pub why: String,
    /// The measured value as a number, where there is one (a metric; the sample nearest the
    /// bound; an event's delay in ms): what the run index keeps for the trends.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The window judged [s from t_0], where the criterion has one (a signal's; an event's from
    /// its anchor to the limit): what the suite page draws.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<[f64; 2]>,
    /// The bound `value` is held to (an event's: `max` = its `within_ms`): which way is worse.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound: Option<Bound>,
    /// The signal a signal criterion judged (`/topic.field`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
}

fn judged(e: &Expect, verdict: Verdict, measured: String, limit: String, why: String) -> Judgement {
    Judgement {
        name: e.name.clone(),
        verdict,
        measured,
        limit,
        why,
        value: None,
        window_s: None,
        bound: None,
        signal: None,
    }
}

impl Judgement {
    fn with_value(mut self, v: Option<f64>) -> Self {
        self.value = v.filter(|v| v.is_finite());
        self
    }
    fn with_bound(mut self, b: Bound) -> Self {
        self.bound = Some(b);
        self
    }
    fn with_window(mut self, from_s: f64, to_s: f64) -> Self {
        self.window_s = Some([from_s, to_s]);
        self
    }
}

/// Every criterion of `expect` on `rec`, in order.
pub fn evaluate(expect: &[Expect], rec: &Recording) -> Vec<Judgement> {
    expect.iter().map(|e| evaluate_one(e, rec)).collect()
}

pub fn evaluate_one(e: &Expect, rec: &Recording) -> Judgement {
    match &e.criterion {
        Criterion::Metric { path, bound, unit } => metric(e, rec, path, bound, unit.as_deref()),
        Criterion::Signal { signal, temporal, bound, window } => {
            signal_criterion(e, rec, signal, *temporal, bound, window)
        }
        Criterion::Event { event, after, within_ms } => event_within(e, rec, event, after, *within_ms),
        Criterion::Outcome { outcome } => {
            let got = rec.report.get("outcome").and_then(|o| o.as_str());
            match got {
                Some(g) if g == outcome => judged(e, Verdict::Pass, g.into(), outcome.clone(), String::new()),
                Some(g) => {
                    judged(e, Verdict::Fail, g.into(), outcome.clone(), format!("outcome {g}, expected {outcome}"))
                }
                None => judged(e, Verdict::Error, String::new(), outcome.clone(), "the report has no outcome".into()),
            }
        }
    }
}

/// The value at a dotted path (`timing.loop_latency_us.p99`, `injections.0.outcome`).
pub fn lookup<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(v, |v, k| match v {
        serde_json::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
        _ => v.get(k),
    })
}

fn metric(e: &Expect, rec: &Recording, path: &str, b: &Bound, unit: Option<&str>) -> Judgement {
    let limit = format!("{}{}", b.describe(), unit.map_or(String::new(), |u| format!(" {u}")));
    let Some(v) = lookup(&rec.report, path) else {
        if rec.mode == Mode::Sil {
            return judged(e, Verdict::Skipped, String::new(), limit, format!("sil does not measure `{path}`"));
        }
        return judged(e, Verdict::Error, String::new(), limit, format!("report.json has no `{path}`"));
    };
    let x = match v {
        serde_json::Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
        serde_json::Value::Bool(t) => f64::from(u8::from(*t)),
        serde_json::Value::Null => {
            return judged(e, Verdict::Fail, "null".into(), limit, format!("`{path}` is null (never reached)"));
        }
        other => {
            return judged(e, Verdict::Error, other.to_string(), limit, format!("`{path}` is not a number"));
        }
    };
    let verdict = if b.holds(x) { Verdict::Pass } else { Verdict::Fail };
    judged(e, verdict, format!("{x}"), limit, String::new()).with_value(Some(x)).with_bound(*b)
}

/// The time of an anchor: `t=SECONDS`, or the first event named so (`name:K`: its K-th).
pub fn anchor_time(rec: &Recording, anchor: &str) -> Option<f64> {
    if let Some(t) = anchor.strip_prefix("t=") {
        return t.trim().trim_end_matches('s').parse::<f64>().ok().filter(|t| t.is_finite());
    }
    nth_event(rec, anchor, 0.0)
}

/// `name` (its first occurrence at or after `from_s`) or `name:K` (the K-th of `name`,
/// counting from 1, at or after `from_s`), unless an event is itself named `name:K`.
fn nth_event(rec: &Recording, name: &str, from_s: f64) -> Option<f64> {
    let after = rec.events.iter().filter(|x| x.t_s >= from_s);
    if let Some(t) = after.clone().find(|x| x.name == name).map(|x| x.t_s) {
        return Some(t);
    }
    let (base, k) = name.rsplit_once(':')?;
    let k: usize = k.parse().ok().filter(|&k| k >= 1)?;
    after.filter(|x| x.name == base).nth(k - 1).map(|x| x.t_s)
}

fn event_within(e: &Expect, rec: &Recording, event: &str, after: &str, within_ms: f64) -> Judgement {
    let limit = format!("≤ {within_ms} ms after {after}");
    if !rec.mode.has_supervisor() {
        return judged(e, Verdict::Skipped, String::new(), limit, "sil has no supervisor: no events".into());
    }
    let Some(t_a) = anchor_time(rec, after) else {
        return judged(
            e,
            Verdict::Error,
            String::new(),
            limit,
            format!("`{after}` never happened: the case did not run as written"),
        );
    };
    match nth_event(rec, event, t_a) {
        Some(t) => {
            let ms = (t - t_a) * 1e3;
            let v = if ms <= within_ms { Verdict::Pass } else { Verdict::Fail };
            judged(e, v, format!("{ms:.3} ms"), limit, String::new()).with_value(Some(ms))
        }
        None => judged(e, Verdict::Fail, "never".into(), limit, format!("no `{event}` after {after} (t = {t_a:.3} s)")),
    }
    .with_window(t_a, t_a + within_ms / 1e3)
    .with_bound(Bound { min: None, max: Some(within_ms) })
}

fn topic_of(signal: &str) -> &str {
    signal.rsplit_once('.').map_or(signal, |(t, _)| t)
}

fn signal_criterion(e: &Expect, rec: &Recording, name: &str, temporal: Temporal, b: &Bound, w: &Window) -> Judgement {
    let (from_s, to_s, wtext) = match w {
        Window::Whole => (f64::NEG_INFINITY, f64::INFINITY, "the whole run".to_string()),
        Window::Span { from_s, to_s } => (*from_s, *to_s, format!("[{from_s}, {to_s}] s")),
        Window::After { after, for_s } => {
            let Some(t) = anchor_time(rec, after) else {
                let limit = format!("{} over {for_s} s after {after}", b.describe());
                let why = if rec.mode.has_supervisor() {
                    (Verdict::Error, format!("`{after}` never happened: the case did not run as written"))
                } else {
                    (Verdict::Skipped, format!("sil has no supervisor: no `{after}`"))
                };
                return judged(e, why.0, String::new(), limit, why.1);
            };
            (t, t + for_s, format!("{for_s} s after {after} (t = {t:.3} s)"))
        }
    };
    let word = match temporal {
        Temporal::Always => "always",
        Temporal::Eventually => "eventually",
        Temporal::Never => "never",
    };
    let limit = format!("{word} {} over {wtext}", b.describe());
    if !rec.topics.contains(topic_of(name)) {
        let why = format!("{} does not record {}", rec.mode.name(), topic_of(name));
        return judged(e, Verdict::Skipped, String::new(), limit, why);
    }
    let Some(s) = rec.signals.get(name) else {
        return judged(e, Verdict::Error, String::new(), limit, format!("{} has no field `{name}`", topic_of(name)));
    };
    let inside: Vec<(f64, f64)> =
        s.t_s.iter().zip(&s.v).filter(|(t, _)| **t >= from_s && **t <= to_s).map(|(t, v)| (*t, *v)).collect();
    if inside.is_empty() {
        return judged(e, Verdict::Fail, "no samples".into(), limit, format!("no sample of {name} in {wtext}"));
    }
    if temporal != Temporal::Eventually {
        if let Some((t, _)) = inside.iter().find(|(_, v)| v.is_nan()) {
            return judged(e, Verdict::Fail, "NaN".into(), limit, format!("{name} is NaN at t = {t:.3} s"));
        }
    }
    let n = inside.len();
    let nearest = extreme_sample(&inside, b).map(|(_, v)| v);
    let (first, last) = (inside[0].0, inside[n - 1].0);
    let j = match temporal {
        Temporal::Always => match inside.iter().find(|(_, v)| !b.holds(*v)) {
            None => judged(e, Verdict::Pass, extreme(&inside, b), limit, format!("{n} samples")),
            Some((t, v)) => {
                judged(e, Verdict::Fail, extreme(&inside, b), limit, format!("first outside: {v} at t = {t:.3} s"))
            }
        },
        Temporal::Eventually => match inside.iter().find(|(_, v)| b.holds(*v)) {
            Some((t, v)) => {
                judged(e, Verdict::Pass, format!("{v} at t = {t:.3} s"), limit, String::new()).with_value(Some(*v))
            }
            None => judged(e, Verdict::Fail, extreme(&inside, b), limit, format!("none of {n} samples within")),
        },
        Temporal::Never => match inside.iter().find(|(_, v)| b.holds(*v)) {
            None => judged(e, Verdict::Pass, extreme(&inside, b), limit, format!("{n} samples")),
            Some((t, v)) => judged(e, Verdict::Fail, format!("{v} at t = {t:.3} s"), limit, "within the bound".into()),
        },
    };
    let j = if j.value.is_none() { j.with_value(nearest) } else { j };
    let mut j = j.with_window(first, last).with_bound(*b);
    j.signal = Some(name.to_string());
    j
}

/// The sample nearest to breaking the bound: the largest for a max, the smallest for a min.
fn extreme(s: &[(f64, f64)], b: &Bound) -> String {
    extreme_sample(s, b).map_or("NaN".into(), |(t, v)| {
        format!("{} {v:.6} at t = {t:.3} s", if b.max.is_some() { "max" } else { "min" })
    })
}

/// The sample of `s` nearest to breaking `b` (NaN left out).
fn extreme_sample(s: &[(f64, f64)], b: &Bound) -> Option<(f64, f64)> {
    let pick = |better: fn(f64, f64) -> bool| {
        s.iter().copied().filter(|(_, v)| !v.is_nan()).reduce(|a, x| if better(x.1, a.1) { x } else { a })
    };
    if b.max.is_some() {
        pick(|x, a| x > a)
    } else {
        pick(|x, a| x < a)
    }
}

/// A case's verdict: an error outranks a failure, a failure a pass; skips alone are a skip.
pub fn overall(js: &[Judgement]) -> Verdict {
    if js.iter().any(|j| j.verdict == Verdict::Error) {
        Verdict::Error
    } else if js.iter().any(|j| j.verdict == Verdict::Fail) {
        Verdict::Fail
    } else if js.iter().all(|j| j.verdict == Verdict::Skipped) {
        Verdict::Skipped
    } else {
        Verdict::Pass
    }
}
