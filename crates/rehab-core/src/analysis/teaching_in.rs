//! The teaching-in loop of Kovács & Stépán in closed form.
//!
//! Model (Kovács & Stépán, Fig. 3 and eqs. (3)–(4)): the TCP x1 of a velocity-commanded robot
//! pulls the handle mass m2 (at x2) through the F/T sensor (stiffness s1) in series with the
//! compliant safety relaxer (s2). The sampled law, with a zero-order hold and one sample of
//! delay, is
//!
//! ```text
//! ẋ1(t) = −kp·s·(x1 − x2)(t_j − τ) + ẋ2(t_j − τ),   t ∈ [t_j, t_j + τ)        eq. (3)
//! m2·ẍ2 = s·(x1 − x2) + F(t)                                                 eq. (4)
//! ```
//!
//! where `s` is the stiffness between TCP and handle. The paper takes s ≈ s2 because
//! s1 ≈ 3000·s2; when `s1` is given we use the exact series stiffness
//! s_e = s1·s2/(s1 + s2) (eq. (38)), so the sensed force is s_e·(x1 − x2).

use nalgebra::{Complex, Matrix3};

use crate::error::{finite, positive, RehabError};

/// Type of the bifurcation on a stability boundary (Kovács & Stépán §5.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Bifurcation {
    /// Fold (saddle-node): a real multiplier crosses +1. Boundary a2 = 0.
    Fold,
    /// Flip (period doubling): a real multiplier crosses −1. Boundary a0 = 0.
    Flip,
    /// Neimark–Sacker (secondary Hopf): a complex pair crosses the unit circle. Boundary
    /// a1 = 0 where eq. (29) holds.
    NeimarkSacker,
}

impl Bifurcation {
    /// Lower-case name as used in JSON and chart labels.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Fold => "fold",
            Self::Flip => "flip",
            Self::NeimarkSacker => "neimark-sacker",
        }
    }
}

/// The boundary of the stable domain nearest to a point (γ, p), measured along p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestBoundary {
    /// Which coefficient vanishes there: 0, 1 or 2 for a0, a1, a2 (eq. (27)).
    pub coefficient: usize,
    /// The bifurcation on that boundary.
    pub kind: Bifurcation,
    /// The value of p on the boundary at the same γ (dimensionless).
    pub p_boundary: f64,
    /// Signed distance p − p_boundary (dimensionless).
    pub distance: f64,
}

/// Coefficients a2, a1, a0 of the Möbius-transformed polynomial (Kovács & Stépán eq. (26)).
/// Stable if and only if all three are positive (Routh–Hurwitz / Jury, eq. (27)).
#[must_use]
pub fn jury_coefficients(gamma: f64, p: f64) -> [f64; 3] {
    let (s, c) = libm::sincos(gamma);
    [3.0 - 3.0 * c + p * s, 2.0 * (c - p * s), 1.0 + c + p * s]
}

/// Coefficients b2, b1, b0 of the quadratic factor of the characteristic polynomial
/// (Kovács & Stépán eq. (23)): μ² + (1 − 2cos γ) μ + 1 − cos γ + p sin γ.
#[must_use]
pub fn characteristic_coefficients(gamma: f64, p: f64) -> [f64; 3] {
    let (s, c) = libm::sincos(gamma);
    [1.0, 1.0 - 2.0 * c, 1.0 - c + p * s]
}

/// The multipliers μ2,3 in closed form (Kovács & Stépán eq. (28)); μ1 = 1 is left out.
#[must_use]
pub fn multipliers_23(gamma: f64, p: f64) -> [Complex<f64>; 2] {
    let [_, b1, b0] = characteristic_coefficients(gamma, p);
    let disc = b1 * b1 - 4.0 * b0;
    let re = -0.5 * b1;
    if disc >= 0.0 {
        let r = 0.5 * disc.sqrt();
        [Complex::new(re + r, 0.0), Complex::new(re - r, 0.0)]
    } else {
        let im = 0.5 * (-disc).sqrt();
        [Complex::new(re, im), Complex::new(re, -im)]
    }
}

