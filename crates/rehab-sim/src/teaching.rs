//! The teaching-in case of Kovács & Stépán run on the full 3-D Rapier UR5: the therapist
//! pushes the orthosis handle along a horizontal Cartesian axis; the Kovács–Stépán law (eq. 3)
//! commands the TCP velocity along that axis from the sampled sensor force, held by a ZOH
//! with d samples of delay; the industrial robot's inner loop is modelled explicitly as a
//! joint velocity servo at the physics rate.
//!
//! **Inner loop.** A computed-torque velocity servo, τ = M(q)(q̇_c − q̇)/dt + C q̇ + g − Jᵀ F_s,
//! with q̇_c = J⁻¹ (v·e_axis) and F_s the force the payload exerts on the flange (the sensor
//! reading): a deadbeat servo that reaches the commanded joint velocity in one physics step,
//! as the stiff inner loop of an industrial controller does. The arm's own dynamics, the
//! 0.3 kg sensor body, both springs and the handle are Rapier's.

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::force::KovacsStepan1;
use rehab_core::control::guard::{GuardConfig, GuardOutput, StabilityGuard};
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};

use crate::human_arm::{ArmCfg, HumanArm};
use crate::scenario::SensorCfg;
use crate::sensor::FtSensor;
use crate::session::UR5_URDF;
use crate::world::{OrthosisParams, Ur5World};

/// One teaching-in run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeachingInRun {
    /// Force gain kp [s/kg].
    pub kp_s_per_kg: f64,
    /// Controller period τ [s] (a whole multiple of `dt_s`).
    pub tau_s: f64,
    /// Delay d [samples].
    pub delay_samples: usize,
    /// Therapist force F0 [N] along the axis.
    pub force_n: f64,
    /// F0 is applied for t < `force_until_s` [s].
    pub force_until_s: f64,
    /// A therapist's profile of steps and ramps instead of F0 (overrides `force_n`/`until`).
    pub profile: Option<crate::patient::Profile>,
    /// Duration [s].
    pub duration_s: f64,
    /// Physics step [s].
    pub dt_s: f64,
    /// The device (the case study: m2 = 3 kg, s2 = 1200 N/m, s1 = 3.7e6 N/m).
    pub orthosis: OrthosisParams,
    /// A patient's articulated arm in the cuff instead of (or besides) the therapist's force.
    pub arm: Option<ArmLoad>,
    /// The online stability guard scheduling kp (`None`: kp fixed).
    pub guard: Option<GuardConfig>,
    /// The F/T sensor between the compliance and the law (bias, noise, saturation,
    /// dropouts) and its seed; `None`: the ideal sensor (the compliance's force exactly).
    /// When a sample saturates, the protective stop cuts the law and the inner servo holds
    /// the TCP still (zero commanded speed) for the rest of the run.
    pub sensor: Option<(SensorCfg, u64)>,
}

/// A patient's articulated arm ([`HumanArm`]) strapped to the handle by the cuff, leading the
/// robot: the patient's voluntary target starts at the wrist and moves `cfg.reach_m` [m]
/// along the force axis over `cfg.reach_s` [s] (a slow forward reach), then stays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLoad {
    /// The arm.
    pub cfg: ArmCfg,
    /// Shoulder joint centre relative to the handle's start, base frame [m], when
    /// `cfg.shoulder_m` (absolute) is not set.
    pub shoulder_from_handle_m: Vector3<f64>,
}

impl ArmLoad {
    /// The arm with the shoulder 0.35 m behind and 0.2 m above the handle's start: the
    /// elbow bent, the forearm pointing forward along the force axis (base x).
    #[must_use]
    pub fn behind_handle(cfg: ArmCfg) -> Self {
        Self {
            cfg,
            shoulder_from_handle_m: Vector3::new(-0.35, 0.0, 0.2),
        }
    }
}

