//! Scenarios: TOML files with serde (`deny_unknown_fields`) and validation. A scenario that
//! loads without error can run. The embedded default is the spastic patient on the circle.

use serde::{Deserialize, Serialize};

use rehab_core::control::assist::TriggerConfig;
use rehab_core::control::hybrid::ThesisHybridConfig;

use crate::patient::PatientKind;

/// The embedded default scenario (also `scenarios/spastic_circle_pid.toml`).
pub const DEFAULT_SCENARIO: &str = include_str!("../../../scenarios/spastic_circle_pid.toml");

/// A whole session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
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
    /// The therapy path (none for teaching-in).
    #[serde(default)]
    pub path: PathCfg,
    /// The controller.
    pub controller: ControllerCfg,
    /// The articulated arm (with `patient.kind = "articulated"`; defaults otherwise).
    #[serde(default)]
    pub arm: crate::human_arm::ArmCfg,
    /// The online stability guard (teaching-in controller only; off by default).
    #[serde(default)]
    pub guard: GuardCfg,
    /// The supervisor's limits that depend on the session (defaults per kind).
    #[serde(default)]
    pub safety: SafetyCfg,
    /// Logging.
    #[serde(default)]
    pub log: LogCfg,
}

/// `[safety]`: the supervisor's per-session limits. The joint speed (π rad/s) and torque
/// limits are the UR5's and always apply; these default per kind (`None`: the kind's).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyCfg {
    /// TCP (orthosis frame) speed limit [m/s]: a protective stop above it (default 0.25,
    /// the reduced speed of ISO 10218-1, for hand guiding and teaching-in and the replay;
    /// 1.0 for the circle, the flexion and the singularity pass).
    pub tcp_speed_limit_m_per_s: Option<f64>,
    /// Radius of the workspace sphere about the TCP's start [m]: a protective stop outside
    /// (default 0.3 for teaching-in and the replay, 2·radius + 0.1 for the circle, 1.0 for
    /// the flexion, 0.5 for the singularity pass).
    pub workspace_radius_m: Option<f64>,
    /// Smallest normalised singularity measure γ (Sharifi et al.; 1 is the edge of the
    /// damped region Ω1) before a protective stop (default 0.15, the edge of Ω2; 0 for the
    /// singularity pass, which goes through the singularity on purpose).
    pub min_singularity_measure: Option<f64>,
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
    /// Rapier solver iterations per step (default 1).
    #[serde(default = "d_one")]
    pub substeps: usize,
    /// Seed (default 1).
    #[serde(default = "d_seed")]
    pub seed: u64,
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
}

impl Default for OrthosisCfg {
    fn default() -> Self {
        Self {
            s1_n_per_m: 3.7e6,
            s2_n_per_m: 1200.0,
            m2_kg: 3.0,
            d2_n_s_per_m: 20.0,
        }
    }
}

/// `[sensor]` (defaults: the UR5e built-in F/T sensor, `shared/reference/ur5.md`: range
/// ±50 N, precision 3.5 N taken as the noise σ; its 4.0 N accuracy is a bias you set in
/// `bias_n`). The shipped circle scenarios set σ = 0.1 N, a laboratory sensor: 3.5 N would
/// drown the thesis's 0.5 N trigger.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorCfg {
    /// Range [N] (default 50, UR5e).
    pub range_n: f64,
    /// Gaussian noise σ per axis [N] (default 3.5, the UR5e's precision).
    pub noise_n: f64,
    /// Constant bias [N] per axis (default 0).
    pub bias_n: [f64; 3],
    /// Drop every k-th sample (0: none): the controller sees a stale sample.
    pub dropout_every: u64,
}

impl Default for SensorCfg {
    fn default() -> Self {
        Self {
            range_n: 50.0,
            noise_n: 3.5,
            bias_n: [0.0; 3],
            dropout_every: 0,
        }
    }
}

