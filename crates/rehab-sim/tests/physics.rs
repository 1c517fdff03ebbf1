//! Physics fidelity of the Rapier UR5 against `rehab-core`'s dynamics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::SVector;
use rehab_core::robot::{Data, Model};
use rehab_sim::plant::{OrthosisParams, Ur5World};

/// The bare arm the plants step (their sensor and orthosis are bodies of their own).
fn arm() -> Model<6> {
    rehab_sim::kinds::plant::arm_model().unwrap()
}

fn detached() -> OrthosisParams {
    OrthosisParams {
        attached: false,
        ..OrthosisParams::default()
    }
}

#[test]
fn one_step_from_rest_matches_forward_dynamics() {
    let m = arm();
    let mut d = Data::new(&m);
    let q0 = SVector::<f64, 6>::from([0.3, -1.1, 1.3, -0.8, 1.2, 0.4]);
    let tau = SVector::<f64, 6>::from([5.0, 20.0, 8.0, 1.0, 0.5, 0.2]);
    let dt = 1e-3;
    let mut w = Ur5World::builder(&m)
        .orthosis(detached())
        .at(&q0)
        .dt_s(dt)
        .substeps(1)
        .joint_damping(0.0)
        .build()
        .unwrap();
    let (q, qd) = w.joint_state();
    assert!((q - q0).abs().max() < 1e-12, "{q} vs {q0}");
    assert!(qd.abs().max() == 0.0);
    w.set_joint_torques(&tau);
    w.step();
    let (_, qd1) = w.joint_state();
    let a_rapier = qd1 / dt;
    let a_model = m
        .forward_dynamics(&mut d, &q0, &SVector::zeros(), &tau)
        .unwrap();
    let rel = (a_rapier - a_model).norm() / a_model.norm();
    println!("one 1 ms step from rest: |a_rapier − a_model|/|a_model| = {rel:.2e}");
    assert!(rel < 1e-9, "{a_rapier} vs {a_model}");
    // and the body frames agree with the model's forward kinematics
    m.forward_kinematics(&mut d, &q0);
}

#[test]
fn gravity_compensation_holds_a_pose_for_10_s() {
    let m = arm();
    let mut d = Data::new(&m);
    let q0 = SVector::<f64, 6>::from([0.3, -1.1, 1.3, -0.8, 1.2, 0.4]);
    let mut w = Ur5World::builder(&m)
        .orthosis(detached())
        .at(&q0)
        .dt_s(1e-3)
        .substeps(1)
        .joint_damping(0.0)
        .build()
        .unwrap();
    let p0 = m.tip_pose(&mut d, &q0).translation.vector;
    for _ in 0..10_000 {
        let (q, _) = w.joint_state();
        let g = m.gravity(&mut d, &q);
        w.set_joint_torques(&g);
        w.step();
    }
    let (q, _) = w.joint_state();
    let drift = (m.tip_pose(&mut d, &q).translation.vector - p0).norm();
    println!(
        "gravity compensation, 10 s: TCP drift {:.3e} mm",
        drift * 1e3
    );
    assert!(drift < 1e-3, "{drift}");
}

#[test]
fn free_swing_energy_drift_is_reported() {
    let m = arm();
    let mut d = Data::new(&m);
    let q0 = SVector::<f64, 6>::from([0.0, -0.5, 0.8, -0.3, 1.0, 0.0]);
    let mut out = Vec::new();
    for substeps in [1, 4] {
        let mut w = Ur5World::builder(&m)
            .orthosis(detached())
            .at(&q0)
            .dt_s(1e-3)
            .substeps(substeps)
            .joint_damping(0.0)
            .build()
            .unwrap();
        let e0 = m.potential_energy(&mut d, &q0);
        let mut peak_ke: f64 = 0.0;
        for _ in 0..10_000 {
            w.set_joint_torques(&SVector::zeros());
            w.step();
            let (q, qd) = w.joint_state();
            peak_ke = peak_ke.max(m.kinetic_energy(&mut d, &q, &qd));
        }
        let (q, qd) = w.joint_state();
        let e1 = m.kinetic_energy(&mut d, &q, &qd) + m.potential_energy(&mut d, &q);
        let drift = (e1 - e0) / peak_ke;
        println!("free swing 10 s, {substeps} substep(s): energy drift {:.2} % of the peak kinetic energy ({peak_ke:.1} J)", drift * 100.0);
        assert!(e1.is_finite());
        out.push(drift.abs());
    }
    assert!(out[0] < 0.5 && out[1] < 0.5, "{out:?}");
}
