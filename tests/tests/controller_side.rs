//! Bring your own controller: `supervisor conform --role controller` against controller-proc
//! and the Python example controller (examples/python/controller.py, iceoryx2's official Python
//! binding), controllers broken on purpose failing exactly the rules they break, and rig runs
//! with `--attach-controller`. Needs `python3` with `iceoryx2==0.10.0` (scripts/deps.sh
//! installs it); without it the Python tests fail and say so.

use std::collections::BTreeSet;
use std::process::{Child, Command, Stdio};
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

fn python(example: &str, id: &str, scn: &str, extra: &[&str]) -> Child {
    let ok = Command::new("python3").args(["-c", "import iceoryx2"]).status().is_ok_and(|s| s.success());
    assert!(ok, "python3 with the iceoryx2 binding is needed: pip install iceoryx2==0.10.0 (scripts/deps.sh does it)");
    Command::new("python3")
        .arg(repo().join("examples/python").join(example))
        .args(["--run-id", id, "--scenario", scn])
        .args(extra)
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn python3")
}

fn controller_proc(id: &str, scn: &str) -> Child {
    Command::new(bin_dir().join("controller-proc"))
        .args(["--run-id", id, "--scenario", scn])
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn controller-proc")
}

/// The rules (timing rules left out) a controller fails over both phases.
fn failed(v: &serde_json::Value) -> BTreeSet<String> {
    conform_failures(v).into_iter().collect()
}

fn rule_names(v: &serde_json::Value) -> BTreeSet<String> {
    v["rules"].as_array().unwrap().iter().map(|r| r["rule"].as_str().unwrap().to_string()).collect()
}

