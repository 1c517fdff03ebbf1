//! The teaching-in case of Kovács & Stépán on the Rapier UR5 (`controller.kind =
//! "kovacs-stepan"`): the therapist pushes the orthosis handle along base x; the
//! Kovács–Stépán law (eq. 3) commands the TCP velocity along that axis from the sampled
//! sensor force; the loop holds it by the ZOH and releases it d samples late (the clock of
//! `rehab-core`, as in the analysis). The inner joint velocity servo resolves the twist with
//! the singularity-robust inverse (`rehab_core::control::servo`) at the physics rate, and
//! the supervisor (hand-guiding limits: 0.25 m/s, a 0.3 m workspace sphere, the
//! singularity distance, the sensor's range) has the last word.
//!
//! Optionally the patient's articulated arm is in the cuff, and the online stability guard
//! schedules kp from an RLS estimate of the relaxer's stiffness (Kovács & Stépán eq. (39)).

use nalgebra::{SVector, Vector3};
use rehab_core::analysis::table::kp_crit_table;
use rehab_core::control::force::KovacsStepan1;
use rehab_core::control::guard::{CritTable, GuardConfig, GuardOutput, StabilityGuard};
use rehab_core::control::score::Stats;
use rehab_core::control::servo::Setpoint;
use rehab_core::control::settings::KovacsStepanSettings;
use rehab_core::control::teach::{TaughtPath, TeachingInRecorder};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::supervisor::SafetyState;
use serde::Serialize;

use super::plant::{self, KindLimits, PlantSpec};
use crate::engine::{
    self, ArmSample, Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, PhaseStart,
    Session,
};
use crate::error::SimError;
use crate::human_arm::{ArmCfg, HumanArm};
use crate::patient::{PatientKind, Profile};
use crate::plant::{Integrator, OrthosisParams, PlantKind};
use crate::setup::{Refused, SafetyCfg, SensorCfg, Setup};

/// What teaching-in (and the replay after it) tightens: the workspace to 0.3 m about the
/// start (the TCP speed is the patient default, ISO 10218-1's 0.25 m/s for hand guiding).
pub const LIMITS: KindLimits = KindLimits {
    tcp_speed_limit_m_per_s: None,
    workspace_radius_m: Some(0.3),
};

/// Most force samples a teaching-in law keeps for its ratio and vibration (2^22: 35 h at
/// τ = 30 ms); later samples are not kept.
pub const MAX_KEPT_SAMPLES: usize = 1 << 22;

/// One teaching-in run.
#[derive(Debug, Clone, PartialEq)]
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
    pub profile: Option<Profile>,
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
    pub sensor: Option<(SensorCfg, u64)>,
    /// The supervisor's per-session limits (defaults: hand guiding).
    pub safety: SafetyCfg,
    /// The sensor's range for the supervisor [N] (the sensor model's, or 50 N).
    pub sensor_range_n: f64,
    /// Which plant (default Rapier).
    pub plant: PlantKind,
    /// The model plant's integrator (default semi-implicit Euler).
    pub integrator: Integrator,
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
    /// The case study (Kovács & Stépán eq. (37)) at gain `kp`: τ = 30 ms, d = 1, undamped
    /// relaxer, the ideal sensor, physics at 1 ms (as the teaching scenarios).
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
            dt_s: 0.001,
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
            safety: SafetyCfg::default(),
            sensor_range_n: 50.0,
            plant: PlantKind::Rapier,
            integrator: Integrator::SemiImplicitEuler,
        }
    }

    /// The teaching-in a scenario describes, at gain `kp` [s/kg].
    #[must_use]
    pub fn of(sc: &Setup, kp: f64) -> Self {
        let s = &sc.session;
        let f = sc.patient.force();
        Self {
            kp_s_per_kg: kp,
            tau_s: s.tau_s,
            delay_samples: s.delay_samples,
            force_n: f.force_n,
            force_until_s: f.until_s,
            profile: sc.patient.force_profile(),
            duration_s: s.duration_s,
            dt_s: s.dt_s,
            orthosis: plant::orthosis(
                sc,
                OrthosisParams {
                    d1_n_s_per_m: 0.0,
                    sensor_mass_kg: 0.01,
                    ..OrthosisParams::default()
                },
            ),
            arm: (sc.patient.kind() == PatientKind::Articulated)
                .then(|| ArmLoad::behind_handle(sc.arm)),
            guard: sc.guard.enabled.then_some(GuardConfig {
                m2_kg: sc.orthosis.m2_kg,
                tau_s: s.tau_s,
                kp_nominal_s_per_kg: kp,
                margin: sc.guard.margin,
                forgetting: sc.guard.forgetting,
                s_initial_n_per_m: sc.guard.s_initial_n_per_m,
                max_gain_rate: sc.guard.max_gain_rate,
            }),
            sensor: Some((sc.sensor, s.seed)),
            safety: sc.safety.clone(),
            sensor_range_n: sc.sensor.range_n,
            plant: sc.session.plant,
            integrator: sc.session.integrator,
        }
    }

    fn plant(&self, substeps: usize, joint_damping: f64, servo_omega: f64) -> PlantSpec {
        PlantSpec {
            dt_s: self.dt_s,
            tau_s: self.tau_s,
            delay_samples: self.delay_samples,
            substeps,
            joint_damping_nm_s_per_rad: joint_damping,
            sensor: self.sensor,
            servo_omega_rad_per_s: servo_omega,
            plant: self.plant,
            integrator: self.integrator,
            // the study helpers ([`run`]) simulate: a robot's session is built from its
            // scenario ([`build`])
            ur: None,
        }
    }
}

