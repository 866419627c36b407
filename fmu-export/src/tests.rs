//! The models against `common::sim` (the plant and a controller wired as a master would, every
//! tick equal to simulate's sample), the controller's one-step-per-sample rule when an input
//! changes after its torque was read, the grid of communication points, the refusals, the
//! resource URI, and the C API driven through its own symbols like a master does.

use crate::model::{next_time, what_of, ControllerModel, PlantModel, What};
use common::control::ControllerKind;
use common::scenario::Scenario;

fn scenario() -> Scenario {
    let text = include_str!("../../scenarios/u-shape.toml");
    let mut s = Scenario::from_toml(text, "u-shape.toml").unwrap();
    s.sim.duration_s = 0.5;
    s
}

/// The loop of examples/fmu/closed_loop.py, in Rust: every sample equal to simulate's.
#[test]
fn plant_and_controller_wired_as_a_master_wires_them_are_simulate_bit_for_bit() {
    let scn = scenario();
    for kind in [ControllerKind::FppNftsmc, ControllerKind::Smc] {
        let sim = common::sim::simulate(&scn, kind, scn.initial.pose);
        let mut p = PlantModel::new(scn.clone(), [2.0, 8.0]);
        let mut c = ControllerModel::new(&scn, kind);
        p.start(0.0);
        c.start(0.0);
        let h = scn.sim.step_s;
        for (k, s) in sim.samples.iter().enumerate() {
            let t = common::plant::tick_time(k as u64, h);
            let y: Vec<f64> = [0, 1, 5, 6, 2, 7, 8, 9, 10, 11, 12].iter().map(|vr| p.get(*vr).unwrap()).collect();
            for (i, v) in y.iter().enumerate() {
                c.set(i as u32, *v).unwrap();
            }
            let tau = [c.get(20).unwrap(), c.get(21).unwrap()];
            p.set(20, tau[0]).unwrap();
            p.set(21, tau[1]).unwrap();
            let z: Vec<f64> = (0..5).map(|vr| p.get(vr).unwrap()).collect();
            c.step(t, h).unwrap();
            p.step(t, h).unwrap();
            assert_eq!(z, s.z.to_vec(), "{kind:?} state at tick {k}");
            assert_eq!([p.get(13).unwrap(), p.get(14).unwrap()], s.tau_wheel_nm, "{kind:?} torque at tick {k}");
            assert_eq!([y[5], y[6]], s.xd_m, "{kind:?} reference at tick {k}");
        }
    }
}

#[test]
fn an_input_changed_after_its_torque_was_read_is_judged_again_from_the_state_before() {
    let scn = scenario();
    let mut a = ControllerModel::new(&scn, ControllerKind::FppNftsmc);
    let mut b = ControllerModel::new(&scn, ControllerKind::FppNftsmc);
    let inputs = [1.1, 1.1, 0.0, 0.0, 0.0, 1.0, 1.0, 0.1, 0.0, 0.0, 0.0];
    for (i, v) in inputs.iter().enumerate() {
        a.set(i as u32, *v).unwrap();
        b.set(i as u32, if i == 0 { 1.3 } else { *v }).unwrap();
    }
    // a reads its torque with x = 1.3 first, then is told x = 1.1: the same as b told 1.1 at once
    let _ = b.get(20).unwrap();
    b.set(0, 1.1).unwrap();
    for m in [&mut a, &mut b] {
        m.step(0.0, 0.001).unwrap();
    }
    assert_eq!(a.get(20).unwrap(), b.get(20).unwrap());
    assert_eq!(a.get(23).unwrap(), b.get(23).unwrap());
}

#[test]
fn communication_points_stay_on_the_simulators_grid() {
    let h = 0.001;
    let mut t = 0.0;
    for k in 1..20_000u64 {
        t = next_time(t, h, h);
        assert_eq!(t, common::plant::tick_time(k, h), "k = {k}");
    }
    // another step than the scenario's: plain t + h
    assert_eq!(next_time(0.3, 0.002, h), 0.3 + 0.002);
}

#[test]
fn refusals_name_the_reference_and_the_step() {
    let scn = scenario();
    let mut p = PlantModel::new(scn.clone(), [2.0, 8.0]);
    assert!(p.get(99).unwrap_err().contains("99"));
    assert!(p.set(0, 1.0).unwrap_err().contains("not an input"));
    assert!(p.step(0.0, 0.0).unwrap_err().contains("positive step"));
    assert!(p.step(0.0, f64::NAN).is_err());
    let mut c = ControllerModel::new(&scn, ControllerKind::Smc);
    assert!(c.set(20, 1.0).is_err(), "an output is not set");
    assert!(what_of("what = \"robot\"").unwrap_err().contains("expected \"plant\" or \"controller\""));
    assert!(what_of("what = \"plant\"").unwrap_err().contains("brake_decel_mps2"), "a plant needs its braking limits");
    assert!(what_of("what = \"controller\"\ncontroller = \"pid\"").is_err());
    assert_eq!(what_of("what = \"controller\"\ncontroller = \"smc\"").unwrap(), What::Controller(ControllerKind::Smc));
}