/// Spectral radius max |μ2,3| in closed form (Kovács & Stépán §5.3).
#[must_use]
pub fn spectral_radius_23(gamma: f64, p: f64) -> f64 {
    let [_, b1, b0] = characteristic_coefficients(gamma, p);
    let disc = b1 * b1 - 4.0 * b0;
    if disc >= 0.0 {
        0.5 * (b1.abs() + disc.sqrt())
    } else {
        // complex pair: |μ|² = μ μ̄ = b0
        b0.sqrt()
    }
}

/// The largest of the two roots of μ² + b1 μ + b0 (eq. (23)): its modulus and its argument
/// in [0, π] [rad].
#[must_use]
pub fn dominant_multiplier(b1: f64, b0: f64) -> (f64, f64) {
    let disc = b1 * b1 - 4.0 * b0;
    if disc < 0.0 {
        (b0.sqrt(), (-disc).sqrt().atan2(-b1))
    } else {
        let r = disc.sqrt();
        let (m1, m2) = (0.5 * (-b1 + r), 0.5 * (-b1 - r));
        let m = if m1.abs() >= m2.abs() { m1 } else { m2 };
        (m.abs(), if m >= 0.0 { 0.0 } else { core::f64::consts::PI })
    }
}

/// The modulus of the larger root of μ² + b1 μ + b0 (eq. (23)), bit for bit
/// [`dominant_multiplier`]'s, without a branch: √b0 for a complex pair (b1² < 4b0), else
/// (|b1| + √(b1² − 4b0))/2. One square root of the selected radicand, then a select, so a
/// row of chart cells vectorises; NaN in gives NaN out.
#[must_use]
#[inline]
pub fn dominant_modulus(b1: f64, b0: f64) -> f64 {
    let disc = b1 * b1 - 4.0 * b0;
    let complex = disc < 0.0;
    let root = if complex { b0 } else { disc }.abs().sqrt();
    if complex {
        root
    } else {
        0.5 * (b1.abs() + root)
    }
}

/// [`dominant_modulus`] on four cells at once: the same operations in the same order, so
/// each lane is bit for bit the scalar's (packed square roots: SSE2 on any x86-64, AVX
/// where the build targets it).
#[inline]
fn dominant_modulus_x4(b1: wide::f64x4, b0: wide::f64x4) -> wide::f64x4 {
    use wide::f64x4;
    let disc = b1 * b1 - f64x4::splat(4.0) * b0;
    let complex = disc.simd_lt(f64x4::ZERO);
    let root = complex.select(b0, disc).abs().sqrt();
    complex.select(root, f64x4::splat(0.5) * (b1.abs() + root))
}

#[inline]
fn lanes(x: &[f64]) -> wide::f64x4 {
    wide::f64x4::new([x[0], x[1], x[2], x[3]])
}

/// One row of the closed-form chart at a fixed p along γ (Kovács & Stépán eq. (23)):
/// `out[i]` = [`dominant_modulus`]`(b1[i], one_minus_cos[i] + p·sin[i])`, bit for bit, with
/// b1 = 1 − 2cos γᵢ, 1 − cos γᵢ and sin γᵢ precomputed per γ (structure of arrays), four
/// cells per packed square root. Slices of unequal length are cut to the shortest.
pub fn dominant_modulus_row_gamma(
    b1: &[f64],
    one_minus_cos: &[f64],
    sin: &[f64],
    p: f64,
    out: &mut [f64],
) {
    let n = out
        .len()
        .min(b1.len())
        .min(one_minus_cos.len())
        .min(sin.len());
    let pv = wide::f64x4::splat(p);
    let mut o = out[..n].chunks_exact_mut(4);
    let mut b = b1[..n].chunks_exact(4);
    let mut c = one_minus_cos[..n].chunks_exact(4);
    let mut s = sin[..n].chunks_exact(4);
    for (((o, b), c), s) in (&mut o).zip(&mut b).zip(&mut c).zip(&mut s) {
        let r = dominant_modulus_x4(lanes(b), lanes(c) + pv * lanes(s));
        o.copy_from_slice(r.as_array());
    }
    let rest = o.into_remainder().iter_mut().zip(b.remainder());
    for ((o, b), (c, s)) in rest.zip(c.remainder().iter().zip(s.remainder())) {
        *o = dominant_modulus(*b, c + p * s);
    }
}

