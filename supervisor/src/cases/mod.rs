//! A suite's cases as `test` and `check` both see them: the checks a suite gets at load beyond
//! the `verdict` crate's (every injection spec parsed, every scenario resolved with the case's
//! `set`, pose and duration), the case's resolved scenario, the rig faults SIL cannot apply
//! (by `common::inject`'s own `is_fault`, never by string), and the comparison of a run folder
//! with the case it is judged for.

pub mod child;

use common::inject::Inject;
use common::scenario::Scenario;
use serde_json::Value;
use verdict::{Case, Mode, Problem, Suite};

/// The scenario text of a case: its file with the case's `set` keys replaced.
pub fn scenario_text(case: &Case) -> anyhow::Result<String> {
    use anyhow::{anyhow, Context};
    let text =
        std::fs::read_to_string(&case.scenario).with_context(|| format!("reading {}", case.scenario.display()))?;
    if case.set.is_empty() {
        return Ok(text);
    }
    let mut doc: toml::Table = toml::from_str(&text).with_context(|| format!("{}", case.scenario.display()))?;
    for (path, v) in &case.set {
        let keys: Vec<&str> = path.split('.').collect();
        let (last, tables) = keys.split_last().ok_or_else(|| anyhow!("set: an empty key"))?;
        let mut t = &mut doc;
        for k in tables {
            t = t
                .entry(k.to_string())
                .or_insert_with(|| toml::Value::Table(Default::default()))
                .as_table_mut()
                .ok_or_else(|| anyhow!("set.{path}: `{k}` is not a table in {}", case.scenario.display()))?;
        }
        t.insert(last.to_string(), v.clone());
    }
    Ok(toml::to_string(&doc)?)
}

/// The case's injections that `mode` applies (SIL: the physical ones).
pub fn injections_in(case: &Case, mode: Mode) -> Vec<String> {
    case.inject.iter().filter(|s| mode != Mode::Sil || !is_rig_fault(s)).cloned().collect()
}

/// An injection of the rig's processes or messages (stall, kill, delay, drop, corrupt).
pub fn is_rig_fault(spec: &str) -> bool {
    Inject::parse(spec).is_ok_and(|i| i.kind.is_fault())
}

/// The case's scenario as a run of it in `mode` resolves it (the `set` keys, pose, duration and
/// the injections the mode applies).
pub fn resolved(case: &Case, mode: Mode) -> anyhow::Result<Scenario> {
    let text = scenario_text(case)?;
    let file = case.scenario.display().to_string();
    let scn = Scenario::from_toml(&text, &file)?;
    let (scn, _) = crate::scenario::resolve(scn, &file, case.initial, case.duration_s, &injections_in(case, mode))
        .map_err(|f| f.error)?;
    Ok(scn)
}

/// What the suite's cases ask that cannot run: an injection that does not parse, a scenario
/// that does not load or resolve (a bad `set` key, a pose outside it).
pub fn problems(suite: &Suite) -> Vec<Problem> {
    let mut bad = Vec::new();
    for (i, case) in suite.cases.iter().enumerate() {
        for (j, spec) in case.inject.iter().enumerate() {
            if let Err(e) = Inject::parse(spec) {
                bad.push(Problem::new(format!("case[{i}].inject[{j}]"), format!("{spec:?}"), e));
            }
        }
        if case.inject.iter().any(|s| Inject::parse(s).is_err()) {
            continue;
        }
        if let Err(e) = resolved(case, Mode::Lockstep) {
            let key = if case.set.is_empty() { "scenario" } else { "scenario/set" };
            let range = format!("a scenario that loads with the case's overrides ({e:#})");
            bad.push(Problem::new(format!("case[{i}].{key}"), format!("{:?}", case.scenario.display()), range));
        }
    }
    bad
}

fn pose(v: &Value) -> String {
    let n: Vec<String> = v.as_array().into_iter().flatten().filter_map(Value::as_f64).map(|x| format!("{x}")).collect();
    format!("({})", n.join(", "))
}

/// Where the folder (its report.json) and the case differ: controller, initial pose, duration,
/// injections, and the rest of the resolved scenario (its `rig` settings aside: a case's `args`
/// set those); empty when the folder is the case's run.
pub fn differences(case: &Case, mode: Mode, report: &Value) -> anyhow::Result<Vec<String>> {
    let want = serde_json::to_value(resolved(case, mode)?)?;
    let got = &report["scenario_resolved"];
    let mut d = Vec::new();
    let (rc, rp) = (report["controller"].as_str().unwrap_or("?"), pose(&report["initial"]));
    let cp = pose(&want["initial"]["pose"]);
    if rc != case.controller || rp != cp {
        d.push(format!("the folder ran {rc} from {rp}; the case asks {} from {cp}", case.controller));
    }
    if got.is_null() {
        d.push("report.json has no `scenario_resolved`: the folder's scenario cannot be compared".into());
        return Ok(d);
    }
    let (gd, wd) = (&got["sim"]["duration_s"], &want["sim"]["duration_s"]);
    if gd != wd {
        d.push(format!("the folder ran {gd} s; the case asks {wd} s"));
    }
    let (gi, wi) = (&got["inject"], &want["inject"]);
    let empty = |v: &Value| v.is_null() || v.as_array().is_some_and(Vec::is_empty);
    if gi != wi && !(empty(gi) && empty(wi)) {
        let n = |v: &Value| v.as_array().map_or(0, Vec::len);
        d.push(format!("the folder ran {} injections; the case asks {} ({:?})", n(gi), n(wi), case.inject));
    }
    let strip = |v: &Value| {
        let mut v = v.clone();
        // the rig's settings come from the case's `args` (--rt, --escalate-after), not its scenario
        for k in ["inject", "initial", "rig"] {
            v.as_object_mut().map(|o| o.remove(k));
        }
        v["sim"].as_object_mut().map(|o| o.remove("duration_s"));
        v
    };
    if strip(got) != strip(&want) {
        d.push(format!(
            "the folder's scenario (`{}`) is not the case's ({} with its `set`)",
            got["name"].as_str().unwrap_or("?"),
            case.scenario.display()
        ));
    }
    Ok(d)
}
