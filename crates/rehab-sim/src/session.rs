//! A session from a scenario: the kind's builder ([`crate::kinds`]) makes the law, the load
//! and the plant; the one loop ([`crate::engine`]) runs it with the observers (the MCAP log,
//! the safety statistics, the progress callback, the stop flag); the summary gathers the
//! common figures and each law's own.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use crate::engine::{self, Observer, Observers, Session};
use crate::error::SimError;
use crate::kinds;
use crate::log::{LogOptions, Logger, PatientMarkers};
use crate::observe::{LogObserver, Progress, SafetyStats, StopFlag};
use crate::patient::PatientKind;
use crate::scenario::Scenario;

pub use crate::plant::UR5_URDF;
pub use crate::summary::{GuardSummary, Summary};

/// The session a scenario describes, built by its kind (`controller.kind`).
///
/// # Errors
/// An unreachable start, or a configuration refused (the error names the field).
pub fn build(sc: &Scenario) -> Result<Session, SimError> {
    let mut session = build_kind(sc)?;
    if !sc.disturbance.is_none() {
        for p in &mut session.phases {
            let inner = std::mem::replace(&mut p.load, Box::new(NoLoad));
            p.load = Box::new(Disturbed {
                inner,
                disturbance: sc.disturbance,
            });
        }
    }
    Ok(session)
}

fn build_kind(sc: &Scenario) -> Result<Session, SimError> {
    sc.controller.build(&sc.setup)
}

/// What the scenario's kind tightens of the patient default ([`crate::limits`]).
#[must_use]
pub fn kind_limits(sc: &Scenario) -> crate::limits::KindLimits {
    sc.controller.limits(&sc.setup)
}

/// The session's safety limits, resolved once: the patient default, the kind's tightening,
/// the scenario's `[safety]`.
///
/// # Errors
/// A `[safety]` refused, naming the field.
pub fn limits(sc: &Scenario) -> Result<crate::limits::Limits, SimError> {
    crate::limits::resolve(&sc.safety, kind_limits(sc)).map_err(SimError::Scenario)
}

/// The scenario with every safety limit resolved into `[safety]` (what `show-config` prints
/// and the log's `rehab.run` records).
///
/// # Errors
/// As [`limits`].
pub fn resolved(sc: &Scenario) -> Result<Scenario, SimError> {
    let mut r = sc.clone();
    r.safety = limits(sc)?.to_cfg(&sc.safety.loosen);
    Ok(r)
}

/// The fixed frames of `/tf_static`: world → base_link, and the URDF's own chain below the
/// flange (wrist_3_link → tool0 → ft_sensor → orthosis), each with its URDF parent.
fn static_frames() -> Result<Vec<crate::log::StaticFrame>, SimError> {
    let m = kinds::plant::tcp_model()?;
    let mut frames = vec![(
        "world".to_string(),
        "base_link".to_string(),
        [0.0; 3],
        [0.0, 0.0, 0.0, 1.0],
    )];
    let mut parent = ("wrist_3_link".to_string(), nalgebra::Isometry3::identity());
    for name in ["tool0", "ft_sensor", "orthosis"] {
        if let Some((_, f)) = m.frame(name) {
            // f is in wrist_3_link; relative to the previous frame of the chain
            let rel = parent.1.inverse() * f;
            let q = rel.rotation;
            let t = rel.translation.vector;
            frames.push((
                parent.0.clone(),
                name.to_string(),
                [t.x, t.y, t.z],
                [q.i, q.j, q.k, q.w],
            ));
            parent = (name.to_string(), f);
        }
    }
    Ok(frames)
}

/// What `/patient/markers` draws: the articulated arm, or a force patient's hand on the
/// handle; nothing on a real robot, where the patient's body is not known.
fn patient_markers(sc: &Scenario, simulated: bool) -> Result<PatientMarkers, SimError> {
    Ok(if !simulated {
        PatientMarkers::None
    } else if sc.patient.kind() == PatientKind::Articulated {
        PatientMarkers::Arm
    } else {
        // the handle in wrist_3_link; a model without it draws no hand (never one at a 0)
        kinds::plant::tcp_model()?
            .frame("orthosis")
            .map_or(PatientMarkers::None, |(_, f)| PatientMarkers::Hand {
                in_wrist_3_m: f.translation.vector.into(),
            })
    })
}