/// One row of the closed-form chart at a fixed γ along p (eq. (23)): `out[i]` =
/// [`dominant_modulus`]`(b1, one_minus_cos + p[i]·sin)`, bit for bit, four cells per packed
/// square root. Slices of unequal length are cut to the shorter.
pub fn dominant_modulus_row_p(b1: f64, one_minus_cos: f64, sin: f64, p: &[f64], out: &mut [f64]) {
    use wide::f64x4;
    let n = out.len().min(p.len());
    let (b1v, cv, sv) = (
        f64x4::splat(b1),
        f64x4::splat(one_minus_cos),
        f64x4::splat(sin),
    );
    let mut o = out[..n].chunks_exact_mut(4);
    let mut pc = p[..n].chunks_exact(4);
    for (o, pc) in (&mut o).zip(&mut pc) {
        let r = dominant_modulus_x4(b1v, cv + lanes(pc) * sv);
        o.copy_from_slice(r.as_array());
    }
    for (o, p) in o.into_remainder().iter_mut().zip(pc.remainder()) {
        *o = dominant_modulus(b1, one_minus_cos + p * sin);
    }
}

/// Stability in closed form: all of a0, a1, a2 > 0 (Kovács & Stépán eq. (27)).
#[must_use]
pub fn is_stable_closed_form(gamma: f64, p: f64) -> bool {
    jury_coefficients(gamma, p).iter().all(|&a| a > 0.0)
}

/// The three boundary curves p(γ) of eq. (27): index 0 for a0 = 0, 1 for a1 = 0, 2 for a2 = 0.
#[must_use]
pub fn boundary_p(gamma: f64) -> [f64; 3] {
    let (s, c) = libm::sincos(gamma);
    [-(1.0 + c) / s, c / s, (-3.0 + 3.0 * c) / s]
}

/// True where the a1 = 0 boundary carries a Neimark–Sacker bifurcation (eq. (29)):
/// p > (4cos²γ − 3)/(4 sin γ), i.e. the multipliers are a complex pair.
#[must_use]
pub fn ns_condition(gamma: f64, p: f64) -> bool {
    let (s, c) = libm::sincos(gamma);
    p > (4.0 * c * c - 3.0) / (4.0 * s)
}

/// The eigenvalues of a 3×3 map by a bounded Schur iteration (10 000 sweeps at most);
/// `None` for a non-finite map or without convergence (nalgebra's own `complex_eigenvalues`
/// iterates without bound).
#[must_use]
pub fn map_eigenvalues(m: &Matrix3<f64>) -> Option<[Complex<f64>; 3]> {
    if m.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let ev = nalgebra::linalg::Schur::try_new(*m, f64::EPSILON, 10_000)?.complex_eigenvalues();
    Some([ev[0], ev[1], ev[2]])
}

/// The dimensionless Neimark–Sacker frequency ω at γ (Kovács & Stépán eqs. (32)–(33)):
/// β = √((1 + 2cos γ)/(3 − 2cos γ)), ω = π − 2 atan β. `None` where 1 + 2cos γ < 0, i.e.
/// where no NS boundary exists.
#[must_use]
pub fn ns_omega(gamma: f64) -> Option<f64> {
    let c = libm::cos(gamma);
    let num = 1.0 + 2.0 * c;
    if num < 0.0 {
        return None;
    }
    let beta = (num / (3.0 - 2.0 * c)).sqrt();
    Some(core::f64::consts::PI - 2.0 * beta.atan())
}

