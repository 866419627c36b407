//! The load-time checks and the mapping on hand-made model descriptions: what serves, and every
//! refusal with the name it gives.

use crate::mapping::{resolve, Role};
use crate::*;

fn var(name: &str, vr: u32, causality: Causality) -> Variable {
    Variable { name: name.into(), vr, causality, real: true, tunable: false }
}

fn plant_description() -> Description {
    let mut variables: Vec<Variable> = ["x", "y", "th", "u", "r", "vx", "vy"]
        .iter()
        .enumerate()
        .map(|(i, n)| var(n, i as u32, Causality::Output))
        .collect();
    variables.push(var("tl", 20, Causality::Input));
    variables.push(var("tr", 21, Causality::Input));
    variables.push(var("x0", 30, Causality::Parameter));
    variables.push(Variable { real: false, ..var("mode", 40, Causality::Output) });
    variables.push(var("extra_out", 41, Causality::Output));
    Description {
        fmi_version: "2.0".into(),
        model_name: "m".into(),
        cs_model_identifier: Some("m".into()),
        needs_execution_tool: false,
        can_handle_variable_step: false,
        default_step_s: Some(0.001),
        variables,
    }
}

const PLANT_MAP: &str = r#"
[fmu]
role = "plant"
[[map]]
signal = "tau_l_nm"
variable = "tl"
factor = 0.5
[[map]]
signal = "tau_r_nm"
variable = "tr"
factor = 0.5
[[map]]
signal = "x_m"
variable = "x"
[[map]]
signal = "y_m"
variable = "y"
[[map]]
signal = "theta_rad"
variable = "th"
factor = 0.017453292519943295
[[map]]
signal = "xdot_mps"
variable = "vx"
[[map]]
signal = "ydot_mps"
variable = "vy"
[[map]]
signal = "u_mps"
variable = "u"
[[map]]
signal = "r_radps"
variable = "r"
offset = 0.25
[parameters]
x0 = 1.5
"#;

#[test]
fn a_plant_mapping_resolves_with_its_factors_and_parameters() {
    let m = resolve(PLANT_MAP, &plant_description()).unwrap();
    assert_eq!(m.role, Role::Plant);
    let th = m.link("theta_rad").unwrap();
    assert!((th.from_fmu(180.0) - std::f64::consts::PI).abs() < 1e-15, "degrees to radians");
    let r = m.link("r_radps").unwrap();
    assert_eq!((r.from_fmu(1.0), r.to_fmu_value(1.25)), (1.25, 1.0), "the offset both ways");
    let tl = m.link("tau_l_nm").unwrap();
    assert!(tl.to_fmu && tl.to_fmu_value(2.0) == 4.0, "a wheel torque before a 1:2 gearbox");
    assert_eq!(m.parameters, vec![(30, 1.5)]);
    assert_eq!(m.unmapped, vec!["mode".to_string(), "extra_out".to_string()]);
    let posed = PLANT_MAP.replacen("role = \"plant\"", "role = \"plant\"\npose = [\"x0\", \"x0\", \"x0\"]", 1);
    assert_eq!(resolve(&posed, &plant_description()).unwrap().pose_vr, Some([30, 30, 30]));
    let bad = PLANT_MAP.replacen("role = \"plant\"", "role = \"plant\"\npose = [\"x0\", \"x\", \"x0\"]", 1);
    assert!(resolve(&bad, &plant_description()).unwrap_err().contains("fmu.pose[1]"));
}

fn refusal(map: &str, d: &Description) -> String {
    resolve(map, d).unwrap_err()
}

