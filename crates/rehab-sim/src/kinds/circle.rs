//! The thesis's therapy circle (`controller.kind = "thesis-hybrid"`, Blokkum ch. 5–6): the
//! hybrid position/force controller [`ThesisHybrid`] commands joint torques at τ from the
//! sensed force less the payload's weight; the patient pushes along the circle's tangent
//! (a force profile) or leads with the articulated arm in the cuff.

use nalgebra::{SVector, Vector3};
use rehab_core::control::hybrid::{CirclePath, HybridOutput, ThesisHybrid, ThesisHybridConfig};
use rehab_core::control::score::{AssistanceRatio, PathScore, Stats};
use rehab_core::control::servo::Setpoint;
use rehab_core::control::settings::ThesisHybridSettings;
use rehab_core::robot::Model;
use serde::Serialize;

use super::plant::{self, KindLimits};
use crate::engine::{
    ArmSample, Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, Session,
};
use crate::error::SimError;
use crate::human_arm::HumanArm;
use crate::patient::{Patient, PatientKind};
use crate::plant::OrthosisParams;
use crate::setup::{PathCfg, Refused, Setup};

/// The circle's law and its statistics.
pub struct CircleLaw {
    ctrl: ThesisHybrid,
    path: CirclePath,
    tau_s: f64,
    last: Option<HybridOutput>,
    score: PathScore,
    ferr: Stats,
    path_err: Stats,
    total: Stats,
    control: Stats,
    radial: Stats,
    assist: AssistanceRatio,
    turns: f64,
    last_phase: f64,
    samples: u64,
    triggered: u64,
}

impl Law for CircleLaw {
    fn sample(&mut self, m: &Measurement) -> Setpoint {
        let o = self.ctrl.step(&m.q, &m.qd, &m.patient_force_est_n);
        self.samples += 1;
        let tau_pi = 2.0 * std::f64::consts::PI;
        let mut dphi = o.phase_rad - self.last_phase;
        if dphi > std::f64::consts::PI {
            dphi -= tau_pi;
        }
        if dphi < -std::f64::consts::PI {
            dphi += tau_pi;
        }
        if self.samples > 1 {
            self.turns += dphi * self.path.direction / tau_pi;
        }
        self.last_phase = o.phase_rad;
        self.radial.add(o.radial_error_m);
        if o.triggered {
            self.triggered += 1;
            if m.t_s > 2.0 {
                self.ferr.add(o.reference_n - o.total_force_n);
                self.total.add(o.total_force_n);
                // with a modelled arm: the whole force along the path, its weight included,
                // against the trigger's reference
                if let Some(g) = self.ctrl.config().gravity_ref {
                    let tangent = self.path.frame_at(&self.path.point(o.phase_rad)).1;
                    let f_g = g.gravity_along_path(&tangent);
                    let f_ref = o.reference_n + if g.along_path { f_g } else { 0.0 };
                    self.path_err.add(f_ref - (o.total_force_n + f_g));
                }
            }
        }
        self.control.add(o.control_force_n);
        self.assist.add(
            o.control_force_n,
            o.patient_force_n,
            o.tangential_speed_m_per_s,
            self.tau_s,
        );
        self.score.add(
            self.turns.rem_euclid(1.0),
            o.radial_error_m.abs(),
            o.triggered && o.control_force_n > 0.05,
        );
        self.last = Some(o);
        Setpoint::Torque(o.tau_nm)
    }

    fn report(&self) -> LawReport {
        let o = self.last;
        let base = LawReport {
            triggered: o.is_some_and(|o| o.triggered),
            ..LawReport::mode(self.ctrl.mode().name())
        };
        o.map_or(base, |o| LawReport {
            force_reference_n: o.reference_n,
            patient_force_n: o.patient_force_n,
            robot_force_n: o.control_force_n,
            total_force_n: o.total_force_n,
            radial_error_m: o.radial_error_m,
            out_of_plane_m: o.plane_error_m,
            phase_rad: o.phase_rad,
            speed_m_per_s: o.tangential_speed_m_per_s,
            alpha: 1.0,
            ..base
        })
    }

    fn path_point(&self) -> Vector3<f64> {
        self.path.point(self.last.map_or(0.0, |o| o.phase_rad))
    }
}

/// A force-profile patient along the circle's tangent at the handle, the weight of their
/// arm (`patient.arm_mass_kg`) resting on it (as the orthosis's `resting_n`, from the start).
struct TangentPatient {
    patient: Patient,
    path: CirclePath,
    weight_n: Vector3<f64>,
}