fn path_points(sc: &Scenario) -> Vec<[f64; 3]> {
    sc.controller.path_points(&sc.setup)
}

/// Run a session. `out`: the MCAP file to write (None: no log). `stop`: set to end early
/// (Ctrl-C, SIGTERM); the log is then finished cleanly. `progress`: called with the
/// fraction done.
///
/// # Errors
/// Bad scenario values that only show when building (an unreachable path), Rapier refusing
/// a joint, or a log write error (the session stops rather than run on without its log; the
/// file is finished cleanly first).
pub fn run(
    sc: &Scenario,
    out: Option<PathBuf>,
    stop: &Arc<AtomicBool>,
    progress: &mut dyn FnMut(f64),
) -> Result<Summary, SimError> {
    let mut session = build(sc)?;
    let limits = limits(sc)?;
    let mut log = match &out {
        Some(p) => Some(LogObserver {
            logger: Logger::start(
                LogOptions {
                    path: p.clone(),
                    compression: sc.log.compression,
                    chunk_size: sc.log.chunk_size,
                    urdf: UR5_URDF.to_string(),
                    scenario_toml: resolved(sc)?.to_toml(),
                    limits_json: serde_json::to_string(&limits).unwrap_or_default(),
                    seed: sc.session.seed,
                    path_points: path_points(sc),
                    static_frames: static_frames()?,
                    arm: sc.patient.kind() == PatientKind::Articulated
                        && session.world.applies_patient_force(),
                    patient: session.world.applies_patient_force(),
                    link: session.world.robot().is_some(),
                    markers: patient_markers(sc, session.world.applies_patient_force())?,
                },
                session.world.model().clone(),
            )?,
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            tf_every: ((1.0 / sc.log.tf_rate_hz) / sc.session.dt_s)
                .round()
                .max(1.0) as u64,
            ok: true,
        }),
        None => None,
    };
    let mut stats = SafetyStats::default();
    let mut flag = StopFlag {
        flag: Arc::clone(stop),
        interrupted: false,
    };
    let mut prog = Progress { progress };
    let started = Instant::now();
    let outcome = {
        let mut list: Vec<&mut dyn Observer> = vec![&mut flag, &mut stats, &mut prog];
        if let Some(l) = log.as_mut() {
            list.push(l);
        }
        engine::run(&mut session, &mut Observers(list))?
    };
    let wall = started.elapsed().as_secs_f64();
    let mut summary = Summary::timed(outcome.simulated_s, wall, out.as_deref(), flag.interrupted);
    summary.kind = sc.controller.name().to_string();
    summary.section = sc
        .controller
        .section(&sc.setup, &session, outcome.simulated_s);
    summary.reflex_peak_nm = session.phases.iter().find_map(|p| p.load.reflex_peak_nm());
    summary.peak_joint_speed_rad_per_s = Some(stats.peak_joint_speed_rad_per_s);
    summary.peak_tcp_speed_m_per_s = stats.peak_tcp_speed_m_per_s;
    summary.stopped_at_s = stats.stopped_at_s;
    summary.rest_after_stop_s = stats.rest_after_stop_s();
    summary.time_limited_s = stats.time_limited_s;
    summary.sensor_tare_n = outcome.tare_n.map(Into::into);
    summary.peak_sensor_drift_n = stats.peak_sensor_drift_n;
    summary.worst_stopping_time_s = stats.worst_stopping_time_s;
    summary.worst_stopping_distance_m = stats.worst_stopping_distance_m;
    summary.limits_changed = limits.changed();
    summary.safety_events = outcome.safety_events;
    summary.safety_state = outcome.safety_state.name().to_string();
    summary.robot = session.world.robot().map(|r| robot_summary(sc, &r));
    // the kind's figures beside the log; one that fails is an error once the log is
    // finished cleanly
    let figures = match out.as_deref().filter(|p| p.as_os_str() != "-") {
        Some(p) => summary.section.figures(p),
        None => Ok(Vec::new()),
    };
    match figures {
        Ok(f) => summary.figures = f.iter().map(|p| p.display().to_string()).collect(),
        Err(e) => {
            finish(summary, log, outcome.simulated_s)?;
            return Err(e);
        }
    }
    finish(summary, log, outcome.simulated_s)
}

