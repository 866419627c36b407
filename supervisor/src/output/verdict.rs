//! A suite's verdict as people and tools read it: the terminal table (case, mode, criterion,
//! measured, limit, verdict), each case folder's `verdict.json` (what `check` compares), and
//! the JUnit file (`verdict::junit`).

use verdict::junit::CaseRun;
use verdict::Verdict;

/// The table of every criterion of every case run.
pub fn table(runs: &[CaseRun]) -> String {
    let mut rows = vec![[
        "case".to_string(),
        "mode".into(),
        "criterion".into(),
        "measured".into(),
        "limit".into(),
        "verdict".into(),
    ]];
    for r in runs {
        if let Some(e) = &r.error {
            for c in &r.criteria {
                rows.push([
                    r.case.clone(),
                    r.mode.name().into(),
                    c.clone(),
                    "–".into(),
                    "–".into(),
                    format!("ERROR: {e}"),
                ]);
            }
            continue;
        }
        for j in &r.judgements {
            let measured = if j.measured.is_empty() { "–".to_string() } else { j.measured.clone() };
            let word = match j.verdict {
                Verdict::Pass => "pass".to_string(),
                v if j.why.is_empty() => v.name().to_string(),
                v => format!("{} ({})", v.name(), j.why),
            };
            rows.push([r.case.clone(), r.mode.name().into(), j.name.clone(), measured, j.limit.clone(), word]);
        }
    }
    let widths: Vec<usize> =
        (0..5).map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0).min(48)).collect();
    let mut s = String::new();
    for r in &rows {
        for (i, w) in widths.iter().enumerate() {
            let cell: String = r[i].chars().take(*w).collect();
            s += &format!("{cell:<w$}  ");
        }
        s += &r[5];
        s += "\n";
    }
    s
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

/// `verdict.json` of one case run: suite, case, mode and every judgement.
pub fn json(suite: &str, r: &CaseRun) -> serde_json::Value {
    serde_json::json!({
        "suite": suite,
        "case": r.case,
        "mode": r.mode.name(),
        "error": r.error,
        "judgements": r.judgements,
        "time_s": r.time_s,
    })
}
