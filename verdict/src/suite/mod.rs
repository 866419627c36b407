//! The suite file (docs/testing.md): cases, each a stimulus (scenario, controller, overrides,
//! injections, modes) and its acceptance criteria: the types. Parsed strictly
//! ([`crate::load`], which sits above this module and the catalogue): an unknown key, a
//! value out of range, a key that does not apply to a criterion's kind, or a name the rig does
//! not record (the [`crate::catalogue`]) is a [`Problem`] naming the file, the key and the range;
//! every problem of a file is reported at once, each once, before anything runs.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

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

/// One mistake in a suite file: where (`case[2].expect[0].window_s`), what was there, and what
/// is accepted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    pub key: String,
    pub value: String,
    pub range: String,
}

impl Problem {
    pub fn new(key: impl Into<String>, value: impl Into<String>, range: impl Into<String>) -> Problem {
        Problem { key: key.into(), value: value.into(), range: range.into() }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` = {}: expected {}", self.key, self.value, self.range)
    }
}

/// A bad suite file. The read and TOML errors are kept typed but not chained as a `source`:
/// their text is in the message once (a chain printed `{:#}` would say it twice).
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("{file}: {error}")]
    Read { file: String, error: std::io::Error },
    #[error("{file}: {error}")]
    Toml { file: String, error: toml::de::Error },
    /// Every mistake of the file, in file order, each once.
    #[error("{file}: {}", list(problems))]
    Problems { file: String, problems: Vec<Problem> },
}

fn list(p: &[Problem]) -> String {
    match p {
        [one] => one.to_string(),
        many => {
            let lines: Vec<String> = many.iter().map(|p| format!("\n  {p}")).collect();
            format!("{} problems:{}", many.len(), lines.concat())
        }
    }
}

impl SuiteError {
    /// The problems found (one for a file that could not be read or parsed as TOML).
    pub fn problems(&self) -> Vec<Problem> {
        match self {
            SuiteError::Problems { problems, .. } => problems.clone(),
            SuiteError::Read { error, .. } => vec![Problem::new("(file)", "unreadable", error.to_string())],
            SuiteError::Toml { error, .. } => vec![Problem::new("(file)", "not TOML", error.to_string())],
        }
    }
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

/// Which way a criterion's kept value must lie from its bound: what "worse" means to the trends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Held inside the bound (`always`, `eventually`, a metric, an event's delay): a smaller
    /// margin ([`Bound::margin`]) is worse.
    Inside,
    /// Held outside it (`never`): a value nearer the forbidden region (a larger margin) is worse.
    Outside,
}

impl Direction {
    pub fn name(self) -> &'static str {
        match self {
            Direction::Inside => "inside",
            Direction::Outside => "outside",
        }
    }
    pub fn parse(s: &str) -> Option<Direction> {
        [Direction::Inside, Direction::Outside].into_iter().find(|d| d.name() == s)
    }
    /// How much worse `v` is than `before` under `bound` (positive: worse).
    pub fn worse_by(self, bound: &Bound, before: f64, v: f64) -> f64 {
        match self {
            Direction::Inside => bound.margin(before) - bound.margin(v),
            Direction::Outside => bound.margin(v) - bound.margin(before),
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

impl Window {
    /// The window in the words of a criterion id (never the bound).
    fn id(&self) -> String {
        match self {
            Window::Whole => "whole".into(),
            Window::Span { from_s, to_s } => format!("[{from_s},{to_s}]"),
            Window::After { after, for_s } if for_s.is_finite() => format!("after {after} for {for_s}"),
            Window::After { after, .. } => format!("after {after}"),
        }
    }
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

impl Temporal {
    pub fn word(self) -> &'static str {
        match self {
            Temporal::Always => "always",
            Temporal::Eventually => "eventually",
            Temporal::Never => "never",
        }
    }
}

/// One acceptance criterion.
#[derive(Debug, Clone, PartialEq)]
pub enum Criterion {
    /// A value of the report (a dotted path into report.json, or the SIL result).
    Metric { path: String, bound: Bound, unit: Option<String> },
    /// A recorded signal (`/topic.field`) over a window.
    Signal { signal: String, temporal: Temporal, bound: Bound, window: Window, unit: Option<String> },
    /// `event` within `within_ms` of `after` (response-within). `each`: every occurrence of the
    /// anchor needs its own response (the worst delay kept); `not_before`: a response before the
    /// (first) anchor fails.
    Event { event: String, after: String, within_ms: f64, each: bool, not_before: bool },
    /// The run's outcome (report.json `outcome`).
    Outcome { outcome: String },
}

impl Criterion {
    /// The criterion's stable id: its kind and what it looks at (signal or metric, window,
    /// anchor), never its bound, so a limit tightened keeps its trend.
    pub fn default_id(&self) -> String {
        match self {
            Criterion::Metric { path, .. } => format!("metric:{path}"),
            Criterion::Signal { signal, temporal, window, .. } => {
                format!("signal:{signal}:{}:{}", temporal.word(), window.id())
            }
            Criterion::Event { event, after, each, .. } => {
                format!("event:{event}:after:{after}{}", if *each { ":each" } else { "" })
            }
            Criterion::Outcome { .. } => "outcome".into(),
        }
    }
    /// The unit its measured value is in, where it has one.
    pub fn unit(&self) -> Option<&str> {
        match self {
            Criterion::Metric { unit, .. } | Criterion::Signal { unit, .. } => unit.as_deref(),
            Criterion::Event { .. } => Some("ms"),
            Criterion::Outcome { .. } => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Expect {
    pub name: String,
    /// Stable across bound changes: given (`id = …`) or [`Criterion::default_id`].
    pub id: String,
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
    /// How long one run of the case may take before it is stopped (None: the runner's default,
    /// 3 × the run's duration + 30 s).
    pub timeout_s: Option<f64>,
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

/// The cases whose name matches `glob` (all with None). A bad pattern is an error.
pub fn select<'a>(suite: &'a Suite, glob: Option<&str>) -> Result<Vec<&'a Case>, glob::PatternError> {
    let Some(g) = glob else {
        return Ok(suite.cases.iter().collect());
    };
    let p = glob::Pattern::new(g)?;
    Ok(suite.cases.iter().filter(|c| p.matches(&c.name)).collect())
}

/// The folder name of a case (or a suite) in a mode: the name's ASCII letters and digits in
/// lower case, a dash for every run of anything else. Two names with one slug would share a
/// folder, so [`parse`] refuses them.
pub fn slug(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect();
    let s = s.split('-').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("-");
    if s.is_empty() {
        "case".into()
    } else {
        s
    }
}
