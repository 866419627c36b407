//! The evaluation: every criterion of a case judged on what one run recorded, handed in as
//! plain data ([`Recording`]): the report as JSON, the signals as (t, value) series, the events
//! as named instants, and what the recording says it lost. Pure: no files, no clock.
//!
//! A criterion is *skipped* only when the mode cannot have what it asks (the [`catalogue`]: a
//! topic it does not record, a timing figure without a clock, an event in SIL, a histogram with
//! no samples) or the stimulus was not applied in it, never because a folder happens to lack
//! it. What the mode must have and the folder lacks, a window over a span the recording lost,
//! an anchor that never happened: *errors* (the case was not judged as written). A window the
//! samples do not cover, a NaN where the bound is judged, an event that never comes: *failures*.
//!
//! [`catalogue`]: crate::catalogue

mod event;
mod signal;

use crate::suite::{Bound, Criterion, Direction, Expect, Mode};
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

/// A span of the run the recording does not hold (its writer stopped, the file was cut).
#[derive(Debug, Clone, PartialEq)]
pub struct Lost {
    pub from_s: f64,
    pub to_s: f64,
    pub why: String,
}

/// What one run left, as the evaluation reads it.
#[derive(Debug, Clone)]
pub struct Recording {
    pub mode: Mode,
    /// report.json (SIL: the simulator's result with `outcome`).
    pub report: serde_json::Value,
    /// `/topic.field` → series.
    pub signals: BTreeMap<String, Signal>,
    /// The topics this recording holds samples of.
    pub topics: BTreeSet<String>,
    /// Topics the folder should hold and the reader could not give, with why (another build's
    /// schema; run.mcap missing).
    pub unreadable: BTreeMap<String, String>,
    /// Spans the recording lost.
    pub lost: Vec<Lost>,
    pub events: Vec<Event>,
    /// The run's step h [s].
    pub step_s: f64,
    /// The run's planned end [s from t_0]: where a whole-run or open window ends.
    pub end_s: f64,
}

impl Recording {
    /// An empty recording of `mode` with its report.
    pub fn new(mode: Mode, report: serde_json::Value, step_s: f64, end_s: f64) -> Recording {
        Recording {
            mode,
            report,
            signals: BTreeMap::new(),
            topics: BTreeSet::new(),
            unreadable: BTreeMap::new(),
            lost: Vec::new(),
            events: Vec::new(),
            step_s,
            end_s,
        }
    }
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
    /// The criterion's stable id (the trends' key).
    #[serde(default)]
    pub id: String,
    pub verdict: Verdict,
    /// What was measured ("" when nothing could be).
    pub measured: String,
    /// The limit, in words.
    pub limit: String,
    /// Why, for a skip, an error, or a failure that is not a number.
    pub why: String,
    /// The measured value as a number, where there is one: a metric; the sample of least margin
    /// (`always`), the sample nearest the forbidden region (`never`), the time to first
    /// satisfaction (`eventually`); an event's (worst) delay in ms. What the index keeps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The window asked for [s from t_0], where the criterion has one (a signal's; an event's
    /// from its anchor to the limit): what the suite page draws.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<[f64; 2]>,
    /// The part of the window the samples covered (a signal's first and last sample in it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covered_s: Option<[f64; 2]>,
    /// The bound `value` is held to (an event's: `max` = its `within_ms`; `eventually`'s: `max`
    /// = the window's length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound: Option<Bound>,
    /// Which way from `bound` is worse, for the trends.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Direction>,
    /// The signal a signal criterion judged (`/topic.field`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    /// The unit of `value`, where it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
}

pub(crate) fn judged(e: &Expect, verdict: Verdict, measured: String, limit: String, why: String) -> Judgement {
    Judgement {
        name: e.name.clone(),
        id: e.id.clone(),
        verdict,
        measured,
        limit,
        why,
        value: None,
        window_s: None,
        covered_s: None,
        bound: None,
        direction: None,
        signal: None,
        unit: e.criterion.unit().map(str::to_string),
    }
}

impl Judgement {
    /// A judgement with a name, an id and a verdict, and nothing measured.
    pub fn new(name: &str, id: &str, verdict: Verdict) -> Judgement {
        let e = Expect { name: name.into(), id: id.into(), criterion: Criterion::Outcome { outcome: String::new() } };
        judged(&e, verdict, String::new(), String::new(), String::new())
    }
    pub(crate) fn with_value(mut self, v: Option<f64>) -> Self {
        self.value = v.filter(|v| v.is_finite());
        self
    }
    pub(crate) fn with_bound(mut self, b: Bound, d: Direction) -> Self {
        self.bound = Some(b);
        self.direction = Some(d);
        self
    }
    pub(crate) fn with_window(mut self, from_s: f64, to_s: f64) -> Self {
        self.window_s = Some([from_s, to_s]);
        self
    }
}

/// Every criterion of `expect` on `rec`, in order.
pub fn evaluate(expect: &[Expect], rec: &Recording) -> Vec<Judgement> {
    expect.iter().map(|e| evaluate_one(e, rec)).collect()
}

/// Every criterion of `expect` skipped for one reason (a stimulus the mode cannot apply).
pub fn skip_all(expect: &[Expect], why: &str) -> Vec<Judgement> {
    expect.iter().map(|e| judged(e, Verdict::Skipped, String::new(), "–".into(), why.to_string())).collect()
}

pub fn evaluate_one(e: &Expect, rec: &Recording) -> Judgement {
    match &e.criterion {
        Criterion::Metric { path, bound, unit } => metric(e, rec, path, bound, unit.as_deref()),
        Criterion::Signal { signal, temporal, bound, window, .. } => {
            signal::judge(e, rec, signal, *temporal, bound, window)
        }
        Criterion::Event { event, after, within_ms, each, not_before } => {
            event::judge(e, rec, event, after, *within_ms, *each, *not_before)
        }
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

/// A percentile of a histogram with no samples (`timing.X.p99` beside `count` = 0).
fn empty_histogram(report: &serde_json::Value, path: &str) -> Option<String> {
    let (parent, leaf) = path.rsplit_once('.')?;
    if leaf == "count" {
        return None;
    }
    let count = lookup(report, &format!("{parent}.count"))?.as_u64()?;
    (count == 0).then(|| format!("`{parent}` has no samples (count 0): nothing was measured"))
}

fn metric(e: &Expect, rec: &Recording, path: &str, b: &Bound, unit: Option<&str>) -> Judgement {
    let limit = format!("{}{}", b.describe(), unit.map_or(String::new(), |u| format!(" {u}")));
    if let Some(why) = crate::metrics::cannot(rec.mode, path) {
        return judged(e, Verdict::Skipped, String::new(), limit, why);
    }
    let Some(v) = lookup(&rec.report, path) else {
        return judged(e, Verdict::Error, String::new(), limit, format!("report.json has no `{path}`"));
    };
    if let Some(why) = empty_histogram(&rec.report, path) {
        return judged(e, Verdict::Skipped, String::new(), limit, why);
    }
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
    judged(e, verdict, format!("{x}"), limit, String::new()).with_value(Some(x)).with_bound(*b, Direction::Inside)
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
