//! An assessment (`controller.kind = "isometric"`): the robot holds the handle still while
//! the patient pushes as hard as they can in a set of directions, one after another, and the
//! session measures the maximal voluntary force (MVF) in each. Robots assess patients as
//! well as treat them: IEC 80601-2-78 names assessment in its scope.
//!
//! - **The hold.** The law commands the start configuration (`Setpoint::JointPosition`); the
//!   inner servo compensates the measured force through Jᵀ, so the handle stays where it
//!   is. The kind tightens the workspace to a 0.1 m sphere and the TCP speed to 0.1 m/s:
//!   anything that moves is a fault here.
//! - **The protocol.** After [`START_S`] at rest (the sensor's tare), each direction u_k
//!   (in the base xz plane, the arm's sagittal plane, at `directions_rad[k]` from +x toward
//!   +z) gets a ramp to maximal effort over `ramp_s`, the effort held for `hold_s`, then
//!   `rest_s` of rest (the first [`RELEASE_S`] of it a linear release).
//! - **The measure.** The patient's force estimated from the F/T sensor (the sensed force
//!   less the payload's weight), along u_k, averaged over the second half of the hold: the
//!   MVF. Its peak over the push is reported beside it.
//! - **The patient.** The articulated arm ([`crate::human_arm`]) at maximal effort along u
//!   produces τ = w·g(q) + α Jᵀ(q) u with the largest α its strength-scaled torque limits
//!   allow, |τ_i| ≤ s·τ_max,i (w: the weight it holds up itself). That α is the arm's own
//!   force capacity along u: the torque-limit box mapped through its Jacobian, the force
//!   polytope {F : |Jᵀ F + w g|_i ≤ s τ_max,i}, cut along u. The summary reports it at the
//!   posture held, and the posture, beside the MVF the sensor measured.
//!
//! The summary's section ([`IsometricSummary`]) has one entry per direction, and the kind
//! draws the force polygon beside the log (`<log>.force_polygon.png`).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::{SVector, Vector3};
use plotters::prelude::*;
use rehab_core::control::servo::Setpoint;
use rehab_core::robot::{Data, Model};
use serde::{Deserialize, Serialize};

use super::plant::{self, KindLimits, PlantSpec};
use crate::engine::{
    ArmSample, Law, LawReport, LawSource, Load, LoadInput, Measurement, Phase, PhaseStart,
    Session,
};
use crate::error::SimError;
use crate::human_arm::HumanArm;
use crate::patient::PatientKind;
use crate::plant::OrthosisParams;
use crate::setup::{Refused, Setup};

/// Rest before the first push [s]: the sensor tares, the hold settles.
pub const START_S: f64 = 1.0;
/// The release at the start of each rest [s].
pub const RELEASE_S: f64 = 0.25;
/// The most directions a protocol has.
pub const MAX_DIRECTIONS: usize = 24;
/// The farthest the flange may move from where it is held during a push for the push to
/// count [m]: beyond it the robot yielded (a joint at its torque limit), and the force
/// measured is the robot's limit, not the patient's.
pub const MAX_HOLD_MOVE_M: f64 = 0.005;

/// `[controller]` of `kind = "isometric"`: the protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IsometricSettings {
    /// The push directions in the base xz plane (the arm's sagittal plane), each an angle
    /// from +x (forward) toward +z (up) [rad] (default: eight, every π/4 from 0).
    pub directions_rad: Vec<f64>,
    /// The ramp to maximal effort [s] (default 1.5).
    pub ramp_s: f64,
    /// Maximal effort held [s] (default 1.0); its second half is measured.
    pub hold_s: f64,
    /// Rest after each push [s] (default 1.0, at least [`RELEASE_S`]).
    pub rest_s: f64,
}

impl Default for IsometricSettings {
    fn default() -> Self {
        Self {
            directions_rad: (0..8)
                .map(|k| f64::from(k) * std::f64::consts::FRAC_PI_4)
                .collect(),
            ramp_s: 1.5,
            hold_s: 1.0,
            rest_s: 1.0,
        }
    }
}

/// Where the protocol is at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PushAt {
    /// The push.
    k: usize,
    /// The effort, 0–1.
    effort: f64,
    /// In the measured window (the hold's second half).
    measured: bool,
    /// In the push (ramp and hold), where the peak is taken.
    pushing: bool,
}

/// The protocol's clock.
#[derive(Debug, Clone, PartialEq)]
struct Protocol {
    dirs: Vec<Vector3<f64>>,
    ramp_s: f64,
    hold_s: f64,
    rest_s: f64,
}