/// `[patient]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatientCfg {
    /// weak | strong | spastic | too-weak | constant.
    pub kind: PatientKind,
    /// Force scale [N] (default: the kind's nominal force).
    pub force_n: Option<f64>,
    /// Ramp-up [s] (default 1).
    #[serde(default = "d_ramp")]
    pub ramp_s: f64,
    /// Force noise σ [N] (default 0).
    #[serde(default)]
    pub noise_n: f64,
    /// The force is applied for t < `until_s` [s] (default: the whole session).
    #[serde(default)]
    pub until_s: Option<f64>,
    /// Teach-replay: a push on the handle along base x during the replay [N] (default 0).
    #[serde(default)]
    pub push_n: f64,
    /// Teach-replay: when the 0.2 s push starts [s into the replay] (default 1).
    #[serde(default = "d_push_at")]
    pub push_at_s: f64,
    /// `kind = "moughamir"`: the vertical disturbance of eq. (11) [N] (default 20).
    #[serde(default = "d_dist")]
    pub disturbance_n: f64,
    /// `kind = "moughamir"`: its frequency [Hz] (default 3, i.e. sin(6πt)).
    #[serde(default = "d_dist_hz")]
    pub disturbance_hz: f64,
    /// `kind = "profile"`: breakpoints [[t_s, force_n], ...], times non-decreasing, at most
    /// 32; linear between points (a repeated time is a step), held after the last.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<Vec<[f64; 2]>>,
}

impl PatientCfg {
    /// The profile of a `profile` patient (validated when the scenario loads).
    #[must_use]
    pub fn force_profile(&self) -> Option<crate::patient::Profile> {
        self.profile
            .as_deref()
            .and_then(crate::patient::Profile::new)
    }
}

/// `[path]`: the circle in the xz plane (Blokkum §5.1, `kind = "circle"`, default) or
/// Moughamir et al.'s sagittal flexion (§4, `kind = "flexion"`): N points from
/// `start_deg` to `end_deg` about `center_m` (the shoulder) in the xz plane, the radius
/// growing linearly from `radius_m` to `radius_end_m` (shoulder-axis misalignment), or the
/// path recorded during teaching-in (`kind = "recorded"`, with `controller.kind =
/// "teach-replay"`; `center_m` and `radius_m` are then unused).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathCfg {
    /// circle | flexion | recorded | joint-line (default circle).
    #[serde(default = "d_circle")]
    pub kind: String,
    /// Centre [m] in the base frame (flexion: the shoulder; default (0, 0.45, 0.35)).
    #[serde(default = "d_center")]
    pub center_m: [f64; 3],
    /// Radius [m] (flexion: at the start; default 0.15).
    #[serde(default = "d_radius")]
    pub radius_m: f64,
    /// +1 or −1 (circle).
    #[serde(default = "d_dir")]
    pub direction: f64,
    /// Flexion: radius at the end [m] (default 0.6).
    #[serde(default = "d_r_end")]
    pub radius_end_m: f64,
    /// Flexion: start angle [deg] from the horizontal, + up (default −90).
    #[serde(default = "d_start_deg")]
    pub start_deg: f64,
    /// Flexion: end angle [deg] (default 45).
    #[serde(default = "d_end_deg")]
    pub end_deg: f64,
    /// Flexion: number of points N (default 1000).
    #[serde(default = "d_points")]
    pub points: usize,
    /// Joint line (`kind = "joint-line"`): the configuration whose tip pose starts the line
    /// [rad].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_start_rad: Option<[f64; 6]>,
    /// Joint line: the configuration whose tip pose ends it [rad].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_end_rad: Option<[f64; 6]>,
}

