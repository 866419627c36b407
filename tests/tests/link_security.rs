//! The link lets no one else in, tested as an attacker would: `wmr-outsider` (a Zenoh peer
//! written from the documented wire format) tries the plant side's gateway from the controller's
//! network namespace without a certificate, with another CA's, and with the controller's own
//! certificate outside its role; an authenticated peer forges the order; and another user of
//! the plant's host tries the local services. Each kept-out attempt is reported and leaves the
//! run passing; nothing is overheard and no forged torque is applied.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use wmr_hil_tests::pair::{out_dir, Pair};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

/// `wmr-outsider ARGS` in namespace `ns`; its JSON line.
fn outsider(ns: &str, args: &[String]) -> serde_json::Value {
    let o = Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(bin_dir().join("wmr-outsider"))
        .args(args)
        .output_bounded()
        .expect("wmr-outsider");
    assert!(o.status.success(), "wmr-outsider: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("wmr-outsider output ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Credentials of another bench: a CA the pair does not trust.
fn other_ca(out: &Path) -> std::path::PathBuf {
    let d = out.join("other-ca");
    let o = Command::new(bin_dir().join("wmr-gateway"))
        .args(["certs", "--days", "1", "--out"])
        .arg(&d)
        .output_bounded()
        .unwrap();
    assert!(o.status.success());
    d
}

/// A supervisor of the pair whose stderr is read until it says `pat`; returns the child and the
/// reader of the rest.
#[allow(clippy::zombie_processes)] // returned to the caller, which waits for it (`finish`)
fn supervisor_until(
    p: &Pair,
    id: &str,
    out: &Path,
    args: &[&str],
    pat: &str,
) -> (std::process::Child, BufReader<std::process::ChildStderr>) {
    let mut sup = p.supervisor(id, out, args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut err = BufReader::new(sup.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        if err.read_line(&mut line).unwrap_or(0) == 0 {
            let _ = sup.kill();
            let _ = sup.wait();
            panic!("supervisor ended before `{pat}`");
        }
        if line.contains(pat) {
            return (sup, err);
        }
    }
}

fn finish(sup: std::process::Child, mut err: BufReader<std::process::ChildStderr>) -> (i32, serde_json::Value, String) {
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = sup.wait_with_output_bounded().unwrap();
    let rep = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), rep, rest)
}

/// The events of run.mcap's /wmr/events, as text.
fn mcap_events(run: &Path) -> Vec<String> {
    let bytes = std::fs::read(run.join("run.mcap")).expect("run.mcap");
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .filter_map(|m| m.ok())
        .filter(|m| m.channel.topic == "/wmr/events")
        .map(|m| String::from_utf8_lossy(&m.data).to_string())
        .collect()
}

/// What a knock must not do to the run: no forged message applied (no contract violation) and
/// the genuine controller kept (no lost peer). The run passes — or, on a loaded machine, ends as
/// a drive fault of the simulated plant: the loop across the link slower than h = 5 ms, the last
/// torque in time held for seconds (miss policy warn, the watchdog off) until the robot's speed
/// is out of any physical range (docs/two-machines.md, "A drive fault under load: the cause").
/// That is not the link's doing, and the link's properties are asserted either way; the run
/// folder is kept under target/two-machines/kept/ and its words printed.
fn run_held(code: i32, rep: &serde_json::Value, stderr: &str, run: &Path) {
    if code == 7 {
        let kept = repo().join("target/two-machines/kept").join(run_id("drivefault"));
        let _ = std::fs::create_dir_all(&kept);
        let copied = std::process::Command::new("cp").arg("-a").arg(run).arg(&kept).status().is_ok_and(|s| s.success());
        let whither =
            if copied { format!("folder kept in {}", kept.display()) } else { "the folder could not be kept".into() };
        eprintln!("drive fault in a knock test: {:#}; {whither}", rep["drive_fault"]);
    }
    let why = format!("exit {code}\n{stderr}\n{:#}\n{:#}\n{:#}", rep["link"], rep["drive_fault"], rep["run_end"]);
    assert!(code == 0 || (code == 7 && rep["outcome"] == "drive_fault"), "{why}");
    assert_eq!(rep["contract_violations"], serde_json::json!([]), "{why}");
    assert!(rep["loss"].is_null(), "{why}");
}

/// The real-time run of these tests, sized for a debug build (see two_machines.rs).
/// (with `Pair::with_period_us(5000)`: h = 5 ms on both sides). The plant's watchdog is off, as
/// in the other rig tests about wiring: outsiders' handshakes load the machine, and a stall of
/// the link is not what these tests are about (misses are in the report).
const REAL_TIME: [&str; 8] =
    ["--duration", "6", "--deadline-us", "4000", "--miss-policy", "warn", "--plant-watchdog-ticks", "1000000000"];

#[test]
fn outsiders_without_the_benchs_certificate_are_refused_and_the_run_passes() {
    let mut p = Pair::new().with_period_us(5000);
    let (id, out) = (run_id("lko"), out_dir("lko"));
    p.start_controller_side(&id, &out, &[]);
    let (sup, err) = supervisor_until(&p, &id, &out, &REAL_TIME, "started run");
    let other = other_ca(&out);
    let ep = p.endpoint();
    let plain = ep.replacen("quic/", "tcp/", 1);
    let ca = p.certs.join("ca.pem").display().to_string();
    let listen = ["--run-id", &id, "--subscribe", "wmr/**", "--forge-torques", "--seconds", "1"];
    let attempts: Vec<(&str, Vec<String>)> = vec![
        ("plain TCP to the port", strs(&["--connect", &plain])),
        ("QUIC/TLS without a certificate", strs(&["--connect", &ep, "--ca", &ca])),
        (
            "a certificate of another CA",
            strs(&[
                "--connect",
                &ep,
                "--ca",
                &other.join("ca.pem").display().to_string(),
                "--cert",
                &other.join("controller-side.pem").display().to_string(),
                "--key",
                &other.join("controller-side.key").display().to_string(),
            ]),
        ),
    ];
    for (what, mut args) in attempts {
        args.extend(strs(&listen));
        let o = outsider(&p.b, &args);
        assert_eq!(o["connected"], false, "{what}: {o}");
        assert_eq!(o["received"], serde_json::json!({}), "{what}: overheard something");
        assert_eq!(o["forged_torques"], 0, "{what}");
    }
    let (code, rep, stderr) = finish(sup, err);
    run_held(code, &rep, &stderr, &out.join("run"));
    let link = &rep["link"];
    assert_eq!(link["security"], "mutual_tls");
    // (plain TCP finds nothing listening: refused by the kernel, not a handshake)
    assert!(link["handshakes_refused"].as_u64().unwrap() >= 2, "{link:#}");
    let peers = link["peers"].as_array().unwrap();
    assert!(!peers.is_empty() && peers.iter().all(|p| p["certificate"] == "wmr-controller-side"), "{link:#}");
    assert_eq!(rep["contract_violations"], serde_json::json!([]));
    assert_eq!(rep["messages"]["torques"]["violating"], 0);
    assert!(mcap_events(&out.join("run")).iter().any(|e| e.contains("link_handshake_refused")));
    let _ = std::fs::remove_dir_all(out);
}

/// The controller's own certificate, used outside its role: before the genuine controller side
/// connects, it subscribes to everything and puts a state and a command — denied by access
/// control, reported; then, with the genuine side connected, it comes as a second peer —
/// refused. The run passes.
#[test]
fn the_controllers_certificate_is_held_to_its_role_and_to_one_peer() {
    let mut p = Pair::new().with_period_us(5000);
    let (id, out) = (run_id("lkr"), out_dir("lkr"));
    let (sup, err) = supervisor_until(&p, &id, &out, &REAL_TIME, "connecting");
    let c = |f: &str| p.certs.join(f).display().to_string();
    let stolen = [
        "--connect".to_string(),
        p.endpoint(),
        "--ca".into(),
        c("ca.pem"),
        "--cert".into(),
        c("controller-side.pem"),
        "--key".into(),
        c("controller-side.key"),
        "--run-id".into(),
        id.clone(),
        "--seconds".into(),
        "1".into(),
    ];
    let mut args = stolen.to_vec();
    args.extend(strs(&["--subscribe", "wmr/**", "--put-state", "--put-command"]));
    let o = outsider(&p.b, &args);
    assert_eq!(o["connected"], true, "the certificate is the bench's: the handshake passes: {o}");
    // `wmr/**` is denied; what Zenoh may still route to a new peer before its declarations are
    // settled is within the role's grant (the plant side's kinds of this run), never more
    let granted: Vec<String> =
        ["state", "command", "status/plant", "status/supervisor"].iter().map(|k| format!("wmr/{id}/{k}")).collect();
    let heard = o["received"].as_object().unwrap();
    assert!(heard.keys().all(|k| granted.contains(k)), "heard beyond the controller's role: {o}");
    p.start_controller_side(&id, &out, &[]);
    // the run goes: the stolen certificate again, now as a second peer
    let mut err = err;
    read_until(&mut err, "started run", &mut String::new());
    let mut args = stolen.to_vec();
    args.extend(strs(&["--subscribe", &format!("wmr/{id}/state"), "--forge-torques"]));
    let o = outsider(&p.b, &args);
    assert_eq!(o["connected"], false, "a second peer is refused: {o}");
    let (code, rep, stderr) = finish(sup, err);
    run_held(code, &rep, &stderr, &out.join("run"));
    let link = &rep["link"];
    assert!(link["access_denied"].as_u64().unwrap() >= 1, "{link:#}");
    let denied: Vec<&str> = link["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "access_denied")
        .map(|e| e["detail"].as_str().unwrap())
        .collect();
    assert!(denied.iter().any(|d| d.contains(&format!("Put (ingress) on wmr/{id}/state"))), "{denied:#?}");
    assert!(denied.iter().any(|d| d.contains(&format!("Put (ingress) on wmr/{id}/command"))), "{denied:#?}");
    assert!(link["second_peers_refused"].as_u64().unwrap() >= 1, "{link:#}");
    assert_eq!(rep["contract_violations"], serde_json::json!([]));
    assert_eq!(rep["messages"]["commands"], serde_json::Value::Null);
    let ev = mcap_events(&out.join("run"));
    assert!(
        ev.iter().any(|e| e.contains("link_access_denied")) && ev.iter().any(|e| e.contains("link_second_peer")),
        "{ev:?}"
    );
    let _ = std::fs::remove_dir_all(out);
}

/// An authenticated peer forges the order (one sample with a gw_seq a billion ahead): refused
/// and counted, and the genuine stream goes on — in lockstep the run is simulate's to the bit
/// (a forged copy admitted would be a second torque for its tick, a contract violation).
#[test]
fn a_forged_gw_seq_jump_is_refused_and_the_genuine_stream_continues() {
    let mut p = Pair::new();
    let (id, out) = (run_id("lkj"), out_dir("lkj"));
    p.start_controller_side(&id, &out, &["--test-forge-gw-seq-jump-after", "100"]);
    let o = p.supervisor(&id, &out, &["--lockstep", "--duration", "2"]).output_bounded().unwrap();
    let rep = json_of(&o);
    assert!(o.status.success(), "{}\n{:#}", String::from_utf8_lossy(&o.stderr), rep["link"]);
    let sim = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &["--duration", "2"]);
    assert_eq!(rep["trace_sha256"], sim["trace_sha256"]);
    assert_eq!(rep["link"]["samples_refused"]["gw_seq jump"], 1, "{:#}", rep["link"]);
    let _ = std::fs::remove_dir_all(out);
}

/// Plaintext must be asked for by name, and the report says it was.
#[test]
fn plaintext_is_refused_unless_asked_for_and_then_recorded() {
    let o = supervisor()
        .args(["run", "--scenario", &scenario("u-shape.toml"), "--remote-controller", "tcp/127.0.0.1:7447"])
        .output_bounded()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--link-certs") && e.contains("--insecure-plaintext"), "{e}");
    let mut p = Pair::new();
    let (id, out) = (run_id("lkp"), out_dir("lkp"));
    let script = format!(
        "({gw} --run-id {id} --side controller --connect tcp/{a}:7447 --insecure-plaintext 2> {o}/gw.err &) && exec {cp} --run-id {id} --scenario {scn}",
        gw = bin_dir().join("wmr-gateway").display(),
        cp = bin_dir().join("controller-proc").display(),
        a = p.addr_a,
        o = out.display(),
        scn = scenario("u-shape.toml"),
    );
    let c = p.on(&p.b.clone(), &script).stdout(Stdio::null()).spawn().unwrap();
    p.adopt(c);
    let script = format!(
        "exec {sup} run --run-id {id} --remote-controller tcp/{a}:7447 --insecure-plaintext --lockstep --duration 1 --scenario {scn} --no-plots --json --out {o}/run",
        sup = bin_dir().join("supervisor").display(),
        a = p.addr_a,
        o = out.display(),
        scn = scenario("u-shape.toml"),
    );
    let o = p.on(&p.a.clone(), &script).output_bounded().unwrap();
    let rep = json_of(&o);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rep["link"]["security"], "insecure_plaintext");
    assert!(String::from_utf8_lossy(&o.stderr).contains("WARNING: --insecure-plaintext"));
    let _ = std::fs::remove_dir_all(out);
}

