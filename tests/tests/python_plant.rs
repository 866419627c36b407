//! The Python example plant (examples/python/plant.py, iceoryx2's official Python binding)
//! against the real rig: it passes `supervisor conform`, and with its `--bug final-seq-1e12` the
//! rig fails the run with exit 6, a report naming the violation, and nothing left behind.
//! Needs `python3` with `iceoryx2==0.10.0` (scripts/deps.sh installs it); without it the test
//! fails and says so: it never passes silently.

use std::process::{Child, Command, Stdio};
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

fn python_plant(id: &str, scn: &str, extra: &[&str]) -> Child {
    let ok = Command::new("python3").args(["-c", "import iceoryx2"]).status().is_ok_and(|s| s.success());
    assert!(ok, "python3 with the iceoryx2 binding is needed: pip install iceoryx2==0.10.0 (scripts/deps.sh does it)");
    Command::new("python3")
        .arg(repo().join("examples/python/plant.py"))
        .args(["--run-id", id, "--scenario", scn])
        .args(extra)
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn python3")
}

#[test]
fn the_python_plant_passes_conform() {
    let id = run_id("pyc");
    let scn = scenario("u-shape.toml");
    let c = supervisor()
        .args(["conform", "--run-id", &id, "--scenario", &scn, "--json"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("conform");
    for _ in 0..2 {
        let st = python_plant(&id, &scn, &[]).wait_bounded().unwrap();
        assert!(st.success(), "plant.py: {st}");
    }
    let out = c.wait_with_output_bounded().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("conform JSON");
    assert!(conform_failures(&v).is_empty(), "{v:#}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}

#[test]
fn the_python_plant_with_final_at_1e12_fails_the_run_and_leaves_nothing() {
    let id = run_id("pyv");
    let scn = scenario("u-shape.toml");
    let mut p = python_plant(&id, &scn, &["--bug", "final-seq-1e12"]);
    // warn: this test is about the contract, not timing; under load a real-time plant (Python,
    // a debug build) can miss five ticks in a row, and the default policy would end the run
    // (exit 3) before the bad FINAL arrives
    let (code, rep, err) = run_rig(&id, &["--scenario", &scn, "--attach", "--duration", "1", "--miss-policy", "warn"]);
    if rep.is_null() {
        let _ = p.kill();
    }
    let st = p.wait_bounded().unwrap();
    assert_eq!(code, 6, "{err}");
    assert_eq!(rep["outcome"], "contract_violation");
    let classes: Vec<&str> =
        rep["contract_violations"].as_array().unwrap().iter().map(|v| v["class"].as_str().unwrap()).collect();
    assert!(classes.contains(&"state_seq_out_of_range") && classes.contains(&"final_wrong_tick"), "{classes:?}");
    assert!(st.success(), "plant.py ended on STOP: {st}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
