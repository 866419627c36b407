//! Per-step costs of the control core: one step of each controller, one RK4 plant step, and a
//! whole 14 s U-shape simulation. Figures go to docs/performance.md.

use common::control::{Controller, ControllerKind, Measurement};
use common::plant::{tick_time, Plant};
use common::scenario::Scenario;
use common::sim::{build_controller, simulate};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use std::hint::black_box;
use std::path::Path;

fn u_shape() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/u-shape.toml")).expect("scenario")
}

fn controller_steps(c: &mut Criterion) {
    let scn = u_shape();
    let traj = scn.trajectory.build();
    for kind in ControllerKind::ALL {
        let mut ctrl = build_controller(&scn, kind);
        let mut k = 0u64;
        c.bench_function(&format!("controller_step/{kind}"), |b| {
            b.iter(|| {
                let t = tick_time(k % 14_000, 1e-3);
                k += 1;
                let r = traj.eval(t);
                let m = Measurement { pos: r.pos + Vector2::new(1e-3, -2e-3), vel: r.vel, theta: 0.1 };
                black_box(ctrl.step(black_box(t), &m, &r))
            })
        });
    }
}

fn plant_step(c: &mut Criterion) {
    let scn = u_shape();
    let mut plant = Plant::new(scn.robot, scn.initial.pose, 1);
    let mut k = 0u64;
    c.bench_function("plant_rk4_step", |b| {
        b.iter(|| {
            let t = tick_time(k % 14_000, 1e-3);
            k += 1;
            black_box(plant.step(t, 1e-3, black_box([0.1, 0.2]), &scn.disturbance))
        })
    });
}

fn whole_run(c: &mut Criterion) {
    let scn = u_shape();
    let mut g = c.benchmark_group("u_shape_14s");
    g.sample_size(20);
    for kind in ControllerKind::ALL {
        g.bench_function(kind.name(), |b| b.iter(|| black_box(simulate(&scn, kind, scn.initial.pose))));
    }
    g.finish();
}

criterion_group!(benches, controller_steps, plant_step, whole_run);
criterion_main!(benches);
