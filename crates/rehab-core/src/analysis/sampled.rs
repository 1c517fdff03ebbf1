//! Exact discrete maps of any linear sampled loop: a continuous plant in feedback through a
//! zero-order hold (ZOH) and d ≥ 0 whole samples of delay, with a discrete controller.
//!
//! This generalises the hand derivation of Kovács & Stépán §4.1 (eqs. (8)–(17)) from one
//! plant and one law to any pair. Between samples the plant input is constant, so the plant
//! is propagated exactly by
//!
//! ```text
//! x_{k+1} = Φ x_k + Γ u_k + Γ_w w_k,    Φ = e^{Aτ},  Γ = ∫₀^τ e^{As} ds B
//! ```
//!
//! with Φ and Γ read off one matrix exponential of the augmented matrix (Van Loan 1978,
//! "Computing integrals involving the matrix exponential"):
//! `exp([[A, B], [0, 0]]·τ) = [[Φ, Γ], [0, I]]`. No small-step integrator is involved.
//!
//! The clock conventions are those of eq. (3): the output is sampled at t_k, the controller
//! computes c_k, and the plant sees u_k = c_{k−d} during [t_k, t_{k+1}). Kovács & Stépán have
//! d = 1. The closed-loop state is
//! `X_k = (x_k, ξ_k, c_{k−1}, …, c_{k−d})` (plant, controller, delay line, newest first).

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{finite, positive, RehabError};

/// A linear time-invariant continuous plant ẋ = A x + B u + E w, y = C x.
///
/// Units are those of the plant's states; the ready-made plants in
/// [`crate::analysis::plants`] state theirs.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousPlant {
    /// State matrix A (n×n) [1/s].
    pub a: DMatrix<f64>,
    /// Input matrix B (n×m): the input held by the ZOH.
    pub b: DMatrix<f64>,
    /// Output matrix C (q×n): what the controller samples.
    pub c: DMatrix<f64>,
    /// Disturbance matrix E (n×r): external forces (e.g. the therapist's F(t)), held
    /// piecewise constant over a sample in simulation. May have zero columns.
    pub e: DMatrix<f64>,
    /// Names of the states, for reports (same length as n).
    pub state_names: Vec<String>,
    /// How many multipliers at +1 the loop has by construction, whatever the gains: the free
    /// rigid-body translation of a velocity-commanded device (μ1 = 1 of Kovács & Stépán
    /// eq. (23)). They are left out of the spectral radius and the stability verdict.
    pub free_modes: usize,
}

impl ContinuousPlant {
    /// Validate sizes and finiteness.
    ///
    /// # Errors
    /// [`RehabError::SizeMismatch`] naming `b`, `c` or `e` when the sizes do not fit A, and
    /// [`RehabError::OutOfRange`] for a non-finite entry.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        e: DMatrix<f64>,
    ) -> Result<Self, RehabError> {
        let n = a.nrows();
        check_size("a", &a, n, n)?;
        check_size("b", &b, n, b.ncols())?;
        check_size("c", &c, c.nrows(), n)?;
        check_size("e", &e, n, e.ncols())?;
        for (name, m) in [("a", &a), ("b", &b), ("c", &c), ("e", &e)] {
            if let Some(v) = m.iter().find(|v| !v.is_finite()) {
                return Err(RehabError::out_of_range(name, *v, "finite matrix entries"));
            }
        }
        let state_names = (0..n).map(|i| format!("x{i}")).collect();
        Ok(Self {
            a,
            b,
            c,
            e,
            state_names,
            free_modes: 0,
        })
    }

    /// Number of states n.
    #[must_use]
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs m.
    #[must_use]
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of sampled outputs q.
    #[must_use]
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Exact ZOH discretisation over `tau_s` (Van Loan).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] when `tau_s` is not finite and > 0.
    pub fn discretize(&self, tau_s: f64) -> Result<Zoh, RehabError> {
        positive("tau_s", tau_s)?;
        let n = self.n_states();
        let m = self.n_inputs();
        let r = self.e.ncols();
        let mut aug = DMatrix::zeros(n + m + r, n + m + r);
        aug.view_mut((0, 0), (n, n)).copy_from(&(&self.a * tau_s));
        aug.view_mut((0, n), (n, m)).copy_from(&(&self.b * tau_s));
        aug.view_mut((0, n + m), (n, r))
            .copy_from(&(&self.e * tau_s));
        let ex = aug.exp();
        let phi = ex.view((0, 0), (n, n)).into_owned();
        let gamma = ex.view((0, n), (n, m)).into_owned();
        let gamma_w = ex.view((0, n + m), (n, r)).into_owned();
        if phi.iter().chain(gamma.iter()).any(|v| !v.is_finite()) {
            return Err(RehabError::Numerical {
                what: "matrix exponential of the plant",
            });
        }
        Ok(Zoh {
            phi,
            gamma,
            gamma_w,
        })
    }
}