/// `[controller]`: the thesis hybrid controller (`kind = "thesis-hybrid"`, default), the
/// Kovács–Stépán teaching-in law (`kind = "kovacs-stepan"`) or Moughamir et al.'s hybrid
/// force/impedance law on the flexion path (`kind = "moughamir"`), or teaching-in followed by
/// the replay of the recorded path under a position servo (`kind = "teach-replay"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerCfg {
    /// thesis-hybrid | kovacs-stepan | moughamir | teach-replay | singularity-robust.
    #[serde(default = "d_kind")]
    pub kind: String,
    /// Kovács–Stépán gain kp [s/kg] (default 0.01).
    #[serde(default = "d_kp_ks")]
    pub kp_s_per_kg: f64,
    /// pid | lowpass (thesis-hybrid).
    #[serde(default = "d_law")]
    pub force_law: String,
    /// Force reference [N] (default 5).
    #[serde(default = "d_ref")]
    pub reference_n: f64,
    /// Trigger [N] (default 0.5).
    #[serde(default = "d_trig")]
    pub trigger_n: f64,
    /// Trigger moving-mean window [samples] (default 1).
    #[serde(default = "d_one")]
    pub trigger_window: usize,
    /// Trigger dwell [s] (default 0).
    #[serde(default)]
    pub trigger_dwell_s: f64,
    /// Trigger hysteresis [N] (default 0).
    #[serde(default)]
    pub trigger_hysteresis_n: f64,
    /// Deadband [m] (default 0.005).
    #[serde(default = "d_db")]
    pub deadband_m: f64,
    /// Radial stiffness [N/m] (default 2000; negative: error amplification).
    #[serde(default = "d_kp")]
    pub radial_kp_n_per_m: f64,
    /// Radial damping [N·s/m] (default 80).
    #[serde(default = "d_kd")]
    pub radial_kd_n_s_per_m: f64,
    /// Tangential viscous guide [N·s/m] (default 20).
    #[serde(default = "d_bt")]
    pub tangential_damping_n_s_per_m: f64,
    /// Gravity-aware reference arm mass [kg] (0: off; thesis 5.7).
    #[serde(default)]
    pub arm_mass_kg: f64,
    /// Moughamir: x̃max [m], the position error at which α reaches 0 (default 0.1).
    #[serde(default = "d_max_err")]
    pub max_error_m: f64,
    /// Moughamir: f_max [N] for the tuning rules k = f_max/x̃max (default 100).
    #[serde(default = "d_fmax")]
    pub max_force_n: f64,
    /// Moughamir: the ideal weight machine's mass M_d [kg] (default 1).
    #[serde(default = "d_md")]
    pub mass_kg: f64,
    /// Teach-replay: the replay's largest speed along the path [m/s] (default 0.05).
    #[serde(default = "d_replay_speed")]
    pub replay_speed_m_per_s: f64,
    /// Teach-replay: forward-and-back legs (default 2).
    #[serde(default = "d_two")]
    pub replay_repeats: usize,
    /// Teach-replay: position-servo bandwidth [rad/s] (default 30).
    #[serde(default = "d_servo")]
    pub servo_omega_rad_per_s: f64,
    /// Teach-replay: margin on the recorded peak forces for the thresholds (default 0.5).
    #[serde(default = "d_margin")]
    pub threshold_margin: f64,
    /// Singularity-robust: task-space natural frequency [rad/s] (default 10).
    #[serde(default = "d_w_task")]
    pub omega_task_rad_per_s: f64,
    /// Singularity-robust: joint-level natural frequency [rad/s] (default 20).
    #[serde(default = "d_w_joint")]
    pub omega_joint_rad_per_s: f64,
    /// Singularity-robust: the switching on (false: plain J⁻¹, for comparison; default true).
    #[serde(default = "d_true")]
    pub robust: bool,
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogCfg {
    /// /tf rate [Hz] (default 100).
    pub tf_rate_hz: f64,
    /// zstd compression (default true).
    pub zstd: bool,
    /// Chunk size [bytes] (default 1 MiB).
    pub chunk_size: u64,
}

impl Default for LogCfg {
    fn default() -> Self {
        Self {
            tf_rate_hz: 100.0,
            zstd: true,
            chunk_size: 1 << 20,
        }
    }
}

fn d_circle() -> String {
    "circle".to_string()
}
fn d_center() -> [f64; 3] {
    ThesisHybridConfig::ur5_circle(0.002).path.center_m.into()
}
fn d_radius() -> f64 {
    ThesisHybridConfig::ur5_circle(0.002).path.radius_m
}

impl Default for PathCfg {
    fn default() -> Self {
        Self {
            kind: d_circle(),
            center_m: d_center(),
            radius_m: d_radius(),
            direction: d_dir(),
            radius_end_m: d_r_end(),
            start_deg: d_start_deg(),
            end_deg: d_end_deg(),
            points: d_points(),
            q_start_rad: None,
            q_end_rad: None,
        }
    }
}