impl Protocol {
    fn new(c: &IsometricSettings) -> Self {
        Self {
            dirs: c
                .directions_rad
                .iter()
                .map(|a| Vector3::new(a.cos(), 0.0, a.sin()))
                .collect(),
            ramp_s: c.ramp_s,
            hold_s: c.hold_s,
            rest_s: c.rest_s,
        }
    }

    fn period_s(&self) -> f64 {
        self.ramp_s + self.hold_s + self.rest_s
    }

    /// The whole protocol [s].
    fn length_s(&self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let n = self.dirs.len() as f64;
        START_S + n * self.period_s()
    }

    fn at(&self, t_s: f64) -> Option<PushAt> {
        let s = t_s - START_S;
        if s < 0.0 {
            return None;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let k = (s / self.period_s()).floor() as usize;
        if k >= self.dirs.len() {
            return None;
        }
        #[allow(clippy::cast_precision_loss)]
        let p = s - k as f64 * self.period_s();
        let (effort, measured, pushing) = if p < self.ramp_s {
            (p / self.ramp_s, false, true)
        } else if p < self.ramp_s + self.hold_s {
            (1.0, p >= self.ramp_s + 0.5 * self.hold_s, true)
        } else {
            let r = p - self.ramp_s - self.hold_s;
            ((1.0 - r / RELEASE_S).max(0.0), false, false)
        };
        Some(PushAt {
            k,
            effort,
            measured,
            pushing,
        })
    }
}

/// The largest α with |w g_i + α a_i| ≤ lim_i for both joints (a = Jᵀu): the arm's force
/// capacity along u at this posture [N] (0 where its own weight already takes the limit).
#[must_use]
pub fn capacity_along(a: &SVector<f64, 2>, g: &SVector<f64, 2>, w: f64, lim: [f64; 2]) -> f64 {
    let mut alpha = f64::INFINITY;
    for i in 0..2 {
        if a[i].abs() > 1e-12 {
            let bound = (lim[i] * a[i].signum() - w * g[i]) / a[i];
            alpha = alpha.min(bound);
        }
    }
    if alpha.is_finite() {
        alpha.max(0.0)
    } else {
        0.0
    }
}

/// What the arm reports to the law at each step: its posture and its capacity along the
/// push in progress.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ArmRecord {
    q: [f64; 2],
    capacity_n: f64,
}

/// The articulated arm at maximal effort along each direction in turn.
struct Pusher {
    arm: HumanArm,
    protocol: Protocol,
    shared: Arc<Mutex<Option<ArmRecord>>>,
    reflex_peak_nm: f64,
}

impl Load for Pusher {
    fn force(&mut self, at: &LoadInput) -> Vector3<f64> {
        let f = self
            .arm
            .cuff_force_on_handle(&at.handle_m, &at.handle_m_per_s);
        let (jt, g) = self.arm.statics();
        let w = self.arm.weight_support();
        let mut tau = g * w;
        if let Some(p) = self.protocol.at(at.t_s) {
            let u = self.protocol.dirs[p.k];
            let a = jt * u;
            let cap = capacity_along(&a, &g, w, self.arm.voluntary_limits_nm());
            tau += a * (cap * p.effort);
            if let Ok(mut r) = self.shared.lock() {
                *r = Some(ArmRecord {
                    q: [self.arm.q[0], self.arm.q[1]],
                    capacity_n: cap,
                });
            }
        }
        self.arm.step_voluntary(at.t_s, &tau, &f);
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

/// One direction's running figures.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Tally {
    sum_n: f64,
    n: u32,
    peak_n: f64,
    pushed: bool,
    q: [f64; 2],
    capacity_n: f64,
    model: u32,
    moved_m: f64,
}

/// The hold, and the measure of each push.
pub struct IsometricLaw {
    q0: SVector<f64, 6>,
    tcp: Model<6>,
    data: Data<6>,
    protocol: Protocol,
    directions_rad: Vec<f64>,
    tallies: Vec<Tally>,
    shared: Arc<Mutex<Option<ArmRecord>>>,
    hold_point: Vector3<f64>,
    last: (f64, f64),
    t_s: f64,
}

impl IsometricLaw {
    /// The kind's summary section.
    #[must_use]
    pub fn section(&self) -> IsometricSummary {
        let mvf: Vec<Option<f64>> = self
            .tallies
            .iter()
            .map(|t| (t.n > 0 && t.moved_m <= MAX_HOLD_MOVE_M).then(|| t.sum_n / f64::from(t.n)))
            .collect();
        // the polygon's area by the shoelace formula over the directions in order, with
        // every push measured
        let area = mvf.iter().all(Option::is_some).then(|| {
            let pts: Vec<(f64, f64)> = mvf
                .iter()
                .zip(&self.directions_rad)
                .map(|(f, a)| {
                    let f = f.unwrap_or(0.0).max(0.0);
                    (f * a.cos(), f * a.sin())
                })
                .collect();
            let n = pts.len();
            0.5 * (0..n)
                .map(|i| {
                    let (a, b) = (pts[i], pts[(i + 1) % n]);
                    a.0 * b.1 - b.0 * a.1
                })
                .sum::<f64>()
                .abs()
        });
        IsometricSummary {
            directions_rad: self.directions_rad.clone(),
            max_voluntary_force_n: mvf,
            peak_force_n: self
                .tallies
                .iter()
                .map(|t| t.pushed.then_some(t.peak_n))
                .collect(),
            posture_rad: self
                .tallies
                .iter()
                .map(|t| (t.model > 0).then(|| t.q.map(|x| x / f64::from(t.model))))
                .collect(),
            model_capacity_n: self
                .tallies
                .iter()
                .map(|t| (t.model > 0).then(|| t.capacity_n / f64::from(t.model)))
                .collect(),
            hold_moved_m: self
                .tallies
                .iter()
                .map(|t| t.pushed.then_some(t.moved_m))
                .collect(),
            polygon_area_n2: area.filter(|_| self.directions_rad.len() >= 3),
        }
    }
}

impl Law for IsometricLaw {
    fn initial(&mut self, _: &PhaseStart) -> Setpoint {
        self.hold()
    }