/// The local trust boundary: iceoryx2's files are the rig user's only, so a process of another
/// user (nobody) can neither attach a plant, nor open the torque service as a controller, nor
/// inject into the running rig; the rig is not disturbed.
#[test]
fn another_user_on_the_plant_host_cannot_join_or_inject() {
    let id = run_id("uid");
    let dir = temp_dir("uid");
    let mut sup = spawn_run(&id, &dir, &["--miss-policy", "warn", "--plant-watchdog-ticks", "1000000"]);
    let mut err = stderr_of(&mut sup);
    read_until(&mut err, "started run", &mut String::new());
    let as_nobody = |bin: &str, args: &[&str]| {
        Command::new("setpriv")
            .args(["--reuid=nobody", "--regid=nogroup", "--clear-groups", "--"])
            .arg(bin_dir().join(bin))
            .args(args)
            .current_dir("/")
            .output_bounded()
            .expect("setpriv (util-linux)")
    };
    let scn = scenario("u-shape.toml");
    for (bin, args) in [
        ("plant-proc", vec!["--run-id", &id, "--scenario", &scn]),
        ("controller-proc", vec!["--run-id", &id, "--scenario", &scn]),
        ("supervisor", vec!["inject", "--run-id", &id, "at=now kind=force px=20 for=0.5s"]),
    ] {
        let o = as_nobody(bin, &args);
        assert!(!o.status.success(), "{bin} as nobody joined the rig: {}", String::from_utf8_lossy(&o.stderr));
    }
    // SAFETY: signalling our own child
    unsafe { libc::kill(sup.id() as i32, libc::SIGINT) };
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = sup.wait_with_output_bounded().unwrap();
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(o.status.code(), Some(130), "{rest}");
    assert_eq!(rep["contract_violations"], serde_json::json!([]));
    assert_eq!(rep["live_injections"], serde_json::json!([]));
    assert_eq!(rep["trace_complete"], true, "the rig lost samples");
    assert_clean(&id, &rep);
    let _ = std::fs::remove_dir_all(dir);
}
