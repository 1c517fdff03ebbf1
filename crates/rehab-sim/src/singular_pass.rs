//! A singularity pass on the Rapier UR5: the flange tracks a straight line with a slerped
//! orientation between the poses of two configurations, out and back, through (or near) a
//! singularity of the UR5 — the wrist (s5 = 0) between q5 = ±0.25 rad in the shipped
//! scenario. The tracked frame is the orthosis frame. The controller is Sharifi et al.'s
//! singularity-robust torque law (eqs. (28)–(33): task-space inverse dynamics with J⁻¹ in
//! Ω0, damped least squares in Ω1, joint-level control on the CLIK reference in Ω2, switched
//! with hysteresis) on a model that carries the sensor and orthosis rigidly, and the safety
//! supervisor has the last word.

use nalgebra::SVector;
use rehab_core::control::inverse_dynamics::TaskReference;
use rehab_core::robot::ur5::UR5_DH;
use rehab_core::robot::{Data, Model};
use rehab_core::safety::singularity::{Region, RegionConfig, SingularityRobust};
use rehab_core::safety::supervisor::{SafetyInput, SafetyState, Supervisor, SupervisorConfig};

use crate::session::UR5_URDF;
use crate::world::{OrthosisParams, Ur5World};

/// One pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularPassRun {
    /// Start configuration [rad].
    pub q_start: SVector<f64, 6>,
    /// End configuration [rad] (the line runs between their flange poses).
    pub q_end: SVector<f64, 6>,
    /// Time out and back [s] (half each way, cosine speed profile).
    pub duration_s: f64,
    /// Physics step [s].
    pub dt_s: f64,
    /// Controller period [s].
    pub tau_s: f64,
    /// Task and joint natural frequencies [rad/s] (K_P = ω², K_V = 2ω).
    pub omega_task: f64,
    /// Joint-level natural frequency [rad/s].
    pub omega_joint: f64,
    /// The payload on the flange.
    pub orthosis: OrthosisParams,
    /// Singularity-robust switching on (false: J⁻¹ everywhere, for comparison).
    pub robust: bool,
}

/// What a pass measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularPassResult {
    /// Peak joint speed [rad/s].
    pub peak_joint_speed_rad_per_s: f64,
    /// Mean and peak flange position error to the line [m].
    pub mean_error_m: f64,
    /// Peak position error [m].
    pub peak_error_m: f64,
    /// Position error at the end [m].
    pub final_error_m: f64,
    /// Region switches.
    pub switches: u32,
    /// Controller samples outside Ω0.
    pub samples_near_singular: u64,
    /// Supervisor events.
    pub safety_events: usize,
    /// Final supervisor state.
    pub safety_state: SafetyState,
}

/// One step, for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularPassStep {
    /// Time [s].
    pub t_s: f64,
    /// Joint positions [rad].
    pub q: [f64; 6],
    /// Joint velocities [rad/s].
    pub qd: [f64; 6],
    /// Applied torques [N·m].
    pub tau: [f64; 6],
    /// At a controller sample: region (0, 1, 2) and position error [m].
    pub sample: Option<(u8, f64)>,
}

