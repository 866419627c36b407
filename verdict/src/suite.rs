//! The suite file (docs/testing.md): cases, each a stimulus (scenario, controller, overrides,
//! injections, modes) and its acceptance criteria. Parsed strictly: an unknown key, a value out
//! of range or a criterion of no kind is an error naming the file, the key and the range.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where a case runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The in-process simulator (`supervisor simulate`): no IPC, no clock.
    Sil,
    /// The three-process rig without a clock (`supervisor run --lockstep`).
    Lockstep,
    /// The three-process rig on its 1 kHz clock (`supervisor run`).
    Rt,
    /// `supervisor run --attach` to a plant that the suite's `bench_plant` command starts (a
    /// drive bridge), or to outside peers.
    Bench,
}

impl Mode {
    pub const ALL: [Mode; 4] = [Mode::Sil, Mode::Lockstep, Mode::Rt, Mode::Bench];
    pub fn name(self) -> &'static str {
        match self {
            Mode::Sil => "sil",
            Mode::Lockstep => "lockstep",
            Mode::Rt => "rt",
            Mode::Bench => "bench",
        }
    }
    pub fn parse(s: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == s)
    }
    /// The rig with a supervisor: events, outcomes and the supervisor's report exist.
    pub fn has_supervisor(self) -> bool {
        self != Mode::Sil
    }
    /// A clock: timing figures exist.
    pub fn has_clock(self) -> bool {
        matches!(self, Mode::Rt | Mode::Bench)
    }
}

/// A bad suite file.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("{file}: {source}")]
    Read {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {source}")]
    Toml {
        file: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("{file}: `{key}` = {value}: expected {range}")]
    Range { file: String, key: String, value: String, range: String },
}

/// Bounds on a value; either may be absent, not both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl Bound {
    pub fn holds(&self, v: f64) -> bool {
        !v.is_nan() && self.min.is_none_or(|m| v >= m) && self.max.is_none_or(|m| v <= m)
    }
    /// How far `v` is inside the bound (negative: outside): the nearer edge's distance. A
    /// smaller margin is a worse value, whichever way the bound points.
    pub fn margin(&self, v: f64) -> f64 {
        let to_max = self.max.map_or(f64::INFINITY, |m| m - v);
        let to_min = self.min.map_or(f64::INFINITY, |m| v - m);
        to_max.min(to_min)
    }
    /// `≤ 0.002`, `≥ 1`, `in [a, b]`.
    pub fn describe(&self) -> String {
        match (self.min, self.max) {
            (Some(a), Some(b)) => format!("in [{a}, {b}]"),
            (Some(a), None) => format!("≥ {a}"),
            (None, Some(b)) => format!("≤ {b}"),
            (None, None) => "any".into(),
        }
    }
}

/// A criterion's window: seconds from t_0, or from an event on.
#[derive(Debug, Clone, PartialEq)]
pub enum Window {
    Whole,
    Span {
        from_s: f64,
        to_s: f64,
    },
    /// From `after` (an anchor: an event, an injection, `t=…`) for `for_s` seconds (∞: to the end).
    After {
        after: String,
        for_s: f64,
    },
}

/// What a criterion asks of a signal over its window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Temporal {
    /// Every sample within the bound.
    Always,
    /// At least one sample within it.
    Eventually,
    /// No sample within it.
    Never,
}

