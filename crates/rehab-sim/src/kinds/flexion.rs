//! Moughamir et al.'s sagittal flexion (§4; `controller.kind = "moughamir"`, `path.kind =
//! "flexion"`) on the Rapier UR5: the hybrid force/impedance law (eq. 7) gives the flange's
//! acceleration at τ; the inner servo turns it into torque by task-space inverse dynamics
//! (eq. 2) at the physics rate, τ = M J⁺(ẍ − J̇q̇) + C q̇ + g − Jᵀ F_s, with the
//! singularity-robust J⁺; the orientation is held by a stiff PD on the rotation error. The
//! subject of eq. (11) pushes the handle toward the next point; the desired point only moves
//! forward; the supervisor has the last word (the UR5's π rad/s, 1 m/s at the TCP).
//!
//! The movement is placed where the UR5 sweeps it with its shoulder joints and the flange
//! pointing down (the wrist stays at q5 = ±π/2, far from its singularity).

use nalgebra::{Matrix3, SVector, Vector3};
use rehab_core::control::impedance::{Moughamir, MoughamirOutput};
use rehab_core::control::inverse_dynamics::task_error;
use rehab_core::control::score::Stats;
use rehab_core::control::servo::Setpoint;
use rehab_core::control::settings::{FlexionPath, MoughamirSettings};
use rehab_core::robot::{Data, Model};
use serde::Serialize;

use super::plant::{self, KindLimits, PlantSpec};
use crate::engine::{
    Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, PhaseStart, Session,
};
use crate::error::SimError;
use crate::patient::PatientKind;
use crate::plant::OrthosisParams;
use crate::setup::{MoughamirPatient, PathCfg, PatientCfg, Refused, Setup};

/// Orientation hold [1/s²], [1/s]: ω = 50 rad/s, critically damped. The payload's moment
/// about the flange is not measured (the sensor model gives forces), so the hold must be
/// stiff against it.
const ROT_KP: f64 = 2500.0;
const ROT_KD: f64 = 100.0;

/// The parts of the hand's cuff the scenario does not set: a light sensor housing (0.05 kg,
/// 20 N·s/m). s1, the cuff's stiffness and damping and the handle's mass are the scenario's
/// `[orthosis]` ([`plant::orthosis`]; the shipped flexions set 5000 N/m and 0.3 kg).
#[must_use]
pub fn cuff() -> OrthosisParams {
    OrthosisParams {
        d1_n_s_per_m: 20.0,
        sensor_mass_kg: 0.05,
        ..OrthosisParams::default()
    }
}

/// The flexion law.
pub struct FlexionLaw {
    ctrl: Moughamir,
    traj: Vec<Vector3<f64>>,
    model: Model<6>,
    data: Data<6>,
    rot: Matrix3<f64>,
    last: Option<MoughamirOutput>,
    x_flange: Vector3<f64>,
    dist: f64,
    err: Stats,
    alpha: Stats,
    completed: Option<f64>,
}

impl Law for FlexionLaw {
    fn initial(&mut self, _: &PhaseStart) -> Setpoint {
        Setpoint::TaskAcceleration(SVector::zeros())
    }

    fn sample(&mut self, m: &Measurement) -> Setpoint {
        let j = *self.model.jacobian(&mut self.data, &m.q);
        let x = self.data.tip_pos;
        let r = self.data.tip_rot;
        self.x_flange = x;
        let twist = j * m.qd;
        let xd = Vector3::new(twist[0], twist[1], twist[2]);
        let o = self.ctrl.step(&self.traj, &x, &xd, &m.patient_force_est_n);
        self.dist = (x - o.x_desired_m).norm();
        self.err.add(self.dist);
        self.alpha.add(o.alpha_index);
        if o.index + 1 >= self.traj.len() && self.completed.is_none() {
            self.completed = Some(m.t_s);
        }
        self.last = Some(o);
        let e = task_error(&x, &r, &x, &self.rot);
        Setpoint::TaskAcceleration(SVector::from([
            o.accel_m_per_s2.x,
            o.accel_m_per_s2.y,
            o.accel_m_per_s2.z,
            -ROT_KP * e[3] - ROT_KD * twist[3],
            -ROT_KP * e[4] - ROT_KD * twist[4],
            -ROT_KP * e[5] - ROT_KD * twist[5],
        ]))
    }

    fn report(&self) -> LawReport {
        // the radial-error field carries the distance to x_d; the path index is not a
        // phase angle and is not logged as one
        LawReport { radial_error_m: self.dist, alpha: self.last.map_or(f64::NAN, |o| o.alpha_index), ..LawReport::mode("active-assisted") }
    }

    fn path_point(&self) -> Vector3<f64> {
        self.last.map_or(self.traj[0], |o| o.x_desired_m)
    }

    fn aim(&self) -> Option<Vector3<f64>> {
        let i = self.last.map_or(0, |o| o.index);
        let next = self.traj[(i + 1).min(self.traj.len() - 1)];
        let d = next - self.x_flange;
        Some(if d.norm() > 0.0 {
            d / d.norm()
        } else {
            Vector3::zeros()
        })
    }

    fn done(&self) -> bool {
        self.completed.is_some()
    }
}

/// The subject of eq. (11): 1 N toward the next point, its arm's weight compensated
/// (M_d g), and the vertical disturbance A sin(2πft).
struct Subject {
    mass_kg: f64,
    gravity: Vector3<f64>,
    disturbance_n: f64,
    disturbance_hz: f64,
}

