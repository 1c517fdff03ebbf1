//! Triggered assistance, its anti-chatter fixes, adaptive trigger memory, the gravity-aware
//! force reference and the therapy mode switch (Blokkum §2.3, §5.1.3, §5.2.2, §7).

use super::Status;
use crate::error::{non_negative, positive, RehabError};
#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;

/// What the triggered assistance watches. Blokkum §2.3.2: the assistance "is not triggered
/// until a certain variable is reached. The variable might be time, force, joint velocity or
/// muscle activity"; a patient "able to move faster than a pre-defined speed" may meet the
/// robot as a resistance.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
pub enum TriggerSource {
    /// The patient's force along the path, its moving mean above `threshold_n` (§5.1.3, the
    /// default).
    #[default]
    Force,
    /// Time: the assistance comes `after_s` [s] after the start, whatever the patient does
    /// (the time they are given to start unaided).
    Time {
        /// Delay [s], ≥ 0.
        after_s: f64,
    },
    /// Speed: on while the moving mean of the speed along the path exceeds
    /// `threshold_m_per_s` [m/s] (with a negative `reference_n`, a resistance to a patient who
    /// moves faster than that).
    Speed {
        /// Threshold [m/s], > 0.
        threshold_m_per_s: f64,
    },
}

/// How the trigger decides, against the chatter of a spastic patient near the threshold
/// (Blokkum §7: the reference chatters between 0 and 5 N).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct TriggerConfig {
    /// Trigger threshold on the patient's force along the path [N] (thesis: 0.5 N).
    pub threshold_n: f64,
    /// Force reference once triggered [N] (thesis: 5 N).
    pub reference_n: f64,
    /// Trigger on/off. Off: passive training, the reference is always active.
    pub enabled: bool,
    /// Moving-mean window [samples] (1: the raw force). ≤ 256.
    pub mean_window: usize,
    /// Minimum time in a state before the next switch [s] (0: none).
    pub dwell_s: f64,
    /// Hysteresis [N]: on above `threshold_n`, off below `threshold_n − hysteresis_n`.
    pub hysteresis_n: f64,
    /// Adaptive memory: the threshold rises toward `adapt_fraction` × the largest force the
    /// patient has shown (0: off; thesis §5.1.3 suggests 1.0).
    pub adapt_fraction: f64,
    /// Cap of the adaptive threshold [N].
    pub adapt_max_n: f64,
    /// Sample time [s].
    pub dt_s: f64,
    /// What it watches (§2.3.2; default: the force, the fields above). Time and speed use
    /// `mean_window` and `dwell_s`; `threshold_n`, `hysteresis_n` and the adaptive memory are
    /// the force's.
    #[cfg_attr(feature = "serde", serde(default))]
    pub source: TriggerSource,
}

impl TriggerConfig {
    /// Check every field (what [`Trigger::new`] refuses).
    ///
    /// # Errors
    /// As [`Trigger::new`].
    pub fn validate(&self) -> Result<(), RehabError> {
        crate::error::finite("reference_n", self.reference_n)?;
        #[allow(clippy::cast_precision_loss)]
        if self.mean_window == 0 || self.mean_window > 256 {
            return Err(RehabError::out_of_range(
                "mean_window",
                self.mean_window as f64,
                "1..=256 samples",
            ));
        }
        non_negative("threshold_n", self.threshold_n)?;
        non_negative("dwell_s", self.dwell_s)?;
        non_negative("hysteresis_n", self.hysteresis_n)?;
        if self.hysteresis_n > self.threshold_n {
            return Err(RehabError::out_of_range(
                "hysteresis_n",
                self.hysteresis_n,
                "0 ..= threshold_n",
            ));
        }
        non_negative("adapt_fraction", self.adapt_fraction)?;
        if !(self.adapt_max_n >= self.threshold_n) {
            return Err(RehabError::out_of_range(
                "adapt_max_n",
                self.adapt_max_n,
                ">= threshold_n",
            ));
        }
        positive("dt_s", self.dt_s)?;
        match self.source {
            TriggerSource::Force => {}
            TriggerSource::Time { after_s } => {
                non_negative("source.after_s", after_s)?;
            }
            TriggerSource::Speed { threshold_m_per_s } => {
                positive("source.threshold_m_per_s", threshold_m_per_s)?;
            }
        }
        Ok(())
    }

