//! Benchmarks of the UR5 model (issue: the robot model). Run: `cargo bench --bench robot`.
//! Inputs are ordinary magnitudes (no subnormals).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::SVector;
use rehab::core::robot::ur5::{self, UR5_DH};
use rehab::core::robot::Data;

fn bench(c: &mut Criterion) {
    let m = rehab::sim::kinds::plant::arm_model().unwrap();
    let mut d = Data::new(&m);
    let q = SVector::<f64, 6>::from([0.31, -1.02, 1.24, -0.73, 1.13, 0.37]);
    let qd = SVector::<f64, 6>::from([0.21, -0.13, 0.32, 0.11, -0.24, 0.41]);
    let qdd = SVector::<f64, 6>::from([1.1, -0.7, 0.9, 2.1, -1.3, 0.4]);
    let tau = SVector::<f64, 6>::from([1.0, 20.0, 5.0, 0.5, 0.2, 0.1]);
    let mut g = c.benchmark_group("ur5");
    g.bench_function("forward_kinematics", |b| {
        b.iter(|| m.forward_kinematics(&mut d, black_box(&q)));
    });
    g.bench_function("jacobian_with_fk", |b| {
        b.iter(|| *m.jacobian(&mut d, black_box(&q)));
    });
    g.bench_function("rnea", |b| {
        b.iter(|| m.rnea(&mut d, black_box(&q), black_box(&qd), black_box(&qdd)));
    });
    g.bench_function("crba", |b| b.iter(|| *m.crba(&mut d, black_box(&q))));
    g.bench_function("gravity", |b| b.iter(|| m.gravity(&mut d, black_box(&q))));
    g.bench_function("coriolis_matrix", |b| {
        b.iter(|| *m.coriolis(&mut d, black_box(&q), black_box(&qd)));
    });
    g.bench_function("forward_dynamics", |b| {
        b.iter(|| m.forward_dynamics(&mut d, black_box(&q), black_box(&qd), black_box(&tau)));
    });
    let t = m.tip_pose(&mut d, &q).to_homogeneous();
    g.bench_function("inverse_kinematics_8", |b| {
        b.iter(|| ur5::inverse_kinematics(&UR5_DH, black_box(&t), 0.0));
    });
    g.finish();
}

/// The joint trig of `Data`'s cache (`robot/model.rs`, `joint_trig`): libm's `sincos` against
/// its `sin` and `cos` apart (the same bits), 1000 angles in [−3, 3] rad.
fn joint_trig(c: &mut Criterion) {
    let xs: Vec<f64> = (0..1000)
        .map(|i| -3.0 + 6.0 * f64::from(i) / 999.0)
        .collect();
    let mut g = c.benchmark_group("joint_trig_1000_angles");
    g.bench_function("libm_sincos", |b| {
        b.iter(|| {
            xs.iter()
                .map(|&x| libm::sincos(black_box(x)))
                .fold(0.0, |a, (s, c)| a + s + c)
        })
    });
    g.bench_function("libm_sin_and_cos_apart", |b| {
        b.iter(|| {
            xs.iter()
                .map(|&x| (libm::sin(black_box(x)), libm::cos(black_box(x))))
                .fold(0.0, |a, (s, c)| a + s + c)
        })
    });
    g.finish();
}

criterion_group!(benches, bench, joint_trig);
criterion_main!(benches);
