//! Building blocks: the discrete PID with filtered derivative of Blokkum eqs. (5.1)–(5.4),
//! a first-order low-pass, a deadband, a rate limiter and a delay line of d samples.

use super::Status;
use crate::error::{non_negative, positive, RehabError};
#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;

/// Anti-windup strategy of [`Pid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AntiWindup {
    /// Conditional integration (clamping): the integrator does not move while the output is
    /// saturated and the error would drive it further into saturation.
    Clamping,
    /// Back-calculation with tracking time constant T_t [s]: the integrator is corrected by
    /// (u_sat − u)·dT/(K_p·T_t) (Åström & Hägglund).
    BackCalculation {
        /// Tracking time constant T_t [s] (> 0).
        tt_s: f64,
    },
}

/// Configuration of [`Pid`], in the form of Blokkum eq. (5.1):
/// U = K_p·(U_p + U_i + U_d). serde form: the fields, with `anti_windup = "clamping"` or
/// `"back-calculation"` and then `tt_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(into = "serde_pid::Repr", try_from = "serde_pid::Repr")
)]
pub struct PidConfig {
    /// Proportional gain K_p (output units per error unit).
    pub kp: f64,
    /// Integral time T_i [s]; `f64::INFINITY` for no integral action.
    pub ti_s: f64,
    /// Derivative time T_d [s]; 0 for none.
    pub td_s: f64,
    /// Derivative filter time constant T_f [s] (> 0).
    pub tf_s: f64,
    /// Sample time dT [s] (> 0).
    pub dt_s: f64,
    /// Output lower limit (default −∞).
    pub out_min: f64,
    /// Output upper limit (default +∞).
    pub out_max: f64,
    /// Anti-windup strategy (default clamping).
    pub anti_windup: AntiWindup,
}

#[cfg(feature = "serde")]
mod serde_pid {
    use super::{AntiWindup, PidConfig};

    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum Strategy {
        Clamping,
        BackCalculation,
    }

    /// [`PidConfig`] with the anti-windup flattened: `tt_s` only with back-calculation.
    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Repr {
        kp: f64,
        ti_s: f64,
        td_s: f64,
        tf_s: f64,
        dt_s: f64,
        out_min: f64,
        out_max: f64,
        anti_windup: Strategy,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tt_s: Option<f64>,
    }

    impl From<PidConfig> for Repr {
        fn from(c: PidConfig) -> Self {
            let (anti_windup, tt_s) = match c.anti_windup {
                AntiWindup::Clamping => (Strategy::Clamping, None),
                AntiWindup::BackCalculation { tt_s } => (Strategy::BackCalculation, Some(tt_s)),
            };
            let PidConfig {
                kp,
                ti_s,
                td_s,
                tf_s,
                dt_s,
                out_min,
                out_max,
                ..
            } = c;
            Self {
                kp,
                ti_s,
                td_s,
                tf_s,
                dt_s,
                out_min,
                out_max,
                anti_windup,
                tt_s,
            }
        }
    }

    impl TryFrom<Repr> for PidConfig {
        type Error = &'static str;
        fn try_from(r: Repr) -> Result<Self, Self::Error> {
            let anti_windup = match (r.anti_windup, r.tt_s) {
                (Strategy::Clamping, None) => AntiWindup::Clamping,
                (Strategy::Clamping, Some(_)) => {
                    return Err("`tt_s` applies to anti_windup = \"back-calculation\" only")
                }
                (Strategy::BackCalculation, tt) => AntiWindup::BackCalculation {
                    tt_s: tt.unwrap_or(1.0),
                },
            };
            let Repr {
                kp,
                ti_s,
                td_s,
                tf_s,
                dt_s,
                out_min,
                out_max,
                ..
            } = r;
            Ok(Self {
                kp,
                ti_s,
                td_s,
                tf_s,
                dt_s,
                out_min,
                out_max,
                anti_windup,
            })
        }
    }
}

impl PidConfig {
    /// The thesis's force PID (Blokkum table 9.3: k_p 12, k_i 6, k_d 6, derivative filter
    /// 0.05 s) at period `dt_s`: the one place these gains are written.
    #[must_use]
    pub fn thesis(dt_s: f64) -> Self {
        Self::parallel(12.0, 6.0, 6.0, 0.05, dt_s)
    }

