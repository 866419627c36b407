//! The index on temporary databases: migrations (fresh, idempotent, a newer schema refused),
//! registrations read back, several writers at once losing nothing, the trend's regression rule
//! against an independent statement of it, a moved folder reported as such, `--since`.

use super::query::{self, Filter};
use super::record::{self, SuiteRow};
use super::*;
use std::path::Path;
use verdict::junit::CaseRun;
use verdict::{Bound, Judgement, Mode, Verdict};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmr-index-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn judgement(name: &str, v: f64, max: f64) -> Judgement {
    Judgement {
        measured: format!("{v}"),
        limit: format!("≤ {max}"),
        value: Some(v),
        bound: Some(Bound { min: None, max: Some(max) }),
        direction: Some(verdict::Direction::Inside),
        ..Judgement::new(name, &format!("metric:{name}"), if v <= max { Verdict::Pass } else { Verdict::Fail })
    }
}

fn case_run(case: &str, js: Vec<Judgement>, folder: &Path) -> CaseRun {
    CaseRun {
        case: case.into(),
        mode: Mode::Sil,
        judgements: js,
        error: None,
        criteria: vec![],
        time_s: 1.0,
        folder: folder.into(),
        attachments: vec![],
    }
}

fn series<'a>(case: &'a str, criterion: &'a str, mode: Option<&'a str>) -> query::Series<'a> {
    query::Series { suite: None, case, criterion, mode }
}

fn suite_row<'a>(dir: &'a Path, t: f64, build: &str) -> SuiteRow<'a> {
    let build = Build { name: build.into(), dirty: false };
    SuiteRow { name: "s", file: dir, folder: dir, started_unix_s: t, exit_code: 0, build }
}

