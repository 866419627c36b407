//! Two machines on one box: the plant side (supervisor, plant-proc, wmr-gateway) and the
//! controller side (wmr-gateway, controller-proc) each in a network namespace of its own and a
//! mount namespace of its own with private /dev/shm and /tmp, so nothing but a veth pair joins
//! them. Each test makes its namespaces and addresses and removes them, whatever happens.

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use wmr_hil_tests::pair::{out_dir, Pair};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

fn report(out: &std::process::Output) -> serde_json::Value {
    json_of(out)
}

/// Lockstep across the pair gives simulate's trace_sha256; the report names the remote
/// controller and how its timing is measured.
#[test]
fn lockstep_across_the_pair_equals_simulate() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tml"), out_dir("tml"));
    p.start_controller_side(&id, &out, &[]);
    let o = p.supervisor(&id, &out, &["--lockstep", "--duration", "2"]).output_bounded().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rep = report(&o);
    let sim = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &["--duration", "2"]);
    assert_eq!(rep["trace_sha256"], sim["trace_sha256"]);
    assert_eq!(rep["remote_controller"]["endpoint"], p.endpoint());
    assert!(rep["remote_controller"]["clocks"].as_str().unwrap().contains("plant's clock"));
    assert_eq!(rep["contract_violations"].as_array().unwrap().len(), 0);
    // the link: mutual TLS, the genuine controller side, and a clean run keeps no one out
    let link = &rep["link"];
    assert_eq!(link["security"], "mutual_tls");
    assert_eq!(link["certificate"][0], "wmr-plant-side");
    assert_eq!(link["peers"][0]["certificate"], "wmr-controller-side");
    assert!(link["peers"][0]["sha256"].as_str().is_some_and(|f| f.len() == 64), "{link:#}");
    for k in ["handshakes_refused", "access_denied", "second_peers_refused", "wrong_direction"] {
        assert_eq!(link[k], 0, "{k}: {link:#}");
    }
    // and the side that connects, bound to several interfaces (its ACL holds a subject for
    // each), keeps no one out either (issue 33: it counted Zenoh's precomputation)
    let far = p.far_summary(&out, 30).expect("the far gateway's summary");
    for k in ["handshakes_refused", "access_denied", "second_peers_refused", "wrong_direction", "events_dropped"] {
        assert_eq!(far[k], 0, "far side {k}: {far:#}");
    }
    assert_eq!(far["refused"], serde_json::json!({}), "{far:#}");
    // every state crossed, the first too: the plant side sends only once the route exists,
    // and a burst at START must not overflow the link's queue (it did: state 0 dropped)
    assert_eq!(far["delivered"]["state"]["first"], 0, "{far:#}");
    assert_eq!(far["delivered"]["state"]["lost"], 0, "{far:#}");
    for f in ["gateway-b.out", "gateway-b.err"] {
        let text = std::fs::read_to_string(out.join(f)).unwrap_or_default();
        wmr_hil_tests::debug_text::assert_clean_text(f, &text);
    }
    let _ = std::fs::remove_dir_all(out);
}

/// The far host runs a controller of its own (the custom-law example, not controller-proc):
/// `--remote-controller` with `--attach-controller` runs the rig with it, and the report names it.
#[test]
fn a_controller_of_the_far_hosts_own_runs_across_the_pair() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tmo"), out_dir("tmo"));
    let law = bin_dir().join("examples/custom-law");
    p.start_controller_side_with(&id, &out, &[], &format!("{} --run-id {id}", law.display()));
    let o =
        p.supervisor(&id, &out, &["--lockstep", "--duration", "1", "--attach-controller"]).output_bounded().unwrap();
    let rep = report(&o);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rep["outcome"], "passed");
    assert_eq!(rep["controller"], "attached (controller_id 42)");
    let _ = std::fs::remove_dir_all(out);
}