    /// A PID from parallel gains u = k_p e + k_i ∫e + k_d ė (the thesis's table 9.3 form):
    /// T_i = k_p/k_i, T_d = k_d/k_p.
    #[must_use]
    pub fn parallel(kp: f64, ki: f64, kd: f64, tf_s: f64, dt_s: f64) -> Self {
        Self {
            kp,
            ti_s: if ki == 0.0 { f64::INFINITY } else { kp / ki },
            td_s: if kp == 0.0 { 0.0 } else { kd / kp },
            tf_s,
            dt_s,
            out_min: f64::NEG_INFINITY,
            out_max: f64::INFINITY,
            anti_windup: AntiWindup::Clamping,
        }
    }

    /// Validate.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `kp` (not finite), `ti_s` (≤ 0 or NaN), `td_s` (< 0),
    /// `tf_s` (≤ 0), `dt_s` (≤ 0), `out_min`/`out_max` (NaN or min > max) or `tt_s` (≤ 0).
    pub fn validate(&self) -> Result<(), RehabError> {
        if !self.kp.is_finite() {
            return Err(RehabError::out_of_range("kp", self.kp, "a finite gain"));
        }
        if !(self.ti_s > 0.0) {
            return Err(RehabError::out_of_range(
                "ti_s",
                self.ti_s,
                "> 0 s (inf: no integral)",
            ));
        }
        non_negative("td_s", self.td_s)?;
        positive("tf_s", self.tf_s)?;
        positive("dt_s", self.dt_s)?;
        if self.out_min.is_nan() || self.out_max.is_nan() || self.out_min > self.out_max {
            return Err(RehabError::out_of_range(
                "out_min",
                self.out_min,
                "out_min <= out_max, not NaN",
            ));
        }
        if let AntiWindup::BackCalculation { tt_s } = self.anti_windup {
            positive("tt_s", tt_s)?;
        }
        Ok(())
    }
}

/// Discrete PID with a low-pass filtered derivative (Blokkum eqs. (5.1)–(5.4)):
///
/// ```text
/// U(i)   = K_p (U_p(i) + U_i(i) + U_d(i))                        (5.1)
/// U_p(i) = e(i)                                                   (5.2)
/// U_i(i) = U_i(i−1) + dT/T_i · e(i)                               (5.3)
/// U_d(i) = (T_f U_d(i−1) + T_d (e(i) − e(i−1))) / (T_f + dT)      (5.4)
/// ```
///
/// with output limits and anti-windup. Gain changes are bumpless ([`Pid::set_gains`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    cfg: PidConfig,
    ui: f64,
    ud: f64,
    e_prev: f64,
    u_prev: f64,
    started: bool,
}

