//! The suite file's text into a [`Suite`]: serde for the shape (unknown keys refused), then every
//! rule of docs/testing.md checked, each mistake a [`Problem`], all of them collected before
//! the file is refused; then the names against the [`catalogue`] of what the rig records.

use crate::catalogue;
use crate::suite::{slug, Bound, Case, Criterion, Expect, Mode, Problem, Suite, SuiteError, Temporal, Window};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    timeout_s: Option<f64>,
    #[serde(default)]
    expect: Vec<RawExpect>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawExpect {
    name: Option<String>,
    id: Option<String>,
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
    each: Option<bool>,
    not_before: Option<bool>,
    outcome: Option<String>,
}

impl RawExpect {
    /// The keys given, by name (to refuse those that do not apply to the criterion's kind).
    fn given(&self) -> Vec<&'static str> {
        let keys = [
            ("unit", self.unit.is_some()),
            ("min", self.min.is_some()),
            ("max", self.max.is_some()),
            ("always", self.always.is_some()),
            ("eventually", self.eventually.is_some()),
            ("never", self.never.is_some()),
            ("window_s", self.window_s.is_some()),
            ("window", self.window.is_some()),
            ("after", self.after.is_some()),
            ("within_ms", self.within_ms.is_some()),
            ("each", self.each.is_some()),
            ("not_before", self.not_before.is_some()),
        ];
        keys.iter().filter(|k| k.1).map(|k| k.0).collect()
    }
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
    load_with(path, &|_| Vec::new())
}

/// Reads and checks a suite file, with `more` checks of the caller's (injection specs, scenario
/// files): every problem of both reported together.
pub fn load_with(path: &Path, more: &dyn Fn(&Suite) -> Vec<Problem>) -> Result<Suite, SuiteError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|error| SuiteError::Read { file: file.clone(), error })?;
    let (suite, mut problems) = lenient(&text, path)?;
    problems.extend(more(&suite));
    finish(suite, problems, file)
}

/// Parses suite text; `path` names it in errors and anchors relative scenario paths.
pub fn parse(text: &str, path: &Path) -> Result<Suite, SuiteError> {
    let (suite, problems) = lenient(text, path)?;
    finish(suite, problems, path.display().to_string())
}

fn finish(suite: Suite, mut problems: Vec<Problem>, file: String) -> Result<Suite, SuiteError> {
    // each once: a check that two rules share reports its key once
    let mut seen = std::collections::BTreeSet::new();
    problems.retain(|p| seen.insert(p.to_string()));
    // in file order: case[2] before case[10]
    problems.sort_by_key(|p| natural(&p.key));
    if problems.is_empty() {
        Ok(suite)
    } else {
        Err(SuiteError::Problems { file, problems })
    }
}

/// A key's sort order: its text with every number read as one.
fn natural(key: &str) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut num: Option<u64> = None;
    for c in key.chars() {
        match (c.to_digit(10), num) {
            (Some(d), n) => num = Some(n.unwrap_or(0).saturating_mul(10).saturating_add(u64::from(d))),
            (None, Some(n)) => {
                out.push((std::mem::take(&mut text), n));
                num = None;
                text.push(c);
            }
            (None, None) => text.push(c),
        }
    }
    out.push((text, num.unwrap_or(0)));
    out
}

