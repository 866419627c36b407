//! The evaluator on synthetic signals and events (windows, edges, an event that never comes,
//! an empty window, NaN, an absent signal), the suite parser's refusals, and JUnit's shape;
//! [`evidence`]: coverage, lost spans, what a mode cannot have; [`loading`]: the catalogue's
//! checks at load; [`events`]: response-within.

mod events;
mod evidence;
mod loading;

use crate::eval::*;
use crate::load::parse;
use crate::suite::*;
use std::collections::BTreeSet;
use std::path::Path;

pub(crate) const HEAD: &str = "[suite]\nname = \"s\"\nmodes = [\"lockstep\"]\n[[case]]\nname = \"c\"\nscenario = \"x.toml\"\ninject = [\"at=0.25s kind=force px=1 for=0.1s\"]\n";

pub(crate) fn expect_of(toml_expect: &str) -> Expect {
    let text = format!("{HEAD}[[case.expect]]\n{toml_expect}\n");
    let s = parse(&text, Path::new("/suites/t.toml")).unwrap_or_else(|e| panic!("{e}"));
    s.cases[0].expect[0].clone()
}

/// A ramp v = t over t = 0, 0.1, …, 1.0 on /wmr/tracking.e_norm_m (h = 0.1 s, a 1 s run), plus
/// `extra` events.
pub(crate) fn rec(mode: Mode, events: &[(&str, f64)]) -> Recording {
    let t: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
    let report = serde_json::json!({
        "outcome": "passed", "settling_time_s_2mm": 0.8, "settling_time_s_10mm": null,
        "timing": {"loop_latency_us": {"count": 10, "p99": 42.0}, "wake_lateness_us": {"count": 0, "p99": 0.0}},
    });
    let mut r = Recording::new(mode, report, 0.1, 1.0);
    r.signals.insert("/wmr/tracking.e_norm_m".to_string(), Signal { t_s: t.clone(), v: t.clone() });
    r.topics = BTreeSet::from(["/wmr/tracking".to_string(), "/wmr/state".to_string()]);
    r.events = events.iter().map(|(n, t)| Event { name: n.to_string(), t_s: *t }).collect();
    r
}

/// A judgement with only a name and a verdict.
fn bare(name: &str, v: Verdict) -> Judgement {
    Judgement::new(name, name, v)
}

pub(crate) fn verdict(e: &str, r: &Recording) -> Judgement {
    evaluate_one(&expect_of(e), r)
}

#[test]
fn a_window_includes_both_edges() {
    let r = rec(Mode::Lockstep, &[]);
    // samples 0.3 … 0.6 inside [0.3, 0.6]: their max is 0.6, exactly the bound
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.6 }\nwindow_s = [0.3, 0.6]", &r);
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.59 }\nwindow_s = [0.3, 0.6]", &r);
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!(j.why.contains("0.6 at t = 0.600"), "{j:?}");
}

#[test]
fn eventually_and_never_over_a_window() {
    let r = rec(Mode::Lockstep, &[]);
    let ev = |b: &str| verdict(&format!("signal = \"/wmr/tracking.e_norm_m\"\n{b}\nwindow_s = [0.0, 0.5]"), &r).verdict;
    assert_eq!(ev("eventually = { min = 0.5 }"), Verdict::Pass);
    assert_eq!(ev("eventually = { min = 0.51 }"), Verdict::Fail);
    assert_eq!(ev("never = { min = 0.51 }"), Verdict::Pass);
    assert_eq!(ev("never = { min = 0.5 }"), Verdict::Fail);
}

#[test]
fn an_empty_window_never_passes() {
    let r = rec(Mode::Lockstep, &[]);
    for b in ["always = { max = 10 }", "never = { min = 10 }", "eventually = { max = 10 }"] {
        let j = verdict(&format!("signal = \"/wmr/tracking.e_norm_m\"\n{b}\nwindow_s = [2.0, 3.0]"), &r);
        assert_eq!(j.verdict, Verdict::Fail, "{b}: {j:?}");
        assert_eq!(j.measured, "no samples");
    }
}