impl Pid {
    /// Configure.
    ///
    /// # Errors
    /// As [`PidConfig::validate`].
    pub fn new(cfg: PidConfig) -> Result<Self, RehabError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            ui: 0.0,
            ud: 0.0,
            e_prev: 0.0,
            u_prev: 0.0,
            started: false,
        })
    }

    /// The configuration.
    #[must_use]
    pub const fn config(&self) -> &PidConfig {
        &self.cfg
    }

    /// Last output.
    #[must_use]
    pub const fn output(&self) -> f64 {
        self.u_prev
    }

    fn ki_dt(&self) -> f64 {
        if self.cfg.ti_s.is_finite() {
            self.cfg.dt_s / self.cfg.ti_s
        } else {
            0.0
        }
    }

    /// The output as an affine function of the current error, U = α·e + β, before limits.
    /// Used to solve algebraic loops such as Blokkum eq. (5.7) exactly.
    #[must_use]
    pub fn affine(&self) -> (f64, f64) {
        let c = &self.cfg;
        let e_prev = if self.started { self.e_prev } else { 0.0 };
        let g = c.td_s / (c.tf_s + c.dt_s);
        let alpha = c.kp * (1.0 + self.ki_dt() + g);
        let beta = c.kp * (self.ui + c.tf_s * self.ud / (c.tf_s + c.dt_s) - g * e_prev);
        (alpha, beta)
    }

    /// One step with error e [input units]. A non-finite e holds the last output.
    pub fn step(&mut self, e: f64) -> (f64, Status) {
        if !e.is_finite() {
            return (self.u_prev, Status::NonFiniteInput);
        }
        let c = self.cfg;
        let e_prev = if self.started { self.e_prev } else { e };
        let ui_new = self.ui + self.ki_dt() * e;
        let ud_new = (c.tf_s * self.ud + c.td_s * (e - e_prev)) / (c.tf_s + c.dt_s);
        let u_raw = c.kp * (e + ui_new + ud_new);
        let u = u_raw.clamp(c.out_min, c.out_max);
        let saturated = u != u_raw;
        self.ui = match c.anti_windup {
            AntiWindup::Clamping => {
                // hold the integrator when it would push further into the limit
                if saturated && (u_raw - u) * e * c.kp > 0.0 {
                    self.ui
                } else {
                    ui_new
                }
            }
            AntiWindup::BackCalculation { tt_s } => {
                if c.kp == 0.0 {
                    ui_new
                } else {
                    ui_new + (u - u_raw) * c.dt_s / (c.kp * tt_s)
                }
            }
        };
        self.ud = ud_new;
        self.e_prev = e;
        self.started = true;
        self.u_prev = u;
        (
            u,
            if saturated {
                Status::Saturated
            } else {
                Status::Ok
            },
        )
    }

    /// Change gains without a bump: the integral state is rescaled so that the output with
    /// the last error is unchanged, K_p'(e + U_i' + U_d) = K_p(e + U_i + U_d).
    ///
    /// # Errors
    /// As [`PidConfig::validate`]; the controller is unchanged on error.
    pub fn set_gains(&mut self, kp: f64, ti_s: f64, td_s: f64) -> Result<(), RehabError> {
        let mut cfg = self.cfg;
        cfg.kp = kp;
        cfg.ti_s = ti_s;
        cfg.td_s = td_s;
        cfg.validate()?;
        if self.started && kp != 0.0 {
            let u = self.cfg.kp * (self.e_prev + self.ui + self.ud);
            self.ui = u / kp - self.e_prev - self.ud;
        }
        self.cfg = cfg;
        Ok(())
    }

    /// Reset all states to zero.
    pub fn reset(&mut self) {
        self.ui = 0.0;
        self.ud = 0.0;
        self.e_prev = 0.0;
        self.u_prev = 0.0;
        self.started = false;
    }
}

/// First-order low-pass K/(τ s + 1), discretised by backward Euler:
/// y(i) = y(i−1) + dT/(τ + dT)·(K x(i) − y(i−1)) (Blokkum §5.2.1, appendix B.1: K = 1, τ = 1 s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    gain: f64,
    a: f64,
    y: f64,
}

impl LowPass {
    /// Configure with gain K, time constant τ [s] and sample time dT [s].
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `gain`, `tau_s` or `dt_s`.
    pub fn new(gain: f64, tau_s: f64, dt_s: f64) -> Result<Self, RehabError> {
        crate::error::finite("gain", gain)?;
        positive("tau_s", tau_s)?;
        positive("dt_s", dt_s)?;
        Ok(Self {
            gain,
            a: dt_s / (tau_s + dt_s),
            y: 0.0,
        })
    }

    /// One step; a non-finite input holds the output.
    pub fn step(&mut self, x: f64) -> (f64, Status) {
        if !x.is_finite() {
            return (self.y, Status::NonFiniteInput);
        }
        self.y += self.a * (self.gain * x - self.y);
        (self.y, Status::Ok)
    }

    /// Current output.
    #[must_use]
    pub const fn output(&self) -> f64 {
        self.y
    }

    /// Set the state (for bumpless starts).
    pub fn set_output(&mut self, y: f64) {
        if y.is_finite() {
            self.y = y;
        }
    }
}

/// Deadband of half-width w: 0 inside [−w, w], x ∓ w outside (Blokkum Fig. 5.7).
#[must_use]
pub fn deadband(x: f64, w: f64) -> f64 {
    if x > w {
        x - w
    } else if x < -w {
        x + w
    } else {
        0.0
    }
}

