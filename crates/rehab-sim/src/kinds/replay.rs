//! Teaching-in, then therapy replay (Kovács & Stépán §1; `controller.kind = "teach-replay"`),
//! as two phases of one session on one world: the therapist guides the orthosis under the
//! sampled Kovács–Stépán law ([`super::teaching`]) while the TCP path and the F/T forces are
//! recorded; the robot then replays the recorded path from where teaching-in left it (back to
//! the start, then forward, … `controller.replay_repeats` legs), with the recorded forces
//! plus a margin as the supervisor's taught thresholds.
//!
//! **Inner loop.** The replay commands joint positions: the inner joint position servo at
//! the physics rate (`rehab_core::control::servo`, computed torque critically damped at
//! `controller.servo_omega_rad_per_s`). The outer law at τ moves the commanded point along
//! the recorded path by arc length, a cosine speed profile per leg, and turns it into q_c by
//! the UR5's analytic IK (nearest branch). After a stop it freezes the commanded point: the
//! supervisor holds the arm there.

use nalgebra::{SVector, Vector3};
use rehab_core::control::score::Stats;
use rehab_core::control::servo::Setpoint;
use rehab_core::control::settings::TeachReplaySettings;
use rehab_core::control::teach::TaughtPath;
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::supervisor::{SafetyState, SupervisorConfig};
use serde::Serialize;

use super::plant::{self, KindLimits, PlantSpec};
use super::teaching::TeachingSummary;
use super::teaching::{TeachingInRun, TeachingLaw};
use crate::engine::{
    Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, PhaseStart, Session,
};
use crate::error::SimError;
use crate::patient::PatientKind;
use crate::setup::{PathCfg, Refused, Setup};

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

/// The replay law.
pub struct ReplayLaw {
    taught: TaughtPath,
    cum: Vec<f64>,
    length: f64,
    leg_s: f64,
    repeats: usize,
    model: Model<6>,
    data: Data<6>,
    rot: nalgebra::Matrix3<f64>,
    q_c: SVector<f64, 6>,
    qd_c: SVector<f64, 6>,
    target: Vector3<f64>,
    tau_s: f64,
    frozen: bool,
    legs: usize,
    t_last: f64,
    err: Stats,
    /// The configuration and joint rates where teaching-in left the arm (first sample).
    start: Option<(SVector<f64, 6>, SVector<f64, 6>)>,
    /// How long after its sample a command is released: d·τ [s].
    lead_s: f64,
    /// The taught thresholds are armed.
    armed: bool,
    /// The last commanded points (a ring of d + 1), to measure against the one in force.
    targets: [Vector3<f64>; 9],
    n_samples: usize,
    delay: usize,
    /// The lead-in's stop point has been added to the path.
    extended: bool,
    /// Largest replay speed along the path [m/s].
    speed_m_per_s: f64,
}

/// The lead-in before the first leg [s]: the arm, still moving as teaching-in left it,
/// decelerates to rest (joint rates falling to zero as a half cosine); the point where it stops
/// ends the path, so the first leg starts there at rest. A servo that stopped it at once
/// would shake the handle past the taught thresholds.
pub const LEAD_IN_S: f64 = 0.5;

/// What the lead-in may add to the path's length when the phase's duration is bounded [m].
const LEAD_IN_MAX_M: f64 = 0.2;

impl ReplayLaw {
    fn pose(&self, p: &Vector3<f64>) -> nalgebra::Matrix4<f64> {
        let mut t = nalgebra::Matrix4::identity();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        t[(0, 3)] = p.x;
        t[(1, 3)] = p.y;
        t[(2, 3)] = p.z;
        t
    }
}

impl Law for ReplayLaw {
    fn initial(&mut self, start: &PhaseStart) -> Setpoint {
        self.q_c = start.q;
        self.target = self
            .model
            .tip_pose(&mut self.data, &start.q)
            .translation
            .vector;
        // until the first command is released: on at the rates teaching-in left
        Setpoint::JointVelocity(start.qd)
    }

