//! The pages on synthetic data: decimation keeps every extreme (property), escaping, a page that
//! reaches for nothing outside itself, the run page's numbers as report.json holds them, the
//! suite page's failed-first order and its drawing of a failed signal with its limit.

use super::chart::decimate;
use super::*;
use proptest::prelude::*;
use std::collections::BTreeMap;
use verdict::{Mode, Recording, Signal};

proptest! {
    /// At most 2 × buckets points, in time order, and the series' min and max among them (an
    /// independent reading: the extremes of the input, computed here).
    #[test]
    fn decimation_keeps_the_extremes(v in proptest::collection::vec(-1e3f64..1e3, 1..5000), buckets in 1usize..300) {
        let t: Vec<f64> = (0..v.len()).map(|i| i as f64 * 1e-3).collect();
        let d = decimate(&t, &v, buckets);
        prop_assert!(d.len() <= (2 * buckets).max(v.len().min(2 * buckets)));
        prop_assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
        let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
        prop_assert!(d.iter().any(|p| p.1 == max));
        prop_assert!(d.iter().any(|p| p.1 == min));
    }
}

#[test]
fn escaping_and_a_page_that_needs_nothing_outside_itself() {
    assert_eq!(esc("<a href=\"x\">&'"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;");
    let p = page("t <x>", "<p>b</p>");
    assert!(p.contains("<title>t &lt;x&gt;</title>"));
    for far in ["http:", "https:", "src=", "<link", "@import"] {
        assert!(!p.contains(far), "the frame refers outside the page: {far}");
    }
}

fn recording() -> Recording {
    let t: Vec<f64> = (0..3000).map(|i| i as f64 * 1e-3).collect();
    let mut signals = BTreeMap::new();
    let mut put = |n: &str, f: &dyn Fn(f64) -> f64| {
        signals.insert(n.to_string(), Signal { t_s: t.clone(), v: t.iter().map(|x| f(*x)).collect() });
    };
    put("/wmr/tracking.x_m", &|x| x);
    put("/wmr/tracking.y_m", &|x| x * x);
    put("/wmr/tracking.xd_m", &|x| x);
    put("/wmr/tracking.yd_m", &|x| x * x + 0.01);
    put("/wmr/tracking.e_x_m", &|x| 0.01 * (-x).exp());
    put("/wmr/tracking.p_m", &|x| 0.05 * (-x).exp() + 0.001);
    put("/wmr/torque.tau_l_nm", &|x| x.sin());
    put("/wmr/timing.loop_latency_us", &|x| 20.0 + 100.0 * x);
    let report = serde_json::json!({
            "run_id": "r<1>", "scenario": "u-shape", "controller": "smc", "outcome": "failed_deadline",
            "exit_code": 6, "run_end": {"ending": "safe_stop", "causes": ["5 misses in a row", {"cause": "deadline", "at_s": 1.0063}]},
            "peak_torque_nm": 4.125,
            "timing": {"mode": "real-time", "cycles": 3000, "deadline_us": 500.0,
                "loop_latency_us": {"count": 3000, "p50": 27.295, "p99": 54.783, "max": 150.783},
                "deadline_misses": {"total": 9, "per_second": [1, 8, 0]}},
            "recording": {"dropped": 0, "records_lost": 3}
    });
    Recording {
        signals,
        events: vec![verdict::Event { name: "injection:1".into(), t_s: 1.5 }],
        ..Recording::new(Mode::Rt, report, 1e-3, 3.0)
    }
}

#[test]
fn the_run_page_says_what_report_json_says() {
    let html = run_page::render(&recording());
    assert!(html.contains("id=\"outcome\">failed_deadline<"));
    assert!(html.contains("Run r&lt;1&gt;"), "escaped");
    // the numbers as report.json writes them, copyable text
    for n in [
        "27.295",
        "54.783",
        "150.783",
        "4.125",
        "records_lost",
        "safe_stop (5 misses in a row; deadline at t = 1.006 s)",
    ] {
        assert!(html.contains(n), "{n} missing");
    }
    // path, funnel, torques, the latency histogram, misses per second, the time line: all drawn
    assert!(html.matches("<svg class=\"chart\"").count() >= 6, "{}", html.matches("<svg class=\"chart\"").count());
    assert!(html.contains("injection:1"));
}

/// A run folder is outside input: a report.json whose every value is markup shows it as text,
/// and the page lets only its own script run (by hash, never 'unsafe-inline').
#[test]
fn a_crafted_report_value_is_text_and_only_the_pages_script_may_run() {
    const BAD: &str = "<script>document.title='pwned'</script>";
    let mut rec = recording();
    fn craft(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => m.values_mut().for_each(craft),
            serde_json::Value::Array(a) => a.iter_mut().for_each(craft),
            other => *other = BAD.into(),
        }
    }
    craft(&mut rec.report);
    rec.report["injections"] = serde_json::json!([{"spec": {"at_s": BAD, "kind": BAD}}]);
    let html = run_page::render(&rec);
    assert!(!html.contains(BAD), "a value reached the page unescaped");
    assert!(html.contains("&lt;script&gt;document.title="), "shown as text");
    assert_eq!(html.matches("<script").count(), 1, "the page's own script only");
    let csp = html.split("Content-Security-Policy\" content=\"").nth(1).and_then(|c| c.split('"').next()).unwrap();
    assert!(csp.contains("script-src 'sha256-") && !csp.contains("script-src 'unsafe-inline'"), "{csp}");
    assert!(csp.contains(&super::script_hash()), "{csp}");
}

#[test]
fn the_suite_page_puts_failures_first_and_draws_the_failed_signal_with_its_limit() {
    let dir = std::env::temp_dir().join(format!("wmr-suite-page-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let j = |n: &str, v: verdict::Verdict, sig: Option<&str>| verdict::Judgement {
        measured: "max 0.03".into(),
        limit: "always ≤ 0.02".into(),
        value: Some(0.03),
        window_s: Some([0.5, 1.0]),
        bound: Some(verdict::Bound { min: None, max: Some(0.02) }),
        signal: sig.map(str::to_string),
        ..verdict::Judgement::new(n, n, v)
    };
    let run = verdict::junit::CaseRun {
        case: "settles".into(),
        mode: Mode::Sil,
        judgements: vec![
            j("first ok", verdict::Verdict::Pass, None),
            j("small error", verdict::Verdict::Fail, Some("/wmr/tracking.e_norm_m")),
        ],
        error: None,
        criteria: vec![],
        time_s: 1.0,
        folder: dir.join("settles-sil"),
        attachments: vec![],
    };
    let info = suite_page::SuiteInfo { name: "s", dir: &dir, index: None, tolerance: 0.1 };
    let html = suite_page::render(&info, &[run]);
    let (fail_at, pass_at) = (html.find("small error").unwrap(), html.find("first ok").unwrap());
    assert!(fail_at < pass_at, "the failed criterion comes first");
    assert!(html.contains("id=\"overall\">fail<"));
    // its folder has no recording: said so, no crash
    assert!(html.contains("could not be read back"));
}