/// The nearest stability boundary at fixed γ, measured along p, with its bifurcation type
/// (Kovács & Stépán §5.1). Only the boundaries that border the stable domain at that γ count.
#[must_use]
pub fn nearest_boundary(gamma: f64, p: f64) -> Option<NearestBoundary> {
    let curves = boundary_p(gamma);
    // At a given γ ∈ (0, π), the stable interval in p is (max(p_a0, p_a2), p_a1).
    let (lower_idx, lower) = if curves[0] > curves[2] {
        (0, curves[0])
    } else {
        (2, curves[2])
    };
    let upper = curves[1];
    if !(lower.is_finite() && upper.is_finite()) || lower >= upper {
        return None;
    }
    let kind_of = |idx: usize| match idx {
        0 => Bifurcation::Flip,
        2 => Bifurcation::Fold,
        _ => Bifurcation::NeimarkSacker,
    };
    let (idx, pb) = if (p - upper).abs() <= (p - lower).abs() {
        (1, upper)
    } else {
        (lower_idx, lower)
    };
    Some(NearestBoundary {
        coefficient: idx,
        kind: kind_of(idx),
        p_boundary: pb,
        distance: p - pb,
    })
}

/// The deadbeat point of fastest settling, ρ = 0 (Kovács & Stépán eq. (36)): the (γ, p)
/// where b1 = b0 = 0, i.e. cos γ = 1/2 and p = −(1 − cos γ)/sin γ. Returns (π/3, −1/√3).
#[must_use]
pub fn deadbeat_point() -> (f64, f64) {
    let gamma = libm::acos(0.5);
    let (s, c) = libm::sincos(gamma);
    (gamma, -(1.0 - c) / s)
}

/// The teaching-in device with its physical parameters (Kovács & Stépán §2.2, case study (37)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeachingIn {
    /// Handle mass m2 [kg].
    pub m2_kg: f64,
    /// Stiffness of the compliant safety relaxer s2 [N/m].
    pub s2_n_per_m: f64,
    /// Sampling time τ [s] (one sample of delay, ZOH).
    pub tau_s: f64,
    /// Stiffness of the F/T sensor s1 [N/m]; `None` for the paper's rigid-sensor limit.
    pub s1_n_per_m: Option<f64>,
}

impl TeachingIn {
    /// Validate and build.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `m2_kg`, `s2_n_per_m`, `tau_s` or `s1_n_per_m` when a
    /// value is not finite and strictly positive, and `s2_n_per_m` or `tau_s` when a derived
    /// figure (ωn, γ, the stiffness limit, the critical gain, the NS frequency) would not be
    /// finite.
    pub fn new(
        m2_kg: f64,
        s2_n_per_m: f64,
        tau_s: f64,
        s1_n_per_m: Option<f64>,
    ) -> Result<Self, RehabError> {
        positive("m2_kg", m2_kg)?;
        positive("s2_n_per_m", s2_n_per_m)?;
        positive("tau_s", tau_s)?;
        if let Some(s1) = s1_n_per_m {
            positive("s1_n_per_m", s1)?;
        }
        let ti = Self {
            m2_kg,
            s2_n_per_m,
            tau_s,
            s1_n_per_m,
        };
        // the derived figures must be representable too: ωn, γ and the stiffness limit
        let wn = ti.omega_n();
        if !(wn.is_finite() && wn > 0.0) {
            return Err(RehabError::out_of_range(
                "s2_n_per_m",
                s2_n_per_m,
                "a stiffness with ωn = √(s/m2) finite and > 0 (s and m2 far from 1e±300)",
            ));
        }
        let g = ti.gamma();
        if !(g.is_finite() && g > 0.0 && ti.stiffness_limit_n_per_m().is_finite()) {
            return Err(RehabError::out_of_range(
                "tau_s",
                tau_s,
                "a period with γ = ωn·τ finite and > 0 and m2·π²/(4τ²) finite",
            ));
        }
        let fin = |v: Option<f64>| v.is_none_or(f64::is_finite);
        if !(fin(ti.critical_gain()) && fin(ti.ns_frequency_hz())) {
            return Err(RehabError::out_of_range(
                "s2_n_per_m",
                s2_n_per_m,
                "a stiffness whose critical gain ωn/(s·tan γ) and NS frequency are finite",
            ));
        }
        Ok(ti)
    }