    fn sample(&mut self, m: &Measurement) -> Setpoint {
        let flange = self.model.tip_pose(&mut self.data, &m.q).translation.vector;
        if m.safety != SafetyState::Normal && !self.frozen {
            self.frozen = true;
            self.q_c = m.q;
            self.qd_c = SVector::zeros();
            self.target = flange;
        }
        let (q_s, qd_s) = *self.start.get_or_insert((m.q, m.qd));
        // a command computed now is released `lead_s` later (the clock's d samples)
        let t_cmd = m.t_s + self.lead_s;
        if !self.frozen && t_cmd < LEAD_IN_S {
            // q̇ falls as a half cosine, q̇_s·(1 + cos(πt/T))/2: no step of acceleration at
            // either end to ring the handle on its relaxer (the same stopping distance,
            // q̇_s·T/2, as a linear ramp)
            let (t, w) = (t_cmd, std::f64::consts::PI / LEAD_IN_S);
            self.q_c = q_s + qd_s * (0.5 * t + (w * t).sin() / (2.0 * w));
            self.qd_c = qd_s * (0.5 * (1.0 + (w * t).cos()));
            self.target = self
                .model
                .tip_pose(&mut self.data, &self.q_c)
                .translation
                .vector;
        } else if !self.frozen {
            if !self.extended {
                // the point where the lead-in brought the arm to rest ends the path: the
                // first leg starts there, at rest, and runs back along the taught path
                self.extended = true;
                let q_e = q_s + qd_s * (LEAD_IN_S / 2.0);
                let p_e = self.model.tip_pose(&mut self.data, &q_e).translation.vector;
                let last = self.taught.points[self.taught.points.len() - 1];
                self.length += (p_e - last).norm();
                self.taught.points.push(p_e);
                self.cum.push(self.length);
                self.leg_s = std::f64::consts::FRAC_PI_2 * self.length / self.speed_m_per_s;
            }
            // the commanded point by arc length, a cosine speed per leg; leg 0 runs back
            // from the end of the taught path (where teaching-in left the arm)
            let leg = (t_cmd - LEAD_IN_S) / self.leg_s;
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let li = leg.floor() as usize;
            let u = leg - leg.floor();
            let frac = 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
            let sl = if li % 2 == 0 { 1.0 - frac } else { frac } * self.length;
            self.legs = li.min(self.repeats);
            let p = if li >= self.repeats {
                // done: the end of the last leg
                if self.repeats % 2 == 0 {
                    self.length
                } else {
                    0.0
                }
            } else {
                sl
            };
            self.target = at_length(&self.taught.points, &self.cum, p);
            if let Ok(qn) = inverse_kinematics_nearest(&UR5_DH, &self.pose(&self.target), &self.q_c)
            {
                self.qd_c = (qn - self.q_c) / self.tau_s;
                self.q_c = qn;
            }
        }
        // the tracking error against the point commanded for now: the one computed d samples
        // ago (the clock's delay), not the one just computed for d samples ahead
        self.targets[self.n_samples % self.targets.len()] = self.target;
        let now = if self.frozen {
            self.target
        } else {
            let back = self.n_samples.saturating_sub(self.delay);
            self.targets[back % self.targets.len()]
        };
        self.n_samples += 1;
        if m.t_s >= LEAD_IN_S || self.frozen {
            self.err.add((flange - now).norm());
        }
        self.t_last = m.t_s;
        Setpoint::JointPosition {
            q_rad: self.q_c,
            qd_rad_per_s: self.qd_c,
        }
    }

    fn report(&self) -> LawReport {
        #[allow(clippy::cast_precision_loss)]
        LawReport { radial_error_m: self.err.peak(), phase_rad: self.legs as f64, ..LawReport::mode("replay") }
    }

    fn path_point(&self) -> Vector3<f64> {
        self.target
    }

    fn duration_s(&self) -> Option<f64> {
        #[allow(clippy::cast_precision_loss)]
        Some(
            LEAD_IN_S
                + std::f64::consts::FRAC_PI_2 * (self.length + LEAD_IN_MAX_M) / self.speed_m_per_s
                    * self.repeats as f64,
        )
    }

    fn safety_update(&mut self, phase: &SupervisorConfig) -> Option<SupervisorConfig> {
        // the taught thresholds hold for the replay itself: from the first leg on (during
        // the lead-in the arm comes to rest from teaching-in under the other limits)
        (!self.armed && self.t_last + self.lead_s >= LEAD_IN_S).then(|| {
            self.armed = true;
            SupervisorConfig {
                taught_thresholds: Some(self.taught.thresholds),
                taught_norm_n: Some(self.taught.force_norm_threshold_n.max(1.0)),
                ..*phase
            }
        })
    }

