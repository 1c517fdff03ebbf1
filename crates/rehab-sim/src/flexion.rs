//! Moughamir et al.'s sagittal flexion (§4) on the full 3-D Rapier UR5: the hybrid
//! force/impedance law (eq. 7) inside task-space inverse dynamics (eq. 2), the subject of
//! eq. (11) pushing the handle, and the desired point that only moves forward.
//!
//! Inverse dynamics: τ = M(q) J⁻¹(ẍ − J̇ q̇) + C q̇ + g − Jᵀ F_s, with F_s the force the payload
//! exerts on the flange (the sensor reading), so the flange follows ẍ whatever the payload
//! does; the orientation is held by a stiff PD on the rotation error. The contact force given
//! to the law is the sensor force with the payload's weight removed. The controller runs at
//! τ with a ZOH on the torques and d samples of delay, as the other sessions.
//!
//! Where it stands: the movement is placed where the UR5 sweeps it with its shoulder joints
//! and the flange pointing down (the wrist stays at q5 = ±π/2, far from its singularity).

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::blocks::DelayLine;
use rehab_core::control::impedance::{Moughamir, MoughamirConfig, MoughamirOutput};
use rehab_core::control::inverse_dynamics::task_error;
use rehab_core::control::score::Stats;
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};

use crate::session::UR5_URDF;
use crate::world::{OrthosisParams, Ur5World};

/// Orientation hold [1/s²], [1/s]: ω = 50 rad/s, critically damped. The payload's moment
/// about the flange is not measured (the sensor model gives forces), so the hold must be
/// stiff against it: at 100 rad/s² per rad the wrist drifts into its singularity within a
/// second once the subject pushes.
const ROT_KP: f64 = 2500.0;
const ROT_KD: f64 = 100.0;

/// The movement: N points from `start_deg` to `end_deg` about `center_m` in the base xz
/// plane, the radius growing linearly from `radius_start_m` to `radius_end_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionPath {
    /// The shoulder: centre of the movement [m], base frame.
    pub center_m: Vector3<f64>,
    /// Radius at the start [m] (paper 0.5).
    pub radius_start_m: f64,
    /// Radius at the end [m] (paper 0.6).
    pub radius_end_m: f64,
    /// Start angle [deg] from the horizontal, + up (paper −90).
    pub start_deg: f64,
    /// End angle [deg] (paper 45).
    pub end_deg: f64,
    /// Number of points N (paper 1000).
    pub points: usize,
}

impl FlexionPath {
    /// The paper's movement about `center_m`.
    #[must_use]
    pub const fn paper(center_m: Vector3<f64>) -> Self {
        Self {
            center_m,
            radius_start_m: 0.5,
            radius_end_m: 0.6,
            start_deg: -90.0,
            end_deg: 45.0,
            points: 1000,
        }
    }

    /// The points [m] (built once, before the loop).
    #[must_use]
    pub fn trajectory(&self) -> Vec<Vector3<f64>> {
        let n = self.points.max(2);
        (0..n)
            .map(|i| {
                #[allow(clippy::cast_precision_loss)]
                let f = i as f64 / (n - 1) as f64;
                let th = (self.start_deg + (self.end_deg - self.start_deg) * f).to_radians();
                let l = self.radius_start_m + (self.radius_end_m - self.radius_start_m) * f;
                self.center_m + Vector3::new(l * th.cos(), 0.0, l * th.sin())
            })
            .collect()
    }
}

