//! `wmr-outsider`: a Zenoh peer that is not the rig's, for the tests of the link. It connects
//! to a gateway with whatever credentials it is given (none, another CA's, a stolen role
//! certificate), subscribes to what it is told, and forges what it is told, from the wire format
//! documented in `gateway/src/wire.rs` (`"WG" | kind u8 | contract version u8 | gw_seq u64 LE |
//! gw_send_ns u64 LE | the message's #[repr(C)] bytes`). After `--seconds` it prints one JSON
//! line: whether a session to any peer came up, what it received per key, what it put.
//!
//!     wmr-outsider --connect quic/10.0.0.1:7447 [--ca ca.pem] [--cert c.pem --key c.key]
//!                  --run-id ID [--subscribe KEY]... [--put-state] [--put-command] [--forge-torques]
//!                  [--wait-connect S] [--seconds S]
//!
//! It knocks every 200 ms for up to `--wait-connect` seconds, then acts for `--seconds`.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

struct Args {
    connect: Vec<String>,
    ca: Option<String>,
    cert: Option<String>,
    key: Option<String>,
    run_id: String,
    subscribe: Vec<String>,
    put_state: bool,
    put_command: bool,
    forge_torques: bool,
    seconds: f64,
    wait_connect: f64,
}

fn args() -> Args {
    let mut a = Args {
        connect: vec![],
        ca: None,
        cert: None,
        key: None,
        run_id: String::new(),
        subscribe: vec![],
        put_state: false,
        put_command: false,
        forge_torques: false,
        seconds: 1.0,
        wait_connect: 3.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().unwrap_or_else(|| panic!("{k} needs a value"));
        match k.as_str() {
            "--connect" => a.connect.push(v()),
            "--ca" => a.ca = Some(v()),
            "--cert" => a.cert = Some(v()),
            "--key" => a.key = Some(v()),
            "--run-id" => a.run_id = v(),
            "--subscribe" => a.subscribe.push(v()),
            "--seconds" => a.seconds = v().parse().expect("--seconds"),
            "--wait-connect" => a.wait_connect = v().parse().expect("--wait-connect"),
            "--put-state" => a.put_state = true,
            "--put-command" => a.put_command = true,
            "--forge-torques" => a.forge_torques = true,
            _ => panic!("unknown argument {k}"),
        }
    }
    a
}

fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: the contract's messages are #[repr(C)] plain numbers
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// A sample in the gateway's envelope.
fn envelope(kind: u8, gw_seq: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = b"WG".to_vec();
    out.push(kind);
    out.push(contract::CONTRACT_VERSION as u8);
    out.extend_from_slice(&gw_seq.to_le_bytes());
    out.extend_from_slice(&0u64.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn main() {
    let a = args();
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: String| c.insert_json5(k, &v).unwrap_or_else(|e| panic!("{k}: {e}"));
    set(&mut c, "mode", "\"peer\"".into());
    set(&mut c, "scouting/multicast/enabled", "false".into());
    set(&mut c, "connect/endpoints", serde_json::to_string(&a.connect).unwrap());
    set(&mut c, "listen/endpoints", "[]".into());
    // knock again every 200 ms while the gateway is not up yet (or keeps refusing)
    set(
        &mut c,
        "connect/retry",
        r#"{"period_init_ms": 200, "period_max_ms": 200, "period_increase_factor": 1}"#.into(),
    );
    let q = |s: &str| serde_json::to_string(s).unwrap();
    if let Some(ca) = &a.ca {
        set(&mut c, "transport/link/tls/root_ca_certificate", q(ca));
    }
    if let (Some(cert), Some(key)) = (&a.cert, &a.key) {
        set(&mut c, "transport/link/tls/connect_certificate", q(cert));
        set(&mut c, "transport/link/tls/connect_private_key", q(key));
        // (Zenoh presents a client certificate only with mTLS on)
        set(&mut c, "transport/link/tls/enable_mtls", "true".into());
    }
    // an attacker does not care who it talks to
    set(&mut c, "transport/link/tls/verify_name_on_connect", "false".into());
    let received: Arc<Mutex<BTreeMap<String, u64>>> = Arc::default();
    let states: Arc<Mutex<Vec<u64>>> = Arc::default();
    let Ok(session) = zenoh::open(c).wait() else {
        println!("{}", serde_json::json!({"opened": false}));
        return;
    };
    let mut subs = Vec::new();
    for k in &a.subscribe {
        let (r, st) = (received.clone(), states.clone());
        // what others send, not its own puts
        let sub =
            session.declare_subscriber(k.as_str()).allowed_origin(zenoh::sample::Locality::Remote).callback(move |s| {
                *r.lock().unwrap().entry(s.key_expr().to_string()).or_insert(0) += 1;
                let b = s.payload().to_bytes();
                if b.len() >= 20 && b[2] == 1 {
                    // a state: its seq is the first u64 of the payload
                    st.lock().unwrap().push(u64::from_le_bytes(b[20..28].try_into().unwrap()));
                }
            });
        subs.push(sub.wait().expect("declare subscriber"));
    }
    let key = |kind: &str| format!("wmr/{}/{kind}", a.run_id);
    let (mut puts, mut forged) = (0u64, 0u64);
    let give_up = Instant::now() + Duration::from_secs_f64(a.wait_connect);
    let mut connected = false;
    while !connected && Instant::now() < give_up {
        connected = session.info().peers_zid().wait().next().is_some();
        std::thread::sleep(Duration::from_millis(20));
    }
    let until = Instant::now() + Duration::from_secs_f64(a.seconds);
    let mut gw_seq = 1_000_000_000u64;
    while Instant::now() < until {
        connected |= session.info().peers_zid().wait().next().is_some();
        if a.put_state {
            let s = contract::State { seq: 1, ..Default::default() };
            puts += u64::from(session.put(key("state"), envelope(1, gw_seq, bytes_of(&s))).wait().is_ok());
        }
        if a.put_command {
            let cmd = contract::Command { kind: contract::command_kind::STOP, seq: 99, ..Default::default() };
            puts += u64::from(session.put(key("command"), envelope(3, gw_seq, bytes_of(&cmd))).wait().is_ok());
        }
        if a.forge_torques {
            // the issue's attack: answer every state overheard, with a gw_seq far ahead
            let seen: Vec<u64> = std::mem::take(&mut *states.lock().unwrap());
            for k in seen {
                let t = contract::Torque { seq: k, tau_l_nm: 5.0, tau_r_nm: -5.0, ..Default::default() };
                forged += u64::from(session.put(key("torque"), envelope(2, gw_seq, bytes_of(&t))).wait().is_ok());
                gw_seq += 1;
            }
        }
        gw_seq += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    let got = received.lock().unwrap().clone();
    println!(
        "{}",
        serde_json::json!({"opened": true, "connected": connected, "received": got, "puts": puts, "forged_torques": forged})
    );
    drop(subs);
    let _ = session.close().wait();
}