#[test]
fn nan_in_a_signal_fails_always_and_never_and_is_passed_over_by_eventually() {
    let mut r = rec(Mode::Lockstep, &[]);
    r.signals.get_mut("/wmr/tracking.e_norm_m").unwrap().v[4] = f64::NAN;
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 10 }", &r);
    assert_eq!((j.verdict, j.measured.as_str()), (Verdict::Fail, "NaN"), "{j:?}");
    assert!(j.why.contains("t = 0.400"));
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\nnever = { min = 10 }", &r);
    assert_eq!(j.verdict, Verdict::Fail);
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\neventually = { min = 0.9 }", &r);
    assert_eq!(j.verdict, Verdict::Pass);
}

#[test]
fn an_absent_signal_is_an_error_and_a_topic_the_mode_cannot_record_a_skip() {
    let j = verdict("signal = \"/wmr/tracking.e_x_m\"\nalways = { max = 1 }", &rec(Mode::Lockstep, &[]));
    assert_eq!(j.verdict, Verdict::Error, "{j:?}");
    let r = rec(Mode::Sil, &[]);
    let j = verdict("signal = \"/wmr/timing.loop_latency_us\"\nalways = { max = 60 }", &r);
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    assert!(j.why.contains("sil does not record /wmr/timing"), "{j:?}");
}

#[test]
fn a_window_after_an_event() {
    let r = rec(Mode::Lockstep, &[("injection:1", 0.25)]);
    let j = verdict(
        "signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.5 }\nwindow = { after = \"injection:1\", for = 0.25 }",
        &r,
    );
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    let j = verdict(
        "signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.5 }\nwindow = { after = \"injection:1\", for = 0.36 }",
        &r,
    );
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    // an anchor that never happened: the case did not run as written
    let j = verdict("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 9 }\nwindow = { after = \"kill\" }", &r);
    assert_eq!(j.verdict, Verdict::Error, "{j:?}");
}

#[test]
fn response_within_counts_only_what_comes_after_the_anchor() {
    let ev = [("miss", 0.1), ("miss", 0.2), ("miss", 0.3), ("safe_stop_sent", 0.05), ("safe_stop_sent", 0.305)];
    let r = rec(Mode::Rt, &ev);
    let j = verdict("event = \"safe_stop_sent\"\nafter = \"miss:3\"\nwithin_ms = 10", &r);
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    assert_eq!(j.measured, "5.000 ms");
    // the number kept is the delay in ms; the window drawn runs from the anchor to the limit
    assert!((j.value.unwrap() - 5.0).abs() < 1e-9, "{j:?}");
    assert_eq!(j.window_s.map(|w| w[0]), Some(0.3));
    assert!((j.window_s.unwrap()[1] - 0.31).abs() < 1e-12, "{j:?}");
    let j = verdict("event = \"safe_stop_sent\"\nafter = \"miss:3\"\nwithin_ms = 4", &r);
    assert_eq!(j.verdict, Verdict::Fail);
    // the event that never comes
    let j = verdict("event = \"plant_lost\"\nafter = \"miss\"\nwithin_ms = 1000", &r);
    assert_eq!((j.verdict, j.measured.as_str()), (Verdict::Fail, "never"));
    // at a time
    let j = verdict("event = \"safe_stop_sent\"\nafter = \"t=0.3\"\nwithin_ms = 5.0001", &r);
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    // SIL has no supervisor: skipped, never passed
    let j = verdict("event = \"safe_stop_sent\"\nafter = \"t=0.3\"\nwithin_ms = 5", &rec(Mode::Sil, &ev));
    assert_eq!(j.verdict, Verdict::Skipped);
}