/// The Kovács–Stépán teaching-in law (eq. 3) along one axis, with the guard and a recorder.
pub struct TeachingLaw {
    run: TeachingInRun,
    ks: KovacsStepan1,
    guard: Option<StabilityGuard>,
    /// The guard's kp_crit tables for the delays d, d + 1, … (None: the closed form, d = 1);
    /// beyond d + 1 only on a robot, whose link may measure slower than configured.
    guard_tables: Vec<Option<CritTable>>,
    /// The delay the guard's kp_crit is for now [samples].
    guard_delay: usize,
    axis: Vector3<f64>,
    f_static: f64,
    defl0: f64,
    ts: Vec<f64>,
    fs: Vec<f64>,
    last: (f64, f64),
    last_guard: Option<GuardOutput>,
    margin_min: f64,
    stopped_at: Option<f64>,
    // when the limiter first shaped the command (the analysed loop ends there)
    limited_at: Option<f64>,
    recorder: Option<(TeachingInRecorder, Model<6>, Data<6>)>,
    start_tcp: Vector3<f64>,
    /// The analysis of this loop, where it describes it (d = 1, undamped relaxer, fixed
    /// kp, no arm).
    analysis: Option<rehab_core::analysis::TeachingIn>,
}

impl TeachingLaw {
    /// The sampled force error along the axis: (t [s], F [N]) at each controller sample,
    /// F the sensed force minus its initial value (the payload's static load).
    #[must_use]
    pub fn trace(&self) -> (&[f64], &[f64]) {
        (&self.ts, &self.fs)
    }

    /// The path and forces recorded for a replay, with `margin` on the peak forces.
    #[must_use]
    pub fn taught(&self, margin: f64) -> Option<TaughtPath> {
        self.recorder.as_ref().map(|(r, _, _)| r.finish(margin))
    }

    /// When the supervisor first stopped the arm [s into the phase].
    #[must_use]
    pub const fn stopped_at_s(&self) -> Option<f64> {
        self.stopped_at
    }
}

impl Law for TeachingLaw {
    fn initial(&mut self, _: &PhaseStart) -> Setpoint {
        Setpoint::TaskTwist(SVector::zeros())
    }

