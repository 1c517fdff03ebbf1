//! Exact sampled-data simulation of a [`SampledLoop`]: piecewise analytic between samples.
//!
//! Over each sample the plant input (ZOH) and the disturbance are constant, so the plant is
//! advanced with the matrix exponential over sub-steps h = τ/M: x ← Φ_h x + Γ_h u + Γ_{w,h} w.
//! This is the exact solution of eqs. (3)–(4) of Kovács & Stépán at every sub-step, with no
//! integrator error; the sub-steps only make the signal between samples visible.

use nalgebra::{DMatrix, DVector};

use crate::control::clock::SampleClock;
use crate::error::{positive, RehabError};

use super::sampled::SampledLoop;

/// A simulated trace. Rows are the sub-step instants, including t = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Time [s].
    pub t_s: Vec<f64>,
    /// Plant outputs y = C x at each instant (units of the plant's outputs).
    pub outputs: Vec<DVector<f64>>,
    /// Plant input held over the interval that starts at each instant.
    pub inputs: Vec<DVector<f64>>,
}

impl Trace {
    /// Output channel `i` as a vector over time.
    #[must_use]
    pub fn output(&self, i: usize) -> Vec<f64> {
        self.outputs.iter().map(|y| y[i]).collect()
    }
}

/// The exact simulator.
#[derive(Debug, Clone)]
pub struct Simulator {
    lp: SampledLoop,
    substeps: usize,
    phi_h: DMatrix<f64>,
    gam_h: DMatrix<f64>,
    gamw_h: DMatrix<f64>,
}

/// The most points a [`Simulator::run`] trace holds (about 300 MB): longer runs are refused
/// before anything is allocated, rather than failing an allocation (which aborts).
pub const MAX_TRACE_POINTS: usize = 2_000_000;

impl Simulator {
    /// Prepare with `substeps ≥ 1` output points per sample.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `substeps` when it is 0.
    pub fn new(lp: SampledLoop, substeps: usize) -> Result<Self, RehabError> {
        if substeps == 0 {
            return Err(RehabError::out_of_range("substeps", 0.0, "an integer >= 1"));
        }
        #[allow(clippy::cast_precision_loss)]
        let h = lp.tau_s / substeps as f64;
        let zoh = lp.plant.discretize(h)?;
        let (phi_h, gam_h, gamw_h) = (zoh.phi, zoh.gamma, zoh.gamma_w);
        Ok(Self {
            lp,
            substeps,
            phi_h,
            gam_h,
            gamw_h,
        })
    }