/// Limits the rate of change of a signal to `max_rate` [units/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLimiter {
    max_step: f64,
    y: f64,
    started: bool,
}

impl RateLimiter {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `max_rate` or `dt_s`.
    pub fn new(max_rate: f64, dt_s: f64) -> Result<Self, RehabError> {
        positive("max_rate", max_rate)?;
        positive("dt_s", dt_s)?;
        Ok(Self {
            max_step: max_rate * dt_s,
            y: 0.0,
            started: false,
        })
    }

    /// One step: the first sample passes through.
    pub fn step(&mut self, x: f64) -> (f64, Status) {
        if !x.is_finite() {
            return (self.y, Status::NonFiniteInput);
        }
        if !self.started {
            self.y = x;
            self.started = true;
            return (x, Status::Ok);
        }
        let d = (x - self.y).clamp(-self.max_step, self.max_step);
        let limited = d != x - self.y;
        self.y += d;
        (
            self.y,
            if limited {
                Status::Saturated
            } else {
                Status::Ok
            },
        )
    }

    /// Start from `y` (bumpless).
    pub fn reset_to(&mut self, y: f64) {
        self.y = y;
        self.started = true;
    }
}

/// A delay line of d ≤ CAP samples: `step(x)` returns x delayed by d samples (0 before).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DelayLine<T: Copy, const CAP: usize> {
    buf: [T; CAP],
    d: usize,
    head: usize,
}

impl<T: Copy, const CAP: usize> DelayLine<T, CAP> {
    /// A delay of `d` samples, pre-filled with `zero`.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `delay_samples` when d > CAP.
    pub fn new(d: usize, zero: T) -> Result<Self, RehabError> {
        if d > CAP {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "delay_samples",
                d as f64,
                "at most the delay line capacity (8)",
            ));
        }
        Ok(Self {
            buf: [zero; CAP],
            d,
            head: 0,
        })
    }

    /// Delay in samples.
    #[must_use]
    pub const fn delay(&self) -> usize {
        self.d
    }

    /// Push x, pop the value from d samples ago.
    pub fn step(&mut self, x: T) -> T {
        ring_step(&mut self.buf[..self.d], &mut self.head, x)
    }
}

