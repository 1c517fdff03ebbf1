//! The settings a user tunes for each law, the rest being the law's preset. A scenario's
//! `[controller]` and `[path]` hold exactly these types (serde, behind the `serde`
//! feature); each `Default` is the preset it comes from, so every preset is named once:
//!
//! | settings | preset it defaults to |
//! |---|---|
//! | [`ThesisHybridSettings`] | [`ThesisHybridConfig::ur5_circle`] (Blokkum §5.1, table 9.3) with [`TriggerConfig::thesis`] |
//! | [`KovacsStepanSettings`] | the case-study gain kp = 0.01 s/kg (Kovács & Stépán §4) |
//! | [`MoughamirSettings`] | Moughamir et al. §4: M_d = 1 kg, f_max = 100 N, x̃max = 0.1 m (tuning eqs. (9)–(10)) |
//! | [`TeachReplaySettings`] | teaching-in at [`KovacsStepanSettings`]'s kp, replay under [`ServoConfig::ur5`]'s position servo |
//! | [`SingularityPassSettings`] | Sharifi et al.'s regions, [`RegionConfig::ur5`] |
//! | [`CirclePath`] | the thesis circle of [`ThesisHybridConfig::ur5_circle`] |
//! | [`FlexionPath`] | Moughamir et al. §4's sagittal flexion |
//!
//! Field names carry their units; angles in degrees are the papers' (`start_deg`).

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
use nalgebra::Vector3;

use super::assist::{GravityAwareReference, TriggerConfig, TriggerSource};
use super::hybrid::{CirclePath, ForceLaw, HybridLaw, ThesisHybridConfig};
use super::impedance::MoughamirConfig;
use super::servo::ServoConfig;
use crate::error::{finite, non_negative, positive, RehabError};
use crate::safety::singularity::RegionConfig;

#[cfg(feature = "serde")]
use serde::{Deserialize, Serialize};

/// The thesis's two tangential force laws (Blokkum eqs. (5.7) and (5.8)), by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum ForceLawKind {
    /// The PID of eq. (5.7) with [`super::blocks::PidConfig::thesis`]'s gains (`"pid"`).
    #[default]
    Pid,
    /// The low-pass of eq. (5.8), K = 1, τ = 1 s (`"lowpass"`).
    LowPass,
}

/// What a user tunes of [`super::hybrid::ThesisHybrid`] (Blokkum §5.1); everything else is
/// [`ThesisHybridConfig::ur5_circle`]'s.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct ThesisHybridSettings {
    /// The tangential force law (default PID, eq. (5.7)).
    pub force_law: ForceLawKind,
    /// Force reference once triggered [N] (thesis 5).
    pub reference_n: f64,
    /// Trigger threshold [N] (thesis 0.5), ≥ 0.
    pub trigger_n: f64,
    /// Trigger moving-mean window [samples] (thesis 1), 1..=256.
    pub trigger_window: usize,
    /// Trigger dwell [s] (thesis 0), ≥ 0.
    pub trigger_dwell_s: f64,
    /// Trigger hysteresis [N] (thesis 0), ≥ 0.
    pub trigger_hysteresis_n: f64,
    /// Deadband half-width around the circle [m] (thesis 0.005, Fig. 5.7), ≥ 0.
    pub deadband_m: f64,
    /// Radial stiffness [N/m] (2000; negative: error amplification, §2.3.3).
    pub radial_kp_n_per_m: f64,
    /// Radial damping [N·s/m] (80), ≥ 0.
    pub radial_kd_n_s_per_m: f64,
    /// Viscous guide along the tangent [N·s/m] (20), ≥ 0.
    pub tangential_damping_n_s_per_m: f64,
    /// The patient's arm mass the controller models [kg] (0: none; thesis 5.7, §5.2.2), ≥ 0:
    /// the law carries its weight off the path and its moment, and (with
    /// `gravity_reference`) tracks the gravity-aware reference of eq. (5.9).
    pub arm_mass_kg: f64,
    /// With `arm_mass_kg` > 0: the weight's part along the path enters the reference,
    /// F_ref − m g cos θ (eq. (5.9); default true). False: the reference stays F_ref.
    pub gravity_reference: bool,
    /// What the trigger watches (Blokkum §2.3.2): `{ kind = "force" }` (the default, with
    /// `trigger_n`), `{ kind = "time", after_s = … }` or `{ kind = "speed",
    /// threshold_m_per_s = … }`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub trigger_source: TriggerSource,
    /// Which of the thesis's hybrid laws: `{ kind = "jacobian-transpose" }` (the default,
    /// §5.5) or `{ kind = "model-based", omega_rad_per_s = … }` (eqs. (4.45)–(4.48)).
    #[cfg_attr(feature = "serde", serde(default))]
    pub law: HybridLaw,
}