#[test]
fn metrics_outcomes_and_nulls() {
    let r = rec(Mode::Lockstep, &[]);
    let j = verdict("metric = \"settling_time_s_2mm\"\nmax = 1.0", &r);
    assert_eq!((j.verdict, j.value, j.window_s), (Verdict::Pass, Some(0.8), None));
    assert_eq!(verdict("metric = \"settling_time_s_2mm\"\nmax = 0.5", &r).verdict, Verdict::Fail);
    assert_eq!(
        verdict("metric = \"timing.loop_latency_us.p99\"\nmax = 60", &rec(Mode::Rt, &[])).verdict,
        Verdict::Pass
    );
    let j = verdict("metric = \"settling_time_s_10mm\"\nmax = 1", &r);
    assert_eq!((j.verdict, j.measured.as_str(), j.value), (Verdict::Fail, "null", None));
    // a value the mode reports and the report lacks: an error, in SIL as on the rig
    assert_eq!(verdict("metric = \"peak_torque_nm\"\nmax = 1", &r).verdict, Verdict::Error);
    assert_eq!(verdict("metric = \"peak_torque_nm\"\nmax = 1", &rec(Mode::Sil, &[])).verdict, Verdict::Error);
    // a value SIL does not measure: skipped, with the reason
    let j = verdict("metric = \"allocations.plant_loop\"\nmax = 0", &rec(Mode::Sil, &[]));
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    assert_eq!(verdict("outcome = \"passed\"", &r).verdict, Verdict::Pass);
    assert_eq!(verdict("outcome = \"failed_deadline\"", &r).verdict, Verdict::Fail);
}

#[test]
fn the_parser_names_file_key_and_range() {
    let bad = |e: &str| {
        let text = format!("{HEAD}[[case.expect]]\n{e}\n");
        parse(&text, Path::new("/suites/t.toml")).unwrap_err().to_string()
    };
    let m = bad("metric = \"x\"");
    assert!(m.contains("/suites/t.toml") && m.contains("case[0].expect[0].min/max"), "{m}");
    let m = bad("metric = \"x\"\nsignal = \"/a.b\"\nmax = 1");
    assert!(m.contains("exactly one of metric, signal, event, outcome"), "{m}");
    let m = bad("signal = \"/a.b\"\nalways = { max = 1 }\nwindow_s = [3.0, 1.0]");
    assert!(m.contains("case[0].expect[0].window_s") && m.contains("from < to"), "{m}");
    let m = bad("event = \"stop\"\nafter = \"t=1\"\nwithin_ms = -1");
    assert!(m.contains("within_ms") && m.contains("> 0"), "{m}");
    let m = bad("metric = \"x\"\nmax = 1\ncolour = \"red\"");
    assert!(m.contains("/suites/t.toml") && m.contains("colour"), "{m}");
    let m = parse("[suite]\nname = \"s\"\n", Path::new("/suites/t.toml")).unwrap_err().to_string();
    assert!(m.contains("at least one [[case]]"), "{m}");
    let m = parse(&format!("{HEAD}controller = \"pid\"\n"), Path::new("t.toml")).unwrap_err().to_string();
    assert!(m.contains("case[0].controller"), "{m}");
}

#[test]
fn relative_scenarios_are_the_suite_files_and_modes_default_from_the_suite() {
    let s = parse(&format!("{HEAD}[[case.expect]]\noutcome = \"passed\"\n"), Path::new("/a/suites/t.toml")).unwrap();
    assert_eq!(s.cases[0].scenario, Path::new("/a/suites/x.toml"));
    assert_eq!(s.cases[0].modes, vec![Mode::Lockstep]);
    assert_eq!(s.cases[0].expect[0].name, "outcome passed");
    assert_eq!(s.cases[0].expect[0].id, "outcome");
}

#[test]
fn a_margin_is_the_distance_to_the_nearer_edge() {
    let max = Bound { min: None, max: Some(2.0) };
    let min = Bound { min: Some(1.0), max: None };
    let both = Bound { min: Some(0.0), max: Some(10.0) };
    assert_eq!((max.margin(1.5), max.margin(2.5)), (0.5, -0.5));
    assert_eq!((min.margin(1.5), min.margin(0.0)), (0.5, -1.0));
    assert_eq!((both.margin(3.0), both.margin(8.0)), (3.0, 2.0));
}

