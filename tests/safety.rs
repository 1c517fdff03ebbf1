//! The safety supervisor (every fault and limit, recovery, property tests) and
//! singularity-robust control on the UR5 (Sharifi et al.).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rehab::core::control::inverse_dynamics::TaskReference;
use rehab::core::control::Status;
use rehab::core::robot::ur5::UR5_DH;
use rehab::core::robot::{Data, Model};
use rehab::core::safety::singularity::{
    ModelBounds, Region, RegionConfig, SingularityRobust, SingularityRobustRate, SlidingImpedance,
    SlidingImpedanceConfig,
};
use rehab::core::safety::supervisor::{
    BodyRegion, EventKind, LimitAction, SafetyInput, SafetyState, StopCategory, Supervisor,
    SupervisorConfig, Workspace,
};

const DT: f64 = 0.002;

fn ur5() -> Model<6> {
    Model::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis").unwrap()
}

fn q0() -> SVector<f64, 6> {
    SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0])
}

fn input(k: u64) -> SafetyInput {
    #[allow(clippy::cast_precision_loss)]
    SafetyInput::nominal(
        k as f64 * DT,
        q0(),
        SVector::zeros(),
        SVector::from([1.0, 30.0, 10.0, 1.0, 0.5, 0.1]),
        SVector::from([2.0, 1.0, -3.0, 0.1, 0.0, 0.0]),
        k,
    )
}

fn sup(cfg: SupervisorConfig) -> Supervisor {
    Supervisor::new(ur5(), cfg).unwrap()
}

#[test]
fn normal_commands_pass_unchanged() {
    let mut s = sup(SupervisorConfig::ur5(DT));
    let o = s.step(&input(0));
    assert_eq!(o.state, SafetyState::Normal);
    assert_eq!(o.tau_nm, input(0).tau_cmd);
    assert_eq!(o.new_events, 0);
}

#[test]
fn a_300_n_spike_on_the_forearm_is_a_protective_stop() {
    let mut s = sup(SupervisorConfig::ur5(DT));
    s.step(&input(0));
    let mut i = input(1);
    i.wrench = SVector::from([0.0, 300.0, 0.0, 0.0, 0.0, 0.0]);
    i.q[0] += 0.01;
    let o = s.step(&i);
    assert_eq!(o.state, SafetyState::ProtectiveStop(StopCategory::Cat1));
    let ev = s
        .events()
        .filter(|e| e.kind != EventKind::AtRest)
        .last()
        .unwrap();
    // 300 N > 2 × 160 N is not above the transient limit, but the sensor saturates first
    assert!(
        matches!(
            ev.kind,
            EventKind::SensorSaturated | EventKind::ContactForce
        ),
        "{ev:?}"
    );
    // the command is now the hold torque (gravity + PD on the pose at the stop), not the controller's
    assert_ne!(o.tau_nm, i.tau_cmd);
    // with a sensor range that allows it, 300 N is held for more than 0.5 s → contact stop
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.sensor_range_n = 1000.0;
    let mut s = sup(cfg);
    let mut stopped_at = None;
    for k in 0..400 {
        let mut i = input(k);
        i.wrench = SVector::from([0.0, 300.0, 0.0, 0.0, 0.0, 0.0]);
        let o = s.step(&i);
        if o.state != SafetyState::Normal && stopped_at.is_none() {
            stopped_at = Some(k);
        }
    }
    let k = stopped_at.unwrap();
    // 300 N is under the 320 N transient limit of the lower arm, above the 160 N quasi-static
    // limit: the stop comes after the 0.5 s transient window
    assert!((248..=252).contains(&k), "{k}");
    let ev = s.events().next().unwrap();
    assert_eq!(ev.kind, EventKind::ContactForce);
    assert_eq!(ev.value, 300.0);
    assert_eq!(ev.limit, BodyRegion::LowerArm.quasi_static_n());
    // above the transient limit it stops at once
    let mut s = sup(cfg);
    let mut i = input(0);
    i.wrench = SVector::from([0.0, 330.0, 0.0, 0.0, 0.0, 0.0]);
    assert_ne!(s.step(&i).state, SafetyState::Normal);
}

