//! No pass without evidence: a window the samples do not cover, a gap, a span the recording
//! lost, a topic the folder lacks or could not read, what the mode cannot measure; and the
//! values the trends keep (least margin, nearest the forbidden region, time to satisfaction).

use super::*;

const E_NORM: &str = "/wmr/tracking.e_norm_m";

/// `n + 1` samples of 0.001 at h = 1 ms from t = 0 (a run cut after n ticks), in a run planned
/// for `end_s`.
fn cut_run(mode: Mode, n: usize, end_s: f64) -> Recording {
    let mut r = rec(mode, &[]);
    let t: Vec<f64> = (0..=n).map(|i| i as f64 * 1e-3).collect();
    r.signals.insert(E_NORM.into(), Signal { v: vec![1e-5; t.len()], t_s: t });
    (r.step_s, r.end_s) = (1e-3, end_s);
    r
}

#[test]
fn a_run_that_ends_at_3_1_s_fails_a_window_to_14_s() {
    let r = cut_run(Mode::Lockstep, 3100, 14.0);
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1e-4 }}\nwindow_s = [3.0, 14.0]"), &r);
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!(j.why.contains("recording covers [3.000, 3.100] of [3.000, 14.000] s"), "{j:?}");
    assert_eq!(j.window_s, Some([3.0, 14.0]), "the window asked for is kept");
    assert_eq!(j.covered_s, Some([3.0, 3.1]), "and the one covered");
    // the whole run ends at the planned end, not at the last sample
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1e-4 }}"), &r);
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    // a run that reached its end passes the same criterion
    let j =
        verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1e-4 }}"), &cut_run(Mode::Lockstep, 14000, 14.0));
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
}

#[test]
fn a_gap_longer_than_two_steps_fails_always_and_never() {
    let mut r = cut_run(Mode::Rt, 1000, 1.0);
    let s = r.signals.get_mut(E_NORM).unwrap();
    // samples 400..=402 gone: a gap of 4 ms at t = 0.399
    for _ in 0..3 {
        s.t_s.remove(400);
        s.v.remove(400);
    }
    for b in ["always = { max = 1 }", "never = { min = 1 }"] {
        let j = verdict(&format!("signal = \"{E_NORM}\"\n{b}"), &r);
        assert_eq!(j.verdict, Verdict::Fail, "{b}: {j:?}");
        assert!(j.why.contains("gap of 4.0 ms at t = 0.399 s"), "{j:?}");
    }
    // one sample gone (2 ms) is within two steps
    let mut r = cut_run(Mode::Rt, 1000, 1.0);
    let s = r.signals.get_mut(E_NORM).unwrap();
    s.t_s.remove(400);
    s.v.remove(400);
    assert_eq!(verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1 }}"), &r).verdict, Verdict::Pass);
}

#[test]
fn eventually_passes_on_its_sample_even_where_the_recording_stops() {
    let mut r = cut_run(Mode::Lockstep, 2000, 14.0);
    r.signals.get_mut(E_NORM).unwrap().v[1500] = 0.5;
    let j = verdict(&format!("signal = \"{E_NORM}\"\neventually = {{ min = 0.4 }}\nwindow_s = [1.0, 14.0]"), &r);
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    // the value kept is the time to the first satisfaction, held to the window's length
    assert!((j.value.unwrap() - 0.5).abs() < 1e-9, "{j:?}");
    assert_eq!(j.bound, Some(Bound { min: None, max: Some(13.0) }));
    assert_eq!(j.unit.as_deref(), Some("s"));
    let j = verdict(&format!("signal = \"{E_NORM}\"\neventually = {{ min = 0.6 }}\nwindow_s = [1.0, 14.0]"), &r);
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!(j.why.contains("recording covers"), "{j:?}");
}

#[test]
fn a_window_over_a_span_the_recording_lost_is_an_error() {
    let mut r = cut_run(Mode::Rt, 14000, 14.0);
    r.lost.push(Lost { from_s: 5.0, to_s: 14.0, why: "run.mcap is cut".into() });
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1 }}\nwindow_s = [3.0, 6.0]"), &r);
    assert_eq!(j.verdict, Verdict::Error, "{j:?}");
    assert!(j.why.contains("lost [5.000, 14.000]") && j.why.contains("run.mcap is cut"), "{j:?}");
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 1 }}\nwindow_s = [1.0, 4.0]"), &r);
    assert_eq!(j.verdict, Verdict::Pass, "a window before the loss is judged: {j:?}");
}