impl CircleLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> CircleSummary {
        // the force statistics start at 2 s: none before (never a 0 that means nothing)
        let after_2s = self.ferr.count() > 0;
        #[allow(clippy::cast_precision_loss)]
        let triggered = (self.samples > 0).then(|| self.triggered as f64 / self.samples as f64);
        CircleSummary {
            score: self.score.total(),
            turns: self.turns,
            force_error_mean_n: after_2s.then(|| self.ferr.mean()),
            force_error_rms_n: after_2s.then(|| self.ferr.rms()),
            force_error_peak_n: after_2s.then(|| self.ferr.peak()),
            path_force_error_rms_n: (self.path_err.count() > 0).then(|| self.path_err.rms()),
            path_force_error_peak_n: (self.path_err.count() > 0).then(|| self.path_err.peak()),
            total_force_variance_n2: after_2s.then(|| self.total.variance()),
            total_force_mean_n: after_2s.then(|| self.total.mean()),
            control_force_mean_n: (self.control.count() > 0).then(|| self.control.mean()),
            assistance_ratio: self.assist.ratio(),
            radial_error_rms_m: (self.radial.count() > 0).then(|| self.radial.rms()),
            radial_error_peak_m: (self.radial.count() > 0).then(|| self.radial.peak()),
            triggered_fraction: triggered,
        }
    }
}

impl Load for TangentPatient {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        let (_, tan, _, _) = self.path.frame_at(&at.handle_m);
        tan * self.patient.force(at.t_s) + self.weight_n
    }
}

/// The articulated arm in the cuff, aiming `lead_rad` ahead of its wrist on the circle.
struct ArmOnCircle {
    arm: HumanArm,
    path: CirclePath,
    lead_rad: f64,
    reflex_peak_nm: f64,
}

impl Load for ArmOnCircle {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        let f = self
            .arm
            .cuff_force_on_handle(&at.handle_m, &at.handle_m_per_s);
        let (_, wrist, _) = self.arm.points();
        let (_, _, _, phase) = self.path.frame_at(&wrist);
        let target = self.path.point(phase + self.lead_rad * self.path.direction);
        self.arm.step(at.t_s, &target, &f);
        self.reflex_peak_nm = self.reflex_peak_nm.max(self.arm.reflex_nm.abs().max());
        f
    }

    fn arm(&self) -> Option<ArmSample> {
        Some(plant::arm_sample(&self.arm))
    }

    fn reflex_peak_nm(&self) -> Option<f64> {
        Some(self.reflex_peak_nm)
    }
}

/// The start: the orthosis frame on the circle at θ = 0, the tool along +y of the base.
fn start(ctrl_model: &Model<6>, cfg: &ThesisHybridConfig) -> Result<SVector<f64, 6>, SimError> {
    let frame = |name| {
        ctrl_model
            .frame(name)
            .map_or(nalgebra::Isometry3::identity(), |(_, f)| f)
    };
    let offset = (frame("tool0").inverse() * frame("orthosis"))
        .translation
        .vector;
    plant::ik(
        &cfg.rotation_ref,
        &(cfg.path.point(0.0) - cfg.rotation_ref * offset),
        &SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]),
        "the circle's start",
    )
}

