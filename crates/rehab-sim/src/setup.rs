//! The settings every session shares, whatever its kind: the clock, the orthosis, the
//! sensor, the patient, the path, the arm, the guard, the safety limits, the disturbance,
//! the log and the robot ([`Setup`]), each with its own check. The scenario
//! ([`crate::scenario`]) adds the controller of its kind ([`crate::kinds`]); the kinds build
//! from a `Setup` and their own settings, and never see the TOML.

use serde::{Deserialize, Serialize};
use serde_aux::serde_introspection::serde_introspect;

use rehab_core::control::hybrid::CirclePath;
use rehab_core::control::settings::FlexionPath;
use rehab_core::RehabError;

use crate::patient::{default_force, PatientKind};
use crate::plant::{Integrator, OrthosisModel, PlantKind};

/// A value refused: the field under its table (`session.dt_s`), the value given and what is
/// accepted. The scenario adds the file ([`crate::error::ScenarioError::Invalid`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    /// The field, under its table.
    pub field: String,
    /// The value given.
    pub value: String,
    /// What is accepted.
    pub expected: &'static str,
}

impl Refused {
    /// `field` = `value`, refused: `expected`.
    #[must_use]
    pub fn new(field: impl Into<String>, value: impl ToString, expected: &'static str) -> Self {
        Self {
            field: field.into(),
            value: value.to_string(),
            expected,
        }
    }

    /// rehab-core's own refusal, its field named under `table`.
    #[must_use]
    pub fn core(table: &str, e: &RehabError) -> Self {
        match e {
            RehabError::OutOfRange {
                field,
                value,
                expected,
            } => Self::new(format!("{table}.{field}"), value, expected),
            e => Self::new(table, e, "settings rehab-core accepts"),
        }
    }
}

impl From<(&'static str, String, &'static str)> for Refused {
    fn from((field, value, expected): (&'static str, String, &'static str)) -> Self {
        Self::new(field, value, expected)
    }
}

/// `Err(Refused)` unless `ok`.
fn need(
    ok: bool,
    field: &str,
    value: impl ToString,
    expected: &'static str,
) -> Result<(), Refused> {
    if ok {
        Ok(())
    } else {
        Err(Refused::new(field, value, expected))
    }
}

/// Every table of a scenario but `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// Clock and duration.
    pub session: SessionCfg,
    /// The orthosis and sensor.
    #[serde(default)]
    pub orthosis: OrthosisCfg,
    /// The F/T sensor model.
    #[serde(default)]
    pub sensor: SensorCfg,
    /// The patient.
    pub patient: PatientCfg,
    /// The therapy path (none for teaching-in; left out: the controller's default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathCfg>,
    /// The articulated arm (with `patient.kind = "articulated"`; defaults otherwise).
    #[serde(default)]
    pub arm: crate::human_arm::ArmCfg,
    /// The online stability guard (teaching-in controller only; off by default).
    #[serde(default)]
    pub guard: GuardCfg,
    /// The supervisor's limits that depend on the session (defaults per kind).
    #[serde(default)]
    pub safety: SafetyCfg,
    /// A disturbance on the handle besides the patient, in every kind (none by default).
    #[serde(default, skip_serializing_if = "DisturbanceCfg::is_none")]
    pub disturbance: DisturbanceCfg,
    /// Logging.
    #[serde(default)]
    pub log: LogCfg,
    /// The robot over RTDE (with `session.plant = "ur"` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ur: Option<UrCfg>,
}

pub use crate::limits::SafetyCfg;

/// `[ur]`: a Universal Robots arm over RTDE (`session.plant = "ur"`): where it is and how it
/// is commanded (`docs/ur.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UrCfg {
    /// Host name or address (required).
    pub host: String,
    /// RTDE port (default 30004).
    pub port: u16,
    /// `"velocity"` (speedj, default), `"position"` (servoj) or `"torque"` (direct_torque,
    /// PolyScope ≥ 5.23).
    pub mode: crate::plant::ur::UrMode,
    /// speedj's acceleration [rad/s²] (default 40), > 0.
    pub acceleration_rad_per_s2: f64,
    /// servoj's lookahead time [s] (default 0.1), 0.03–0.2.
    pub lookahead_s: f64,
    /// servoj's gain (default 300), 100–2000.
    pub gain: f64,
    /// Connection and setup timeout [s] (default 2), > 0.
    pub connect_timeout_s: f64,
    /// Largest joint offset from the session's start pose the robot may start at [rad]
    /// (default 0.01), > 0.
    pub start_tolerance_rad: f64,
    /// The robot's periods without a package, on the PC's clock, before the link is lost
    /// (default 3, up to 100): more only where the PC cannot keep real time, e.g. against a
    /// simulated robot on a loaded machine (the robot's own watchdog stays at its rate).
    pub link_timeout_periods: u32,
}