/// The robot's section: its link as measured, and teaching-in's critical gain at the
/// delay measured (the loop's d·τ plus the link's 99th-percentile round trip beyond one
/// period, rounded up to whole samples).
fn robot_summary(sc: &Scenario, r: &crate::plant::ur::RobotInfo) -> crate::summary::RobotSummary {
    let tau = sc.session.tau_s;
    let d = sc.session.delay_samples;
    #[allow(clippy::cast_precision_loss)]
    let nominal = d as f64 * tau;
    let p99 = r.stats.round_trip_quantile(0.99);
    #[allow(clippy::cast_precision_loss)]
    let measured = p99.map(|rt| nominal + (rt.max(1) - 1) as f64 * r.period_s);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let bound = measured.map(|m| (m / tau - 1e-9).ceil().max(1.0) as usize);
    let kp = sc.controller.teaching_kp();
    let kp_crit = match (kp, bound) {
        (Some(_), Some(b)) => rehab_core::analysis::TeachingIn::new(
            sc.orthosis.m2_kg,
            sc.orthosis.s2_n_per_m,
            tau,
            None,
        )
        .ok()
        .and_then(|ti| rehab_core::analysis::table::kp_crit_at_delay(&ti, b, 0.0)),
        _ => None,
    };
    crate::summary::RobotSummary {
        controller_version: r.controller_version.clone(),
        serial_number: r.serial_number.clone(),
        mode: format!("{:?}", r.mode).to_lowercase(),
        period_s: r.period_s,
        packages: r.stats.packages,
        missed_cycles: r.stats.missed,
        dropped_packages: r.stats.dropped,
        round_trip_periods: r.stats.round_trip.to_vec(),
        round_trip_p50_periods: r.stats.round_trip_quantile(0.5),
        round_trip_p99_periods: p99,
        compute_p50_s: r.stats.compute_quantile_s(0.5),
        compute_p99_s: r.stats.compute_quantile_s(0.99),
        delay_nominal_s: nominal,
        delay_measured_s: measured,
        delay_bound_samples: bound,
        kp_s_per_kg: kp,
        kp_crit_at_measured_delay_s_per_kg: kp_crit,
        fault: r.fault.map(str::to_string),
    }
}

/// Close the log with the summary (its message counts go into the summary); a log that
/// could not be written is an error, after the file has been finished cleanly.
fn finish(mut summary: Summary, log: Option<LogObserver>, t_s: f64) -> Result<Summary, SimError> {
    if let Some(l) = log {
        let ok = l.ok;
        let json = serde_json::to_string(&summary).unwrap_or_default();
        let written = l.logger.finish(&json);
        match written {
            Ok(stats) => summary.messages = stats.counts,
            Err(e) => {
                return Err(SimError::LogStopped {
                    t_s,
                    reason: e.to_string(),
                })
            }
        }
        if !ok {
            return Err(SimError::LogStopped {
                t_s,
                reason: "the writer stopped accepting records".to_string(),
            });
        }
    }
    Ok(summary)
}

/// Where a log of `sc` would put `/reference/path`, for tools (the same points the log has).
#[must_use]
pub fn reference_path(sc: &Scenario) -> Vec<[f64; 3]> {
    path_points(sc)
}

/// Nobody on the handle.
#[derive(Debug, Clone, Copy, Default)]
struct NoLoad;

impl crate::engine::Load for NoLoad {
    fn force(&mut self, _: &crate::engine::LoadInput) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::zeros()
    }
}

/// A load with the scenario's `[disturbance]` added to its force.
struct Disturbed {
    /// The patient (or therapist).
    inner: Box<dyn crate::engine::Load>,
    /// The disturbance.
    disturbance: crate::scenario::DisturbanceCfg,
}

impl crate::engine::Load for Disturbed {
    fn force(&mut self, at: &crate::engine::LoadInput) -> nalgebra::Vector3<f64> {
        self.inner.force(at) + self.disturbance.force(at.t_s)
    }
    fn arm(&self) -> Option<crate::engine::ArmSample> {
        self.inner.arm()
    }
    fn reflex_peak_nm(&self) -> Option<f64> {
        self.inner.reflex_peak_nm()
    }
}
