//! `supervisor test` and `supervisor check` on real runs: the paper suite in SIL with its JUnit
//! read back by an independent reader (Python's junitparser), one case judged in sil, lockstep
//! and rt with the same criteria, a criterion that holds in sil and fails in rt under a stall
//! (modes judged apart), `check` on a folder giving the verdict `test` gave, and a bad suite.

use std::path::Path;
use std::process::Output;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// (testsuites, tests, failures, errors, skipped, every "classname/name: kind") of a JUnit file,
/// as junitparser reads it.
fn junit_read_back(path: &Path) -> serde_json::Value {
    let script = r#"
import json, sys
from junitparser import JUnitXml, Failure, Error, Skipped
xml = JUnitXml.fromfile(sys.argv[1])
out = {"suites": 0, "tests": 0, "failures": 0, "errors": 0, "skipped": 0, "cases": []}
for s in xml:
    out["suites"] += 1
    for c in s:
        out["tests"] += 1
        kinds = [type(r).__name__ for r in c.result]
        for k, key in (("Failure", "failures"), ("Error", "errors"), ("Skipped", "skipped")):
            if k in kinds:
                out[key] += 1
        out["cases"].append(f"{c.classname}/{c.name}: {','.join(kinds) or 'pass'}")
print(json.dumps(out))
"#;
    let out = std::process::Command::new("python3").args(["-c", script]).arg(path).output_bounded().expect("python3");
    assert!(
        out.status.success(),
        "junitparser (scripts/deps.sh installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn test_cmd(suite: &Path, dir: &Path, extra: &[&str]) -> Output {
    supervisor()
        .arg("test")
        .arg(suite)
        .arg("--out")
        .arg(dir.join("suite"))
        .arg("--junit")
        .arg(dir.join("junit.xml"))
        .args(["--run-id-prefix", &run_id("st")])
        .args(extra)
        .output_bounded()
        .unwrap()
}

/// The rows of the terminal table: (case, mode, criterion verdict word) per line that has one.
fn verdict_words(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .filter(|l| l.ends_with("pass") || l.contains("  FAIL") || l.contains("  ERROR") || l.contains("  skipped"))
        .map(|l| l.split("  ").filter(|w| !w.trim().is_empty()).map(str::trim).collect::<Vec<_>>().join(" | "))
        .collect()
}

#[test]
fn the_paper_suite_passes_in_sil_and_its_junit_reads_back_with_the_same_counts() {
    let dir = temp_dir("stp");
    let out = test_cmd(&repo().join("suites/paper.toml"), &dir, &["--mode", "sil"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let rows = verdict_words(&stdout);
    let j = junit_read_back(&dir.join("junit.xml"));
    assert_eq!(j["suites"], 1, "{j}");
    assert_eq!(j["tests"].as_u64().unwrap() as usize, rows.len(), "{j}\n{stdout}");
    assert_eq!((j["failures"].as_u64(), j["errors"].as_u64()), (Some(0), Some(0)), "{j}");
    let cases = j["cases"].as_array().unwrap();
    assert!(cases.iter().all(|c| c.as_str().unwrap().starts_with("paper.sil/")), "{j}");
    assert!(
        cases.iter().any(|c| c == "paper.sil/fpp-nftsmc settles from (1.4, 1.4) :: inside the funnel: pass"),
        "{j}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

const SUITE: &str = r#"
[suite]
name = "modes"

[[case]]
name = "tracks after 1.5 s"
scenario = "SCENARIO"
duration_s = 3.0
modes = ["sil", "lockstep", "rt"]
args = ["--escalate-after", "1000000", "--plant-watchdog-ticks", "1000000"]
[[case.expect]]
signal = "/wmr/tracking.e_norm_m"
always = { max = 0.002 }
window_s = [1.5, 3.0]
[[case.expect]]
name = "the funnel"
metric = "max_error_to_bound_ratio"
max = 1.0
[[case.expect]]
name = "loop latency has samples"
signal = "/wmr/timing.loop_latency_us"
always = { min = 0.0 }

[[case]]
name = "tracks through a stall"
scenario = "SCENARIO"
duration_s = 3.0
modes = ["sil", "rt"]
inject = ["at=1s kind=stall for=400ms"]
args = ["--escalate-after", "1000000"]
[[case.expect]]
name = "tracking holds"
signal = "/wmr/tracking.e_norm_m"
always = { max = 0.002 }
window_s = [1.5, 3.0]
"#;

/// One case passing in sil, lockstep and rt with the same criteria (a timing signal skipped in
/// the modes without a clock, never passed); a criterion that holds in sil and fails in rt
/// under a stall (exit 1, the JUnit file names it); `check` on the failed folder gives the
/// verdict `test` gave.
#[test]
fn one_case_in_every_mode_and_a_stall_that_fails_only_in_rt() {
    let dir = temp_dir("stm");
    let suite = dir.join("modes.toml");
    std::fs::write(&suite, SUITE.replace("SCENARIO", &scenario("u-shape.toml"))).unwrap();
    let out = test_cmd(&suite, &dir, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "one criterion fails: {stdout}{stderr}");
    let rows = verdict_words(&stdout);
    let row = |case: &str, mode: &str, crit: &str| {
        rows.iter()
            .find(|r| r.starts_with(&format!("{case} | {mode} | {crit}")))
            .cloned()
            .unwrap_or_else(|| panic!("no row {case}/{mode}/{crit}: {rows:#?}"))
    };
    for mode in ["sil", "lockstep", "rt"] {
        assert!(row("tracks after 1.5 s", mode, "/wmr/tracking.e_norm_m").ends_with("pass"), "{mode}: {rows:#?}");
        assert!(row("tracks after 1.5 s", mode, "the funnel").ends_with("pass"), "{mode}: {rows:#?}");
    }
    assert!(
        row("tracks after 1.5 s", "sil", "loop latency").contains("skipped (sil does not record /wmr/timing)"),
        "{rows:#?}"
    );
    assert!(row("tracks after 1.5 s", "rt", "loop latency").ends_with("pass"), "{rows:#?}");
    // SIL cannot stall a process: the case's criteria are skipped there, never judged on a run
    // that did not get its stimulus
    assert!(
        row("tracks through a stall", "sil", "tracking holds").contains("skipped (stimulus not applied in sil"),
        "{rows:#?}"
    );
    assert!(row("tracks through a stall", "rt", "tracking holds").contains("FAIL"), "{rows:#?}");
    let j = junit_read_back(&dir.join("junit.xml"));
    assert_eq!(j["suites"], 3, "sil, lockstep, rt: {j}");
    assert_eq!(j["tests"].as_u64().unwrap() as usize, rows.len(), "{j}");
    assert_eq!(j["failures"], 1, "{j}");
    assert!(
        j["cases"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "modes.rt/tracks through a stall :: tracking holds: Failure"),
        "{j}"
    );
    // the folder judged again, by `check`: the same verdict, row for row
    let folder = dir.join("suite/tracks-through-a-stall-rt");
    let chk = supervisor()
        .args(["check"])
        .arg(&folder)
        .arg("--suite")
        .arg(&suite)
        .args(["--case", "tracks through a stall"])
        .output_bounded()
        .unwrap();
    assert_eq!(chk.status.code(), Some(1), "{}", String::from_utf8_lossy(&chk.stderr));
    let again = verdict_words(&String::from_utf8_lossy(&chk.stdout));
    let before: Vec<&String> = rows.iter().filter(|r| r.starts_with("tracks through a stall | rt")).collect();
    assert_eq!(again.iter().collect::<Vec<_>>(), before, "check and test disagree");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_bad_suite_names_the_file_the_key_and_the_range() {
    let dir = temp_dir("stb");
    let suite = dir.join("bad.toml");
    let text = SUITE.replace("SCENARIO", &scenario("u-shape.toml")).replace("max = 1.0", "max = 1.0\nmin = 2.0");
    std::fs::write(&suite, text).unwrap();
    let out = test_cmd(&suite, &dir, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("case[0].expect[1].min/max") && err.contains("min ≤ max"),
        "{err}"
    );
    assert_eq!(err.matches("min ≤ max").count(), 1, "said once: {err}");
    assert!(!dir.join("suite").exists(), "nothing ran");
    let _ = std::fs::remove_dir_all(dir);
}

/// The paper's case in its two modes: every (classname, name) pair distinct when junitparser
/// reads the file back (GitLab keys on the pair, Jenkins splits the classname at its last dot:
/// `paper.sil` / `paper.lockstep`, and the case's "(1.1, 1.1)" stays in the name).
#[test]
fn the_junit_of_paper_in_sil_and_lockstep_keeps_the_modes_apart() {
    let dir = temp_dir("stj");
    let out = test_cmd(&repo().join("suites/paper.toml"), &dir, &["--case", "fpp-nftsmc settles from (1.1, 1.1)"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let j = junit_read_back(&dir.join("junit.xml"));
    let cases: Vec<&str> = j["cases"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    let pairs: Vec<&str> = cases.iter().map(|c| c.rsplit_once(": ").unwrap().0).collect();
    let unique: std::collections::BTreeSet<&&str> = pairs.iter().collect();
    assert_eq!(unique.len(), pairs.len(), "{pairs:#?}");
    for mode in ["sil", "lockstep"] {
        let mine: Vec<&&str> = pairs.iter().filter(|p| p.starts_with(&format!("paper.{mode}/"))).collect();
        assert_eq!(mine.len(), pairs.len() / 2, "{mode}: {pairs:#?}");
        assert!(mine.iter().all(|p| p.contains("/fpp-nftsmc settles from (1.1, 1.1) :: ")), "{mine:#?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