impl Default for UrCfg {
    fn default() -> Self {
        Self {
            host: String::new(),
            port: rehab_rtde::client::PORT,
            mode: crate::plant::ur::UrMode::Velocity,
            acceleration_rad_per_s2: 40.0,
            lookahead_s: 0.1,
            gain: 300.0,
            connect_timeout_s: 2.0,
            start_tolerance_rad: 0.01,
            link_timeout_periods: crate::plant::ur::LINK_TIMEOUT_PERIODS,
        }
    }
}

impl UrCfg {
    /// The link settings.
    #[must_use]
    pub fn link(&self) -> crate::plant::ur::UrLink {
        crate::plant::ur::UrLink {
            host: self.host.clone(),
            port: self.port,
            mode: self.mode,
            acceleration_rad_per_s2: self.acceleration_rad_per_s2,
            lookahead_s: self.lookahead_s,
            gain: self.gain,
            connect_timeout_s: self.connect_timeout_s,
            start_tolerance_rad: self.start_tolerance_rad,
            timeout_periods: self.link_timeout_periods,
        }
    }

    /// The first field out of range: (field, value, what is accepted).
    ///
    /// # Errors
    /// That field.
    pub fn validate(&self) -> Result<(), (&'static str, String, &'static str)> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if self.host.trim().is_empty() {
            return Err((
                "ur.host",
                format!("{:?}", self.host),
                "the robot's host name or address",
            ));
        }
        if self.port == 0 {
            return Err(("ur.port", "0".into(), "a TCP port 1–65535 (RTDE: 30004)"));
        }
        if !pos(self.acceleration_rad_per_s2) {
            return Err((
                "ur.acceleration_rad_per_s2",
                self.acceleration_rad_per_s2.to_string(),
                "an acceleration > 0 rad/s²",
            ));
        }
        let (lo, hi) = rehab_rtde::program::LOOKAHEAD_RANGE_S;
        if !(self.lookahead_s >= lo && self.lookahead_s <= hi) {
            return Err((
                "ur.lookahead_s",
                self.lookahead_s.to_string(),
                "0.03–0.2 s (servoj)",
            ));
        }
        let (lo, hi) = rehab_rtde::program::GAIN_RANGE;
        if !(self.gain >= lo && self.gain <= hi) {
            return Err(("ur.gain", self.gain.to_string(), "100–2000 (servoj)"));
        }
        if !pos(self.connect_timeout_s) {
            return Err((
                "ur.connect_timeout_s",
                self.connect_timeout_s.to_string(),
                "a time > 0 s",
            ));
        }
        if !pos(self.start_tolerance_rad) {
            return Err((
                "ur.start_tolerance_rad",
                self.start_tolerance_rad.to_string(),
                "an angle > 0 rad",
            ));
        }
        if !(crate::plant::ur::LINK_TIMEOUT_PERIODS..=100).contains(&self.link_timeout_periods) {
            return Err((
                "ur.link_timeout_periods",
                self.link_timeout_periods.to_string(),
                "3..=100 periods",
            ));
        }
        // a mode's own settings, set for another mode, would be ignored: refused
        let d = Self::default();
        if self.mode != crate::plant::ur::UrMode::Velocity
            && self.acceleration_rad_per_s2 != d.acceleration_rad_per_s2
        {
            return Err((
                "ur.acceleration_rad_per_s2",
                self.acceleration_rad_per_s2.to_string(),
                "speedj's, so only with ur.mode = \"velocity\" (left at 40 otherwise)",
            ));
        }
        if self.mode != crate::plant::ur::UrMode::Position {
            if self.lookahead_s != d.lookahead_s {
                return Err((
                    "ur.lookahead_s",
                    self.lookahead_s.to_string(),
                    "servoj's, so only with ur.mode = \"position\" (left at 0.1 otherwise)",
                ));
            }
            if self.gain != d.gain {
                return Err((
                    "ur.gain",
                    self.gain.to_string(),
                    "servoj's, so only with ur.mode = \"position\" (left at 300 otherwise)",
                ));
            }
        }
        Ok(())
    }
}

/// `[disturbance]`: a force on the handle besides the patient's, in every session kind and
/// every phase: F(t) = (offset_n + force_n·sin(2π·frequency_hz·t)) along `direction` (base
/// frame), from `start_s` for `duration_s` of each phase's time. Left out, there is none.
/// The campaign (`rehab-sim campaign`) draws them of any size and frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceCfg {
    /// Amplitude of the sinusoid [N] (default 0), ≥ 0.
    pub force_n: f64,
    /// Its frequency [Hz] (default 0: none), ≥ 0.
    pub frequency_hz: f64,
    /// A constant part [N] (default 0).
    pub offset_n: f64,
    /// Direction in the base frame (default +x; normalised, not zero).
    pub direction: [f64; 3],
    /// Start [s of the phase] (default 0), ≥ 0.
    pub start_s: f64,
    /// How long [s] (default: to the end), > 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

