//! Step time of every controller (issue: the sampled controllers).
//! Run: `cargo bench --bench controllers`.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix3, SVector, Vector3};
use rehab::core::control::assist::{Trigger, TriggerConfig};
use rehab::core::control::blocks::{Pid, PidConfig};
use rehab::core::control::force::{KovacsStepan1, KovacsStepan6};
use rehab::core::control::guard::{GuardConfig, StabilityGuard};
use rehab::core::control::hybrid::{RaibertCraig, ThesisHybrid, ThesisHybridConfig, WedelSaridis};
use rehab::core::control::impedance::{Moughamir, MoughamirConfig};
use rehab::core::control::inverse_dynamics::{JointId, TaskId, TaskReference};
use rehab::core::robot::Model;

fn bench(c: &mut Criterion) {
    let model =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis")
            .unwrap();
    let dt = 0.002;
    let q = SVector::<f64, 6>::from([1.21, -1.63, 1.58, 0.03, 1.57, 0.02]);
    let qd = SVector::<f64, 6>::from([0.1, -0.1, 0.2, 0.05, 0.1, 0.03]);
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
    let w = SVector::<f64, 6>::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
    let tref = TaskReference::hold(Vector3::new(0.1, 0.4, 0.4), rot);
    let mut g = c.benchmark_group("controller_step");
    let mut pid = Pid::new(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, dt)).unwrap();
    g.bench_function("pid", |b| b.iter(|| pid.step(black_box(0.3))));
    let mut ks = KovacsStepan1::new(0.01, 1).unwrap();
    g.bench_function("kovacs_stepan_1d", |b| {
        b.iter(|| ks.step(black_box(3.0), black_box(0.1)))
    });
    let mut ks6 = KovacsStepan6::new(SVector::repeat(0.01), 1).unwrap();
    g.bench_function("kovacs_stepan_6d", |b| {
        b.iter(|| ks6.step(black_box(&w), &rot, &SVector::zeros()))
    });
    let mut trig = Trigger::new(TriggerConfig {
        mean_window: 100,
        ..TriggerConfig::thesis(dt)
    })
    .unwrap();
    g.bench_function("trigger_moving_mean", |b| {
        b.iter(|| trig.step(black_box(0.6)))
    });
    let mut guard = StabilityGuard::new(GuardConfig {
        m2_kg: 3.0,
        tau_s: 0.03,
        kp_nominal_s_per_kg: 0.01,
        margin: 0.7,
        forgetting: 0.99,
        s_initial_n_per_m: 1200.0,
        max_gain_rate: 0.05,
    })
    .unwrap();
    g.bench_function("stability_guard", |b| {
        b.iter(|| guard.step(black_box(3.0), black_box(0.0025)))
    });
    let mut mou = Moughamir::new(MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap()).unwrap();
    let traj: Vec<Vector3<f64>> = (0..1000)
        .map(|i| Vector3::new(f64::from(i) * 1e-3, 0.0, 0.0))
        .collect();
    g.bench_function("moughamir", |b| {
        b.iter(|| {
            mou.step(
                &traj,
                black_box(&Vector3::new(0.5, 0.0, 0.01)),
                &Vector3::zeros(),
                &Vector3::new(1.0, 0.0, 9.81),
            )
        })
    });
    let mut jid = JointId::new(model.clone(), SVector::repeat(20.0)).unwrap();
    g.bench_function("ur5_joint_inverse_dynamics", |b| {
        b.iter(|| jid.step(black_box(&q), &qd, &q, &SVector::zeros(), &SVector::zeros()))
    });
    let mut tid = TaskId::new(model.clone(), SVector::repeat(10.0), 1e-3, 0.05).unwrap();
    g.bench_function("ur5_task_inverse_dynamics", |b| {
        b.iter(|| tid.step(black_box(&q), &qd, &tref))
    });
    let mut rc = RaibertCraig::new(
        model.clone(),
        SVector::repeat(10.0),
        0.5,
        // the thesis's peg-in-hole force selection S (Blokkum §3.2)
        SVector::from([1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        Matrix3::identity(),
    )
    .unwrap();
    g.bench_function("ur5_raibert_craig", |b| {
        b.iter(|| rc.step(black_box(&q), &qd, &tref, &w, &w))
    });
    let mut ws = WedelSaridis::new(model.clone(), SVector::repeat(10.0), 0.5).unwrap();
    g.bench_function("ur5_wedel_saridis", |b| {
        b.iter(|| ws.step(black_box(&q), &qd, &q, &qd, &SVector::zeros(), &w, &w))
    });
    let cfg = ThesisHybridConfig::ur5_circle(dt);
    let mut hyb = ThesisHybrid::new(model.clone(), cfg).unwrap();
    // the Jacobian-transpose scheme of §5.5 (Jᵀ·wrench + g(q)), the default
    g.bench_function("ur5_thesis_hybrid_jacobian_transpose", |b| {
        b.iter(|| hyb.step(black_box(&q), &qd, &Vector3::new(0.5, 0.0, 2.0)))
    });
    // the model-based law of eqs. (4.45)-(4.48): D(q) a_q + C q̇ + g + J_gᵀ a_f
    let mut mb = ThesisHybrid::new(
        model.clone(),
        ThesisHybridConfig {
            law: rehab::core::control::hybrid::HybridLaw::ModelBased {
                omega_rad_per_s: 20.0,
            },
            ..cfg
        },
    )
    .unwrap();
    g.bench_function("ur5_thesis_hybrid_model_based", |b| {
        b.iter(|| mb.step(black_box(&q), &qd, &Vector3::new(0.5, 0.0, 2.0)))
    });
    // Sharifi et al.'s model-free sliding impedance (eqs. (16)-(23)), the preset of the bounds
    let mut sl = rehab::core::safety::singularity::SlidingImpedance::new(
        rehab::core::safety::singularity::SlidingImpedanceConfig::for_model(&model, dt).unwrap(),
    )
    .unwrap();
    g.bench_function("sliding_impedance", |b| {
        b.iter(|| sl.step(black_box(&q), &qd, &q, &SVector::zeros(), &w))
    });
    let mut sup = rehab::core::safety::supervisor::Supervisor::new(
        model.clone(),
        rehab::core::safety::supervisor::SupervisorConfig::ur5(dt),
    )
    .unwrap();
    let inp = rehab::core::safety::supervisor::SafetyInput::nominal(
        0.0,
        q,
        qd,
        SVector::repeat(10.0),
        w,
        0,
    );
    let mut seq = 0u64;
    g.bench_function("ur5_safety_supervisor", |b| {
        b.iter(|| {
            seq += 1;
            let mut i = inp;
            i.sensor_seq = seq;
            sup.step(black_box(&i))
        })
    });
    let mut sr = rehab::core::safety::singularity::SingularityRobust::new(
        model.clone(),
        rehab::core::robot::ur5::UR5_DH,
        rehab::core::safety::singularity::RegionConfig::ur5(),
        SVector::repeat(10.0),
        SVector::repeat(20.0),
        dt,
    )
    .unwrap();
    g.bench_function("ur5_singularity_robust", |b| {
        b.iter(|| sr.step(black_box(&q), &qd, &tref))
    });
    g.finish();
}

/// The Rust side of the Python batch-overhead comparison (`benches/python_overhead.py`):
/// the same loops the bindings run in `Pid.run` and `JointId.run`, over owned buffers.
fn batch(c: &mut Criterion) {
    let mut g = c.benchmark_group("controller_batch");
    g.sample_size(20);
    let e: Vec<f64> = (0..1_000_000)
        .map(|i| (f64::from(i) * 1e-3).sin())
        .collect();
    g.bench_function("pid_1e6", |b| {
        b.iter(|| {
            let mut pid = Pid::new(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, 0.002)).unwrap();
            let out: Vec<f64> = e.iter().map(|x| pid.step(*x).0).collect();
            black_box(out)
        });
    });
    let model =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis")
            .unwrap();
    let q0 = SVector::<f64, 6>::from([1.21, -1.63, 1.58, 0.03, 1.57, 0.02]);
    let qs: Vec<SVector<f64, 6>> = (0..10_000)
        .map(|i| q0.add_scalar(1e-4 * f64::from(i)))
        .collect();
    let z = SVector::<f64, 6>::zeros();
    g.bench_function("joint_id_1e4", |b| {
        b.iter(|| {
            let mut id = JointId::new(model.clone(), SVector::repeat(20.0)).unwrap();
            let out: Vec<SVector<f64, 6>> =
                qs.iter().map(|q| id.step(q, &z, &q0, &z, &z).0).collect();
            black_box(out)
        });
    });
    g.finish();
}

criterion_group!(benches, bench, batch);
criterion_main!(benches);
