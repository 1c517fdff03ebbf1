//! Moughamir et al.'s sagittal flexion (§4) on the full 3-D Rapier UR5: the hybrid
//! force/impedance law (eq. 7) inside task-space inverse dynamics (eq. 2), the subject of
//! eq. (11) pushing the handle, and the desired point that only moves forward.
//!
//! Inverse dynamics: τ = M(q) J⁻¹(ẍ − J̇ q̇) + C q̇ + g − Jᵀ F_s, with F_s the force the payload
//! exerts on the flange (the sensor reading), so the flange follows ẍ whatever the payload
//! does; the orientation is held by a PD on the rotation error. The contact force given to the
//! law is the sensor force with the payload's weight removed.

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::impedance::{Moughamir, MoughamirConfig};
use rehab_core::control::inverse_dynamics::task_error;
use rehab_core::control::score::Stats;
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};

use crate::session::UR5_URDF;
use crate::world::{OrthosisParams, Ur5World};

/// One flexion run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionRun {
    /// x̃max [m] (paper: 0.10 and 0.05).
    pub max_error_m: f64,
    /// f_max [N] (paper: 100).
    pub max_force_n: f64,
    /// Desired isotropic mass M_d [kg] (paper: 1).
    pub mass_kg: f64,
    /// Shoulder centre of the movement in the base frame [m].
    pub center_m: Vector3<f64>,
    /// Physics step = control period Te [s] (paper: 1 ms).
    pub dt_s: f64,
    /// Longest duration [s].
    pub max_duration_s: f64,
    /// Amplitude of the vertical disturbance [N] (paper: 20 N at 3 Hz).
    pub disturbance_n: f64,
}

impl FlexionRun {
    /// The paper's set-up with x̃max, in front of the UR5.
    #[must_use]
    pub fn paper(max_error_m: f64) -> Self {
        Self {
            max_error_m,
            max_force_n: 100.0,
            mass_kg: 1.0,
            center_m: Vector3::new(-0.1, 0.35, 0.25),
            dt_s: 0.001,
            max_duration_s: 30.0,
            disturbance_n: 20.0,
        }
    }
}

/// What a flexion run measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionResult {
    /// Mean distance to the desired point [m].
    pub mean_error_m: f64,
    /// Mean α index, 1 − ‖x̃‖/x̃max.
    pub mean_alpha: f64,
    /// Time to reach the last point [s], if reached.
    pub completed_s: Option<f64>,
    /// Peak joint speed [rad/s].
    pub peak_joint_speed_rad_per_s: f64,
}

/// The N = 1000 points of the flexion from −90° to 45° with the arm growing from 50 to 60 cm
/// (shoulder-axis misalignment), in the sagittal (x, z) plane through `center`.
#[must_use]
pub fn trajectory(center: &Vector3<f64>) -> Vec<Vector3<f64>> {
    (0..1000)
        .map(|i| {
            let f = f64::from(i) / 999.0;
            let th = (-90.0 + 135.0 * f).to_radians();
            let l = 0.5 + 0.1 * f;
            center + Vector3::new(l * th.cos(), 0.0, l * th.sin())
        })
        .collect()
}