/// The fields of `[controller]`, `[patient]` and `[path]` that reach the session of a
/// controller kind (and `[patient]`'s by patient kind). Any other field set in a scenario is
/// refused for that kind ([`ScenarioError::NotForKind`]): nothing is silently ignored.
#[must_use]
pub fn fields_for(controller_kind: &str, patient: PatientKind) -> [&'static [&'static str]; 3] {
    let controller: &[&str] = match controller_kind {
        "kovacs-stepan" => &["kind", "kp_s_per_kg"],
        "teach-replay" => &[
            "kind",
            "kp_s_per_kg",
            "replay_speed_m_per_s",
            "replay_repeats",
            "servo_omega_rad_per_s",
            "threshold_margin",
        ],
        "moughamir" => &["kind", "max_error_m", "max_force_n", "mass_kg"],
        "singularity-robust" => &[
            "kind",
            "omega_task_rad_per_s",
            "omega_joint_rad_per_s",
            "robust",
        ],
        _ => &[
            "kind",
            "force_law",
            "reference_n",
            "trigger_n",
            "trigger_window",
            "trigger_dwell_s",
            "trigger_hysteresis_n",
            "deadband_m",
            "radial_kp_n_per_m",
            "radial_kd_n_s_per_m",
            "tangential_damping_n_s_per_m",
            "arm_mass_kg",
        ],
    };
    let articulated = patient == PatientKind::Articulated;
    let patient: &[&str] = match controller_kind {
        "kovacs-stepan" => &["kind", "force_n", "until_s", "profile"],
        "teach-replay" => &[
            "kind",
            "force_n",
            "until_s",
            "profile",
            "push_n",
            "push_at_s",
        ],
        "moughamir" => &["kind", "disturbance_n", "disturbance_hz"],
        "singularity-robust" => &["kind"],
        // the articulated arm on the circle has no force scale, ramp or noise of its own
        _ if articulated => &["kind"],
        _ => &["kind", "force_n", "ramp_s", "noise_n", "profile"],
    };
    let path: &[&str] = match controller_kind {
        "kovacs-stepan" => &[],
        "teach-replay" => &["kind"],
        "moughamir" => &[
            "kind",
            "center_m",
            "radius_m",
            "radius_end_m",
            "start_deg",
            "end_deg",
            "points",
        ],
        "singularity-robust" => &["kind", "q_start_rad", "q_end_rad"],
        _ => &["kind", "center_m", "radius_m", "direction"],
    };
    [controller, patient, path]
}

/// The `[arm]` fields a controller kind does not use: the circle's arm aims ahead on the
/// path (`lead_rad`), teaching-in's reaches forward (`reach_m`, `reach_s`).
#[must_use]
pub fn arm_fields_unused_by(controller_kind: &str) -> &'static [&'static str] {
    if controller_kind == "thesis-hybrid" {
        &["reach_m", "reach_s"]
    } else {
        &["lead_rad"]
    }
}

