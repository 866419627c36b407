//! Response-within as HIL tools define it: every occurrence with `each`, a response before its
//! anchor with `not_before`, `name:K` counted from t = 0 on both sides, a negative delay kept as
//! the measured value it is. The timeline of eval/event.rs's module doc.

use super::*;

/// Stalls at 1.0 and 3.0 s; safe-stops at 0.5, 1.004 and 3.020 s.
fn timeline() -> Recording {
    let mut r = rec(Mode::Rt, &[("stall", 1.0), ("stall", 3.0), ("safe_stop_sent", 0.5), ("safe_stop_sent", 1.004)]);
    r.events.push(Event { name: "safe_stop_sent".into(), t_s: 3.020 });
    r
}

fn judge(toml: &str) -> Judgement {
    verdict(toml, &timeline())
}

#[test]
fn the_first_anchor_alone_by_default() {
    let j = judge("event = \"safe_stop_sent\"\nafter = \"stall\"\nwithin_ms = 10");
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    assert!((j.value.unwrap() - 4.0).abs() < 1e-6, "{j:?}");
}

#[test]
fn each_occurrence_needs_its_response_and_the_worst_is_kept() {
    let j = judge("event = \"safe_stop_sent\"\nafter = \"stall\"\nwithin_ms = 10\neach = true");
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!((j.value.unwrap() - 20.0).abs() < 1e-6, "{j:?}");
    assert!(j.measured.contains("worst of 2") && j.why.contains("t = 3.000"), "{j:?}");
    assert_eq!(j.window_s.map(|w| w[0]), Some(3.0), "the late one's window is drawn");
    let j = judge("event = \"safe_stop_sent\"\nafter = \"stall\"\nwithin_ms = 25\neach = true");
    assert_eq!(j.verdict, Verdict::Pass, "{j:?}");
    // a repeated anchor without a response of its own
    let mut r = timeline();
    r.events.retain(|e| e.t_s < 3.01);
    let j = verdict("event = \"safe_stop_sent\"\nafter = \"stall\"\nwithin_ms = 25\neach = true", &r);
    assert_eq!((j.verdict, j.measured.as_str()), (Verdict::Fail, "never"), "{j:?}");
    assert!(j.why.contains("the 2nd `stall`"), "{j:?}");
}

#[test]
fn a_response_before_its_anchor_fails_with_not_before() {
    let j = judge("event = \"safe_stop_sent\"\nafter = \"stall\"\nwithin_ms = 10\nnot_before = true");
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!(j.why.contains("t = 0.500 s came before `stall`"), "{j:?}");
    assert!((j.value.unwrap() + 500.0).abs() < 1e-6, "a negative delay is a measured value: {j:?}");
}

#[test]
fn name_k_counts_from_t0_on_both_sides_and_a_negative_delay_is_measured() {
    // the 2nd stall (3.0 s) answered by the 2nd safe-stop from t = 0 (1.004 s): −1996 ms
    let j = judge("event = \"safe_stop_sent:2\"\nafter = \"stall:2\"\nwithin_ms = 10");
    assert_eq!(j.verdict, Verdict::Pass, "a negative delay is within ≤ 10 ms: {j:?}");
    assert!((j.value.unwrap() + 1996.0).abs() < 1e-6, "{j:?}");
    assert_eq!(j.measured, "-1996.000 ms");
    let j = judge("event = \"safe_stop_sent:3\"\nafter = \"stall:2\"\nwithin_ms = 10");
    assert_eq!(j.verdict, Verdict::Fail, "{j:?}");
    assert!((j.value.unwrap() - 20.0).abs() < 1e-6, "{j:?}");
}