impl Default for DisturbanceCfg {
    fn default() -> Self {
        Self {
            force_n: 0.0,
            frequency_hz: 0.0,
            offset_n: 0.0,
            direction: [1.0, 0.0, 0.0],
            start_s: 0.0,
            duration_s: None,
        }
    }
}

impl DisturbanceCfg {
    /// No force at all.
    #[must_use]
    pub fn is_none(&self) -> bool {
        self.force_n == 0.0 && self.offset_n == 0.0
    }

    /// The force at phase time `t_s` [N], base frame.
    #[must_use]
    pub fn force(&self, t_s: f64) -> nalgebra::Vector3<f64> {
        let on = t_s >= self.start_s && self.duration_s.is_none_or(|d| t_s < self.start_s + d);
        if !on || self.is_none() {
            return nalgebra::Vector3::zeros();
        }
        let dir = nalgebra::Vector3::from(self.direction).normalize();
        let s = (2.0 * std::f64::consts::PI * self.frequency_hz * (t_s - self.start_s)).sin();
        dir * (self.offset_n + self.force_n * s)
    }

    /// The disturbance's own values: the field out of range, its value, what is accepted.
    ///
    /// # Errors
    /// The first field refused.
    pub fn validate(&self) -> Result<(), (&'static str, String, &'static str)> {
        let d = self;
        if !(d.force_n.is_finite() && d.force_n >= 0.0) {
            return Err((
                "disturbance.force_n",
                d.force_n.to_string(),
                "an amplitude >= 0 N",
            ));
        }
        if !(d.frequency_hz.is_finite() && d.frequency_hz >= 0.0) {
            return Err((
                "disturbance.frequency_hz",
                d.frequency_hz.to_string(),
                "a frequency >= 0 Hz",
            ));
        }
        if !d.offset_n.is_finite() {
            return Err((
                "disturbance.offset_n",
                d.offset_n.to_string(),
                "a finite force [N]",
            ));
        }
        let n = nalgebra::Vector3::from(d.direction).norm();
        if !(n.is_finite() && n > 1e-9) {
            return Err((
                "disturbance.direction",
                format!("{:?}", d.direction),
                "a finite, non-zero direction [x, y, z]",
            ));
        }
        if !(d.start_s.is_finite() && d.start_s >= 0.0) {
            return Err((
                "disturbance.start_s",
                d.start_s.to_string(),
                "a start >= 0 s",
            ));
        }
        if let Some(t) = d.duration_s {
            if !(t.is_finite() && t > 0.0) {
                return Err(("disturbance.duration_s", t.to_string(), "a duration > 0 s"));
            }
        }
        Ok(())
    }
}

/// `[guard]`: the online stability guard on the Kovács–Stépán gain
/// (`rehab_core::control::guard`, kp_crit from Kovács & Stépán eq. (39)), with
/// `controller.kind = "kovacs-stepan"`. m2 and τ are the scenario's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardCfg {
    /// Schedule kp (default false: kp fixed at `controller.kp_s_per_kg`).
    pub enabled: bool,
    /// Fraction of kp_crit the gain may use, 0 < margin < 1 (default 0.7).
    pub margin: f64,
    /// RLS forgetting factor λ ∈ (0, 1] (default 0.995).
    pub forgetting: f64,
    /// Initial stiffness guess ŝ0 [N/m] (default 1200, the case study's relaxer).
    pub s_initial_n_per_m: f64,
    /// Largest change of kp per second [s/kg/s] (default 0.05).
    pub max_gain_rate: f64,
}

impl Default for GuardCfg {
    fn default() -> Self {
        Self {
            enabled: false,
            margin: 0.7,
            forgetting: 0.995,
            s_initial_n_per_m: 1200.0,
            max_gain_rate: 0.05,
        }
    }
}

/// `[session]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionCfg {
    /// Duration [s] (> 0).
    pub duration_s: f64,
    /// Physics step dt [s] (default 0.001).
    #[serde(default = "d_dt")]
    pub dt_s: f64,
    /// Controller period τ [s], a whole multiple of dt (default 0.002, UR e-Series).
    #[serde(default = "d_tau")]
    pub tau_s: f64,
    /// Samples of delay d (default 1).
    #[serde(default = "d_one")]
    pub delay_samples: usize,
    /// Rapier solver iterations per step, or the model plant's parts of a step (default 1).
    #[serde(default = "d_one")]
    pub substeps: usize,
    /// Seed (default 1).
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Which plant: `"rapier"` (default, the Rapier multibody) or `"model"` (rehab-core's own
    /// dynamics, semi-implicit Euler; `substeps` then splits each step; rigid sensor only).
    #[serde(default)]
    pub plant: PlantKind,
    /// The model plant's integrator: `"semi_implicit_euler"` (default; Rapier's scheme) or
    /// `"rk4"` (fourth order, damping split off implicitly; `session.plant = "model"` only).
    #[serde(default)]
    pub integrator: Integrator,
    /// Viscous damping of every arm joint [N·m·s/rad] (default 0).
    #[serde(default)]
    pub joint_damping_nm_s_per_rad: f64,
}