/// Refuse every field set in `raw` (the scenario's own TOML) that its kinds do not use.
fn refuse_unused(raw: &toml::Table, sc: &Scenario, file: &str) -> Result<(), ScenarioError> {
    let kind = sc.controller.kind.as_str();
    let allowed = fields_for(kind, sc.patient.kind);
    for (table, ok) in ["controller", "patient", "path"].iter().zip(allowed) {
        if let Some(toml::Value::Table(t)) = raw.get(*table) {
            if let Some(key) = t.keys().find(|k| !ok.contains(&k.as_str())) {
                return Err(ScenarioError::NotForKind {
                    file: file.to_string(),
                    field: format!("{table}.{key}"),
                    kind: format!(
                        "controller.kind = {kind:?}, patient.kind = {:?}",
                        sc.patient.kind.name()
                    ),
                    accepted: if ok.is_empty() {
                        format!("none: leave [{table}] out")
                    } else {
                        ok.join(", ")
                    },
                });
            }
        }
    }
    // within [arm]: the circle's arm aims ahead on the path, teaching-in's reaches forward
    let not_for_arm = arm_fields_unused_by(kind);
    if let Some(toml::Value::Table(t)) = raw.get("arm") {
        if let Some(key) = t.keys().find(|k| not_for_arm.contains(&k.as_str())) {
            return Err(ScenarioError::NotForKind {
                file: file.to_string(),
                field: format!("arm.{key}"),
                kind: format!("controller.kind = {kind:?}"),
                accepted: "every [arm] field but ".to_string() + &not_for_arm.join(", "),
            });
        }
    }
    // [guard] schedules the Kovács–Stépán gain and nothing else (`guard.enabled = false` is
    // its off switch: the settings stay, to switch it on again with one override)
    if let Some(toml::Value::Table(g)) = raw.get("guard") {
        if kind != "kovacs-stepan" {
            return Err(ScenarioError::NotForKind {
                file: file.to_string(),
                field: g
                    .keys()
                    .next()
                    .map_or_else(|| "guard".to_string(), |k| format!("guard.{k}")),
                kind: format!("controller.kind = {kind:?}"),
                accepted: "[guard] only with controller.kind = \"kovacs-stepan\"".to_string(),
            });
        }
    }
    if raw.contains_key("arm") && sc.patient.kind != PatientKind::Articulated {
        return Err(ScenarioError::NotForKind {
            file: file.to_string(),
            field: "arm".to_string(),
            kind: format!("patient.kind = {:?}", sc.patient.kind.name()),
            accepted: "[arm] only with patient.kind = \"articulated\"".to_string(),
        });
    }
    Ok(())
}
const fn d_r_end() -> f64 {
    0.6
}
const fn d_start_deg() -> f64 {
    -90.0
}
const fn d_end_deg() -> f64 {
    45.0
}
const fn d_points() -> usize {
    1000
}
const fn d_w_task() -> f64 {
    10.0
}
const fn d_w_joint() -> f64 {
    20.0
}
const fn d_true() -> bool {
    true
}
const fn d_replay_speed() -> f64 {
    0.05
}
const fn d_two() -> usize {
    2
}
const fn d_servo() -> f64 {
    30.0
}
const fn d_margin() -> f64 {
    0.5
}
const fn d_push_at() -> f64 {
    1.0
}
const fn d_max_err() -> f64 {
    0.1
}
const fn d_fmax() -> f64 {
    100.0
}
const fn d_md() -> f64 {
    1.0
}
const fn d_dist() -> f64 {
    20.0
}
const fn d_dist_hz() -> f64 {
    3.0
}