impl TeachingInRun {
    /// The case study (Kovács & Stépán eq. (37)) at gain `kp`: τ = 30 ms, d = 1, undamped relaxer.
    #[must_use]
    pub fn case_study(kp_s_per_kg: f64) -> Self {
        Self {
            kp_s_per_kg,
            tau_s: 0.03,
            delay_samples: 1,
            force_n: 1.0,
            force_until_s: f64::INFINITY,
            profile: None,
            duration_s: 2.0,
            dt_s: 0.0001,
            // the analysis' device: a massless node between sensor and relaxer (0.01 kg here)
            orthosis: OrthosisParams {
                d1_n_s_per_m: 0.0,
                d2_n_s_per_m: 0.0,
                sensor_mass_kg: 0.01,
                ..OrthosisParams::default()
            },
            arm: None,
            guard: None,
            sensor: None,
        }
    }
}

/// The articulated arm at one physics step (shoulder, elbow).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSample {
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub qd: [f64; 2],
    /// The patient's joint torques [N·m].
    pub tau: [f64; 2],
    /// The stretch-reflex part of them [N·m].
    pub reflex_nm: [f64; 2],
}

/// What a run reports at each physics step, for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Time [s].
    pub t_s: f64,
    /// Joint positions [rad].
    pub q: [f64; 6],
    /// Joint velocities [rad/s].
    pub qd: [f64; 6],
    /// Applied torques [N·m].
    pub tau: [f64; 6],
    /// The therapist's force on the handle, base frame [N].
    pub therapist_n: [f64; 3],
    /// At a controller sample: the sensed force along the axis [N] and the commanded TCP
    /// speed [m/s].
    pub sample: Option<(f64, f64)>,
    /// At a controller sample with the guard on: its output (the gain used at this sample).
    pub guard: Option<GuardOutput>,
    /// With an articulated arm: its state.
    pub arm: Option<ArmSample>,
    /// The protective stop has happened (at this step or before).
    pub stopped: bool,
}

/// The sampled force error along the axis: (t [s], F [N]) at each controller sample, where F
/// is the sensed force along the axis minus its initial value (the payload's static load).
///
/// # Errors
/// When the start pose is out of reach or Rapier refuses a joint.
pub fn run(r: &TeachingInRun) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    run_with(r, &mut |_| true)
}

