//! The online analysis against the batch definition it replaced: a whole run held by tick, the
//! trace built from it, `metrics::compute` and `trace_sha256` over the whole trace, and the
//! miss, safe-stop and injection-window counts as loops over the held states. Any arrival order
//! the tick join accepts must give the same figures, bit for bit.

use super::*;
use crate::run::join::TickJoin;
use crate::run::join::JOIN_LAG;
use common::inject::Inject;
use proptest::prelude::*;

const H: u64 = 1_000_000;

fn scenario(n: u64) -> Scenario {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/u-shape.toml");
    let mut s = Scenario::load(&p).expect("u-shape");
    s.sim.duration_s = n as f64 * 1e-3;
    s.inject = vec![
        Inject::parse("at=0.02 kind=force px=5 for=0.05").expect("valid"),
        Inject::parse("at=0.1 kind=drop count=3").expect("valid"),
    ];
    s
}

fn state(k: u64, flags: u32, x: f64) -> State {
    State {
        seq: k,
        t_nominal_ns: 1_000 + k * H,
        t_wake_ns: 1_000 + k * H + (k * 7919) % 50_000,
        t_publish_ns: 2_000 + k * H + (k * 7919) % 50_000,
        t_s: k as f64 * 1e-3,
        x_m: x,
        y_m: -x * 0.5,
        theta_rad: 0.1 * x,
        u_mps: x * 2.0,
        r_radps: -x,
        prev_applied_wheel_nm: [x * 3.0, -x],
        prev_step_ns: 1_000 + k % 17,
        flags,
        ..Default::default()
    }
}

fn torque(s: &State) -> Torque {
    Torque {
        seq: s.seq,
        tau_l_nm: s.x_m,
        tau_r_nm: s.y_m,
        t_receive_ns: s.t_publish_ns + 3_000,
        t_send_ns: s.t_publish_ns + 3_000 + s.seq % 11 * 100,
        sigma: [s.x_m * 0.1, s.y_m * 0.1],
        flags: if s.seq.is_multiple_of(13) { common::control::flags::CLAMP_X } else { 0 },
        controller_id: 1,
    }
}

/// The batch definition: every figure from the whole run held by tick.
struct Batch {
    samples: Vec<Sample>,
    ticks: Vec<TickTiming>,
    per_second: Vec<u64>,
    longest: u64,
    safe_stop_ticks: u64,
    clamp: u64,
    windows: Vec<(u64, u64, Option<f64>, f64, f64)>,
}

