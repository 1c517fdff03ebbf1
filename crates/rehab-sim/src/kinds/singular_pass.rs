//! A singularity pass on the Rapier UR5 (`controller.kind = "singularity-robust"`,
//! `path.kind = "joint-line"`): the orthosis frame tracks a straight line with a slerped
//! orientation between the poses of two configurations, out and back, through (or near) a
//! singularity — the wrist (s5 = 0) between q5 = ±0.25 rad in the shipped scenario. The law is
//! Sharifi et al.'s singularity-robust torque law (eqs. (28)–(33): task-space inverse
//! dynamics with J⁻¹ in Ω0, damped least squares in Ω1, joint-level control on the CLIK
//! reference in Ω2, switched with hysteresis) on a model that carries the sensor and
//! orthosis rigidly; the supervisor has the last word (its singularity-distance stop is off
//! by default here: the pass goes through the singularity on purpose).

use nalgebra::{Isometry3, SVector, Vector3};
use rehab_core::control::inverse_dynamics::TaskReference;
use rehab_core::control::score::Stats;
use rehab_core::control::servo::Setpoint;
use rehab_core::control::settings::SingularityPassSettings;
use rehab_core::robot::ur5::UR5_DH;
use rehab_core::robot::Data;
use rehab_core::safety::singularity::{Region, SingularityRobust};
use serde::Serialize;

use super::plant::{self, KindLimits, PlantSpec};
use crate::engine::{Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, Session};
use crate::error::SimError;
use crate::patient::PatientKind;
use crate::plant::OrthosisParams;
use crate::setup::{JointLine, PathCfg, Refused, Setup};

/// What the singularity pass tightens: the workspace to 0.5 m about the start. Its
/// scenario loosens the singularity measure to 0 by name (the pass goes through the
/// singularity on purpose).
pub const LIMITS: KindLimits = KindLimits {
    tcp_speed_limit_m_per_s: None,
    workspace_radius_m: Some(0.5),
};

/// The pass's law and statistics.
pub struct PassLaw {
    ctrl: SingularityRobust,
    ta: Isometry3<f64>,
    tb: Isometry3<f64>,
    half_s: f64,
    p: Vector3<f64>,
    region: u8,
    err: Stats,
    last_err: f64,
}

impl Law for PassLaw {
    fn sample(&mut self, m: &Measurement) -> Setpoint {
        // s(t): 0 → 1 → 0 with a cosine profile per half, and its rate
        let t = m.t_s;
        let (u, sign) = if t < self.half_s {
            (t / self.half_s, 1.0)
        } else {
            (((t - self.half_s) / self.half_s).min(1.0), -1.0)
        };
        let pi = std::f64::consts::PI;
        let f = 0.5 * (1.0 - (pi * u).cos());
        let s = if sign > 0.0 { f } else { 1.0 - f };
        let ds = sign * 0.5 * pi * (pi * u).sin() / self.half_s;
        let dp = self.tb.translation.vector - self.ta.translation.vector;
        let dr = (self.tb.rotation * self.ta.rotation.inverse()).scaled_axis();
        self.p = self.ta.translation.vector + dp * s;
        let rot = self.ta.rotation.slerp(&self.tb.rotation, s);
        let v = dp * ds;
        let om = dr * ds;
        let o = self.ctrl.step(
            &m.q,
            &m.qd,
            &TaskReference {
                position_m: self.p,
                rotation: *rot.to_rotation_matrix().matrix(),
                twist: SVector::from([v.x, v.y, v.z, om.x, om.y, om.z]),
                accel: SVector::zeros(),
            },
        );
        self.region = match o.region {
            Region::Omega0 => 0,
            Region::Omega1 => 1,
            Region::Omega2 => 2,
        };
        self.last_err = o.position_error_m;
        self.err.add(o.position_error_m);
        Setpoint::Torque(o.command)
    }

    fn report(&self) -> LawReport {
        LawReport {
            radial_error_m: self.last_err,
            ..LawReport::mode(["omega0", "omega1", "omega2"][usize::from(self.region.min(2))])
        }
    }

    fn path_point(&self) -> Vector3<f64> {
        self.p
    }
}

/// Nobody touches the handle.
struct NoLoad;