/// As [`run`], calling `each` at every physics step; `each` returning false stops the run.
///
/// # Errors
/// As [`run`].
#[allow(clippy::too_many_lines)]
pub fn run_with(
    r: &TeachingInRun,
    each: &mut dyn FnMut(&Step) -> bool,
) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut d = Data::new(&arm);
    // flange pointing down, axis = base x, start in front of the robot
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let mut t0 = Matrix4::identity();
    t0.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    t0[(0, 3)] = 0.35;
    t0[(1, 3)] = 0.25;
    t0[(2, 3)] = 0.35;
    let q0 = inverse_kinematics_nearest(
        &UR5_DH,
        &t0,
        &SVector::from([0.5, -1.4, 1.6, -1.8, -1.57, 0.0]),
    )?;
    let mut w = Ur5World::new(&arm, r.orthosis, &q0, r.dt_s, 1, 0.0)?;
    let axis = Vector3::x();
    let mut guard = r.guard.map(StabilityGuard::new).transpose()?;
    let kp0 = guard
        .as_mut()
        .map_or(r.kp_s_per_kg, |g| g.step(0.0, 0.0).kp_s_per_kg);
    let mut ks = KovacsStepan1::new(kp0, r.delay_samples)?;
    let (h0, _) = w.handle_state();
    let mut human = match r.arm {
        Some(a) => {
            let shoulder = a
                .cfg
                .shoulder_m
                .map_or(h0 + a.shoulder_from_handle_m, Vector3::from);
            Some((HumanArm::new(a.cfg, shoulder, &h0, r.dt_s)?, a))
        }
        None => None,
    };
    let defl0 = w.relaxer_deflection().dot(&axis);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ratio = (r.tau_s / r.dt_s).round() as u64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (r.duration_s / r.dt_s).round() as u64;
    let f_static = (w.flange_rotation() * w.sensor_force_in_sensor()).dot(&axis);
    let mut sensor = r.sensor.as_ref().map(|(c, seed)| FtSensor::new(c, *seed));
    let mut v_cmd = 0.0;
    let mut stopped = false;
    let (mut ts, mut fs) = (Vec::new(), Vec::new());
    let mut sample;
    for k in 0..n {
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * r.dt_s;
        let (q, qd) = w.joint_state();
        let f_flange = w.flange_rotation() * w.sensor_force_in_sensor();
        sample = None;
        let mut guard_out = None;
        if k % ratio == 0 {
            // the sensed force (positive when the TCP leads the handle) and the handle speed
            let (f_meas, saturated) = match sensor.as_mut() {
                Some(s) => {
                    let o = s.sample(&w.sensor_force_in_sensor());
                    (w.flange_rotation() * o.force_n, o.saturated)
                }
                None => (f_flange, false),
            };
            let force = -(f_meas.dot(&axis) - f_static);
            let (_, hv) = w.handle_state();
            if let Some(g) = guard.as_mut() {
                // the relaxer's deflection along the axis, the compliance the force acts
                // through: TCP minus handle, from the same handle measurement that feeds
                // the law's ẋ2 term
                let delta = -(w.relaxer_deflection().dot(&axis) - defl0);
                let out = g.step(force, delta);
                ks.set_gain(out.kp_s_per_kg)?;
                guard_out = Some(out);
            }
            let (v, _) = ks.step(force, hv.dot(&axis));
            stopped |= saturated || !force.is_finite();
            v_cmd = if stopped { 0.0 } else { v };
            ts.push(t);
            fs.push(force);
            sample = Some((force, v));
        }
        // the inner joint velocity servo at the physics rate
        let j = *arm.jacobian(&mut d, &q);
        let twist = SVector::<f64, 6>::from([
            v_cmd * axis.x,
            v_cmd * axis.y,
            v_cmd * axis.z,
            0.0,
            0.0,
            0.0,
        ]);
        let qd_cmd = j.try_inverse().map_or(SVector::zeros(), |ji| ji * twist);
        let m = *arm.crba(&mut d, &q);
        let bias = arm.rnea(&mut d, &q, &qd, &SVector::zeros());
        let f_on_flange =
            SVector::<f64, 6>::from([f_flange.x, f_flange.y, f_flange.z, 0.0, 0.0, 0.0]);
        let jt = arm.jacobian(&mut d, &q).transpose();
        let tau = m * ((qd_cmd - qd) / r.dt_s) + bias - jt * f_on_flange;
        w.set_joint_torques(&tau);
        let mut f_ther = axis
            * match r.profile {
                Some(p) => p.at(t),
                None if t < r.force_until_s => r.force_n,
                None => 0.0,
            };
        let mut arm_out = None;
        if let Some((h, a)) = human.as_mut() {
            // the patient's reach: the target moves along the axis, then stays
            let (hp, hv) = w.handle_state();
            let f_cuff = h.cuff_force_on_handle(&hp, &hv);
            let s = if a.cfg.reach_s > 0.0 {
                (t / a.cfg.reach_s).min(1.0)
            } else {
                1.0
            };
            let target = h0 + axis * (a.cfg.reach_m * s);
            h.step(t, &target, &f_cuff);
            f_ther += f_cuff;
            arm_out = Some(ArmSample {
                q: h.q.into(),
                qd: h.qd.into(),
                tau: h.tau_patient.into(),
                reflex_nm: h.reflex_nm.into(),
            });
        }
        w.set_patient_force(&f_ther);
        let step = Step {
            t_s: t,
            q: q.into(),
            qd: qd.into(),
            tau: tau.into(),
            therapist_n: f_ther.into(),
            sample,
            guard: guard_out,
            arm: arm_out,
            stopped,
        };
        if !each(&step) {
            break;
        }
        w.step();
    }
    Ok((ts, fs))
}