    /// The thesis's trigger: 0.5 N, 5 N, no chatter fixes.
    #[must_use]
    pub const fn thesis(dt_s: f64) -> Self {
        Self {
            threshold_n: 0.5,
            reference_n: 5.0,
            enabled: true,
            mean_window: 1,
            dwell_s: 0.0,
            hysteresis_n: 0.0,
            adapt_fraction: 0.0,
            adapt_max_n: 5.0,
            dt_s,
            source: TriggerSource::Force,
        }
    }
}

/// Triggered assistance (Blokkum §5.1.3, Fig. 5.8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trigger {
    cfg: TriggerConfig,
    window: [f64; 256],
    idx: usize,
    filled: usize,
    sum: f64,
    active: bool,
    since_switch_s: f64,
    threshold_n: f64,
    peak_n: f64,
    switches: u32,
    /// Time since the start [s] (the time source's clock).
    elapsed_s: f64,
    /// The speed's moving mean (the speed source's).
    speed_window: [f64; 256],
    speed_sum: f64,
}

/// Output of [`Trigger::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerOutput {
    /// Assistance on.
    pub active: bool,
    /// Force reference to track [N] (0 when not triggered).
    pub reference_n: f64,
    /// Current (possibly adapted) threshold [N].
    pub threshold_n: f64,
    /// Force the decision was made on (after the moving mean) [N].
    pub decision_force_n: f64,
    /// Health.
    pub status: Status,
}

impl Trigger {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field: `threshold_n` (< 0), `reference_n`
    /// (not finite), `mean_window` (0 or > 256), `dwell_s` (< 0), `hysteresis_n` (< 0 or
    /// above the threshold), `adapt_fraction` (< 0), `adapt_max_n` (< threshold), `dt_s`
    /// (≤ 0), `source.after_s` (< 0), `source.threshold_m_per_s` (≤ 0).
    pub fn new(cfg: TriggerConfig) -> Result<Self, RehabError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            window: [0.0; 256],
            idx: 0,
            filled: 0,
            sum: 0.0,
            active: !cfg.enabled,
            since_switch_s: f64::INFINITY,
            threshold_n: cfg.threshold_n,
            peak_n: 0.0,
            switches: 0,
            elapsed_s: 0.0,
            speed_window: [0.0; 256],
            speed_sum: 0.0,
        })
    }

    /// Switch the trigger off (passive training) or on, at run time.
    pub fn set_enabled(&mut self, on: bool) {
        self.cfg.enabled = on;
        if !on {
            self.active = true;
        }
    }

    /// Number of on/off switches so far (a chatter measure).
    #[must_use]
    pub const fn switches(&self) -> u32 {
        self.switches
    }

    /// One sample of the patient's force along the path [N] (a speed source sees no speed:
    /// use [`Trigger::step_with_speed`]).
    pub fn step(&mut self, patient_force_n: f64) -> TriggerOutput {
        self.step_with_speed(patient_force_n, f64::NAN)
    }

    /// One sample: the patient's force [N] and the speed [m/s] along the path. A source's
    /// signal that is not finite holds the decision and flags `non-finite-input` (the force
    /// is always read; the speed only by the speed source).
    pub fn step_with_speed(&mut self, patient_force_n: f64, speed_m_per_s: f64) -> TriggerOutput {
        let speed_ok =
            !matches!(self.cfg.source, TriggerSource::Speed { .. }) || speed_m_per_s.is_finite();
        let status = if patient_force_n.is_finite() && speed_ok {
            Status::Ok
        } else {
            Status::NonFiniteInput
        };
        let v = if speed_m_per_s.is_finite() {
            speed_m_per_s
        } else {
            0.0
        };
        let f = if patient_force_n.is_finite() {
            patient_force_n
        } else {
            0.0
        };
        // moving mean over the window
        let w = self.cfg.mean_window;
        self.sum += f - self.window[self.idx];
        self.window[self.idx] = f;
        self.speed_sum += v - self.speed_window[self.idx];
        self.speed_window[self.idx] = v;
        self.idx = (self.idx + 1) % w;
        self.filled = (self.filled + 1).min(w);
        #[allow(clippy::cast_precision_loss)]
        let mean = self.sum / self.filled as f64;
        #[allow(clippy::cast_precision_loss)]
        let mean_speed = self.speed_sum / self.filled as f64;
        self.elapsed_s += self.cfg.dt_s;
        // adaptive memory (thesis §5.1.3)
        if self.cfg.adapt_fraction > 0.0 {
            self.peak_n = self.peak_n.max(mean);
            self.threshold_n = (self.cfg.adapt_fraction * self.peak_n)
                .max(self.cfg.threshold_n)
                .min(self.cfg.adapt_max_n);
        }
        self.since_switch_s += self.cfg.dt_s;
        if self.cfg.enabled && status == Status::Ok {
            let want = match self.cfg.source {
                TriggerSource::Force => {
                    let on_level = self.threshold_n;
                    let off_level = self.threshold_n - self.cfg.hysteresis_n;
                    if self.active {
                        mean >= off_level && mean > 0.0
                    } else {
                        mean > on_level
                    }
                }
                // the elapsed time of this sample's end: on at the first sample ending at or
                // after the delay
                TriggerSource::Time { after_s } => self.elapsed_s >= after_s - 1e-9 * self.cfg.dt_s,
                TriggerSource::Speed { threshold_m_per_s } => mean_speed > threshold_m_per_s,
            };
            if want != self.active && self.since_switch_s >= self.cfg.dwell_s {
                self.active = want;
                self.since_switch_s = 0.0;
                self.switches += 1;
            }
        }
        TriggerOutput {
            active: self.active,
            reference_n: if self.active {
                self.cfg.reference_n
            } else {
                0.0
            },
            threshold_n: self.threshold_n,
            decision_force_n: mean,
            status,
        }
    }
}