/// `[orthosis]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrthosisCfg {
    /// s1 [N/m] (default 3.7e6).
    pub s1_n_per_m: f64,
    /// s2 [N/m] (default 1200).
    pub s2_n_per_m: f64,
    /// m2 [kg] (default 3).
    pub m2_kg: f64,
    /// Relaxer damping [N·s/m] (default 20).
    pub d2_n_s_per_m: f64,
    /// How the sensor and handle are simulated: `"rigid"` (the sensor welded to the flange,
    /// the handle stepped exactly outside Rapier; a scenario that sets s1 is then refused) or
    /// `"multibody"` (both compliant joints of the arm's multibody, the reference).
    pub model: OrthosisModel,
}

impl Default for OrthosisCfg {
    fn default() -> Self {
        Self {
            s1_n_per_m: 3.7e6,
            s2_n_per_m: 1200.0,
            m2_kg: 3.0,
            d2_n_s_per_m: 20.0,
            model: OrthosisModel::default(),
        }
    }
}

pub use crate::sensor::SensorCfg;

/// `[patient]`, by `kind`: the thesis's four patients and the therapist's constant force
/// (`weak`, `strong`, `spastic`, `too-weak`, `constant`), a force `profile`, the
/// `articulated` arm of `[arm]`, or Moughamir et al.'s subject (`moughamir`). Which of a
/// kind's fields a session reads depends on the controller too ([`fields_for`]); the others
/// are refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum PatientCfg {
    /// Patient 1: weak, needs assistance (rises to 2 N).
    Weak(ForcePatient),
    /// Patient 2: strong, gets resistance (rises to 9 N).
    Strong(ForcePatient),
    /// Patient 3: spastic, 5 N with 3 N spasms at 4 Hz in bursts and a 9 Hz tremor.
    Spastic(ForcePatient),
    /// Patient 4: too weak, 0.3 N, below the 0.5 N trigger.
    TooWeak(ForcePatient),
    /// A therapist's constant force F0 from t = 0 (Kovács & Stépán Fig. 9).
    Constant(ForcePatient),
    /// A therapist's force profile of steps and ramps.
    Profile(ProfilePatient),
    /// The articulated arm of `[arm]` ([`crate::human_arm`]).
    Articulated(ArticulatedPatient),
    /// Moughamir et al.'s subject (eq. 11), with `controller.kind = "moughamir"`.
    Moughamir(MoughamirPatient),
}

/// A patient of a force model (`weak`, `strong`, `spastic`, `too-weak`, `constant`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForcePatient {
    /// Force scale [N] (default: the kind's nominal force, [`default_force`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force_n: Option<f64>,
    /// Circle: ramp-up [s] (default 1), ≥ 0.
    pub ramp_s: f64,
    /// Circle: force noise σ [N] (default 0), ≥ 0.
    pub noise_n: f64,
    /// Circle: the mass of the patient's arm resting on the handle [kg] (default 0: the arm
    /// supported; Blokkum §5.2.2: 6.5 % of 88 kg, 5.7 kg), ≥ 0. Its weight acts on the handle
    /// throughout, along the path as m g cos θ (eq. (5.9)); the F/T sensor is tared with it
    /// resting (zeroed with the arm strapped in), so the force the laws read is the patient's
    /// own.
    pub arm_mass_kg: f64,
    /// Teaching-in: the force is applied for t < `until_s` [s] (default: the whole session).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
    /// Teach-replay: a 0.2 s push on the handle along base x during the replay [N]
    /// (default 0).
    pub push_n: f64,
    /// Teach-replay: when the push starts [s into the replay] (default 1), ≥ 0.
    pub push_at_s: f64,
}

impl Default for ForcePatient {
    fn default() -> Self {
        Self {
            force_n: None,
            ramp_s: 1.0,
            noise_n: 0.0,
            arm_mass_kg: 0.0,
            until_s: None,
            push_n: 0.0,
            push_at_s: 1.0,
        }
    }
}

/// A therapist's force profile (`kind = "profile"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfilePatient {
    /// Breakpoints [[t_s, force_n], ...]: times non-decreasing, at most 32; linear between
    /// points (a repeated time is a step), held after the last.
    pub profile: Vec<[f64; 2]>,
    /// Circle: force noise σ [N] (default 0), ≥ 0.
    #[serde(default)]
    pub noise_n: f64,
    /// Teach-replay: the push during the replay [N] (default 0).
    #[serde(default)]
    pub push_n: f64,
    /// Teach-replay: when it starts [s into the replay] (default 1), ≥ 0.
    #[serde(default = "d_push_at")]
    pub push_at_s: f64,
}