impl Load for NoLoad {
    fn force(&mut self, _: &LoadInput) -> Vector3<f64> {
        Vector3::zeros()
    }
}

impl PassLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> PassSummary {
        PassSummary {
            mean_position_error_m: self.err.mean(),
            radial_error_peak_m: self.err.peak(),
            region_switches: self.ctrl.switches(),
        }
    }
}

/// The pass session.
///
/// # Errors
/// A configuration refused.
pub fn build(
    sc: &Setup,
    c: &SingularityPassSettings,
    line: &JointLine,
) -> Result<Session, SimError> {
    let s = &sc.session;
    let q_start = SVector::from(line.q_start_rad);
    let q_end = SVector::from(line.q_end_rad);
    // the controller's model carries the sensor and orthosis rigidly on the flange (their
    // moment about the flange is not measured, so Jᵀ of the sensed force alone would leave
    // the wrist to a soft orientation loop)
    let ctrl_model = plant::tcp_model()?;
    let mut d = Data::new(&ctrl_model);
    let ta = ctrl_model.tip_pose(&mut d, &q_start);
    let tb = ctrl_model.tip_pose(&mut d, &q_end);
    let ctrl = SingularityRobust::new(
        ctrl_model,
        UR5_DH,
        c.regions(),
        SVector::repeat(c.omega_task_rad_per_s),
        SVector::repeat(c.omega_joint_rad_per_s),
        s.tau_s,
    )?;
    let law = PassLaw {
        ctrl,
        ta,
        tb,
        half_s: s.duration_s / 2.0,
        p: ta.translation.vector,
        region: 0,
        err: Stats::default(),
        last_err: 0.0,
    };
    let safety = plant::safety(sc, LIMITS, &ta.translation.vector)?;
    let orth = plant::orthosis(sc, OrthosisParams::default());
    let mut session = plant::session(&PlantSpec::of(sc), &q_start, orth, Vec::new())?;
    session.phases.push(Phase {
        name: "singularity-pass",
        duration_s: s.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load: Box::new(NoLoad),
        safety,
    });
    Ok(session)
}

/// The singularity pass (Sharifi et al.).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PassSummary {
    /// Mean position error of the orthosis frame to the line [m].
    pub mean_position_error_m: f64,
    /// Its peak [m].
    pub radial_error_peak_m: f64,
    /// Singularity-robust region switches [count].
    pub region_switches: u32,
}

/// Sharifi et al.'s pass through a singularity (`controller.kind = "singularity-robust"`).
#[derive(Debug, Clone, Copy)]
pub struct SingularPass;

impl super::Kind for SingularPass {
    type Settings = SingularityPassSettings;
    type Section = PassSummary;
    const ABOUT: &'static str =
        "a straight tip line through a singularity under the singularity-robust law (Sharifi et al.)";
    const PATH: Option<&'static str> = Some("joint-line");
    const PATH_RULE: &'static str = "\"joint-line\" (with q_start_rad, q_end_rad) with controller.kind = \"singularity-robust\"";

    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &[]
    }
    fn validate(c: &Self::Settings, _: &Setup) -> Result<(), Refused> {
        c.validate().map_err(|e| Refused::core("controller", &e))
    }
    fn limits(_: &Setup) -> KindLimits {
        LIMITS
    }
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError> {
        match &setup.path {
            Some(PathCfg::JointLine(p)) => build(setup, c, p),
            _ => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(_: &Setup, _: &Self::Settings, session: &Session, _: f64) -> Option<PassSummary> {
        super::law::<PassLaw>(session).map(PassLaw::section)
    }
}

impl super::SectionText for PassSummary {
    fn terminal(&self) -> Vec<String> {
        vec![format!(
            "  singularity pass: tracking mean {:.2} mm, peak {:.2} mm, {} region switches",
            self.mean_position_error_m * 1e3,
            self.radial_error_peak_m * 1e3,
            self.region_switches
        )]
    }
    fn brief(&self) -> Vec<String> {
        vec![format!(
            "tracking {:.2} mm mean, {:.2} mm peak, {} region switches",
            self.mean_position_error_m * 1e3,
            self.radial_error_peak_m * 1e3,
            self.region_switches
        )]
    }
}