/// The gravity-aware force reference along a path (Blokkum eq. (5.9)): gravity on the arm
/// does work F_g = m_arm·g·cos θ along the path, θ the angle between −z and the path tangent.
/// The reference the robot controller tracks is F_ref − F_g, so the patient's share is the
/// same everywhere on the circle. The arm's mass is also what [`super::hybrid::ThesisHybrid`]
/// carries off the path; `along_path = false` keeps that and leaves the reference F_ref (the
/// thesis's circle without eq. (5.9)).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct GravityAwareReference {
    /// Arm mass m_arm [kg] (thesis: 6.5 % of 88 kg = 5.7 kg).
    pub arm_mass_kg: f64,
    /// Gravity magnitude g [m/s²].
    pub g_m_per_s2: f64,
    /// The weight's part along the path enters the reference (eq. (5.9), default true).
    #[cfg_attr(feature = "serde", serde(default = "yes"))]
    pub along_path: bool,
}

/// `true`, for serde's defaults.
#[cfg(feature = "serde")]
const fn yes() -> bool {
    true
}

impl GravityAwareReference {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `arm_mass_kg` (< 0) or `g_m_per_s2` (< 0).
    pub fn new(arm_mass_kg: f64, g_m_per_s2: f64) -> Result<Self, RehabError> {
        non_negative("arm_mass_kg", arm_mass_kg)?;
        non_negative("g_m_per_s2", g_m_per_s2)?;
        Ok(Self {
            arm_mass_kg,
            g_m_per_s2,
            along_path: true,
        })
    }

    /// F_g [N] for a unit path tangent (base frame, z up): m g cos θ = m g (t · (−z)).
    #[must_use]
    pub fn gravity_along_path(&self, tangent: &nalgebra::Vector3<f64>) -> f64 {
        let n = tangent.norm();
        if !(n > 0.0) || !n.is_finite() {
            return 0.0;
        }
        self.arm_mass_kg * self.g_m_per_s2 * (-tangent.z / n)
    }

    /// The reference to track: F_ref − F_g [N].
    #[must_use]
    pub fn reference(&self, f_ref_n: f64, tangent: &nalgebra::Vector3<f64>) -> f64 {
        f_ref_n - self.gravity_along_path(tangent)
    }
}

/// Therapy modes (Blokkum §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Mode {
    /// Passive: the robot moves the arm; no trigger.
    Passive,
    /// Active-assisted: triggered assistance toward the force reference.
    ActiveAssisted,
    /// Challenge/resistive: the robot resists so that the total force is the reference.
    Resistive,
    /// Error amplification: the position gain is negated (§2.3.3).
    ErrorAmplification,
    /// Counterbalance: the robot only cancels the arm's weight.
    Counterbalance,
}