impl Default for ThesisHybridSettings {
    fn default() -> Self {
        // the preset's fields that do not depend on the sample time
        let c = ThesisHybridConfig::ur5_circle(1.0);
        Self {
            force_law: ForceLawKind::Pid,
            reference_n: c.trigger.reference_n,
            trigger_n: c.trigger.threshold_n,
            trigger_window: c.trigger.mean_window,
            trigger_dwell_s: c.trigger.dwell_s,
            trigger_hysteresis_n: c.trigger.hysteresis_n,
            deadband_m: c.deadband_m,
            radial_kp_n_per_m: c.radial_kp_n_per_m,
            radial_kd_n_s_per_m: c.radial_kd_n_s_per_m,
            tangential_damping_n_s_per_m: c.tangential_damping_n_s_per_m,
            arm_mass_kg: 0.0,
            gravity_reference: true,
            trigger_source: TriggerSource::Force,
            law: c.law,
        }
    }
}

impl ThesisHybridSettings {
    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn validate(&self) -> Result<(), RehabError> {
        // the owners' checks, on the config these settings make; the trigger's fields under
        // the names a user gives them
        let cfg = self.config(1.0, CirclePath::default())?;
        cfg.trigger.validate().map_err(|e| match e {
            RehabError::OutOfRange {
                field,
                value,
                expected,
            } => RehabError::OutOfRange {
                field: match field {
                    "threshold_n" => "trigger_n",
                    "mean_window" => "trigger_window",
                    "dwell_s" => "trigger_dwell_s",
                    "hysteresis_n" => "trigger_hysteresis_n",
                    "source.after_s" => "trigger_source.after_s",
                    "source.threshold_m_per_s" => "trigger_source.threshold_m_per_s",
                    other => other,
                },
                value,
                expected,
            },
            other => other,
        })
    }

    /// The controller's whole configuration at sample time `dt_s` on `path`: the preset
    /// [`ThesisHybridConfig::ur5_circle`] with these settings.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn config(&self, dt_s: f64, path: CirclePath) -> Result<ThesisHybridConfig, RehabError> {
        non_negative("arm_mass_kg", self.arm_mass_kg)?;
        if !self.gravity_reference && self.arm_mass_kg == 0.0 {
            return Err(RehabError::out_of_range(
                "gravity_reference",
                0.0,
                "true unless arm_mass_kg > 0 (without an arm there is no gravity to leave out)",
            ));
        }
        let force_law = match self.force_law {
            ForceLawKind::Pid => ForceLaw::thesis_pid(dt_s),
            ForceLawKind::LowPass => ForceLaw::thesis_low_pass(),
        };
        let cfg = ThesisHybridConfig {
            path,
            deadband_m: self.deadband_m,
            radial_kp_n_per_m: self.radial_kp_n_per_m,
            radial_kd_n_s_per_m: self.radial_kd_n_s_per_m,
            tangential_damping_n_s_per_m: self.tangential_damping_n_s_per_m,
            force_law,
            trigger: TriggerConfig {
                threshold_n: self.trigger_n,
                reference_n: self.reference_n,
                mean_window: self.trigger_window,
                dwell_s: self.trigger_dwell_s,
                hysteresis_n: self.trigger_hysteresis_n,
                adapt_max_n: self.trigger_n.max(self.reference_n),
                source: self.trigger_source,
                ..TriggerConfig::thesis(dt_s)
            },
            gravity_ref: if self.arm_mass_kg > 0.0 {
                Some(GravityAwareReference {
                    along_path: self.gravity_reference,
                    ..GravityAwareReference::new(self.arm_mass_kg, 9.81)?
                })
            } else {
                None
            },
            law: self.law,
            ..ThesisHybridConfig::ur5_circle(dt_s)
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

/// What a user tunes of the Kovács–Stépán teaching-in law (eq. (1):
/// u = −kp F, a velocity command; [`super::force::KovacsStepan1`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct KovacsStepanSettings {
    /// The force-feedback gain kp [s/kg] (default 0.01, the case study's).
    pub kp_s_per_kg: f64,
}

impl Default for KovacsStepanSettings {
    fn default() -> Self {
        Self { kp_s_per_kg: 0.01 }
    }
}

impl KovacsStepanSettings {
    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `kp_s_per_kg` (finite).
    pub fn validate(&self) -> Result<(), RehabError> {
        finite("kp_s_per_kg", self.kp_s_per_kg).map(|_| ())
    }
}

/// What a user tunes of Moughamir et al.'s hybrid force/impedance law: the three numbers of
/// the tuning rules (eqs. (9)–(10), [`MoughamirConfig::tuned`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct MoughamirSettings {
    /// x̃max: the position error at which α reaches 0 [m] (default 0.1), > 0.
    pub max_error_m: f64,
    /// f_max of the tuning rule k = f_max/x̃max [N] (default 100), > 0.
    pub max_force_n: f64,
    /// The ideal weight machine's mass M_d [kg] (default 1, the paper's), > 0.
    pub mass_kg: f64,
}