fn d_kind() -> String {
    "thesis-hybrid".to_string()
}
fn d_law() -> String {
    "pid".to_string()
}
const fn d_kp_ks() -> f64 {
    0.01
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
const fn d_ramp() -> f64 {
    1.0
}
const fn d_dir() -> f64 {
    1.0
}
fn d_ref() -> f64 {
    TriggerConfig::thesis(0.002).reference_n
}
fn d_trig() -> f64 {
    TriggerConfig::thesis(0.002).threshold_n
}
fn d_db() -> f64 {
    ThesisHybridConfig::ur5_circle(0.002).deadband_m
}
fn d_kp() -> f64 {
    ThesisHybridConfig::ur5_circle(0.002).radial_kp_n_per_m
}
fn d_kd() -> f64 {
    ThesisHybridConfig::ur5_circle(0.002).radial_kd_n_s_per_m
}
fn d_bt() -> f64 {
    ThesisHybridConfig::ur5_circle(0.002).tangential_damping_n_s_per_m
}

pub use crate::error::ScenarioError;

impl Scenario {
    /// Parse and validate TOML text; `file` names it in errors.
    ///
    /// # Errors
    /// [`ScenarioError`].
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let s: Self = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        s.validate(file)?;
        let raw: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        refuse_unused(&raw, &s, file)?;
        Ok(s)
    }

    /// Apply `a.b=value` overrides (value in TOML syntax) to TOML text.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for a malformed override.
    pub fn apply_overrides(
        text: &str,
        sets: &[String],
        file: &str,
    ) -> Result<String, ScenarioError> {
        let mut doc: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        for s in sets {
            let (key, val) = s.split_once('=').ok_or_else(|| ScenarioError::Parse {
                file: "--set".into(),
                message: format!("`{s}`: expected path.to.field=value"),
            })?;
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {val}"))
                .ok()
                .and_then(|t| t.get("v").cloned())
                .unwrap_or_else(|| toml::Value::String(val.to_string()));
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut cur = &mut doc;
            for p in &parts[..parts.len() - 1] {
                cur = cur
                    .entry((*p).to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| ScenarioError::Parse {
                        file: "--set".into(),
                        message: format!("`{key}`: `{p}` is not a table"),
                    })?;
            }
            cur.insert(parts[parts.len() - 1].to_string(), value);
        }
        toml::to_string(&doc).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })
    }

    /// The resolved scenario as TOML: every field its kinds use, with its value (the
    /// others left out, so the text loads again as it is).
    #[must_use]
    pub fn to_toml(&self) -> String {
        let Ok(toml::Value::Table(mut t)) = toml::Value::try_from(self) else {
            return String::new();
        };
        let allowed = fields_for(&self.controller.kind, self.patient.kind);
        for (table, ok) in ["controller", "patient", "path"].iter().zip(allowed) {
            if let Some(toml::Value::Table(sub)) = t.get_mut(*table) {
                sub.retain(|k, _| ok.contains(&k));
            }
        }
        if self.patient.kind != PatientKind::Articulated {
            t.remove("arm");
        } else if let Some(toml::Value::Table(arm)) = t.get_mut("arm") {
            let drop = arm_fields_unused_by(&self.controller.kind);
            arm.retain(|k, _| !drop.contains(&k));
        }
        if self.controller.kind != "kovacs-stepan" {
            t.remove("guard");
        }
        toml::to_string_pretty(&t).unwrap_or_default()
    }

    fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let bad = |field: &'static str, value: String, expected: &'static str| {
            Err(ScenarioError::Invalid {
                file: file.to_string(),
                field,
                value,
                expected,
            })
        };
        let s = &self.session;
        if !(s.duration_s.is_finite() && s.duration_s > 0.0) {
            return bad(
                "session.duration_s",
                s.duration_s.to_string(),
                "a duration > 0 s",
            );
        }
        if !(s.dt_s.is_finite() && s.dt_s > 0.0 && s.dt_s <= 0.01) {
            return bad("session.dt_s", s.dt_s.to_string(), "0 < dt <= 0.01 s");
        }
        let ratio = s.tau_s / s.dt_s;
        if !(ratio.is_finite() && ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
            return bad(
                "session.tau_s",
                s.tau_s.to_string(),
                "a whole multiple of session.dt_s",
            );
        }
        if s.delay_samples > 8 {
            return bad(
                "session.delay_samples",
                s.delay_samples.to_string(),
                "0..=8",
            );
        }
        let sf = &self.safety;
        if let Some(v) = sf.tcp_speed_limit_m_per_s {
            if !(v > 0.0 && v <= 5.0) {
                return bad(
                    "safety.tcp_speed_limit_m_per_s",
                    v.to_string(),
                    "0 < v <= 5 m/s",
                );
            }
        }
        if let Some(v) = sf.workspace_radius_m {
            if !(v > 0.0 && v <= 2.0) {
                return bad("safety.workspace_radius_m", v.to_string(), "0 < r <= 2 m");
            }
        }
        if let Some(v) = sf.min_singularity_measure {
            if !(0.0..1.0).contains(&v) {
                return bad(
                    "safety.min_singularity_measure",
                    v.to_string(),
                    "0 <= γ < 1",
                );
            }
        }
        if s.substeps == 0 || s.substeps > 16 {
            return bad("session.substeps", s.substeps.to_string(), "1..=16");
        }
        if !(s.joint_damping_nm_s_per_rad >= 0.0) {
            return bad(
                "session.joint_damping_nm_s_per_rad",
                s.joint_damping_nm_s_per_rad.to_string(),
                ">= 0",
            );
        }
        let o = &self.orthosis;
        for (f, v) in [
            ("orthosis.s1_n_per_m", o.s1_n_per_m),
            ("orthosis.s2_n_per_m", o.s2_n_per_m),
            ("orthosis.m2_kg", o.m2_kg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, v.to_string(), "a finite value > 0");
            }
        }
        if !(o.d2_n_s_per_m >= 0.0) {
            return bad("orthosis.d2_n_s_per_m", o.d2_n_s_per_m.to_string(), ">= 0");
        }
        if !(self.sensor.range_n > 0.0) || !(self.sensor.noise_n >= 0.0) {
            return bad(
                "sensor.range_n",
                self.sensor.range_n.to_string(),
                "range > 0 N, noise >= 0 N",
            );
        }
        let pth = &self.path;
        match pth.kind.as_str() {
            "circle" => {
                if !(pth.radius_m > 0.0 && pth.radius_m < 0.4) {
                    return bad("path.radius_m", pth.radius_m.to_string(), "0 < r < 0.4 m");
                }
            }
            "recorded" | "joint-line" => {}
            "flexion" => {
                for (f, v) in [
                    ("path.radius_m", pth.radius_m),
                    ("path.radius_end_m", pth.radius_end_m),
                ] {
                    if !(v > 0.0 && v < 1.0) {
                        return bad(f, v.to_string(), "0 < r < 1 m");
                    }
                }
                if !(pth.start_deg.is_finite()
                    && pth.end_deg.is_finite()
                    && pth.end_deg > pth.start_deg)
                {
                    return bad(
                        "path.end_deg",
                        pth.end_deg.to_string(),
                        "finite angles with end_deg > start_deg",
                    );
                }
                if pth.points < 2 || pth.points > 100_000 {
                    return bad("path.points", pth.points.to_string(), "2..=100000");
                }
            }
            other => return bad("path.kind", other.to_string(), "\"circle\" or \"flexion\""),
        }
        if (self.controller.kind == "teach-replay") != (pth.kind == "recorded") {
            return bad(
                "path.kind",
                pth.kind.clone(),
                "\"recorded\" exactly when controller.kind = \"teach-replay\"",
            );
        }
        if (self.controller.kind == "singularity-robust") != (pth.kind == "joint-line") {
            return bad(
                "path.kind",
                pth.kind.clone(),
                "\"joint-line\" exactly when controller.kind = \"singularity-robust\"",
            );
        }
        let moughamir = self.controller.kind == "moughamir";
        if moughamir != (pth.kind == "flexion") {
            return bad(
                "path.kind",
                pth.kind.clone(),
                "\"flexion\" exactly when controller.kind = \"moughamir\"",
            );
        }
        if moughamir {
            let c = &self.controller;
            for (f, v) in [
                ("controller.max_error_m", c.max_error_m),
                ("controller.max_force_n", c.max_force_n),
                ("controller.mass_kg", c.mass_kg),
                ("patient.disturbance_hz", self.patient.disturbance_hz),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(f, v.to_string(), "a finite value > 0");
                }
            }
            if !self.patient.disturbance_n.is_finite() {
                return bad(
                    "patient.disturbance_n",
                    self.patient.disturbance_n.to_string(),
                    "a finite force [N]",
                );
            }
            if self.patient.kind != PatientKind::Moughamir {
                return bad(
                    "patient.kind",
                    format!("{:?}", self.patient.kind),
                    "\"moughamir\" (the subject of eq. 11) with controller.kind = \"moughamir\"",
                );
            }
        }
        if !(self.path.direction == 1.0 || self.path.direction == -1.0) {
            return bad(
                "path.direction",
                self.path.direction.to_string(),
                "+1 or -1",
            );
        }
        let c = &self.controller;
        if !matches!(
            c.kind.as_str(),
            "thesis-hybrid" | "kovacs-stepan" | "moughamir" | "teach-replay" | "singularity-robust"
        ) {
            return bad(
                "controller.kind",
                c.kind.clone(),
                "\"thesis-hybrid\", \"kovacs-stepan\", \"moughamir\", \"teach-replay\" or \"singularity-robust\"",
            );
        }
        if c.kind == "singularity-robust" {
            for (f, v) in [
                ("controller.omega_task_rad_per_s", c.omega_task_rad_per_s),
                ("controller.omega_joint_rad_per_s", c.omega_joint_rad_per_s),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(f, v.to_string(), "a finite value > 0");
                }
            }
            for (f, v) in [
                ("path.q_start_rad", self.path.q_start_rad),
                ("path.q_end_rad", self.path.q_end_rad),
            ] {
                match v {
                    None => return bad(f, "missing".to_string(), "six joint angles [rad]"),
                    Some(q) if q.iter().any(|x| !x.is_finite()) => {
                        return bad(f, format!("{q:?}"), "six finite joint angles [rad]")
                    }
                    _ => {}
                }
            }
        }
        if c.kind == "teach-replay" {
            for (f, v) in [
                ("controller.replay_speed_m_per_s", c.replay_speed_m_per_s),
                ("controller.servo_omega_rad_per_s", c.servo_omega_rad_per_s),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(f, v.to_string(), "a finite value > 0");
                }
            }
            if c.replay_repeats == 0 || c.replay_repeats > 100 {
                return bad(
                    "controller.replay_repeats",
                    c.replay_repeats.to_string(),
                    "1..=100 legs",
                );
            }
            if !(c.threshold_margin >= 0.0 && c.threshold_margin.is_finite()) {
                return bad(
                    "controller.threshold_margin",
                    c.threshold_margin.to_string(),
                    "a finite margin >= 0",
                );
            }
            if !(self.patient.push_n.is_finite() && self.patient.push_at_s >= 0.0) {
                return bad(
                    "patient.push_n",
                    self.patient.push_n.to_string(),
                    "a finite force, push_at_s >= 0",
                );
            }
        }
        if !c.kp_s_per_kg.is_finite() {
            return bad(
                "controller.kp_s_per_kg",
                c.kp_s_per_kg.to_string(),
                "a finite gain [s/kg]",
            );
        }
        if c.force_law != "pid" && c.force_law != "lowpass" {
            return bad(
                "controller.force_law",
                c.force_law.clone(),
                "\"pid\" or \"lowpass\"",
            );
        }
        if !(c.trigger_n >= 0.0) {
            return bad("controller.trigger_n", c.trigger_n.to_string(), ">= 0 N");
        }
        if c.trigger_window == 0 || c.trigger_window > 256 {
            return bad(
                "controller.trigger_window",
                c.trigger_window.to_string(),
                "1..=256 samples",
            );
        }
        if !(c.arm_mass_kg >= 0.0) {
            return bad(
                "controller.arm_mass_kg",
                c.arm_mass_kg.to_string(),
                ">= 0 kg",
            );
        }
        if !(self.log.tf_rate_hz > 0.0) {
            return bad("log.tf_rate_hz", self.log.tf_rate_hz.to_string(), "> 0 Hz");
        }
        if let Some(f) = self.patient.force_n {
            if !f.is_finite() {
                return bad("patient.force_n", f.to_string(), "a finite force");
            }
        }
        if self.patient.kind == PatientKind::Articulated {
            if let Some((field, v, expected)) = self.arm.invalid() {
                return bad(field, v.to_string(), expected);
            }
        }
        if self.guard.enabled {
            if self.controller.kind != "kovacs-stepan" {
                return bad(
                    "guard.enabled",
                    "true".to_string(),
                    "only with controller.kind = \"kovacs-stepan\" (the guard schedules its kp)",
                );
            }
            let g = &self.guard;
            if !(g.margin > 0.0 && g.margin < 1.0) {
                return bad("guard.margin", g.margin.to_string(), "0 < margin < 1");
            }
            if !(g.forgetting > 0.0 && g.forgetting <= 1.0) {
                return bad("guard.forgetting", g.forgetting.to_string(), "0 < λ <= 1");
            }
            if !(g.s_initial_n_per_m.is_finite() && g.s_initial_n_per_m > 0.0) {
                return bad(
                    "guard.s_initial_n_per_m",
                    g.s_initial_n_per_m.to_string(),
                    "a stiffness > 0 N/m",
                );
            }
            if !(g.max_gain_rate.is_finite() && g.max_gain_rate > 0.0) {
                return bad(
                    "guard.max_gain_rate",
                    g.max_gain_rate.to_string(),
                    "> 0 s/kg/s",
                );
            }
        }
        let is_profile = self.patient.kind == PatientKind::Profile;
        match (&self.patient.profile, is_profile) {
            (None, true) => {
                return bad(
                    "patient.profile",
                    "missing".to_string(),
                    "breakpoints [[t_s, force_n], ...] for kind = \"profile\"",
                )
            }
            (Some(p), true) if self.patient.force_profile().is_none() => {
                return bad(
                    "patient.profile",
                    format!("{p:?}"),
                    "1..=32 finite [t_s, force_n] points with non-decreasing times",
                )
            }
            (Some(_), false) => {
                return bad(
                    "patient.profile",
                    format!("kind = {:?}", self.patient.kind),
                    "only with kind = \"profile\"",
                )
            }
            _ => {}
        }
        Ok(())
    }
}