impl Mode {
    /// Name for logs.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Passive => "passive",
            Self::ActiveAssisted => "active-assisted",
            Self::Resistive => "resistive",
            Self::ErrorAmplification => "error-amplification",
            Self::Counterbalance => "counterbalance",
        }
    }
}

/// A mode change, ready for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeEvent {
    /// Time of the switch [s].
    pub t_s: f64,
    /// Previous mode.
    pub from: Mode,
    /// New mode.
    pub to: Mode,
}

/// The settings a mode implies for the hybrid controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSettings {
    /// Trigger enabled.
    pub trigger: bool,
    /// Sign of the position gain (+1, or −1 for error amplification).
    pub position_gain_sign: f64,
    /// Scale of the path force reference (0 in counterbalance).
    pub reference_scale: f64,
    /// Arm weight compensation on.
    pub counterbalance: bool,
}

/// One mode switch over all therapy modes, bumpless: the reference scale ramps over
/// `ramp_s` seconds after a change, and every change is an event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSwitch {
    mode: Mode,
    ramp_s: f64,
    scale_from: f64,
    t_since_s: f64,
}

impl Mode {
    /// The settings of a mode.
    #[must_use]
    pub const fn settings(self) -> ModeSettings {
        match self {
            Self::Passive => ModeSettings {
                trigger: false,
                position_gain_sign: 1.0,
                reference_scale: 1.0,
                counterbalance: true,
            },
            Self::ActiveAssisted | Self::Resistive => ModeSettings {
                trigger: true,
                position_gain_sign: 1.0,
                reference_scale: 1.0,
                counterbalance: false,
            },
            Self::ErrorAmplification => ModeSettings {
                trigger: true,
                position_gain_sign: -1.0,
                reference_scale: 1.0,
                counterbalance: false,
            },
            Self::Counterbalance => ModeSettings {
                trigger: true,
                position_gain_sign: 1.0,
                reference_scale: 0.0,
                counterbalance: true,
            },
        }
    }
}

impl ModeSwitch {
    /// Start in `mode`, ramping references over `ramp_s` [s] at each change.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `ramp_s` (< 0).
    pub fn new(mode: Mode, ramp_s: f64) -> Result<Self, RehabError> {
        non_negative("ramp_s", ramp_s)?;
        Ok(Self {
            mode,
            ramp_s,
            scale_from: mode.settings().reference_scale,
            t_since_s: f64::INFINITY,
        })
    }

    /// Current mode.
    #[must_use]
    pub const fn mode(&self) -> Mode {
        self.mode
    }

    /// Request a mode at time `t_s`; returns the event when it changed.
    pub fn set(&mut self, mode: Mode, t_s: f64) -> Option<ModeEvent> {
        if mode == self.mode {
            return None;
        }
        let ev = ModeEvent {
            t_s,
            from: self.mode,
            to: mode,
        };
        self.scale_from = self.reference_scale();
        self.mode = mode;
        self.t_since_s = 0.0;
        Some(ev)
    }

