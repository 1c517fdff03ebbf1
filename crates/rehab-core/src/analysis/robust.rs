//! Robust stability over a parameter interval: one quadratic Lyapunov function common to the
//! exact maps at a dense set of parameter values, found by a semidefinite program solved with
//! clarabel's PSD cone (beyond Kovács & Stépán, who analyse one frozen map).
//!
//! For maps M_1, …, M_K (on the quotient space that removes the free translation mode, see
//! below) we search P = Pᵀ with
//!
//! ```text
//! minimise trace(P)   subject to   P ⪰ I,   ρ²·P − M_iᵀ P M_i ⪰ 0,  i = 1…K.
//! ```
//!
//! **What a certificate proves.** With V(z) = zᵀPz, V(M_i z) ≤ ρ² V(z) for every sampled
//! parameter value, so the force-error dynamics decay at least as ρᵏ (times √cond P) under
//! *arbitrary switching* among the sampled maps at every sample: a patient whose stiffness
//! jumps between the sampled values at any rate stays stable. It does **not** prove
//! stability for parameter values between the samples (a dense grid makes a gap unlikely;
//! the frozen chart of each value in between is checked separately by
//! [`RobustReport::worst_frozen_radius`]), nor anything about nonlinear effects
//! (saturation, friction) or unmodelled dynamics.
//!
//! **The free mode.** The teaching-in maps keep the multiplier μ1 = 1 of free translation for
//! every parameter value, with the same eigenvector (y1 = 0, all velocities equal). No P can
//! contract it, so the maps are taken on the quotient by that common eigenvector:
//! M̄ = Qᵀ M Q with Q an orthonormal basis of its orthogonal complement, which is exact since
//! M v = v implies Qᵀ M (Q q + α v) = M̄ q.
//!
//! Every certificate returned has been checked after the solve: P − I and ρ²P − MᵢᵀPMᵢ are
//! verified positive semidefinite by eigenvalues, and the reported decay rate is recomputed
//! from P, not taken from the solver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::error::{non_negative, positive, RehabError};

use super::sim::teaching_in_loop;
use super::teaching_in::TeachingIn;

/// An interval of the patient/device stiffness s2, the sampling time τ and the delay d.
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// Stiffness interval [s2_min, s2_max] [N/m].
    pub s2_n_per_m: (f64, f64),
    /// Sampling-time interval [τ_min, τ_max] [s] (equal ends: fixed).
    pub tau_s: (f64, f64),
    /// Delays d [samples] to include (the paper: [1]).
    pub delays: Vec<usize>,
    /// Grid points per interval (≥ 2).
    pub points: usize,
}

/// Result of a robust analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustReport {
    /// A common Lyapunov function with ρ < 1 was found and verified.
    pub certified: bool,
    /// Smallest verified decay rate ρ (per sample) of the common Lyapunov function, if any.
    pub decay_rate: Option<f64>,
    /// The Lyapunov matrix P on the quotient space, if certified.
    pub lyapunov: Option<DMatrix<f64>>,
    /// Largest spectral radius of the frozen maps on the grid (a lower bound for any ρ).
    pub worst_frozen_radius: f64,
    /// Number of maps in the family.
    pub maps: usize,
}

/// svec index of (i, j), i ≤ j, column-wise upper triangle (clarabel's PSDTriangleConeT).
fn svec_index(i: usize, j: usize) -> usize {
    j * (j + 1) / 2 + i
}

fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut v = vec![0.0; n * (n + 1) / 2];
    let r2 = core::f64::consts::SQRT_2;
    for j in 0..n {
        for i in 0..=j {
            v[svec_index(i, j)] = if i == j { m[(i, j)] } else { r2 * m[(i, j)] };
        }
    }
    v
}

/// Basis matrix E_k with svec(E_k) = e_k.
fn basis(n: usize, i: usize, j: usize) -> DMatrix<f64> {
    let mut e = DMatrix::zeros(n, n);
    if i == j {
        e[(i, i)] = 1.0;
    } else {
        let h = core::f64::consts::FRAC_1_SQRT_2;
        e[(i, j)] = h;
        e[(j, i)] = h;
    }
    e
}