fn batch(scn: &Scenario, states: &[Option<State>], torques: &[Option<Torque>], warmup: usize) -> (Batch, [Latency; 4]) {
    let n = states.iter().rposition(|s| s.is_some()).unwrap_or(0);
    let traj = scn.trajectory.build();
    let ppf = scn.controller.fpp_nftsmc.ppf();
    let mut samples = Vec::new();
    for k in 0..n {
        let (Some(s), Some(nx)) = (states[k], states[k + 1]) else { continue };
        let r = traj.eval(s.t_s);
        let w = nx.prev_applied_wheel_nm;
        samples.push(Sample {
            t_s: s.t_s,
            xd_m: [r.pos.x, r.pos.y],
            z: [s.x_m, s.y_m, s.theta_rad, s.u_mps, s.r_radps],
            tau_wheel_nm: w,
            tau_body_nm: [w[0] + w[1], w[0] - w[1]],
            sigma: torques[k].map_or([f64::NAN; 2], |t| t.sigma),
            p_m: ppf.eval(s.t_s).p,
        });
    }
    let ticks: Vec<TickTiming> =
        (0..n).map(|k| tick_timing(k, false, H, states[k], torques[k], states[k + 1])).collect();
    let mut hists = [Latency::new(), Latency::new(), Latency::new(), Latency::new()];
    let (mut run, mut longest) = (0, 0);
    let mut per_second = vec![0u64; ((n as f64 * 1e-3).ceil() as usize).max(1)];
    for t in &ticks {
        if t.k >= warmup {
            for (h, v) in hists.iter_mut().zip(t.values()) {
                v.inspect(|v| h.record_ns(*v));
            }
        }
        if t.missed {
            run += 1;
            longest = longest.max(run);
            if let Some(c) = per_second.get_mut(t.t_s as usize) {
                *c += 1;
            }
        } else {
            run = 0;
        }
    }
    let h_s = 1e-3;
    let windows = scn
        .inject
        .iter()
        .map(|spec| {
            let end = window_end_s(spec, h_s);
            let (k0, k1) = ((spec.at_s / h_s).floor() as usize, ((end / h_s).ceil() as usize).min(states.len()));
            let (mut m, mut rj, mut ss) = (0, 0, None);
            for s in states.iter().take(k1 + 1).skip(k0 + 1).flatten() {
                m += u64::from(s.flags & state_flags::PREV_MISSED != 0);
                rj += u64::from(s.flags & state_flags::PREV_REJECTED != 0);
                if ss.is_none() && s.flags & state_flags::SAFE_STOP != 0 {
                    ss = Some(s.t_s);
                }
            }
            let (mut peak, mut peak_t) = (0.0f64, spec.at_s);
            for smp in samples.iter().filter(|x| x.t_s >= spec.at_s && x.t_s < end) {
                let e = smp.error_m();
                let v = (e[0] * e[0] + e[1] * e[1]).sqrt();
                if v > peak {
                    (peak, peak_t) = (v, smp.t_s);
                }
            }
            (m, rj, ss, peak, peak_t)
        })
        .collect();
    let b = Batch {
        safe_stop_ticks: ticks.iter().filter(|t| t.safe_stop).count() as u64,
        clamp: ticks.iter().filter(|t| t.clamp).count() as u64,
        samples,
        ticks,
        per_second,
        longest,
        windows,
    };
    (b, hists)
}

