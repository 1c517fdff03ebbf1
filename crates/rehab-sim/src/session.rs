//! A sampled therapy session: physics at dt, the controller at τ = k·dt with a ZOH and
//! d samples of delay (the conventions of the analysis), the safety supervisor with the last
//! word, a patient, the F/T sensor model, and the MCAP log.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::assist::{GravityAwareReference, TriggerConfig};
use rehab_core::control::blocks::{DelayLine, PidConfig};
use rehab_core::control::hybrid::{CirclePath, ForceLaw, ThesisHybrid, ThesisHybridConfig};
use rehab_core::control::score::{AssistanceRatio, PathScore, Stats};
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::supervisor::{SafetyInput, SafetyState, Supervisor, SupervisorConfig};
use serde::Serialize;

use crate::human_arm::HumanArm;
use crate::log::{LogOptions, LogRecord, Logger};
use crate::patient::{default_force, Patient, PatientKind};
use crate::scenario::Scenario;
use crate::sensor::FtSensor;
use crate::world::{OrthosisParams, Ur5World};
use rehab_core::control::guard::GuardConfig;

/// The URDF the sessions use.
pub const UR5_URDF: &str = include_str!("../../../urdf/ur5.urdf");

/// The end-of-session summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// Simulated time [s].
    pub simulated_s: f64,
    /// Wall time [s].
    pub wall_s: f64,
    /// Real-time factor.
    pub real_time_factor: f64,
    /// Path score of Blokkum §2.6 (0–100).
    pub score: f64,
    /// Turns around the circle.
    pub turns: f64,
    /// Force error F_ref − total: mean, RMS, peak [N] (while triggered).
    pub force_error_mean_n: f64,
    /// RMS [N].
    pub force_error_rms_n: f64,
    /// Peak [N].
    pub force_error_peak_n: f64,
    /// Variance of the total force along the path [N²] (while triggered).
    pub total_force_variance_n2: f64,
    /// Mean total force along the path [N] (while triggered).
    pub total_force_mean_n: f64,
    /// Mean robot force along the path [N].
    pub control_force_mean_n: f64,
    /// Share of the positive work done by the robot.
    pub assistance_ratio: f64,
    /// Radial error RMS [m] and peak.
    pub radial_error_rms_m: f64,
    /// Peak radial error [m].
    pub radial_error_peak_m: f64,
    /// Mean α (1: no Moughamir weighting in this controller).
    pub alpha_index: f64,
    /// Fraction of controller samples with the trigger on.
    pub triggered_fraction: f64,
    /// Safety events.
    pub safety_events: usize,
    /// Final supervisor state.
    pub safety_state: String,
    /// Messages written per topic.
    pub messages: std::collections::BTreeMap<String, u64>,
    /// Log file, if any.
    pub log: Option<String>,
    /// The session stopped early on Ctrl-C.
    pub interrupted: bool,
    /// Teaching-in: the steady force-error ratio |ΔF/F0| measured (Kovács & Stépán eq. 7).
    pub force_error_ratio: Option<f64>,
    /// Teaching-in: the frequency of the force signal's oscillation [Hz], if it oscillates.
    pub vibration_hz: Option<f64>,
    /// Moughamir flexion: mean distance of the flange to the desired point [m].
    pub mean_position_error_m: Option<f64>,
    /// Moughamir flexion: time to reach the last point [s] (None: not reached).
    pub completed_s: Option<f64>,
    /// Peak joint speed [rad/s] (singularity pass).
    pub peak_joint_speed_rad_per_s: Option<f64>,
    /// Singularity-robust region switches (singularity pass).
    pub region_switches: Option<u32>,
    /// Teaching-in with the stability guard on: what it estimated and scheduled.
    pub guard: Option<GuardSummary>,
    /// With the articulated arm: the largest stretch-reflex torque [N·m] (either joint).
    pub reflex_peak_nm: Option<f64>,
}

/// The stability guard's record over a session (`rehab_core::control::guard`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GuardSummary {
    /// Its stiffness estimate ŝ at the end [N/m].
    pub stiffness_n_per_m: f64,
    /// kp_crit at that estimate, Kovács & Stépán eq. (39) [s/kg].
    pub kp_crit_s_per_kg: f64,
    /// The gain it scheduled at the end [s/kg].
    pub kp_s_per_kg: f64,
    /// The gain asked for, `controller.kp_s_per_kg` [s/kg].
    pub kp_nominal_s_per_kg: f64,
    /// The smallest margin 1 − kp/kp_crit over the second half of the session.
    pub margin_min: f64,
}