    fn sample(&mut self, m: &Measurement) -> Setpoint {
        if m.limited && self.limited_at.is_none() {
            self.limited_at = Some(m.t_s);
        }
        if m.safety != SafetyState::Normal && self.stopped_at.is_none() {
            self.stopped_at = Some(m.t_s);
        }
        // the sensed force (positive when the TCP leads the handle) and the handle speed
        let force = -(m.force_base_n.dot(&self.axis) - self.f_static);
        if let Some(g) = self.guard.as_mut() {
            // the delay measured: the table for it (the longest tabulated beyond)
            if m.delay_samples != self.guard_delay && !self.guard_tables.is_empty() {
                let i = m
                    .delay_samples
                    .saturating_sub(self.run.delay_samples)
                    .min(self.guard_tables.len() - 1);
                g.set_table(self.guard_tables[i]);
                self.guard_delay = self.run.delay_samples + i;
            }
            // the relaxer's deflection along the axis, the compliance the force acts through:
            // TCP minus handle, from the same handle measurement that feeds the law's ẋ2 term
            let delta = -(m.relaxer_deflection_m.dot(&self.axis) - self.defl0);
            let out = g.step(force, delta);
            // the guard's gain is finite by construction; a refused one keeps the last
            let _ = self.ks.set_gain(out.kp_s_per_kg);
            if m.t_s >= self.run.duration_s / 2.0 {
                self.margin_min = self.margin_min.min(out.margin);
            }
            self.last_guard = Some(out);
        }
        let (v, _) = self.ks.step(force, m.handle_m_per_s.dot(&self.axis));
        if self.ts.len() < self.ts.capacity() {
            self.ts.push(m.t_s);
            self.fs.push(force);
        }
        if let Some((rec, model, data)) = self.recorder.as_mut() {
            let tcp = model.tip_pose(data, &m.q).translation.vector;
            rec.record(
                m.t_s,
                &tcp,
                &SVector::from([force, 0.0, 0.0, 0.0, 0.0, 0.0]),
            );
        }
        self.last = (force, v);
        let a = self.axis * v;
        Setpoint::TaskTwist(SVector::from([a.x, a.y, a.z, 0.0, 0.0, 0.0]))
    }

    fn report(&self) -> LawReport {
        let (force, v) = self.last;
        LawReport { patient_force_n: force, speed_m_per_s: v, margin: self.last_guard.map_or(f64::NAN, |g| g.margin), ..LawReport::mode("teaching-in") }
    }

    fn path_point(&self) -> Vector3<f64> {
        self.start_tcp
    }
}

/// The therapist's force along the axis (constant until a time, or a profile) and the
/// articulated arm's cuff force, if an arm is in the cuff.
struct TeachingLoad {
    axis: Vector3<f64>,
    force_n: f64,
    until_s: f64,
    profile: Option<Profile>,
    arm: Option<(HumanArm, Vector3<f64>, ArmLoad)>,
    reflex_peak_nm: f64,
}

impl TeachingLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> TeachingSummary {
        let r = &self.run;
        let (t, f) = (&self.ts, &self.fs);
        let simulated = t.last().map_or(0.0, |x| x + r.tau_s);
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
                let e = r.force_until_s.min(simulated);
                (e * 2.0 / 3.0, e, r.force_n)
            }
        };
        // a stop inside the window leaves no steady phase to measure: no ratio then
        let cut = self.stopped_at.is_some_and(|s| s < end);
        let mut ferr = Stats::default();
        for (ti, fi) in t.iter().zip(f) {
            if *ti > start && *ti < end && !cut {
                ferr.add(*fi);
            }
        }
        // the vibration before a protective stop, or before the limiter first shaped the
        // command (the analysis describes the unlimited loop)
        let until_stop = match (self.stopped_at, self.limited_at) {
            (Some(a), Some(b)) => a.min(b),
            (a, b) => a.or(b).unwrap_or(simulated),
        };
        let n_before = t.iter().take_while(|ti| **ti < until_stop).count();
        let period = rehab_core::analysis::sim::measure_period(
            &t[..n_before],
            &f[..n_before],
            until_stop / 3.0,
        );
        // the growth per sample from the last change of the therapist's force (three
        // samples after it) to a stop, against the analysis' spectral radius for the loop
        let last_change = r.profile.map_or(
            if r.force_until_s < until_stop {
                r.force_until_s
            } else {
                0.0
            },
            |p| p.last_time(),
        );
        let from = last_change + 3.0 * r.tau_s;
        let growth =
            rehab_core::analysis::sim::measure_growth_per_sample(t, f, from, until_stop, r.tau_s);
        TeachingSummary {
            force_error_mean_n: (ferr.count() > 0).then(|| ferr.mean()),
            force_error_rms_n: (ferr.count() > 0).then(|| ferr.rms()),
            force_error_peak_n: (!f.is_empty())
                .then(|| f.iter().fold(0.0f64, |a, x| a.max(x.abs()))),
            force_error_ratio: (ferr.count() > 0 && f_end != 0.0).then(|| -ferr.mean() / f_end),
            vibration_hz: period
                .filter(|_| growth.is_some_and(|g| g > 1.0))
                .map(|p| 1.0 / p),
            growth_per_sample: growth,
            spectral_radius: self.analysis.map(|a| a.spectral_radius(r.kp_s_per_kg)),
            guard: self.last_guard.map(|g| GuardSummary {
                stiffness_n_per_m: g.stiffness_n_per_m,
                kp_crit_s_per_kg: g.kp_crit_s_per_kg,
                kp_s_per_kg: g.kp_s_per_kg,
                kp_nominal_s_per_kg: r.kp_s_per_kg,
                margin_min: self.margin_min,
                delay_samples: self.guard_delay,
            }),
        }
    }
}

