//! The contract held against peers that break it: a plant started by hand with a hidden test
//! mode that breaks one rule on purpose, attached to by the real supervisor. Every test checks
//! the exit code, the report and that nothing is left running or in shared memory.

use std::process::{Child, Stdio};
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// plant-proc started by hand (as a drive bridge would be), with extra arguments.
fn plant(id: &str, scn: &str, extra: &[&str]) -> Child {
    std::process::Command::new(bin_dir().join("plant-proc"))
        .args(["--run-id", id, "--scenario", scn])
        .args(extra)
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn plant-proc")
}

/// Waits for a hand-started plant; kills it first if the supervisor gave up before START (the
/// plant would otherwise wait for START for ever).
fn reap(mut p: Child, supervisor_started_run: bool) -> std::process::ExitStatus {
    if !supervisor_started_run {
        let _ = p.kill();
    }
    p.wait_bounded().expect("wait plant-proc")
}

#[test]
fn a_plant_sending_final_at_seq_1e12_fails_the_run_with_a_report_and_no_residue() {
    let id = run_id("viol");
    let scn = scenario("u-shape.toml");
    // the plant runs what the supervisor is told (the settings are compared before START)
    let p = plant(&id, &scn, &["--test-misbehave", "final-seq1e12", "--miss-policy", "warn"]);
    // warn: this test is about the contract, not timing; under load a real-time plant (Python,
    // a debug build) can miss five ticks in a row, and the default policy would end the run
    // (exit 3) before the bad FINAL arrives
    let (code, rep, err) = run_rig(&id, &["--scenario", &scn, "--attach", "--duration", "1", "--miss-policy", "warn"]);
    let st = reap(p, !rep.is_null());
    assert_eq!(code, 6, "exit code of a contract violation; stderr:\n{err}");
    assert_eq!(rep["outcome"], "contract_violation");
    let v = rep["contract_violations"].as_array().expect("contract_violations");
    let classes: Vec<&str> = v.iter().map(|x| x["class"].as_str().unwrap()).collect();
    assert!(classes.contains(&"state_seq_out_of_range"), "{classes:?}");
    assert!(classes.contains(&"final_wrong_tick"), "{classes:?}");
    let first = v.iter().find(|x| x["class"] == "state_seq_out_of_range").unwrap();
    assert_eq!(first["first_tick"].as_u64(), Some(1_000_000_000_000));
    assert_eq!(first["example"]["seq"], 1_000_000_000_000u64);
    // the rig was brought down: the plant saw SAFE_STOP, then STOP, and ended on its own
    assert!(st.success(), "plant-proc: {st}");
    assert!(rep["timing"]["cycles"].as_u64().unwrap() < 1000, "stopped early");
    let msgs = &rep["messages"]["states"];
    assert_eq!(
        msgs["received"].as_u64().unwrap(),
        msgs["used"].as_u64().unwrap() + msgs["violating"].as_u64().unwrap()
    );
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn plant_proc_passes_every_conformance_rule() {
    let id = run_id("conf");
    let scn = scenario("u-shape.toml");
    let (code, v) = conform(&id, &scn, "plant", "all", &|| plant(&id, &scn, &[]));
    assert_eq!(conform_failures(&v), Vec::<String>::new(), "{v:#}");
    // exit 0 exactly when every rule, timing ones included, passed
    let all = v["rules"].as_array().unwrap().iter().all(|r| r["pass"] == true);
    assert_eq!(code == 0, all, "exit {code}");
    assert!(code == 0 || code == 1, "exit {code}");
    // both phases' rules are there
    let names: Vec<&str> = v["rules"].as_array().unwrap().iter().map(|r| r["rule"].as_str().unwrap()).collect();
    for r in [
        "READY announced",
        "READY beat period",
        "FINAL at N",
        "late torque never applied",
        "invalid torque rejected",
        "SAFE_STOP honoured",
        "AT_REST reached",
        "STOP honoured",
    ] {
        assert!(names.contains(&r), "rule {r} missing: {names:?}");
    }
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn a_plant_that_misreports_what_it_applied_fails_exactly_the_echo_rule() {
    let id = run_id("confe");
    let scn = scenario("u-shape.toml");
    let (code, v) = conform(&id, &scn, "plant", "run", &|| plant(&id, &scn, &["--test-misbehave", "echo-wrong"]));
    assert_eq!(conform_failures(&v), vec!["prev_applied echoes the torque".to_string()], "{v:#}");
    assert_eq!(code, 1, "exit 1: a rule failed");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn a_plant_that_applies_a_late_torque_fails_the_late_rule() {
    let id = run_id("confl");
    let scn = scenario("u-shape.toml");
    let (code, v) = conform(&id, &scn, "plant", "run", &|| plant(&id, &scn, &["--test-misbehave", "accept-late"]));
    let f = conform_failures(&v);
    // applying τ_k over tick k+1 also means tick k+1 does not echo what was sent for it
    assert!(f.contains(&"late torque never applied".to_string()), "{v:#}");
    assert!(f.iter().all(|r| r == "late torque never applied" || r == "prev_applied echoes the torque"), "{f:?}");
    assert_eq!(code, 1);
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
