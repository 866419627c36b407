//! No PASS without its evidence, on real folders: one lockstep run of 3.1 s judged by `check`
//! after its run.mcap was deleted, cut, or rewritten with another schema (Python's `mcap`, an
//! independent writer), against a case asking 14 s (refused, then `--force`d: coverage fails),
//! against another case's controller and pose, in a mode that is not its own, on a timing
//! metric lockstep cannot measure (all skipped: exit 10); a suite with several mistakes refused
//! at once before anything runs; a case that hangs stopped by its timeout.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// The lockstep run every test here judges (made once, copied by each test that changes it).
fn folder() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = temp_dir("vrun").join("run");
        let id = run_id("vr");
        let out = supervisor()
            .args(["run", "--lockstep", "--no-plots", "--duration", "3.1", "--run-id", &id, "--out"])
            .arg(&dir)
            .args(["--scenario", &scenario("u-shape.toml")])
            .output_bounded()
            .unwrap();
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(residue(&id).is_empty());
        dir
    })
}

/// A copy of the run folder to damage.
fn copy(tag: &str) -> PathBuf {
    let to = temp_dir(tag).join("run");
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(folder()).unwrap().flatten() {
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to
}

/// A suite of one case (`case` is its TOML after the name), written beside `dir`.
fn suite(dir: &Path, case: &str) -> PathBuf {
    let p = dir.parent().unwrap().join("suite.toml");
    let text = format!(
        "[suite]\nname = \"v\"\nmodes = [\"lockstep\"]\n[[case]]\nname = \"c\"\nscenario = \"{}\"\n{case}\n",
        scenario("u-shape.toml")
    );
    std::fs::write(&p, text).unwrap();
    p
}

const TRACKS: &str = "duration_s = 3.1\n[[case.expect]]\nsignal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 1.0 }\n\
                      [[case.expect]]\nmetric = \"peak_torque_nm\"\nmax = 100.0\n";

fn check(dir: &Path, suite: &Path, extra: &[&str]) -> Output {
    supervisor()
        .arg("check")
        .arg(dir)
        .arg("--suite")
        .arg(suite)
        .args(["--case", "c"])
        .args(extra)
        .output_bounded()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_run_as_recorded_passes() {
    let dir = copy("vok");
    let o = check(&dir, &suite(&dir, TRACKS), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

#[test]
fn a_deleted_run_mcap_is_an_error_not_a_skip() {
    let dir = copy("vdel");
    std::fs::remove_file(dir.join("run.mcap")).unwrap();
    let o = check(&dir, &suite(&dir, TRACKS), &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("ERROR") && t.contains("run.mcap is missing"), "{t}");
    assert!(t.contains("1 passed, 0 failed, 0 skipped, 1 errors"), "{t}");
}

#[test]
fn a_cut_run_mcap_is_an_error_for_the_window_it_lost() {
    let dir = copy("vcut");
    let mcap = dir.join("run.mcap");
    let len = std::fs::metadata(&mcap).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&mcap).unwrap();
    f.set_len(len * 6 / 10).unwrap();
    let o = check(&dir, &suite(&dir, TRACKS), &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("cut short after t ="), "{t}");
}

/// run.mcap rewritten by Python's `mcap` with /wmr/tracking's schema changed (as another build's).
#[test]
fn a_foreign_schema_is_an_error_that_names_it() {
    let dir = copy("vschema");
    let script = r#"
import sys
from mcap.reader import make_reader
from mcap.writer import Writer, CompressionType
src, dst = sys.argv[1], sys.argv[2]
with open(src, "rb") as f, open(dst, "wb") as g:
    r = make_reader(f)
    w = Writer(g, compression=CompressionType.NONE)
    w.start(profile="", library="foreign")
    schemas, channels = {}, {}
    for schema, channel, m in r.iter_messages():
        if schema is not None and schema.id not in schemas:
            data = schema.data + (b"\x00" if channel.topic == "/wmr/tracking" else b"")
            schemas[schema.id] = w.register_schema(schema.name, schema.encoding, data)
        if channel.id not in channels:
            channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0))
        w.add_message(channels[channel.id], m.log_time, m.data, m.publish_time)
    w.finish()
"#;
    let (src, dst) = (dir.join("run.mcap"), dir.join("run2.mcap"));
    let out = std::process::Command::new("python3").args(["-c", script]).arg(&src).arg(&dst).output_bounded().unwrap();
    assert!(
        out.status.success(),
        "python mcap (scripts/deps.sh installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::rename(&dst, &src).unwrap();
    let o = check(&dir, &suite(&dir, TRACKS), &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("is not this build's"), "{t}");
}

#[test]
fn a_folder_shorter_than_the_case_is_refused_and_forced_it_fails_its_coverage() {
    let dir = copy("vshort");
    // the case asks the scenario's 14 s; the folder ran 3.1 s
    let case =
        "[[case.expect]]\nsignal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 1e-4 }\nwindow_s = [3.0, 14.0]\n";
    let s = suite(&dir, case);
    let o = check(&dir, &s, &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("the folder ran 3.1 s; the case asks 14.0 s"), "{t}");
    let o = check(&dir, &s, &["--force"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("recording covers [3.000, 3.100] of [3.000, 14.000] s"), "{t}");
}

#[test]
fn a_folder_of_another_case_or_mode_is_refused() {
    let dir = copy("vother");
    let s = suite(&dir, &format!("controller = \"smc\"\ninitial = [1.2, 1.0, 0.0]\n{TRACKS}"));
    let o = check(&dir, &s, &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("the folder ran fpp-nftsmc from (") && t.contains("the case asks smc from (1.2, 1, 0)"), "{t}");
    let o = check(&dir, &suite(&dir, TRACKS), &["--mode", "rt"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(t.contains("--mode rt but the folder is a lockstep run"), "{t}");
}

#[test]
fn a_timing_metric_in_lockstep_is_skipped_and_a_suite_that_checked_nothing_exits_10() {
    let dir = copy("vtiming");
    let s = suite(&dir, "duration_s = 3.1\n[[case.expect]]\nmetric = \"timing.wake_lateness_us.p99\"\nmax = 100.0\n");
    let o = check(&dir, &s, &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(10), "{t}");
    assert!(t.contains("skipped (lockstep has no clock"), "{t}");
    assert!(t.contains("suite v: 0 passed, 0 failed, 1 skipped, 0 errors"), "{t}");
    let o = check(&dir, &s, &["--allow-all-skipped"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

#[test]
fn every_mistake_of_a_suite_is_refused_at_once_before_anything_runs() {
    let dir = temp_dir("vbad");
    let p = dir.join("bad.toml");
    let text_ = format!(
        "[suite]\nname = \"b\"\nmodes = [\"lockstep\"]\n\
         [[case]]\nname = \"one\"\nscenario = \"{}\"\ninject = [\"at=1s kind=stal\"]\n\
         [[case.expect]]\nsignal = \"/wmr/trackng.e_norm_m\"\nalways = {{ max = 1 }}\n\
         [[case.expect]]\nevent = \"safe_stop_snt\"\nafter = \"t=1\"\nwithin_ms = 10\nmax = 3\n\
         [[case]]\nname = \"two\"\nscenario = \"no-such-scenario.toml\"\n[[case.expect]]\noutcome = \"passed\"\n",
        scenario("u-shape.toml")
    );
    std::fs::write(&p, text_).unwrap();
    let o = supervisor().arg("test").arg(&p).arg("--out").arg(dir.join("suite")).output_bounded().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for key in ["case[0].inject[0]", "case[0].expect[0].signal", "case[0].expect[1].max", "case[1].scenario"] {
        assert_eq!(err.matches(&format!("`{key}`")).count(), 1, "{key} once: {err}");
    }
    assert!(!dir.join("suite").exists(), "nothing ran");
    // a --junit into a folder that does not exist: refused before the first case
    let s = dir.join("ok.toml");
    let case = format!(
        "[suite]\nname = \"o\"\n[[case]]\nname = \"c\"\nscenario = \"{}\"\n[[case.expect]]\noutcome = \"passed\"\n",
        scenario("u-shape.toml")
    );
    std::fs::write(&s, case).unwrap();
    let o = supervisor()
        .arg("test")
        .arg(&s)
        .arg("--out")
        .arg(dir.join("s2"))
        .arg("--junit")
        .arg(dir.join("no/j.xml"))
        .output_bounded()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dir.join("s2").exists(), "nothing ran");
    let _ = std::fs::remove_dir_all(dir);
}

/// A bench case with no plant waits for one for ever (the connect timeout set to 10 min): its
/// `timeout_s` stops it (SIGTERM first), the case is an ERROR, and nothing of it is left.
#[test]
fn a_hung_case_is_stopped_by_its_timeout() {
    let dir = temp_dir("vhung");
    let p = dir.join("hung.toml");
    let case = format!(
        "[suite]\nname = \"h\"\nmodes = [\"bench\"]\n[[case]]\nname = \"waits\"\nscenario = \"{}\"\ntimeout_s = 3\n\
         set = {{ \"rig.connect_timeout_ms\" = 600000 }}\n[[case.expect]]\noutcome = \"passed\"\n",
        scenario("u-shape.toml")
    );
    std::fs::write(&p, case).unwrap();
    let prefix = run_id("vh");
    let o = supervisor()
        .arg("test")
        .arg(&p)
        .arg("--out")
        .arg(dir.join("suite"))
        .args(["--run-id-prefix", &prefix])
        .output_bounded()
        .unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(9), "{t}");
    assert!(t.contains("timed out after 3 s"), "{t}");
    assert!(residue(&format!("{prefix}-1")).is_empty(), "the stopped run left files behind");
    let _ = std::fs::remove_dir_all(dir);
}

/// A folder handed over with markup in its report.json: `supervisor report` writes a page that
/// Chromium shows with that markup as text — no injected script runs, the page's own (allowed
/// by its hash in the CSP) does.
#[test]
fn a_crafted_report_json_value_runs_no_script_in_report_html() {
    let dir = copy("vcraft");
    let p = dir.join("report.json");
    let mut r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let bad = "<img src=x onerror=\"document.body.setAttribute('data-pwned','1')\"><script>document.body.setAttribute('data-pwned','2')</script>";
    for k in ["run_id", "scenario", "controller"] {
        r[k] = bad.into();
    }
    for k in ["cycles", "step_us", "deadline_us"] {
        r["timing"][k] = bad.into();
    }
    r["timing"]["deadline_misses"]["total"] = bad.into();
    std::fs::write(&p, serde_json::to_string(&r).unwrap()).unwrap();
    let o = supervisor().arg("report").arg(&dir).output_bounded().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let rendered = browser::render(&dir.join("report.html"));
    assert!(!rendered.dom.contains("data-pwned=\""), "an injected script ran");
    assert!(rendered.dom.contains("&lt;script&gt;document.body.setAttribute"), "the value is shown as text");
    assert!(rendered.dom.contains(">1×</button>"), "the page's own script (allowed by its hash) ran");
}

/// Every number of a report the rig writes — SIL's result and a lockstep run's report.json — is
/// a path of the metric catalogue (`verdict::metrics`): a new report key is named there too.
#[test]
fn every_number_of_a_real_report_is_in_the_metric_catalogue() {
    fn leaves(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => m
                .iter()
                .for_each(|(k, x)| leaves(x, &if path.is_empty() { k.clone() } else { format!("{path}.{k}") }, out)),
            serde_json::Value::Array(a) => {
                a.iter().enumerate().for_each(|(i, x)| leaves(x, &format!("{path}.{i}"), out))
            }
            serde_json::Value::Number(_) | serde_json::Value::Bool(_) => out.push(path.to_string()),
            _ => {}
        }
    }
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(folder().join("report.json")).unwrap()).unwrap();
    let sil = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &["--duration", "1"]);
    for (what, r) in [("lockstep", &rig), ("sil", &sil)] {
        let mut paths = Vec::new();
        leaves(r, "", &mut paths);
        assert!(paths.len() > 10, "{what}: {paths:?}");
        let unknown: Vec<&String> = paths.iter().filter(|p| verdict::metrics::has(p).is_none()).collect();
        assert!(unknown.is_empty(), "{what}'s report has numbers the catalogue does not know: {unknown:?}");
    }
    // the drive samples' period is the bridge's
    assert_eq!(u64::from(verdict::catalogue::DRIVE_PERIOD_TICKS), drive_bridge::drive::TELEMETRY_EVERY);
}