impl ProfilePatient {
    /// The profile (validated when the scenario loads).
    #[must_use]
    pub fn force_profile(&self) -> Option<crate::patient::Profile> {
        crate::patient::Profile::new(&self.profile)
    }
}

/// The articulated arm (`kind = "articulated"`): its own dynamics and joint torques push
/// the handle; on teaching-in a therapist may push as well.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArticulatedPatient {
    /// Teaching-in: the therapist's push on the handle besides the arm [N] (default 0).
    pub force_n: f64,
    /// Teaching-in: the push lasts for t < `until_s` [s] (default: the whole session).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
    /// Teach-replay: the push during the replay [N] (default 0).
    pub push_n: f64,
    /// Teach-replay: when it starts [s into the replay] (default 1), ≥ 0.
    pub push_at_s: f64,
}

impl Default for ArticulatedPatient {
    fn default() -> Self {
        Self {
            force_n: 0.0,
            until_s: None,
            push_n: 0.0,
            push_at_s: d_push_at(),
        }
    }
}

/// Moughamir et al.'s subject (eq. 11): 1 N toward the next point, the ideal weight
/// machine's gravity compensated, plus a vertical disturbance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MoughamirPatient {
    /// The vertical disturbance's amplitude [N] (default 20, the paper's).
    pub disturbance_n: f64,
    /// Its frequency [Hz] (default 3, i.e. sin(6πt)), > 0.
    pub disturbance_hz: f64,
}

impl Default for MoughamirPatient {
    fn default() -> Self {
        Self {
            disturbance_n: 20.0,
            disturbance_hz: 3.0,
        }
    }
}

/// What a session reads of a patient, whatever its kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatientForce {
    /// Force scale or F0 [N].
    pub force_n: f64,
    /// Ramp-up [s].
    pub ramp_s: f64,
    /// Noise σ [N].
    pub noise_n: f64,
    /// The arm's mass resting on the handle [kg] (0: none).
    pub arm_mass_kg: f64,
    /// End of the force [s] (∞: none).
    pub until_s: f64,
    /// The replay's push [N] and its start [s].
    pub push: (f64, f64),
}

impl PatientCfg {
    /// The model kind.
    #[must_use]
    pub const fn kind(&self) -> PatientKind {
        match self {
            Self::Weak(_) => PatientKind::Weak,
            Self::Strong(_) => PatientKind::Strong,
            Self::Spastic(_) => PatientKind::Spastic,
            Self::TooWeak(_) => PatientKind::TooWeak,
            Self::Constant(_) => PatientKind::Constant,
            Self::Profile(_) => PatientKind::Profile,
            Self::Articulated(_) => PatientKind::Articulated,
            Self::Moughamir(_) => PatientKind::Moughamir,
        }
    }

    /// The force settings (the defaults where a kind has none).
    #[must_use]
    pub fn force(&self) -> PatientForce {
        let kind = self.kind();
        match self {
            Self::Weak(p)
            | Self::Strong(p)
            | Self::Spastic(p)
            | Self::TooWeak(p)
            | Self::Constant(p) => PatientForce {
                force_n: p.force_n.unwrap_or(default_force(kind)),
                ramp_s: p.ramp_s,
                noise_n: p.noise_n,
                arm_mass_kg: p.arm_mass_kg,
                until_s: p.until_s.unwrap_or(f64::INFINITY),
                push: (p.push_n, p.push_at_s),
            },
            Self::Profile(p) => PatientForce {
                force_n: 0.0,
                ramp_s: 0.0,
                noise_n: p.noise_n,
                arm_mass_kg: 0.0,
                until_s: f64::INFINITY,
                push: (p.push_n, p.push_at_s),
            },
            Self::Articulated(p) => PatientForce {
                force_n: p.force_n,
                ramp_s: 0.0,
                noise_n: 0.0,
                arm_mass_kg: 0.0,
                until_s: p.until_s.unwrap_or(f64::INFINITY),
                push: (p.push_n, p.push_at_s),
            },
            Self::Moughamir(_) => PatientForce {
                force_n: 0.0,
                ramp_s: 0.0,
                noise_n: 0.0,
                arm_mass_kg: 0.0,
                until_s: f64::INFINITY,
                push: (0.0, d_push_at()),
            },
        }
    }

    /// The force model of a force or profile patient, its noise seeded with `seed`.
    #[must_use]
    pub fn force_model(&self, seed: u64) -> crate::patient::Patient {
        let f = self.force();
        crate::patient::Patient::new(self.kind(), f.force_n, f.ramp_s, f.noise_n, seed)
            .with_profile(self.force_profile())
    }