/// The exact zero-order-hold discretisation of a plant over one interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Zoh {
    /// Φ = e^{Aτ}.
    pub phi: DMatrix<f64>,
    /// Γ = ∫₀^τ e^{As} ds B.
    pub gamma: DMatrix<f64>,
    /// Γ_w = ∫₀^τ e^{As} ds E.
    pub gamma_w: DMatrix<f64>,
}

fn check_size(
    field: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
) -> Result<(), RehabError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(RehabError::SizeMismatch {
            field,
            got_rows: m.nrows(),
            got_cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
        })
    }
}

/// A discrete controller ξ_{k+1} = A_c ξ_k + B_c y_k, c_k = C_c ξ_k + D_c y_k, where y_k is
/// the sampled plant output and c_k the command (before the delay line).
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteController {
    /// A_c (nc×nc).
    pub ac: DMatrix<f64>,
    /// B_c (nc×q).
    pub bc: DMatrix<f64>,
    /// C_c (m×nc).
    pub cc: DMatrix<f64>,
    /// D_c (m×q).
    pub dc: DMatrix<f64>,
}

/// The ready-made discrete control laws. SISO laws act on output `output` and drive input
/// `input` of the plant with negative feedback toward a zero reference (c = −K·y).
#[derive(Debug, Clone, PartialEq)]
pub enum ControlLaw {
    /// c_k = −kp·y_k.
    P {
        /// Proportional gain (plant units).
        kp: f64,
    },
    /// Parallel PI with a forward-Euler integrator: c_k = −(kp·y_k + ki·τ·Σ_{i<k} y_i).
    Pi {
        /// Proportional gain.
        kp: f64,
        /// Integral gain [1/s].
        ki: f64,
    },
    /// PID with a low-pass filtered derivative, the discrete form of Blokkum eqs. (5.1)–(5.4):
    /// integral by forward Euler, derivative D_k = (T_f·D_{k−1} + kd·(e_k − e_{k−1}))/(T_f + τ)
    /// (backward Euler of kd·s/(T_f·s + 1)), with e = −y.
    Pid {
        /// Proportional gain.
        kp: f64,
        /// Integral gain [1/s].
        ki: f64,
        /// Derivative gain [s].
        kd: f64,
        /// Derivative filter time constant T_f [s] (> 0).
        tf_s: f64,
    },
    /// The Kovács–Stépán velocity law (eq. (3)): c_k = −kp·F_k + ẋ2_k, on a plant whose
    /// outputs are (F [N], ẋ2 [m/s]) in that order; kp in [s/kg].
    KovacsStepan {
        /// Force gain kp [s/kg].
        kp_s_per_kg: f64,
    },
    /// A user-given discrete state space.
    StateSpace(DiscreteController),
}

impl ControlLaw {
    /// A ready-made law by name (`p`, `pi`, `pid`, `kovacs-stepan`) from parallel gains; `kp`
    /// is kp_s_per_kg for `kovacs-stepan`, and each law takes the gains it has.
    #[must_use]
    pub fn from_name(name: &str, kp: f64, ki: f64, kd: f64, tf_s: f64) -> Option<Self> {
        Some(match name {
            "p" => Self::P { kp },
            "pi" => Self::Pi { kp, ki },
            "pid" => Self::Pid { kp, ki, kd, tf_s },
            "kovacs-stepan" => Self::KovacsStepan { kp_s_per_kg: kp },
            _ => return None,
        })
    }

