//! How the link is secured: the Zenoh configuration of one gateway. By default **mutual TLS**
//! over Zenoh's QUIC link (TLS 1.3 inside QUIC; both ends present a certificate of the bench's
//! CA; anything else fails the handshake. Zenoh's `tls/` link is refused: it drives one rustls
//! stream from two threads at once, eclipse-zenoh/zenoh#2557, and dropped the link every 17–35 s
//! here under the rig's load) and
//! **access control** with `default_permission: deny`: the far end, known by the common name of
//! its certificate, may put only the kinds its role sends, under this run's keys, and declare
//! subscriptions only to this run's keys; this end may put only the kinds it sends. Nothing
//! else, no other key. One peer at a time (`max_sessions` 1), no scouting, no gossip: only the
//! endpoints given are ever contacted. Plain TCP/UDP only with `--insecure-plaintext`.

use crate::certs::{Role, RoleFiles};
use crate::wire::{Kind, KINDS};
use serde_json::{json, Value};

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("endpoint {endpoint}: with mutual TLS every endpoint is quic/HOST:PORT (TLS 1.3 inside QUIC; Zenoh's tls/ link is not used: it reads and writes one TLS stream from two threads at once, eclipse-zenoh/zenoh#2557, and dropped the link every 17-35 s under the rig's load); plain tcp/udp only with --insecure-plaintext")]
    NotTls { endpoint: String },
    #[error("endpoint {endpoint}: --insecure-plaintext takes tcp/ or udp/ endpoints")]
    NotPlain { endpoint: String },
    #[error("zenoh config {key}: {why}")]
    Zenoh { key: String, why: String },
}

/// The link's security, as the report names it.
pub enum Security {
    MutualTls(RoleFiles),
    InsecurePlaintext,
}

impl Security {
    pub fn name(&self) -> &'static str {
        match self {
            Security::MutualTls(_) => "mutual_tls",
            Security::InsecurePlaintext => "insecure_plaintext",
        }
    }
}

/// The kinds each role sends.
pub fn sent_by(role: Role) -> &'static [Kind] {
    match role {
        Role::Plant => &[Kind::State, Kind::Command, Kind::StatusPlant, Kind::StatusSupervisor],
        Role::Controller => &[Kind::Torque, Kind::StatusController],
    }
}

pub fn key(run_id: &str, k: Kind) -> String {
    format!("wmr/{run_id}/{}", k.name())
}

/// The access control of the gateway of `role` on run `run_id` (Zenoh's ACL, as JSON).
pub fn access_control(run_id: &str, role: Role) -> Value {
    let keys = |kinds: &[Kind]| kinds.iter().map(|&k| key(run_id, k)).collect::<Vec<_>>();
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            { "id": "far-puts", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
              "key_exprs": keys(sent_by(role.other())) },
            { "id": "our-puts", "messages": ["put"], "flows": ["egress"], "permission": "allow",
              "key_exprs": keys(sent_by(role)) },
            { "id": "run-subscriptions", "messages": ["declare_subscriber"], "flows": ["ingress", "egress"],
              "permission": "allow", "key_exprs": keys(&KINDS) },
        ],
        "subjects": [ { "id": "far-end", "cert_common_names": [role.other().common_name()] } ],
        "policies": [ { "id": "far-end", "rules": ["far-puts", "our-puts", "run-subscriptions"], "subjects": ["far-end"] } ],
    })
}

/// Every setting of one gateway's session, as (key, JSON value) pairs.
pub fn settings(
    run_id: &str,
    role: Role,
    listen: &[String],
    connect: &[String],
    sec: &Security,
) -> Result<Vec<(String, Value)>, ConfigError> {
    for e in listen.iter().chain(connect) {
        match sec {
            Security::MutualTls(_) if !e.starts_with("quic/") => {
                return Err(ConfigError::NotTls { endpoint: e.clone() })
            }
            Security::InsecurePlaintext if !(e.starts_with("tcp/") || e.starts_with("udp/")) => {
                return Err(ConfigError::NotPlain { endpoint: e.clone() })
            }
            _ => {}
        }
    }
    let mut s: Vec<(String, Value)> = vec![
        ("mode".into(), json!("peer")),
        // two named hosts, no discovery: nothing but the given endpoints is ever contacted
        ("scouting/multicast/enabled".into(), json!(false)),
        ("scouting/gossip/enabled".into(), json!(false)),
        // one far end at a time: a second peer is refused at the transport
        ("transport/unicast/max_sessions".into(), json!(1)),
        ("listen/endpoints".into(), json!(listen)),
        ("connect/endpoints".into(), json!(connect)),
        // every message of the rig is express on the real-time priority, one batch each: with
        // Zenoh's 2 batches, a burst of 3 (START, the plant's RUNNING beat, state 0) while the
        // host kept the link's TX task off the CPU for its 1 ms `wait_before_drop` lost the third
        // (a lockstep run then waited out its torque timeout for tick 0). 16 (Zenoh's maximum)
        // absorbs a stall's burst; a link that cannot carry the rate still drops, after 16.
        ("transport/link/tx/queue/size/real_time".into(), json!(REAL_TIME_QUEUE_BATCHES)),
    ];
    if let Security::MutualTls(f) = sec {
        let p = |p: &std::path::Path| json!(p.display().to_string());
        s.extend([
            ("transport/link/tls/root_ca_certificate".into(), p(&f.ca)),
            ("transport/link/tls/listen_certificate".into(), p(&f.cert)),
            ("transport/link/tls/listen_private_key".into(), p(&f.key)),
            ("transport/link/tls/connect_certificate".into(), p(&f.cert)),
            ("transport/link/tls/connect_private_key".into(), p(&f.key)),
            ("transport/link/tls/enable_mtls".into(), json!(true)),
            ("transport/link/tls/verify_name_on_connect".into(), json!(true)),
            ("transport/link/tls/close_link_on_expiration".into(), json!(true)),
            ("access_control".into(), access_control(run_id, role)),
        ]);
    }
    Ok(s)
}

