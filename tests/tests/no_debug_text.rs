//! No output of any subcommand shows Rust's Debug text (`Some(2000)`, `None`, `Ok(..)`,
//! `State { seq: .. }`): every terminal line, JSON document and file of a run folder is written
//! for a person or a program, not dumped. Each subcommand is run on its cheapest real input,
//! its success and its failure paths both, and everything it printed or wrote is scanned.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use wmr_hil_tests::debug_text::{assert_clean_text, debug_text};
use wmr_hil_tests::odrive::*;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::BoundedChild;
use wmr_hil_tests::*;

fn check(what: &str, out: &Output) {
    assert_clean_text(&format!("{what} (stdout)"), &String::from_utf8_lossy(&out.stdout));
    assert_clean_text(&format!("{what} (stderr)"), &String::from_utf8_lossy(&out.stderr));
}

/// Every text file of a folder (JSON, CSV, TOML, text), recursively.
fn check_folder(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            check_folder(&p);
        } else if let Ok(text) = std::fs::read_to_string(&p) {
            assert_clean_text(&p.display().to_string(), &text);
        }
    }
}

fn sup(args: &[&str]) -> Output {
    supervisor().args(args).stdin(Stdio::null()).output_bounded().expect("supervisor")
}

#[test]
fn the_scanner_finds_debug_text() {
    for bad in ["measured Some(2000)", "x None y", "State { seq: 1, t_s: 0.0 }", "Err(Io)"] {
        assert!(debug_text(bad).is_some(), "{bad}");
    }
    for good in ["none", "NoneSuch", "{ \"seq\": 1 }", "a { b }", "measured 2000 ticks"] {
        assert!(debug_text(good).is_none(), "{good}");
    }
}

#[test]
fn no_subcommand_output_shows_debug_text() {
    let scn = scenario("u-shape.toml");
    let dir = temp_dir("nodebug");
    let run = dir.join("run");
    let run_s = run.display().to_string();
    let id = run_id("nodebug");
    // run: a short lockstep run, text and JSON, and its run folder
    let o = sup(&[
        "run",
        "--run-id",
        &id,
        "--scenario",
        &scn,
        "--lockstep",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        &run_s,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check("run", &o);
    check_folder(&run);
    let jid = run_id("nodebugj");
    let run2 = dir.join("run2").display().to_string();
    let o = sup(&[
        "run",
        "--run-id",
        &jid,
        "--scenario",
        &scn,
        "--lockstep",
        "--duration",
        "0.5",
        "--no-plots",
        "--json",
        "--out",
        &run2,
    ]);
    check("run --json", &o);
    // the commands that read a run folder back
    for args in [vec!["report", &run_s], vec!["export", &run_s], vec!["replay", &run_s]] {
        let o = sup(&args);
        check(args[0], &o);
    }
    check("report --json", &sup(&["report", &run_s, "--json"]));
    // in-process commands
    check("simulate", &sup(&["simulate", "--scenario", &scn, "--duration", "2"]));
    check("simulate --json", &sup(&["simulate", "--scenario", &scn, "--duration", "2", "--json"]));
    check("sweep", &sup(&["sweep", "--scenario", &scn, "--samples", "2", "--duration", "1", "--controller", "smc"]));
    // commands that find nothing to talk to, and bad input of every kind
    check("inject (no rig)", &sup(&["inject", "--run-id", &run_id("nobody"), "at=now kind=force px=1"]));
    check("inject (bad spec)", &sup(&["inject", "--run-id", &run_id("nobody"), "at=now kind=nonsense"]));
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[sim]\nstep_s = -1.0\n").unwrap();
    check("run (bad scenario)", &sup(&["run", "--scenario", &bad.display().to_string(), "--lockstep"]));
    check("report (no folder)", &sup(&["report", &dir.join("missing").display().to_string()]));
    let quick = ["--connect-timeout-ms", "200", "--scenario", &scn];
    check("conform (no plant)", &sup(&[&["conform", "--run-id", &run_id("nobody")], &quick[..]].concat()));
    // bench, as short as it goes
    let bench = dir.join("bench");
    let o =
        sup(&["bench", "--scenario", &scn, "--seconds", "1", "--rounds", "1", "--out", &bench.display().to_string()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check("bench", &o);
    check_folder(&bench);
    for id in [&id, &jid] {
        assert!(residue(id).is_empty(), "{:?}", residue(id));
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn conform_shows_no_debug_text_in_either_role() {
    let scn = scenario("u-shape.toml");
    for (role, peer) in [("plant", "plant-proc"), ("controller", "controller-proc")] {
        // conform in each role against our own peer, one phase
        let id = run_id("nodebugc");
        let c = supervisor()
            .args(["conform", "--role", role, "--run-id", &id, "--scenario", &scn, "--phase", "run"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let st = Command::new(bin_dir().join(peer))
            .args(["--run-id", &id, "--scenario", &scn])
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(st.success(), "{peer}: {st}");
        check(&format!("conform --role {role}"), &c.wait_with_output_bounded().unwrap());
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    }
}

/// drive-sim (its frame trace included: the start-up exchange in ODrive's words), drive-bridge
/// and the supervisor of an attached run that ends on a drive fault: nothing any of them prints
/// is Debug text.
#[test]
fn drive_sim_and_drive_bridge_show_no_debug_text() {
    let _serial = one_at_a_time();
    for fw in FIRMWARES {
        let id = run_id("nodebugo");
        let dir = temp_dir("nodebugo");
        let cfg = bridge_config(&dir, fw);
        let sim = Sim::start_with(&cfg, &dir.join("truth.csv"), &["at=1s axis=1 error=0x200"], &["--trace-ms", "300"]);
        let br = bridge(&id, &cfg);
        let (code, rep) = run_attached(&id, &dir, &["--duration", "2"]);
        assert_eq!(code, 7, "{fw}: {rep:#}");
        let out = br.wait_with_output_bounded().unwrap();
        check(&format!("drive-bridge {fw}"), &out);
        let seen = sim.log.clone();
        let text = format!("{seen}{}", sim.stop());
        assert!(text.contains("drive-sim: frame ") && text.contains("Set_Axis_State node 0"), "{fw}: {text}");
        assert_clean_text(&format!("drive-sim {fw}"), &text);
        check_folder(&dir.join("run"));
        assert!(residue(&id).is_empty(), "{:?}", residue(&id));
        let _ = std::fs::remove_dir_all(dir);
    }
}