/// The one delay of the sampling convention: `ring` holds the last d commands, `head` the
/// oldest; push `x` in its place and return the oldest (`x` itself when d = 0). Both the
/// fixed [`DelayLine`] and the clock's heap-backed `DelayQueue` step through it.
pub fn ring_step<T>(ring: &mut [T], head: &mut usize, x: T) -> T {
    if ring.is_empty() {
        return x;
    }
    let out = core::mem::replace(&mut ring[*head], x);
    *head = (*head + 1) % ring.len();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_matches_hand_computed_steps() {
        // K_p = 2, T_i = 0.5 s, T_d = 0.1 s, T_f = 0.05 s, dT = 0.01 s
        let mut p = Pid::new(PidConfig {
            kp: 2.0,
            ti_s: 0.5,
            td_s: 0.1,
            tf_s: 0.05,
            dt_s: 0.01,
            out_min: f64::NEG_INFINITY,
            out_max: f64::INFINITY,
            anti_windup: AntiWindup::Clamping,
        })
        .unwrap();
        // i = 0, e = 1: U_i = 0.02, U_d = 0 (no previous error), U = 2·1.02 = 2.04
        let (u, _) = p.step(1.0);
        assert!((u - 2.04).abs() < 1e-12);
        // i = 1, e = 2: U_i = 0.02 + 0.04 = 0.06; U_d = (0.05·0 + 0.1·1)/0.06 = 1.6667
        let (u, _) = p.step(2.0);
        assert!((u - 2.0 * (2.0 + 0.06 + 0.1 / 0.06)).abs() < 1e-12);
    }

    #[test]
    fn pid_affine_predicts_the_step() {
        let mut p = Pid::new(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, 0.01)).unwrap();
        p.step(0.3);
        let (a, b) = p.affine();
        let (u, _) = p.step(0.7);
        assert!((u - (a * 0.7 + b)).abs() < 1e-12);
    }

    #[test]
    fn gain_change_is_bumpless() {
        let mut p = Pid::new(PidConfig::parallel(2.0, 1.0, 0.0, 0.05, 0.01)).unwrap();
        for _ in 0..50 {
            p.step(0.5);
        }
        let before = p.output();
        p.set_gains(8.0, 8.0 / 1.0, 0.0).unwrap();
        let (after, _) = p.step(0.5);
        // only the new integral increment kp'·dT/T_i'·e separates them
        assert!(
            (after - before).abs() < 8.0 * 0.01 / 8.0 * 0.5 + 1e-12,
            "{before} {after}"
        );
    }

    #[test]
    fn anti_windup_clamps_the_integrator() {
        let mut cfg = PidConfig::parallel(1.0, 10.0, 0.0, 0.05, 0.01);
        cfg.out_max = 1.0;
        let mut p = Pid::new(cfg).unwrap();
        for _ in 0..1000 {
            p.step(5.0);
        }
        // after the error reverses, the output leaves the limit at once
        let (u, _) = p.step(-1.0);
        assert!(u < 1.0, "{u}");
        let mut cfg = PidConfig::parallel(1.0, 10.0, 0.0, 0.05, 0.01);
        cfg.out_max = 1.0;
        cfg.anti_windup = AntiWindup::BackCalculation { tt_s: 0.05 };
        let mut p = Pid::new(cfg).unwrap();
        for _ in 0..1000 {
            p.step(5.0);
        }
        let (u, _) = p.step(-1.0);
        assert!(u < 1.0, "{u}");
    }

    #[test]
    fn non_finite_holds_last_output() {
        let mut p = Pid::new(PidConfig::parallel(1.0, 1.0, 0.0, 0.05, 0.01)).unwrap();
        let (u, _) = p.step(1.0);
        let (v, s) = p.step(f64::NAN);
        assert_eq!(u, v);
        assert_eq!(s, Status::NonFiniteInput);
    }

    #[test]
    fn bad_configs_name_the_field() {
        let mut c = PidConfig::parallel(1.0, 1.0, 0.0, 0.05, 0.01);
        c.tf_s = 0.0;
        assert!(matches!(
            Pid::new(c),
            Err(RehabError::OutOfRange { field: "tf_s", .. })
        ));
        let mut c = PidConfig::parallel(1.0, 1.0, 0.0, 0.05, 0.01);
        c.dt_s = -1.0;
        assert!(matches!(
            Pid::new(c),
            Err(RehabError::OutOfRange { field: "dt_s", .. })
        ));
        let mut c = PidConfig::parallel(1.0, 1.0, 0.0, 0.05, 0.01);
        c.kp = f64::NAN;
        assert!(matches!(
            Pid::new(c),
            Err(RehabError::OutOfRange { field: "kp", .. })
        ));
        assert!(matches!(
            LowPass::new(1.0, 0.0, 0.01),
            Err(RehabError::OutOfRange { field: "tau_s", .. })
        ));
        assert!(DelayLine::<f64, 8>::new(9, 0.0).is_err());
    }

    #[test]
    fn blocks_behave() {
        let mut lp = LowPass::new(1.0, 1.0, 0.01).unwrap();
        for _ in 0..1000 {
            lp.step(2.0);
        }
        assert!((lp.output() - 2.0).abs() < 1e-4);
        assert_eq!(deadband(0.5, 1.0), 0.0);
        assert_eq!(deadband(1.5, 1.0), 0.5);
        assert_eq!(deadband(-1.5, 1.0), -0.5);
        let mut rl = RateLimiter::new(1.0, 0.1).unwrap();
        rl.step(0.0);
        assert!((rl.step(5.0).0 - 0.1).abs() < 1e-12);
        let mut d = DelayLine::<f64, 8>::new(2, 0.0).unwrap();
        assert_eq!(d.step(1.0), 0.0);
        assert_eq!(d.step(2.0), 0.0);
        assert_eq!(d.step(3.0), 1.0);
        assert_eq!(d.step(4.0), 2.0);
    }
}
