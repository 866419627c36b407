//! Live injection into a running rig: `supervisor inject` from another process, applied by the
//! plant at a tick boundary, recorded with its tick, and reproduced by `simulate
//! --injections-from`. Each test has its own run id and checks that nothing is left behind.

use std::process::Stdio;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// Sends `spec` to run `id` until its supervisor is up to take it (exit 4: not yet, or gone).
/// Returns the last exit code: 0 once it was sent, 4 if the run ended first.
fn inject_while_running(id: &str, spec: &str, run: &mut std::process::Child) -> i32 {
    loop {
        let o = supervisor().args(["inject", "--run-id", id, spec]).output_bounded().unwrap();
        let code = o.status.code().unwrap_or(-1);
        if code == 0 {
            return 0;
        }
        assert_eq!(code, 4, "inject: {}", String::from_utf8_lossy(&o.stderr));
        if run.try_wait().unwrap().is_some() {
            return code;
        }
        // polling a condition (the rig's service exists), not timing anything
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Lockstep: a force injected while the run goes is applied at some tick, recorded with it
/// (report and run.mcap), and `simulate --injections-from` gives the run's trace_sha256 — which
/// differs from the same scenario without it.
#[test]
fn a_live_injection_is_recorded_with_its_tick_and_simulate_reproduces_the_run() {
    let dir = temp_dir("inject");
    let id = run_id("inject");
    let path = scenario("u-shape.toml");
    let mut run = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--lockstep", "--duration", "30", "--out"])
        .arg(&dir)
        .args(["--scenario", &path])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let sent = inject_while_running(&id, "at=now kind=force px=40 py=-10 for=0.5s", &mut run);
    let out = run.wait_with_output_bounded().unwrap();
    assert_eq!(sent, 0, "the run ended before the injection could be sent");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rep = json_of(&out);
    assert_clean(&id, &rep);
    let live = rep["live_injections"].as_array().expect("live_injections");
    assert_eq!(live.len(), 1, "{live:?}");
    let tick = live[0]["applied_tick"].as_u64().unwrap_or_else(|| panic!("not applied: {}", live[0]));
    assert!(tick >= live[0]["requested_tick"].as_u64().unwrap());
    // its window is in the report's injections, at its tick, with the force's peak error
    let inj = rep["injections"].as_array().unwrap();
    let w = inj.iter().find(|i| i["spec"]["kind"] == "force").expect("the live window");
    assert_eq!(w["spec"]["at_s"], live[0]["spec"]["at_s"]);
    assert!(w["peak_error_m"].as_f64().unwrap() > 0.0);

    // the plant's states show it from that tick: the disturbance P_x jumps by the 40 N there
    // (the scenario's own P_x moves by far less than 1 N a tick)
    let (mut px_before, mut px_at_tick) = (None, None);
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut events = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/wmr/events" {
            events.push(String::from_utf8_lossy(&m.data).into_owned());
        }
        if m.channel.topic == "/wmr/state" {
            let schema = m.channel.schema.as_ref().unwrap();
            let pool = prost_reflect::DescriptorPool::decode(schema.data.as_ref()).unwrap();
            let d = pool.get_message_by_name(&schema.name).unwrap();
            let msg = prost_reflect::DynamicMessage::decode(d, m.data.as_ref()).unwrap();
            let seq = msg.get_field_by_name("seq").unwrap().as_u64().unwrap();
            let px = msg.get_field_by_name("px_n").unwrap().as_f64().unwrap();
            if seq == tick - 1 {
                px_before = Some(px);
            }
            if seq == tick {
                px_at_tick = Some(px);
                let t_s = msg.get_field_by_name("t_s").unwrap().as_f64().unwrap();
                // within an ulp: serde_json's default float parser (no `float_roundtrip`) may read
                // the report's 1.5290000000000001 as 1.529 (found in CI at tick 1529)
                let at_s = live[0]["spec"]["at_s"].as_f64().unwrap();
                assert!(
                    (at_s - t_s).abs() <= 4.0 * f64::EPSILON * t_s.abs(),
                    "the spec starts at its tick's time: {at_s} vs {t_s}"
                );
            }
        }
    }
    let jump = px_at_tick.unwrap() - px_before.unwrap();
    assert!((jump - 40.0).abs() < 1.0, "P_x at tick {tick}: {px_at_tick:?}, before: {px_before:?}");
    assert!(events.iter().any(|e| e.contains("inject_applied") && e.contains(&format!("tick {tick} "))), "{events:?}");

    let sim = simulate_from(&dir, &[]);
    assert_eq!(sim["trace_sha256"], rep["trace_sha256"], "simulate --injections-from reproduces the run");
    let plain = simulate(&path, "fpp-nftsmc", &["--duration", "30"]);
    assert_ne!(plain["trace_sha256"], rep["trace_sha256"], "the injection changed the run");
    let _ = std::fs::remove_dir_all(dir);
}

fn simulate_from(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let o =
        supervisor().args(["simulate", "--json", "--injections-from"]).arg(dir).args(extra).output_bounded().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = json_of(&o);
    v.as_array().map_or(v.clone(), |a| a[0].clone())
}

/// A request that is not a physical injection never leaves the terminal (exit 2, naming why); a
/// run id without a rig is exit 4.
#[test]
fn a_bad_request_is_refused_here_and_a_missing_rig_is_named() {
    let o = supervisor()
        .args(["inject", "--run-id", &run_id("noinj"), "at=now kind=stall for=1s"])
        .output_bounded()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("fault"));
    let id = run_id("noinj");
    let o = supervisor().args(["inject", "--run-id", &id, "at=now kind=force px=1 for=0.1"]).output_bounded().unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&id));
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
}