    /// Advance by `dt_s` and give the settings with the ramped reference scale.
    pub fn step(&mut self, dt_s: f64) -> ModeSettings {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.t_since_s += dt_s;
        }
        let mut s = self.mode.settings();
        s.reference_scale = self.reference_scale();
        s
    }

    fn reference_scale(&self) -> f64 {
        let target = self.mode.settings().reference_scale;
        if self.ramp_s == 0.0 || self.t_since_s >= self.ramp_s {
            target
        } else {
            let f = self.t_since_s / self.ramp_s;
            self.scale_from + (target - self.scale_from) * f
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trigger_below_threshold_never_assists() {
        let mut t = Trigger::new(TriggerConfig::thesis(0.01)).unwrap();
        for _ in 0..1000 {
            let o = t.step(0.4);
            assert!(!o.active && o.reference_n == 0.0);
        }
        assert!(t.step(0.6).active);
    }

    /// Blokkum §2.3.2's time trigger: on `after_s` after the start, whatever the force.
    #[test]
    fn a_time_trigger_comes_after_its_delay_whatever_the_force() {
        let dt = 0.002;
        let mut t = Trigger::new(TriggerConfig {
            source: TriggerSource::Time { after_s: 1.0 },
            ..TriggerConfig::thesis(dt)
        })
        .unwrap();
        let on = (1..=1000)
            .find(|_| t.step(0.0).active)
            .map(|k| f64::from(k) * dt)
            .unwrap();
        assert!((on - 1.0).abs() < 1e-12, "{on}");
        // and stays on: a force below the threshold does not switch it off
        assert!((0..100).all(|_| t.step(0.0).active));
        assert_eq!(t.switches(), 1);
    }

    /// Its speed trigger: on while the mean speed along the path is above the threshold,
    /// off below it, with the dwell; a speed that is not finite holds and is flagged.
    #[test]
    fn a_speed_trigger_follows_the_mean_speed() {
        let dt = 0.002;
        let mut t = Trigger::new(TriggerConfig {
            source: TriggerSource::Speed {
                threshold_m_per_s: 0.1,
            },
            reference_n: -5.0,
            mean_window: 10,
            dwell_s: 0.1,
            ..TriggerConfig::thesis(dt)
        })
        .unwrap();
        // a strong force does not trigger it: only the speed does
        assert!((0..100).all(|_| !t.step_with_speed(9.0, 0.05).active));
        // the mean of 10 samples (six at 0.05 m/s left) passes 0.1 m/s at the 4th sample at
        // 0.2 m/s: (6·0.05 + 4·0.2)/10 = 0.11
        let on = (1..=100)
            .find(|_| t.step_with_speed(0.0, 0.2).active)
            .unwrap();
        assert_eq!(on, 4);
        let o = t.step_with_speed(0.0, 0.2);
        assert!(o.active && o.reference_n == -5.0);
        // slower again: the mean is below 0.1 m/s within a few samples, but it switches off only
        // once the dwell of 0.1 s (50 samples) since switching on has passed
        let off = (1..=200)
            .find(|_| !t.step_with_speed(0.0, 0.0).active)
            .unwrap();
        assert!((49..=50).contains(&off), "{off}");
        let o = t.step_with_speed(0.0, f64::NAN);
        assert_eq!(o.status, Status::NonFiniteInput);
        // without a speed (the force-only step) it is flagged, never triggered
        assert_eq!(t.step(1.0).status, Status::NonFiniteInput);
    }

    #[test]
    fn trigger_sources_are_refused_by_their_field_names() {
        for (source, field) in [
            (TriggerSource::Time { after_s: -1.0 }, "source.after_s"),
            (
                TriggerSource::Speed {
                    threshold_m_per_s: 0.0,
                },
                "source.threshold_m_per_s",
            ),
        ] {
            let e = Trigger::new(TriggerConfig {
                source,
                ..TriggerConfig::thesis(0.01)
            })
            .unwrap_err();
            assert!(e.to_string().contains(field), "{e}");
        }
    }

    #[test]
    fn a_negative_or_non_finite_threshold_is_refused_by_its_own_name() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let cfg = TriggerConfig {
                threshold_n: bad,
                ..TriggerConfig::thesis(0.01)
            };
            let e = Trigger::new(cfg).unwrap_err();
            assert!(e.to_string().contains("threshold_n"), "{e}");
            assert!(!e.to_string().contains("hysteresis_n"), "{e}");
        }
    }

    #[test]
    fn trigger_off_is_passive() {
        let mut c = TriggerConfig::thesis(0.01);
        c.enabled = false;
        let mut t = Trigger::new(c).unwrap();
        assert!(t.step(0.0).active);
    }

    #[test]
    fn gravity_reference_sign() {
        let g = GravityAwareReference::new(5.7, 9.81).unwrap();
        // moving down: gravity helps by m g, the robot tracks 5 − 55.9 N
        let down = nalgebra::Vector3::new(0.0, 0.0, -1.0);
        assert!((g.gravity_along_path(&down) - 5.7 * 9.81).abs() < 1e-12);
        assert!((g.reference(5.0, &nalgebra::Vector3::new(1.0, 0.0, 0.0)) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn mode_switch_ramps_and_reports() {
        let mut m = ModeSwitch::new(Mode::ActiveAssisted, 1.0).unwrap();
        let ev = m.set(Mode::Counterbalance, 3.0).unwrap();
        assert_eq!(ev.from, Mode::ActiveAssisted);
        let s = m.step(0.5);
        assert!((s.reference_scale - 0.5).abs() < 1e-12);
        let s = m.step(0.6);
        assert_eq!(s.reference_scale, 0.0);
        assert!(m.set(Mode::Counterbalance, 4.0).is_none());
    }
}
