//! FMI 2.0 co-simulation both ways, with real FMUs: the paper's plant and controllers exported
//! (`supervisor fmu export`) and checked by FMPy (PyPI: its validator, and a master of its API
//! closing the loop, tick for tick equal to `simulate`); the rig importing its own FMUs in
//! lockstep (the same trace_sha256 as simulate) and in real time; the FMU plant through conform;
//! a controller built by another tool (pythonfmu) as the controller of a real-time run; FMUs
//! that cannot serve refused by name. Needs python3 with fmpy and pythonfmu (scripts/deps.sh).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

fn python_ok(module: &str) {
    let ok = Command::new("python3").args(["-c", &format!("import {module}")]).status().is_ok_and(|s| s.success());
    assert!(ok, "python3 with {module} is needed (scripts/deps.sh installs it)");
}

fn export(dir: &Path, what: &str, controller: &str) -> PathBuf {
    let out = dir.join(format!("{what}-{controller}.fmu"));
    let o = supervisor()
        .args([
            "fmu",
            "export",
            "--what",
            what,
            "--controller",
            controller,
            "--scenario",
            &scenario("u-shape.toml"),
            "--out",
        ])
        .arg(&out)
        .output_bounded()
        .unwrap();
    assert!(o.status.success(), "fmu export: {}", String::from_utf8_lossy(&o.stderr));
    out
}

fn example(f: &str) -> PathBuf {
    repo().join("examples/fmu").join(f)
}

fn python(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut c = Command::new("python3");
    for a in args {
        c.arg(a);
    }
    c.output_bounded().unwrap()
}