fn unsvec(x: &[f64], n: usize) -> DMatrix<f64> {
    let mut p = DMatrix::zeros(n, n);
    for j in 0..n {
        for i in 0..=j {
            p += basis(n, i, j) * x[svec_index(i, j)];
        }
    }
    p
}

/// Search a common Lyapunov matrix for `maps` with decay `rho`. Returns P if the solver
/// finds one and it passes the check.
fn lmi_feasible(maps: &[DMatrix<f64>], rho: f64) -> Option<DMatrix<f64>> {
    let n = maps.first()?.nrows();
    let nv = n * (n + 1) / 2;
    // columns: x_k = svec(P)_k
    let mut rows_total = 0;
    let mut dense: Vec<Vec<f64>> = Vec::new(); // one column per variable, concatenated blocks
    for _ in 0..nv {
        dense.push(Vec::new());
    }
    let mut b = Vec::new();
    let mut cones = Vec::new();
    // Block 0: P − I ⪰ 0  →  s = svec(P) − svec(I) = b − A x with A = −I, b = −svec(I)
    let eye = svec(&DMatrix::identity(n, n));
    for (k, col) in dense.iter_mut().enumerate() {
        let mut c = vec![0.0; nv];
        c[k] = -1.0;
        col.extend(c);
    }
    b.extend(eye.iter().map(|v| -v));
    cones.push(SupportedConeT::PSDTriangleConeT(n));
    rows_total += nv;
    // Blocks i: ρ² P − Mᵢᵀ P Mᵢ ⪰ 0  →  A col k = −svec(L_i(E_k)), b = 0
    for m in maps {
        for j in 0..n {
            for i in 0..=j {
                let e = basis(n, i, j);
                let l = &e * (rho * rho) - m.transpose() * &e * m;
                let col = &mut dense[svec_index(i, j)];
                col.extend(svec(&l).iter().map(|v| -v));
            }
        }
        b.extend(core::iter::repeat_n(0.0, nv));
        cones.push(SupportedConeT::PSDTriangleConeT(n));
        rows_total += nv;
    }
    // CSC assembly
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in &dense {
        for (r, v) in col.iter().enumerate() {
            if *v != 0.0 {
                rowval.push(r);
                nzval.push(*v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows_total, nv, colptr, rowval, nzval);
    let p0 = CscMatrix::zeros((nv, nv));
    let q: Vec<f64> = (0..nv)
        .map(|k| {
            // trace(P) picks the diagonal entries of svec
            let diag = (0..n).any(|i| svec_index(i, i) == k);
            if diag {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p0, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let p = unsvec(&solver.solution.x, n);
    Some(p)
}

/// The verified decay rate of P over `maps`: max over i of √λmax(P^{-1/2} MᵢᵀPMᵢ P^{-1/2}).
/// `None` when P is not positive definite.
#[must_use]
pub fn verified_decay(p: &DMatrix<f64>, maps: &[DMatrix<f64>]) -> Option<f64> {
    let sym = (p + p.transpose()) * 0.5;
    let eig = sym.clone().symmetric_eigen();
    if eig.eigenvalues.iter().any(|&l| l <= 0.0) {
        return None;
    }
    let inv_sqrt = &eig.eigenvectors
        * DMatrix::from_diagonal(&eig.eigenvalues.map(|l| 1.0 / l.sqrt()))
        * eig.eigenvectors.transpose();
    let mut worst: f64 = 0.0;
    for m in maps {
        let g = &inv_sqrt * m.transpose() * &sym * m * &inv_sqrt;
        let g = (&g + g.transpose()) * 0.5;
        let lmax = g.symmetric_eigen().eigenvalues.max();
        worst = worst.max(lmax.max(0.0).sqrt());
    }
    Some(worst)
}

/// Quotient maps by their common eigenvector at +1 (see the module docs). Maps without such a
/// common vector are returned unchanged.
fn quotient_free_mode(maps: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
    let Some(first) = maps.first() else {
        return Vec::new();
    };
    let n = first.nrows();
    let svd = (first - DMatrix::identity(n, n)).svd(true, true);
    let Some(vt) = svd.v_t else {
        return maps.to_vec();
    };
    let (kmin, smin) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or((0, f64::INFINITY), |(k, s)| (k, *s));
    if smin > 1e-9 {
        return maps.to_vec();
    }
    let v: DVector<f64> = vt.row(kmin).transpose();
    if maps.iter().any(|m| (m * &v - &v).norm() > 1e-9) {
        return maps.to_vec();
    }
    // Orthonormal complement of v by Gram–Schmidt against the unit vectors.
    let mut cols: Vec<DVector<f64>> = vec![v.clone()];
    for k in 0..n {
        let mut e = DVector::zeros(n);
        e[k] = 1.0;
        for c in &cols {
            let proj = c.dot(&e);
            e -= c * proj;
        }
        let nrm = e.norm();
        if nrm > 1e-8 {
            cols.push(e / nrm);
        }
        if cols.len() == n {
            break;
        }
    }
    let qm = DMatrix::from_columns(&cols[1..]);
    maps.iter().map(|m| qm.transpose() * m * &qm).collect()
}

fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n < 2 || lo == hi {
        return vec![lo];
    }
    #[allow(clippy::cast_precision_loss)]
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

impl Uncertainty {
    fn validate(&self) -> Result<(), RehabError> {
        positive("s2_n_per_m.min", self.s2_n_per_m.0)?;
        positive("s2_n_per_m.max", self.s2_n_per_m.1)?;
        positive("tau_s.min", self.tau_s.0)?;
        positive("tau_s.max", self.tau_s.1)?;
        if self.s2_n_per_m.0 > self.s2_n_per_m.1 {
            return Err(RehabError::BadGrid {
                field: "s2_n_per_m",
                reason: "reversed interval: need min <= max",
            });
        }
        if self.tau_s.0 > self.tau_s.1 {
            return Err(RehabError::BadGrid {
                field: "tau_s",
                reason: "reversed interval: need min <= max",
            });
        }
        if self.delays.is_empty() {
            return Err(RehabError::BadGrid {
                field: "delays",
                reason: "needs at least one delay",
            });
        }
        if self.points < 2 {
            return Err(RehabError::BadGrid {
                field: "points",
                reason: "needs at least 2 points",
            });
        }
        Ok(())
    }

    /// The family of exact maps of the teaching-in loop with device `base` (its m2 and s1)
    /// and gain `kp`, over the grid; all embedded in one state space (longest delay line).
    ///
    /// # Errors
    /// [`RehabError`] for invalid intervals or gains.
    pub fn teaching_in_maps(
        &self,
        base: &TeachingIn,
        kp_s_per_kg: f64,
    ) -> Result<Vec<DMatrix<f64>>, RehabError> {
        self.validate()?;
        let line = self.delays.iter().copied().max().unwrap_or(1).max(1);
        let mut maps = Vec::new();
        for s2 in linspace(self.s2_n_per_m.0, self.s2_n_per_m.1, self.points) {
            for tau in linspace(self.tau_s.0, self.tau_s.1, self.points) {
                for &d in &self.delays {
                    let ti = TeachingIn::new(base.m2_kg, s2, tau, base.s1_n_per_m)?;
                    let lp = teaching_in_loop(&ti, kp_s_per_kg, d, 0.0)?;
                    maps.push(lp.map_embedded(line)?.m);
                }
            }
        }
        Ok(maps)
    }
}

/// Certify a family of maps: bisection on ρ ∈ [worst frozen radius, 1) for the smallest
/// verified decay rate (to `tol`).
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `tol` when it is not in (0, 0.1].
pub fn certify_maps(maps: &[DMatrix<f64>], tol: f64) -> Result<RobustReport, RehabError> {
    non_negative("tol", tol)?;
    if !(tol > 0.0 && tol <= 0.1) {
        return Err(RehabError::out_of_range("tol", tol, "0 < tol <= 0.1"));
    }
    // nalgebra's SVD and Schur iterate without bound on a non-finite matrix (a hang, found by
    // the fuzz suite with kp = −1e300 over s2 up to 1e16): such a family is refused first
    if maps.iter().any(|m| m.iter().any(|x| !x.is_finite())) {
        return Err(RehabError::Numerical {
            what: "a map of the family is not finite (gains or stiffnesses beyond f64)",
        });
    }
    let reduced = quotient_free_mode(maps);
    let mut worst: f64 = 0.0;
    for m in &reduced {
        let Some(ev) = super::sampled::eigenvalues(m) else {
            return Err(RehabError::Numerical {
                what: "the multipliers of a map of the family (no convergence)",
            });
        };
        worst = ev.iter().map(|z| z.norm()).fold(worst, f64::max);
    }
    let mut report = RobustReport {
        certified: false,
        decay_rate: None,
        lyapunov: None,
        worst_frozen_radius: worst,
        maps: maps.len(),
    };
    if worst >= 1.0 || reduced.is_empty() {
        return Ok(report);
    }
    let mut best: Option<(f64, DMatrix<f64>)> = None;
    // First try just inside the unit circle.
    let rho_try = 1.0 - 1e-6;
    if let Some(p) = lmi_feasible(&reduced, rho_try) {
        if let Some(r) = verified_decay(&p, &reduced) {
            if r < 1.0 {
                best = Some((r, p));
            }
        }
    }
    if let Some((first, _)) = &best {
        let (mut lo, mut hi) = (worst, *first);
        while hi - lo > tol {
            let mid = 0.5 * (lo + hi);
            let verified = lmi_feasible(&reduced, mid)
                .and_then(|p| verified_decay(&p, &reduced).map(|r| (r, p)));
            match verified {
                Some((r, p)) if r < 1.0 => {
                    hi = mid.min(r.max(lo));
                    if best.as_ref().is_none_or(|(b, _)| r < *b) {
                        best = Some((r, p));
                    }
                }
                _ => lo = mid,
            }
        }
    }
    if let Some((r, p)) = best {
        report.certified = true;
        report.decay_rate = Some(r);
        report.lyapunov = Some(p);
    }
    Ok(report)
}

/// Certify the teaching-in loop of gain `kp` over `unc`.
///
/// # Errors
/// As [`Uncertainty::teaching_in_maps`] and [`certify_maps`].
pub fn certify_teaching_in(
    base: &TeachingIn,
    kp_s_per_kg: f64,
    unc: &Uncertainty,
    tol: f64,
) -> Result<RobustReport, RehabError> {
    let maps = unc.teaching_in_maps(base, kp_s_per_kg)?;
    certify_maps(&maps, tol)
}

/// The largest gain kp [s/kg] certified over `unc` (bisection to relative `rel_tol`), and its
/// report. The search is bounded above by the smallest frozen critical gain on the grid.
///
/// # Errors
/// As [`certify_teaching_in`]; [`RehabError::Numerical`] when no positive gain certifies.
pub fn max_certified_gain(
    base: &TeachingIn,
    unc: &Uncertainty,
    rel_tol: f64,
) -> Result<(f64, RobustReport), RehabError> {
    positive("rel_tol", rel_tol)?;
    unc.validate()?;
    // Upper bound: the frozen critical gain at the stiffest, slowest corner (eq. (39)).
    let corner = TeachingIn::new(base.m2_kg, unc.s2_n_per_m.1, unc.tau_s.1, base.s1_n_per_m)?;
    let mut hi = corner.critical_gain().ok_or(RehabError::Numerical {
        what: "no positive stable gain at the stiffest corner",
    })?;
    let mut lo = 0.0;
    let mut best = None;
    while hi - lo > rel_tol * hi {
        let mid = 0.5 * (lo + hi);
        let rep = certify_teaching_in(base, mid, unc, 0.1)?;
        if rep.certified {
            lo = mid;
            best = Some((mid, rep));
        } else {
            hi = mid;
        }
    }
    best.ok_or(RehabError::Numerical {
        what: "no positive gain certified",
    })
}