    /// The case study of Kovács & Stépán eq. (37): s1 = 3.7e6 N/m, s2 = 1200 N/m, m2 = 3 kg,
    /// τ = 0.03 s. `with_s1 = false` uses the paper's s ≈ s2 approximation.
    #[must_use]
    pub const fn case_study(with_s1: bool) -> Self {
        Self {
            m2_kg: 3.0,
            s2_n_per_m: 1200.0,
            tau_s: 0.03,
            s1_n_per_m: if with_s1 { Some(3.7e6) } else { None },
        }
    }

    /// Stiffness between TCP and handle [N/m]: s2, or s1·s2/(s1 + s2) with a finite sensor
    /// (Kovács & Stépán eq. (38)).
    #[must_use]
    pub fn stiffness_n_per_m(&self) -> f64 {
        match self.s1_n_per_m {
            Some(s1) => s1 * self.s2_n_per_m / (s1 + self.s2_n_per_m),
            None => self.s2_n_per_m,
        }
    }

    /// Natural angular frequency ωn = √(s/m2) [rad/s] (eq. (5)).
    #[must_use]
    pub fn omega_n(&self) -> f64 {
        (self.stiffness_n_per_m() / self.m2_kg).sqrt()
    }

    /// Dimensionless sampling time γ = ωn·τ (eq. (22)).
    #[must_use]
    pub fn gamma(&self) -> f64 {
        self.omega_n() * self.tau_s
    }

    /// Dimensionless gain p = kp·s/ωn (eq. (22)); kp in [s/kg].
    #[must_use]
    pub fn p(&self, kp_s_per_kg: f64) -> f64 {
        kp_s_per_kg * self.stiffness_n_per_m() / self.omega_n()
    }

    /// The gain kp [s/kg] for a dimensionless p (inverse of eq. (22)).
    #[must_use]
    pub fn kp_from_p(&self, p: f64) -> f64 {
        p * self.omega_n() / self.stiffness_n_per_m()
    }

    /// The exact 3×3 discrete map A of Kovács & Stépán eq. (17), state
    /// z = (x1 − x2 [m], ẋ2 [m/s], v [m/s]) at the sampling instants (eq. (15)).
    #[must_use]
    pub fn map(&self, kp_s_per_kg: f64) -> Matrix3<f64> {
        let w = self.omega_n();
        let (s, c) = libm::sincos(w * self.tau_s);
        Matrix3::new(
            c,
            -s / w,
            s / w,
            w * s,
            c,
            1.0 - c,
            -kp_s_per_kg * self.stiffness_n_per_m(),
            1.0,
            0.0,
        )
    }

    /// All three multipliers [μ1 = 1, μ2, μ3] in closed form (eqs. (23), (28)).
    #[must_use]
    pub fn multipliers(&self, kp_s_per_kg: f64) -> [Complex<f64>; 3] {
        let [m2, m3] = multipliers_23(self.gamma(), self.p(kp_s_per_kg));
        [Complex::new(1.0, 0.0), m2, m3]
    }

    /// The eigenvalues of the map A (eq. (17)) computed numerically (real Schur form), for
    /// checking the closed form.
    #[must_use]
    pub fn map_eigenvalues(&self, kp_s_per_kg: f64) -> [Complex<f64>; 3] {
        map_eigenvalues(&self.map(kp_s_per_kg)).unwrap_or([Complex::new(f64::NAN, f64::NAN); 3])
    }

    /// Spectral radius max |μ2,3| (§5.3); the free-translation multiplier μ1 = 1 is left out.
    #[must_use]
    pub fn spectral_radius(&self, kp_s_per_kg: f64) -> f64 {
        spectral_radius_23(self.gamma(), self.p(kp_s_per_kg))
    }

    /// Stable: |μ2,3| < 1, i.e. a0, a1, a2 > 0 (eq. (27)).
    #[must_use]
    pub fn is_stable(&self, kp_s_per_kg: f64) -> bool {
        is_stable_closed_form(self.gamma(), self.p(kp_s_per_kg))
    }

