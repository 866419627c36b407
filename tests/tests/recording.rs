//! The recording of a run (`run.mcap`) read back with independent readers, `replay` of a
//! recorded run through the controller, and `export` of its CSV files from the recording. Each test has its own run id and checks that nothing of
//! its run is left behind.

use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// `run.mcap` of a lockstep run, read back with the `mcap` crate: every channel there, one state
/// per state published (0…N), one torque and one timing record per tick, log times monotonic
/// per channel, every schema a protobuf descriptor set that decodes every one of its messages.
#[test]
fn run_mcap_reads_back_with_every_channel_and_one_state_per_cycle() {
    let dir = temp_dir("mcap");
    let id = run_id("mcap");
    let path = scenario("u-shape.toml");
    let out = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--lockstep", "--duration", "2", "--out"])
        .arg(&dir)
        .args(["--scenario", &path])
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rep = json_of(&out);
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap in the run folder");
    let mut count: std::collections::BTreeMap<String, u64> = Default::default();
    let mut last: std::collections::BTreeMap<String, u64> = Default::default();
    let mut pools: std::collections::BTreeMap<u16, prost_reflect::MessageDescriptor> = Default::default();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a readable message");
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf", "{topic}");
        let desc = pools.entry(schema.id).or_insert_with(|| {
            let pool = prost_reflect::DescriptorPool::decode(schema.data.as_ref()).expect("a FileDescriptorSet");
            pool.get_message_by_name(&schema.name).unwrap_or_else(|| panic!("{} in its own schema", schema.name))
        });
        prost_reflect::DynamicMessage::decode(desc.clone(), m.data.as_ref())
            .unwrap_or_else(|e| panic!("{topic}: message does not decode: {e}"));
        let prev = last.insert(topic.clone(), m.log_time).unwrap_or(0);
        assert!(m.log_time >= prev, "{topic}: log time went back");
        *count.entry(topic).or_default() += 1;
    }
    let cycles = rep["timing"]["cycles"].as_u64().expect("cycles");
    assert_eq!(count["/wmr/state"], cycles + 1, "states 0…N");
    assert_eq!(count["/wmr/torque"], cycles);
    assert_eq!(count["/wmr/timing"], cycles);
    assert_eq!(count["/wmr/tracking"], cycles + 1, "tracking: one per state");
    // the 3D panel's poses: every 10th state and the last (docs/recording.md)
    let poses = (0..=cycles).filter(|k| k % 10 == 0 || *k == cycles).count() as u64;
    for t in ["/wmr/pose", "/wmr/reference/pose"] {
        assert_eq!(count[t], poses, "{t}");
    }
    for t in ["/wmr/status/plant", "/wmr/paths", "/wmr/events"] {
        assert!(count.get(t).is_some_and(|&n| n > 0), "{t} empty");
    }
    // the report says what the file holds
    for (t, n) in &count {
        assert_eq!(rep["recording"]["messages"][t].as_u64(), Some(*n), "{t}");
    }
    assert_eq!(rep["recording"]["dropped"], 0);
    let schemas: Vec<String> = {
        let s = mcap::read::Summary::read(&bytes).unwrap().expect("a summary");
        s.channels.values().map(|c| c.schema.as_ref().unwrap().name.clone()).collect()
    };
    assert!(schemas.iter().any(|s| s == "foxglove.PoseInFrame") && schemas.iter().any(|s| s == "foxglove.SceneUpdate"));
    // the shipped Foxglove layout plots only topics and fields this file has
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let by_topic: std::collections::BTreeMap<String, prost_reflect::MessageDescriptor> = {
        let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
        summary.channels.values().map(|c| (c.topic.clone(), pools[&c.schema.as_ref().unwrap().id].clone())).collect()
    };
    let mut checked = 0;
    for (panel, cfg) in layout["configById"].as_object().unwrap() {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            let v = p["value"].as_str().unwrap();
            let (topic, field) = v.split_once('.').unwrap();
            let d = by_topic.get(topic).unwrap_or_else(|| panic!("{panel}: no channel {topic}"));
            assert!(d.get_field_by_name(field).is_some(), "{panel}: {topic} has no field {field}");
            checked += 1;
        }
        for t in cfg["topics"]
            .as_object()
            .into_iter()
            .flat_map(|o| o.keys())
            .chain(cfg["topicToRender"].as_str().map(String::from).as_ref())
        {
            assert!(by_topic.contains_key(t.as_str()), "{panel}: no channel {t}");
        }
    }
    assert!(checked >= 10, "the layout's plots name {checked} fields");
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}