impl Summary {
    /// A summary with the clock filled in and every measure at its neutral value (the
    /// teaching-in and flexion sessions fill in their own).
    fn timed(simulated_s: f64, wall_s: f64, out: Option<&PathBuf>, interrupted: bool) -> Self {
        Self {
            simulated_s,
            wall_s,
            real_time_factor: if wall_s > 0.0 {
                simulated_s / wall_s
            } else {
                0.0
            },
            score: 0.0,
            turns: 0.0,
            force_error_mean_n: 0.0,
            force_error_rms_n: 0.0,
            force_error_peak_n: 0.0,
            total_force_variance_n2: 0.0,
            total_force_mean_n: 0.0,
            control_force_mean_n: 0.0,
            assistance_ratio: 0.0,
            radial_error_rms_m: 0.0,
            radial_error_peak_m: 0.0,
            alpha_index: 1.0,
            triggered_fraction: 0.0,
            safety_events: 0,
            safety_state: "normal".to_string(),
            messages: std::collections::BTreeMap::new(),
            log: out.map(|p| p.display().to_string()),
            interrupted,
            force_error_ratio: None,
            vibration_hz: None,
            mean_position_error_m: None,
            completed_s: None,
            peak_joint_speed_rad_per_s: None,
            region_switches: None,
            guard: None,
            reflex_peak_nm: None,
        }
    }
}

/// The log of a session without a therapy circle: the URDF, the scenario, a path to draw.
fn plain_logger(
    sc: &Scenario,
    out: Option<&PathBuf>,
    path_points: Vec<[f64; 3]>,
    model: Model<6>,
) -> anyhow::Result<Option<Logger>> {
    out.map(|p| {
        Logger::start(
            LogOptions {
                path: p.clone(),
                zstd: sc.log.zstd,
                chunk_size: sc.log.chunk_size,
                urdf: UR5_URDF.to_string(),
                scenario_toml: sc.to_toml(),
                seed: sc.session.seed,
                path_points,
                static_frames: vec![(
                    "world".to_string(),
                    "base_link".to_string(),
                    [0.0; 3],
                    [0.0, 0.0, 0.0, 1.0],
                )],
                arm: sc.patient.kind == PatientKind::Articulated,
            },
            model,
        )
    })
    .transpose()
}

/// Close the log with the summary (its message counts go into the summary); a log that
/// could not be written is an error, after the file has been finished cleanly.
fn finish(mut summary: Summary, logger: Option<Logger>, log_ok: bool) -> anyhow::Result<Summary> {
    if let Some(lg) = logger {
        let json = serde_json::to_string(&summary).unwrap_or_default();
        summary.messages = lg.finish(&json)?.counts;
    }
    if !log_ok {
        anyhow::bail!(
            "the log could not be written; the session stopped at t = {:.3} s",
            summary.simulated_s
        );
    }
    Ok(summary)
}

/// The per-physics-step records every session writes: joint states, the force on the handle,
/// and /tf every `tf_every` steps.
fn log_step(
    lg: &mut Logger,
    k: u64,
    tf_every: u64,
    t_ns: u64,
    (q, qd, tau): ([f64; 6], [f64; 6], [f64; 6]),
    force: [f64; 3],
) -> bool {
    let mut ok = lg.log(LogRecord::Joint { t_ns, q, qd, tau });
    ok &= lg.log(LogRecord::Patient { t_ns, force });
    if k % tf_every == 0 {
        ok &= lg.log(LogRecord::Tf { t_ns, q });
    }
    ok
}

fn rotation_ref() -> Matrix3<f64> {
    // tool z along +y of the base (the orthosis axis horizontal, perpendicular to the circle)
    ThesisHybridConfig::ur5_circle(0.001).rotation_ref
}