    /// Run `duration_s` from plant state `x0` (controller and delay line at rest) under the
    /// disturbance `w(t)`, which is sampled at each sample instant and held (ZOH).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `duration_s` (also beyond [`MAX_TRACE_POINTS`]) or
    /// `x0` (wrong length or non-finite).
    pub fn run(
        &self,
        x0: &DVector<f64>,
        duration_s: f64,
        w: &dyn Fn(f64) -> DVector<f64>,
    ) -> Result<Trace, RehabError> {
        positive("duration_s", duration_s)?;
        let plant = &self.lp.plant;
        let ctrl = &self.lp.controller;
        let n = plant.n_states();
        if x0.len() != n {
            return Err(RehabError::SizeMismatch {
                field: "x0",
                got_rows: x0.len(),
                got_cols: 1,
                expected_rows: n,
                expected_cols: 1,
            });
        }
        if x0.iter().any(|v| !v.is_finite()) {
            return Err(RehabError::out_of_range("x0", f64::NAN, "finite entries"));
        }
        let tau = self.lp.tau_s;
        // bounded before anything is allocated (a trace point holds the time and two vectors)
        #[allow(clippy::cast_precision_loss)]
        if (duration_s / tau).ceil() * self.substeps as f64 > MAX_TRACE_POINTS as f64 {
            return Err(RehabError::out_of_range(
                "duration_s",
                duration_s,
                "at most 2 000 000 trace points: ceil(duration_s / tau_s) × substeps ≤ 2e6",
            ));
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let samples = (duration_s / tau).ceil() as usize;
        let m = plant.n_inputs();
        // the clock of the session loop: sub-steps of h = τ/M, a sample every M, d samples of
        // delay (ARCHITECTURE.md's convention, one implementation)
        #[allow(clippy::cast_precision_loss)]
        let h = tau / self.substeps as f64;
        let clock = SampleClock::new(h, tau, self.lp.delay_samples)?;
        let mut line = clock.delay_queue(&DVector::zeros(m));
        let mut x = x0.clone();
        let mut xi = DVector::zeros(ctrl.ac.nrows());
        let cap = samples * self.substeps + 1;
        let mut tr = Trace {
            t_s: Vec::with_capacity(cap),
            outputs: Vec::with_capacity(cap),
            inputs: Vec::with_capacity(cap),
        };
        let mut u = DVector::zeros(m);
        let mut wk = DVector::zeros(0);
        for j in 0..(samples * self.substeps) as u64 {
            if clock.is_sample(j) {
                let t_k = clock.time_s(j);
                let y = &plant.c * &x;
                let c_k = &ctrl.cc * &xi + &ctrl.dc * &y;
                xi = &ctrl.ac * &xi + &ctrl.bc * &y;
                u = line.step(c_k);
                wk = w(t_k);
            }
            tr.t_s.push(clock.time_s(j));
            tr.outputs.push(&plant.c * &x);
            tr.inputs.push(u.clone());
            x = &self.phi_h * &x + &self.gam_h * &u + &self.gamw_h * &wk;
        }
        #[allow(clippy::cast_precision_loss)]
        tr.t_s.push(samples as f64 * tau);
        tr.outputs.push(&plant.c * &x);
        tr.inputs.push(DVector::zeros(m));
        Ok(tr)
    }
}

/// Mean period [s] of an oscillating signal from its upward zero crossings after `t_from_s`
/// (crossings of the signal minus its mean over that window, linearly interpolated). `None`
/// with fewer than three crossings.
#[must_use]
pub fn measure_period(t_s: &[f64], signal: &[f64], t_from_s: f64) -> Option<f64> {
    let start = t_s.iter().position(|&t| t >= t_from_s)?;
    let (t, y) = (&t_s[start..], &signal[start..]);
    #[allow(clippy::cast_precision_loss)]
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let mut crossings = Vec::new();
    for i in 1..y.len() {
        let (a, b) = (y[i - 1] - mean, y[i] - mean);
        if a < 0.0 && b >= 0.0 {
            crossings.push(t[i - 1] + (t[i] - t[i - 1]) * (-a) / (b - a));
        }
    }
    if crossings.len() < 3 {
        return None;
    }
    #[allow(clippy::cast_precision_loss)]
    let periods = (crossings.len() - 1) as f64;
    Some((crossings[crossings.len() - 1] - crossings[0]) / periods)
}

/// The growth per sample of the dominant oscillation in a sampled signal (one value per
/// sample, t_k = k·τ), over `t_from_s` ≤ t < `t_to_s`: the modulus of the dominant root λ of a
/// second-order linear prediction fitted by least squares. The signal is differenced twice
/// first, d_k = y_{k+2} − 2y_{k+1} + y_k, which removes its steady part (a constant force
/// error, the handle's steady drift: the multiplier 1 of the map) and keeps every other mode
/// with its λ; then d_{k+2} = a1·d_{k+1} + a2·d_k, λ the largest root of z² − a1 z − a2.
/// For the teaching-in loop this is the spectral radius ρ of the exact map over its
/// non-trivial multipliers (Kovács & Stépán eq. (17)); `tau_s` only names the sample period
/// the trace is taken at. `None` with fewer than eight samples, or a degenerate fit.
#[must_use]
pub fn measure_growth_per_sample(
    t_s: &[f64],
    signal: &[f64],
    t_from_s: f64,
    t_to_s: f64,
    tau_s: f64,
) -> Option<f64> {
    let _ = tau_s;
    let start = t_s.iter().position(|&t| t >= t_from_s)?;
    let end = t_s.iter().position(|&t| t >= t_to_s).unwrap_or(t_s.len());
    if end < start + 8 {
        return None;
    }
    let y = &signal[start..end];
    let d: Vec<f64> = y.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    // normal equations of [d_{k+1} d_k] [a1 a2]ᵀ = d_{k+2}
    let (mut s11, mut s12, mut s22, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for w in d.windows(3) {
        let (x1, x0, z) = (w[1], w[0], w[2]);
        s11 += x1 * x1;
        s12 += x1 * x0;
        s22 += x0 * x0;
        r1 += x1 * z;
        r2 += x0 * z;
    }
    let det = s11 * s22 - s12 * s12;
    if !(det.abs() > f64::MIN_POSITIVE) {
        return None;
    }
    let a1 = (r1 * s22 - r2 * s12) / det;
    let a2 = (s11 * r2 - s12 * r1) / det;
    let disc = a1 * a1 + 4.0 * a2;
    let rho = if disc < 0.0 {
        (-a2).sqrt()
    } else {
        let sq = disc.sqrt();
        ((a1 + sq) / 2.0).abs().max(((a1 - sq) / 2.0).abs())
    };
    rho.is_finite().then_some(rho)
}

/// Mean of `signal` over t ≥ `t_from_s`.
#[must_use]
pub fn mean_after(t_s: &[f64], signal: &[f64], t_from_s: f64) -> Option<f64> {
    let vals: Vec<f64> = t_s
        .iter()
        .zip(signal)
        .filter(|(t, _)| **t >= t_from_s)
        .map(|(_, v)| *v)
        .collect();
    if vals.is_empty() {
        return None;
    }
    #[allow(clippy::cast_precision_loss)]
    Some(vals.iter().sum::<f64>() / vals.len() as f64)
}

/// The teaching-in loop as a general [`SampledLoop`]: plant [`super::plants::teaching_in`]
/// (or [`super::plants::teaching_in_with_sensor`] with `ms_kg > 0`), the Kovács–Stépán law and
/// `delay_samples` of delay (the paper has 1).
///
/// # Errors
/// As the plant and loop constructors.
pub fn teaching_in_loop(
    ti: &super::teaching_in::TeachingIn,
    kp_s_per_kg: f64,
    delay_samples: usize,
    ms_kg: f64,
) -> Result<SampledLoop, RehabError> {
    let plant = match ti.s1_n_per_m {
        Some(s1) if ms_kg > 0.0 => {
            super::plants::teaching_in_with_sensor(ti.m2_kg, s1, ti.s2_n_per_m, ms_kg)?
        }
        _ => super::plants::teaching_in(ti.m2_kg, ti.stiffness_n_per_m())?,
    };
    SampledLoop::new(
        plant,
        &super::sampled::ControlLaw::KovacsStepan { kp_s_per_kg },
        ti.tau_s,
        delay_samples,
    )
}

/// Simulate the teaching-in case (Kovács & Stépán Figs. 9–10) exactly: the device at rest,
/// the therapist's force `force_n(t)` [N] held per sample. Returns (t [s], force error
/// ΔF = s·(x1 − x2) [N]) at `substeps` points per sample.
///
/// # Errors
/// As [`Simulator::run`], and [`RehabError::OutOfRange`] naming `kp_s_per_kg`.
pub fn simulate_teaching_in(
    ti: &super::teaching_in::TeachingIn,
    kp_s_per_kg: f64,
    force_n: &dyn Fn(f64) -> f64,
    duration_s: f64,
    substeps: usize,
) -> Result<(Vec<f64>, Vec<f64>), RehabError> {
    super::teaching_in::TeachingIn::check_gain(kp_s_per_kg)?;
    let lp = teaching_in_loop(ti, kp_s_per_kg, 1, 0.0)?;
    let sim = Simulator::new(lp, substeps)?;
    let x0 = DVector::zeros(2);
    let tr = sim.run(&x0, duration_s, &|t| DVector::from_element(1, force_n(t)))?;
    let fe = tr.output(0);
    Ok((tr.t_s, fe))
}

/// The exact steady force error ratio ΔF/F0 of the sampled teaching-in loop (d = 1) at the
/// sampling instants, under a constant force F0.
///
/// Eq. (7) of Kovács & Stépán rests on the mean delay 1.5τ (Fig. 5), which neglects the
/// ripple of the force within a sample. The exact value solves the discrete map for a
/// constant-acceleration motion z_k = z* + k·δ with δ = a·τ·(0, 1, 1) along the
/// free-translation eigenvector: (A − I) z* − a·τ·(0, 1, 1)ᵀ = −W·F0, with v* = 0 fixing the
/// free component. The result is negative (the robot resists) and tends to eq. (7) as
/// γ → 0.
///
/// # Errors
/// [`RehabError::Numerical`] when the linear system is singular (e.g. kp = 0: no steady
/// acceleration), and the loop constructors' errors.
pub fn steady_force_error_ratio_exact(
    ti: &super::teaching_in::TeachingIn,
    kp_s_per_kg: f64,
) -> Result<f64, RehabError> {
    let lp = teaching_in_loop(ti, kp_s_per_kg, 1, 0.0)?;
    let map = lp.map()?;
    let a = &map.m;
    let tau = ti.tau_s;
    // unknowns (y1*, y2*, acc)
    let mut sys = DMatrix::zeros(3, 3);
    for r in 0..3 {
        sys[(r, 0)] = a[(r, 0)] - if r == 0 { 1.0 } else { 0.0 };
        sys[(r, 1)] = a[(r, 1)] - if r == 1 { 1.0 } else { 0.0 };
    }
    sys[(1, 2)] = -tau;
    sys[(2, 2)] = -tau;
    let rhs = -(&map.w * DVector::from_element(1, 1.0));
    let sol = sys.lu().solve(&rhs).ok_or(RehabError::Numerical {
        what: "steady state of the teaching-in loop",
    })?;
    Ok(ti.stiffness_n_per_m() * sol[0])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::measure_growth_per_sample;

    /// A decaying and a growing sampled oscillation on a steady part with a drift: the
    /// measured growth is the multiplier's modulus.
    #[test]
    fn growth_per_sample_is_the_dominant_modulus() {
        for rho in [0.7, 0.95, 1.03] {
            let t: Vec<f64> = (0..60).map(|k| f64::from(k) * 0.03).collect();
            let y: Vec<f64> = (0..60)
                .map(|k| {
                    let k = f64::from(k);
                    -0.9 + 0.002 * k + 0.5 * rho_pow(rho, k) * (1.1 * k + 0.3).cos()
                })
                .collect();
            let g = measure_growth_per_sample(&t, &y, 0.0, 10.0, 0.03).unwrap();
            assert!((g - rho).abs() < 1e-9, "{g} vs {rho}");
        }
        // too short a window: nothing to measure
        let t = [0.0, 0.03, 0.06];
        assert!(measure_growth_per_sample(&t, &[1.0, 2.0, 3.0], 0.0, 1.0, 0.03).is_none());
    }

    fn rho_pow(rho: f64, k: f64) -> f64 {
        rho.powf(k)
    }
}