#[test]
fn a_topic_the_mode_must_have_and_the_folder_lacks_is_an_error_that_says_why() {
    let mut r = rec(Mode::Lockstep, &[]);
    r.topics.remove("/wmr/tracking");
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 9 }}"), &r);
    assert_eq!(j.verdict, Verdict::Error, "{j:?}");
    assert!(j.why.contains("holds no /wmr/tracking"), "{j:?}");
    r.unreadable.insert("/wmr/tracking".into(), "its channel has another build's schema".into());
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ max = 9 }}"), &r);
    assert_eq!((j.verdict, j.why.as_str()), (Verdict::Error, "its channel has another build's schema"));
}

#[test]
fn what_a_mode_cannot_measure_is_skipped_with_the_reason() {
    let lockstep = rec(Mode::Lockstep, &[]);
    let j = verdict("signal = \"/wmr/timing.loop_latency_us\"\nalways = { max = 100 }", &lockstep);
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    assert!(j.why.contains("lockstep has no clock"), "{j:?}");
    let j = verdict("metric = \"timing.loop_latency_us.p99\"\nmax = 100", &lockstep);
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    // a histogram with no samples measured nothing: skipped, never "measured 0"
    let j = verdict("metric = \"timing.wake_lateness_us.p99\"\nmax = 100", &rec(Mode::Rt, &[]));
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    assert!(j.why.contains("count 0"), "{j:?}");
    // the drive's topic in a run without a drive; with drive samples written, their absence is an error
    let mut rt = rec(Mode::Rt, &[]);
    let j = verdict("signal = \"/wmr/drive.bus_voltage_v\"\nalways = { min = 20 }", &rt);
    assert_eq!(j.verdict, Verdict::Skipped, "{j:?}");
    rt.report["recording"] = serde_json::json!({"messages": {"/wmr/drive": 300}});
    let j = verdict("signal = \"/wmr/drive.bus_voltage_v\"\nalways = { min = 20 }", &rt);
    assert_eq!(j.verdict, Verdict::Error, "{j:?}");
    assert!(j.why.contains("wrote 300 /wmr/drive messages"), "{j:?}");
}

#[test]
fn always_keeps_the_sample_of_least_margin_and_never_the_one_nearest_the_region() {
    let mut r = rec(Mode::Lockstep, &[]);
    // e = 0, 0.1, …, 1.0: in [0.15, 0.95] the least margin is at 1.0 (0.05 beyond the max)
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ min = -0.05, max = 0.95 }}"), &r);
    assert_eq!((j.verdict, j.value), (Verdict::Fail, Some(1.0)), "{j:?}");
    let j = verdict(&format!("signal = \"{E_NORM}\"\nalways = {{ min = 0.05, max = 2.0 }}"), &r);
    assert_eq!((j.verdict, j.value), (Verdict::Fail, Some(0.0)), "the lower edge is the nearer: {j:?}");
    // never in [2, 3]: the nearest sample to the region is the largest
    let j = verdict(&format!("signal = \"{E_NORM}\"\nnever = {{ min = 2.0, max = 3.0 }}"), &r);
    assert_eq!((j.verdict, j.value, j.direction), (Verdict::Pass, Some(1.0), Some(Direction::Outside)), "{j:?}");
    // never ≤ -1: the nearest is the smallest (the old rule kept the max whenever a max existed)
    r.signals.get_mut(E_NORM).unwrap().v[3] = -0.5;
    let j = verdict(&format!("signal = \"{E_NORM}\"\nnever = {{ max = -1.0 }}"), &r);
    assert_eq!((j.verdict, j.value), (Verdict::Pass, Some(-0.5)), "{j:?}");
}

#[test]
fn never_regresses_towards_its_bound_not_away_from_it() {
    let b = Bound { min: None, max: Some(1.0) };
    // never ≤ 1: a value that fell from 3 to 1.5 moved towards the forbidden region
    assert!(Direction::Outside.worse_by(&b, 3.0, 1.5) > 0.0);
    assert!(Direction::Outside.worse_by(&b, 1.5, 3.0) < 0.0, "moving away is an improvement");
    assert!(Direction::Inside.worse_by(&b, 0.2, 0.8) > 0.0);
}