    fn done(&self) -> bool {
        #[allow(clippy::cast_precision_loss)]
        let end = LEAD_IN_S + self.leg_s * self.repeats as f64;
        self.extended && !self.frozen && self.t_last + self.lead_s >= end
    }
}

/// How long the therapist takes to let go of the handle when the replay starts [s].
pub const RELEASE_S: f64 = 0.25;

/// The therapist letting go of the handle as the replay starts (the force teaching-in ended
/// with, along base x, falling linearly to zero over [`RELEASE_S`], faster than the arm
/// comes to rest: a hand still pushing on an arm that stops would press the handle past
/// the taught thresholds, and one let go at once would set the undamped relaxer swinging),
/// then a push along base x for 0.2 s from `at_s` into the replay [N].
struct Push {
    release_n: f64,
    force_n: f64,
    at_s: f64,
}

impl ReplayLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self, simulated_s: f64) -> TrackingSummary {
        TrackingSummary {
            mean_position_error_m: self.err.mean(),
            radial_error_peak_m: self.err.peak(),
            completed_s: self.done().then_some(simulated_s),
        }
    }
}

impl Load for Push {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        let release = self.release_n * (1.0 - at.t_s / RELEASE_S).max(0.0);
        let push = if self.force_n != 0.0 && at.t_s >= self.at_s && at.t_s < self.at_s + 0.2 {
            self.force_n
        } else {
            0.0
        };
        Vector3::x() * (release + push)
    }
}

/// The replay law from the taught path of the teaching-in law before it.
fn replay_after(
    sc: &Setup,
    c: &TeachReplaySettings,
    teach: &dyn Law,
    q: &SVector<f64, 6>,
) -> Result<Box<dyn Law>, SimError> {
    let t = teach
        .as_any()
        .downcast_ref::<TeachingLaw>()
        .ok_or(SimError::World("a replay needs teaching-in before it"))?;
    let mut taught = t
        .taught(c.threshold_margin)
        .ok_or(SimError::World("teaching-in without its recorder"))?;
    // axes the therapist did not load get a floor (1 N, 0.5 N·m) so the thresholds are valid
    for i in 0..6 {
        taught.thresholds[i] = taught.thresholds[i].max(if i < 3 { 1.0 } else { 0.5 });
    }
    if taught.points.len() < 2 {
        return Err(SimError::NothingTaught {
            points: taught.points.len(),
        });
    }
    // room for the lead-in's stop point (added once, in the loop)
    taught.points.reserve_exact(1);
    let mut cum = Vec::with_capacity(taught.points.len() + 1);
    let mut acc = 0.0;
    cum.push(0.0);
    for w in taught.points.windows(2) {
        acc += (w[1] - w[0]).norm();
        cum.push(acc);
    }
    let model = plant::arm_model()?;
    let data = Data::new(&model);
    let mut law = ReplayLaw {
        taught,
        cum,
        length: acc,
        leg_s: std::f64::consts::FRAC_PI_2 * acc / c.replay_speed_m_per_s.max(1e-6),
        repeats: c.replay_repeats,
        model,
        data,
        rot: plant::flange_down(),
        q_c: *q,
        qd_c: SVector::zeros(),
        target: Vector3::zeros(),
        tau_s: sc.session.tau_s,
        frozen: false,
        legs: 0,
        t_last: 0.0,
        err: Stats::default(),
        start: None,
        #[allow(clippy::cast_precision_loss)]
        lead_s: sc.session.delay_samples as f64 * sc.session.tau_s,
        armed: false,
        targets: [Vector3::zeros(); 9],
        n_samples: 0,
        delay: sc.session.delay_samples.min(8),
        extended: false,
        speed_m_per_s: c.replay_speed_m_per_s.max(1e-6),
    };
    law.target = law.model.tip_pose(&mut law.data, q).translation.vector;
    Ok(Box::new(law))
}