impl Default for MoughamirSettings {
    fn default() -> Self {
        Self {
            max_error_m: 0.1,
            max_force_n: 100.0,
            mass_kg: 1.0,
        }
    }
}

impl MoughamirSettings {
    /// The law's configuration by the tuning rules, with gravity `gravity_m_per_s2`.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `max_error_m`, `max_force_n` or `mass_kg`.
    pub fn config(&self, gravity_m_per_s2: Vector3<f64>) -> Result<MoughamirConfig, RehabError> {
        Ok(MoughamirConfig {
            gravity_m_per_s2,
            ..MoughamirConfig::tuned(self.mass_kg, self.max_force_n, self.max_error_m)?
        })
    }

    /// Check every field.
    ///
    /// # Errors
    /// As [`Self::config`].
    pub fn validate(&self) -> Result<(), RehabError> {
        self.config(Vector3::zeros()).map(|_| ())
    }
}

/// Teaching-in under the Kovács–Stépán law, then the replay of the taught path under a
/// joint position servo (Kovács & Stépán §1), with the taught peak forces plus a margin as
/// the supervisor's thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct TeachReplaySettings {
    /// The teaching-in gain kp [s/kg] (default: [`KovacsStepanSettings`]'s).
    pub kp_s_per_kg: f64,
    /// The replay's largest speed along the path [m/s] (default 0.05), > 0.
    pub replay_speed_m_per_s: f64,
    /// Forward-and-back legs (default 2), 1..=100.
    pub replay_repeats: usize,
    /// Position-servo bandwidth ω [rad/s] (default: [`ServoConfig::ur5`]'s 30), > 0.
    pub servo_omega_rad_per_s: f64,
    /// Margin on the taught peak forces for the thresholds (default 0.5, i.e. +50 %), ≥ 0.
    pub threshold_margin: f64,
}

impl Default for TeachReplaySettings {
    fn default() -> Self {
        Self {
            kp_s_per_kg: KovacsStepanSettings::default().kp_s_per_kg,
            replay_speed_m_per_s: 0.05,
            replay_repeats: 2,
            servo_omega_rad_per_s: ServoConfig::ur5(1.0).position_omega_rad_per_s,
            threshold_margin: 0.5,
        }
    }
}

impl TeachReplaySettings {
    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn validate(&self) -> Result<(), RehabError> {
        finite("kp_s_per_kg", self.kp_s_per_kg)?;
        positive("replay_speed_m_per_s", self.replay_speed_m_per_s)?;
        if self.replay_repeats == 0 || self.replay_repeats > 100 {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "replay_repeats",
                self.replay_repeats as f64,
                "1..=100 legs",
            ));
        }
        positive("servo_omega_rad_per_s", self.servo_omega_rad_per_s)?;
        non_negative("threshold_margin", self.threshold_margin)?;
        Ok(())
    }
}

/// What a user tunes of Sharifi et al.'s singularity-robust task-space law
/// ([`crate::safety::singularity::SingularityRobust`]) on a pass through a singularity.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct SingularityPassSettings {
    /// Task-space natural frequency [rad/s] (default 10), > 0.
    pub omega_task_rad_per_s: f64,
    /// Joint-level natural frequency, in Ω2 [rad/s] (default 20), > 0.
    pub omega_joint_rad_per_s: f64,
    /// The switching on (default true); false: the plain task-space inverse dynamics
    /// (regions so thin that J⁻¹ is used everywhere), for comparison.
    pub robust: bool,
}

impl Default for SingularityPassSettings {
    fn default() -> Self {
        Self {
            omega_task_rad_per_s: 10.0,
            omega_joint_rad_per_s: 20.0,
            robust: true,
        }
    }
}

impl SingularityPassSettings {
    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn validate(&self) -> Result<(), RehabError> {
        positive("omega_task_rad_per_s", self.omega_task_rad_per_s)?;
        positive("omega_joint_rad_per_s", self.omega_joint_rad_per_s)?;
        Ok(())
    }

    /// The regions: [`RegionConfig::ur5`], or so thin that the law is the plain J⁻¹.
    #[must_use]
    pub const fn regions(&self) -> RegionConfig {
        if self.robust {
            RegionConfig::ur5()
        } else {
            RegionConfig {
                alpha: 1e-12,
                beta: 2e-12,
                delta: 0.0,
                ..RegionConfig::ur5()
            }
        }
    }
}

