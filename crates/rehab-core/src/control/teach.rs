//! Teaching-in recorder (Kovács & Stépán §1): while the therapist guides the arm under
//! force control, record the TCP path and the F/T-transducer forces; then replay the path as
//! the therapy path, with the recorded forces (plus a margin) as the safety thresholds that
//! trigger the emergency stop during therapy.
//!
//! The recorder preallocates its capacity in `new`; `record` never allocates and reports
//! [`Status::BufferFull`] once full.

use nalgebra::{SVector, Vector3};

use super::Status;
use crate::error::{non_negative, RehabError};

/// One recorded sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeachSample {
    /// Time [s].
    pub t_s: f64,
    /// TCP position in the base frame [m].
    pub tcp_m: Vector3<f64>,
    /// Wrench at transducer #1 (force [N]; moment [N·m]), sensor frame.
    pub wrench: SVector<f64, 6>,
}

/// The recorder.
#[derive(Debug, Clone)]
pub struct TeachingInRecorder {
    samples: Vec<TeachSample>,
    min_spacing_m: f64,
    peak: SVector<f64, 6>,
}

/// What teaching-in produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TaughtPath {
    /// The path points, spaced at least `min_spacing_m` apart [m].
    pub points: Vec<Vector3<f64>>,
    /// Per-axis force/moment thresholds: recorded peak |·| plus the margin [N; N·m].
    pub thresholds: SVector<f64, 6>,
    /// Threshold on the force norm [N].
    pub force_norm_threshold_n: f64,
}

impl TeachingInRecorder {
    /// Preallocate `capacity` samples; points closer than `min_spacing_m` [m] to the last
    /// kept one are not kept as path points (forces still count).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `capacity` (0) or `min_spacing_m` (< 0).
    pub fn new(capacity: usize, min_spacing_m: f64) -> Result<Self, RehabError> {
        if capacity == 0 {
            return Err(RehabError::out_of_range(
                "capacity",
                0.0,
                "at least 1 sample",
            ));
        }
        non_negative("min_spacing_m", min_spacing_m)?;
        Ok(Self {
            samples: Vec::with_capacity(capacity),
            min_spacing_m,
            peak: SVector::zeros(),
        })
    }

    /// Record one sample (no allocation).
    pub fn record(&mut self, t_s: f64, tcp_m: &Vector3<f64>, wrench: &SVector<f64, 6>) -> Status {
        if !(t_s.is_finite()
            && super::all_finite(tcp_m.as_slice())
            && super::all_finite(wrench.as_slice()))
        {
            return Status::NonFiniteInput;
        }
        for i in 0..6 {
            self.peak[i] = self.peak[i].max(wrench[i].abs());
        }
        let keep = self
            .samples
            .last()
            .is_none_or(|s| (s.tcp_m - tcp_m).norm() >= self.min_spacing_m);
        if !keep {
            return Status::Ok;
        }
        if self.samples.len() == self.samples.capacity() {
            return Status::BufferFull;
        }
        self.samples.push(TeachSample {
            t_s,
            tcp_m: *tcp_m,
            wrench: *wrench,
        });
        Status::Ok
    }

    /// Samples kept so far.
    #[must_use]
    pub fn samples(&self) -> &[TeachSample] {
        &self.samples
    }

    /// Finish: the therapy path and the thresholds, peak × (1 + `margin_fraction`).
    #[must_use]
    pub fn finish(&self, margin_fraction: f64) -> TaughtPath {
        let m = 1.0 + margin_fraction.max(0.0);
        let thresholds = self.peak * m;
        let fnorm = Vector3::new(thresholds[0], thresholds[1], thresholds[2]).norm();
        TaughtPath {
            points: self.samples.iter().map(|s| s.tcp_m).collect(),
            thresholds,
            force_norm_threshold_n: fnorm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_a_path_and_its_thresholds_then_replays_it() {
        let mut r = TeachingInRecorder::new(100, 0.01).unwrap();
        for k in 0..200 {
            let x = f64::from(k) * 0.002;
            let w = SVector::<f64, 6>::from([3.0 * (x * 10.0).sin(), -2.0, 1.0, 0.1, 0.0, -0.2]);
            let s = r.record(x, &Vector3::new(x, 0.0, 0.0), &w);
            assert!(s == Status::Ok || s == Status::BufferFull);
        }
        // spaced at least 1 cm apart: 0.398 m of motion gives about 40 points
        let n = r.samples().len();
        assert!((35..=40).contains(&n), "{n}");
        assert!(r
            .samples()
            .windows(2)
            .all(|w| (w[1].tcp_m - w[0].tcp_m).norm() >= 0.01 - 1e-12));
        let p = r.finish(0.2);
        assert_eq!(p.points.len(), n);
        assert!((p.thresholds[1] - 2.4).abs() < 1e-12 && (p.thresholds[5] - 0.24).abs() < 1e-12);
        assert!(p.thresholds[0] <= 3.0 * 1.2 + 1e-12);
        // the taught path drives the forward-only trajectory of the Moughamir controller
        let mut m = crate::control::impedance::Moughamir::new(
            crate::control::impedance::MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap(),
        )
        .unwrap();
        let o = m.step(
            &p.points,
            &Vector3::new(0.105, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        assert_eq!(o.index, 10);
        // a full recorder says so, and a NaN is refused
        let mut small = TeachingInRecorder::new(2, 0.0).unwrap();
        let w = SVector::zeros();
        assert_eq!(small.record(0.0, &Vector3::zeros(), &w), Status::Ok);
        assert_eq!(small.record(0.1, &Vector3::x(), &w), Status::Ok);
        assert_eq!(
            small.record(0.2, &(Vector3::x() * 2.0), &w),
            Status::BufferFull
        );
        assert_eq!(
            small.record(f64::NAN, &Vector3::zeros(), &w),
            Status::NonFiniteInput
        );
        assert!(TeachingInRecorder::new(0, 0.0).is_err());
    }
}
