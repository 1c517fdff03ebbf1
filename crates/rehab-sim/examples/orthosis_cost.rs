//! What Rapier alone costs per 1 ms step for the bare UR5 and for the arm with the orthosis
//! (0.3 kg sensor body on s1 = 3.7e6 N/m, 3 kg handle on s2 = 1200 N/m) attached by
//! *impulse* joints with spring motors instead of as links of the arm's multibody (the
//! formulation `rehab_sim::world` uses, whose own figure is `cargo bench --bench session`,
//! `rapier_only_10s`). The evidence behind the real-time note of issue #6:
//! `cargo run --release -p rehab-sim --example orthosis_cost`.
#![allow(clippy::unwrap_used, clippy::cast_precision_loss)]

use rapier3d_f64::prelude::*;
use rehab_core::robot::{Data, Model};
use rehab_sim::plant::{OrthosisParams, Ur5World};
use std::time::Instant;

fn main() {
    let arm = Model::<6>::from_urdf_str_with(
        rehab_sim::session::UR5_URDF,
        "base_link",
        "tool0",
        rehab_core::robot::BeyondTip::Excluded,
    )
    .unwrap();
    let q0 = nalgebra::SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let g0 = arm.gravity(&mut Data::new(&arm), &q0);
    let n = 20_000;
    for (substeps, with_orthosis) in [(1usize, false), (1, true), (4, false), (4, true)] {
        let bare = OrthosisParams {
            attached: false,
            ..OrthosisParams::default()
        };
        let mut w = Ur5World::builder(&arm)
            .orthosis(bare)
            .at(&q0)
            .dt_s(0.001)
            .substeps(substeps)
            .joint_damping(0.0)
            .build()
            .unwrap();
        if with_orthosis {
            let mb = w.world.multibody_joints.multibodies().next().unwrap();
            let flange = mb.links().last().unwrap().rigid_body_handle();
            let at = *w.world.bodies[flange].position();
            let mut body = |m: f64| {
                let props = MassProperties::new(Vector::ZERO, m, Vector::new(1e-3, 1e-3, 1e-3));
                w.world.bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .pose(at)
                        .additional_mass_properties(props)
                        .build(),
                )
            };
            let (sensor, handle) = (body(0.3), body(3.0));
            let spring = |s: f64, d: f64| {
                let mut j = GenericJointBuilder::new(JointAxesMask::ANG_AXES).build();
                for ax in [JointAxis::LinX, JointAxis::LinY, JointAxis::LinZ] {
                    j.set_motor_position(ax, 0.0, s, d);
                    j.set_motor_model(ax, MotorModel::ForceBased);
                }
                j
            };
            w.world
                .impulse_joints
                .insert(flange, sensor, spring(3.7e6, 200.0), true);
            w.world
                .impulse_joints
                .insert(sensor, handle, spring(1200.0, 2.0), true);
        }
        w.set_joint_torques(&g0);
        for _ in 0..200 {
            w.step();
        }
        let t = Instant::now();
        for _ in 0..n {
            w.step();
        }
        let us = t.elapsed().as_secs_f64() / f64::from(n) * 1e6;
        let what = if with_orthosis {
            "arm + orthosis on impulse joints"
        } else {
            "bare arm"
        };
        println!(
            "{what}, {substeps} substep(s): {us:.2} µs per step ({:.0}× real time)",
            1e3 / us
        );
    }
}
