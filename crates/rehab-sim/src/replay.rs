//! Teaching-in, then therapy replay (Kovács & Stépán §1): the therapist guides the orthosis
//! under the sampled Kovács–Stépán law ([`crate::teaching`]) while the TCP path and the
//! F/T forces are recorded ([`TeachingInRecorder`]); the robot then replays the recorded
//! path in therapy, with the recorded forces plus a margin as the supervisor's taught
//! thresholds that trigger the protective stop.
//!
//! **Inner loop.** The replay commands joint positions, so the industrial robot's inner loop
//! is a joint position servo at the physics rate: τ = M(q)(ω²(q_c − q) + 2ω(q̇_c − q̇)) +
//! C q̇ + g − Jᵀ F_s (computed torque, F_s the payload's force on the flange). The outer loop
//! at τ moves the commanded point along the recorded path by arc length, forward and back,
//! with a cosine speed profile per leg, and turns it into q_c by the UR5's analytic IK
//! (nearest branch).

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::teach::{TaughtPath, TeachingInRecorder};
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::supervisor::{SafetyInput, SafetyState, Supervisor, SupervisorConfig};

use crate::session::UR5_URDF;
use crate::teaching::{run_with as teach_with, Step as TeachStep, TeachingInRun};
use crate::world::Ur5World;

/// A teaching-in, then a replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeachReplayRun {
    /// The teaching-in phase (therapist, gain, device, duration).
    pub teach: TeachingInRun,
    /// Largest replay speed along the path [m/s].
    pub speed_m_per_s: f64,
    /// Forward-and-back legs of the replay.
    pub repeats: usize,
    /// Position-servo bandwidth ω [rad/s].
    pub servo_omega_rad_per_s: f64,
    /// Margin on the recorded peak forces for the taught thresholds (0.5: +50 %).
    pub threshold_margin: f64,
    /// A push on the handle during the replay [N] along base x (0: none), to show the taught
    /// threshold at work.
    pub push_n: f64,
    /// When the push starts [s into the replay]; it lasts 0.2 s.
    pub push_at_s: f64,
}

/// What the two phases measured.
#[derive(Debug, Clone, PartialEq)]
pub struct TeachReplayResult {
    /// The taught path and thresholds.
    pub taught: TaughtPath,
    /// Length of the taught path [m].
    pub path_length_m: f64,
    /// Teaching-in duration [s].
    pub teach_s: f64,
    /// Replay duration [s].
    pub replay_s: f64,
    /// Mean and peak distance of the flange to the commanded point during the replay [m].
    pub mean_tracking_error_m: f64,
    /// Peak tracking error [m].
    pub peak_tracking_error_m: f64,
    /// Legs completed.
    pub legs_completed: usize,
    /// Supervisor events during the replay.
    pub safety_events: usize,
    /// Final supervisor state.
    pub safety_state: SafetyState,
}

/// One replay step, for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayStep {
    /// Time since the start of teaching-in [s].
    pub t_s: f64,
    /// Joint positions [rad].
    pub q: [f64; 6],
    /// Joint velocities [rad/s].
    pub qd: [f64; 6],
    /// Applied torques [N·m].
    pub tau: [f64; 6],
    /// The force on the handle, base frame [N].
    pub handle_force_n: [f64; 3],
    /// The flange's distance to the commanded point [m].
    pub tracking_error_m: f64,
}