impl Load for TeachingLoad {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        let mut f = self.axis
            * match self.profile {
                Some(p) => p.at(at.t_s),
                None if at.t_s < self.until_s => self.force_n,
                None => 0.0,
            };
        if let Some((h, h0, a)) = self.arm.as_mut() {
            // the patient's reach: the target moves along the axis, then stays
            let f_cuff = h.cuff_force_on_handle(&at.handle_m, &at.handle_m_per_s);
            let s = if a.cfg.reach_s > 0.0 {
                (at.t_s / a.cfg.reach_s).min(1.0)
            } else {
                1.0
            };
            let target = *h0 + self.axis * (a.cfg.reach_m * s);
            h.step(at.t_s, &target, &f_cuff);
            self.reflex_peak_nm = self
                .reflex_peak_nm
                .max(h.reflex_nm[0].abs())
                .max(h.reflex_nm[1].abs());
            f += f_cuff;
        }
        f
    }

    fn arm(&self) -> Option<ArmSample> {
        self.arm.as_ref().map(|(h, _, _)| plant::arm_sample(h))
    }

    fn reflex_peak_nm(&self) -> Option<f64> {
        self.arm.as_ref().map(|_| self.reflex_peak_nm)
    }
}

/// The start of teaching-in: the flange pointing down at (0.35, 0.25, 0.35) m.
///
/// # Errors
/// [`SimError::Unreachable`] (never, for the UR5).
pub fn start() -> Result<SVector<f64, 6>, SimError> {
    plant::ik(
        &plant::flange_down(),
        &Vector3::new(0.35, 0.25, 0.35),
        &SVector::from([0.5, -1.4, 1.6, -1.8, -1.57, 0.0]),
        "the teaching-in start",
    )
}

/// The teaching-in session of `r` (one phase), with a recorder for a replay when `record`.
///
/// # Errors
/// A configuration refused.
pub fn session(
    r: &TeachingInRun,
    plant_spec: &PlantSpec,
    record: bool,
) -> Result<Session, SimError> {
    let q0 = start()?;
    let mut session = plant::session(plant_spec, &q0, r.orthosis, Vec::new())?;
    let (law, load) = phase_parts(r, &session, &q0, record)?;
    let start_tcp = plant::tcp_at(&q0)?;
    session.phases.push(Phase {
        name: "teaching-in",
        duration_s: r.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load: Box::new(load),
        safety: plant::safety_with(&r.safety, LIMITS, r.sensor_range_n, r.dt_s, &start_tcp)?,
    });
    Ok(session)
}