/// Run it; `each(t, q, q̇, τ, F_patient)` at every step, returning false stops.
///
/// # Errors
/// When the start is out of reach or Rapier refuses a joint.
#[allow(clippy::too_many_lines)]
pub fn run_with(
    r: &FlexionRun,
    each: &mut dyn FnMut(
        f64,
        &SVector<f64, 6>,
        &SVector<f64, 6>,
        &SVector<f64, 6>,
        &Vector3<f64>,
    ) -> bool,
) -> anyhow::Result<FlexionResult> {
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut d = Data::new(&arm);
    let traj = trajectory(&r.center_m);
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
    let mut t0 = Matrix4::identity();
    t0.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    t0[(0, 3)] = traj[0].x;
    t0[(1, 3)] = traj[0].y;
    t0[(2, 3)] = traj[0].z;
    let q0 = inverse_kinematics_nearest(
        &UR5_DH,
        &t0,
        &SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]),
    )?;
    // a light, stiff cuff: the subject's hand is on the end-effector
    let orth = OrthosisParams {
        s1_n_per_m: 2e5,
        d1_n_s_per_m: 20.0,
        s2_n_per_m: 5000.0,
        d2_n_s_per_m: 50.0,
        m2_kg: 0.3,
        sensor_mass_kg: 0.05,
        ..OrthosisParams::default()
    };
    let payload = orth.m2_kg + orth.sensor_mass_kg;
    let mut w = Ur5World::new(&arm, orth, &q0, r.dt_s, 1, 0.0)?;
    let mut ctrl = Moughamir::new(MoughamirConfig {
        gravity_m_per_s2: arm.gravity_m_per_s2,
        ..MoughamirConfig::tuned(r.mass_kg, r.max_force_n, r.max_error_m)?
    })?;
    let (mut err, mut alpha) = (Stats::default(), Stats::default());
    let mut peak: f64 = 0.0;
    let mut completed = None;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (r.max_duration_s / r.dt_s).round() as u64;
    let mut f_pat = Vector3::zeros();
    for k in 0..n {
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * r.dt_s;
        let (q, qd) = w.joint_state();
        let jd = *arm.jacobian_dot(&mut d, &q, &qd);
        let j = d.jacobian;
        let x = d.tip_pos;
        let twist = j * qd;
        let xd = Vector3::new(twist[0], twist[1], twist[2]);
        let f_flange = w.flange_rotation() * w.sensor_force_in_sensor();
        // the contact force on the end-effector: the sensor force less the payload's weight
        let f_contact = f_flange - arm.gravity_m_per_s2 * payload;
        let o = ctrl.step(&traj, &x, &xd, &f_contact);
        err.add((x - o.x_desired_m).norm());
        alpha.add(o.alpha_index);
        if o.index + 1 >= traj.len() && completed.is_none() {
            completed = Some(t);
            break;
        }
        let e = task_error(&x, &d.tip_rot, &x, &rot);
        let a = SVector::<f64, 6>::from([
            o.accel_m_per_s2.x,
            o.accel_m_per_s2.y,
            o.accel_m_per_s2.z,
            -100.0 * e[3] - 20.0 * twist[3],
            -100.0 * e[4] - 20.0 * twist[4],
            -100.0 * e[5] - 20.0 * twist[5],
        ]);
        let Some(ji) = j.try_inverse() else {
            anyhow::bail!("singular Jacobian at t = {t:.3} s");
        };
        let a_q = ji * (a - jd * qd);
        let m = *arm.crba(&mut d, &q);
        let bias = arm.rnea(&mut d, &q, &qd, &SVector::zeros());
        let tau = m * a_q + bias
            - j.transpose()
                * SVector::<f64, 6>::from([f_flange.x, f_flange.y, f_flange.z, 0.0, 0.0, 0.0]);
        // the subject of eq. (11): 1 N toward the next point, gravity compensated (M_d g),
        // and the vertical disturbance
        let next = traj[(o.index + 1).min(traj.len() - 1)];
        let to_next = next - x;
        let dir = if to_next.norm() > 0.0 {
            to_next / to_next.norm()
        } else {
            Vector3::zeros()
        };
        f_pat = dir - arm.gravity_m_per_s2 * r.mass_kg
            + Vector3::new(
                0.0,
                0.0,
                r.disturbance_n * (6.0 * std::f64::consts::PI * t).sin(),
            );
        w.set_patient_force(&f_pat);
        w.set_joint_torques(&tau);
        peak = peak.max(qd.abs().max());
        if !each(t, &q, &qd, &tau, &f_pat) {
            break;
        }
        w.step();
    }
    let _ = f_pat;
    Ok(FlexionResult {
        mean_error_m: err.mean(),
        mean_alpha: alpha.mean(),
        completed_s: completed,
        peak_joint_speed_rad_per_s: peak,
    })
}