#[test]
fn a_new_index_is_migrated_once_and_a_newer_one_refused() {
    let d = tmp("migrate");
    let p = d.join("i.sqlite");
    let c = open(&p).unwrap();
    let v: i64 = c.pragma_query_value(None, "user_version", |r| r.get(0)).unwrap();
    assert_eq!(v, SCHEMA_VERSION);
    let mode: String = c.pragma_query_value(None, "journal_mode", |r| r.get(0)).unwrap();
    assert_eq!(mode, "wal");
    drop(c);
    open(&p).unwrap(); // a second open applies nothing and fails on nothing
    let c = Connection::open(&p).unwrap();
    c.pragma_update(None, "user_version", SCHEMA_VERSION + 1).unwrap();
    drop(c);
    let e = format!("{:#}", open(&p).unwrap_err());
    assert!(e.contains("newer than this build") && e.contains("i.sqlite"), "{e}");
    assert!(open_reader(&d.join("absent.sqlite")).is_err());
    assert!(!d.join("absent.sqlite").exists(), "reading never creates an index");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_run_is_read_back_with_its_metrics_and_a_deleted_folder_is_flagged() {
    let d = tmp("run");
    let run_dir = d.join("run-1");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(run_dir.join("report.json"), "{}").unwrap();
    let mut c = open(&d.join("i.sqlite")).unwrap();
    let report = serde_json::json!({
        "run_id": "r1", "scenario": "u-shape", "controller": "smc", "outcome": "passed", "exit_code": 0,
        "peak_torque_nm": 4.5,
        "timing": {"mode": "lockstep", "wall_s": 2.0, "loop_latency_us": {"p99": 51.0}}
    });
    record::run(&mut c, &run_dir, &report, &Build { name: "b".into(), dirty: true }).unwrap();
    let f = Filter { limit: 10, ..Default::default() };
    let rows = query::runs(&c, &f).unwrap();
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!((r.run_id.as_str(), r.mode.as_str(), r.outcome.as_str()), ("r1", "lockstep", "passed"));
    assert_eq!((r.build.as_str(), r.dirty), ("b", true));
    assert!((now_unix_s() - 2.0 - r.started_unix_s).abs() < 60.0, "started = now − wall_s");
    assert!(r.folder_exists);
    assert_eq!(r.metrics["peak_torque_nm"], Some(4.5));
    assert_eq!(r.metrics["timing.loop_latency_us.p99"], Some(51.0));
    assert_eq!(r.metrics["settling_time_s_2mm"], None, "absent from the report: absent here");
    std::fs::remove_dir_all(&run_dir).unwrap();
    assert!(!query::runs(&c, &f).unwrap()[0].folder_exists, "a deleted folder is reported, not a crash");
    let none = Filter { outcome: Some("failed_deadline".into()), limit: 10, ..Default::default() };
    assert!(query::runs(&c, &none).unwrap().is_empty());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn writers_at_once_lose_nothing() {
    let d = tmp("writers");
    let p = d.join("i.sqlite");
    // every writer opens its own connection, as two rigs do; the first opens also race the migration
    let writers: Vec<_> = (0..6)
        .map(|w| {
            let (p, d) = (p.clone(), d.clone());
            std::thread::spawn(move || {
                let mut c = open(&p).unwrap();
                for i in 0..20 {
                    let runs = vec![case_run(&format!("c{w}"), vec![judgement("e", i as f64, 100.0)], &d)];
                    record::suite(&mut c, &suite_row(&d, (w * 100 + i) as f64, "b"), &runs).unwrap();
                }
            })
        })
        .collect();
    for w in writers {
        w.join().unwrap();
    }
    let c = open(&p).unwrap();
    let n: i64 = c.query_row("SELECT count(*) FROM criteria", [], |r| r.get(0)).unwrap();
    assert_eq!(n, 6 * 20);
    for w in 0..6 {
        let case = format!("c{w}");
        assert_eq!(query::trend(&c, series(&case, "e", None), 1000, 0.1).unwrap().len(), 20);
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// An independent statement of the rule: for a `max` bound, larger is worse; a point regressed
/// when, against the last earlier passing point of another build, it grew by more than
/// tolerance × that value.
fn expected_flags(points: &[(f64, &str, f64)], max: f64, tol: f64) -> Vec<bool> {
    (0..points.len())
        .map(|i| {
            let (_, build, v) = points[i];
            let prev = points[..i].iter().rev().find(|(_, b, pv)| *b != build && *pv <= max);
            prev.is_some_and(|(_, _, pv)| v - pv > tol * pv.abs().max(1e-12))
        })
        .collect()
}

#[test]
fn a_worse_value_than_the_last_passing_build_is_a_regression_even_when_it_passes() {
    let d = tmp("trend");
    let mut c = open(&d.join("i.sqlite")).unwrap();
    // (time, build, value) of "settling" ≤ 1.0: b2 passes but is 30 % worse than b1; b3 fails;
    // b4 is compared with b2 (the last passing build), not with b3
    let points = [(1.0, "b1", 0.50), (2.0, "b1", 0.52), (3.0, "b2", 0.70), (4.0, "b3", 1.20), (5.0, "b4", 0.74)];
    for (t, b, v) in points {
        let runs = [case_run("settles", vec![judgement("settling", v, 1.0)], &d)];
        record::suite(&mut c, &suite_row(&d, t, b), &runs).unwrap();
    }
    let got = query::trend(&c, series("settles", "settling", Some("sil")), 100, 0.1).unwrap();
    let flags: Vec<bool> = got.iter().map(|p| p.regression.is_some()).collect();
    assert_eq!(flags, expected_flags(&points, 1.0, 0.1));
    assert_eq!(flags, vec![false, false, true, true, false]);
    assert_eq!(got[2].regression, Some(("b1".to_string(), 0.52)));
    // the last N only, oldest first
    let last2 = query::trend(&c, series("settles", "settling", None), 2, 0.1).unwrap();
    assert_eq!(last2.iter().map(|p| p.build.as_str()).collect::<Vec<_>>(), ["b3", "b4"]);
    assert_eq!(query::known(&c, "settles", "nope").unwrap(), (true, false));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn since_takes_dates_and_spans_and_names_what_it_takes() {
    let c = Connection::open_in_memory().unwrap();
    assert_eq!(query::since(&c, "2026-12-18").unwrap(), 1_797_552_000.0);
    assert_eq!(query::since(&c, "2026-12-18T01:00:00").unwrap(), 1_797_555_600.0);
    let day = now_unix_s() - query::since(&c, "1d").unwrap();
    assert!((day - 86_400.0).abs() < 120.0, "{day}");
    let e = query::since(&c, "Tuesday").unwrap_err().to_string();
    assert!(e.contains("Tuesday") && e.contains("2d"), "{e}");
}

/// `never ≤ 1`: a value falling from 3 towards the bound regressed; one rising away improved
/// (the old rule read the forbidden region as the allowed one).
#[test]
fn a_never_criterion_regresses_towards_its_forbidden_region() {
    let d = tmp("never");
    let mut c = open(&d.join("i.sqlite")).unwrap();
    let never = |v: f64| Judgement {
        value: Some(v),
        bound: Some(Bound { min: None, max: Some(1.0) }),
        direction: Some(verdict::Direction::Outside),
        ..Judgement::new("e never ≤ 1", "signal:e:never:whole", if v > 1.0 { Verdict::Pass } else { Verdict::Fail })
    };
    for (t, b, v) in [(1.0, "b1", 3.0), (2.0, "b2", 1.5), (3.0, "b3", 3.5)] {
        record::suite(&mut c, &suite_row(&d, t, b), &[case_run("k", vec![never(v)], &d)]).unwrap();
    }
    // named by its id (the bound is not in it) or by its name
    let got = query::trend(&c, series("k", "signal:e:never:whole", None), 10, 0.1).unwrap();
    let flags: Vec<bool> = got.iter().map(|p| p.regression.is_some()).collect();
    assert_eq!(flags, vec![false, true, false]);
    assert_eq!(query::trend(&c, series("k", "e never ≤ 1", None), 10, 0.1).unwrap().len(), 3);
    std::fs::remove_dir_all(&d).unwrap();
}

/// A folder registered twice is one row; a reader opens read-only, never migrates an older
/// index, and says what to do.
#[test]
fn a_folder_is_registered_once_and_a_reader_never_migrates() {
    let d = tmp("once");
    let p = d.join("i.sqlite");
    let run_dir = d.join("run-1");
    std::fs::create_dir_all(&run_dir).unwrap();
    let report = serde_json::json!({"run_id": "r1", "outcome": "passed", "timing": {"mode": "lockstep"}});
    let mut c = open(&p).unwrap();
    let b = Build { name: "b".into(), dirty: false };
    assert!(record::run(&mut c, &run_dir, &report, &b).unwrap().is_some());
    assert!(record::run(&mut c, &run_dir, &report, &b).unwrap().is_none(), "the second is ignored");
    let n: i64 = c.query_row("SELECT count(*) FROM runs", [], |r| r.get(0)).unwrap();
    assert_eq!(n, 1);
    drop(c);
    open_reader(&p).unwrap();
    // an index of schema 1 (an older build's): refused by the reader and left as it is
    let old = d.join("old.sqlite");
    let c = Connection::open(&old).unwrap();
    c.execute_batch(MIGRATIONS[0]).unwrap();
    c.pragma_update(None, "user_version", 1).unwrap();
    drop(c);
    let e = format!("{:#}", open_reader(&old).unwrap_err());
    assert!(e.contains("older than this build") && e.contains("a reader never writes"), "{e}");
    let c = Connection::open(&old).unwrap();
    let v: i64 = c.pragma_query_value(None, "user_version", |r| r.get(0)).unwrap();
    assert_eq!(v, 1, "not migrated");
    drop(c);
    // a writer brings it up: folders registered twice before the constraint are kept once
    open(&old).unwrap();
    std::fs::remove_dir_all(&d).unwrap();
}