    /// Realise the law as a discrete state space for a plant with `q` outputs and `m` inputs,
    /// sampled every `tau_s`.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] for a non-finite gain or a filter constant ≤ 0,
    /// [`RehabError::SizeMismatch`] when a user-given state space or the Kovács–Stépán law
    /// does not fit the plant.
    pub fn realize(
        &self,
        q: usize,
        m: usize,
        tau_s: f64,
    ) -> Result<DiscreteController, RehabError> {
        let siso = |nc: usize| {
            (
                DMatrix::<f64>::zeros(nc, nc),
                DMatrix::<f64>::zeros(nc, q),
                DMatrix::<f64>::zeros(m, nc),
                DMatrix::<f64>::zeros(m, q),
            )
        };
        match self {
            Self::P { kp } => {
                finite("kp", *kp)?;
                let (ac, bc, cc, mut dc) = siso(0);
                dc[(0, 0)] = -kp;
                Ok(DiscreteController { ac, bc, cc, dc })
            }
            Self::Pi { kp, ki } => {
                finite("kp", *kp)?;
                finite("ki", *ki)?;
                // ξ = Σ y τ;  c = −kp y − ki ξ
                let (mut ac, mut bc, mut cc, mut dc) = siso(1);
                ac[(0, 0)] = 1.0;
                bc[(0, 0)] = tau_s;
                cc[(0, 0)] = -ki;
                dc[(0, 0)] = -kp;
                Ok(DiscreteController { ac, bc, cc, dc })
            }
            Self::Pid { kp, ki, kd, tf_s } => {
                finite("kp", *kp)?;
                finite("ki", *ki)?;
                finite("kd", *kd)?;
                positive("tf_s", *tf_s)?;
                // States: ξ0 = τ Σ_{i<k} e_i, ξ1 = e_{k−1}, ξ2 = D_{k−1}; e = −y.
                // D_k = a D_{k−1} + g (e_k − e_{k−1}), a = T_f/(T_f+τ), g = kd/(T_f+τ).
                let a = tf_s / (tf_s + tau_s);
                let g = kd / (tf_s + tau_s);
                let (mut ac, mut bc, mut cc, mut dc) = siso(3);
                ac[(0, 0)] = 1.0;
                bc[(0, 0)] = -tau_s;
                bc[(1, 0)] = -1.0;
                ac[(2, 1)] = -g;
                ac[(2, 2)] = a;
                bc[(2, 0)] = -g;
                // c_k = kp e_k + ki ξ0 + D_k = −kp y + ki ξ0 + a ξ2 − g y − g ξ1
                cc[(0, 0)] = *ki;
                cc[(0, 1)] = -g;
                cc[(0, 2)] = a;
                dc[(0, 0)] = -kp - g;
                Ok(DiscreteController { ac, bc, cc, dc })
            }
            Self::KovacsStepan { kp_s_per_kg } => {
                finite("kp_s_per_kg", *kp_s_per_kg)?;
                if q < 2 {
                    return Err(RehabError::SizeMismatch {
                        field: "plant outputs (force, velocity)",
                        got_rows: q,
                        got_cols: 1,
                        expected_rows: 2,
                        expected_cols: 1,
                    });
                }
                let (ac, bc, cc, mut dc) = siso(0);
                dc[(0, 0)] = -kp_s_per_kg;
                dc[(0, 1)] = 1.0;
                Ok(DiscreteController { ac, bc, cc, dc })
            }
            Self::StateSpace(ctrl) => {
                let nc = ctrl.ac.nrows();
                check_size("controller.ac", &ctrl.ac, nc, nc)?;
                check_size("controller.bc", &ctrl.bc, nc, q)?;
                check_size("controller.cc", &ctrl.cc, m, nc)?;
                check_size("controller.dc", &ctrl.dc, m, q)?;
                Ok(ctrl.clone())
            }
        }
    }
}

/// A sampled loop: plant, controller, sampling time and delay.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledLoop {
    /// The continuous plant.
    pub plant: ContinuousPlant,
    /// The realised discrete controller.
    pub controller: DiscreteController,
    /// Sampling time τ [s].
    pub tau_s: f64,
    /// Whole samples of delay d ≥ 0 between sampling and actuation.
    pub delay_samples: usize,
}

/// The exact closed-loop map and the pieces it was made of.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteMap {
    /// Closed-loop matrix (n + nc + d·m square): X_{k+1} = M X_k + W w_k.
    pub m: DMatrix<f64>,
    /// Disturbance-to-state matrix W (zero rows outside the plant).
    pub w: DMatrix<f64>,
    /// Plant transition Φ = e^{Aτ}.
    pub phi: DMatrix<f64>,
    /// Plant input matrix Γ.
    pub gamma: DMatrix<f64>,
    /// States n, controller states nc, inputs m, delay d.
    pub sizes: (usize, usize, usize, usize),
    /// Structural multipliers at +1 (see [`ContinuousPlant::free_modes`]).
    pub free_modes: usize,
}

