//! Kovács–Stépán sampled force control for teaching-in (Kovács & Stépán eq. (3)): the robot
//! moves so that the sensed force goes to zero,
//!
//! ```text
//! ẋ1(t) = −kp·F(t_j − τ) + ẋ2(t_j − τ),   t ∈ [t_j, t_j + τ)
//! ```
//!
//! with F = s·(x1 − x2) the force the F/T sensor reads (positive when the TCP is ahead of the
//! handle) and ẋ2 the handle velocity fed through. The command is held by a ZOH and released
//! `delay_samples` samples late (the paper: 1).

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{Matrix3, SVector, Vector3};

use super::blocks::DelayLine;
use super::{all_finite, Status};
use crate::error::{finite, RehabError};

/// One-axis Kovács–Stépán law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KovacsStepan1 {
    kp_s_per_kg: f64,
    line: DelayLine<f64, 8>,
    last: f64,
}

impl KovacsStepan1 {
    /// Gain kp [s/kg] (finite; negative allowed for analysis) and delay d ≤ 8 samples.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `kp_s_per_kg` or `delay_samples`.
    pub fn new(kp_s_per_kg: f64, delay_samples: usize) -> Result<Self, RehabError> {
        finite("kp_s_per_kg", kp_s_per_kg)?;
        Ok(Self {
            kp_s_per_kg,
            line: DelayLine::new(delay_samples, 0.0)?,
            last: 0.0,
        })
    }

    /// One sample: sensed force F [N] and handle velocity ẋ2 [m/s] in; commanded TCP
    /// velocity [m/s] out (to be held until the next sample).
    pub fn step(&mut self, force_n: f64, handle_velocity_m_per_s: f64) -> (f64, Status) {
        if !(force_n.is_finite() && handle_velocity_m_per_s.is_finite()) {
            return (self.last, Status::NonFiniteInput);
        }
        let c = -self.kp_s_per_kg * force_n + handle_velocity_m_per_s;
        self.last = self.line.step(c);
        (self.last, Status::Ok)
    }

    /// Change the gain (bumpless: the command already in the delay line is kept).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `kp_s_per_kg`.
    pub fn set_gain(&mut self, kp_s_per_kg: f64) -> Result<(), RehabError> {
        finite("kp_s_per_kg", kp_s_per_kg)?;
        self.kp_s_per_kg = kp_s_per_kg;
        Ok(())
    }

    /// Current gain [s/kg].
    #[must_use]
    pub const fn gain(&self) -> f64 {
        self.kp_s_per_kg
    }
}

/// The 6-D Kovács–Stépán law on a full wrench: per-axis gains, wrench measured in the sensor
/// frame and rotated into the base frame, twist command in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KovacsStepan6 {
    /// Gains: translational [s/kg] for (x, y, z), rotational [rad/(N·m·s)] for (rx, ry, rz).
    gains: SVector<f64, 6>,
    line: DelayLine<SVector<f64, 6>, 8>,
    last: SVector<f64, 6>,
}

impl KovacsStepan6 {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `gains` (non-finite) or `delay_samples`.
    pub fn new(gains: SVector<f64, 6>, delay_samples: usize) -> Result<Self, RehabError> {
        if !all_finite(gains.as_slice()) {
            return Err(RehabError::out_of_range("gains", f64::NAN, "finite gains"));
        }
        Ok(Self {
            gains,
            line: DelayLine::new(delay_samples, SVector::zeros())?,
            last: SVector::zeros(),
        })
    }

    /// One sample: wrench (force [N]; moment [N·m]) in the sensor frame, the rotation
    /// base_from_sensor, and the handle twist (linear [m/s]; angular [rad/s]) in the base
    /// frame. Returns the commanded TCP twist in the base frame.
    pub fn step(
        &mut self,
        wrench_in_sensor: &SVector<f64, 6>,
        base_from_sensor: &Matrix3<f64>,
        handle_twist_in_base: &SVector<f64, 6>,
    ) -> (SVector<f64, 6>, Status) {
        if !(all_finite(wrench_in_sensor.as_slice())
            && all_finite(base_from_sensor.as_slice())
            && all_finite(handle_twist_in_base.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let f = base_from_sensor
            * Vector3::new(
                wrench_in_sensor[0],
                wrench_in_sensor[1],
                wrench_in_sensor[2],
            );
        let n = base_from_sensor
            * Vector3::new(
                wrench_in_sensor[3],
                wrench_in_sensor[4],
                wrench_in_sensor[5],
            );
        let w = SVector::<f64, 6>::from([f.x, f.y, f.z, n.x, n.y, n.z]);
        let c = -self.gains.component_mul(&w) + handle_twist_in_base;
        self.last = self.line.step(c);
        (self.last, Status::Ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_axis_law_with_one_sample_delay() {
        let mut k = KovacsStepan1::new(0.01, 1).unwrap();
        // first output is the held zero, then −kp F + v of the previous sample
        assert_eq!(k.step(5.0, 0.1).0, 0.0);
        assert!((k.step(3.0, 0.2).0 - (-0.05 + 0.1)).abs() < 1e-15);
        assert!((k.step(0.0, 0.0).0 - (-0.03 + 0.2)).abs() < 1e-15);
        let (v, s) = k.step(f64::NAN, 0.0);
        assert_eq!(s, Status::NonFiniteInput);
        assert!(v.is_finite());
    }

    #[test]
    fn six_axis_rotates_the_wrench() {
        let mut k =
            KovacsStepan6::new(SVector::from([0.01, 0.02, 0.03, 0.1, 0.1, 0.1]), 0).unwrap();
        // sensor rotated 90° about z: sensor x is base y
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let (t, _) = k.step(
            &SVector::from([10.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
            &r,
            &SVector::zeros(),
        );
        assert!((t[1] + 0.2).abs() < 1e-12 && t[0].abs() < 1e-12 && (t[5] + 0.1).abs() < 1e-12);
    }
}
