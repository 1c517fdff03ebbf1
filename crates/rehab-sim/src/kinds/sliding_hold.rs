//! A compliant hold (`controller.kind = "sliding-impedance"`): Sharifi et al.'s model-free
//! sliding impedance controller (eqs. (16)–(23), [`SlidingImpedance`]) holds a rest pose
//! while the patient pushes the handle, and the arm yields as the desired impedance
//! M_d ë + C_d ė + G_d e = −τ_d (eq. (6), per joint) says.
//!
//! - **The gains** are the preset's: [`SlidingImpedanceConfig::for_model`] on the controller's
//!   model (the arm with its sensor and orthosis), at the session's control period. The
//!   switching gains meet eq. (22) against the model's bounds; the boundary layer and the
//!   feedback are tuned to the sampled loop. The scenario sets the desired impedance and the
//!   integrator's rate.
//! - **The interaction torque** τ̂_d = −Jᵀ(q)·[F̂; 0] from the F/T sensor's patient force
//!   estimate F̂ (the sensed force less the payload's weight) at the orthosis frame.
//! - **The start** is bumpless: the integrator starts at the gravity torque the arm was held
//!   with before the first command.
//! - **The measure**: the desired impedance integrated alongside from the same τ̂_d, and the
//!   largest difference between the arm's joint deflection and it. The law never sees which
//!   plant runs; the supervisor has the last word, as in every kind.

use nalgebra::{SVector, Vector3};
use rehab_core::control::servo::Setpoint;
use rehab_core::robot::{Data, Model};
use rehab_core::safety::singularity::{ModelBounds, SlidingImpedance, SlidingImpedanceConfig};
use serde::{Deserialize, Serialize};

use super::plant::{self, KindLimits, PlantSpec};
use crate::engine::{
    Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, PhaseStart, Session,
};
use crate::error::SimError;
use crate::patient::{Patient, PatientKind};
use crate::plant::OrthosisParams;
use crate::setup::{Refused, Setup};

/// The integration substeps of the desired impedance per control period.
const REF_SUBSTEPS: u32 = 10;

/// `[controller]` of `kind = "sliding-impedance"`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlidingHoldSettings {
    /// The rest pose held [rad] (default (0, −1.2, 1.5, −1.9, −1.57, 0), the arm forward
    /// with the orthosis level).
    pub q_rest_rad: [f64; 6],
    /// The direction the patient pushes along, base frame (normalised; default +z, up).
    pub push_direction: [f64; 3],
    /// The desired impedance's K_d = M_d⁻¹C_d [1/s] on every joint (default 30).
    pub kd_per_s: f64,
    /// Its K_p = M_d⁻¹G_d [1/s²] (default 100; K_d² ≥ 4 K_p, Sharifi et al. eq. (10)).
    pub kp_per_s2: f64,
    /// Its K_f = M_d⁻¹ [1/(kg·m²)] (default 1).
    pub kf_per_kg_m2: f64,
    /// The conditional integrator's rate λ_I [1/s] (default the preset's 3; 0: none).
    pub integral_rate_per_s: f64,
}

impl Default for SlidingHoldSettings {
    fn default() -> Self {
        Self {
            q_rest_rad: [0.0, -1.2, 1.5, -1.9, -1.57, 0.0],
            push_direction: [0.0, 0.0, 1.0],
            kd_per_s: 30.0,
            kp_per_s2: 100.0,
            kf_per_kg_m2: 1.0,
            integral_rate_per_s: 3.0,
        }
    }
}