#[test]
fn overall_ranks_error_over_failure_over_pass() {
    let j = |v| bare("x", v);
    assert_eq!(overall(&[j(Verdict::Pass), j(Verdict::Skipped)]), Verdict::Pass);
    assert_eq!(overall(&[j(Verdict::Pass), j(Verdict::Fail)]), Verdict::Fail);
    assert_eq!(overall(&[j(Verdict::Error), j(Verdict::Fail)]), Verdict::Error);
    assert_eq!(overall(&[j(Verdict::Skipped)]), Verdict::Skipped);
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// `always ≤ m` passes exactly when the window's largest sample is ≤ m; `never ≥ m`
        /// exactly when it is below m (an independent statement of the same rule).
        #[test]
        fn always_and_never_agree_with_the_windows_maximum(
            v in proptest::collection::vec(-10.0f64..10.0, 1..50), m in -10.0f64..10.0, a in 0usize..50, w in 1usize..50,
        ) {
            let t: Vec<f64> = (0..v.len()).map(|i| i as f64).collect();
            let (from, to) = (a as f64, (a + w) as f64);
            let inside: Vec<f64> = v.iter().enumerate().filter(|(i, _)| *i >= a && *i <= a + w).map(|(_, x)| *x).collect();
            let mut r = rec(Mode::Lockstep, &[]);
            (r.step_s, r.end_s) = (1.0, (v.len() - 1) as f64);
            r.signals.insert("/wmr/tracking.e_norm_m".into(), Signal { t_s: t, v: v.clone() });
            let always = verdict(&format!("signal = \"/wmr/tracking.e_norm_m\"\nalways = {{ max = {m:?} }}\nwindow_s = [{from:?}, {to:?}]"), &r);
            let never = verdict(&format!("signal = \"/wmr/tracking.e_norm_m\"\nnever = {{ min = {m:?} }}\nwindow_s = [{from:?}, {to:?}]"), &r);
            // the window is covered when the samples reach both its edges
            if inside.is_empty() || a + w > v.len() - 1 {
                prop_assert_eq!(always.verdict, Verdict::Fail);
                prop_assert_eq!(never.verdict, Verdict::Fail);
            } else {
                let max = inside.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                prop_assert_eq!(always.verdict == Verdict::Pass, max <= m);
                prop_assert_eq!(never.verdict == Verdict::Pass, max < m);
                // the number kept for the trends is the window's maximum (the sample nearest
                // `max = m`); the window is the one asked for, and the samples covered it
                prop_assert_eq!(always.value, Some(max));
                prop_assert_eq!(always.window_s, Some([from, to]));
                prop_assert_eq!(always.covered_s, Some([from, to]));
                prop_assert_eq!(always.signal.as_deref(), Some("/wmr/tracking.e_norm_m"));
            }
        }
    }
}

#[test]
fn junit_has_a_suite_per_mode_and_a_case_per_criterion() {
    use crate::junit::*;
    let j = |n: &str, v| Judgement { measured: "3".into(), limit: "≤ 2".into(), why: String::new(), ..bare(n, v) };
    let runs = vec![
        CaseRun {
            case: "a".into(),
            mode: Mode::Sil,
            judgements: vec![j("x", Verdict::Pass), j("y", Verdict::Fail)],
            error: None,
            criteria: vec![],
            time_s: 2.0,
            folder: "/r/a-sil".into(),
            attachments: vec![],
        },
        CaseRun {
            case: "a".into(),
            mode: Mode::Rt,
            judgements: vec![],
            error: Some("no binary".into()),
            criteria: vec!["x".into(), "y".into()],
            time_s: 0.0,
            folder: "/r/a-rt".into(),
            attachments: vec!["/r/a-rt/plots.png".into()],
        },
    ];
    let xml = report("s", &runs);
    assert_eq!(xml.matches("<testsuite ").count(), 2, "{xml}");
    assert_eq!(xml.matches("<testcase ").count(), 4, "{xml}");
    assert!(xml.contains("classname=\"s.sil\"") && xml.contains("classname=\"s.rt\""), "{xml}");
    assert!(xml.contains("name=\"a :: y\""), "{xml}");
    // the failure's text in its body too (GitLab shows only the body)
    assert!(xml.contains(">measured 3, limit ≤ 2</failure>"), "{xml}");
    assert!(xml.contains("measured 3, limit ≤ 2"), "{xml}");
    assert!(xml.contains("the case did not run: no binary"), "{xml}");
    assert!(xml.contains("[[ATTACHMENT|/r/a-rt/plots.png]]"), "{xml}");
}