/// Batches in the link's real-time transmission queue (Zenoh allows 1 to 16).
pub const REAL_TIME_QUEUE_BATCHES: u32 = 16;

/// The Zenoh configuration from [`settings`].
pub fn zenoh_config(
    run_id: &str,
    role: Role,
    listen: &[String],
    connect: &[String],
    sec: &Security,
) -> Result<zenoh::Config, ConfigError> {
    let mut c = zenoh::Config::default();
    for (k, v) in settings(run_id, role, listen, connect, sec)? {
        c.insert_json5(&k, &v.to_string()).map_err(|e| ConfigError::Zenoh { key: k.clone(), why: e.to_string() })?;
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules(v: &Value) -> Vec<(String, Vec<String>, Vec<String>)> {
        v["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let strs = |k: &str| r[k].as_array().unwrap().iter().map(|x| x.as_str().unwrap().to_string()).collect();
                (r["id"].as_str().unwrap().to_string(), strs("messages"), strs("key_exprs"))
            })
            .collect()
    }

    #[test]
    fn each_side_grants_the_far_end_only_its_roles_puts_under_this_runs_keys() {
        let plant = access_control("r1", Role::Plant);
        assert_eq!(plant["default_permission"], "deny");
        assert_eq!(plant["subjects"][0]["cert_common_names"][0], "wmr-controller-side");
        let r = rules(&plant);
        assert_eq!(r[0].2, ["wmr/r1/torque", "wmr/r1/status/controller"], "the controller puts torque and its status");
        assert_eq!(r[1].2, ["wmr/r1/state", "wmr/r1/command", "wmr/r1/status/plant", "wmr/r1/status/supervisor"]);
        let ctrl = access_control("r1", Role::Controller);
        assert_eq!(ctrl["subjects"][0]["cert_common_names"][0], "wmr-plant-side");
        assert_eq!(rules(&ctrl)[0].2, r[1].2, "the plant side's puts, seen from the controller side");
        // no wildcard and no other run anywhere
        for (_, _, keys) in r.iter().chain(rules(&ctrl).iter()) {
            assert!(keys.iter().all(|k| k.starts_with("wmr/r1/") && !k.contains('*')), "{keys:?}");
        }
    }

    #[test]
    fn tls_is_the_default_and_plaintext_must_be_asked_for() {
        let files = RoleFiles { ca: "ca.pem".into(), cert: "c.pem".into(), key: "c.key".into() };
        let tls = Security::MutualTls(files);
        for ep in ["tcp/0.0.0.0:7447", "tls/10.0.0.1:7447"] {
            let r = settings("r", Role::Plant, &[ep.into()], &[], &tls);
            assert!(matches!(r, Err(ConfigError::NotTls { .. })), "{ep}");
        }
        let s = settings("r", Role::Plant, &["quic/10.0.0.1:7447".into()], &[], &tls).unwrap();
        let get = |k: &str| s.iter().find(|(x, _)| x == k).map(|(_, v)| v.clone());
        assert_eq!(get("transport/link/tls/enable_mtls"), Some(json!(true)));
        assert_eq!(get("transport/unicast/max_sessions"), Some(json!(1)));
        assert_eq!(get("scouting/gossip/enabled"), Some(json!(false)));
        assert_eq!(get("transport/link/tx/queue/size/real_time"), Some(json!(REAL_TIME_QUEUE_BATCHES)));
        assert!(get("access_control").is_some());
        let plain = Security::InsecurePlaintext;
        assert!(matches!(
            settings("r", Role::Plant, &["quic/h:1".into()], &[], &plain),
            Err(ConfigError::NotPlain { .. })
        ));
        let s = settings("r", Role::Controller, &[], &["tcp/10.0.0.1:7447".into()], &plain).unwrap();
        assert!(s.iter().all(|(k, _)| !k.starts_with("transport/link/tls") && k != "access_control"));
    }

    #[test]
    fn the_configuration_is_one_zenoh_accepts() {
        let d = std::env::temp_dir().join(format!("wmr-sec-{}", std::process::id()));
        crate::certs::make(&d, 1, &["127.0.0.1".into()]).unwrap();
        for role in [Role::Plant, Role::Controller] {
            let sec = Security::MutualTls(RoleFiles::open(&d, role).unwrap());
            let c = zenoh_config("r1", role, &["quic/127.0.0.1:0".into()], &[], &sec).expect("zenoh accepts it");
            // the queue depth is in the configuration the session opens with, not only in ours
            let depth = c.get_json("transport/link/tx/queue/size/real_time").unwrap();
            assert_eq!(depth, REAL_TIME_QUEUE_BATCHES.to_string());
        }
        let _ = std::fs::remove_dir_all(d);
    }
}