impl SampledLoop {
    /// Build from a plant and a control law.
    ///
    /// # Errors
    /// As [`ControlLaw::realize`], and [`RehabError::OutOfRange`] for `tau_s`.
    pub fn new(
        plant: ContinuousPlant,
        law: &ControlLaw,
        tau_s: f64,
        delay_samples: usize,
    ) -> Result<Self, RehabError> {
        positive("tau_s", tau_s)?;
        let controller = law.realize(plant.n_outputs(), plant.n_inputs(), tau_s)?;
        Ok(Self {
            plant,
            controller,
            tau_s,
            delay_samples,
        })
    }

    /// Convert a delay in seconds to whole samples.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `delay_s` when it is negative, non-finite or not a
    /// whole multiple of `tau_s` (to 1e-9 relative).
    pub fn delay_from_seconds(delay_s: f64, tau_s: f64) -> Result<usize, RehabError> {
        positive("tau_s", tau_s)?;
        if !(delay_s.is_finite() && delay_s >= 0.0) {
            return Err(RehabError::out_of_range(
                "delay_s",
                delay_s,
                "a finite whole multiple of tau_s, >= 0",
            ));
        }
        let k = (delay_s / tau_s).round();
        if (k * tau_s - delay_s).abs() > 1e-9 * tau_s.max(delay_s) {
            return Err(RehabError::out_of_range(
                "delay_s",
                delay_s,
                "a whole multiple of tau_s",
            ));
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        Ok(k as usize)
    }

    /// The exact closed-loop map (module docs for the state layout).
    ///
    /// # Errors
    /// [`RehabError::Numerical`] when the matrix exponential fails.
    pub fn map(&self) -> Result<DiscreteMap, RehabError> {
        self.map_embedded(self.delay_samples)
    }

    /// The closed-loop map with a delay line of `line_len ≥ d` slots, of which the plant reads
    /// slot d. Slots past d are shift registers nobody reads (extra multipliers at 0). This
    /// puts loops with different delays into one state space, as the robust certificate needs.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `line_len` when it is shorter than the delay, and
    /// [`RehabError::Numerical`] when the matrix exponential fails.
    pub fn map_embedded(&self, line_len: usize) -> Result<DiscreteMap, RehabError> {
        let d = self.delay_samples;
        if line_len < d {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "line_len",
                line_len as f64,
                "at least the delay in samples",
            ));
        }
        let Zoh {
            phi,
            gamma,
            gamma_w,
        } = self.plant.discretize(self.tau_s)?;
        let n = self.plant.n_states();
        let mi = self.plant.n_inputs();
        let nc = self.controller.ac.nrows();
        let c = &self.plant.c;
        let k = &self.controller.dc * c; // command from plant state: D_c C
        let size = n + nc + line_len * mi;
        let r0 = n + nc;
        let mut m = DMatrix::zeros(size, size);
        // plant rows: x_{k+1} = Φ x_k + Γ u_k
        m.view_mut((0, 0), (n, n)).copy_from(&phi);
        if d == 0 {
            // u_k = c_k = C_c ξ_k + D_c C x_k
            m.view_mut((0, 0), (n, n)).add_assign(&(&gamma * &k));
            m.view_mut((0, n), (n, nc))
                .copy_from(&(&gamma * &self.controller.cc));
        } else {
            // u_k = c_{k−d}: slot d−1 of (c_{k−1}, …, c_{k−L})
            m.view_mut((0, r0 + (d - 1) * mi), (n, mi))
                .copy_from(&gamma);
        }
        // controller rows: ξ_{k+1} = A_c ξ_k + B_c C x_k
        m.view_mut((n, 0), (nc, n))
            .copy_from(&(&self.controller.bc * c));
        m.view_mut((n, n), (nc, nc)).copy_from(&self.controller.ac);
        if line_len > 0 {
            // newest slot: c_k
            m.view_mut((r0, 0), (mi, n)).copy_from(&k);
            m.view_mut((r0, n), (mi, nc)).copy_from(&self.controller.cc);
            for j in 1..line_len {
                for i in 0..mi {
                    m[(r0 + j * mi + i, r0 + (j - 1) * mi + i)] = 1.0;
                }
            }
        }
        let mut w = DMatrix::zeros(size, gamma_w.ncols());
        w.view_mut((0, 0), (n, gamma_w.ncols())).copy_from(&gamma_w);
        let map = DiscreteMap {
            m,
            w,
            phi,
            gamma,
            sizes: (n, nc, mi, line_len),
            free_modes: self.plant.free_modes,
        };
        if map.free_modes > n {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "free_modes",
                map.free_modes as f64,
                "at most the plant's states (and its multipliers at +1)",
            ));
        }
        Ok(map)
    }
}