    /// The stiffness limit m2·π²/(4τ²) [N/m] (eq. (38)): above it no positive gain is stable.
    #[must_use]
    pub fn stiffness_limit_n_per_m(&self) -> f64 {
        let pi = core::f64::consts::PI;
        self.m2_kg * pi * pi / (4.0 * self.tau_s * self.tau_s)
    }

    /// The critical gain kp_crit = ωn/(s·tan γ) [s/kg] (eq. (39)), on the Neimark–Sacker
    /// boundary a1 = 0. `None` when γ ≥ π/2 (s above the stiffness limit): then no positive
    /// gain is stable.
    #[must_use]
    pub fn critical_gain(&self) -> Option<f64> {
        let g = self.gamma();
        if g >= core::f64::consts::FRAC_PI_2 {
            return None;
        }
        Some(self.omega_n() / (self.stiffness_n_per_m() * libm::tan(g)))
    }

    /// Force-error ratio |ΔF/F0| = 3τ/(2·kp·m2 + 3τ) under a constant force F0 (eq. (7)).
    #[must_use]
    pub fn force_error_ratio(&self, kp_s_per_kg: f64) -> f64 {
        3.0 * self.tau_s / (2.0 * kp_s_per_kg * self.m2_kg + 3.0 * self.tau_s)
    }

    /// Dimensionless Neimark–Sacker frequency ω at this γ (eqs. (32)–(33)).
    #[must_use]
    pub fn ns_omega(&self) -> Option<f64> {
        ns_omega(self.gamma())
    }

    /// Neimark–Sacker vibration frequency f = ω/(2πτ) [Hz] (§5.2, eq. (41)).
    #[must_use]
    pub fn ns_frequency_hz(&self) -> Option<f64> {
        self.ns_omega()
            .map(|w| w / (2.0 * core::f64::consts::PI * self.tau_s))
    }

    /// The nearest stability boundary to the point of gain `kp` (§5.1).
    #[must_use]
    pub fn bifurcation(&self, kp_s_per_kg: f64) -> Option<NearestBoundary> {
        nearest_boundary(self.gamma(), self.p(kp_s_per_kg))
    }

    /// Validate a gain: finite (negative gains are allowed for analysis, cf. §5.1).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `kp_s_per_kg`.
    pub fn check_gain(kp_s_per_kg: f64) -> Result<f64, RehabError> {
        finite("kp_s_per_kg", kp_s_per_kg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_study_gamma_is_0_6() {
        let t = TeachingIn::case_study(false);
        assert!((t.omega_n() - 20.0).abs() < 1e-12);
        assert!((t.gamma() - 0.6).abs() < 1e-12);
    }

    #[test]
    fn bad_input_names_field() {
        let e = TeachingIn::new(0.0, 1200.0, 0.03, None).unwrap_err();
        assert!(matches!(e, RehabError::OutOfRange { field: "m2_kg", .. }));
        let e = TeachingIn::new(3.0, 1200.0, f64::NAN, None).unwrap_err();
        assert!(matches!(e, RehabError::OutOfRange { field: "tau_s", .. }));
        let e = TeachingIn::new(3.0, -1.0, 0.03, None).unwrap_err();
        assert!(matches!(
            e,
            RehabError::OutOfRange {
                field: "s2_n_per_m",
                ..
            }
        ));
        let e = TeachingIn::new(3.0, 1.0, 0.03, Some(f64::INFINITY)).unwrap_err();
        assert!(matches!(
            e,
            RehabError::OutOfRange {
                field: "s1_n_per_m",
                ..
            }
        ));
    }

    #[test]
    fn nearest_boundary_above_kp_crit_is_ns() {
        let t = TeachingIn::case_study(false);
        let kc = t.critical_gain().unwrap();
        let b = t.bifurcation(1.01 * kc).unwrap();
        assert_eq!(b.kind, Bifurcation::NeimarkSacker);
        assert!(b.distance > 0.0);
        let b = t.bifurcation(-0.5 * kc).unwrap();
        assert_ne!(b.kind, Bifurcation::NeimarkSacker);
    }
}