/// Run a session. `out`: the MCAP file to write (None: no log). `stop`: set to end early
/// (Ctrl-C); the log is then finished cleanly. `progress`: called with the fraction done.
///
/// # Errors
/// Bad scenario values that only show when building (unreachable path), Rapier refusing a
/// joint, or a log write error (the session stops rather than run on without its log).
#[allow(clippy::too_many_lines)]
pub fn run(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Summary> {
    if sc.controller.kind == "kovacs-stepan" {
        return run_teaching(sc, out, stop, progress);
    }
    if sc.controller.kind == "moughamir" {
        return run_flexion(sc, out, stop, progress);
    }
    if sc.controller.kind == "teach-replay" {
        return run_replay(sc, out, stop, progress);
    }
    if sc.controller.kind == "singularity-robust" {
        return run_singular_pass(sc, out, stop, progress);
    }
    let s = &sc.session;
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let ctrl_model = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "orthosis")?;
    let mut cdata = Data::new(&ctrl_model);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ratio = (s.tau_s / s.dt_s).round() as usize;
    let path = CirclePath {
        center_m: Vector3::from(sc.path.center_m),
        radius_m: sc.path.radius_m,
        direction: sc.path.direction,
    };
    // start on the circle at θ = 0, tool along +y
    let mut t0 = Matrix4::identity();
    t0.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation_ref());
    let p0 = path.point(0.0);
    // the controller's tip is the orthosis frame: place the flange so that frame is on the path
    let (_, flange_to_tip) = ctrl_model
        .frame("orthosis")
        .map_or((None, nalgebra::Isometry3::identity()), |(b, f)| (b, f));
    let tool0 = ctrl_model
        .frame("tool0")
        .map_or(nalgebra::Isometry3::identity(), |(_, f)| f);
    let offset = (tool0.inverse() * flange_to_tip).translation.vector;
    let flange_p = p0 - rotation_ref() * offset;
    t0[(0, 3)] = flange_p.x;
    t0[(1, 3)] = flange_p.y;
    t0[(2, 3)] = flange_p.z;
    let q0 = inverse_kinematics_nearest(
        &UR5_DH,
        &t0,
        &SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]),
    )
    .context("the circle's start is out of reach")?;
    let orth = OrthosisParams {
        s1_n_per_m: sc.orthosis.s1_n_per_m,
        s2_n_per_m: sc.orthosis.s2_n_per_m,
        m2_kg: sc.orthosis.m2_kg,
        d2_n_s_per_m: sc.orthosis.d2_n_s_per_m,
        ..OrthosisParams::default()
    };
    let mut world = Ur5World::new(
        &arm,
        orth,
        &q0,
        s.dt_s,
        s.substeps,
        s.joint_damping_nm_s_per_rad,
    )?;
    // the articulated arm, its wrist in the cuff at the handle's start
    let mut reflex_peak = 0.0f64;
    let mut human = if sc.patient.kind == PatientKind::Articulated {
        let (hp, _) = world.handle_state();
        let shoulder = sc
            .arm
            .shoulder_m
            .map_or(path.center_m + Vector3::new(-0.3, 0.0, 0.0), Vector3::from);
        Some(HumanArm::new(sc.arm, shoulder, &hp, s.dt_s)?)
    } else {
        None
    };
    let tau = s.tau_s;
    let law = if sc.controller.force_law == "pid" {
        ForceLaw::Pid(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, tau))
    } else {
        ForceLaw::LowPass {
            gain: 1.0,
            tau_s: 1.0,
        }
    };
    let trig = TriggerConfig {
        threshold_n: sc.controller.trigger_n,
        reference_n: sc.controller.reference_n,
        mean_window: sc.controller.trigger_window,
        dwell_s: sc.controller.trigger_dwell_s,
        hysteresis_n: sc.controller.trigger_hysteresis_n,
        adapt_max_n: sc.controller.trigger_n.max(sc.controller.reference_n),
        ..TriggerConfig::thesis(tau)
    };
    let cfg = ThesisHybridConfig {
        path,
        deadband_m: sc.controller.deadband_m,
        radial_kp_n_per_m: sc.controller.radial_kp_n_per_m,
        radial_kd_n_s_per_m: sc.controller.radial_kd_n_s_per_m,
        tangential_damping_n_s_per_m: sc.controller.tangential_damping_n_s_per_m,
        force_law: law,
        trigger: trig,
        gravity_ref: if sc.controller.arm_mass_kg > 0.0 {
            Some(GravityAwareReference::new(sc.controller.arm_mass_kg, 9.81)?)
        } else {
            None
        },
        ..ThesisHybridConfig::ur5_circle(tau)
    };
    let mut ctrl = ThesisHybrid::new(ctrl_model.clone(), cfg)?;
    let mut sup = Supervisor::new(
        ctrl_model.clone(),
        SupervisorConfig {
            sensor_range_n: sc.sensor.range_n,
            tcp_speed_limit_m_per_s: 1.0,
            ..SupervisorConfig::ur5(tau)
        },
    )?;
    let mut delay =
        DelayLine::<SVector<f64, 6>, 8>::new(s.delay_samples, ctrl_model.gravity(&mut cdata, &q0))?;
    let mut patient = Patient::new(
        sc.patient.kind,
        sc.patient.force_n.unwrap_or(default_force(sc.patient.kind)),
        sc.patient.ramp_s,
        sc.patient.noise_n,
        s.seed,
    )
    .with_profile(sc.patient.force_profile());
    let mut sensor = FtSensor::new(&sc.sensor, s.seed);
    let payload_kg = orth.sensor_mass_kg + orth.m2_kg;
    let mut logger = match &out {
        Some(p) => {
            let mut frames = vec![(
                "world".to_string(),
                "base_link".to_string(),
                [0.0; 3],
                [0.0, 0.0, 0.0, 1.0],
            )];
            for name in ["tool0", "ft_sensor", "orthosis"] {
                if let Some((_, f)) = ctrl_model.frame(name) {
                    let q = f.rotation;
                    frames.push((
                        "wrist_3_link".to_string(),
                        name.to_string(),
                        [f.translation.x, f.translation.y, f.translation.z],
                        [q.i, q.j, q.k, q.w],
                    ));
                }
            }
            let pts = (0..=100)
                .map(|i| {
                    let p = path.point(f64::from(i) / 100.0 * 2.0 * std::f64::consts::PI);
                    [p.x, p.y, p.z]
                })
                .collect();
            Some(Logger::start(
                LogOptions {
                    path: p.clone(),
                    zstd: sc.log.zstd,
                    chunk_size: sc.log.chunk_size,
                    urdf: UR5_URDF.to_string(),
                    scenario_toml: sc.to_toml(),
                    seed: s.seed,
                    path_points: pts,
                    static_frames: frames,
                    arm: human.is_some(),
                },
                arm.clone(),
            )?)
        }
        None => None,
    };
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n_steps = (s.duration_s / s.dt_s).round() as u64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let tf_every = ((1.0 / sc.log.tf_rate_hz) / s.dt_s).round().max(1.0) as u64;
    let mut tau_applied = delay.step(ctrl_model.gravity(&mut cdata, &q0));
    world.set_joint_torques(&tau_applied);
    let (mut score, mut ferr, mut total, mut control, mut radial) = (
        PathScore::new(0.02)?,
        Stats::default(),
        Stats::default(),
        Stats::default(),
        Stats::default(),
    );
    let mut assist = AssistanceRatio::default();
    let (mut turns, mut last_phase, mut triggered_n, mut samples) = (0.0, 0.0, 0u64, 0u64);
    let mut events_seen = 0usize;
    let mut last_state = SafetyState::Normal;
    let started = Instant::now();
    let mut interrupted = false;
    let mut log_ok = true;
    let mut k = 0u64;
    while k < n_steps {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * s.dt_s;
        let t_ns = k * (s.dt_s * 1e9).round() as u64;
        let (q, qd) = world.joint_state();
        if k % ratio as u64 == 0 {
            // F/T sample (bias, noise, saturation; a dropout repeats the last sample), then
            // payload compensation
            let ft = sensor.sample(&world.sensor_force_in_sensor());
            let f_sensor = ft.force_n;
            let r = world.flange_rotation();
            let f_base = r * f_sensor;
            // the payload's weight is not the patient's force
            let f_patient_est = f_base - ctrl_model.gravity_m_per_s2 * payload_kg;
            let o = ctrl.step(&q, &qd, &f_patient_est);
            let safe = sup.step(&SafetyInput {
                t_s: t,
                q,
                qd,
                tau_cmd: o.tau_nm,
                wrench: SVector::from([
                    f_patient_est.x,
                    f_patient_est.y,
                    f_patient_est.z,
                    0.0,
                    0.0,
                    0.0,
                ]),
                sensor_seq: ft.seq,
                path_point_m: path.point(o.phase_rad),
                overrun: false,
                estop: false,
                power_ok: true,
            });
            tau_applied = delay.step(safe.tau_nm);
            world.set_joint_torques(&tau_applied);
            world.set_brakes(safe.brake);
            // statistics
            samples += 1;
            let mut dphi = o.phase_rad - last_phase;
            if dphi > std::f64::consts::PI {
                dphi -= 2.0 * std::f64::consts::PI;
            }
            if dphi < -std::f64::consts::PI {
                dphi += 2.0 * std::f64::consts::PI;
            }
            if k > 0 {
                turns += dphi * path.direction / (2.0 * std::f64::consts::PI);
            }
            last_phase = o.phase_rad;
            radial.add(o.radial_error_m);
            if o.triggered {
                triggered_n += 1;
                if t > 2.0 {
                    ferr.add(o.reference_n - o.total_force_n);
                    total.add(o.total_force_n);
                }
            }
            control.add(o.control_force_n);
            assist.add(
                o.control_force_n,
                o.patient_force_n,
                o.tangential_speed_m_per_s,
                tau,
            );
            score.add(
                turns.rem_euclid(1.0),
                o.radial_error_m.abs().max(0.0),
                o.triggered && o.control_force_n > 0.05,
            );
            if let Some(lg) = logger.as_mut() {
                let fs = f_sensor;
                log_ok &= lg.log(LogRecord::Ft {
                    t_ns,
                    wrench: [fs.x, fs.y, fs.z, 0.0, 0.0, 0.0],
                });
                log_ok &= lg.log(LogRecord::Command {
                    t_ns,
                    tau: o.tau_nm.into(),
                });
                log_ok &= lg.log(LogRecord::State {
                    t_ns,
                    mode: ctrl.mode().name(),
                    safety: safe.state.name(),
                    triggered: o.triggered,
                    v: [
                        o.reference_n,
                        o.patient_force_n,
                        o.control_force_n,
                        o.total_force_n,
                        o.radial_error_m,
                        o.plane_error_m,
                        o.phase_rad,
                        o.tangential_speed_m_per_s,
                        1.0,
                        f64::NAN,
                    ],
                });
                if sup.event_count() > events_seen {
                    for e in sup.events().skip(events_seen) {
                        log_ok &= lg.log(LogRecord::Event {
                            t_ns,
                            kind: e.kind.name(),
                            reason: e.reason,
                            value: e.value,
                            limit: e.limit,
                            index: e.index,
                            from: e.from.name(),
                            to: e.to.name(),
                        });
                    }
                    events_seen = sup.event_count();
                }
            }
            last_state = safe.state;
        }
        // the patient: a force along the tangent at the handle, or the articulated arm's
        // cuff (the arm aims a little ahead of its wrist on the circle)
        let (hp, hv) = world.handle_state();
        let f_pat = if let Some(a) = human.as_mut() {
            let f = a.cuff_force_on_handle(&hp, &hv);
            let (_, wrist, _) = a.points();
            let (_, _, _, phase) = path.frame_at(&wrist);
            let target = path.point(phase + sc.arm.lead_rad * path.direction);
            a.step(t, &target, &f);
            reflex_peak = reflex_peak.max(a.reflex_nm.abs().max());
            f
        } else {
            let (_, tan_h, _, _) = path.frame_at(&hp);
            tan_h * patient.force(t)
        };
        world.set_patient_force(&f_pat);
        if let Some(lg) = logger.as_mut() {
            log_ok &= lg.log(LogRecord::Joint {
                t_ns,
                q: q.into(),
                qd: qd.into(),
                tau: tau_applied.into(),
            });
            log_ok &= lg.log(LogRecord::Patient {
                t_ns,
                force: [f_pat.x, f_pat.y, f_pat.z],
            });
            if let Some(a) = human.as_ref() {
                log_ok &= lg.log(LogRecord::Arm {
                    t_ns,
                    q: a.q.into(),
                    qd: a.qd.into(),
                    tau: a.tau_patient.into(),
                });
            }
            if k % tf_every == 0 {
                log_ok &= lg.log(LogRecord::Tf { t_ns, q: q.into() });
            }
        }
        if !log_ok {
            break;
        }
        world.step();
        k += 1;
        if k % 1000 == 0 {
            #[allow(clippy::cast_precision_loss)]
            progress(k as f64 / n_steps as f64);
        }
    }
    let wall = started.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let simulated = k as f64 * s.dt_s;
    let summary = Summary {
        simulated_s: simulated,
        wall_s: wall,
        real_time_factor: if wall > 0.0 { simulated / wall } else { 0.0 },
        score: score.total(),
        turns,
        force_error_mean_n: ferr.mean(),
        force_error_rms_n: ferr.rms(),
        force_error_peak_n: ferr.peak(),
        total_force_variance_n2: total.variance(),
        total_force_mean_n: total.mean(),
        control_force_mean_n: control.mean(),
        assistance_ratio: assist.ratio(),
        radial_error_rms_m: radial.rms(),
        radial_error_peak_m: radial.peak(),
        alpha_index: 1.0,
        #[allow(clippy::cast_precision_loss)]
        triggered_fraction: if samples > 0 {
            triggered_n as f64 / samples as f64
        } else {
            0.0
        },
        safety_events: sup.event_count(),
        safety_state: last_state.name().to_string(),
        messages: std::collections::BTreeMap::new(),
        log: out.as_ref().map(|p| p.display().to_string()),
        interrupted,
        force_error_ratio: None,
        vibration_hz: None,
        mean_position_error_m: None,
        completed_s: None,
        peak_joint_speed_rad_per_s: None,
        region_switches: None,
        guard: None,
        reflex_peak_nm: human.as_ref().map(|_| reflex_peak),
    };
    finish(summary, logger, log_ok)
}