    /// The profile of a `profile` patient.
    #[must_use]
    pub fn force_profile(&self) -> Option<crate::patient::Profile> {
        match self {
            Self::Profile(p) => p.force_profile(),
            _ => None,
        }
    }

    /// The fields this kind has (besides `kind`).
    pub fn fields(kind: &str) -> Option<&'static [&'static str]> {
        Some(match kind {
            "weak" | "strong" | "spastic" | "too-weak" | "constant" => {
                serde_introspect::<ForcePatient>()
            }
            "profile" => serde_introspect::<ProfilePatient>(),
            "articulated" => serde_introspect::<ArticulatedPatient>(),
            "moughamir" => serde_introspect::<MoughamirPatient>(),
            _ => return None,
        })
    }
}

/// `[path]`, by `kind`: the thesis circle in the xz plane (`circle`, Blokkum §5.1, with
/// `controller.kind = "thesis-hybrid"`), Moughamir et al.'s sagittal flexion (`flexion`,
/// §4, with `"moughamir"`), the path recorded during teaching-in (`recorded`, with
/// `"teach-replay"`) or a straight tip line between two configurations (`joint-line`, with
/// `"singularity-robust"`). Teaching-in (`"kovacs-stepan"`) has none. Left out, the path is
/// its controller's default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum PathCfg {
    /// The circle (defaults: [`CirclePath::default`], the thesis's).
    Circle(CirclePath),
    /// The flexion (defaults: [`FlexionPath::default`], the paper's).
    Flexion(FlexionPath),
    /// What the therapist taught.
    Recorded(RecordedPath),
    /// The tip's straight line from one configuration's pose to another's.
    JointLine(JointLine),
}

/// The path taught during teaching-in (no fields of its own).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedPath {}

/// The singularity pass's line: from the tip pose at `q_start_rad` to that at `q_end_rad`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLine {
    /// The configuration whose tip pose starts the line [rad].
    pub q_start_rad: [f64; 6],
    /// The configuration whose tip pose ends it [rad].
    pub q_end_rad: [f64; 6],
}

impl PathCfg {
    /// The kind's name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Circle(_) => "circle",
            Self::Flexion(_) => "flexion",
            Self::Recorded(_) => "recorded",
            Self::JointLine(_) => "joint-line",
        }
    }

    /// The fields this path kind has (besides `kind`).
    pub fn fields(kind: &str) -> Option<&'static [&'static str]> {
        Some(match kind {
            "circle" => serde_introspect::<CirclePath>(),
            "flexion" => serde_introspect::<FlexionPath>(),
            "recorded" => serde_introspect::<RecordedPath>(),
            "joint-line" => serde_introspect::<JointLine>(),
            _ => return None,
        })
    }
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogCfg {
    /// /tf rate [Hz] (default 100).
    pub tf_rate_hz: f64,
    /// Chunk compression: `"zstd"` (level 1, default), `"lz4"` (faster, larger) or
    /// `"none"`.
    pub compression: crate::log::Compression,
    /// Chunk size [bytes] (default 1 MiB).
    pub chunk_size: u64,
}

impl Default for LogCfg {
    fn default() -> Self {
        Self {
            tf_rate_hz: 100.0,
            compression: crate::log::Compression::Zstd,
            chunk_size: 1 << 20,
        }
    }
}

const fn d_push_at() -> f64 {
    1.0
}
const fn d_dt() -> f64 {
    0.001
}
const fn d_tau() -> f64 {
    0.002
}
const fn d_one() -> usize {
    1
}
const fn d_seed() -> u64 {
    1
}

impl SessionCfg {
    /// The clock: a duration, a physics step, τ a whole multiple of it, the delay and the
    /// substeps in range.
    ///
    /// # Errors
    /// The field refused.
    pub fn validate(&self) -> Result<(), Refused> {
        need(
            self.duration_s.is_finite() && self.duration_s > 0.0,
            "session.duration_s",
            self.duration_s,
            "a duration > 0 s",
        )?;
        need(
            self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 0.01,
            "session.dt_s",
            self.dt_s,
            "0 < dt <= 0.01 s",
        )?;
        let ratio = self.tau_s / self.dt_s;
        need(
            ratio.is_finite() && ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9,
            "session.tau_s",
            self.tau_s,
            "a whole multiple of session.dt_s",
        )?;
        need(
            self.delay_samples <= 8,
            "session.delay_samples",
            self.delay_samples,
            "0..=8",
        )?;
        need(
            (1..=16).contains(&self.substeps),
            "session.substeps",
            self.substeps,
            "1..=16",
        )?;
        need(
            self.joint_damping_nm_s_per_rad >= 0.0,
            "session.joint_damping_nm_s_per_rad",
            self.joint_damping_nm_s_per_rad,
            ">= 0",
        )
    }
}