#[test]
fn controller_proc_passes_every_controller_rule() {
    let id = run_id("cconf");
    let scn = scenario("u-shape.toml");
    let (code, v) = conform(&id, &scn, "controller", "all", &|| controller_proc(&id, &scn));
    assert_eq!(failed(&v), BTreeSet::new(), "{v:#}");
    let all = v["rules"].as_array().unwrap().iter().all(|r| r["pass"] == true);
    assert_eq!(code == 0, all, "exit {code}: 0 exactly when every rule, timing ones included, passed");
    assert_eq!(v["role"], "controller");
    let names = rule_names(&v);
    for r in [
        "READY until START",
        "answers state k with seq k",
        "never answers twice",
        "never answers a state it was not sent",
        "non-finite state refused",
        "absurd state refused",
        "FINAL ends the run",
        "SAFE_STOP does not end the run",
        "STOP honoured",
        "status DONE at the end",
    ] {
        assert!(names.contains(r), "rule {r} missing: {names:?}");
    }
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn the_custom_law_example_passes_every_controller_rule() {
    let id = run_id("clconf");
    let scn = scenario("u-shape.toml");
    // built by `cargo test` (and by scripts/test.sh's `cargo build --examples`)
    let bin = bin_dir().join("examples/custom-law");
    let start = || Command::new(&bin).args(["--run-id", &id]).stdout(Stdio::null()).spawn().expect("spawn custom-law");
    let (_, v) = conform(&id, &scn, "controller", "all", &start);
    assert_eq!(failed(&v), BTreeSet::new(), "{v:#}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn the_python_controller_passes_every_controller_rule() {
    let id = run_id("pcconf");
    let scn = scenario("u-shape.toml");
    let (_, v) = conform(&id, &scn, "controller", "all", &|| python("controller.py", &id, &scn, &[]));
    assert_eq!(failed(&v), BTreeSet::new(), "{v:#}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

/// The Python controller with `--misbehave KIND` fails exactly `rules` (over both phases).
fn broken_controller_fails(kind: &str, rules: &[&str]) {
    let id = run_id("pcbad");
    let scn = scenario("u-shape.toml");
    let (code, v) =
        conform(&id, &scn, "controller", "all", &|| python("controller.py", &id, &scn, &["--misbehave", kind]));
    let want: BTreeSet<String> = rules.iter().map(|r| r.to_string()).collect();
    assert_eq!(failed(&v), want, "--misbehave {kind}: {v:#}");
    assert_eq!(code, 1, "exit 1: a rule failed");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn a_controller_that_answers_twice_fails_exactly_the_twice_rule() {
    broken_controller_fails("twice", &["never answers twice"]);
}

#[test]
fn a_controller_that_answers_with_the_wrong_seq_fails_exactly_the_seq_rule() {
    broken_controller_fails("wrong-seq", &["answers state k with seq k"]);
}

#[test]
fn a_controller_that_passes_a_nan_state_through_fails_exactly_the_refusal_rules() {
    broken_controller_fails("nan-through", &["non-finite state refused", "absurd state refused"]);
}

#[test]
fn a_controller_that_ignores_stop_fails_exactly_the_stop_rule() {
    broken_controller_fails("ignore-stop", &["STOP honoured"]);
}

#[test]
fn a_run_with_the_attached_python_controller_completes_with_its_report() {
    let id = run_id("pcrig");
    let scn = scenario("u-shape.toml");
    let mut c = python("controller.py", &id, &scn, &[]);
    let mut args = vec!["--scenario", &scn, "--attach-controller", "--duration", "3"];
    args.extend(NO_TIMING);
    let (code, rep, err) = run_rig(&id, &args);
    if rep.is_null() {
        let _ = c.kill();
    }
    let st = c.wait_bounded().unwrap();
    assert_eq!(code, 0, "{err}");
    assert_eq!(rep["outcome"], "passed");
    assert_eq!(rep["run_end"]["ending"], "final");
    assert_eq!(rep["controller"], "attached (controller_id 101)");
    assert!(rep["pids"]["controller"].is_null(), "an attached controller is not the supervisor's child");
    assert!(st.success(), "controller.py ended on FINAL: {st}");
    assert_clean(&id, &rep);
}

#[test]
fn an_attached_controller_that_answers_twice_ends_the_run_with_exit_6() {
    let id = run_id("pcrigbad");
    let scn = scenario("u-shape.toml");
    let mut c = python("controller.py", &id, &scn, &["--misbehave", "twice"]);
    let mut args = vec!["--scenario", &scn, "--attach-controller", "--duration", "2"];
    args.extend(NO_TIMING);
    let (code, rep, err) = run_rig(&id, &args);
    if rep.is_null() {
        let _ = c.kill();
    }
    let st = c.wait_bounded().unwrap();
    assert_eq!(code, 6, "{err}");
    assert_eq!(rep["outcome"], "contract_violation");
    let classes: Vec<&str> =
        rep["contract_violations"].as_array().unwrap().iter().map(|v| v["class"].as_str().unwrap()).collect();
    assert!(classes.contains(&"torque_seq_duplicate"), "{classes:?}");
    assert!(err.contains("torque_seq_duplicate"), "the violation is named on the terminal: {err}");
    assert!(st.success(), "controller.py ended on STOP: {st}");
    assert_clean(&id, &rep);
}

#[test]
fn a_rig_of_two_outside_peers_completes() {
    let id = run_id("pcboth");
    let scn = scenario("u-shape.toml");
    let mut p = python("plant.py", &id, &scn, &[]);
    let mut c = python("controller.py", &id, &scn, &[]);
    let mut args = vec!["--scenario", &scn, "--attach", "--attach-controller", "--duration", "2"];
    args.extend(NO_TIMING);
    let (code, rep, err) = run_rig(&id, &args);
    if rep.is_null() {
        let _ = (p.kill(), c.kill());
    }
    let (ps, cs) = (p.wait_bounded().unwrap(), c.wait_bounded().unwrap());
    assert_eq!(code, 0, "{err}");
    assert_eq!(rep["run_end"]["ending"], "final");
    assert!(rep["pids"]["plant"].is_null() && rep["pids"]["controller"].is_null());
    assert!(ps.success() && cs.success(), "plant.py {ps}, controller.py {cs}");
    assert_clean(&id, &rep);
}

#[test]
fn a_controller_fault_injection_is_refused_with_an_attached_controller() {
    let id = run_id("pcinj");
    let (code, rep, err) = run_rig(
        &id,
        &["--scenario", &scenario("u-shape.toml"), "--attach-controller", "--inject", "at=0.5s kind=kill"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(rep.is_null());
    assert!(err.contains("--attach-controller") && err.contains("`kill`"), "{err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