impl SlidingHoldSettings {
    /// The controller's configuration at the control period `dt_s` [s], on the controller's
    /// model ([`plant::tcp_model`]).
    ///
    /// # Errors
    /// The field refused, under its name in `[controller]`.
    pub fn config(&self, dt_s: f64) -> Result<SlidingImpedanceConfig, Refused> {
        let model = plant::tcp_model()
            .map_err(|_| Refused::new("controller", "the embedded URDF", "a model that loads"))?;
        let d = preset(&model, dt_s).map_err(|e| Refused::core("session", &e))?;
        let cfg = SlidingImpedanceConfig {
            kd: SVector::repeat(self.kd_per_s),
            kp: SVector::repeat(self.kp_per_s2),
            kf: SVector::repeat(self.kf_per_kg_m2),
            integral_rate: SVector::repeat(self.integral_rate_per_s),
            ..d
        };
        SlidingImpedance::new(cfg).map_err(|e| match e {
            rehab_core::RehabError::OutOfRange {
                field,
                value,
                expected,
            } => Refused::new(
                match field {
                    "kd" => "controller.kd_per_s",
                    "kp" => "controller.kp_per_s2",
                    "kf" => "controller.kf_per_kg_m2",
                    "integral_rate" => "controller.integral_rate_per_s",
                    other => other,
                },
                value,
                expected,
            ),
            e => Refused::core("controller", &e),
        })?;
        Ok(cfg)
    }

    fn direction(&self) -> Option<Vector3<f64>> {
        let d = Vector3::from(self.push_direction);
        (d.iter().all(|x| x.is_finite()) && d.norm() > 1e-9).then(|| d.normalize())
    }
}

/// The preset at `dt_s` on the controller's model (the arm with its sensor and orthosis,
/// [`plant::tcp_model`]), its bounds sampled once per process: the check and the build, and
/// every session of a sweep, share them.
fn preset(model: &Model<6>, dt_s: f64) -> Result<SlidingImpedanceConfig, rehab_core::RehabError> {
    static BOUNDS: std::sync::OnceLock<ModelBounds> = std::sync::OnceLock::new();
    let b = if let Some(b) = BOUNDS.get() {
        *b
    } else {
        let b = ModelBounds::of_model(model)?;
        *BOUNDS.get_or_init(|| b)
    };
    SlidingImpedanceConfig::from_bounds(model, b, dt_s)
}

/// The patient's scalar force along the push direction.
struct Pusher {
    patient: Patient,
    dir: Vector3<f64>,
}

impl Load for Pusher {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        self.dir * self.patient.force(at.t_s)
    }
}

/// The hold's law and its measures.
pub struct SlidingHoldLaw {
    ctrl: SlidingImpedance,
    model: Model<6>,
    data: Data<6>,
    q_rest: SVector<f64, 6>,
    tip_rest: Vector3<f64>,
    dir: Vector3<f64>,
    e_ref: SVector<f64, 6>,
    ed_ref: SVector<f64, 6>,
    err_peak: f64,
    err_sq: f64,
    deflection_peak: f64,
    tip_peak: f64,
    push_peak: f64,
    inside: u64,
    samples: u64,
    last: LawReport,
}

impl Law for SlidingHoldLaw {
    fn initial(&mut self, start: &PhaseStart) -> Setpoint {
        // bumpless: the integrator starts at the torque the arm is held with
        self.ctrl.preload(&start.gravity_nm);
        Setpoint::Torque(start.gravity_nm)
    }

    fn sample(&mut self, m: &Measurement) -> Setpoint {
        let f = m.patient_force_est_n;
        let j = *self.model.jacobian(&mut self.data, &m.q);
        let tip = self.data.tip_pos;
        let tau_d = -(j.transpose() * SVector::<f64, 6>::from([f.x, f.y, f.z, 0.0, 0.0, 0.0]));
        let (tau, _) = self
            .ctrl
            .step(&m.q, &m.qd, &self.q_rest, &SVector::zeros(), &tau_d);
        // the desired impedance, ë = −K_d ė − K_p e − K_f τ̂_d, alongside
        let c = self.ctrl.config();
        let h = c.dt_s / f64::from(REF_SUBSTEPS);
        for _ in 0..REF_SUBSTEPS {
            let edd = -c.kd.component_mul(&self.ed_ref)
                - c.kp.component_mul(&self.e_ref)
                - c.kf.component_mul(&tau_d);
            self.ed_ref += edd * h;
            self.e_ref += self.ed_ref * h;
        }
        let e = m.q - self.q_rest;
        let err = (e - self.e_ref).abs().max();
        self.err_peak = self.err_peak.max(err);
        self.err_sq += err * err;
        self.deflection_peak = self.deflection_peak.max(e.abs().max());
        let tip_dev = (tip - self.tip_rest).norm();
        self.tip_peak = self.tip_peak.max(tip_dev);
        let push = f.dot(&self.dir);
        self.push_peak = self.push_peak.max(push);
        let (z, phi) = self.ctrl.sliding();
        let inside = (0..6).all(|i| z[i].abs() <= phi[i]);
        self.inside += u64::from(inside);
        self.samples += 1;
        self.last = LawReport {
            patient_force_n: push,
            radial_error_m: tip_dev,
            ..LawReport::mode(if inside { "layer" } else { "switching" })
        };
        Setpoint::Torque(tau)
    }