/// `replay` feeds a run's recorded states through the controller in-process: the same controller
/// and gains give the recorded torques bit for bit, in lockstep (with a drop fault: no state is
/// ever skipped there, so the drop is unambiguous) and in real time (with its missed ticks and a
/// corrupt fault replayed as they happened); another controller or other gains give a report of
/// the differences (exit 1); a bad --set key exits 2.
#[test]
fn replay_of_a_run_is_bit_identical_and_shows_the_differences_of_a_change() {
    let path = scenario("u-shape.toml");
    for (tag, extra) in [
        // one drop: the lockstep plant waits its 5 s timeout for the swallowed torque
        ("lockstep", vec!["--lockstep", "--inject", "at=0.5s kind=drop count=1"]),
        ("realtime", vec!["--miss-policy", "warn", "--inject", "at=1s kind=corrupt value=nan"]),
    ] {
        let dir = temp_dir("replay");
        let id = run_id("replay");
        let out = supervisor()
            .args(["run", "--run-id", &id, "--json", "--no-plots", "--duration", "2", "--scenario", &path, "--out"])
            .arg(&dir)
            .args(&extra)
            .output_bounded()
            .unwrap();
        let rep = json_of(&out);
        assert!(rep["timing"]["cycles"].as_u64().unwrap() > 0, "{tag}: {}", String::from_utf8_lossy(&out.stderr));
        assert_clean(&id, &rep);
        let replay =
            |args: &[&str]| supervisor().arg("replay").arg(&dir).arg("--json").args(args).output_bounded().unwrap();
        let same = replay(&[]);
        assert_eq!(same.status.code(), Some(0), "{tag}: {}", String::from_utf8_lossy(&same.stderr));
        let r = json_of(&same);
        assert_eq!(r["identical"], true, "{tag}");
        if tag == "lockstep" {
            assert_eq!(r["states_assumed_dropped"], 1, "the drop was replayed");
        }
        let torques = rep["messages"]["torques"]["used"].as_u64().unwrap();
        assert_eq!(r["ticks_compared"].as_u64().unwrap(), torques, "{tag}: every recorded torque compared");
        assert!(torques > 0);
        for other in [vec!["--controller", "smc"], vec!["--set", "controller.fpp_nftsmc.beta1=40"]] {
            let o = replay(&other);
            assert_eq!(o.status.code(), Some(1), "{tag} {other:?}: {}", String::from_utf8_lossy(&o.stderr));
            let r = json_of(&o);
            assert_eq!(r["identical"], false);
            assert!(r["first_divergent_tick"].as_u64().is_some() && r["max_abs_delta_nm"].as_f64().unwrap() > 0.0);
            assert!(dir.join("replay-torques.png").exists() && dir.join("replay-delta.png").exists());
        }
        let bad = replay(&["--set", "controller.fpp_nftsmc.nope=1"]);
        assert_eq!(bad.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&bad.stderr).contains("nope"));

        // export: the CSV files from run.mcap alone are the ones the run's online analysis wrote
        let x = dir.join("exported");
        let e =
            supervisor().arg("export").arg(&dir).args(["--csv", "--json", "--out"]).arg(&x).output_bounded().unwrap();
        assert_eq!(e.status.code(), Some(0), "{tag}: {}", String::from_utf8_lossy(&e.stderr));
        let er = json_of(&e);
        assert_eq!(er["matches_report"], true, "{tag}: {er}");
        assert_eq!(er["report_trace_sha256"], rep["trace_sha256"]);
        for f in ["trace.csv", "timing.csv"] {
            let (a, b) = (std::fs::read(dir.join(f)).unwrap(), std::fs::read(x.join(f)).unwrap());
            assert!(a == b, "{tag}: exported {f} differs from the run's ({} vs {} bytes)", b.len(), a.len());
        }
        assert_eq!(er["trace_rows"].as_u64(), rep["samples"].as_u64());
        // report re-renders the plots from run.mcap
        let r = supervisor().arg("report").arg(&dir).output_bounded().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(dir.join("latency-nines.png").exists() && dir.join("lateness.png").exists() == (tag == "realtime"));
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// `run --live 127.0.0.1:0` serves the run over the Foxglove WebSocket protocol while it goes: a
/// client that subscribes to `/wmr/state` receives state messages during the run, and the run
/// ends normally with its report.
#[test]
fn live_view_serves_state_messages_to_a_websocket_client_during_the_run() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = temp_dir("live");
    let id = run_id("live");
    let mut child = supervisor()
        .args(["run", "--run-id", &id, "--json", "--no-plots", "--duration", "4", "--live", "127.0.0.1:0"])
        // a measurement of nothing: a VM stall must not fail the run by the deadline policy, nor
        // (over 100 ms) by the plant's watchdog
        .args(["--miss-policy", "warn", "--plant-watchdog-ticks", "1000000", "--out"])
        .arg(&dir)
        .args(["--scenario", &scenario("u-shape.toml")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut url = None;
    let mut seen = String::new();
    for _ in 0..50 {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        seen += &line;
        if let Some(rest) = line.split("live view on ").nth(1) {
            url = rest.split_whitespace().next().map(String::from);
            break;
        }
    }
    // keep draining stderr, or the supervisor would block on a full pipe
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut rest);
        rest
    });
    let url = url.unwrap_or_else(|| panic!("no live view address on stderr: {seen}"));
    use tungstenite::client::IntoClientRequest;
    let mut req = url.as_str().into_client_request().unwrap();
    req.headers_mut().insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(req).expect("WebSocket connect");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        // a guard against a hung test, not a timing assertion
        s.set_read_timeout(Some(std::time::Duration::from_secs(20))).unwrap();
    }
    let mut state_channel = None;
    let mut received = 0;
    while received < 10 {
        match ws.read().expect("a message from the live view") {
            tungstenite::Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "advertise" && state_channel.is_none() {
                    for c in v["channels"].as_array().unwrap() {
                        if c["topic"] == "/wmr/state" {
                            state_channel = c["id"].as_u64();
                        }
                    }
                    if let Some(cid) = state_channel {
                        let sub =
                            serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": cid}]});
                        ws.send(tungstenite::Message::Text(sub.to_string().into())).unwrap();
                    }
                }
            }
            // opcode 1 = message data, then the subscription id (u32 LE)
            tungstenite::Message::Binary(b)
                if b.first() == Some(&1) && b.len() > 13 && b[1..5] == 1u32.to_le_bytes() =>
            {
                received += 1;
            }
            _ => {}
        }
    }
    let _ = ws.close(None);
    while ws.read().is_ok() {}
    let out = child.wait_with_output_bounded().unwrap();
    let rest = drain.join().unwrap();
    assert_eq!(out.status.code(), Some(0), "{seen}{rest}");
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(rep["outcome"], "passed");
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}