/// One flexion run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionRun {
    /// x̃max [m] (paper: 0.10 and 0.05).
    pub max_error_m: f64,
    /// f_max [N] (paper: 100).
    pub max_force_n: f64,
    /// Desired isotropic mass M_d [kg] (paper: 1).
    pub mass_kg: f64,
    /// The movement.
    pub path: FlexionPath,
    /// Physics step [s] (paper's Te: 1 ms).
    pub dt_s: f64,
    /// Controller period τ [s], a whole multiple of `dt_s` (paper: = Te).
    pub tau_s: f64,
    /// Samples of delay on the torque command.
    pub delay_samples: usize,
    /// Longest duration [s].
    pub max_duration_s: f64,
    /// Amplitude of the vertical disturbance [N] (paper: 20 N).
    pub disturbance_n: f64,
    /// Its frequency [Hz] (paper: 3 Hz, sin(6πt)).
    pub disturbance_hz: f64,
    /// The hand's attachment: sensor and cuff (a light, stiff one by default).
    pub orthosis: OrthosisParams,
}

impl FlexionRun {
    /// The paper's set-up with x̃max, beside the UR5 where its shoulder joints sweep it.
    #[must_use]
    pub fn paper(max_error_m: f64) -> Self {
        Self {
            max_error_m,
            max_force_n: 100.0,
            mass_kg: 1.0,
            path: FlexionPath::paper(Vector3::new(-0.05, 0.35, 0.05)),
            dt_s: 0.001,
            tau_s: 0.001,
            delay_samples: 0,
            max_duration_s: 30.0,
            disturbance_n: 20.0,
            disturbance_hz: 3.0,
            orthosis: Self::cuff(),
        }
    }