/// The stability guard of `r`, if on, and its kp_crit tables for the loop's d and `extra`
/// samples more (the closed form for d = 1, a table of the exact map otherwise).
#[allow(clippy::type_complexity)]
fn guard_for(
    r: &TeachingInRun,
    extra: usize,
) -> Result<(Vec<Option<CritTable>>, Option<StabilityGuard>), SimError> {
    let guard_tables: Vec<Option<CritTable>> = match &r.guard {
        Some(g) => (r.delay_samples..=r.delay_samples + extra)
            .map(|d| {
                (d != 1)
                    .then(|| {
                        kp_crit_table(
                            g.m2_kg,
                            g.tau_s,
                            d,
                            0.0,
                            g.s_initial_n_per_m / 10.0,
                            g.s_initial_n_per_m * 10.0,
                        )
                    })
                    .transpose()
            })
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    let guard = r
        .guard
        .map(|g| match guard_tables.first().copied().flatten() {
            Some(t) => StabilityGuard::with_table(g, t),
            None => StabilityGuard::new(g),
        })
        .transpose()?;
    Ok((guard_tables, guard))
}

fn phase_parts(
    r: &TeachingInRun,
    session: &Session,
    q0: &SVector<f64, 6>,
    record: bool,
) -> Result<(TeachingLaw, TeachingLoad), SimError> {
    let w = &session.world;
    let axis = Vector3::x();
    // the guard's kp_crit for the loop's d (the closed form for d = 1, a table of the exact
    // map otherwise), and on a robot for up to three samples more, which the link may
    // measure
    let extra = if w.robot().is_some() { 3 } else { 0 };
    let (guard_tables, mut guard) = guard_for(r, extra)?;
    let kp0 = guard
        .as_mut()
        .map_or(r.kp_s_per_kg, |g| g.step(0.0, 0.0).kp_s_per_kg);
    // the loop's clock delays the command by d samples: the law itself has none
    let ks = KovacsStepan1::new(kp0, 0)?;
    let (h0, _) = w.handle_state();
    let arm = match r.arm {
        Some(a) => {
            let shoulder = a
                .cfg
                .shoulder_m
                .map_or(h0 + a.shoulder_from_handle_m, Vector3::from);
            Some((HumanArm::new(a.cfg, shoulder, &h0, r.dt_s)?, h0, a))
        }
        None => None,
    };
    let n =
        session.clock.steps_for(r.duration_s).unwrap_or(1) / session.clock.steps_per_sample() + 2;
    let keep = usize::try_from(n)
        .unwrap_or(MAX_KEPT_SAMPLES)
        .min(MAX_KEPT_SAMPLES);
    let recorder = if record {
        let m = plant::arm_model()?;
        let d = Data::new(&m);
        Some((TeachingInRecorder::new(keep.max(2), 0.002)?, m, d))
    } else {
        None
    };
    let law = TeachingLaw {
        run: r.clone(),
        ks,
        guard,
        guard_tables,
        guard_delay: r.delay_samples,
        axis,
        f_static: w.payload_force_on_flange().dot(&axis),
        defl0: w.relaxer_deflection().dot(&axis),
        ts: Vec::with_capacity(keep),
        fs: Vec::with_capacity(keep),
        last: (0.0, 0.0),
        last_guard: None,
        margin_min: f64::INFINITY,
        stopped_at: None,
        limited_at: None,
        recorder,
        start_tcp: plant::tcp_at(q0)?,
        analysis: (r.delay_samples == 1
            && r.orthosis.d2_n_s_per_m == 0.0
            && r.guard.is_none()
            && r.arm.is_none())
        .then(|| {
            rehab_core::analysis::TeachingIn::new(
                r.orthosis.m2_kg,
                r.orthosis.s2_n_per_m,
                r.tau_s,
                // the analysis' sensor is the world's: in series only when it is compliant
                (r.orthosis.model == crate::plant::OrthosisModel::Multibody)
                    .then_some(r.orthosis.s1_n_per_m),
            )
            .ok()
        })
        .flatten(),
    };
    let load = TeachingLoad {
        axis,
        force_n: r.force_n,
        until_s: r.force_until_s,
        profile: r.profile,
        arm,
        reflex_peak_nm: 0.0,
    };
    Ok((law, load))
}

/// The teaching-in session of a scenario.
///
/// # Errors
/// A configuration refused.
pub fn build(sc: &Setup, c: &KovacsStepanSettings) -> Result<Session, SimError> {
    session(
        &TeachingInRun::of(sc, c.kp_s_per_kg),
        &PlantSpec::of(sc),
        false,
    )
}

/// Run `r` (one substep, no joint damping) and return the sampled force error along the
/// axis: (t [s], F [N]) at each controller sample, F the sensed force minus its initial
/// value (the payload's static load).
///
/// # Errors
/// A configuration refused.
pub fn run(r: &TeachingInRun) -> Result<(Vec<f64>, Vec<f64>), SimError> {
    let mut s = session(r, &r.plant(1, 0.0, 30.0), false)?;
    let mut stats = crate::observe::SafetyStats::default();
    engine::run(&mut s, &mut stats)?;
    let law = s
        .laws()
        .next()
        .and_then(|l| l.as_any().downcast_ref::<TeachingLaw>())
        .ok_or(SimError::World("the teaching-in law"))?;
    let (t, f) = law.trace();
    Ok((t.to_vec(), f.to_vec()))
}

/// Teaching-in (Kovács & Stépán).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct TeachingSummary {
    /// The sensed force error over the steady phase, mean [N] (None when a stop cut it).
    pub force_error_mean_n: Option<f64>,
    /// Its RMS [N].
    pub force_error_rms_n: Option<f64>,
    /// The largest sensed force error over the run [N] (None: no controller sample).
    pub force_error_peak_n: Option<f64>,
    /// The steady force-error ratio |ΔF/F0| measured [1] (Kovács & Stépán eq. 7; None: no
    /// steady phase, or no final force to divide by).
    pub force_error_ratio: Option<f64>,
    /// The frequency of the sensed force's vibration [Hz], reported only when the
    /// oscillation grows (a self-excited vibration, Kovács & Stépán §4); a decaying
    /// oscillation is no vibration (None).
    pub vibration_hz: Option<f64>,
    /// The measured growth of the sensed force's oscillation per controller sample [1] (> 1:
    /// growing), before any stop (None: too few samples to measure).
    pub growth_per_sample: Option<f64>,
    /// The spectral radius ρ [1] the analysis gives for the same m2, s2, s1, τ and kp (Kovács &
    /// Stépán eq. (17)); None where the analysis does not describe the session (d ≠ 1, a
    /// damped relaxer, the guard scheduling kp, or an arm in the cuff).
    pub spectral_radius: Option<f64>,
    /// With the stability guard on: what it estimated and scheduled (None: `guard.enabled`
    /// false).
    pub guard: Option<GuardSummary>,
}

