//! The pages and the run index on real runs, opened by a real browser (tests/src/browser.rs):
//! a SIL suite run by two builds whose gains differ — its page shows the failed signal with its
//! limit and the regression, `runs trend` names it, `runs` lists every case run and a deleted
//! folder as such; the run pages of a passing lockstep run, a stalled real-time run that failed
//! and a folder whose supervisor was killed (rebuilt by `report`), each registered in the index.

use std::path::Path;
use std::process::Output;
use wmr_hil_tests::browser::assert_renders;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

const SUITE: &str = r#"
[suite]
name = "gains"
modes = ["sil"]

[[case]]
name = "smc settles"
scenario = "SCENARIO"
controller = "smc"
duration_s = 6.0
set = { "controller.smc.c" = GAIN }
[[case.expect]]
name = "settling"
metric = "settling_time_s_2mm"
max = 5.0
unit = "s"
[[case.expect]]
name = "small error from 2 s"
signal = "/wmr/tracking.e_norm_m"
always = { max = 0.001 }
window_s = [2.0, 3.0]
"#;

fn suite_run(dir: &Path, index: &Path, build: &str, gain: f64, out: &str) -> Output {
    let file = dir.join(format!("gains-{build}.toml"));
    let text = SUITE.replace("SCENARIO", &scenario("u-shape.toml")).replace("GAIN", &format!("{gain:?}"));
    std::fs::write(&file, text).unwrap();
    supervisor()
        .env("WMR_RUN_INDEX", index)
        .env("WMR_BUILD", build)
        .arg("test")
        .arg(&file)
        .arg("--out")
        .arg(dir.join(out))
        .output_bounded()
        .unwrap()
}

fn runs_cmd(index: &Path, args: &[&str]) -> Output {
    supervisor().arg("runs").args(args).arg("--index").arg(index).output_bounded().unwrap()
}