    /// The hand on the end-effector through a light, stiff cuff: sensor 2e5 N/m (20 N·s/m,
    /// 0.05 kg), cuff 5000 N/m (50 N·s/m), 0.3 kg of handle.
    #[must_use]
    pub fn cuff() -> OrthosisParams {
        OrthosisParams {
            s1_n_per_m: 2e5,
            d1_n_s_per_m: 20.0,
            s2_n_per_m: 5000.0,
            d2_n_s_per_m: 50.0,
            m2_kg: 0.3,
            sensor_mass_kg: 0.05,
            ..OrthosisParams::default()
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
    /// Peak joint torque [N·m].
    pub peak_torque_nm: f64,
}

/// What a run reports at each physics step, for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionStep {
    /// Time [s].
    pub t_s: f64,
    /// Joint positions [rad].
    pub q: [f64; 6],
    /// Joint velocities [rad/s].
    pub qd: [f64; 6],
    /// Applied torques [N·m].
    pub tau: [f64; 6],
    /// The subject's force on the handle, base frame [N].
    pub subject_n: [f64; 3],
    /// At a controller sample: the law's output and the flange's distance to x_d [m].
    pub sample: Option<(MoughamirOutput, f64)>,
}

/// Run it; `each` at every physics step, returning false stops.
///
/// # Errors
/// When the start is out of reach, Rapier refuses a joint, or the Jacobian turns singular.
#[allow(clippy::too_many_lines)]
pub fn run_with(
    r: &FlexionRun,
    each: &mut dyn FnMut(&FlexionStep) -> bool,
) -> anyhow::Result<FlexionResult> {
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut d = Data::new(&arm);
    let traj = r.path.trajectory();
    // flange pointing down: the wrist stays at q5 = ±π/2, far from its singularity, over
    // the whole sweep of the base joint
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let mut t0 = Matrix4::identity();
    t0.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    t0[(0, 3)] = traj[0].x;
    t0[(1, 3)] = traj[0].y;
    t0[(2, 3)] = traj[0].z;
    let q0 = inverse_kinematics_nearest(
        &UR5_DH,
        &t0,
        &SVector::from([1.2, -1.6, 1.6, -1.57, -1.57, 0.0]),
    )?;
    let orth = r.orthosis;
    let payload = orth.m2_kg + orth.sensor_mass_kg;
    let mut w = Ur5World::new(&arm, orth, &q0, r.dt_s, 1, 0.0)?;
    let mut ctrl = Moughamir::new(MoughamirConfig {
        gravity_m_per_s2: arm.gravity_m_per_s2,
        ..MoughamirConfig::tuned(r.mass_kg, r.max_force_n, r.max_error_m)?
    })?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ratio = ((r.tau_s / r.dt_s).round() as u64).max(1);
    let g0 = arm.gravity(&mut d, &q0);
    let mut delay = DelayLine::<SVector<f64, 6>, 8>::new(r.delay_samples, g0)?;
    let mut tau = g0;
    let (mut err, mut alpha) = (Stats::default(), Stats::default());
    let (mut peak, mut peak_tau): (f64, f64) = (0.0, 0.0);
    let mut completed = None;
    let mut index = 0usize;
    let mut x_flange = traj[0];
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (r.max_duration_s / r.dt_s).round() as u64;
    for k in 0..n {
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * r.dt_s;
        let (q, qd) = w.joint_state();
        let mut sample = None;
        if k % ratio == 0 {
            let jd = *arm.jacobian_dot(&mut d, &q, &qd);
            let j = d.jacobian;
            let x = d.tip_pos;
            x_flange = x;
            let twist = j * qd;
            let xd = Vector3::new(twist[0], twist[1], twist[2]);
            let f_flange = w.flange_rotation() * w.sensor_force_in_sensor();
            // the contact force on the end-effector: the sensor force less the payload's weight
            let f_contact = f_flange - arm.gravity_m_per_s2 * payload;
            let o = ctrl.step(&traj, &x, &xd, &f_contact);
            index = o.index;
            let dist = (x - o.x_desired_m).norm();
            err.add(dist);
            alpha.add(o.alpha_index);
            sample = Some((o, dist));
            if o.index + 1 >= traj.len() {
                completed = Some(t);
            }
            let e = task_error(&x, &d.tip_rot, &x, &rot);
            let a = SVector::<f64, 6>::from([
                o.accel_m_per_s2.x,
                o.accel_m_per_s2.y,
                o.accel_m_per_s2.z,
                -ROT_KP * e[3] - ROT_KD * twist[3],
                -ROT_KP * e[4] - ROT_KD * twist[4],
                -ROT_KP * e[5] - ROT_KD * twist[5],
            ]);
            let Some(ji) = j.try_inverse() else {
                anyhow::bail!("singular Jacobian at t = {t:.3} s");
            };
            let a_q = ji * (a - jd * qd);
            let m = *arm.crba(&mut d, &q);
            let bias = arm.rnea(&mut d, &q, &qd, &SVector::zeros());
            let cmd = m * a_q + bias
                - j.transpose()
                    * SVector::<f64, 6>::from([f_flange.x, f_flange.y, f_flange.z, 0.0, 0.0, 0.0]);
            tau = delay.step(cmd);
            peak_tau = peak_tau.max(cmd.abs().max());
        }
        // the subject of eq. (11): 1 N toward the next point, gravity compensated (M_d g),
        // and the vertical disturbance
        let next = traj[(index + 1).min(traj.len() - 1)];
        let to_next = next - x_flange;
        let dir = if to_next.norm() > 0.0 {
            to_next / to_next.norm()
        } else {
            Vector3::zeros()
        };
        let f_pat = dir - arm.gravity_m_per_s2 * r.mass_kg
            + Vector3::new(
                0.0,
                0.0,
                r.disturbance_n * (2.0 * std::f64::consts::PI * r.disturbance_hz * t).sin(),
            );
        w.set_patient_force(&f_pat);
        w.set_joint_torques(&tau);
        peak = peak.max(qd.abs().max());
        let step = FlexionStep {
            t_s: t,
            q: q.into(),
            qd: qd.into(),
            tau: tau.into(),
            subject_n: f_pat.into(),
            sample,
        };
        if !each(&step) || completed.is_some() {
            break;
        }
        w.step();
    }
    Ok(FlexionResult {
        mean_error_m: err.mean(),
        mean_alpha: alpha.mean(),
        completed_s: completed,
        peak_joint_speed_rad_per_s: peak,
        peak_torque_nm: peak_tau,
    })
}