/// The teaching-in phase a scenario describes.
fn teaching_run(sc: &Scenario) -> crate::teaching::TeachingInRun {
    use crate::teaching::TeachingInRun;
    let s = &sc.session;
    let f0 = if sc.patient.kind == PatientKind::Articulated {
        sc.patient.force_n.unwrap_or(0.0)
    } else {
        sc.patient.force_n.unwrap_or(default_force(sc.patient.kind))
    };
    let until = sc.patient.until_s.unwrap_or(f64::INFINITY);
    TeachingInRun {
        kp_s_per_kg: sc.controller.kp_s_per_kg,
        tau_s: s.tau_s,
        delay_samples: s.delay_samples,
        force_n: f0,
        force_until_s: until,
        profile: sc.patient.force_profile(),
        duration_s: s.duration_s,
        dt_s: s.dt_s,
        orthosis: OrthosisParams {
            s1_n_per_m: sc.orthosis.s1_n_per_m,
            s2_n_per_m: sc.orthosis.s2_n_per_m,
            m2_kg: sc.orthosis.m2_kg,
            d1_n_s_per_m: 0.0,
            d2_n_s_per_m: sc.orthosis.d2_n_s_per_m,
            sensor_mass_kg: 0.01,
            ..OrthosisParams::default()
        },
        arm: (sc.patient.kind == PatientKind::Articulated)
            .then(|| crate::teaching::ArmLoad::behind_handle(sc.arm)),
        guard: sc.guard.enabled.then_some(GuardConfig {
            m2_kg: sc.orthosis.m2_kg,
            tau_s: s.tau_s,
            kp_nominal_s_per_kg: sc.controller.kp_s_per_kg,
            margin: sc.guard.margin,
            forgetting: sc.guard.forgetting,
            s_initial_n_per_m: sc.guard.s_initial_n_per_m,
            max_gain_rate: sc.guard.max_gain_rate,
        }),
        sensor: Some((sc.sensor, s.seed)),
    }
}