#[test]
fn exported_fmus_pass_fmpy_and_its_closed_loop_is_simulate_tick_for_tick() {
    python_ok("fmpy");
    let dir = temp_dir("fmu-fmpy");
    let plant = export(&dir, "plant", "fpp-nftsmc");
    for controller in ["fpp-nftsmc", "smc"] {
        let ctrl = export(&dir, "controller", controller);
        // FMPy's validator: no problem reported for either FMU
        for f in [&plant, &ctrl] {
            let v = python(&[&"-c", &"import sys; from fmpy.validation import validate_fmu; p = validate_fmu(sys.argv[1]); print(p); sys.exit(1 if p else 0)", f]);
            assert!(
                v.status.success(),
                "{}: {}{}",
                f.display(),
                String::from_utf8_lossy(&v.stdout),
                String::from_utf8_lossy(&v.stderr)
            );
        }
        let trace = dir.join(format!("fmpy-{controller}.csv"));
        let run = python(&[&example("closed_loop.py"), &plant, &ctrl, &trace]);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let sim = dir.join(format!("sim-{controller}"));
        let s = supervisor()
            .args(["simulate", "--scenario", &scenario("u-shape.toml"), "--controller", controller, "--out"])
            .arg(&sim)
            .output_bounded()
            .unwrap();
        assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
        // tolerance 0: the same code, the same step, the same order of operations
        let cmp = python(&[&example("compare.py"), &trace, &sim.join(format!("trace-{controller}.csv"))]);
        let text = String::from_utf8_lossy(&cmp.stdout);
        eprintln!("{controller}: {text}");
        assert!(cmp.status.success(), "FMPy's loop differs from simulate: {text}");
        assert!(text.contains("\"ticks\": 14000"), "{text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn rig(dir: &Path, id: &str, extra: &[&str], env: &[(&str, &str)]) -> (serde_json::Value, String) {
    let mut c = supervisor();
    c.args(["run", "--run-id", id, "--json", "--no-plots", "--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(dir.join(id))
        .args(extra);
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output_bounded().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.stdout.is_empty(), "no report: {err}");
    let rep = json_of(&out);
    assert_clean(id, &rep);
    (rep, err)
}

#[test]
fn the_rig_running_its_own_fmus_reproduces_simulate_in_lockstep_and_runs_in_real_time() {
    let dir = temp_dir("fmu-rig");
    let plant = export(&dir, "plant", "fpp-nftsmc");
    let ctrl = export(&dir, "controller", "fpp-nftsmc");
    let (p, c) = (plant.display().to_string(), ctrl.display().to_string());
    let (pm, cm) =
        (example("plant-map.toml").display().to_string(), example("controller-map.toml").display().to_string());
    let sim = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &[]);
    let fmus = ["--plant-fmu", &p, "--plant-map", &pm, "--controller-fmu", &c, "--controller-map", &cm];
    for (what, args) in [("both", &fmus[..]), ("the plant", &fmus[..4]), ("the controller", &fmus[4..])] {
        let id = run_id("fmu-ls");
        let (rep, err) = rig(&dir, &id, &[&["--lockstep"][..], args].concat(), &[]);
        assert_eq!(rep["outcome"], "passed", "{what}: {err}");
        assert_eq!(rep["trace_sha256"], sim["trace_sha256"], "{what} as FMUs in lockstep: {err}");
    }
    // real time: doStep is the plant step, timed; the controller FMU's own doStep percentiles said
    let id = run_id("fmu-rt");
    let (rep, err) = rig(&dir, &id, &[&["--rt", "--duration", "3"][..], &NO_TIMING, &fmus].concat(), &[]);
    assert_eq!(rep["outcome"], "passed", "{err}");
    // 3 s less the 1 s warm-up
    assert!(rep["timing"]["plant_step_us"]["count"].as_u64().unwrap() >= 1900, "{:#}", rep["timing"]);
    assert!(err.contains("doStep µs p50"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_fmu_plant_and_the_fmu_controller_pass_conform() {
    let dir = temp_dir("fmu-conform");
    let plant = export(&dir, "plant", "fpp-nftsmc");
    let ctrl = export(&dir, "controller", "fpp-nftsmc");
    let scn = scenario("u-shape.toml");
    let id = run_id("fmu-cp");
    let (_, v) = conform(&id, &scn, "plant", "all", &|| {
        Command::new(bin_dir().join("plant-proc"))
            .args(["--run-id", &id, "--scenario", &scn, "--fmu"])
            .arg(&plant)
            .arg("--map")
            .arg(example("plant-map.toml"))
            .spawn()
            .unwrap()
    });
    assert_eq!(conform_failures(&v), Vec::<String>::new(), "{v:#}");
    let id = run_id("fmu-cc");
    let (_, v) = conform(&id, &scn, "controller", "all", &|| {
        Command::new(bin_dir().join("controller-proc"))
            .args(["--run-id", &id, "--scenario", &scn, "--fmu"])
            .arg(&ctrl)
            .arg("--map")
            .arg(example("controller-map.toml"))
            .spawn()
            .unwrap()
    });
    assert_eq!(conform_failures(&v), Vec::<String>::new(), "{v:#}");
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let _ = std::fs::remove_dir_all(&dir);
}

/// libpython for a pythonfmu FMU loaded by a process that is not Python, and the interpreter's home.
fn python_env() -> (String, String) {
    let o = python(&[&"-c", &"import sysconfig, os, sys; print(os.path.join(sysconfig.get_config_var('LIBDIR'), sysconfig.get_config_var('LDLIBRARY'))); print(sys.prefix)"]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let mut l = text.lines();
    (l.next().unwrap_or("").to_string(), l.next().unwrap_or("").to_string())
}

#[test]
fn a_controller_fmu_built_by_pythonfmu_controls_a_real_time_run() {
    python_ok("pythonfmu");
    let dir = temp_dir("fmu-py");
    let b = Command::new("python3")
        .args(["-m", "pythonfmu", "build", "-f"])
        .arg(example("pd_controller.py"))
        .arg("--dest")
        .arg(&dir)
        .output_bounded()
        .unwrap();
    assert!(b.status.success(), "pythonfmu build: {}", String::from_utf8_lossy(&b.stderr));
    let fmu = dir.join("PdController.fmu").display().to_string();
    let map = example("pd-map.toml").display().to_string();
    let (lib, home) = python_env();
    let id = run_id("fmu-py");
    let env = [("LD_PRELOAD", lib.as_str()), ("PYTHONHOME", home.as_str())];
    let args = ["--rt", "--duration", "3", "--controller-fmu", &fmu, "--controller-map", &map];
    let (rep, err) = rig(&dir, &id, &[&args[..], &NO_TIMING].concat(), &env);
    assert_eq!(rep["outcome"], "passed", "{err}");
    assert!(err.contains("the controller is the FMU") && err.contains("doStep µs p50"), "{err}");
    assert!(err.contains("0 states left without a torque"), "{err}");
    eprintln!("{}", err.lines().filter(|l| l.contains("doStep")).collect::<Vec<_>>().join("\n"));
    eprintln!("controller compute µs: {}", rep["timing"]["controller_compute_us"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// An exported FMU rewritten (Python's zipfile): its model description edited (a regular
/// expression replaced) or its binary left out.
fn altered(src: &Path, dst: &Path, replace: (&str, &str), drop_binary: bool) {
    let script = r#"
import re, sys, zipfile
src, dst, old, new, drop = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5] == "1"
with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as b:
    for i in a.infolist():
        data = a.read(i.filename)
        if i.filename == "modelDescription.xml":
            data = re.sub(old, new, data.decode()).encode()
        if drop and i.filename.startswith("binaries/"):
            continue
        b.writestr(i, data)
"#;
    let o = python(&[&"-c", &script, &src, &dst, &replace.0, &replace.1, &if drop_binary { "1" } else { "0" }]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn fmus_that_cannot_serve_are_refused_before_the_run_naming_the_reason() {
    let dir = temp_dir("fmu-refuse");
    let plant = export(&dir, "plant", "fpp-nftsmc");
    let ctrl = export(&dir, "controller", "fpp-nftsmc");
    let bad = [
        (
            "me-only",
            ("<CoSimulation [^>]*/>", "<ModelExchange modelIdentifier=\"wmr_plant\"/>"),
            false,
            "Model Exchange only",
        ),
        ("no-binary", ("", ""), true, "binaries/linux64/wmr_plant.so is missing"),
        ("tool", ("needsExecutionTool=\"false\"", "needsExecutionTool=\"true\""), false, "needs its execution tool"),
        (
            "fixed-step",
            ("canHandleVariableCommunicationStepSize=\"true\"", "canHandleVariableCommunicationStepSize=\"false\""),
            false,
            "",
        ),
    ];
    let map = example("plant-map.toml");
    let refused = |fmu: &Path, map: &Path, says: &str| {
        let o = Command::new(bin_dir().join("plant-proc"))
            .args(["--run-id", &run_id("fmu-no"), "--scenario", &scenario("u-shape.toml"), "--fmu"])
            .arg(fmu)
            .arg("--map")
            .arg(map)
            .output_bounded()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", fmu.display());
        assert!(err.contains(says) && err.contains(&fmu.display().to_string()), "{says}: {err}");
    };
    for (name, edit, drop, says) in bad {
        let f = dir.join(format!("{name}.fmu"));
        altered(&plant, &f, edit, drop);
        if name == "fixed-step" {
            // a fixed step equal to the scenario's serves; another is refused with both steps
            let other = dir.join("fixed-other.fmu");
            altered(&f, &other, ("stepSize=\"0.001\"", "stepSize=\"0.002\""), false);
            refused(&other, &map, "its step is fixed at 0.002 s");
            continue;
        }
        refused(&f, &map, says);
    }
    // a controller FMU given as the plant: the mapping names the variable and what it needed
    refused(&ctrl, &map, "variable `tau_l_nm` is Output, the signal needs an Input");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A peer that refuses its configuration (here controller-proc, a mapping that names a
/// variable the FMU lacks) is a bad configuration: `run` exits 2 with the peer's own words, not
/// 4 ("a lost peer", which a script would retry), and `test` exits 2 too.
#[test]
fn a_bad_fmu_mapping_is_a_configuration_error_in_the_peers_words() {
    let dir = temp_dir("fbad");
    let fmu = export(&dir, "controller", "smc");
    let text = std::fs::read_to_string(example("controller-map.toml")).unwrap();
    let bad = dir.join("bad-map.toml");
    std::fs::write(&bad, text.replacen("variable = \"x_m\"", "variable = \"x_position\"", 1)).unwrap();
    let id = run_id("fbad");
    let o = supervisor()
        .args(["run", "--lockstep", "--no-plots", "--duration", "1", "--run-id", &id, "--scenario"])
        .arg(scenario("u-shape.toml"))
        .arg("--controller-fmu")
        .arg(&fmu)
        .arg("--controller-map")
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("run"))
        .output_bounded()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("controller-proc refused its configuration (exit 2)")
            && last.contains("no variable `x_position`"),
        "{err}"
    );
    assert!(residue(&id).is_empty(), "{:?}", residue(&id));
    let suite = dir.join("s.toml");
    let case = format!(
        "[suite]\nname = \"f\"\nmodes = [\"lockstep\"]\n[[case]]\nname = \"c\"\nscenario = \"{}\"\nduration_s = 1.0\n\
         args = [\"--controller-fmu\", \"{}\", \"--controller-map\", \"{}\"]\n[[case.expect]]\noutcome = \"passed\"\n",
        scenario("u-shape.toml"),
        fmu.display(),
        bad.display()
    );
    std::fs::write(&suite, case).unwrap();
    let o = supervisor().arg("test").arg(&suite).arg("--out").arg(dir.join("suite")).output_bounded().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("configuration refused (exit 2)") && out.contains("x_position"), "{out}");
    let _ = std::fs::remove_dir_all(dir);
}
