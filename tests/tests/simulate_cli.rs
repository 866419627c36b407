//! `supervisor simulate` and `sweep` as a user runs them: the real binary, real scenario files.

use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

#[test]
fn simulate_is_deterministic_and_complete() {
    let scn = scenario("u-shape.toml");
    let a = simulate(&scn, "all", &[]);
    let b = simulate(&scn, "all", &[]);
    let (a, b) = (a.as_array().expect("array for all"), b.as_array().expect("array"));
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["trace_sha256"], y["trace_sha256"], "two runs of {} differ", x["controller"]);
        for key in [
            "controller",
            "scenario",
            "initial",
            "settling_time_s_10mm",
            "settling_time_s_2mm",
            "rms_error_m_after_1s",
            "max_error_m_after_3s",
            "max_error_to_bound_ratio",
            "torque_total_variation_after_1s",
            "peak_torque_nm",
            "clamp_events",
            "saturation_events",
            "final_state",
            "trace_sha256",
        ] {
            assert!(x.get(key).is_some(), "key {key} missing");
        }
    }
    // the four controllers are different laws: four different traces
    let mut hashes: Vec<_> = a.iter().map(|x| x["trace_sha256"].as_str().unwrap().to_string()).collect();
    hashes.sort();
    hashes.dedup();
    assert_eq!(hashes.len(), 4);
}

#[test]
fn initial_override_changes_the_run_and_is_checked_against_the_ppf() {
    let scn = scenario("u-shape.toml");
    let a = simulate(&scn, "fpp-nftsmc", &[]);
    let b = simulate(&scn, "fpp-nftsmc", &["--initial", "1.4,1.4,0"]);
    assert_eq!(b["initial"], serde_json::json!([1.4, 1.4, 0.0]));
    assert_ne!(a["trace_sha256"], b["trace_sha256"]);
    // p0 = 0.5 m: an initial error of 0.6 m is outside the funnel's domain
    let out = supervisor().args(["simulate", "--scenario", &scn, "--initial", "1.6,1.0,0"]).output_bounded().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("initial.pose") && err.contains("p0_m"), "{err}");
}