impl OrthosisCfg {
    /// Positive stiffnesses and mass, a damping >= 0.
    ///
    /// # Errors
    /// The field refused.
    pub fn validate(&self) -> Result<(), Refused> {
        for (f, v) in [
            ("orthosis.s1_n_per_m", self.s1_n_per_m),
            ("orthosis.s2_n_per_m", self.s2_n_per_m),
            ("orthosis.m2_kg", self.m2_kg),
        ] {
            need(v.is_finite() && v > 0.0, f, v, "a finite value > 0")?;
        }
        need(
            self.d2_n_s_per_m >= 0.0,
            "orthosis.d2_n_s_per_m",
            self.d2_n_s_per_m,
            ">= 0",
        )
    }
}

impl GuardCfg {
    /// The guard's settings, when it is on.
    ///
    /// # Errors
    /// The field refused.
    pub fn validate(&self) -> Result<(), Refused> {
        if !self.enabled {
            return Ok(());
        }
        need(
            self.margin > 0.0 && self.margin < 1.0,
            "guard.margin",
            self.margin,
            "0 < margin < 1",
        )?;
        need(
            self.forgetting > 0.0 && self.forgetting <= 1.0,
            "guard.forgetting",
            self.forgetting,
            "0 < λ <= 1",
        )?;
        need(
            self.s_initial_n_per_m.is_finite() && self.s_initial_n_per_m > 0.0,
            "guard.s_initial_n_per_m",
            self.s_initial_n_per_m,
            "a stiffness > 0 N/m",
        )?;
        need(
            self.max_gain_rate.is_finite() && self.max_gain_rate > 0.0,
            "guard.max_gain_rate",
            self.max_gain_rate,
            "> 0 s/kg/s",
        )
    }
}

impl PathCfg {
    /// The path's own values (which path a kind takes is the kind's: [`crate::kinds`]).
    ///
    /// # Errors
    /// The field refused.
    pub fn validate(&self) -> Result<(), Refused> {
        match self {
            Self::Circle(p) => {
                p.validate().map_err(|e| Refused::core("path", &e))?;
                need(
                    p.radius_m < 0.4,
                    "path.radius_m",
                    p.radius_m,
                    "0 < r < 0.4 m",
                )
            }
            Self::Flexion(p) => p.validate().map_err(|e| Refused::core("path", &e)),
            Self::JointLine(p) => {
                for (f, q) in [
                    ("path.q_start_rad", p.q_start_rad),
                    ("path.q_end_rad", p.q_end_rad),
                ] {
                    need(
                        q.iter().all(|x| x.is_finite()),
                        f,
                        format!("{q:?}"),
                        "six finite joint angles [rad]",
                    )?;
                }
                Ok(())
            }
            Self::Recorded(_) => Ok(()),
        }
    }
}

impl ForcePatient {
    fn validate(&self) -> Result<(), Refused> {
        if let Some(f) = self.force_n {
            need(f.is_finite(), "patient.force_n", f, "a finite force [N]")?;
        }
        need(
            self.ramp_s.is_finite() && self.ramp_s >= 0.0,
            "patient.ramp_s",
            self.ramp_s,
            "a ramp >= 0 s",
        )?;
        need(
            self.noise_n.is_finite() && self.noise_n >= 0.0,
            "patient.noise_n",
            self.noise_n,
            "a noise σ >= 0 N",
        )?;
        need(
            self.arm_mass_kg.is_finite() && (0.0..=20.0).contains(&self.arm_mass_kg),
            "patient.arm_mass_kg",
            self.arm_mass_kg,
            "an arm mass in 0..=20 kg",
        )?;
        match self.until_s {
            Some(u) => need(u >= 0.0, "patient.until_s", u, "a time >= 0 s"),
            None => Ok(()),
        }
    }
}