    fn sample(&mut self, m: &Measurement) -> Setpoint {
        self.t_s = m.t_s;
        self.last = (f64::NAN, f64::NAN);
        if let Some(p) = self.protocol.at(m.t_s) {
            let u = self.protocol.dirs[p.k];
            let along = m.patient_force_est_n.dot(&u);
            let t = &mut self.tallies[p.k];
            if p.pushing {
                t.peak_n = if t.pushed { t.peak_n.max(along) } else { along };
                t.pushed = true;
                let x = self.tcp.tip_pose(&mut self.data, &m.q).translation.vector;
                t.moved_m = t.moved_m.max((x - self.hold_point).norm());
            }
            if p.measured {
                t.sum_n += along;
                t.n += 1;
                if let Some(r) = self.shared.lock().ok().and_then(|r| *r) {
                    t.q = [t.q[0] + r.q[0], t.q[1] + r.q[1]];
                    t.capacity_n += r.capacity_n;
                    t.model += 1;
                }
            }
            self.last = (along, self.directions_rad[p.k]);
        }
        self.hold()
    }

    fn report(&self) -> LawReport {
        // patient_force: the sensed force along the push; phase: the push's direction
        LawReport { patient_force_n: self.last.0, phase_rad: self.last.1, ..LawReport::mode("isometric") }
    }

    fn path_point(&self) -> Vector3<f64> {
        self.hold_point
    }