#[test]
fn bad_scenario_names_file_key_and_range() {
    let dir = temp_dir("badscn");
    let text = std::fs::read_to_string(scenario("u-shape.toml")).unwrap().replace("alpha3 = 0.6", "alpha3 = 1.6");
    let f = dir.join("bad.toml");
    std::fs::write(&f, text).unwrap();
    let out = supervisor().args(["simulate", "--scenario", f.to_str().unwrap()]).output_bounded().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("controller.fpp_nftsmc.alpha3") && err.contains("< 1"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn out_writes_trace_csv_and_plots() {
    let dir = simulate_smc_out("out");
    let csv = std::fs::read_to_string(dir.join("trace-smc.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), "t,x_d,y_d,X,Y,theta,u,r,e_X,e_Y,tau_L,tau_R,tau_u,tau_r,sigma_X,sigma_Y,P");
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 2000);
    for r in &rows {
        // internal consistency of each row: e = X − x_d, τ_u = τ_L + τ_R, τ_r = τ_L − τ_R
        assert!((r[8] - (r[3] - r[1])).abs() < 1e-12 && (r[9] - (r[4] - r[2])).abs() < 1e-12);
        assert!((r[12] - (r[10] + r[11])).abs() < 1e-9 && (r[13] - (r[10] - r[11])).abs() < 1e-9);
    }
    for p in ["trajectory-smc.png", "errors-smc.png", "torques-smc.png", "sigma-smc.png"] {
        let bytes = std::fs::read(dir.join(p)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{p} is not a PNG");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn sweep_reports_every_pose_and_flags_those_outside_the_ppf() {
    let out = supervisor()
        .args([
            "sweep",
            "--scenario",
            &scenario("u-shape.toml"),
            "--samples",
            "8",
            "--box",
            "x=0.3..1.7,y=0.9..1.1,theta=0..0",
            "--seed",
            "7",
            "--controller",
            "fpp-nftsmc",
            "--json",
            "--duration",
            "3",
        ])
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j = json_of(&out);
    let outside = j["outside_ppf_domain"].as_array().unwrap();
    // every reported outside pose really has |e_X| >= p0 = 0.5 (start at x = 1)
    for p in outside {
        assert!((p[0].as_f64().unwrap() - 1.0).abs() >= 0.5 || (p[1].as_f64().unwrap() - 1.0).abs() >= 0.5);
    }
    let inside = j["inside_ppf_domain"].as_u64().unwrap() as usize;
    assert_eq!(inside + outside.len(), 8, "every pose is either simulated or reported outside");
    let c = &j["controllers"][0];
    let never = c["settling_time_s_2mm"]["never_settled"].as_u64().unwrap() as usize;
    assert!(never <= inside);
    // reproducible with the same seed
    let again = supervisor()
        .args([
            "sweep",
            "--scenario",
            &scenario("u-shape.toml"),
            "--samples",
            "8",
            "--box",
            "x=0.3..1.7,y=0.9..1.1,theta=0..0",
        ])
        .args(["--seed", "7", "--controller", "fpp-nftsmc", "--json", "--duration", "3"])
        .output_bounded()
        .unwrap();
    assert_eq!(json_of(&again)["outside_ppf_domain"], j["outside_ppf_domain"]);
}

/// Each malformed injection — on the command line or as a scenario's [[inject]] entry — is
/// rejected with exit code 2, naming the bad field.
#[test]
fn malformed_injections_are_rejected_naming_the_field() {
    let scn = scenario("u-shape.toml");
    for (spec, field) in [
        ("at=1s kind=force px=abc", "px"),
        ("kind=force", "at"),
        ("at=1s kind=wobble", "kind"),
        ("at=1s kind=force for=-1s", "for"),
    ] {
        let out = supervisor().args(["simulate", "--scenario", &scn, "--inject", spec]).output_bounded().unwrap();
        assert_eq!(out.status.code(), Some(2), "{spec}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field), "`{spec}`: {err}");
    }
    let dir = temp_dir("inj");
    let base = std::fs::read_to_string(&scn).unwrap();
    for (entry, field) in [
        ("[[inject]]\nkind = \"force\"\npx_n = 3.0\n", "at_s"),
        ("[[inject]]\nat_s = 1.0\nkind = \"shove\"\n", "shove"),
        ("[[inject]]\nat_s = 1.0\nkind = \"force\"\npx = 3.0\n", "px"),
        ("[[inject]]\nat_s = 1.0\nkind = \"force\"\nfor_s = 0.0\n", "inject[0].for_s"),
        ("[[inject]]\nat_s = 1.0\nkind = \"stall\"\n", "inject[0].for_s"),
    ] {
        let f = dir.join("inj.toml");
        std::fs::write(&f, format!("{base}\n{entry}")).unwrap();
        let out = supervisor().args(["simulate", "--scenario", f.to_str().unwrap()]).output_bounded().unwrap();
        assert_eq!(out.status.code(), Some(2), "{entry}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field) && err.contains("inj.toml"), "{entry}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn simulate_refuses_rig_faults() {
    let out = supervisor()
        .args(["simulate", "--scenario", &scenario("u-shape.toml"), "--inject", "at=1s kind=kill"])
        .output_bounded()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("supervisor run"));
}

/// The scenario-format document shows the shipped files as they are.
#[test]
fn scenario_doc_embeds_the_shipped_scenarios() {
    let doc = std::fs::read_to_string(repo().join("docs/scenario-format.md")).unwrap();
    for f in ["u-shape.toml", "line.toml"] {
        let text = std::fs::read_to_string(scenario(f)).unwrap();
        assert!(doc.contains(&text), "docs/scenario-format.md does not contain the current {f}");
    }
}

/// A sweep split into shards and merged gives the very table of the single run (JSON equal),
/// and a merge with a shard missing or given twice is refused with exit 2 naming it.
#[test]
fn sweep_shards_merge_into_the_single_run_table() {
    let dir = temp_dir("sweep-shards");
    let common_args = |cmd: &mut std::process::Command| {
        cmd.args(["sweep", "--scenario", &scenario("u-shape.toml"), "--samples", "11", "--seed", "3"]).args([
            "--box",
            "x=0.4..1.6,y=0.6..1.4",
            "--duration",
            "2",
        ]);
    };
    let mut single = supervisor();
    common_args(&mut single);
    let single = single.arg("--json").output_bounded().unwrap();
    assert!(single.status.success(), "{}", String::from_utf8_lossy(&single.stderr));
    let mut files = Vec::new();
    for i in 0..3 {
        let mut cmd = supervisor();
        common_args(&mut cmd);
        let out = cmd.args(["--shard", &format!("{i}/3")]).output_bounded().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let f = dir.join(format!("shard{i}.json"));
        std::fs::write(&f, &out.stdout).unwrap();
        files.push(f.display().to_string());
    }
    let merged = supervisor().arg("sweep-merge").args(&files).arg("--json").output_bounded().unwrap();
    assert!(merged.status.success(), "{}", String::from_utf8_lossy(&merged.stderr));
    let (a, b) = (json_of(&single), json_of(&merged));
    assert_eq!(a, b, "merged shards differ from the single run");
    assert!(
        a["outside_ppf_domain"].as_array().unwrap().len() + a["inside_ppf_domain"].as_u64().unwrap() as usize == 11
    );
    // the text table prints poses as numbers
    let mut text = supervisor();
    common_args(&mut text);
    let text = String::from_utf8(text.output_bounded().unwrap().stdout).unwrap();
    assert!(!text.contains("Some("), "{text}");
    for (args, what) in
        [(vec![&files[0], &files[2]], "shard 1/3 is missing"), (vec![&files[0], &files[0], &files[1]], "given twice")]
    {
        let out = supervisor().arg("sweep-merge").args(args).output_bounded().unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(what), "{err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// WMR_LOG is a tracing target filter: a value that is none is said so on stderr (naming the
/// variable and the value), and the command still runs with warnings logged.
#[test]
fn a_wmr_log_that_is_no_filter_is_named_and_the_command_runs() {
    let out = supervisor()
        .env("WMR_LOG", "iceoryx2=loud")
        .args(["simulate", "--scenario", &scenario("u-shape.toml"), "--duration", "0.2", "--json"])
        .output_bounded()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("WMR_LOG=\"iceoryx2=loud\" is not a filter"), "{err}");
    assert!(json_of(&out)["trace_sha256"].is_string());
    let good = supervisor()
        .env("WMR_LOG", "info,iceoryx2=debug")
        .args(["simulate", "--scenario", &scenario("u-shape.toml"), "--duration", "0.2", "--json"])
        .output_bounded()
        .unwrap();
    assert!(good.status.success() && !String::from_utf8_lossy(&good.stderr).contains("WMR_LOG"));
}