impl PatientCfg {
    /// The patient's own values (`arm`: the articulated arm's), and the replay's push.
    ///
    /// # Errors
    /// The field refused.
    pub fn validate(&self, arm: &crate::human_arm::ArmCfg) -> Result<(), Refused> {
        match self {
            Self::Weak(p)
            | Self::Strong(p)
            | Self::Spastic(p)
            | Self::TooWeak(p)
            | Self::Constant(p) => {
                p.validate()?;
            }
            Self::Profile(p) => {
                need(
                    p.force_profile().is_some(),
                    "patient.profile",
                    format!("{:?}", p.profile),
                    "1..=32 finite [t_s, force_n] points with non-decreasing times",
                )?;
                need(
                    p.noise_n.is_finite() && p.noise_n >= 0.0,
                    "patient.noise_n",
                    p.noise_n,
                    "a noise σ >= 0 N",
                )?;
            }
            Self::Articulated(p) => {
                need(
                    p.force_n.is_finite(),
                    "patient.force_n",
                    p.force_n,
                    "a finite force [N]",
                )?;
                if let Some(u) = p.until_s {
                    need(u >= 0.0, "patient.until_s", u, "a time >= 0 s")?;
                }
                if let Some((field, v, expected)) = arm.invalid() {
                    return Err(Refused::new(field, v, expected));
                }
            }
            Self::Moughamir(p) => {
                need(
                    p.disturbance_n.is_finite(),
                    "patient.disturbance_n",
                    p.disturbance_n,
                    "a finite force [N]",
                )?;
                need(
                    p.disturbance_hz.is_finite() && p.disturbance_hz > 0.0,
                    "patient.disturbance_hz",
                    p.disturbance_hz,
                    "a finite frequency > 0 Hz",
                )?;
            }
        }
        let (push_n, push_at_s) = self.force().push;
        need(
            push_n.is_finite(),
            "patient.push_n",
            push_n,
            "a finite force [N]",
        )?;
        need(
            push_at_s.is_finite() && push_at_s >= 0.0,
            "patient.push_at_s",
            push_at_s,
            "a time >= 0 s",
        )
    }
}

impl Setup {
    /// Every table's own check, then what the plant allows of the others.
    ///
    /// # Errors
    /// The first field refused.
    pub fn validate(&self) -> Result<(), Refused> {
        self.session.validate()?;
        self.orthosis.validate()?;
        self.validate_plant()?;
        self.sensor.validate().map_err(Refused::from)?;
        self.disturbance.validate().map_err(Refused::from)?;
        self.patient.validate(&self.arm)?;
        if let Some(p) = &self.path {
            p.validate()?;
        }
        need(
            self.log.tf_rate_hz > 0.0,
            "log.tf_rate_hz",
            self.log.tf_rate_hz,
            "> 0 Hz",
        )?;
        self.guard.validate()
    }

    /// What each plant allows: a `[ur]` exactly with the UR, and on it no simulated sensor
    /// imperfection, no compliant sensor model, no integrator, a delay of at least one
    /// sample; the model plant's rigid sensor; Rapier's own integrator.
    fn validate_plant(&self) -> Result<(), Refused> {
        let plant = self.session.plant;
        match (&self.ur, plant) {
            (Some(u), PlantKind::Ur) => u.validate()?,
            (None, PlantKind::Ur) => {
                return Err(Refused::new(
                    "ur.host",
                    "missing",
                    "a [ur] table with the robot's host, for session.plant = \"ur\"",
                ))
            }
            (Some(_), _) => {
                return Err(Refused::new(
                    "ur",
                    "a table",
                    "no [ur] unless session.plant = \"ur\"",
                ))
            }
            (None, _) => {}
        }
        let multibody = self.orthosis.model == OrthosisModel::Multibody;
        if plant == PlantKind::Ur {
            // the robot's sensor is real: no simulated imperfection goes on top of it
            let sc = &self.sensor;
            need(sc.noise_n == 0.0, "sensor.noise_n", sc.noise_n, "0 with session.plant = \"ur\" (the robot's sensor is real: no simulated noise on it)")?;
            need(
                sc.bias_n == [0.0; 3] && sc.bias_drift_n_per_s == [0.0; 3],
                "sensor.bias_n",
                format!("{:?}", sc.bias_n),
                "0 (and bias_drift_n_per_s 0) with session.plant = \"ur\" (the robot's sensor is real)",
            )?;
            need(sc.dropout_every == 0, "sensor.dropout_every", sc.dropout_every, "0 with session.plant = \"ur\" (a real link's dropouts are measured, not simulated)")?;
            need(!multibody, "orthosis.model", "\"multibody\"", "\"rigid\" with session.plant = \"ur\" (the estimate of the handle reads the force through the relaxer s2)")?;
            need(
                self.session.integrator == Integrator::SemiImplicitEuler,
                "session.integrator",
                "\"rk4\"",
                "left out with session.plant = \"ur\" (the robot is not integrated)",
            )?;
            need(self.session.delay_samples > 0, "session.delay_samples", 0, "at least 1 with session.plant = \"ur\" (the RTDE link delays every command one period)")?;
        }
        need(
            !(plant == PlantKind::Model && multibody),
            "orthosis.model",
            "\"multibody\"",
            "\"rigid\" with session.plant = \"model\" (the model plant has no compliant sensor)",
        )?;
        need(
            !(plant == PlantKind::Rapier && self.session.integrator == Integrator::Rk4),
            "session.integrator",
            "\"rk4\"",
            "\"semi_implicit_euler\" with session.plant = \"rapier\" (Rapier steps its multibody by semi-implicit Euler; \"rk4\" needs session.plant = \"model\")",
        )
    }
}