/// The stability guard's record over a session (`rehab_core::control::guard`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct GuardSummary {
    /// Its stiffness estimate ŝ at the end [N/m].
    pub stiffness_n_per_m: f64,
    /// kp_crit at that estimate and `delay_samples` [s/kg]: Kovács & Stépán eq. (39) for
    /// d = 1, the exact map's (eq. (17) generalised) otherwise.
    pub kp_crit_s_per_kg: f64,
    /// The gain it scheduled at the end [s/kg].
    pub kp_s_per_kg: f64,
    /// The gain asked for, `controller.kp_s_per_kg` [s/kg].
    pub kp_nominal_s_per_kg: f64,
    /// The smallest margin 1 − kp/kp_crit over the second half of the session [1].
    pub margin_min: f64,
    /// The delay its kp_crit was for at the end [samples]: the scenario's d, or on a robot
    /// the delay measured (d plus the link's round trip beyond one period, rounded up).
    pub delay_samples: usize,
}

/// Kovács & Stépán's teaching-in (`controller.kind = "kovacs-stepan"`).
#[derive(Debug, Clone, Copy)]
pub struct TeachingIn;

impl super::Kind for TeachingIn {
    type Settings = KovacsStepanSettings;
    type Section = TeachingSummary;
    const ABOUT: &'static str =
        "sampled force control in teaching-in, with the online stability guard (Kovács & Stépán 2002)";
    const PATH_RULE: &'static str =
        "none with controller.kind = \"kovacs-stepan\": leave [path] out";
    const TAKES_GUARD: bool = true;

    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &["force_n", "until_s", "profile"]
    }
    fn validate(c: &Self::Settings, _: &Setup) -> Result<(), Refused> {
        c.validate().map_err(|e| Refused::core("controller", &e))
    }
    fn limits(_: &Setup) -> KindLimits {
        LIMITS
    }
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError> {
        match &setup.path {
            None => build(setup, c),
            Some(_) => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(
        _: &Setup,
        _: &Self::Settings,
        session: &Session,
        _: f64,
    ) -> Option<TeachingSummary> {
        super::law::<TeachingLaw>(session).map(TeachingLaw::section)
    }
    fn teaching_kp(c: &Self::Settings) -> Option<f64> {
        Some(c.kp_s_per_kg)
    }
}

impl super::SectionText for TeachingSummary {
    fn terminal(&self) -> Vec<String> {
        use super::fig;
        vec![format!(
            "  teaching-in: force-error ratio {}, growth per sample {} (analysis {}){}",
            fig(self.force_error_ratio, 1.0, 4),
            fig(self.growth_per_sample, 1.0, 4),
            fig(self.spectral_radius, 1.0, 4),
            self.vibration_hz
                .map_or_else(String::new, |f| format!(", vibration {f:.3} Hz"))
        )]
    }
    fn brief(&self) -> Vec<String> {
        use super::fig;
        let mut p = format!(
            "ratio {}, growth {} per sample (ρ {})",
            fig(self.force_error_ratio, 1.0, 4),
            fig(self.growth_per_sample, 1.0, 4),
            fig(self.spectral_radius, 1.0, 4)
        );
        if let Some(v) = self.vibration_hz {
            p.push_str(&format!(", vibration {v:.3} Hz"));
        }
        if let Some(g) = &self.guard {
            p.push_str(&format!(
                ", guard ŝ {:.0} N/m, kp_crit {:.5}, kp {:.5} s/kg",
                g.stiffness_n_per_m, g.kp_crit_s_per_kg, g.kp_s_per_kg
            ));
        }
        vec![p]
    }
}