#[test]
fn every_mapping_refusal_names_what_is_wrong() {
    let d = plant_description();
    let cases: &[(&str, &str, &str)] = &[
        ("variable = \"x\"", "variable = \"nope\"", "no variable `nope`"),
        ("signal = \"u_mps\"", "signal = \"z_m\"", "not a signal of a Plant"),
        ("signal = \"y_m\"\nvariable = \"y\"", "signal = \"y_m\"\nvariable = \"x\"", "carries another signal"),
        ("factor = 0.017453292519943295", "factor = 0.0", "non-zero factor"),
        ("[parameters]\nx0 = 1.5", "[parameters]\nx = 1.5", "not a Real parameter"),
        ("[parameters]\nx0 = 1.5", "[parameters]\nnone = 1.5", "no variable `none`"),
        ("role = \"plant\"", "role = \"plant\"\nunmapped = \"refuse\"", "are not mapped"),
        ("role = \"plant\"", "role = \"robot\"", "unknown variant"),
        ("variable = \"vy\"", "variable = \"mode\"", "not a Real"),
    ];
    for (from, to, says) in cases {
        assert!(PLANT_MAP.contains(from), "{from}");
        let e = refusal(&PLANT_MAP.replacen(from, to, 1), &d);
        assert!(e.contains(says), "{to}: {e}");
    }
    // an input mapped to an output, and a required signal left out
    let e = refusal(&PLANT_MAP.replacen("variable = \"tl\"", "variable = \"extra_out\"", 1), &d);
    assert!(e.contains("is Output, the signal needs an Input"), "{e}");
    let without_u = PLANT_MAP.replacen("[[map]]\nsignal = \"u_mps\"\nvariable = \"u\"\n", "", 1);
    assert!(refusal(&without_u, &d).contains("signal `u_mps` is required"));
    let twice =
        PLANT_MAP.replacen("[parameters]", "[[map]]\nsignal = \"x_m\"\nvariable = \"extra_out\"\n[parameters]", 1);
    assert!(refusal(&twice, &d).contains("mapped twice"));
}

#[test]
fn the_execution_tool_is_provided_only_in_so_many_words() {
    use crate::mapping::execution_tool_provided;
    assert_eq!(execution_tool_provided(PLANT_MAP), Ok(false));
    let yes = PLANT_MAP.replacen("role = \"plant\"", "role = \"plant\"\nexecution_tool = \"provided\"", 1);
    assert_eq!(execution_tool_provided(&yes), Ok(true));
    let what = PLANT_MAP.replacen("role = \"plant\"", "role = \"plant\"\nexecution_tool = \"python\"", 1);
    assert!(execution_tool_provided(&what).unwrap_err().contains("expected \"provided\""));
}

#[test]
fn a_controller_needs_only_its_torques_mapped() {
    let d = Description {
        variables: vec![
            var("e", 0, Causality::Input),
            var("tl", 1, Causality::Output),
            var("tr", 2, Causality::Output),
        ],
        ..plant_description()
    };
    let map = "[fmu]\nrole = \"controller\"\n[[map]]\nsignal = \"tau_l_nm\"\nvariable = \"tl\"\n[[map]]\nsignal = \"tau_r_nm\"\nvariable = \"tr\"\n[[map]]\nsignal = \"x_m\"\nvariable = \"e\"\n";
    let m = resolve(map, &d).unwrap();
    assert!(m.link("x_m").unwrap().to_fmu);
    let e = refusal(
        &map.replace("signal = \"tau_r_nm\"\nvariable = \"tr\"\n", "signal = \"sigma_x\"\nvariable = \"tr\"\n"),
        &d,
    );
    assert!(e.contains("`tau_r_nm` is required"), "{e}");
}

#[test]
fn an_fmu_that_cannot_serve_is_refused_at_load_with_the_reason() {
    let ok = plant_description();
    assert_eq!(check(&ok, 0.001, true, false), Ok(()));
    let me_only = Description { cs_model_identifier: None, ..ok.clone() };
    assert!(check(&me_only, 0.001, true, false).unwrap_err().contains("Model Exchange only"));
    let tool = Description { needs_execution_tool: true, ..ok.clone() };
    assert!(check(&tool, 0.001, true, false).unwrap_err().contains("needs its execution tool"));
    assert_eq!(check(&tool, 0.001, true, true), Ok(()), "the mapping says the tool is there");
    assert!(check(&ok, 0.001, false, false).unwrap_err().contains("binaries/linux64/m.so is missing"));
    assert!(check(&ok, 0.002, true, false).unwrap_err().contains("fixed at 0.001 s"));
    let variable = Description { can_handle_variable_step: true, ..ok.clone() };
    assert_eq!(check(&variable, 0.002, true, false), Ok(()), "a variable step takes the scenario's");
    let fmi3 = Description { fmi_version: "3.0".into(), ..ok };
    assert!(check(&fmi3, 0.001, true, false).unwrap_err().contains("FMI 3.0"));
}