/// The circle session: the thesis's UR5 circle preset
/// ([`ThesisHybridConfig::ur5_circle`], the one place its gains live) with the scenario's
/// settings `c` on its circle `path`.
///
/// # Errors
/// An unreachable start, or a configuration refused.
pub fn build(sc: &Setup, c: &ThesisHybridSettings, path: &CirclePath) -> Result<Session, SimError> {
    let cfg = c.config(sc.session.tau_s, *path)?;
    let ctrl_model = plant::tcp_model()?;
    let gravity = ctrl_model.gravity_m_per_s2;
    let q0 = start(&ctrl_model, &cfg)?;
    let path = cfg.path;
    // the patient's arm resting on the handle from the start (its weight, eq. (5.9)'s m g)
    let resting = gravity * sc.patient.force().arm_mass_kg;
    let orth = OrthosisParams {
        resting_n: resting,
        ..plant::orthosis(sc, OrthosisParams::default())
    };
    let ctrl = ThesisHybrid::new(ctrl_model, cfg)?;
    let law = CircleLaw {
        ctrl,
        path,
        tau_s: sc.session.tau_s,
        last: None,
        score: PathScore::new(0.02)?,
        ferr: Stats::default(),
        path_err: Stats::default(),
        total: Stats::default(),
        control: Stats::default(),
        radial: Stats::default(),
        assist: AssistanceRatio::default(),
        turns: 0.0,
        last_phase: 0.0,
        samples: 0,
        triggered: 0,
    };
    let start_tcp = plant::tcp_at(&q0)?;
    let safety = plant::safety(sc, limits_for(&path), &start_tcp)?;
    let mut session = plant::session(&plant::PlantSpec::of(sc), &q0, orth, Vec::new())?;
    let load: Box<dyn Load> = if sc.patient.kind() == PatientKind::Articulated {
        let (hp, _) = session.world.handle_state();
        let shoulder = sc
            .arm
            .shoulder_m
            .map_or(path.center_m + Vector3::new(-0.3, 0.0, 0.0), Vector3::from);
        Box::new(ArmOnCircle {
            arm: HumanArm::new(sc.arm, shoulder, &hp, sc.session.dt_s)?,
            path,
            lead_rad: sc.arm.lead_rad,
            reflex_peak_nm: 0.0,
        })
    } else {
        Box::new(TangentPatient {
            patient: sc.patient.force_model(sc.session.seed),
            path,
            weight_n: resting,
        })
    };
    session.phases.push(Phase {
        name: "circle",
        duration_s: sc.session.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load,
        safety,
    });
    Ok(session)
}

/// What the circle tightens: the workspace to a sphere of 2·radius + 0.1 m about the start.
#[must_use]
pub fn limits_for(path: &CirclePath) -> KindLimits {
    KindLimits {
        workspace_radius_m: Some(2.0 * path.radius_m + 0.1),
        ..KindLimits::default()
    }
}

/// The circle's points for `/reference/path` [m] (101, closed).
#[must_use]
pub fn path_points(p: &CirclePath) -> Vec<[f64; 3]> {
    (0..=100)
        .map(|i| {
            let x = p.point(f64::from(i) / 100.0 * 2.0 * std::f64::consts::PI);
            [x.x, x.y, x.z]
        })
        .collect()
}

/// The therapy circle (Blokkum §2.6 and ch. 6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct CircleSummary {
    /// Path score [points, 0–100], Blokkum §2.6: the circle in 10 segments, each worth
    /// 10·max(0, 1 − ē/2 cm), ē its mean radial error; a segment where the robot helped (the
    /// trigger on and the robot pushing along the path) or that was never reached scores 0.
    /// The score counts what the patient did unaided: a weak or spastic patient whom the
    /// robot assists on every segment scores 0, however well the circle is followed.
    pub score: f64,
    /// Turns around the circle [1].
    pub turns: f64,
    /// Force error F_ref − total, mean [N], while triggered after the first 2 s (None: no
    /// such sample, e.g. a session of 2 s or less, or a patient who never triggers).
    pub force_error_mean_n: Option<f64>,
    /// Its RMS [N].
    pub force_error_rms_n: Option<f64>,
    /// Its peak [N].
    pub force_error_peak_n: Option<f64>,
    /// With an arm modelled (`controller.arm_mass_kg` > 0): the whole force along the path,
    /// the patient's, the robot's and the arm's weight m g cos θ (eq. (5.9)), against the
    /// trigger's reference F_ref, rms while triggered after 2 s [N] (None: no arm modelled,
    /// or never triggered after 2 s). Small when the gravity-aware reference does its work;
    /// about m g/√2 without it.
    pub path_force_error_rms_n: Option<f64>,
    /// Its peak [N] (None: as above).
    pub path_force_error_peak_n: Option<f64>,
    /// Variance of the total force along the path [N²], over the force error's samples (None
    /// as the force error).
    pub total_force_variance_n2: Option<f64>,
    /// Mean total force along the path [N], over the force error's samples (None as the force
    /// error).
    pub total_force_mean_n: Option<f64>,
    /// Mean robot force along the path [N] (None: no controller sample).
    pub control_force_mean_n: Option<f64>,
    /// Share of the positive work done by the robot [1] (0: the patient did all of it).
    pub assistance_ratio: f64,
    /// Radial error RMS [m] (None: no controller sample).
    pub radial_error_rms_m: Option<f64>,
    /// Peak radial error [m] (None: no controller sample).
    pub radial_error_peak_m: Option<f64>,
    /// Fraction of controller samples with the trigger on [1] (None: no controller sample).
    pub triggered_fraction: Option<f64>,
}