/// The two-phase session: teaching-in (recorded), then the replay with the settings `c`.
///
/// # Errors
/// A configuration refused.
pub fn build(sc: &Setup, c: &TeachReplaySettings) -> Result<Session, SimError> {
    let r = TeachingInRun::of(sc, c.kp_s_per_kg);
    let spec = PlantSpec {
        servo_omega_rad_per_s: c.servo_omega_rad_per_s,
        ..PlantSpec::of(sc)
    };
    let mut session = super::teaching::session(&r, &spec, true)?;
    let (q0, _) = session.world.joint_state();
    let start_tcp = plant::tcp_at(&q0)?;
    let (scc, c) = (sc.clone(), *c);
    // the replay's duration is the law's (legs × leg time); this bounds it
    session.phases.push(Phase {
        name: "replay",
        duration_s: 3600.0,
        law: LawSource::After(Box::new(move |prev, q| replay_after(&scc, &c, prev, q))),
        load: Box::new(Push {
            release_n: r.profile.map_or(
                if r.duration_s < r.force_until_s {
                    r.force_n
                } else {
                    0.0
                },
                |p| p.at(r.duration_s),
            ),
            force_n: sc.patient.force().push.0,
            at_s: sc.patient.force().push.1,
        }),
        safety: plant::safety(sc, super::teaching::LIMITS, &start_tcp)?,
    });
    Ok(session)
}

/// A tracked path (the replay).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct TrackingSummary {
    /// Mean distance of the flange to the commanded point in force [m].
    pub mean_position_error_m: f64,
    /// Its peak [m].
    pub radial_error_peak_m: f64,
    /// When the replay ended, all legs done [s] (None: a stop ended it).
    pub completed_s: Option<f64>,
}

/// The replay's section: teaching-in's, then the tracking of the path it taught (None: a
/// stop ended the session before the replay began).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReplaySummary {
    /// The teaching phase.
    #[serde(flatten)]
    pub teaching: TeachingSummary,
    /// The replay phase.
    #[serde(flatten)]
    pub tracking: Option<TrackingSummary>,
}

/// Teaching-in, then the taught path replayed (`controller.kind = "teach-replay"`).
#[derive(Debug, Clone, Copy)]
pub struct TeachReplay;

impl super::Kind for TeachReplay {
    type Settings = TeachReplaySettings;
    type Section = ReplaySummary;
    const ABOUT: &'static str =
        "teaching-in recorded, then the taught path replayed under a position servo (Kovács & Stépán; Blokkum §2.3)";
    const PATH: Option<&'static str> = Some("recorded");
    const PATH_RULE: &'static str = "\"recorded\" with controller.kind = \"teach-replay\"";

    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &["force_n", "until_s", "profile", "push_n", "push_at_s"]
    }
    fn default_path() -> Option<PathCfg> {
        Some(PathCfg::Recorded(crate::setup::RecordedPath {}))
    }
    fn validate(c: &Self::Settings, _: &Setup) -> Result<(), Refused> {
        c.validate().map_err(|e| Refused::core("controller", &e))
    }
    fn limits(_: &Setup) -> KindLimits {
        super::teaching::LIMITS
    }
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError> {
        match &setup.path {
            Some(PathCfg::Recorded(_)) => build(setup, c),
            _ => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(
        _: &Setup,
        _: &Self::Settings,
        session: &Session,
        simulated_s: f64,
    ) -> Option<ReplaySummary> {
        Some(ReplaySummary {
            teaching: super::law::<TeachingLaw>(session)?.section(),
            tracking: super::law::<ReplayLaw>(session).map(|r| r.section(simulated_s)),
        })
    }
}

impl super::SectionText for ReplaySummary {
    fn terminal(&self) -> Vec<String> {
        let mut v = self.teaching.terminal();
        if let Some(r) = &self.tracking {
            v.push(format!(
                "  replay: tracking mean {:.2} mm, peak {:.2} mm, {}",
                r.mean_position_error_m * 1e3,
                r.radial_error_peak_m * 1e3,
                r.completed_s.map_or_else(
                    || "not completed".to_string(),
                    |t| format!("done at {t:.2} s")
                )
            ));
        }
        v
    }
    fn brief(&self) -> Vec<String> {
        let mut v = self.teaching.brief();
        if let Some(r) = &self.tracking {
            v.push(format!(
                "replay tracking {:.2} mm mean, {:.2} mm peak",
                r.mean_position_error_m * 1e3,
                r.radial_error_peak_m * 1e3
            ));
        }
        v
    }
}