    fn report(&self) -> LawReport {
        self.last
    }

    fn path_point(&self) -> Vector3<f64> {
        self.tip_rest
    }
}

impl SlidingHoldLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> SlidingHoldSummary {
        #[allow(clippy::cast_precision_loss)]
        let n = self.samples as f64;
        let some = |v: f64| (self.samples > 0).then_some(v);
        SlidingHoldSummary {
            impedance_error_peak_rad: some(self.err_peak),
            impedance_error_rms_rad: some((self.err_sq / n.max(1.0)).sqrt()),
            deflection_peak_rad: some(self.deflection_peak),
            tip_deflection_peak_m: some(self.tip_peak),
            push_peak_n: some(self.push_peak),
            #[allow(clippy::cast_precision_loss)]
            inside_layer_fraction: some(self.inside as f64 / n.max(1.0)),
        }
    }
}

/// What the hold tightens: the workspace to a 0.15 m sphere about the rest pose's tip.
pub const LIMITS: KindLimits = KindLimits {
    tcp_speed_limit_m_per_s: None,
    workspace_radius_m: Some(0.15),
};

/// The hold session.
///
/// # Errors
/// A configuration refused, a plant refused.
pub fn build(sc: &Setup, c: &SlidingHoldSettings) -> Result<Session, SimError> {
    let model = plant::tcp_model()?;
    let cfg = c
        .config(sc.session.tau_s)
        .map_err(|r| SimError::World(r.expected))?;
    let ctrl = SlidingImpedance::new(cfg)?;
    let q_rest = SVector::from(c.q_rest_rad);
    let mut data = Data::new(&model);
    let tip_rest = model.tip_pose(&mut data, &q_rest).translation.vector;
    let dir = c.direction().ok_or(SimError::World(
        "controller.push_direction: a finite, non-zero vector",
    ))?;
    let safety = plant::safety(sc, LIMITS, &tip_rest)?;
    let orth = plant::orthosis(sc, OrthosisParams::default());
    let mut session = plant::session(&PlantSpec::of(sc), &q_rest, orth, Vec::new())?;
    let load = Pusher {
        patient: sc.patient.force_model(sc.session.seed),
        dir,
    };
    let law = SlidingHoldLaw {
        ctrl,
        model,
        data,
        q_rest,
        tip_rest,
        dir,
        e_ref: SVector::zeros(),
        ed_ref: SVector::zeros(),
        err_peak: 0.0,
        err_sq: 0.0,
        deflection_peak: 0.0,
        tip_peak: 0.0,
        push_peak: f64::NEG_INFINITY,
        inside: 0,
        samples: 0,
        last: LawReport::mode("layer"),
    };
    session.phases.push(Phase {
        name: "sliding-impedance",
        duration_s: sc.session.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load: Box::new(load),
        safety,
    });
    Ok(session)
}