/// Moughamir et al.'s sagittal flexion (§4): N points from `start_deg` to `end_deg` about
/// `center_m` (the shoulder) in the base xz plane, the radius growing linearly from
/// `radius_m` to `radius_end_m` (the shoulder-axis misalignment).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(Serialize, Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct FlexionPath {
    /// The shoulder: centre of the movement [m], base frame.
    pub center_m: Vector3<f64>,
    /// Radius at the start [m] (paper 0.5), 0 < r < 1.
    pub radius_m: f64,
    /// Radius at the end [m] (paper 0.6), 0 < r < 1.
    pub radius_end_m: f64,
    /// Start angle from the horizontal, + up [deg] (paper −90).
    pub start_deg: f64,
    /// End angle [deg] (paper 45), > `start_deg`.
    pub end_deg: f64,
    /// Number of points N (paper 1000), 2..=100 000.
    pub points: usize,
}

impl Default for FlexionPath {
    fn default() -> Self {
        Self {
            center_m: ThesisHybridConfig::ur5_circle(1.0).path.center_m,
            radius_m: 0.5,
            radius_end_m: 0.6,
            start_deg: -90.0,
            end_deg: 45.0,
            points: 1000,
        }
    }
}

impl FlexionPath {
    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn validate(&self) -> Result<(), RehabError> {
        if !super::all_finite(self.center_m.as_slice()) {
            return Err(RehabError::out_of_range("center_m", f64::NAN, "finite"));
        }
        for (f, v) in [
            ("radius_m", self.radius_m),
            ("radius_end_m", self.radius_end_m),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return Err(RehabError::out_of_range(f, v, "0 < r < 1 m"));
            }
        }
        finite("start_deg", self.start_deg)?;
        if !(self.end_deg.is_finite() && self.end_deg > self.start_deg) {
            return Err(RehabError::out_of_range(
                "end_deg",
                self.end_deg,
                "finite, > start_deg",
            ));
        }
        if self.points < 2 || self.points > 100_000 {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "points",
                self.points as f64,
                "2..=100000",
            ));
        }
        Ok(())
    }

    /// The point n of N [m], n = 0..N−1.
    #[must_use]
    pub fn point(&self, n: usize) -> Vector3<f64> {
        let last = self.points.max(2) - 1;
        #[allow(clippy::cast_precision_loss)]
        let f = n.min(last) as f64 / last as f64;
        let th = (self.start_deg + (self.end_deg - self.start_deg) * f).to_radians();
        let l = self.radius_m + (self.radius_end_m - self.radius_m) * f;
        self.center_m + Vector3::new(l * th.cos(), 0.0, l * th.sin())
    }

    /// The N points [m] (built once, before a loop).
    #[cfg(feature = "std")]
    #[must_use]
    pub fn trajectory(&self) -> std::vec::Vec<Vector3<f64>> {
        (0..self.points.max(2)).map(|n| self.point(n)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_presets() {
        let th = ThesisHybridSettings::default();
        let cfg = th
            .config(0.002, ThesisHybridConfig::ur5_circle(0.002).path)
            .unwrap();
        assert_eq!(cfg, ThesisHybridConfig::ur5_circle(0.002));
        assert_eq!(
            TeachReplaySettings::default().kp_s_per_kg,
            KovacsStepanSettings::default().kp_s_per_kg
        );
        assert_eq!(
            SingularityPassSettings::default().regions(),
            RegionConfig::ur5()
        );
        let m = MoughamirSettings::default().config(Vector3::new(0.0, 0.0, -9.81));
        assert_eq!(m.unwrap(), MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap());
    }

    #[test]
    fn bad_settings_name_their_field() {
        let e = ThesisHybridSettings {
            trigger_window: 0,
            ..ThesisHybridSettings::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("trigger_window"), "{e}");
        // a check the trigger owns reaches the settings too (it used to pass the load)
        let e = ThesisHybridSettings {
            trigger_hysteresis_n: 1.0,
            ..ThesisHybridSettings::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("trigger_hysteresis_n"), "{e}");
        let e = FlexionPath {
            end_deg: -100.0,
            ..FlexionPath::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("end_deg"), "{e}");
        let e = TeachReplaySettings {
            servo_omega_rad_per_s: f64::NAN,
            ..TeachReplaySettings::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("servo_omega_rad_per_s"), "{e}");
    }

    #[test]
    fn the_flexion_runs_from_start_to_end() {
        let p = FlexionPath::default();
        let a = p.point(0) - p.center_m;
        let b = p.point(p.points - 1) - p.center_m;
        assert!((a.norm() - 0.5).abs() < 1e-12 && (b.norm() - 0.6).abs() < 1e-12);
        assert!((a.z / a.norm() + 1.0).abs() < 1e-12, "starts straight down");
    }
}