fn bits(s: &Sample) -> Vec<u64> {
    let mut v = vec![s.t_s, s.p_m];
    v.extend(s.xd_m.iter().chain(&s.z).chain(&s.tau_wheel_nm).chain(&s.tau_body_nm).chain(&s.sigma));
    v.iter().map(|x| x.to_bits()).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn online_equals_batch(
        n in 2u64..400,
        missing_states in proptest::collection::btree_set(1u64..400, 0..30),
        missing_torques in proptest::collection::btree_set(0u64..400, 0..30),
        flag_bits in proptest::collection::vec(0u32..8, 400),
        xs in proptest::collection::vec(-0.3f64..0.3, 401),
        delays in proptest::collection::vec(0u64..JOIN_LAG, 400),
        warmup in 0usize..50,
    ) {
        let scn = scenario(n);
        let mut states = vec![None; n as usize + 1];
        let mut torques = vec![None; n as usize];
        for k in 0..=n {
            if k < n && missing_states.contains(&k) {
                continue;
            }
            let f = flag_bits[k as usize % 400] & (state_flags::PREV_MISSED | state_flags::PREV_REJECTED | state_flags::SAFE_STOP);
            let s = state(k, f | if k == n { state_flags::FINAL } else { 0 }, xs[k as usize]);
            states[k as usize] = Some(s);
            if k < n && !missing_torques.contains(&k) {
                torques[k as usize] = Some(torque(&s));
            }
        }
        // arrival order: state k at k, torque k after state k + delay
        let mut events: Vec<(u64, u8, u64)> = (0..=n).filter(|k| states[*k as usize].is_some()).map(|k| (k, 0, k)).collect();
        events.extend((0..n).filter(|k| torques[*k as usize].is_some()).map(|k| (k + delays[k as usize], 1, k)));
        events.sort();
        let mut join = TickJoin::new(JOIN_LAG);
        let mut an = Analysis::new(&scn, false, H, warmup as u64);
        for (_, kind, k) in events {
            if kind == 0 {
                join.push_state(states[k as usize].expect("present"), |j| an.tick(j));
            } else {
                join.push_torque(torques[k as usize].expect("present"));
            }
        }
        join.finish(|j| an.tick(j));
        an.finish();

        let (b, hists) = batch(&scn, &states, &torques, warmup);
        prop_assert_eq!(an.ticks, b.ticks.len() as u64);
        prop_assert_eq!(an.samples, b.samples.len() as u64);
        prop_assert_eq!(an.series.samples.iter().map(bits).collect::<Vec<_>>(), b.samples.iter().map(bits).collect::<Vec<_>>());
        prop_assert_eq!(format!("{:?}", an.series.ticks), format!("{:?}", b.ticks));
        prop_assert_eq!(an.trace_sha256(), common::trace::trace_sha256(&b.samples));
        prop_assert_eq!(
            format!("{:?}", an.metrics(7)),
            format!("{:?}", common::metrics::compute(&b.samples, b.clamp, 7))
        );
        prop_assert_eq!(an.per_second(), b.per_second);
        prop_assert_eq!(an.longest_miss_run, b.longest);
        prop_assert_eq!(an.safe_stop_ticks, b.safe_stop_ticks);
        for (w, e) in an.windows.iter().zip(&b.windows) {
            prop_assert_eq!((w.misses, w.rejected, w.safe_stop_at_s), (e.0, e.1, e.2));
            prop_assert_eq!((w.peak_error_m.to_bits(), w.peak_error_at_s.to_bits()), (e.3.to_bits(), e.4.to_bits()));
        }
        for (h, e) in an.hists.iter().zip(&hists) {
            prop_assert_eq!(&h.h, &e.h);
        }
        // the one-second intervals add up to the whole-run histogram
        for (iv, h) in an.intervals.iter().zip(&hists) {
            let mut sum = Latency::new();
            let mut de = hdrhistogram::serialization::Deserializer::new();
            for (_, bytes) in &iv.done {
                let x: hdrhistogram::Histogram<u64> = de.deserialize(&mut bytes.as_slice()).expect("reads back");
                sum.h.add(&x).expect("same bounds");
            }
            prop_assert_eq!(&sum.h, &h.h);
        }
    }
}

/// A long run keeps one point per stride: every stride-th sample, and per stride of ticks their
/// maxima with the flags or-ed.
#[test]
fn a_long_run_keeps_a_bounded_series() {
    let n = 3 * KEEP_TICKS;
    let scn = scenario(n);
    let mut an = Analysis::new(&scn, false, H, 0);
    let mut join = TickJoin::new(JOIN_LAG);
    for k in 0..=n {
        let s = state(k, if k % 1000 == 5 { state_flags::PREV_MISSED } else { 0 }, 0.01);
        join.push_state(s, |j| an.tick(j));
        if k < n {
            join.push_torque(torque(&s));
        }
    }
    join.finish(|j| an.tick(j));
    an.finish();
    let stride = an.series.stride;
    assert_eq!(stride, n.div_ceil(PLOT_POINTS));
    assert!(an.series.samples.len() as u64 <= PLOT_POINTS + 1 && an.series.ticks.len() as u64 <= PLOT_POINTS + 1);
    assert!(!an.has_rows());
    // the misses at k % 1000 == 4 (flagged on state k + 1) all show in the buckets
    let flagged = an.series.ticks.iter().filter(|t| t.missed).count() as u64;
    assert_eq!(flagged, n / 1000);
    for t in &an.series.ticks {
        let k0 = t.k as u64;
        assert_eq!(k0 % stride, 0);
        let expect = (k0..(k0 + stride).min(n)).map(|k| 1_000 + (k + 1) % 17).max();
        assert_eq!(t.step_ns, expect);
    }
    assert_eq!(an.samples, n);
}