    fn done(&self) -> bool {
        self.t_s >= self.protocol.length_s()
    }
}

impl IsometricLaw {
    fn hold(&self) -> Setpoint {
        Setpoint::JointPosition {
            q_rad: self.q0,
            qd_rad_per_s: SVector::zeros(),
        }
    }
}

/// The parts of the orthosis the scenario does not set: a light sensor housing (0.05 kg,
/// 20 N·s/m); s1, the relaxer and the handle are the scenario's `[orthosis]`
/// ([`plant::orthosis`]).
fn orthosis() -> OrthosisParams {
    OrthosisParams {
        d1_n_s_per_m: 20.0,
        sensor_mass_kg: 0.05,
        ..OrthosisParams::default()
    }
}

/// The assessment session: the teaching-in start, held; the articulated arm in the cuff
/// with its shoulder at `arm.shoulder_m` (default 0.3 m behind the handle and 0.25 m above
/// it).
///
/// # Errors
/// A start out of reach (the UR5's or the arm's), a plant refused.
pub fn build(sc: &Setup, c: &IsometricSettings) -> Result<Session, SimError> {
    let q0 = super::teaching::start()?;
    let start_tcp = plant::tcp_at(&q0)?;
    let safety = plant::safety(sc, LIMITS, &start_tcp)?;
    let orth = plant::orthosis(sc, orthosis());
    let mut session = plant::session(&PlantSpec::of(sc), &q0, orth, Vec::new())?;
    let (hp, _) = session.world.handle_state();
    let shoulder = sc
        .arm
        .shoulder_m
        .map_or(hp + Vector3::new(-0.3, 0.0, 0.25), Vector3::from);
    let shared = Arc::new(Mutex::new(None));
    let protocol = Protocol::new(c);
    let load = Pusher {
        arm: HumanArm::new(sc.arm, shoulder, &hp, sc.session.dt_s)?,
        protocol: protocol.clone(),
        shared: Arc::clone(&shared),
        reflex_peak_nm: 0.0,
    };
    let tcp = plant::arm_model()?;
    let data = Data::new(&tcp);
    let law = IsometricLaw {
        q0,
        tcp,
        data,
        tallies: vec![Tally::default(); protocol.dirs.len()],
        protocol,
        directions_rad: c.directions_rad.clone(),
        shared,
        hold_point: start_tcp,
        last: (f64::NAN, f64::NAN),
        t_s: 0.0,
    };
    session.phases.push(Phase {
        name: "isometric",
        duration_s: sc.session.duration_s,
        law: LawSource::Ready(Box::new(law)),
        load: Box::new(load),
        safety,
    });
    Ok(session)
}

/// What the hold tightens: nothing moves, so the workspace is a 0.1 m sphere about the
/// start and the TCP's speed limit 0.1 m/s.
pub const LIMITS: KindLimits = KindLimits {
    tcp_speed_limit_m_per_s: Some(0.1),
    workspace_radius_m: Some(0.1),
};

/// The isometric assessment's section: one entry per direction, in the protocol's order.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct IsometricSummary {
    /// The push directions, base xz plane, from +x toward +z [rad].
    pub directions_rad: Vec<f64>,
    /// The maximal voluntary force: the sensed patient force along the direction, mean over
    /// the hold's second half [N] (None: the session ended or stopped before it, or the
    /// robot yielded: `hold_moved_m` past [`MAX_HOLD_MOVE_M`]).
    pub max_voluntary_force_n: Vec<Option<f64>>,
    /// The largest sensed force along the direction during the push [N] (None: not
    /// pushed).
    pub peak_force_n: Vec<Option<f64>>,
    /// The articulated arm's posture over the measured window (shoulder, elbow) [rad]
    /// (None: no arm model, e.g. on a robot with a real patient).
    pub posture_rad: Vec<Option<[f64; 2]>>,
    /// The arm model's own force capacity along the direction at that posture, its
    /// torque-limit polytope through its Jacobian [N] (None: no arm model).
    pub model_capacity_n: Vec<Option<f64>>,
    /// The flange's largest distance from where it was held during the push [m] (None:
    /// not pushed).
    pub hold_moved_m: Vec<Option<f64>>,
    /// The area of the measured force polygon [N²] (None: a push unmeasured, or fewer
    /// than three directions).
    pub polygon_area_n2: Option<f64>,
}