/// The thesis's therapy circle (`controller.kind = "thesis-hybrid"`).
#[derive(Debug, Clone, Copy)]
pub struct Circle;

impl super::Kind for Circle {
    type Settings = ThesisHybridSettings;
    type Section = CircleSummary;
    const ABOUT: &'static str =
        "the hybrid position/force circle with triggered assistance (Blokkum ch. 5-6)";
    const PATH: Option<&'static str> = Some("circle");
    const PATH_RULE: &'static str = "\"circle\" with controller.kind = \"thesis-hybrid\"";
    const ARM_UNUSED: &'static [&'static str] = &["reach_m", "reach_s"];

    fn patient_fields(p: PatientKind) -> &'static [&'static str] {
        // the articulated arm on the circle has no force scale, ramp or noise of its own
        if p == PatientKind::Articulated {
            &[]
        } else {
            &["force_n", "ramp_s", "noise_n", "arm_mass_kg", "profile"]
        }
    }
    fn default_path() -> Option<PathCfg> {
        Some(PathCfg::Circle(CirclePath::default()))
    }
    fn validate(c: &Self::Settings, setup: &Setup) -> Result<(), Refused> {
        let arm = setup.patient.force().arm_mass_kg;
        if arm > 0.0 && setup.session.plant == crate::plant::PlantKind::Ur {
            return Err(Refused::new(
                "patient.arm_mass_kg",
                arm,
                "0 with session.plant = \"ur\" (the patient and their arm are real there; model the arm with controller.arm_mass_kg)",
            ));
        }
        if arm > 0.0 && setup.orthosis.model == crate::plant::OrthosisModel::Multibody {
            return Err(Refused::new(
                "patient.arm_mass_kg",
                arm,
                "0 with orthosis.model = \"multibody\" (its handle starts unloaded: only the rigid orthosis starts at rest under the arm)",
            ));
        }
        c.validate().map_err(|e| Refused::core("controller", &e))
    }
    fn limits(setup: &Setup) -> KindLimits {
        match &setup.path {
            Some(PathCfg::Circle(p)) => limits_for(p),
            _ => limits_for(&CirclePath::default()),
        }
    }
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError> {
        match &setup.path {
            Some(PathCfg::Circle(p)) => build(setup, c, p),
            _ => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(_: &Setup, _: &Self::Settings, session: &Session, _: f64) -> Option<CircleSummary> {
        super::law::<CircleLaw>(session).map(CircleLaw::section)
    }
    fn path_points(setup: &Setup) -> Vec<[f64; 3]> {
        match &setup.path {
            Some(PathCfg::Circle(p)) => path_points(p),
            _ => Vec::new(),
        }
    }
}

impl super::SectionText for CircleSummary {
    fn terminal(&self) -> Vec<String> {
        use super::fig;
        let mut v = vec![
            format!(
                "  score {:.1}/100, {:.2} turns, radial error rms {} mm (peak {} mm)",
                self.score,
                self.turns,
                fig(self.radial_error_rms_m, 1e3, 2),
                fig(self.radial_error_peak_m, 1e3, 2)
            ),
            format!(
                "  force error mean {} N, rms {} N, peak {} N; total force {} N (variance {} N²)",
                fig(self.force_error_mean_n, 1.0, 3),
                fig(self.force_error_rms_n, 1.0, 3),
                fig(self.force_error_peak_n, 1.0, 3),
                fig(self.total_force_mean_n, 1.0, 3),
                fig(self.total_force_variance_n2, 1.0, 4)
            ),
            format!(
                "  assistance ratio {:.3}, triggered {} % of the time",
                self.assistance_ratio,
                fig(self.triggered_fraction, 100.0, 0)
            ),
        ];
        if self.path_force_error_rms_n.is_some() {
            v.push(format!(
                "  force along the path with the arm's weight: error rms {} N, peak {} N",
                fig(self.path_force_error_rms_n, 1.0, 3),
                fig(self.path_force_error_peak_n, 1.0, 3)
            ));
        }
        v
    }
    fn brief(&self) -> Vec<String> {
        use super::fig_unit;
        vec![format!(
            "score {:.1}, {:.2} turns, force error rms {}, radial error rms {}, assistance {:.3}",
            self.score,
            self.turns,
            fig_unit(self.force_error_rms_n, 1.0, 3, "N"),
            fig_unit(self.radial_error_rms_m, 1e3, 2, "mm"),
            self.assistance_ratio
        )]
    }
}