/// Run it; `each` at every physics step, returning false stops.
///
/// # Errors
/// When Rapier refuses a joint or a configuration is refused.
#[allow(clippy::too_many_lines)]
pub fn run_with(
    r: &SingularPassRun,
    each: &mut dyn FnMut(&SingularPassStep) -> bool,
) -> anyhow::Result<SingularPassResult> {
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    // the controller's model carries the sensor and orthosis rigidly on the flange (their
    // moment about the flange is not measured, so Jᵀ of the sensed force alone would leave
    // the wrist to a soft orientation loop)
    let ctrl_model = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "orthosis")?;
    let mut d = Data::new(&ctrl_model);
    let ta = ctrl_model.tip_pose(&mut d, &r.q_start);
    let tb = ctrl_model.tip_pose(&mut d, &r.q_end);
    let mut w = Ur5World::new(&arm, r.orthosis, &r.q_start, r.dt_s, 1, 0.0)?;
    let mut ctrl = SingularityRobust::new(
        ctrl_model.clone(),
        UR5_DH,
        if r.robust {
            RegionConfig::ur5()
        } else {
            // regions so thin that the law is the plain task-space inverse dynamics
            RegionConfig {
                alpha: 1e-12,
                beta: 2e-12,
                delta: 0.0,
                ..RegionConfig::ur5()
            }
        },
        SVector::repeat(r.omega_task),
        SVector::repeat(r.omega_joint),
        r.tau_s,
    )?;
    let mut sup = Supervisor::new(
        ctrl_model.clone(),
        SupervisorConfig {
            tcp_speed_limit_m_per_s: 1.0,
            ..SupervisorConfig::ur5(r.tau_s)
        },
    )?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ratio = ((r.tau_s / r.dt_s).round() as u64).max(1);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (r.duration_s / r.dt_s).round() as u64;
    let half = r.duration_s / 2.0;
    let dp = tb.translation.vector - ta.translation.vector;
    let dr = (tb.rotation * ta.rotation.inverse()).scaled_axis();
    let mut tau = ctrl_model.gravity(&mut d, &r.q_start);
    let (mut peak, mut peak_err, mut err_sum, mut count, mut near) =
        (0.0f64, 0.0f64, 0.0, 0u64, 0u64);
    let mut last_err = 0.0;
    let mut seq = 0u64;
    let mut state = SafetyState::Normal;
    for k in 0..n {
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * r.dt_s;
        let (q, qd) = w.joint_state();
        let mut sample = None;
        if k % ratio == 0 {
            // s(t): 0 → 1 → 0 with a cosine profile per half, and its rate
            let (u, sign) = if t < half {
                (t / half, 1.0)
            } else {
                ((t - half) / half, -1.0)
            };
            let pi = std::f64::consts::PI;
            let f = 0.5 * (1.0 - (pi * u).cos());
            let s = if sign > 0.0 { f } else { 1.0 - f };
            let ds = sign * 0.5 * pi * (pi * u).sin() / half;
            let p = ta.translation.vector + dp * s;
            let rot = ta.rotation.slerp(&tb.rotation, s);
            let v = dp * ds;
            let om = dr * ds;
            let reference = TaskReference {
                position_m: p,
                rotation: *rot.to_rotation_matrix().matrix(),
                twist: SVector::from([v.x, v.y, v.z, om.x, om.y, om.z]),
                accel: SVector::zeros(),
            };
            let o = ctrl.step(&q, &qd, &reference);
            let cmd = o.command;
            seq += 1;
            let safe = sup.step(&SafetyInput {
                t_s: t,
                q,
                qd,
                tau_cmd: cmd,
                wrench: SVector::zeros(),
                sensor_seq: seq,
                path_point_m: p,
                overrun: false,
                estop: false,
                power_ok: true,
            });
            tau = safe.tau_nm;
            state = safe.state;
            w.set_brakes(safe.brake);
            let region = match o.region {
                Region::Omega0 => 0,
                Region::Omega1 => 1,
                Region::Omega2 => 2,
            };
            if region != 0 {
                near += 1;
            }
            last_err = o.position_error_m;
            err_sum += o.position_error_m;
            count += 1;
            peak_err = peak_err.max(o.position_error_m);
            sample = Some((region, o.position_error_m));
        }
        w.set_joint_torques(&tau);
        peak = peak.max(qd.abs().max());
        let step = SingularPassStep {
            t_s: t,
            q: q.into(),
            qd: qd.into(),
            tau: tau.into(),
            sample,
        };
        if !each(&step) {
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
    Ok(SingularPassResult {
        peak_joint_speed_rad_per_s: peak,
        mean_error_m: mean,
        peak_error_m: peak_err,
        final_error_m: last_err,
        switches: ctrl.switches(),
        samples_near_singular: near,
        safety_events: sup.event_count(),
        safety_state: state,
    })
}