/// The measured polygon (and the model's, dashed, where known) as a PNG.
fn draw_polygon(s: &IsometricSummary, path: &Path) -> Result<(), SimError> {
    let err = |e: &dyn std::fmt::Display| SimError::Figure(format!("{}: {e}", path.display()));
    crate::plot::ensure_font().map_err(|e| err(&e))?;
    let pts = |v: &[Option<f64>]| -> Vec<(f64, f64)> {
        v.iter()
            .zip(&s.directions_rad)
            .filter_map(|(f, a)| f.map(|f| (f.max(0.0) * a.cos(), f.max(0.0) * a.sin())))
            .collect()
    };
    let measured = pts(&s.max_voluntary_force_n);
    let model = pts(&s.model_capacity_n);
    let r = measured
        .iter()
        .chain(&model)
        .map(|(x, z)| x.hypot(*z))
        .fold(10.0_f64, f64::max)
        * 1.15;
    let root = BitMapBackend::new(path, (640, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Maximal voluntary force, base xz plane [N]",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(-r..r, -r..r)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("x (forward) [N]")
        .y_desc("z (up) [N]")
        .draw()
        .map_err(|e| err(&e))?;
    let closed = |p: &[(f64, f64)]| {
        let mut v = p.to_vec();
        if let Some(f) = p.first() {
            v.push(*f);
        }
        v
    };
    if !model.is_empty() {
        chart
            .draw_series(DashedLineSeries::new(
                closed(&model),
                6,
                4,
                RGBColor(120, 120, 120).stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label("the arm model's capacity")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
    }
    chart
        .draw_series(LineSeries::new(closed(&measured), RED.stroke_width(3)))
        .map_err(|e| err(&e))?
        .label("measured (F/T sensor)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .draw_series(measured.iter().map(|p| Circle::new(*p, 4, RED.filled())))
        .map_err(|e| err(&e))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// The isometric assessment (`controller.kind = "isometric"`).
#[derive(Debug, Clone, Copy)]
pub struct Isometric;

impl super::Kind for Isometric {
    type Settings = IsometricSettings;
    type Section = IsometricSummary;
    const ABOUT: &'static str =
        "an assessment: the handle held still, the maximal voluntary force per direction (IEC 80601-2-78's assessment)";
    const PATH_RULE: &'static str = "none with controller.kind = \"isometric\": leave [path] out";
    const PATIENT_RULE: &'static str =
        "\"articulated\" with controller.kind = \"isometric\" (the arm whose force the assessment measures)";
    const ARM_UNUSED: &'static [&'static str] = &[
        "lead_rad",
        "reach_m",
        "reach_s",
        "effort_stiffness_n_per_m",
        "effort_damping_n_s_per_m",
    ];

    fn accepts(p: PatientKind) -> bool {
        p == PatientKind::Articulated
    }
    fn patient_fields(_: PatientKind) -> &'static [&'static str] {
        &[]
    }
    fn validate(c: &IsometricSettings, setup: &Setup) -> Result<(), Refused> {
        let n = c.directions_rad.len();
        if !(1..=MAX_DIRECTIONS).contains(&n) || c.directions_rad.iter().any(|a| !a.is_finite())
        {
            return Err(Refused::new(
                "controller.directions_rad",
                format!("{:?}", c.directions_rad),
                "1..=24 finite angles [rad]",
            ));
        }
        for (f, v, ok) in [
            ("controller.ramp_s", c.ramp_s, c.ramp_s > 0.0),
            ("controller.hold_s", c.hold_s, c.hold_s > 0.0),
            ("controller.rest_s", c.rest_s, c.rest_s >= RELEASE_S),
        ] {
            if !(v.is_finite() && ok) {
                return Err(Refused::new(
                    f,
                    v,
                    "a finite time > 0 s (rest_s: at least the 0.25 s release)",
                ));
            }
        }
        let length = Protocol::new(c).length_s();
        if setup.session.duration_s < length {
            return Err(Refused::new(
                "session.duration_s",
                setup.session.duration_s,
                "at least the protocol: 1 s + directions × (ramp_s + hold_s + rest_s)",
            ));
        }
        Ok(())
    }
    fn limits(_: &Setup) -> KindLimits {
        LIMITS
    }
    fn build(setup: &Setup, c: &IsometricSettings) -> Result<Session, SimError> {
        match &setup.path {
            None => build(setup, c),
            Some(_) => Err(super::wrong_path(setup, Self::PATH_RULE)),
        }
    }
    fn section(
        _: &Setup,
        _: &IsometricSettings,
        session: &Session,
        _: f64,
    ) -> Option<IsometricSummary> {
        super::law::<IsometricLaw>(session).map(IsometricLaw::section)
    }
    fn figures(s: &IsometricSummary, log: &Path) -> Result<Vec<PathBuf>, SimError> {
        let png = log.with_extension("force_polygon.png");
        draw_polygon(s, &png)?;
        Ok(vec![png])
    }
}

impl super::SectionText for IsometricSummary {
    fn terminal(&self) -> Vec<String> {
        let mut v = vec![format!(
            "  isometric: {} direction(s), polygon area {}",
            self.directions_rad.len(),
            super::fig_unit(self.polygon_area_n2, 1.0, 0, "N²")
        )];
        for (i, a) in self.directions_rad.iter().enumerate() {
            v.push(format!(
                "    {:>6.1}°: MVF {}, peak {}, model capacity {}, hold moved {}",
                a.to_degrees(),
                super::fig_unit(self.max_voluntary_force_n[i], 1.0, 1, "N"),
                super::fig_unit(self.peak_force_n[i], 1.0, 1, "N"),
                super::fig_unit(self.model_capacity_n[i], 1.0, 1, "N"),
                super::fig_unit(self.hold_moved_m[i], 1e3, 2, "mm")
            ));
        }
        v
    }
    fn brief(&self) -> Vec<String> {
        let mvf: Vec<String> = self
            .max_voluntary_force_n
            .iter()
            .map(|f| super::fig(*f, 1.0, 1))
            .collect();
        vec![format!("MVF {} N", mvf.join("/"))]
    }
}
