//! The suite's verdict as JUnit XML, written with `quick-junit`: one `testsuite` per suite and
//! mode, one `testcase` per case × criterion (`classname` = suite.case), `failure` with the
//! measured value and the limit, `error` for a case that did not run, `skipped` with the reason,
//! and the run folder and its plots as `[[ATTACHMENT|path]]` lines in `system-out`.

use crate::eval::{Judgement, Verdict};
use crate::suite::Mode;
use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
use std::path::PathBuf;
use std::time::Duration;

/// One case run in one mode, judged.
#[derive(Debug, Clone)]
pub struct CaseRun {
    pub case: String,
    pub mode: Mode,
    /// Every criterion, or none when the case could not run.
    pub judgements: Vec<Judgement>,
    /// Why the case could not run (every criterion is then an error).
    pub error: Option<String>,
    /// The criterion names, for a case that could not run.
    pub criteria: Vec<String>,
    pub time_s: f64,
    pub folder: PathBuf,
    /// Files worth opening beside the folder (plots, report.json).
    pub attachments: Vec<PathBuf>,
}

/// Counts of (pass, fail, skipped, error) over every criterion; a case that did not run counts
/// each of its criteria as an error.
pub fn counts(runs: &[CaseRun]) -> [usize; 4] {
    let mut c = [0; 4];
    for r in runs {
        if r.error.is_some() {
            c[3] += r.criteria.len();
            continue;
        }
        for j in &r.judgements {
            c[match j.verdict {
                Verdict::Pass => 0,
                Verdict::Fail => 1,
                Verdict::Skipped => 2,
                Verdict::Error => 3,
            }] += 1;
        }
    }
    c
}

/// The JUnit document of `runs` of suite `suite`.
pub fn report(suite: &str, runs: &[CaseRun]) -> String {
    let mut rep = Report::new(suite);
    for mode in Mode::ALL {
        let mine: Vec<&CaseRun> = runs.iter().filter(|r| r.mode == mode).collect();
        if mine.is_empty() {
            continue;
        }
        let mut ts = TestSuite::new(format!("{suite} [{}]", mode.name()));
        for r in mine {
            let out = attachments(r);
            let each = r.time_s / r.judgements.len().max(r.criteria.len()).max(1) as f64;
            let classname = format!("{suite}.{}", r.case);
            if let Some(err) = &r.error {
                for name in &r.criteria {
                    let mut st = TestCaseStatus::non_success(NonSuccessKind::Error);
                    st.set_message(format!("the case did not run: {err}"));
                    st.set_type("not_run");
                    ts.add_test_case(case(name, &classname, st, each, &out));
                }
                continue;
            }
            for j in &r.judgements {
                let st = match j.verdict {
                    Verdict::Pass => TestCaseStatus::success(),
                    Verdict::Skipped => {
                        let mut st = TestCaseStatus::skipped();
                        st.set_message(j.why.clone());
                        st
                    }
                    Verdict::Fail | Verdict::Error => {
                        let kind =
                            if j.verdict == Verdict::Fail { NonSuccessKind::Failure } else { NonSuccessKind::Error };
                        let mut st = TestCaseStatus::non_success(kind);
                        let why = if j.why.is_empty() { String::new() } else { format!(" ({})", j.why) };
                        st.set_message(format!("measured {}, limit {}{why}", dash(&j.measured), j.limit));
                        st
                    }
                };
                ts.add_test_case(case(&j.name, &classname, st, each, &out));
            }
        }
        rep.add_test_suite(ts);
    }
    rep.to_string().unwrap_or_else(|e| format!("<!-- JUnit serialisation failed: {e} -->"))
}

fn dash(s: &str) -> &str {
    if s.is_empty() {
        "–"
    } else {
        s
    }
}

fn attachments(r: &CaseRun) -> String {
    let mut s = format!("[[ATTACHMENT|{}]]\n", r.folder.display());
    for a in &r.attachments {
        s += &format!("[[ATTACHMENT|{}]]\n", a.display());
    }
    s
}

fn case(name: &str, classname: &str, st: TestCaseStatus, time_s: f64, out: &str) -> TestCase {
    let mut c = TestCase::new(name.to_string(), st);
    c.set_classname(classname.to_string());
    c.set_time(Duration::from_secs_f64(time_s.max(0.0)));
    c.set_system_out(out.to_string());
    c
}