/// The smc's gain c lowered from 1.5 to 1.0: settling goes from 2.75 s to 4.09 s (simulate),
/// still under the 5 s limit — a pass, and a regression of more than 10 %.
#[test]
fn a_change_of_gains_is_a_regression_on_the_suite_page_and_in_runs_trend() {
    let dir = temp_dir("pages-suite");
    let index = dir.join("index.sqlite");
    let first = suite_run(&dir, &index, "b1", 1.5, "first");
    assert_eq!(first.status.code(), Some(1), "one criterion fails: {first:?}");
    let second = suite_run(&dir, &index, "b2", 1.0, "second");
    assert_eq!(second.status.code(), Some(1), "{second:?}");

    let trend = runs_cmd(&index, &["trend", "smc settles", "settling"]);
    let text = String::from_utf8_lossy(&trend.stdout);
    assert!(trend.status.success(), "{trend:?}");
    let lines: Vec<&str> = text.lines().filter(|l| l.contains(" b1 ") || l.contains(" b2 ")).collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(!lines[0].contains("REGRESSION") && lines[0].contains("pass"), "{text}");
    assert!(lines[1].contains("pass") && lines[1].contains("REGRESSION: worse than b1"), "{text}");
    let json = runs_cmd(&index, &["trend", "smc settles", "settling", "--json"]);
    let pts: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let (v1, v2) = (pts[0]["value"].as_f64().unwrap(), pts[1]["value"].as_f64().unwrap());
    assert!(v2 > v1 * 1.1, "the lower gain settles later: {v1} → {v2}");
    // a name the index does not know is refused by name, never an empty series
    let bad = runs_cmd(&index, &["trend", "smc settles", "setling"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no criterion \"setling\""), "{bad:?}");

    // the suite page: the failed criterion first, its signal over its window with the limit, the
    // regression beside the passing one, a link to the case's run page (which renders too)
    let page = dir.join("second/suite.html");
    let dom = assert_renders(
        &page,
        &["id=\"overall\">fail<", "/wmr/tracking.e_norm_m over the window", "max 0.001", "REGRESSION: worse than b1"],
    );
    assert!(dom.find("small error from 2 s").unwrap() < dom.find(">settling<").unwrap(), "failed first");
    assert!(dom.contains("href=\"smc-settles-sil/report.html\""), "the run page is linked");
    assert_renders(&dir.join("second/smc-settles-sil/report.html"), &["path of T against the reference"]);

    // every case run is in the index; a folder deleted since is said to be
    std::fs::remove_dir_all(dir.join("first")).unwrap();
    let listed = runs_cmd(&index, &["--case", "smc*"]);
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(text.contains("2 case runs"), "{text}");
    assert_eq!(text.matches("(folder moved or deleted)").count(), 1, "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn rig_run(dir: &Path, index: &Path, id: &str, args: &[&str]) -> Output {
    supervisor()
        .env("WMR_RUN_INDEX", index)
        .args(["run", "--run-id", id, "--json", "--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(dir.join(id))
        .args(args)
        .output_bounded()
        .unwrap()
}

#[test]
fn the_run_pages_of_a_passing_a_failed_and_a_recovered_run_render_and_are_indexed() {
    let dir = temp_dir("pages-runs");
    let index = dir.join("index.sqlite");
    let ok = run_id("pg-ok");
    let out = rig_run(&dir, &index, &ok, &["--lockstep", "--duration", "2"]);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    assert_renders(&dir.join(&ok).join("report.html"), &["id=\"outcome\">passed<", "tracking error inside the funnel"]);

    // a stall the escalation does not ride out: failed_deadline, its misses drawn per second
    let stalled = run_id("pg-stall");
    let out = rig_run(&dir, &index, &stalled, &["--rt", "--duration", "2", "--inject", "at=1s kind=stall for=300ms"]);
    let rep = json_of(&out);
    assert_eq!(rep["outcome"], "failed_deadline", "{}", String::from_utf8_lossy(&out.stderr));
    let misses = rep["timing"]["deadline_misses"]["total"].to_string();
    assert_renders(
        &dir.join(&stalled).join("report.html"),
        &["id=\"outcome\">failed_deadline<", "deadline misses per second", &format!("<b>{misses} misses</b>")],
    );

    // the supervisor killed mid-run: `report` rebuilds the folder, writes its page, registers it
    let killed = run_id("pg-kill");
    let mut child = spawn_run(&killed, &dir.join(&killed), &["--duration", "20"]);
    let mut err = stderr_of(&mut child);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait_bounded().unwrap();
    let out = supervisor().env("WMR_RUN_INDEX", &index).arg("report").arg(dir.join(&killed)).output_bounded().unwrap();
    assert!(out.status.success(), "{out:?}");
    assert_renders(&dir.join(&killed).join("report.html"), &["id=\"outcome\">supervisor_lost<", "recovered"]);
    // the next run on the killed run's id sweeps what its supervisor left in shared memory
    let again = supervisor()
        .args(["run", "--run-id", &killed, "--json", "--no-plots", "--lockstep", "--duration", "0.1"])
        .args(["--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(dir.join("again"))
        .output_bounded()
        .unwrap();
    assert_clean(&killed, &json_of(&again));

    let listed = runs_cmd(&index, &["--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&listed.stdout).unwrap();
    let ids: Vec<&str> = rows.as_array().unwrap().iter().filter_map(|r| r["run_id"].as_str()).collect();
    for id in [&ok, &stalled] {
        assert!(ids.contains(&id.as_str()), "{id} not in the index: {ids:?}");
    }
    assert_eq!(rows.as_array().unwrap().len(), 3, "the recovered folder joined once: {rows:#}");
    // the key metrics are the report's (a misspelt path would be null for every run)
    let row = rows.as_array().unwrap().iter().find(|r| r["run_id"] == ok.as_str()).unwrap();
    for m in [
        "rms_error_m_after_1s",
        "peak_torque_nm",
        "timing.loop_latency_us.p99",
        "timing.cycles",
        "timing.deadline_misses.total",
    ] {
        assert!(row["metrics"][m].is_number(), "{m}: {:#}", row["metrics"]);
    }
    let failed = runs_cmd(&index, &["--outcome", "failed_deadline"]);
    assert!(String::from_utf8_lossy(&failed.stdout).contains("1 runs"), "{failed:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two rigs writing to one index at once: four suites started together (each its own process,
/// its own connection), every one of their case runs and criteria in the index afterwards.
#[test]
fn suites_written_at_once_into_one_index_lose_nothing() {
    let dir = temp_dir("pages-many");
    let index = dir.join("index.sqlite");
    let file = dir.join("gains.toml");
    let text = SUITE.replace("SCENARIO", &scenario("u-shape.toml")).replace("GAIN", "1.5");
    std::fs::write(&file, text.replace("duration_s = 6.0", "duration_s = 1.0")).unwrap();
    let children: Vec<_> = (0..4)
        .map(|k| {
            supervisor()
                .env("WMR_RUN_INDEX", &index)
                .env("WMR_BUILD", format!("w{k}"))
                .arg("test")
                .arg(&file)
                .arg("--out")
                .arg(dir.join(format!("s{k}")))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let out = c.wait_with_output_bounded().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("not in the index"), "{err}");
    }
    let out = runs_cmd(&index, &["trend", "smc settles", "settling", "--json"]);
    let pts: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut builds: Vec<&str> = pts.as_array().unwrap().iter().filter_map(|p| p["build"].as_str()).collect();
    builds.sort_unstable();
    assert_eq!(builds, ["w0", "w1", "w2", "w3"]);
    let listed = runs_cmd(&index, &["--case", "smc settles"]);
    assert!(String::from_utf8_lossy(&listed.stdout).contains("4 case runs"), "{listed:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The plots `simulate --out` writes (drawn into a buffer by plotters and encoded by the `png`
/// crate, supervisor/src/output/plots.rs) decode in a browser, whose PNG decoder is not ours: each
/// at its 1000×600, none broken, no console message.
#[test]
fn the_plots_are_pngs_a_browser_decodes_at_their_size() {
    let dir = simulate_smc_out("plots");
    let names = ["trajectory-smc.png", "errors-smc.png", "torques-smc.png", "sigma-smc.png"];
    let imgs: String = names
        .iter()
        .map(|n| {
            format!(
                r#"<img src="{n}" onload="document.getElementById('sizes').textContent += '{n}=' + this.naturalWidth + 'x' + this.naturalHeight + ' '" onerror="document.getElementById('sizes').textContent += '{n}=broken '">"#
            )
        })
        .collect();
    let page = dir.join("plots.html");
    std::fs::write(&page, format!("<!doctype html><html><body><p id=\"sizes\"></p>{imgs}</body></html>")).unwrap();
    let r = wmr_hil_tests::browser::render(&page);
    for n in names {
        assert!(r.dom.contains(&format!("{n}=1000x600")), "{n} not decoded at 1000x600: {}", r.dom);
    }
    assert!(r.console.is_empty(), "{:?}", r.console);
    let _ = std::fs::remove_dir_all(dir);
}
