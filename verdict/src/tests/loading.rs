//! A suite is checked against the catalogue when it is loaded: every typo a problem naming the
//! key and the nearest known name, keys that do not apply refused, colliding slugs refused, and
//! every problem of a file reported at once, each once.

use super::*;

fn problems(expect: &str) -> Vec<Problem> {
    let text = format!("{HEAD}[[case.expect]]\n{expect}\n");
    match parse(&text, Path::new("/suites/t.toml")) {
        Ok(_) => Vec::new(),
        Err(e) => e.problems(),
    }
}

fn one(expect: &str) -> String {
    let p = problems(expect);
    assert_eq!(p.len(), 1, "{p:?}");
    p[0].to_string()
}

#[test]
fn typos_in_topic_field_event_anchor_metric_and_outcome_are_refused_with_the_nearest_name() {
    let m = one("signal = \"/wmr/trackng.e_norm_m\"\nalways = { max = 1 }");
    assert!(m.contains("expect[0].signal") && m.contains("did you mean `/wmr/tracking.e_norm_m`"), "{m}");
    let m = one("signal = \"/wmr/tracking.e_nrm_m\"\nalways = { max = 1 }");
    assert!(m.contains("a field of that topic") && m.contains("`/wmr/tracking.e_norm_m`"), "{m}");
    let m = one("event = \"safe_stop_snt\"\nafter = \"stall\"\nwithin_ms = 10");
    assert!(m.contains("expect[0].event") && m.contains("did you mean `safe_stop_sent`"), "{m}");
    let m = one("event = \"safe_stop_sent\"\nafter = \"stal\"\nwithin_ms = 10");
    assert!(m.contains("expect[0].after") && m.contains("did you mean `stall`"), "{m}");
    let m = one("metric = \"settling_time_s_2m\"\nmax = 1");
    assert!(m.contains("expect[0].metric") && m.contains("did you mean `settling_time_s_2mm`"), "{m}");
    let m = one("metric = \"peak_torque\"\nmax = 8");
    assert!(m.contains("did you mean `peak_torque_nm`"), "{m}");
    let m = one("outcome = \"pased\"");
    assert!(m.contains("did you mean `passed`"), "{m}");
}

#[test]
fn anchors_that_cannot_be_are_refused() {
    let m = one("event = \"stop\"\nafter = \"t=soon\"\nwithin_ms = 10");
    assert!(m.contains("t=SECONDS"), "{m}");
    let m = one("event = \"stop\"\nafter = \"miss:0\"\nwithin_ms = 10");
    assert!(m.contains("≥ 1"), "{m}");
    let m = one("event = \"stop\"\nafter = \"injection:2\"\nwithin_ms = 10");
    assert!(m.contains("injection:1 … injection:1"), "{m}");
    let m = one("signal = \"/wmr/state.u_mps\"\nalways = { max = 1 }\nwindow = { after = \"kil\" }");
    assert!(m.contains("window.after") && m.contains("`kill`"), "{m}");
    let m = one("event = \"stop\"\nafter = \"stall:2\"\nwithin_ms = 10\neach = true");
    assert!(m.contains("expect[0].each"), "{m}");
}

#[test]
fn keys_that_do_not_apply_to_a_kind_are_refused() {
    let m = one("event = \"stop\"\nafter = \"stall\"\nwithin_ms = 10\nmax = 3");
    assert!(m.contains("expect[0].max") && m.contains("no `max` on a event criterion"), "{m}");
    let m = one("metric = \"peak_torque_nm\"\nmax = 3\nwindow_s = [1.0, 2.0]");
    assert!(m.contains("expect[0].window_s"), "{m}");
    let m = one("outcome = \"passed\"\nunit = \"s\"");
    assert!(m.contains("expect[0].unit"), "{m}");
}

#[test]
fn every_problem_of_a_file_is_reported_at_once_and_each_once() {
    let text = format!(
        "{HEAD}[[case.expect]]\nmetric = \"peak_torque\"\nmax = 1\n[[case.expect]]\nevent = \"stp\"\nafter = \"stall\"\nwithin_ms = 5\n\
         [[case]]\nname = \"d\"\nscenario = \"x.toml\"\ncontroller = \"pid\"\n[[case.expect]]\noutcome = \"passed\"\n"
    );
    let e = parse(&text, Path::new("/suites/t.toml")).unwrap_err();
    let p = e.problems();
    assert_eq!(p.len(), 3, "{p:?}");
    let keys: Vec<&str> = p.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(keys, ["case[0].expect[0].metric", "case[0].expect[1].event", "case[1].controller"]);
    let text = e.to_string();
    assert!(text.starts_with("/suites/t.toml: 3 problems:"), "{text}");
    assert_eq!(text.matches("case[1].controller").count(), 1, "{text}");
}

#[test]
fn cases_whose_folders_would_collide_are_refused() {
    let text = "[suite]\nname = \"s\"\n[[case]]\nname = \"Settles (1.1)\"\nscenario = \"x.toml\"\n[[case.expect]]\noutcome = \"passed\"\n\
                [[case]]\nname = \"settles 1-1\"\nscenario = \"x.toml\"\n[[case.expect]]\noutcome = \"passed\"\n";
    let p = parse(text, Path::new("t.toml")).unwrap_err().problems();
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(p[0].key == "case[1].name" && p[0].range.contains("settles-1-1"), "{p:?}");
}

#[test]
fn a_criterion_id_is_given_or_made_from_what_it_looks_at_never_its_bound() {
    let a = expect_of("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.002 }\nwindow_s = [1.0, 3.0]");
    let b = expect_of("signal = \"/wmr/tracking.e_norm_m\"\nalways = { max = 0.001 }\nwindow_s = [1.0, 3.0]");
    assert_eq!(a.id, b.id);
    assert_eq!(a.id, "signal:/wmr/tracking.e_norm_m:always:[1,3]");
    assert_eq!(expect_of("metric = \"peak_torque_nm\"\nmax = 8").id, "metric:peak_torque_nm");
    assert_eq!(expect_of("metric = \"peak_torque_nm\"\nmax = 8\nid = \"torque\"").id, "torque");
    // two criteria on one metric need ids of their own
    let text = format!("{HEAD}[[case.expect]]\nmetric = \"peak_torque_nm\"\nmax = 8\n[[case.expect]]\nmetric = \"peak_torque_nm\"\nmin = 1\n");
    let p = parse(&text, Path::new("t.toml")).unwrap_err().problems();
    assert!(p.len() == 1 && p[0].key == "case[0].expect[1].id", "{p:?}");
}