/// The suite as far as it parses, and every problem found (a criterion with a problem is left
/// out of its case).
fn lenient(text: &str, path: &Path) -> Result<(Suite, Vec<Problem>), SuiteError> {
    let file = path.display().to_string();
    let raw: RawFile = toml::from_str(text).map_err(|error| SuiteError::Toml { file, error })?;
    let mut bad = Vec::new();
    if raw.suite.name.trim().is_empty() {
        bad.push(Problem::new("suite.name", "\"\"", "a name"));
    }
    let default_modes = raw.suite.modes.clone().unwrap_or_else(|| vec![Mode::Sil]);
    if default_modes.is_empty() {
        bad.push(Problem::new("suite.modes", "[]", "at least one of sil, lockstep, rt, bench"));
    }
    if raw.case.is_empty() {
        bad.push(Problem::new("case", "none", "at least one [[case]]"));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut cases: Vec<Case> = Vec::new();
    for (i, c) in raw.case.into_iter().enumerate() {
        let case = case(i, c, &default_modes, base, &mut bad);
        let key = format!("case[{i}].name");
        if case.name.trim().is_empty() || cases.iter().any(|x| x.name == case.name) {
            bad.push(Problem::new(key, format!("{:?}", case.name), "a name no other case of the suite has"));
        } else if let Some(other) = cases.iter().find(|x| slug(&x.name) == slug(&case.name)) {
            let range = format!("a name whose folder (`{}`) is not that of case {:?}", slug(&case.name), other.name);
            bad.push(Problem::new(key, format!("{:?}", case.name), range));
        }
        cases.push(case);
    }
    let suite = Suite { name: raw.suite.name, file: path.to_path_buf(), cases, bench_plant: raw.suite.bench_plant };
    bad.extend(catalogue::check(&suite));
    Ok((suite, bad))
}

fn case(i: usize, c: RawCase, default_modes: &[Mode], base: &Path, bad: &mut Vec<Problem>) -> Case {
    let key = |k: &str| format!("case[{i}].{k}");
    let controller = c.controller.unwrap_or_else(|| "fpp-nftsmc".into());
    if !CONTROLLERS.contains(&controller.as_str()) {
        bad.push(Problem::new(key("controller"), format!("{controller:?}"), "fpp-nftsmc, smc, nftsmc or ft-nftsmc"));
    }
    if let Some(d) = c.duration_s.filter(|d| !(d.is_finite() && *d > 0.0 && *d <= 3600.0)) {
        bad.push(Problem::new(key("duration_s"), d.to_string(), "0 < duration_s ≤ 3600"));
    }
    if let Some(d) = c.timeout_s.filter(|d| !(d.is_finite() && *d > 0.0 && *d <= 86_400.0)) {
        bad.push(Problem::new(key("timeout_s"), d.to_string(), "0 < timeout_s ≤ 86400 seconds"));
    }
    if let Some(p) = c.initial.filter(|p| p.iter().any(|v| !v.is_finite())) {
        bad.push(Problem::new(key("initial"), format!("{p:?}"), "three finite numbers [X, Y, θ]"));
    }
    let modes = c.modes.unwrap_or_else(|| default_modes.to_vec());
    if modes.is_empty() {
        bad.push(Problem::new(key("modes"), "[]", "at least one of sil, lockstep, rt, bench"));
    }
    let mut expect: Vec<Expect> = Vec::new();
    let n = c.expect.len();
    for (j, e) in c.expect.into_iter().enumerate() {
        let ekey = |k: &str| format!("case[{i}].expect[{j}].{k}");
        let x = match criterion(e, &ekey) {
            Ok(x) => x,
            Err(p) => {
                bad.push(p);
                continue;
            }
        };
        if expect.iter().any(|y| y.name == x.name) {
            bad.push(Problem::new(ekey("name"), format!("{:?}", x.name), "a name no other criterion of the case has"));
        } else if expect.iter().any(|y| y.id == x.id) {
            let range = "an id no other criterion of the case has (give `id = …`: two criteria of one kind on one signal and window)";
            bad.push(Problem::new(ekey("id"), format!("{:?}", x.id), range));
        }
        expect.push(x);
    }
    if n == 0 {
        bad.push(Problem::new(key("expect"), "none", "at least one [[case.expect]]"));
    }
    let scenario = if c.scenario.is_absolute() { c.scenario } else { base.join(c.scenario) };
    Case {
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
        timeout_s: c.timeout_s,
    }
}

fn bound(min: Option<f64>, max: Option<f64>, key: &dyn Fn(&str) -> String) -> Result<Bound, Problem> {
    let b = Bound { min, max };
    let finite = min.is_none_or(f64::is_finite) && max.is_none_or(f64::is_finite);
    if (min.is_none() && max.is_none()) || !finite || min.zip(max).is_some_and(|(a, b)| a > b) {
        return Err(Problem::new(key("min/max"), format!("{min:?}/{max:?}"), "min and/or max, finite, min ≤ max"));
    }
    Ok(b)
}

/// The keys each kind takes besides its own, `name` and `id`.
const KIND_KEYS: [(&str, &[&str]); 4] = [
    ("metric", &["unit", "min", "max"]),
    ("signal", &["unit", "always", "eventually", "never", "window_s", "window"]),
    ("event", &["after", "within_ms", "each", "not_before"]),
    ("outcome", &[]),
];

/// One `[[case.expect]]`: exactly one of metric, signal, event, outcome, with only the keys
/// that kind takes.
fn criterion(e: RawExpect, key: &dyn Fn(&str) -> String) -> Result<Expect, Problem> {
    let kinds = [e.metric.is_some(), e.signal.is_some(), e.event.is_some(), e.outcome.is_some()];
    let Some(kind) = kinds.iter().position(|k| *k).filter(|_| kinds.iter().filter(|k| **k).count() == 1) else {
        return Err(Problem::new(
            key("metric|signal|event|outcome"),
            "…",
            "exactly one of metric, signal, event, outcome",
        ));
    };
    let (kind_name, takes) = KIND_KEYS[kind];
    if let Some(k) = e.given().into_iter().find(|k| !takes.contains(k)) {
        let range = format!("no `{k}` on a {kind_name} criterion (it takes {})", takes.join(", "));
        return Err(Problem::new(
            key(k),
            "given",
            if takes.is_empty() { format!("no `{k}` on an outcome criterion") } else { range },
        ));
    }
    let (name, id) = (e.name.clone(), e.id.clone());
    let (criterion, generated) = match kind {
        0 => metric(e, key)?,
        1 => signal(e, key)?,
        2 => event(e, key)?,
        _ => {
            let outcome = e.outcome.unwrap_or_default();
            (Criterion::Outcome { outcome: outcome.clone() }, format!("outcome {outcome}"))
        }
    };
    if let Some(id) = id.as_ref().filter(|i| i.trim().is_empty()) {
        return Err(Problem::new(key("id"), format!("{id:?}"), "a non-empty id"));
    }
    let id = id.unwrap_or_else(|| criterion.default_id());
    Ok(Expect { name: name.unwrap_or(generated), id, criterion })
}

fn metric(e: RawExpect, key: &dyn Fn(&str) -> String) -> Result<(Criterion, String), Problem> {
    let path = e.metric.unwrap_or_default();
    let b = bound(e.min, e.max, key)?;
    let name = format!("{path} {}", b.describe());
    Ok((Criterion::Metric { path, bound: b, unit: e.unit }, name))
}

fn signal(e: RawExpect, key: &dyn Fn(&str) -> String) -> Result<(Criterion, String), Problem> {
    let signal = e.signal.unwrap_or_default();
    if !signal.starts_with('/') || !signal.contains('.') {
        return Err(Problem::new(
            key("signal"),
            format!("{signal:?}"),
            "a topic and a field: \"/wmr/tracking.e_norm_m\"",
        ));
    }
    let t = [(e.always, Temporal::Always), (e.eventually, Temporal::Eventually), (e.never, Temporal::Never)];
    let given: Vec<_> = t.iter().filter_map(|(b, t)| b.map(|b| (b, *t))).collect();
    let [(b, temporal)] = given[..] else {
        return Err(Problem::new(key("always|eventually|never"), "…", "exactly one of always, eventually, never"));
    };
    let b = bound(b.min, b.max, key)?;
    let window = match (e.window_s, e.window) {
        (Some(_), Some(_)) => return Err(Problem::new(key("window"), "both", "window_s or window, not both")),
        (Some([a, b]), None) if a.is_finite() && b.is_finite() && a < b => Window::Span { from_s: a, to_s: b },
        (Some(w), None) => {
            return Err(Problem::new(key("window_s"), format!("{w:?}"), "[from, to] seconds, from < to"))
        }
        (None, Some(w)) => {
            let for_s = w.for_s.unwrap_or(f64::INFINITY);
            if for_s.is_nan() || for_s <= 0.0 {
                return Err(Problem::new(key("window.for"), for_s.to_string(), "> 0 seconds"));
            }
            Window::After { after: w.after, for_s }
        }
        (None, None) => Window::Whole,
    };
    let name = format!("{signal} {} {}", temporal.word(), b.describe());
    Ok((Criterion::Signal { signal, temporal, bound: b, window, unit: e.unit }, name))
}

fn event(e: RawExpect, key: &dyn Fn(&str) -> String) -> Result<(Criterion, String), Problem> {
    let event = e.event.unwrap_or_default();
    let after =
        e.after.ok_or_else(|| Problem::new(key("after"), "none", "an anchor: an event, injection:N or t=SECONDS"))?;
    let within_ms = e.within_ms.unwrap_or(f64::NAN);
    if !(within_ms.is_finite() && within_ms > 0.0) {
        return Err(Problem::new(key("within_ms"), within_ms.to_string(), "> 0 milliseconds"));
    }
    let (each, not_before) = (e.each.unwrap_or(false), e.not_before.unwrap_or(false));
    if each && (after.starts_with("t=") || after.rsplit_once(':').is_some_and(|(_, k)| k.parse::<u64>().is_ok())) {
        return Err(Problem::new(
            key("each"),
            "true",
            "an anchor that can happen more than once (an event, not `name:K` or t=…)",
        ));
    }
    let name = format!("{event} within {within_ms} ms of {}{after}", if each { "each " } else { "" });
    Ok((Criterion::Event { event, after, within_ms, each, not_before }, name))
}