/// The compliant hold's section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SlidingHoldSummary {
    /// The largest difference between a joint's deflection from the rest pose and the
    /// desired impedance's, max over joints and samples [rad] (None: no sample ran).
    pub impedance_error_peak_rad: Option<f64>,
    /// Its rms over the samples [rad].
    pub impedance_error_rms_rad: Option<f64>,
    /// The largest joint deflection from the rest pose [rad] (None: no sample ran).
    pub deflection_peak_rad: Option<f64>,
    /// The orthosis frame's largest distance from where the rest pose puts it [m] (None: no
    /// sample ran).
    pub tip_deflection_peak_m: Option<f64>,
    /// The largest push along the push direction, from the F/T sensor's estimate [N]
    /// (negative: the patient only pulled; None: no sample ran).
    pub push_peak_n: Option<f64>,
    /// The fraction of samples with every joint inside the boundary layer (where the
    /// switching term is linear) [1] (None: no sample ran).
    pub inside_layer_fraction: Option<f64>,
}

/// The compliant hold (`controller.kind = "sliding-impedance"`).
#[derive(Debug, Clone, Copy)]
pub struct SlidingHold;

impl super::Kind for SlidingHold {
    type Settings = SlidingHoldSettings;
    type Section = SlidingHoldSummary;
    const ABOUT: &'static str =
        "a compliant hold of a rest pose under Sharifi et al.'s model-free sliding impedance";
    const PATH_RULE: &'static str =
        "none with controller.kind = \"sliding-impedance\": leave [path] out";
    const PATIENT_RULE: &'static str =
        "a force patient (weak, strong, spastic, too-weak, constant or profile) with controller.kind = \"sliding-impedance\"";

    fn accepts(p: PatientKind) -> bool {
        !matches!(p, PatientKind::Moughamir | PatientKind::Articulated)
    }
    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &["force_n", "ramp_s", "noise_n", "profile"]
    }
    fn validate(c: &SlidingHoldSettings, setup: &Setup) -> Result<(), Refused> {
        if !c.q_rest_rad.iter().all(|x| x.is_finite()) {
            return Err(Refused::new(
                "controller.q_rest_rad",
                format!("{:?}", c.q_rest_rad),
                "six finite joint angles [rad]",
            ));
        }
        if c.direction().is_none() {
            return Err(Refused::new(
                "controller.push_direction",
                format!("{:?}", c.push_direction),
                "a finite, non-zero vector (base frame)",
            ));
        }
        c.config(setup.session.tau_s).map(|_| ())
    }
    fn limits(_: &Setup) -> KindLimits {
        LIMITS
    }
    fn build(setup: &Setup, c: &SlidingHoldSettings) -> Result<Session, SimError> {
        match &setup.path {
            None => build(setup, c),
            Some(_) => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(
        _: &Setup,
        _: &SlidingHoldSettings,
        session: &Session,
        _: f64,
    ) -> Option<SlidingHoldSummary> {
        super::law::<SlidingHoldLaw>(session).map(SlidingHoldLaw::section)
    }
}

impl super::SectionText for SlidingHoldSummary {
    fn terminal(&self) -> Vec<String> {
        use super::fig;
        vec![
            format!(
                "  sliding impedance: impedance error peak {} mrad (rms {} mrad), deflection peak {} mrad",
                fig(self.impedance_error_peak_rad, 1e3, 2),
                fig(self.impedance_error_rms_rad, 1e3, 2),
                fig(self.deflection_peak_rad, 1e3, 2)
            ),
            format!(
                "  tip moved up to {} mm under a push of up to {} N; every joint in the layer {} % of the time",
                fig(self.tip_deflection_peak_m, 1e3, 1),
                fig(self.push_peak_n, 1.0, 1),
                fig(self.inside_layer_fraction, 100.0, 0)
            ),
        ]
    }
    fn brief(&self) -> Vec<String> {
        use super::fig_unit;
        vec![format!(
            "impedance error peak {}, tip moved {} under {}",
            fig_unit(self.impedance_error_peak_rad, 1e3, 2, "mrad"),
            fig_unit(self.tip_deflection_peak_m, 1e3, 1, "mm"),
            fig_unit(self.push_peak_n, 1.0, 1, "N")
        )]
    }
}