/// A monitor stalled mid-run (the supervisor SIGSTOPped for 20 ms while a lockstep rig races on
/// without it) finds hundreds of states and torques queued. Drained in turns, every recorded
/// torque still joins its state and the replay is bit-identical; drained all states first, the
/// torques of the first ones came after the join had closed their ticks, and the replay stepped
/// its controller differently (the flake of issue 20's item 5).
#[test]
fn a_stalled_monitor_still_joins_every_torque_and_the_replay_is_identical() {
    let dir = temp_dir("stall");
    let id = run_id("stall");
    let mut sup = spawn_run(&id, &dir, &["--lockstep", "--duration", "8"]);
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    // SAFETY: plain kill(2) on our child; the stall is the fault under test, not a synchronisation
    unsafe { libc::kill(sup.id() as i32, libc::SIGSTOP) };
    std::thread::sleep(std::time::Duration::from_millis(20));
    unsafe { libc::kill(sup.id() as i32, libc::SIGCONT) };
    let out = sup.wait_with_output_bounded().unwrap();
    let rep = json_of(&out);
    assert_eq!(out.status.code(), Some(0), "{rep:#}");
    assert_eq!(rep["recording"]["dropped"], 0);
    assert_clean(&id, &rep);
    let r = supervisor().arg("replay").arg(&dir).args(["--json", "--no-plots"]).output_bounded().unwrap();
    let v = json_of(&r);
    assert_eq!(v["torques_without_state"], 0, "{v:#}\n{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(v["identical"], true, "{v:#}\n{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(r.status.code(), Some(0));
}

/// What cannot be delivered is refused before START, exit 2, naming the folder or the port:
/// a folder that holds a run already, one that cannot take files, a live view's port taken.
/// Nothing is started (no child, no shared memory).
#[test]
fn a_run_that_cannot_have_its_recording_or_its_view_is_refused_before_start() {
    let dir = temp_dir("refuse");
    let id = run_id("refuse");
    let run = |out: &std::path::Path, extra: &[&str]| {
        supervisor()
            .args([
                "run",
                "--run-id",
                &id,
                "--lockstep",
                "--duration",
                "1",
                "--scenario",
                &scenario("u-shape.toml"),
                "--out",
            ])
            .arg(out)
            .args(extra)
            .output_bounded()
            .unwrap()
    };
    // a folder with a run in it
    let taken = dir.join("taken");
    std::fs::create_dir_all(&taken).unwrap();
    std::fs::write(taken.join("report.json"), "{}").unwrap();
    let o = run(&taken, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("--out {}", taken.display())) && err.contains("holds a run already (report.json)"),
        "{err}"
    );
    assert!(!taken.join("run.mcap").exists() && !taken.join("scenario.resolved.toml").exists());
    // a folder below a file: it cannot be made
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = run(&file.join("run"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot take the run's recording"), "{err}");
    // the live view's port taken
    let holder = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = holder.local_addr().unwrap().to_string();
    let o = run(&dir.join("live"), &["--live", &addr]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("--live {addr}")) && err.contains("cannot be served"), "{err}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let _ = std::fs::remove_dir_all(dir);
}
