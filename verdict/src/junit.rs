//! The suite's verdict as JUnit XML, written with `quick-junit` the way pytest writes it, so
//! that GitLab, Jenkins and GitHub show every case of every mode: one `testsuite` per suite and
//! mode, one `testcase` per case × criterion with `classname` = `suite.mode` (dots taken out of
//! the suite's name: Jenkins splits a classname at its last dot into package and class) and
//! `name` = `case :: criterion` (unique across modes: GitLab keys on the pair and keeps the
//! first of two); `failure`, `error` and `skipped` each with "measured …, limit … (why)" as its
//! `message` *and* its body (GitLab shows only the body); the run folder, its plots and pages
//! as `[[ATTACHMENT|path]]` lines in `system-out`.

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
            let classname = classname(suite, mode);
            let name = |criterion: &str| format!("{} :: {criterion}", r.case);
            if let Some(err) = &r.error {
                for c in &r.criteria {
                    let mut st = TestCaseStatus::non_success(NonSuccessKind::Error);
                    let text = format!("the case did not run: {err}");
                    st.set_message(text.clone()).set_description(text).set_type("not_run");
                    ts.add_test_case(case(&name(c), &classname, st, each, &out));
                }
                continue;
            }
            for j in &r.judgements {
                let st = match j.verdict {
                    Verdict::Pass => TestCaseStatus::success(),
                    Verdict::Skipped => {
                        let mut st = TestCaseStatus::skipped();
                        st.set_message(j.why.clone()).set_description(j.why.clone());
                        st
                    }
                    Verdict::Fail | Verdict::Error => {
                        let kind =
                            if j.verdict == Verdict::Fail { NonSuccessKind::Failure } else { NonSuccessKind::Error };
                        let mut st = TestCaseStatus::non_success(kind);
                        let text = message(j);
                        st.set_message(text.clone()).set_description(text);
                        st
                    }
                };
                ts.add_test_case(case(&name(&j.name), &classname, st, each, &out));
            }
        }
        rep.add_test_suite(ts);
    }
    rep.to_string().unwrap_or_else(|e| format!("<!-- JUnit serialisation failed: {e} -->"))
}

/// `suite.mode`, with the dots of the suite's name taken out (Jenkins reads the last dot as
/// the package/class split).
pub fn classname(suite: &str, mode: Mode) -> String {
    format!("{}.{}", suite.replace('.', "_"), mode.name())
}

/// "measured …, limit … (why)": the text of a failure or error.
pub fn message(j: &Judgement) -> String {
    let why = if j.why.is_empty() { String::new() } else { format!(" ({})", j.why) };
    format!("measured {}, limit {}{why}", dash(&j.measured), j.limit)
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