/// Real time across the pair with a deadline sized for the link: the run completes with its
/// report, and the share of ticks whose torque came after D is reported. Sized for a debug
/// build (the suite's): Zenoh unoptimised takes about 1 ms a round trip here, so h = 5 ms (a
/// scenario copy both sides read) and D = 4 ms; a release build holds 1 kHz
/// (docs/two-machines.md has its figures).
#[test]
fn a_real_time_run_across_the_pair_completes_with_its_report() {
    let mut p = Pair::new().with_period_us(5000);
    let (id, out) = (run_id("tmr"), out_dir("tmr"));
    p.start_controller_side(&id, &out, &[]);
    let o = p
        // (the plant's watchdog off, as in the other wiring tests: a debug build's link stalls)
        .supervisor(
            &id,
            &out,
            &[
                "--duration",
                "3",
                "--deadline-us",
                "4000",
                "--miss-policy",
                "warn",
                "--plant-watchdog-ticks",
                "1000000000",
            ],
        )
        .output_bounded()
        .unwrap();
    let rep = report(&o);
    assert!(o.status.success(), "{}\n{:#}", String::from_utf8_lossy(&o.stderr), rep["timing"]);
    assert_eq!(rep["outcome"], "passed");
    assert_eq!(rep["timing"]["cycles"], 600);
    let share = rep["remote_controller"]["late_share"].as_f64().unwrap();
    let misses = rep["timing"]["deadline_misses"]["total"].as_f64().unwrap();
    // (serde_json's default float parser may be one ulp off the number the report wrote)
    assert!((share - misses / 600.0).abs() < 1e-12, "late share {share} against {misses} misses / 600");
    assert!(rep["timing"]["loop_latency_us"]["count"].as_u64().unwrap() > 0);
    let _ = std::fs::remove_dir_all(out);
}

/// Cutting the link mid-run: the plant safe-stops through its own watchdog, the supervisor names
/// the lost link, and bringing the link back does not resume the run.
#[test]
fn cutting_the_link_safe_stops_the_plant_and_the_report_names_the_link() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tmc"), out_dir("tmc"));
    p.start_controller_side(&id, &out, &[]);
    let mut sup = p
        .supervisor(&id, &out, &["--duration", "20", "--miss-policy", "warn"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(sup.stderr.take().unwrap());
    let mut line = String::new();
    let mut seen = Vec::new();
    // the run goes: cut the link; the loss is declared: bring it back
    let mut cut = false;
    while err.read_line(&mut line).unwrap() > 0 {
        seen.push(line.clone());
        if !cut && line.contains("started run") {
            p.link(false);
            cut = true;
        }
        if line.contains("controller lost") {
            p.link(true);
        }
        line.clear();
    }
    let o = sup.wait_with_output_bounded().unwrap();
    assert!(cut, "{seen:?}");
    assert_eq!(o.status.code(), Some(4), "{seen:?}");
    let rep = report(&o);
    assert_eq!(rep["outcome"], "peer_lost");
    let how = rep["loss"]["how"].as_str().unwrap();
    assert!(how.contains("link to the remote controller"), "{how}");
    // the plant had stopped the robot on its own before the supervisor declared the loss, and
    // stayed stopped: no tick after it was driven again
    assert!(rep["timing"]["deadline_misses"]["safe_stop_ticks"].as_u64().unwrap() > 0);
    assert!(rep["timing"]["cycles"].as_u64().unwrap() < 20_000);
    let _ = std::fs::remove_dir_all(out);
}

/// The settings agreed across the link: the far host's controller-proc runs SMC while the bench
/// asks for FPP-NFTSMC. Its status (through the gateway) says so, and START is refused with
/// exit 2 naming both, before a single tick.
#[test]
fn a_far_controller_that_runs_another_law_is_refused_before_start() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tms"), out_dir("tms"));
    let cp = bin_dir().join("controller-proc");
    let far = format!("{} --run-id {id} --scenario {} --controller smc", cp.display(), scenario("u-shape.toml"));
    p.start_controller_side_with(&id, &out, &[], &far);
    let o = p.supervisor(&id, &out, &["--lockstep", "--duration", "1"]).output_bounded().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("START refused") && err.contains("controller: the controller runs smc, the supervisor fpp-nftsmc"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(out);
}