/// One acceptance criterion.
#[derive(Debug, Clone, PartialEq)]
pub enum Criterion {
    /// A value of the report (a dotted path into report.json, or the SIL result).
    Metric { path: String, bound: Bound, unit: Option<String> },
    /// A recorded signal (`/topic.field`) over a window.
    Signal { signal: String, temporal: Temporal, bound: Bound, window: Window },
    /// `event` within `within_ms` of `after` (response-within).
    Event { event: String, after: String, within_ms: f64 },
    /// The run's outcome (report.json `outcome`).
    Outcome { outcome: String },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Expect {
    pub name: String,
    pub criterion: Criterion,
}

/// One case: what runs, where, and what it must show.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub name: String,
    /// The scenario file, resolved against the suite file's folder.
    pub scenario: PathBuf,
    pub controller: String,
    pub initial: Option<[f64; 3]>,
    pub duration_s: Option<f64>,
    /// Scenario keys replaced (dotted path → value), written into the case's own scenario file.
    pub set: BTreeMap<String, toml::Value>,
    /// The run's `--inject` specs.
    pub inject: Vec<String>,
    /// More arguments of `supervisor run` (rig modes only).
    pub args: Vec<String>,
    pub modes: Vec<Mode>,
    pub expect: Vec<Expect>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Suite {
    pub name: String,
    pub file: PathBuf,
    pub cases: Vec<Case>,
    /// Bench mode: the command that starts the plant for each case (a drive bridge), with
    /// `{run_id}` replaced; None: the plant is started by hand.
    pub bench_plant: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    suite: RawSuite,
    #[serde(default)]
    case: Vec<RawCase>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: String,
    #[serde(default)]
    modes: Option<Vec<Mode>>,
    #[serde(default)]
    bench_plant: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    scenario: PathBuf,
    #[serde(default)]
    controller: Option<String>,
    #[serde(default)]
    initial: Option<[f64; 3]>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    set: BTreeMap<String, toml::Value>,
    #[serde(default)]
    inject: Vec<String>,
    #[serde(default)]
    args: Vec<String>,
    #[serde(default)]
    modes: Option<Vec<Mode>>,
    #[serde(default)]
    expect: Vec<RawExpect>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExpect {
    name: Option<String>,
    metric: Option<String>,
    unit: Option<String>,
    min: Option<f64>,
    max: Option<f64>,
    signal: Option<String>,
    always: Option<Bound>,
    eventually: Option<Bound>,
    never: Option<Bound>,
    window_s: Option<[f64; 2]>,
    window: Option<RawWindow>,
    event: Option<String>,
    after: Option<String>,
    within_ms: Option<f64>,
    outcome: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWindow {
    after: String,
    #[serde(rename = "for")]
    for_s: Option<f64>,
}

/// The controllers `supervisor` has built in; any other name is refused (an outside
/// controller is a bench case, or a `--controller-bin` in `args`).
pub const CONTROLLERS: [&str; 4] = ["fpp-nftsmc", "smc", "nftsmc", "ft-nftsmc"];

/// Reads and checks a suite file.
pub fn load(path: &Path) -> Result<Suite, SuiteError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SuiteError::Read { file: file.clone(), source })?;
    parse(&text, path)
}

/// Parses suite text; `path` names it in errors and anchors relative scenario paths.
pub fn parse(text: &str, path: &Path) -> Result<Suite, SuiteError> {
    let file = path.display().to_string();
    let raw: RawFile = toml::from_str(text).map_err(|source| SuiteError::Toml { file: file.clone(), source })?;
    let range = |key: String, value: String, range: &str| SuiteError::Range {
        file: file.clone(),
        key,
        value,
        range: range.to_string(),
    };
    if raw.suite.name.trim().is_empty() {
        return Err(range("suite.name".into(), "\"\"".into(), "a name"));
    }
    let default_modes = raw.suite.modes.clone().unwrap_or_else(|| vec![Mode::Sil]);
    if default_modes.is_empty() {
        return Err(range("suite.modes".into(), "[]".into(), "at least one of sil, lockstep, rt, bench"));
    }
    if raw.case.is_empty() {
        return Err(range("case".into(), "none".into(), "at least one [[case]]"));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut cases = Vec::new();
    for (i, c) in raw.case.into_iter().enumerate() {
        let key = |k: &str| format!("case[{i}].{k}");
        if c.name.trim().is_empty() || cases.iter().any(|x: &Case| x.name == c.name) {
            return Err(range(key("name"), format!("{:?}", c.name), "a name no other case of the suite has"));
        }
        let controller = c.controller.unwrap_or_else(|| "fpp-nftsmc".into());
        if !CONTROLLERS.contains(&controller.as_str()) {
            return Err(range(key("controller"), format!("{controller:?}"), "fpp-nftsmc, smc, nftsmc or ft-nftsmc"));
        }
        if let Some(d) = c.duration_s.filter(|d| !(d.is_finite() && *d > 0.0 && *d <= 3600.0)) {
            return Err(range(key("duration_s"), d.to_string(), "0 < duration_s ≤ 3600"));
        }
        if let Some(p) = c.initial.filter(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(range(key("initial"), format!("{p:?}"), "three finite numbers [X, Y, θ]"));
        }
        let modes = c.modes.unwrap_or_else(|| default_modes.clone());
        if modes.is_empty() {
            return Err(range(key("modes"), "[]".into(), "at least one of sil, lockstep, rt, bench"));
        }
        let mut expect = Vec::new();
        for (j, e) in c.expect.into_iter().enumerate() {
            let ekey = |k: &str| format!("case[{i}].expect[{j}].{k}");
            let x = criterion(e, &ekey).map_err(|(k, v, r)| range(k, v, &r))?;
            if expect.iter().any(|y: &Expect| y.name == x.name) {
                return Err(range(ekey("name"), format!("{:?}", x.name), "a name no other criterion of the case has"));
            }
            expect.push(x);
        }
        if expect.is_empty() {
            return Err(range(key("expect"), "none".into(), "at least one [[case.expect]]"));
        }
        let scenario = if c.scenario.is_absolute() { c.scenario } else { base.join(c.scenario) };
        cases.push(Case {
            name: c.name,
            scenario,
            controller,
            initial: c.initial,
            duration_s: c.duration_s,
            set: c.set,
            inject: c.inject,
            args: c.args,
            modes,
            expect,
        });
    }
    Ok(Suite { name: raw.suite.name, file: path.to_path_buf(), cases, bench_plant: raw.suite.bench_plant })
}

type Bad = (String, String, String);

fn bound(min: Option<f64>, max: Option<f64>, key: &dyn Fn(&str) -> String) -> Result<Bound, Bad> {
    let b = Bound { min, max };
    let finite = min.is_none_or(f64::is_finite) && max.is_none_or(f64::is_finite);
    if (min.is_none() && max.is_none()) || !finite || min.zip(max).is_some_and(|(a, b)| a > b) {
        return Err((key("min/max"), format!("{min:?}/{max:?}"), "min and/or max, finite, min ≤ max".into()));
    }
    Ok(b)
}

/// One `[[case.expect]]`: exactly one of metric, signal, event, outcome.
fn criterion(e: RawExpect, key: &dyn Fn(&str) -> String) -> Result<Expect, Bad> {
    let kinds = [e.metric.is_some(), e.signal.is_some(), e.event.is_some(), e.outcome.is_some()];
    if kinds.iter().filter(|k| **k).count() != 1 {
        return Err((
            key("metric|signal|event|outcome"),
            "…".into(),
            "exactly one of metric, signal, event, outcome".into(),
        ));
    }
    let (criterion, generated) = if let Some(path) = e.metric {
        let b = bound(e.min, e.max, key)?;
        let name = format!("{path} {}", b.describe());
        (Criterion::Metric { path, bound: b, unit: e.unit }, name)
    } else if let Some(signal) = e.signal {
        if !signal.starts_with('/') || !signal.contains('.') {
            return Err((
                key("signal"),
                format!("{signal:?}"),
                "a topic and a field: \"/wmr/tracking.e_norm_m\"".into(),
            ));
        }
        let t = [(e.always, Temporal::Always), (e.eventually, Temporal::Eventually), (e.never, Temporal::Never)];
        let given: Vec<_> = t.iter().filter_map(|(b, t)| b.map(|b| (b, *t))).collect();
        let [(b, temporal)] = given[..] else {
            return Err((
                key("always|eventually|never"),
                "…".into(),
                "exactly one of always, eventually, never".into(),
            ));
        };
        let b = bound(b.min, b.max, key)?;
        let window = match (e.window_s, e.window) {
            (Some(_), Some(_)) => {
                return Err((key("window"), "both".into(), "window_s or window, not both".into()));
            }
            (Some([a, b]), None) if a.is_finite() && b.is_finite() && a < b => Window::Span { from_s: a, to_s: b },
            (Some(w), None) => return Err((key("window_s"), format!("{w:?}"), "[from, to] seconds, from < to".into())),
            (None, Some(w)) => {
                let for_s = w.for_s.unwrap_or(f64::INFINITY);
                if for_s.is_nan() || for_s <= 0.0 {
                    return Err((key("window.for"), for_s.to_string(), "> 0 seconds".into()));
                }
                Window::After { after: w.after, for_s }
            }
            (None, None) => Window::Whole,
        };
        let word = match temporal {
            Temporal::Always => "always",
            Temporal::Eventually => "eventually",
            Temporal::Never => "never",
        };
        let name = format!("{signal} {word} {}", b.describe());
        (Criterion::Signal { signal, temporal, bound: b, window }, name)
    } else if let Some(event) = e.event {
        let after = e
            .after
            .ok_or_else(|| (key("after"), "none".into(), "an anchor: an event, injection:N or t=SECONDS".into()))?;
        let within_ms = e.within_ms.unwrap_or(f64::NAN);
        if !(within_ms.is_finite() && within_ms > 0.0) {
            return Err((key("within_ms"), within_ms.to_string(), "> 0 milliseconds".into()));
        }
        let name = format!("{event} within {within_ms} ms of {after}");
        (Criterion::Event { event, after, within_ms }, name)
    } else {
        let outcome = e.outcome.unwrap_or_default();
        let name = format!("outcome {outcome}");
        (Criterion::Outcome { outcome }, name)
    };
    Ok(Expect { name: e.name.unwrap_or(generated), criterion })
}

/// The cases whose name matches `glob` (all with None). A bad pattern is an error.
pub fn select<'a>(suite: &'a Suite, glob: Option<&str>) -> Result<Vec<&'a Case>, glob::PatternError> {
    let Some(g) = glob else {
        return Ok(suite.cases.iter().collect());
    };
    let p = glob::Pattern::new(g)?;
    Ok(suite.cases.iter().filter(|c| p.matches(&c.name)).collect())
}