#[test]
fn taught_thresholds_with_margin() {
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.taught_thresholds = Some(SVector::from([5.0, 5.0, 5.0, 1.0, 1.0, 1.0]));
    cfg.taught_margin = 0.2;
    let mut s = sup(cfg);
    let mut i = input(0);
    i.wrench = SVector::from([5.9, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(s.step(&i).state, SafetyState::Normal);
    let mut i = input(1);
    i.wrench = SVector::from([6.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_ne!(s.step(&i).state, SafetyState::Normal);
    let ev = s
        .events()
        .filter(|e| e.kind != EventKind::AtRest)
        .last()
        .unwrap();
    assert_eq!(ev.kind, EventKind::TaughtForce);
    assert_eq!(ev.index, 0);
    assert!((ev.limit - 6.0).abs() < 1e-12);
}

#[test]
fn nan_and_stale_samples_stop() {
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.wrench[2] = f64::NAN;
    let o = s.step(&i);
    assert_ne!(o.state, SafetyState::Normal);
    assert!(o.tau_nm.iter().all(|x| x.is_finite()));
    assert_eq!(s.events().next().unwrap().kind, EventKind::SensorNonFinite);
    // stale: the same sequence number for 3 periods
    let mut s = sup(SupervisorConfig::ur5(DT));
    s.step(&input(0));
    for k in 1..=3 {
        let mut i = input(k);
        i.sensor_seq = 0;
        let o = s.step(&i);
        assert_eq!(o.state == SafetyState::Normal, k < 3, "{k}");
    }
    assert_eq!(s.events().next().unwrap().kind, EventKind::SensorStale);
}

#[test]
fn torque_and_speed_beyond_the_ur5_limits() {
    // clip: the wrist torque of 100 N·m leaves at 28
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.tau_cmd[4] = 100.0;
    let o = s.step(&i);
    assert_eq!(o.state, SafetyState::Normal);
    assert!(o.clipped && o.tau_nm[4] == 28.0);
    // stop instead
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.torque_action = LimitAction::Stop;
    let mut s = sup(cfg);
    let o = s.step(&i);
    assert!(o.tau_nm[4].abs() <= 28.0);
    assert_eq!(s.events().next().unwrap().kind, EventKind::TorqueLimit);
    // joint speed 4 rad/s > π: braking torque opposes the excess
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.qd[0] = 4.0;
    let o = s.step(&i);
    assert!(o.tau_nm[0] < i.tau_cmd[0]);
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.speed_action = LimitAction::Stop;
    let mut s = sup(cfg);
    assert_ne!(s.step(&i).state, SafetyState::Normal);
    assert_eq!(s.events().next().unwrap().kind, EventKind::SpeedLimit);
}

#[test]
fn leaving_the_workspace() {
    let m = ur5();
    let mut d = Data::new(&m);
    let p = m.tip_pose(&mut d, &q0()).translation.vector;
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.workspace = Workspace::AroundPath { radius_m: 0.05 };
    let mut s = sup(cfg);
    let mut i = input(0);
    i.path_point_m = p + Vector3::new(0.0, 0.0, 0.04);
    assert_eq!(s.step(&i).state, SafetyState::Normal);
    let mut i = input(1);
    i.path_point_m = p + Vector3::new(0.0, 0.0, 0.06);
    assert_ne!(s.step(&i).state, SafetyState::Normal);
    assert_eq!(s.events().next().unwrap().kind, EventKind::Workspace);
    // a box, clipped: a wall pushes back
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.workspace = Workspace::Box {
        min_m: p + Vector3::new(0.01, -1.0, -1.0),
        max_m: p + Vector3::repeat(1.0),
    };
    cfg.workspace_action = LimitAction::Clip;
    let mut s = sup(cfg);
    let o = s.step(&input(0));
    assert!(o.clipped && o.state == SafetyState::Normal);
}

#[test]
fn estop_power_loss_and_recovery() {
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.estop = true;
    let o = s.step(&i);
    assert_eq!(o.state, SafetyState::Braked);
    assert!(o.brake && o.tau_nm == SVector::<f64, 6>::zeros());
    // reset refused while the e-stop is pressed
    s.request_reset();
    assert_eq!(s.step(&i).state, SafetyState::Braked);
    // released + reset: hold, then passive after 1 s
    s.request_reset();
    let o = s.step(&input(2));
    assert_eq!(o.state, SafetyState::Hold);
    let mut last = o;
    for k in 3..600 {
        last = s.step(&input(k));
    }
    assert_eq!(last.state, SafetyState::Passive);
    let kinds: Vec<_> = s.events().map(|e| e.kind).collect();
    assert_eq!(
        kinds,
        vec![
            EventKind::EStop,
            EventKind::AtRest,
            EventKind::Reset,
            EventKind::EnterPassive
        ]
    );
    // never back to normal without a new session: passive gives gravity compensation only
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.power_ok = false;
    let o = s.step(&i);
    assert_eq!(o.state, SafetyState::Braked);
    assert!(o.brake);
    assert_eq!(s.events().next().unwrap().kind, EventKind::PowerLoss);
    // overrun: a category-1 stop that brakes once the arm is still
    let mut s = sup(SupervisorConfig::ur5(DT));
    let mut i = input(0);
    i.overrun = true;
    assert_eq!(
        s.step(&i).state,
        SafetyState::ProtectiveStop(StopCategory::Cat1)
    );
    assert_eq!(s.step(&input(1)).state, SafetyState::Braked);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn output_never_exceeds_limits_nor_is_non_finite(
        tau in proptest::array::uniform6(prop_oneof![-1e4f64..1e4, Just(f64::NAN), Just(f64::INFINITY)]),
        wr in proptest::array::uniform6(prop_oneof![-400.0f64..400.0, Just(f64::NAN)]),
        qd in proptest::array::uniform6(-6.0f64..6.0),
        estop in any::<bool>(),
        power in any::<bool>(),
    ) {
        let mut s = sup(SupervisorConfig::ur5(DT));
        let lim = SupervisorConfig::ur5(DT).torque_limit_nm;
        for k in 0..3u64 {
            let mut i = input(k);
            i.tau_cmd = SVector::from(tau);
            i.wrench = SVector::from(wr);
            i.qd = SVector::from(qd);
            i.estop = estop && k == 1;
            i.power_ok = power || k != 2;
            let o = s.step(&i);
            for j in 0..6 {
                prop_assert!(o.tau_nm[j].is_finite());
                prop_assert!(o.tau_nm[j].abs() <= lim[j]);
            }
        }
    }
}

fn slerp_path(
    m: &Model<6>,
    qa: &SVector<f64, 6>,
    qb: &SVector<f64, 6>,
    s: f64,
    ds: f64,
) -> TaskReference {
    let mut d = Data::new(m);
    let ta = m.tip_pose(&mut d, qa);
    let tb = m.tip_pose(&mut d, qb);
    let p = ta.translation.vector.lerp(&tb.translation.vector, s);
    let r = ta.rotation.slerp(&tb.rotation, s);
    let v = (tb.translation.vector - ta.translation.vector) * ds;
    let w = (tb.rotation * ta.rotation.inverse()).scaled_axis() * ds;
    TaskReference {
        position_m: p,
        rotation: *r.to_rotation_matrix().matrix(),
        twist: SVector::from([v.x, v.y, v.z, w.x, w.y, w.z]),
        accel: SVector::zeros(),
    }
}

/// Track `path(s)` for 2 s with plain J⁻¹ resolved rate, and with ours; kinematic robot.
fn pass(
    path: &dyn Fn(f64, f64) -> TaskReference,
    q_start: SVector<f64, 6>,
) -> (f64, f64, u32, f64, f64) {
    let m = ur5();
    let mut d = Data::new(&m);
    let n = 1000;
    let ds = 1.0 / (f64::from(n) * DT);
    // plain inverse
    let mut q = q_start;
    let mut plain_peak: f64 = 0.0;
    for k in 0..n {
        let r = path(f64::from(k) / f64::from(n), ds);
        let j = *m.jacobian(&mut d, &q);
        let e = rehab::core::control::inverse_dynamics::task_error(
            &d.tip_pos,
            &d.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let qd = j
            .try_inverse()
            .map_or(SVector::repeat(1e9), |ji| ji * (r.twist - e * 5.0));
        plain_peak = plain_peak.max(qd.abs().max());
        q += qd * DT;
    }
    // ours
    let mut ctrl =
        SingularityRobustRate::new(m.clone(), UR5_DH, RegionConfig::ur5(), 5.0, 20.0, DT).unwrap();
    let mut q = q_start;
    let mut peak: f64 = 0.0;
    let (mut err_in, mut err_out) = (0.0f64, 0.0f64);
    let mut last_cmd = SVector::<f64, 6>::zeros();
    let mut max_jump: f64 = 0.0;
    for k in 0..n {
        let r = path(f64::from(k) / f64::from(n), ds);
        let o = ctrl.step(&q, &r);
        assert!(
            o.command.iter().all(|x| x.is_finite()) && o.status != Status::NonFiniteInput,
            "non-finite command at sample {k}"
        );
        peak = peak.max(o.command.abs().max());
        if k > 0 {
            max_jump = max_jump.max((o.command - last_cmd).abs().max());
        }
        last_cmd = o.command;
        match o.region {
            Region::Omega0 => err_out = err_out.max(o.position_error_m),
            _ => err_in = err_in.max(o.position_error_m),
        }
        q += o.command * DT;
    }
    println!("largest change of the joint command between two samples: {max_jump:.3} rad/s");
    (plain_peak, peak, ctrl.switches(), err_in, err_out)
}

#[test]
fn wrist_singularity_pass_keeps_joint_speeds_within_limits() {
    let m = ur5();
    let qa = SVector::<f64, 6>::from([0.3, -1.4, 1.5, -1.6, 0.25, 0.2]);
    let qb = SVector::<f64, 6>::from([0.3, -1.4, 1.5, -1.6, -0.25, 0.2]);
    let path = |s: f64, ds: f64| slerp_path(&m, &qa, &qb, s, ds);
    let (plain, ours, switches, err_in, err_out) = pass(&path, qa);
    println!("wrist pass (q5 0.25 → −0.25): peak joint speed plain J⁻¹ {plain:.1} rad/s, ours {ours:.3} rad/s; {switches} region switches; tracking error inside Ω1/Ω2 {:.2} mm, outside {:.2} mm", err_in * 1e3, err_out * 1e3);
    assert!(
        plain > 10.0,
        "plain inverse must blow up near the wrist singularity: {plain}"
    );
    assert!(ours < std::f64::consts::PI, "{ours}");
    assert!(
        switches <= 4,
        "at most one switch per boundary crossing: {switches}"
    );
}

#[test]
fn elbow_singularity_pass_keeps_joint_speeds_within_limits() {
    let m = ur5();
    let mut d = Data::new(&m);
    let qa = SVector::<f64, 6>::from([0.0, -0.8, 0.6, -1.2, 1.57, 0.0]);
    let t0 = m.tip_pose(&mut d, &qa);
    // out along the arm's reach direction to well beyond full stretch (30 cm further) and back
    let shoulder = Vector3::new(0.0, 0.0, UR5_DH.d[0]);
    let dir = (t0.translation.vector - shoulder).normalize();
    let extra = 0.3;
    let rot = *t0.rotation.to_rotation_matrix().matrix();
    let path = move |s: f64, ds: f64| {
        let (f, df) = if s < 0.5 {
            (2.0 * s, 2.0)
        } else {
            (2.0 - 2.0 * s, -2.0)
        };
        let p = t0.translation.vector + dir * (extra * f);
        let v = dir * (extra * df * ds);
        TaskReference {
            position_m: p,
            rotation: rot,
            twist: SVector::from([v.x, v.y, v.z, 0.0, 0.0, 0.0]),
            accel: SVector::zeros(),
        }
    };
    let (plain, ours, switches, err_in, err_out) = pass(&path, qa);
    println!("elbow pass (to 30 cm further, beyond reach, and back): peak joint speed plain J⁻¹ {plain:.1} rad/s, ours {ours:.3} rad/s; {switches} region switches; tracking error inside {:.1} mm, outside {:.2} mm", err_in * 1e3, err_out * 1e3);
    assert!(plain > 10.0, "{plain}");
    assert!(ours < std::f64::consts::PI, "{ours}");
    assert!(switches <= 4, "{switches}");
}

#[test]
fn torque_level_singularity_robust_runs_through_the_wrist() {
    let m = ur5();
    let mut d = Data::new(&m);
    let qa = SVector::<f64, 6>::from([0.3, -1.4, 1.5, -1.6, 0.25, 0.2]);
    let qb = SVector::<f64, 6>::from([0.3, -1.4, 1.5, -1.6, -0.25, 0.2]);
    let mut ctrl = SingularityRobust::new(
        m.clone(),
        UR5_DH,
        RegionConfig::ur5(),
        SVector::repeat(10.0),
        SVector::repeat(20.0),
        DT,
    )
    .unwrap();
    let (mut q, mut qd) = (qa, SVector::<f64, 6>::zeros());
    let mut peak: f64 = 0.0;
    let n = 1500;
    for k in 0..n {
        let s = (f64::from(k) / 1000.0).min(1.0);
        let r = slerp_path(
            &m,
            &qa,
            &qb,
            s,
            if k < 1000 { 1.0 / (1000.0 * DT) } else { 0.0 },
        );
        let o = ctrl.step(&q, &qd, &r);
        assert!(o.command.iter().all(|x| x.is_finite()));
        // semi-implicit Euler at 1 kHz (two substeps)
        for _ in 0..2 {
            let qdd = m.forward_dynamics(&mut d, &q, &qd, &o.command).unwrap();
            qd += qdd * (DT / 2.0);
            q += qd * (DT / 2.0);
        }
        peak = peak.max(qd.abs().max());
    }
    let r = slerp_path(&m, &qa, &qb, 1.0, 0.0);
    let p = m.tip_pose(&mut d, &q).translation.vector;
    println!("torque-level wrist pass: peak joint speed {peak:.3} rad/s, final position error {:.2} mm, switches {}", (p - r.position_m).norm() * 1e3, ctrl.switches());
    assert!(peak < std::f64::consts::PI);
    assert!((p - r.position_m).norm() < 0.005);
}

#[test]
fn sliding_impedance_against_model_based_with_20_percent_mass_error() {
    // Hold a rest pose against a 10 N push at the orthosis; compare the impedance error
    // of the model-free sliding controller with a model-based impedance controller whose
    // masses are wrong by ±20 %.
    let m = ur5();
    let q_rest = SVector::<f64, 6>::from([1.2, -1.6, 1.6, -1.5, -1.57, 0.0]);
    let (kd, kp): (SVector<f64, 6>, SVector<f64, 6>) =
        (SVector::repeat(30.0), SVector::repeat(100.0));
    let kf: SVector<f64, 6> = SVector::repeat(1.0);
    let push = |t: f64| {
        if (0.5..1.5).contains(&t) {
            Vector3::new(0.0, 0.0, 10.0)
        } else {
            Vector3::zeros()
        }
    };
    let run = |mode: i32| -> f64 {
        let mut d = Data::new(&m);
        // the controller's model: masses scaled (model-based), or none (model-free)
        let scale = match mode {
            1 => 1.2,
            2 => 0.8,
            _ => 1.0,
        };
        let mut bodies = *m.bodies();
        for b in &mut bodies {
            b.mass_kg *= scale;
            b.inertia_com *= scale;
        }
        let wrong = Model::new(*m.joints(), bodies, *m.last_from_tip()).unwrap();
        let mut dw = Data::new(&wrong);
        // the default preset, its gains derived from the model's bounds (eq. (22))
        let mut sl =
            SlidingImpedance::new(SlidingImpedanceConfig::for_model(&m, DT).unwrap()).unwrap();
        // bumpless transfer from the hold before (its gravity torque)
        sl.preload(&m.gravity(&mut d, &q_rest));
        let (mut q, mut qd) = (q_rest, SVector::<f64, 6>::zeros());
        // the desired impedance, integrated alongside: M_d ë + C_d ė + G_d e = −τ_d (Sharifi eq. (6))
        let (mut e_ref, mut ed_ref) = (SVector::<f64, 6>::zeros(), SVector::<f64, 6>::zeros());
        let mut err = 0.0f64;
        for k in 0..1500 {
            let t = f64::from(k) * DT;
            let f = push(t);
            let j = *m.jacobian(&mut d, &q);
            let tau_ext = j.transpose() * SVector::<f64, 6>::from([f.x, f.y, f.z, 0.0, 0.0, 0.0]);
            let tau_d = -tau_ext; // the environment's torque as the impedance model counts it
            let tau = if mode == 0 {
                sl.step(&q, &qd, &q_rest, &SVector::zeros(), &tau_d).0
            } else {
                // model-based impedance: τ = M(q)(−K_d ė − K_p e − K_f τ_d) + C q̇ + g + τ_d
                let mm = *wrong.crba(&mut dw, &q);
                let bias = wrong.rnea(&mut dw, &q, &qd, &SVector::zeros());
                let e = q - q_rest;
                mm * (-kd.component_mul(&qd) - kp.component_mul(&e) - kf.component_mul(&tau_d))
                    + bias
                    + tau_d
            };
            for _ in 0..2 {
                let qdd = m
                    .forward_dynamics(&mut d, &q, &qd, &(tau + tau_ext))
                    .unwrap();
                qd += qdd * (DT / 2.0);
                q += qd * (DT / 2.0);
                let edd = -kd.component_mul(&ed_ref)
                    - kp.component_mul(&e_ref)
                    - kf.component_mul(&tau_d);
                ed_ref += edd * (DT / 2.0);
                e_ref += ed_ref * (DT / 2.0);
            }
            err = err.max(((q - q_rest) - e_ref).abs().max());
        }
        err
    };
    let (free, heavy, light, exact) = (run(0), run(1), run(2), run(3));
    println!("impedance tracking error (max |q − q_rest − e_ref|): model-free sliding {free:.4} rad; model-based with masses ×1.2 {heavy:.4} rad, ×0.8 {light:.4} rad, exact {exact:.2e} rad");
    // the exact model realises the impedance up to the 2 ms ZOH
    assert!(exact < 1e-3, "{exact}");
    assert!(heavy > 10.0 * exact && light > 10.0 * exact);
    assert!(free < 0.05, "{free}");
}

#[test]
fn bad_supervisor_and_region_configs() {
    let mut c = SupervisorConfig::ur5(DT);
    c.torque_limit_nm[2] = 0.0;
    assert!(matches!(
        Supervisor::new(ur5(), c),
        Err(rehab::core::RehabError::OutOfRange {
            field: "torque_limit_nm",
            ..
        })
    ));
    let mut c = SupervisorConfig::ur5(DT);
    c.stale_periods = 0;
    assert!(Supervisor::new(ur5(), c).is_err());
    let mut r = RegionConfig::ur5();
    r.beta = 0.1;
    assert!(matches!(
        SingularityRobustRate::new(ur5(), UR5_DH, r, 1.0, 1.0, DT),
        Err(rehab::core::RehabError::OutOfRange { field: "beta", .. })
    ));
    let _ = (
        Matrix3::<f64>::identity(),
        UnitQuaternion::<f64>::identity(),
    );
}

/// The hold PD acts through the mass matrix with gains capped by the sampled loop's limit
/// (k_p τ² ≤ 0.1, k_d τ ≤ 0.5). Checked two ways at the REHAROB cell's τ = 30 ms and at 2 ms:
/// 1. each joint's sampled PD (a unit double integrator, ZOH, one sample of delay) by
///    `rehab-core`'s exact discrete map: spectral radius < 1, where the preset's gains as a
///    plain joint PD give ρ > 1 on the wrist (inertia M_66);
/// 2. the coupled UR5 model integrated at 1 ms under the supervisor's hold: a 0.3 rad/s
///    motion comes to rest, where the uncapped gains diverge.
#[test]
fn the_hold_is_stable_at_any_sampling_rate() {
    use nalgebra::DMatrix;
    use rehab::core::analysis::sampled::{
        ContinuousPlant, ControlLaw, DiscreteController, SampledLoop,
    };
    fn rho(inertia: f64, kp: f64, kd: f64, tau: f64) -> f64 {
        let plant = ContinuousPlant::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / inertia]),
            DMatrix::identity(2, 2),
            DMatrix::zeros(2, 0),
        )
        .unwrap();
        let pd = ControlLaw::StateSpace(DiscreteController {
            ac: DMatrix::zeros(0, 0),
            bc: DMatrix::zeros(0, 2),
            cc: DMatrix::zeros(1, 0),
            dc: DMatrix::from_row_slice(1, 2, &[-kp, -kd]),
        });
        SampledLoop::new(plant, &pd, tau, 1)
            .unwrap()
            .map()
            .unwrap()
            .spectral_radius()
    }
    fn hold_run(cfg: SupervisorConfig, capped: bool) -> f64 {
        let m = ur5();
        let mut d = Data::new(&m);
        let mut s = sup(cfg);
        let every = (cfg.dt_s / 1e-3).round() as u64;
        let (mut q, mut qd) = (q0(), SVector::<f64, 6>::repeat(0.3));
        let mut tau = m.gravity(&mut d, &q);
        let mut q_stop = None;
        let mut peak: f64 = 0.0;
        for k in 0..3000u64 {
            if k % every == 0 {
                let mut i = input(k / every);
                i.t_s = (k / every) as f64 * cfg.dt_s;
                i.q = q;
                i.qd = qd;
                i.tau_cmd = m.gravity(&mut d, &q);
                // over the 0.25 m/s TCP limit: a category-2 stop, the hold with power on
                let o = s.step(&i);
                // (the uncapped law, which the plant runs instead, diverges: the supervisor
                // then brakes, its hold needing more torque than the joints have)
                if capped {
                    assert_eq!(
                        o.state,
                        SafetyState::ProtectiveStop(StopCategory::Cat2),
                        "{:?}",
                        s.events().last()
                    );
                }
                let qs = *q_stop.get_or_insert(q);
                tau = if capped {
                    o.tau_nm
                } else {
                    // the uncapped law, as the supervisor applied it before the cap
                    (m.gravity(&mut d, &q) + cfg.hold_kp.component_mul(&(qs - q))
                        - cfg.hold_kd.component_mul(&qd))
                    .zip_map(&cfg.torque_limit_nm, |t, l| t.clamp(-l, l))
                };
            }
            let qdd = m.forward_dynamics(&mut d, &q, &qd, &tau).unwrap();
            qd += qdd * 1e-3;
            q += qd * 1e-3;
            if k >= 2000 {
                peak = peak.max(qd.abs().max());
            }
        }
        peak
    }
    let m = ur5();
    let mut d = Data::new(&m);
    let mi = m.crba(&mut d, &q0()).diagonal();
    for tau in [0.002, 0.03] {
        // the hold's own stability: no escalation to the brakes on its stopping limits
        let cfg = SupervisorConfig {
            max_stopping_time_s: 1e3,
            max_stopping_distance_m: 1e3,
            ..SupervisorConfig::ur5(tau)
        };
        let mut s = sup(cfg);
        let (kp, kd) = s.hold_gains(&q0());
        for i in 0..6 {
            let r = rho(1.0, kp[i], kd[i], tau);
            assert!(r < 1.0, "joint {} at τ = {tau}: ρ = {r}", i + 1);
        }
        let peak = hold_run(cfg, true);
        let peak_uncapped = hold_run(cfg, false);
        println!(
            "hold at τ = {} ms: gains kp {:.3?}, kd {:.3?}; joint speed over the last second \
             {peak:.1e} rad/s (uncapped: {peak_uncapped:.1e}); wrist 3: ρ {:.3} capped, {:.3} uncapped",
            tau * 1e3,
            kp.as_slice(),
            kd.as_slice(),
            rho(1.0, kp[5], kd[5], tau),
            rho(mi[5], cfg.hold_kp[5], cfg.hold_kd[5], tau)
        );
        assert!(peak < 1e-3, "{peak}");
        assert!(peak_uncapped > 1.0, "{peak_uncapped}");
        assert!(rho(mi[5], cfg.hold_kp[5], cfg.hold_kd[5], tau) > 1.0);
    }
}

/// A torque that would carry the TCP past its speed limit within the step is stopped before
/// the step (a deadbeat velocity servo reaches each sampled velocity in one physics step, so
/// a check of the state alone saw it only afterwards: 0.258 m/s against 0.25 at 1 ms);
/// holding the current motion passes.
#[test]
fn a_torque_that_would_pass_the_tcp_speed_limit_within_the_step_is_stopped_before() {
    let model = ur5();
    let mut d = Data::new(&model);
    let q = q0();
    let j = *model.jacobian(&mut d, &q);
    let ji = j.try_inverse().unwrap();
    let qd = ji * SVector::from([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let bias = model.rnea(&mut d, &q, &qd, &SVector::zeros());
    let m = *model.crba(&mut d, &q);
    let mut cfg = SupervisorConfig::ur5(DT);
    cfg.tcp_speed_limit_m_per_s = 0.25;
    cfg.tcp_speed_action = LimitAction::Stop;
    let at = |tau: SVector<f64, 6>| {
        let mut s = sup(cfg);
        let o = s.step(&SafetyInput::nominal(0.0, q, qd, tau, SVector::zeros(), 0));
        (o, s.events().last().map(|e| (e.kind, e.reason)))
    };
    // 0.2 m/s held: no event
    let (o, ev) = at(bias);
    assert_eq!((o.state, ev), (SafetyState::Normal, None));
    // 50 m/s² along the motion: 0.3 m/s after one 2 ms step
    let push = bias + m * (ji * SVector::from([50.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let (o, ev) = at(push);
    assert!(matches!(o.state, SafetyState::ProtectiveStop(_)), "{o:?}");
    assert_eq!(
        ev,
        Some((
            EventKind::TcpSpeed,
            "TCP speed would pass its limit within the step"
        ))
    );
    assert_ne!(o.tau_nm, push);
}

/// A xorshift over [−1, 1) for the tests' configurations.
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        #[allow(clippy::cast_precision_loss)]
        let u = (state >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * u - 1.0
    }
}

/// Sharifi et al.'s Property 3 bounds for the UR5 with its tooling (the whole URDF), which the
/// switching gains must cover (eq. (22), issue #29): sampled over the joint ranges, they hold
/// on configurations the sampling never saw, and the default gains meet them with a layer
/// the sampled loop takes. Printed beside the default gains with
/// `cargo test --test safety sharifi -- --nocapture`.
#[test]
fn sharifi_eq_22_bounds_of_the_ur5_with_its_tooling() {
    let arm =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "tool0").unwrap();
    let mut uniform = uniform(0x9e37_79b9_7f4a_7c15);
    let mut draw = |n: usize, scale: f64| -> Vec<SVector<f64, 6>> {
        (0..n)
            .map(|_| SVector::<f64, 6>::from_fn(|_, _| scale * uniform()))
            .collect()
    };
    let b = ModelBounds::of_model(&arm).unwrap();
    for dt in [0.001, 0.002] {
        let d = SlidingImpedanceConfig::for_model(&arm, dt).unwrap();
        if dt < 0.0015 {
            println!(
                "Sharifi eq. (22), UR5 with its F/T sensor and orthosis, as the paper bounds it: \
                 k_M = {:.3} kg·m², k_C = {:.3} kg·m², k_G = {:.2} N·m; per joint: \
                 k_M,i = {:.3?}, k_C,i = {:.3?}, k_G,i = {:.2?}, k_d,i = {:.2?}; least apparent \
                 inertias {:.4?} kg·m²",
                b.k_m,
                b.k_c,
                b.k_g,
                b.joint_k_m.as_slice(),
                b.joint_k_c.as_slice(),
                b.joint_k_g.as_slice(),
                d.k_d_nm.as_slice(),
                b.apparent_inertia_min.as_slice()
            );
        }
        println!(
            "  default gains at dt = {dt} s: K1 = {:.3?}, K2 = {:.3?}, K3 = {:.2?} N·m, \
             K = {:.2?} N·m·s/rad, layer β = {:.2?} N·m·s/rad",
            d.k1.as_slice(),
            d.k2.as_slice(),
            d.k3.as_slice(),
            d.k.as_slice(),
            d.layer_gain.as_slice()
        );
        for i in 0..6 {
            assert!(d.k1[i] >= b.joint_k_m[i] && d.k2[i] >= b.joint_k_c[i]);
            assert!(d.k3[i] >= b.joint_k_g[i] + d.k_d_nm[i]);
            // each row bound is at most the paper's norm bound
            assert!(b.joint_k_m[i] <= b.k_m && b.joint_k_c[i] <= b.k_c && b.joint_k_g[i] <= b.k_g);
        }
        // the wrist's switching gain is a small part of the shoulder's
        assert!(d.k3[5] < 0.1 * d.k3[1], "{} {}", d.k3[5], d.k3[1]);
        // the wrist's inertia limits its feedback to a few N·m·s/rad, the shoulder's to hundreds
        assert!(d.layer_gain[5] + d.k[5] < 0.02 * (d.layer_gain[1] + d.k[1]));
        // the layer's sampled loop gain stays below 1 on 2000 configurations not sampled
        let mut data = Data::new(&arm);
        let worst = draw(2000, std::f64::consts::PI)
            .iter()
            .map(|q| d.layer_loop_gain(&arm, &mut data, q).unwrap())
            .fold(0.0, f64::max);
        println!("  the layer's loop gain ρ(dt·M⁻¹(β + K)) at most {worst:.3}");
        assert!(worst < 1.0 && worst > 0.2, "{worst}");
    }
    // the issue's pose: Pinocchio's whole-tree gravity there is (.., −49.6, −30.9, −3.27, ..)
    let q = SVector::<f64, 6>::from([0.3, -1.2, 1.4, -1.6, -1.5, 0.2]);
    assert!(b.k_g >= arm.gravity(&mut Data::new(&arm), &q).norm() && b.k_g > 49.6);
    // the bounds (sampled, with their 10 % margin) hold on 3000 configurations not sampled
    let mut data = Data::new(&arm);
    let (fresh, dirs) = (draw(3000, std::f64::consts::PI), draw(20, 1.0));
    for q in &fresh {
        let m = *arm.crba(&mut data, q);
        assert!(m.symmetric_eigenvalues().amax() <= b.k_m);
        let mi = m.try_inverse().unwrap();
        let g = arm.gravity(&mut data, q);
        assert!(g.norm() <= b.k_g);
        for i in 0..6 {
            assert!(
                1.0 / mi[(i, i)] >= b.apparent_inertia_min[i],
                "joint {i}: {} < {}",
                1.0 / mi[(i, i)],
                b.apparent_inertia_min[i]
            );
            assert!(m.row(i).norm() <= b.joint_k_m[i]);
            assert!(
                g[i].abs() <= b.joint_k_g[i] + 1e-9,
                "joint {i}: {} > {}",
                g[i],
                b.joint_k_g[i]
            );
        }
    }
    for q in fresh.iter().take(300) {
        for u in &dirs {
            let c = *arm.coriolis(&mut data, q, &u.normalize());
            assert!(c.singular_values().max() <= b.k_c);
            assert!((0..6).all(|i| c.row(i).norm() <= b.joint_k_c[i] + 1e-9));
        }
    }
    // and refuse what is no bound
    let (qs, us) = (draw(10, 1.0), draw(3, 1.0));
    assert!(ModelBounds::sampled(&arm, &qs, &us, 0.9).is_err());
    assert!(ModelBounds::sampled(&arm, &[], &us, 1.0).is_err());
}

/// `SlidingImpedance::new` refuses switching gains below eq. (22)'s bounds, naming the gain,
/// its joint and the bound, unless told to accept them.
#[test]
fn gains_below_eq_22_are_refused_by_name() {
    let m = ur5();
    let d = SlidingImpedanceConfig::for_model(&m, 0.001).unwrap();
    for (field, cfg) in [
        (
            "k1",
            SlidingImpedanceConfig {
                k1: SVector::repeat(1.0),
                ..d
            },
        ),
        (
            "k2",
            SlidingImpedanceConfig {
                k2: d.k2 * 0.5,
                ..d
            },
        ),
        (
            "k3",
            SlidingImpedanceConfig {
                k3: d.k3 * 0.9,
                ..d
            },
        ),
    ] {
        let e = SlidingImpedance::new(cfg).unwrap_err();
        let rehab::core::RehabError::BelowBound {
            field: f,
            joint,
            bound,
            ..
        } = e
        else {
            panic!("{e:?}")
        };
        assert_eq!((f, joint), (field, 0));
        assert!(bound > 0.0);
        assert!(e.to_string().contains("accept_gains_below_bounds"), "{e}");
        let ok = SlidingImpedance::new(SlidingImpedanceConfig {
            accept_gains_below_bounds: true,
            ..cfg
        });
        assert!(ok.is_ok());
    }
    // k_d is in the bound of K3: a larger measurement error needs a larger K3
    let e = SlidingImpedance::new(SlidingImpedanceConfig {
        k_d_nm: d.k_d_nm * 2.0,
        ..d
    })
    .unwrap_err();
    assert!(
        e.to_string().contains("`k3`[0]") && e.to_string().contains("k_G,i + k_d,i"),
        "{e}"
    );
}

/// The default preset on the issue's case: the UR5 with its orthosis at
/// q = (0, −1.2, 1.5, −1.9, −1.57, 0), forward dynamics at 0.1 ms, the torque held 1 ms. It
/// holds the pose, and under a 10 N push at the orthosis follows the desired impedance
/// M_d ë + C_d ė + G_d e = −τ_d (Sharifi eq. (6)) within the stated error.
#[test]
fn the_default_sliding_impedance_holds_the_issues_pose() {
    let m = ur5();
    let dt = 0.001;
    let q_rest = SVector::<f64, 6>::from([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]);
    let cfg = SlidingImpedanceConfig::for_model(&m, dt).unwrap();
    let (kd, kp, kf) = (cfg.kd, cfg.kp, cfg.kf);
    let mut sl = SlidingImpedance::new(cfg).unwrap();
    let mut d = Data::new(&m);
    // bumpless transfer from the hold that held the arm before (its gravity torque)
    sl.preload(&m.gravity(&mut d, &q_rest));
    let (mut q, mut qd) = (q_rest, SVector::<f64, 6>::zeros());
    let (mut e_ref, mut ed_ref) = (SVector::<f64, 6>::zeros(), SVector::<f64, 6>::zeros());
    let (mut drift, mut err, mut peak_dev, mut settled) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..2500 {
        let t = f64::from(k) * dt;
        let f = if (1.0..2.0).contains(&t) {
            Vector3::new(0.0, 0.0, 10.0)
        } else {
            Vector3::zeros()
        };
        let j = *m.jacobian(&mut d, &q);
        let tau_ext = j.transpose() * SVector::<f64, 6>::from([f.x, f.y, f.z, 0.0, 0.0, 0.0]);
        let tau_d = -tau_ext;
        let tau = sl.step(&q, &qd, &q_rest, &SVector::zeros(), &tau_d).0;
        for _ in 0..10 {
            let qdd = m
                .forward_dynamics(&mut d, &q, &qd, &(tau + tau_ext))
                .unwrap();
            qd += qdd * (dt / 10.0);
            q += qd * (dt / 10.0);
            let edd =
                -kd.component_mul(&ed_ref) - kp.component_mul(&e_ref) - kf.component_mul(&tau_d);
            ed_ref += edd * (dt / 10.0);
            e_ref += ed_ref * (dt / 10.0);
        }
        let dev = (q - q_rest).abs().max();
        if t < 1.0 {
            drift = drift.max(dev);
        }
        peak_dev = peak_dev.max(dev);
        let e_imp = ((q - q_rest) - e_ref).abs().max();
        err = err.max(e_imp);
        if (1.8..2.0).contains(&t) {
            settled = settled.max(e_imp);
        }
    }
    println!(
        "default sliding impedance at 1 ms: drift at rest {drift:.2e} rad, under 10 N the \
         deflection peaks at {peak_dev:.4} rad, the impedance error |q − q_rest − e_ref| at \
         {err:.4} rad, {settled:.2e} rad in the push's last 0.2 s"
    );
    // stated: the rest pose held to 1 mrad; the impedance followed within 0.03 rad in the
    // transient and 10 mrad once the push has settled
    assert!(drift < 1e-3, "{drift}");
    assert!(peak_dev > 0.03, "the push moves the arm: {peak_dev}");
    assert!(err < 0.03, "{err}");
    assert!(settled < 0.01, "{settled}");
}

/// Theorem 1 on a recorded run, joint by joint: Ẇ = Σ_i z̄_i (τ_i − Δ_i) with
/// Δ = M q̈_r + C q̇_r + G (eq. (34)), and on a joint outside the boundary layer, where τ_s,i
/// is eq. (21)'s −g_i sgn(z̄_i), the gains of eq. (22) make its share at most −K_i z̄_i²
/// (eq. (37)). Δ comes from the model, which only the test knows; the run starts with the
/// arm thrown, every joint moving, and ends inside the layer, W near 0.
#[test]
fn sharifi_lyapunov_share_of_each_joint_outside_the_layer() {
    let m = ur5();
    let dt = 0.001;
    let q_rest = SVector::<f64, 6>::from([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]);
    let mut sl = SlidingImpedance::new(SlidingImpedanceConfig::for_model(&m, dt).unwrap()).unwrap();
    let c = *sl.config();
    let mut d = Data::new(&m);
    sl.preload(&m.gravity(&mut d, &q_rest));
    let (mut q, mut qd) = (
        q_rest,
        SVector::<f64, 6>::from([1.0, -1.0, 1.5, -3.0, 3.0, -3.0]),
    );
    let (mut checked, mut worst, mut w0, mut w_end) = (0, f64::NEG_INFINITY, None, 0.0);
    let mut qd_r_prev: Option<SVector<f64, 6>> = None;
    for _ in 0..3000 {
        let (tau, _) = sl.step(&q, &qd, &q_rest, &SVector::zeros(), &SVector::zeros());
        let (z, phi) = sl.sliding();
        let qd_r = qd - z;
        let mm = *m.crba(&mut d, &q);
        let w = 0.5 * (z.transpose() * mm * z)[0];
        w0.get_or_insert(w);
        w_end = w;
        if let Some(prev) = qd_r_prev {
            let qdd_r = (qd_r - prev) / dt;
            let cq = *m.coriolis(&mut d, &q, &qd);
            let delta = mm * qdd_r + cq * qd_r + m.gravity(&mut d, &q);
            for i in 0..6 {
                if z[i].abs() > phi[i] {
                    // the switching and feedback torques against Δ (the integrator's torque,
                    // held outside the layer, is part of what the switching covers)
                    let share = z[i] * (tau[i] - delta[i]);
                    let margin = share + c.k[i] * z[i] * z[i];
                    worst = worst.max(margin / z[i].abs());
                    checked += 1;
                }
            }
        }
        qd_r_prev = Some(qd_r);
        for _ in 0..10 {
            let qdd = m.forward_dynamics(&mut d, &q, &qd, &tau).unwrap();
            qd += qdd * (dt / 10.0);
            q += qd * (dt / 10.0);
        }
    }
    let (z, phi) = sl.sliding();
    println!(
        "Theorem 1 joint by joint: {checked} joint-steps outside the layer, the largest \
         (share + K z̄²)/|z̄| {worst:.3} N·m (≤ 0: eq. (37) holds); W from {:.3} J to {w_end:.2e} J",
        w0.unwrap_or(0.0)
    );
    assert!(checked >= 20, "{checked}");
    assert!(worst <= 0.0, "{worst}");
    assert!(w_end < 1e-3 * w0.unwrap_or(1.0));
    assert!((0..6).all(|i| z[i].abs() <= phi[i]), "{z:?} {phi:?}");
}