/// The teaching-in session (`controller.kind = "kovacs-stepan"`): the therapist's force along
/// base x on the handle, the Kovács–Stépán law at τ with d samples of delay, the inner joint
/// velocity servo at dt (see [`crate::teaching`]). The summary reports the steady force-error
/// ratio over the last third of the force phase and the vibration frequency.
fn run_teaching(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Summary> {
    use crate::teaching::run_with;
    let s = &sc.session;
    let r = teaching_run(sc);
    let (f0, until) = (r.force_n, r.force_until_s);
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut logger = plain_logger(sc, out.as_ref(), Vec::new(), arm)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let tf_every = ((1.0 / sc.log.tf_rate_hz) / s.dt_s).round().max(1.0) as u64;
    let started = Instant::now();
    let mut k = 0u64;
    let mut log_ok = true;
    let mut interrupted = false;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n_steps = (s.duration_s / s.dt_s).round().max(1.0) as u64;
    let mut last_guard = None;
    let mut margin_min = f64::INFINITY;
    let mut reflex_peak = 0.0f64;
    let mut stopped_at = None;
    let (t, f) = run_with(&r, &mut |st| {
        let newly_stopped = st.stopped && stopped_at.is_none();
        if newly_stopped {
            stopped_at = Some(st.t_s);
        }
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            return false;
        }
        if let Some(g) = st.guard {
            last_guard = Some(g);
            if st.t_s >= s.duration_s / 2.0 {
                margin_min = margin_min.min(g.margin);
            }
        }
        if let Some(a) = st.arm {
            reflex_peak = reflex_peak
                .max(a.reflex_nm[0].abs())
                .max(a.reflex_nm[1].abs());
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t_ns = (st.t_s * 1e9).round() as u64;
        if let Some(lg) = logger.as_mut() {
            log_ok &= log_step(lg, k, tf_every, t_ns, (st.q, st.qd, st.tau), st.therapist_n);
            if let Some(a) = st.arm {
                log_ok &= lg.log(LogRecord::Arm {
                    t_ns,
                    q: a.q,
                    qd: a.qd,
                    tau: a.tau,
                });
            }
            if newly_stopped {
                log_ok &= lg.log(LogRecord::Event {
                    t_ns,
                    kind: "sensor-saturated",
                    reason:
                        "the sensed force saturated the sensor: the force law is cut, the TCP held",
                    value: st.sample.map_or(f64::NAN, |(f, _)| f.abs()),
                    limit: sc.sensor.range_n,
                    index: 0,
                    from: "normal",
                    to: "protective-stop",
                });
            }
            if let Some((force, v)) = st.sample {
                log_ok &= lg.log(LogRecord::Ft {
                    t_ns,
                    wrench: [force, 0.0, 0.0, 0.0, 0.0, 0.0],
                });
                log_ok &= lg.log(LogRecord::Command { t_ns, tau: st.tau });
                log_ok &= lg.log(LogRecord::State {
                    t_ns,
                    mode: "teaching-in",
                    safety: if st.stopped {
                        "protective-stop"
                    } else {
                        "normal"
                    },
                    triggered: false,
                    v: [
                        0.0,
                        st.therapist_n[0],
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        v,
                        1.0,
                        st.guard.map_or(f64::NAN, |g| g.margin),
                    ],
                });
            }
        }
        k += 1;
        if k % 2000 == 0 {
            #[allow(clippy::cast_precision_loss)]
            progress(k as f64 / n_steps as f64);
        }
        log_ok
    })?;
    let wall = started.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let simulated = k as f64 * s.dt_s;
    // the steady phase: the last third of the constant force (after a profile's last
    // breakpoint, at its final level)
    let (start, end, f_end) = match r.profile {
        Some(p) => {
            let t0 = p.last_time().min(simulated);
            (
                t0 + (simulated - t0) * 2.0 / 3.0,
                simulated,
                p.at(simulated),
            )
        }
        None => {
            let e = until.min(simulated);
            (e * 2.0 / 3.0, e, f0)
        }
    };
    let mut ferr = Stats::default();
    for (ti, fi) in t.iter().zip(&f) {
        if *ti > start && *ti < end {
            ferr.add(*fi);
        }
    }
    let ratio = -ferr.mean() / f_end;
    // the vibration before a protective stop, if one cut the law
    let until_stop = stopped_at.unwrap_or(simulated);
    let n_before = t.iter().take_while(|ti| **ti < until_stop).count();
    let period =
        rehab_core::analysis::sim::measure_period(&t[..n_before], &f[..n_before], until_stop / 3.0);
    let summary = Summary {
        force_error_mean_n: ferr.mean(),
        force_error_rms_n: ferr.rms(),
        force_error_peak_n: f.iter().fold(0.0f64, |a, x| a.max(x.abs())),
        force_error_ratio: (ferr.count() > 0 && f_end != 0.0).then_some(ratio),
        vibration_hz: period.map(|p| 1.0 / p),
        guard: last_guard.map(|g| GuardSummary {
            stiffness_n_per_m: g.stiffness_n_per_m,
            kp_crit_s_per_kg: g.kp_crit_s_per_kg,
            kp_s_per_kg: g.kp_s_per_kg,
            kp_nominal_s_per_kg: r.kp_s_per_kg,
            margin_min,
        }),
        reflex_peak_nm: r.arm.map(|_| reflex_peak),
        safety_events: usize::from(stopped_at.is_some()),
        safety_state: if stopped_at.is_some() {
            "protective-stop".to_string()
        } else {
            "normal".to_string()
        },
        ..Summary::timed(simulated, wall, out.as_ref(), interrupted)
    };
    finish(summary, logger, log_ok)
}

/// Moughamir et al.'s flexion (`controller.kind = "moughamir"`, `path.kind = "flexion"`):
/// see [`crate::flexion`]. The session ends when the desired point reaches the last point
/// or at `session.duration_s`. The summary gives the mean position error, the mean α and
/// the completion time.
#[allow(clippy::too_many_lines)]
fn run_flexion(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Summary> {
    use crate::flexion::{run_with, FlexionPath, FlexionRun};
    let s = &sc.session;
    let p = &sc.path;
    let r = FlexionRun {
        max_error_m: sc.controller.max_error_m,
        max_force_n: sc.controller.max_force_n,
        mass_kg: sc.controller.mass_kg,
        path: FlexionPath {
            center_m: Vector3::from(p.center_m),
            radius_start_m: p.radius_m,
            radius_end_m: p.radius_end_m,
            start_deg: p.start_deg,
            end_deg: p.end_deg,
            points: p.points,
        },
        dt_s: s.dt_s,
        tau_s: s.tau_s,
        delay_samples: s.delay_samples,
        max_duration_s: s.duration_s,
        disturbance_n: sc.patient.disturbance_n,
        disturbance_hz: sc.patient.disturbance_hz,
        orthosis: OrthosisParams {
            s1_n_per_m: sc.orthosis.s1_n_per_m,
            s2_n_per_m: sc.orthosis.s2_n_per_m,
            m2_kg: sc.orthosis.m2_kg,
            d2_n_s_per_m: sc.orthosis.d2_n_s_per_m,
            ..FlexionRun::cuff()
        },
    };
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let traj = r.path.trajectory();
    let points = traj
        .iter()
        .step_by((traj.len() / 100).max(1))
        .map(|x| [x.x, x.y, x.z])
        .collect();
    let mut logger = plain_logger(sc, out.as_ref(), points, arm)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let tf_every = ((1.0 / sc.log.tf_rate_hz) / s.dt_s).round().max(1.0) as u64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n_steps = (s.duration_s / s.dt_s).round().max(1.0) as u64;
    let started = Instant::now();
    let (mut k, mut log_ok, mut interrupted) = (0u64, true, false);
    let res = run_with(&r, &mut |st| {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            return false;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t_ns = (st.t_s * 1e9).round() as u64;
        if let Some(lg) = logger.as_mut() {
            log_ok &= log_step(lg, k, tf_every, t_ns, (st.q, st.qd, st.tau), st.subject_n);
            if let Some((o, dist)) = st.sample {
                log_ok &= lg.log(LogRecord::Command { t_ns, tau: st.tau });
                log_ok &= lg.log(LogRecord::State {
                    t_ns,
                    mode: "active-assisted",
                    safety: "normal",
                    triggered: false,
                    v: [
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        dist,
                        0.0,
                        #[allow(clippy::cast_precision_loss)]
                        {
                            o.index as f64
                        },
                        0.0,
                        o.alpha_index,
                        f64::NAN,
                    ],
                });
            }
        }
        k += 1;
        if k % 1000 == 0 {
            #[allow(clippy::cast_precision_loss)]
            progress(k as f64 / n_steps as f64);
        }
        log_ok
    })?;
    let wall = started.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let simulated = k as f64 * s.dt_s;
    let summary = Summary {
        alpha_index: res.mean_alpha,
        mean_position_error_m: Some(res.mean_error_m),
        completed_s: res.completed_s,
        ..Summary::timed(simulated, wall, out.as_ref(), interrupted)
    };
    finish(summary, logger, log_ok)
}

/// Teaching-in, then the replay of the recorded path (`controller.kind = "teach-replay"`):
/// see [`crate::replay`]. The summary gives the teaching-in force-error ratio, the replay's
/// tracking error (`mean_position_error_m`, `radial_error_peak_m` for its peak), the end of
/// the replay (`completed_s`) and the supervisor's events under the taught thresholds.
fn run_replay(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Summary> {
    use crate::replay::{run_with, PhaseStep, TeachReplayRun};
    let c = &sc.controller;
    let r = TeachReplayRun {
        teach: teaching_run(sc),
        speed_m_per_s: c.replay_speed_m_per_s,
        repeats: c.replay_repeats,
        servo_omega_rad_per_s: c.servo_omega_rad_per_s,
        threshold_margin: c.threshold_margin,
        push_n: sc.patient.push_n,
        push_at_s: sc.patient.push_at_s,
    };
    let s = &sc.session;
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut logger = plain_logger(sc, out.as_ref(), Vec::new(), arm)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let tf_every = ((1.0 / sc.log.tf_rate_hz) / s.dt_s).round().max(1.0) as u64;
    let started = Instant::now();
    let (mut k, mut log_ok, mut interrupted) = (0u64, true, false);
    let (mut ts, mut fs) = (Vec::new(), Vec::new());
    let res = run_with(&r, &mut |st| {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            return false;
        }
        let (t_s, q, qd, tau, force) = match st {
            PhaseStep::Teach(t) => {
                if let Some((f, _)) = t.sample {
                    ts.push(t.t_s);
                    fs.push(f);
                }
                (t.t_s, t.q, t.qd, t.tau, t.therapist_n)
            }
            PhaseStep::Replay(p) => (p.t_s, p.q, p.qd, p.tau, p.handle_force_n),
        };
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t_ns = (t_s * 1e9).round() as u64;
        if let Some(lg) = logger.as_mut() {
            log_ok &= log_step(lg, k, tf_every, t_ns, (q, qd, tau), force);
        }
        k += 1;
        if k % 5000 == 0 {
            progress(0.5);
        }
        log_ok
    })?;
    let wall = started.elapsed().as_secs_f64();
    let simulated = res.teach_s + res.replay_s;
    // the teaching-in force-error ratio over the last third of its constant force
    let mut ferr = Stats::default();
    let f_end = r
        .teach
        .profile
        .map_or(r.teach.force_n, |p| p.at(res.teach_s));
    let start = r.teach.profile.map_or(res.teach_s * 2.0 / 3.0, |p| {
        let t0 = p.last_time().min(res.teach_s);
        t0 + (res.teach_s - t0) * 2.0 / 3.0
    });
    for (t, f) in ts.iter().zip(&fs) {
        if *t > start {
            ferr.add(*f);
        }
    }
    let summary = Summary {
        force_error_ratio: (ferr.count() > 0 && f_end != 0.0).then(|| -ferr.mean() / f_end),
        mean_position_error_m: Some(res.mean_tracking_error_m),
        radial_error_peak_m: res.peak_tracking_error_m,
        completed_s: (res.legs_completed == r.repeats).then_some(simulated),
        safety_events: res.safety_events,
        safety_state: res.safety_state.name().to_string(),
        ..Summary::timed(simulated, wall, out.as_ref(), interrupted)
    };
    finish(summary, logger, log_ok)
}

/// A singularity pass (`controller.kind = "singularity-robust"`, `path.kind = "joint-line"`):
/// see [`crate::singular_pass`]. The summary gives the mean and peak tracking error
/// (`mean_position_error_m`, `radial_error_peak_m`), the peak joint speed, the region
/// switches and the supervisor's events.
fn run_singular_pass(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Summary> {
    use crate::singular_pass::{run_with, SingularPassRun};
    let s = &sc.session;
    let c = &sc.controller;
    let r = SingularPassRun {
        q_start: SVector::from(sc.path.q_start_rad.unwrap_or_default()),
        q_end: SVector::from(sc.path.q_end_rad.unwrap_or_default()),
        duration_s: s.duration_s,
        dt_s: s.dt_s,
        tau_s: s.tau_s,
        omega_task: c.omega_task_rad_per_s,
        omega_joint: c.omega_joint_rad_per_s,
        orthosis: OrthosisParams {
            s1_n_per_m: sc.orthosis.s1_n_per_m,
            s2_n_per_m: sc.orthosis.s2_n_per_m,
            m2_kg: sc.orthosis.m2_kg,
            d2_n_s_per_m: sc.orthosis.d2_n_s_per_m,
            ..OrthosisParams::default()
        },
        robust: c.robust,
    };
    let arm = Model::<6>::from_urdf_str(UR5_URDF, "base_link", "tool0")?;
    let mut logger = plain_logger(sc, out.as_ref(), Vec::new(), arm)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let tf_every = ((1.0 / sc.log.tf_rate_hz) / s.dt_s).round().max(1.0) as u64;
    let started = Instant::now();
    let (mut k, mut log_ok, mut interrupted) = (0u64, true, false);
    let res = run_with(&r, &mut |st| {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            return false;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t_ns = (st.t_s * 1e9).round() as u64;
        if let Some(lg) = logger.as_mut() {
            log_ok &= log_step(lg, k, tf_every, t_ns, (st.q, st.qd, st.tau), [0.0; 3]);
            if let Some((region, err)) = st.sample {
                log_ok &= lg.log(LogRecord::Command { t_ns, tau: st.tau });
                log_ok &= lg.log(LogRecord::State {
                    t_ns,
                    mode: ["omega0", "omega1", "omega2"][usize::from(region.min(2))],
                    safety: "normal",
                    triggered: false,
                    v: [0.0, 0.0, 0.0, 0.0, err, 0.0, 0.0, 0.0, 1.0, f64::NAN],
                });
            }
        }
        k += 1;
        if k % 1000 == 0 {
            #[allow(clippy::cast_precision_loss)]
            progress(k as f64 * s.dt_s / s.duration_s);
        }
        log_ok
    })?;
    let wall = started.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let simulated = k as f64 * s.dt_s;
    let summary = Summary {
        mean_position_error_m: Some(res.mean_error_m),
        radial_error_peak_m: res.peak_error_m,
        peak_joint_speed_rad_per_s: Some(res.peak_joint_speed_rad_per_s),
        region_switches: Some(res.switches),
        safety_events: res.safety_events,
        safety_state: res.safety_state.name().to_string(),
        ..Summary::timed(simulated, wall, out.as_ref(), interrupted)
    };
    finish(summary, logger, log_ok)
}