/// The eigenvalues of a square matrix by a bounded Schur (Francis QR) iteration: 100 sweeps
/// per row, at least 10 000. `None` for a matrix with a non-finite entry or when the bound is
/// met: nalgebra's own `complex_eigenvalues` iterates without bound, a hang on such input.
#[must_use]
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if m.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let bound = (100 * m.nrows()).max(10_000);
    let schur = nalgebra::linalg::Schur::try_new(m.clone(), f64::EPSILON, bound)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

trait AddAssignView {
    fn add_assign(&mut self, other: &DMatrix<f64>);
}

impl AddAssignView for nalgebra::DMatrixViewMut<'_, f64> {
    fn add_assign(&mut self, other: &DMatrix<f64>) {
        for (a, b) in self.iter_mut().zip(other.iter()) {
            *a += *b;
        }
    }
}

impl DiscreteMap {
    /// Multipliers (eigenvalues of the closed-loop map), sorted by decreasing modulus.
    ///
    /// The Schur (Francis QR) iteration is bounded (100 sweeps per state, at least 10 000):
    /// nalgebra's own `complex_eigenvalues` iterates without bound, which a map that never
    /// converges would turn into a hang. When the bound is met every multiplier is NaN, so
    /// that [`DiscreteMap::spectral_radius`] is NaN and [`DiscreteMap::is_stable`] false:
    /// never a verdict read from an unconverged factorisation.
    #[must_use]
    pub fn multipliers(&self) -> Vec<Complex<f64>> {
        let Some(mut ev) = eigenvalues(&self.m) else {
            return vec![Complex::new(f64::NAN, f64::NAN); self.m.nrows()];
        };
        ev.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        ev
    }

    /// Check that the loop has its [`DiscreteMap::free_modes`]: as many multipliers at +1
    /// (|μ − 1| < 1e-6). A mode claimed free that is not would be left out of the verdict.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `free_modes`.
    pub fn verify_free_modes(&self) -> Result<(), RehabError> {
        if self.free_modes == 0 {
            return Ok(());
        }
        let one = Complex::new(1.0, 0.0);
        let at_one = self
            .multipliers()
            .iter()
            .filter(|mu| (**mu - one).norm() < 1e-6)
            .count();
        if at_one < self.free_modes {
            #[allow(clippy::cast_precision_loss)]
            return Err(RehabError::out_of_range(
                "free_modes",
                self.free_modes as f64,
                "at most the loop's multipliers at +1 (|mu - 1| < 1e-6): free modes are left \
                 out of the stability verdict",
            ));
        }
        Ok(())
    }

    /// The multipliers that decide stability: all but the [`DiscreteMap::free_modes`] ones
    /// nearest to +1 (Kovács & Stépán §5.3 leave μ1 = 1 out), by decreasing modulus.
    #[must_use]
    pub fn relevant_multipliers(&self) -> Vec<Complex<f64>> {
        let mut ev = self.multipliers();
        for _ in 0..self.free_modes {
            let one = Complex::new(1.0, 0.0);
            if let Some((i, _)) = ev
                .iter()
                .enumerate()
                .min_by(|a, b| (*a.1 - one).norm().total_cmp(&(*b.1 - one).norm()))
            {
                ev.remove(i);
            }
        }
        ev
    }

    /// Spectral radius over [`DiscreteMap::relevant_multipliers`].
    #[must_use]
    pub fn spectral_radius(&self) -> f64 {
        // NaN-propagating (f64::max would drop a NaN and report 0: "stable")
        self.relevant_multipliers()
            .iter()
            .map(|mu| mu.norm())
            .fold(0.0, |a, r| {
                if r.is_nan() || a.is_nan() {
                    f64::NAN
                } else {
                    a.max(r)
                }
            })
    }

    /// Asymptotically stable (up to the free modes): spectral radius < 1.
    #[must_use]
    pub fn is_stable(&self) -> bool {
        self.spectral_radius() < 1.0
    }

    /// One exact step of the loop under a disturbance held over the sample.
    #[must_use]
    pub fn step(&self, x: &DVector<f64>, w: &DVector<f64>) -> DVector<f64> {
        &self.m * x + &self.w * w
    }
}
