//! Scoring (Blokkum §2.6; Moughamir et al. §4): the path split in 10 segments with no points
//! where the robot had to help, Moughamir's mean-α index, force-error statistics and the
//! assistance ratio.

use crate::error::{positive, RehabError};
#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;

/// The path-following score of Blokkum §2.6.
///
/// Each sample gives its position error and whether the robot assisted. The path parameter
/// s ∈ [0, 1) selects one of 10 segments. A segment scores 10·max(0, 1 − ē/e_max), ē its
/// mean error, and 0 if the robot helped anywhere in it; the total is out of 100.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathScore {
    e_max_m: f64,
    sum_err: [f64; 10],
    count: [u32; 10],
    helped: [bool; 10],
}

impl PathScore {
    /// With the error e_max [m] that scores zero.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `e_max_m`.
    pub fn new(e_max_m: f64) -> Result<Self, RehabError> {
        positive("e_max_m", e_max_m)?;
        Ok(Self {
            e_max_m,
            sum_err: [0.0; 10],
            count: [0; 10],
            helped: [false; 10],
        })
    }

    /// Add a sample at path parameter s ∈ [0, 1] with position error [m].
    pub fn add(&mut self, s: f64, error_m: f64, robot_helped: bool) {
        if !(s.is_finite() && error_m.is_finite()) {
            return;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let k = ((s.clamp(0.0, 1.0) * 10.0) as usize).min(9);
        self.sum_err[k] += error_m.abs();
        self.count[k] += 1;
        self.helped[k] |= robot_helped;
    }

    /// Points per segment (segments never visited score 0).
    #[must_use]
    pub fn segments(&self) -> [f64; 10] {
        let mut out = [0.0; 10];
        for k in 0..10 {
            if self.count[k] == 0 || self.helped[k] {
                continue;
            }
            let mean = self.sum_err[k] / f64::from(self.count[k]);
            out[k] = 10.0 * (1.0 - mean / self.e_max_m).max(0.0);
        }
        out
    }

    /// Total out of 100.
    #[must_use]
    pub fn total(&self) -> f64 {
        self.segments().iter().sum()
    }
}

/// Running statistics of a signal: mean, RMS and peak |x|.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stats {
    n: u64,
    sum: f64,
    sum_sq: f64,
    peak: f64,
}

impl Stats {
    /// Add a sample (non-finite samples are ignored).
    pub fn add(&mut self, x: f64) {
        if x.is_finite() {
            self.n += 1;
            self.sum += x;
            self.sum_sq += x * x;
            self.peak = self.peak.max(x.abs());
        }
    }

    /// Number of samples.
    #[must_use]
    pub const fn count(&self) -> u64 {
        self.n
    }

    /// Mean (0 when empty).
    #[must_use]
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            #[allow(clippy::cast_precision_loss)]
            {
                self.sum / self.n as f64
            }
        }
    }

    /// Root mean square.
    #[must_use]
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            #[allow(clippy::cast_precision_loss)]
            {
                (self.sum_sq / self.n as f64).sqrt()
            }
        }
    }

    /// Variance (population).
    #[must_use]
    pub fn variance(&self) -> f64 {
        let m = self.mean();
        (self.rms() * self.rms() - m * m).max(0.0)
    }

    /// Peak |x|.
    #[must_use]
    pub const fn peak(&self) -> f64 {
        self.peak
    }
}

/// The share of the positive work along the path done by the robot:
/// Σ max(0, u_f v) / Σ (max(0, u_f v) + max(0, F_p v)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AssistanceRatio {
    robot_j: f64,
    patient_j: f64,
}

impl AssistanceRatio {
    /// Add a sample: robot force u_f [N], patient force F_p [N], speed along the path v
    /// [m/s], over dt [s].
    pub fn add(&mut self, u_f: f64, f_p: f64, v: f64, dt_s: f64) {
        if u_f.is_finite() && f_p.is_finite() && v.is_finite() && dt_s.is_finite() {
            self.robot_j += (u_f * v).max(0.0) * dt_s;
            self.patient_j += (f_p * v).max(0.0) * dt_s;
        }
    }

    /// Ratio ∈ [0, 1] (0 when no work was done).
    #[must_use]
    pub fn ratio(&self) -> f64 {
        let total = self.robot_j + self.patient_j;
        if total > 0.0 {
            self.robot_j / total
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helped_segments_score_nothing() {
        let mut s = PathScore::new(0.05).unwrap();
        for i in 0..1000 {
            let u = f64::from(i) / 1000.0;
            s.add(u, 0.01, (0.3..0.4).contains(&u));
        }
        let seg = s.segments();
        assert_eq!(seg[3], 0.0);
        assert!((seg[0] - 8.0).abs() < 1e-9);
        assert!((s.total() - 72.0).abs() < 1e-9);
    }

    #[test]
    fn stats_and_ratio() {
        let mut st = Stats::default();
        for x in [1.0, -1.0, 3.0] {
            st.add(x);
        }
        assert!((st.mean() - 1.0).abs() < 1e-12 && st.peak() == 3.0);
        let mut a = AssistanceRatio::default();
        a.add(1.0, 3.0, 0.1, 1.0);
        assert!((a.ratio() - 0.25).abs() < 1e-12);
    }
}