impl FlexionLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> FlexionSummary {
        FlexionSummary {
            alpha_index: self.alpha.mean(),
            mean_position_error_m: self.err.mean(),
            completed_s: self.completed,
        }
    }
}

impl Load for Subject {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        at.aim.unwrap_or_default() - self.gravity * self.mass_kg
            + Vector3::new(
                0.0,
                0.0,
                self.disturbance_n
                    * (2.0 * std::f64::consts::PI * self.disturbance_hz * at.t_s).sin(),
            )
    }
}

/// The flexion session: the law's settings `c` on the movement `path`, with the subject
/// `subject`.
///
/// # Errors
/// An unreachable start, or a configuration refused.
pub fn build(
    sc: &Setup,
    c: &MoughamirSettings,
    path: &FlexionPath,
    subject: &MoughamirPatient,
) -> Result<Session, SimError> {
    let traj = path.trajectory();
    let q0 = plant::ik(
        &plant::flange_down(),
        &traj[0],
        &SVector::from([1.2, -1.6, 1.6, -1.57, -1.57, 0.0]),
        "the flexion's start",
    )?;
    let model = plant::arm_model()?;
    let data = Data::new(&model);
    let ctrl = Moughamir::new(c.config(model.gravity_m_per_s2)?)?;
    let gravity = model.gravity_m_per_s2;
    let law = FlexionLaw {
        ctrl,
        x_flange: traj[0],
        traj,
        model,
        data,
        rot: plant::flange_down(),
        last: None,
        dist: 0.0,
        err: Stats::default(),
        alpha: Stats::default(),
        completed: None,
    };
    let start_tcp = plant::tcp_at(&q0)?;
    // the flexion's sweep (135° at 0.5–0.6 m) spans the patient default's 1.5 m sphere
    let safety = plant::safety(sc, KindLimits::default(), &start_tcp)?;
    let orth = plant::orthosis(sc, cuff());
    let mut session = plant::session(&PlantSpec::of(sc), &q0, orth, Vec::new())?;
    session.phases.push(Phase {
        name: "flexion",
        duration_s: sc.session.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load: Box::new(Subject {
            mass_kg: c.mass_kg,
            gravity,
            disturbance_n: subject.disturbance_n,
            disturbance_hz: subject.disturbance_hz,
        }),
        safety,
    });
    Ok(session)
}

/// The movement's points for `/reference/path` [m] (about 100).
#[must_use]
pub fn path_points(path: &FlexionPath) -> Vec<[f64; 3]> {
    let traj = path.trajectory();
    traj.iter()
        .step_by((traj.len() / 100).max(1))
        .map(|x| [x.x, x.y, x.z])
        .collect()
}

/// Moughamir et al.'s flexion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct FlexionSummary {
    /// Mean α index, 1 − ‖x̃‖/x̃max [1].
    pub alpha_index: f64,
    /// Mean distance of the flange to the desired point [m].
    pub mean_position_error_m: f64,
    /// Time to reach the last point [s] (None: not reached).
    pub completed_s: Option<f64>,
}

/// Moughamir et al.'s flexion (`controller.kind = "moughamir"`).
#[derive(Debug, Clone, Copy)]
pub struct Flexion;

impl super::Kind for Flexion {
    type Settings = MoughamirSettings;
    type Section = FlexionSummary;
    const ABOUT: &'static str =
        "hybrid force/impedance weighted by the position error on a sagittal flexion (Moughamir et al. 2005)";
    const PATH: Option<&'static str> = Some("flexion");
    const PATH_RULE: &'static str = "\"flexion\" with controller.kind = \"moughamir\"";
    const PATIENT_RULE: &'static str =
        "\"moughamir\" (the subject of eq. 11) exactly when controller.kind = \"moughamir\"";

    fn accepts(p: PatientKind) -> bool {
        p == PatientKind::Moughamir
    }
    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &["disturbance_n", "disturbance_hz"]
    }
    fn default_path() -> Option<PathCfg> {
        Some(PathCfg::Flexion(FlexionPath::default()))
    }
    fn validate(c: &Self::Settings, _: &Setup) -> Result<(), Refused> {
        c.validate().map_err(|e| Refused::core("controller", &e))
    }
    fn limits(_: &Setup) -> KindLimits {
        KindLimits::default()
    }
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError> {
        match (&setup.path, &setup.patient) {
            (Some(PathCfg::Flexion(p)), PatientCfg::Moughamir(s)) => build(setup, c, p, s),
            _ => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(_: &Setup, _: &Self::Settings, session: &Session, _: f64) -> Option<FlexionSummary> {
        super::law::<FlexionLaw>(session).map(FlexionLaw::section)
    }
    fn path_points(setup: &Setup) -> Vec<[f64; 3]> {
        match &setup.path {
            Some(PathCfg::Flexion(p)) => path_points(p),
            _ => Vec::new(),
        }
    }
}

impl super::SectionText for FlexionSummary {
    fn terminal(&self) -> Vec<String> {
        vec![format!(
            "  flexion: mean position error {:.2} cm, mean alpha {:.3}, {}",
            self.mean_position_error_m * 100.0,
            self.alpha_index,
            self.completed_s.map_or_else(
                || "not completed".to_string(),
                |t| format!("completed in {t:.2} s")
            )
        )]
    }
    fn brief(&self) -> Vec<String> {
        vec![format!(
            "error {:.2} cm, α {:.3}, {}",
            self.mean_position_error_m * 100.0,
            self.alpha_index,
            self.completed_s.map_or_else(
                || "not completed".to_string(),
                |t| format!("done in {t:.2} s")
            )
        )]
    }
}