/// With the brake engaged the plant brakes to rest as plant-proc's own plant does (no torque).
#[test]
fn the_brake_input_brings_the_robot_to_rest() {
    let scn = scenario();
    let mut p = PlantModel::new(scn.clone(), [2.0, 8.0]);
    p.start(0.0);
    p.set(20, 3.0).unwrap();
    p.set(21, 3.0).unwrap();
    for k in 0..300 {
        p.step(k as f64 * 0.001, 0.001).unwrap();
    }
    let u0 = p.get(3).unwrap();
    assert!(u0 > 0.05, "moving");
    p.set(22, 1.0).unwrap();
    let mut k = 300;
    while p.get(3).unwrap() != 0.0 || p.get(4).unwrap() != 0.0 {
        p.step(k as f64 * 0.001, 0.001).unwrap();
        k += 1;
        assert!(k < 300 + 10_000, "at rest within 10 s (from u = {u0} m/s)");
    }
    assert_eq!([p.get(13).unwrap(), p.get(14).unwrap()], [0.0, 0.0], "no drive torque while braking");
}

#[test]
fn the_resource_uri_is_a_path() {
    use crate::api::resource_dir;
    assert_eq!(resource_dir("file:///tmp/a%20b/resources").unwrap(), std::path::Path::new("/tmp/a b/resources"));
    assert_eq!(resource_dir("file:/tmp/x").unwrap(), std::path::Path::new("/tmp/x"));
    assert_eq!(resource_dir("file://localhost/tmp/x").unwrap(), std::path::Path::new("/tmp/x"));
    assert!(resource_dir("http://x/y").is_none());
    assert_eq!(resource_dir("file:///a%2").unwrap(), std::path::Path::new("/a%2"), "a cut escape is kept as written");
}

/// The C API as a master calls it: instantiate from a resources folder, a bad reference and a
/// call out of phase refused (never a crash), a step, the free.
#[test]
fn the_c_api_refuses_what_it_cannot_serve_and_steps_what_it_can() {
    use crate::api::*;
    let dir = std::env::temp_dir().join(format!("wmr-fmu-api-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("wmr.toml"), "what = \"plant\"\nbrake_decel_mps2 = 2.0\nbrake_alpha_radps2 = 8.0\n")
        .unwrap();
    std::fs::write(dir.join("scenario.toml"), include_str!("../../scenarios/u-shape.toml")).unwrap();
    let uri = std::ffi::CString::new(format!("file://{}", dir.display())).unwrap();
    unsafe {
        let me = fmi2Instantiate(c"p".as_ptr(), 0, c"".as_ptr(), uri.as_ptr(), std::ptr::null(), 0, 0);
        assert!(me.is_null(), "model exchange is refused");
        let c = fmi2Instantiate(c"p".as_ptr(), 1, c"".as_ptr(), uri.as_ptr(), std::ptr::null(), 0, 0);
        assert!(!c.is_null());
        assert_eq!(fmi2DoStep(c, 0.0, 0.001, 1), ERROR, "not initialised yet");
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi2EnterInitializationMode(c), OK);
        assert_eq!(fmi2ExitInitializationMode(c), OK);
        let vr = [20u32, 21];
        assert_eq!(fmi2SetReal(c, vr.as_ptr(), 2, [1.0, 1.0].as_ptr()), OK);
        assert_eq!(fmi2SetReal(c, vr.as_ptr(), 1, [f64::NAN].as_ptr()), ERROR, "NaN refused");
        assert_eq!(fmi2SetReal(c, [30u32].as_ptr(), 1, [0.0].as_ptr()), ERROR, "a fixed parameter after init");
        assert_eq!(fmi2DoStep(c, 0.0, 0.001, 1), OK);
        let mut out = [0.0f64; 2];
        assert_eq!(fmi2GetReal(c, [3u32, 13].as_ptr(), 2, out.as_mut_ptr()), OK);
        assert!(out[0] > 0.0 && out[1] == 1.0, "{out:?}");
        assert_eq!(fmi2GetReal(c, [77u32].as_ptr(), 1, out.as_mut_ptr()), ERROR);
        assert_eq!(fmi2GetReal(c, std::ptr::null(), 1, out.as_mut_ptr()), ERROR, "a null array");
        assert_eq!(fmi2GetFMUstate(c, std::ptr::null_mut()), ERROR);
        assert_eq!(fmi2Terminate(c), OK);
        fmi2FreeInstance(c);
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.001, 1), ERROR, "a null component");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