/// Either phase's step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PhaseStep<'a> {
    /// Teaching-in.
    Teach(&'a TeachStep),
    /// Replay.
    Replay(&'a ReplayStep),
}

/// The point at arc length `s` [m] on a polyline with cumulative lengths `cum`.
fn at_length(points: &[Vector3<f64>], cum: &[f64], s: f64) -> Vector3<f64> {
    let s = s.clamp(0.0, cum.last().copied().unwrap_or(0.0));
    let i = cum
        .partition_point(|c| *c < s)
        .clamp(1, points.len().max(2) - 1);
    let (c0, c1) = (cum[i - 1], cum[i]);
    let w = if c1 > c0 { (s - c0) / (c1 - c0) } else { 0.0 };
    points[i - 1] + (points[i] - points[i - 1]) * w
}

/// Run both phases; `each` at every physics step of either, returning false stops.
///
/// # Errors
/// When a pose is out of reach, Rapier refuses a joint, the supervisor configuration is
/// refused, or teaching-in recorded fewer than two path points.
#[allow(clippy::too_many_lines)]
pub fn run_with(
    r: &TeachReplayRun,
    each: &mut dyn FnMut(PhaseStep<'_>) -> bool,
) -> anyhow::Result<TeachReplayResult> {
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut d = Data::new(&arm);
    // phase 1: teaching-in, recording the TCP path and the forces at each sample
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let capacity = ((r.teach.duration_s / r.teach.tau_s).ceil() as usize).max(2) + 1;
    let mut rec = TeachingInRecorder::new(capacity, 0.002)?;
    let mut stopped = false;
    let mut teach_s = 0.0;
    teach_with(&r.teach, &mut |st| {
        teach_s = st.t_s;
        if let Some((force, _)) = st.sample {
            let q = SVector::from(st.q);
            let tcp = arm.tip_pose(&mut d, &q).translation.vector;
            rec.record(
                st.t_s,
                &tcp,
                &SVector::from([force, 0.0, 0.0, 0.0, 0.0, 0.0]),
            );
        }
        let go = each(PhaseStep::Teach(st));
        stopped |= !go;
        go
    })?;
    let mut taught = rec.finish(r.threshold_margin);
    // axes the therapist did not load get a floor (1 N, 0.5 N·m) so the thresholds are valid
    for i in 0..6 {
        taught.thresholds[i] = taught.thresholds[i].max(if i < 3 { 1.0 } else { 0.5 });
    }
    let pts = taught.points.clone();
    if pts.len() < 2 {
        anyhow::bail!(
            "teaching-in recorded {} path point(s); the therapist must move the handle",
            pts.len()
        );
    }
    let mut cum = Vec::with_capacity(pts.len());
    let mut acc = 0.0;
    cum.push(0.0);
    for w in pts.windows(2) {
        acc += (w[1] - w[0]).norm();
        cum.push(acc);
    }
    let length = acc;
    // phase 2: replay with the position servo and the taught thresholds
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let pose = |p: &Vector3<f64>| {
        let mut t = Matrix4::identity();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
        t[(0, 3)] = p.x;
        t[(1, 3)] = p.y;
        t[(2, 3)] = p.z;
        t
    };
    let seed = SVector::from([0.5, -1.4, 1.6, -1.8, -1.57, 0.0]);
    let q0 = inverse_kinematics_nearest(&UR5_DH, &pose(&pts[0]), &seed)?;
    let t = &r.teach;
    let mut w = Ur5World::new(&arm, t.orthosis, &q0, t.dt_s, 1, 0.0)?;
    let payload = t.orthosis.sensor_mass_kg + t.orthosis.m2_kg;
    let mut sup = Supervisor::new(
        arm.clone(),
        SupervisorConfig {
            taught_thresholds: Some(taught.thresholds),
            taught_norm_n: Some(taught.force_norm_threshold_n.max(1.0)),
            ..SupervisorConfig::ur5(t.tau_s)
        },
    )?;
    let leg_s = std::f64::consts::FRAC_PI_2 * length / r.speed_m_per_s.max(1e-6);
    #[allow(clippy::cast_precision_loss)]
    let replay_s = leg_s * r.repeats as f64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ratio = ((t.tau_s / t.dt_s).round() as u64).max(1);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (replay_s / t.dt_s).round() as u64;
    let (w2, zeta2) = (
        r.servo_omega_rad_per_s.powi(2),
        2.0 * r.servo_omega_rad_per_s,
    );
    let (mut q_c, mut qd_c) = (q0, SVector::<f64, 6>::zeros());
    let mut tau;
    let (mut err_sum, mut err_peak, mut count) = (0.0, 0.0f64, 0u64);
    let mut target = pts[0];
    let mut seq = 0u64;
    let mut state = SafetyState::Normal;
    let mut legs = 0usize;
    let limits = SupervisorConfig::ur5(t.tau_s).torque_limit_nm;
    let mut frozen = false;
    let mut brake = false;
    for k in 0..n {
        if stopped {
            break;
        }
        #[allow(clippy::cast_precision_loss)]
        let tr = k as f64 * t.dt_s;
        let (q, qd) = w.joint_state();
        let f_flange = w.flange_rotation() * w.sensor_force_in_sensor();
        // the position servo at the physics rate (computed torque), within the torque limits
        let m = *arm.crba(&mut d, &q);
        let bias = arm.rnea(&mut d, &q, &qd, &SVector::zeros());
        let j = *arm.jacobian(&mut d, &q);
        let servo = m * ((q_c - q) * w2 + (qd_c - qd) * zeta2) + bias
            - j.transpose()
                * SVector::<f64, 6>::from([f_flange.x, f_flange.y, f_flange.z, 0.0, 0.0, 0.0]);
        let servo = servo.zip_map(&limits, |x, l| x.clamp(-l, l));
        if k % ratio == 0 {
            // the outer loop: the commanded point by arc length, cosine speed per leg
            let leg = tr / leg_s;
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let li = leg.floor() as usize;
            let u = leg - leg.floor();
            let frac = 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
            let sl = if li % 2 == 0 { frac } else { 1.0 - frac } * length;
            if !frozen {
                legs = li;
                target = at_length(&pts, &cum, sl);
                if let Ok(qn) = inverse_kinematics_nearest(&UR5_DH, &pose(&target), &q_c) {
                    qd_c = (qn - q_c) / t.tau_s;
                    q_c = qn;
                }
            }
            // the supervisor sees the patient's force: the sensor less the payload's weight
            seq += 1;
            let f_pat = f_flange - arm.gravity_m_per_s2 * payload;
            let o = sup.step(&SafetyInput {
                t_s: tr,
                q,
                qd,
                tau_cmd: servo,
                wrench: SVector::from([f_pat.x, f_pat.y, f_pat.z, 0.0, 0.0, 0.0]),
                sensor_seq: seq,
                path_point_m: target,
                overrun: false,
                estop: false,
                power_ok: true,
            });
            state = o.state;
            brake = o.brake;
            // a protective stop is executed by the robot's own servo: hold where it is
            if state != SafetyState::Normal && !frozen {
                frozen = true;
                q_c = q;
                qd_c = SVector::zeros();
                target = arm.tip_pose(&mut d, &q).translation.vector;
            }
        }
        tau = if brake { SVector::zeros() } else { servo };
        w.set_brakes(brake);
        let push = if r.push_n != 0.0 && tr >= r.push_at_s && tr < r.push_at_s + 0.2 {
            Vector3::x() * r.push_n
        } else {
            Vector3::zeros()
        };
        w.set_patient_force(&push);
        w.set_joint_torques(&tau);
        let flange = arm.tip_pose(&mut d, &q).translation.vector;
        let e = (flange - target).norm();
        err_sum += e;
        err_peak = err_peak.max(e);
        count += 1;
        let step = ReplayStep {
            t_s: teach_s + tr,
            q: q.into(),
            qd: qd.into(),
            tau: tau.into(),
            handle_force_n: push.into(),
            tracking_error_m: e,
        };
        if !each(PhaseStep::Replay(&step)) {
            break;
        }
        w.step();
    }
    #[allow(clippy::cast_precision_loss)]
    let mean = if count > 0 {
        err_sum / count as f64
    } else {
        0.0
    };
    #[allow(clippy::cast_precision_loss)]
    let done_s = count as f64 * t.dt_s;
    Ok(TeachReplayResult {
        taught,
        path_length_m: length,
        teach_s,
        replay_s: done_s,
        mean_tracking_error_m: mean,
        peak_tracking_error_m: err_peak,
        legs_completed: if count >= n && !frozen {
            r.repeats
        } else {
            legs
        },
        safety_events: sup.event_count(),
        safety_state: state,
    })
}
