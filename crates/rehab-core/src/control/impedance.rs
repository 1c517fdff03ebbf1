//! Impedance and admittance control (Hogan 1985; Blokkum §3.1, eq. (3.1)) and the hybrid
//! force/impedance controller of Moughamir et al. (eqs. (4)–(10)) with its forward-only
//! trajectory.

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::Vector3;

use super::{all_finite, Status};
use crate::error::{positive, RehabError};

fn check3(
    field: &'static str,
    v: &Vector3<f64>,
    strictly_positive: bool,
) -> Result<(), RehabError> {
    for x in v.iter() {
        let ok = x.is_finite()
            && if strictly_positive {
                *x > 0.0
            } else {
                *x >= 0.0
            };
        if !ok {
            return Err(RehabError::out_of_range(
                field,
                *x,
                if strictly_positive {
                    "finite values > 0"
                } else {
                    "finite values >= 0"
                },
            ));
        }
    }
    Ok(())
}

/// A desired Cartesian mass–spring–damper (M, B, K), diagonal, per axis of the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceParams {
    /// Mass M [kg] per axis (> 0).
    pub mass_kg: Vector3<f64>,
    /// Damping B [N·s/m] per axis (≥ 0).
    pub damping_n_s_per_m: Vector3<f64>,
    /// Stiffness K [N/m] per axis (≥ 0).
    pub stiffness_n_per_m: Vector3<f64>,
}

impl ImpedanceParams {
    /// Validate.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `mass_kg`, `damping_n_s_per_m` or
    /// `stiffness_n_per_m`.
    pub fn validate(&self) -> Result<(), RehabError> {
        check3("mass_kg", &self.mass_kg, true)?;
        check3("damping_n_s_per_m", &self.damping_n_s_per_m, false)?;
        check3("stiffness_n_per_m", &self.stiffness_n_per_m, false)
    }
}

/// Impedance control in acceleration form, for inverse dynamics:
/// ẍ = ẍ_d + M⁻¹[K(x_d − x) + B(ẋ_d − ẋ) + F_ext], so that the closed loop is
/// M ë + B ė + K e = F_ext with e = x − x_d (Hogan 1985; Blokkum eq. (3.1)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impedance {
    p: ImpedanceParams,
    last: Vector3<f64>,
}

impl Impedance {
    /// Configure.
    ///
    /// # Errors
    /// As [`ImpedanceParams::validate`].
    pub fn new(p: ImpedanceParams) -> Result<Self, RehabError> {
        p.validate()?;
        Ok(Self {
            p,
            last: Vector3::zeros(),
        })
    }

    /// Desired task acceleration [m/s²] from the state, the reference and the external force
    /// F_ext [N] (the force the person applies, base frame).
    pub fn step(
        &mut self,
        x: &Vector3<f64>,
        xd: &Vector3<f64>,
        x_ref: &Vector3<f64>,
        xd_ref: &Vector3<f64>,
        xdd_ref: &Vector3<f64>,
        f_ext: &Vector3<f64>,
    ) -> (Vector3<f64>, Status) {
        if !(all_finite(x.as_slice())
            && all_finite(xd.as_slice())
            && all_finite(f_ext.as_slice())
            && all_finite(x_ref.as_slice())
            && all_finite(xd_ref.as_slice())
            && all_finite(xdd_ref.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let p = &self.p;
        let spring = p.stiffness_n_per_m.component_mul(&(x_ref - x));
        let damper = p.damping_n_s_per_m.component_mul(&(xd_ref - xd));
        self.last = xdd_ref + (spring + damper + f_ext).component_div(&p.mass_kg);
        (self.last, Status::Ok)
    }
}

/// Admittance control for a position-controlled robot: the reference (x_r, v_r) follows
/// M v̇_r = F_ext − B v_r − K (x_r − x_0), integrated semi-implicitly each sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admittance {
    p: ImpedanceParams,
    dt_s: f64,
    x0: Vector3<f64>,
    xr: Vector3<f64>,
    vr: Vector3<f64>,
}

impl Admittance {
    /// Configure around the rest position `x0` [m].
    ///
    /// # Errors
    /// As [`ImpedanceParams::validate`], and `dt_s` ≤ 0.
    pub fn new(p: ImpedanceParams, dt_s: f64, x0: Vector3<f64>) -> Result<Self, RehabError> {
        p.validate()?;
        positive("dt_s", dt_s)?;
        Ok(Self {
            p,
            dt_s,
            x0,
            xr: x0,
            vr: Vector3::zeros(),
        })
    }

    /// One sample: external force [N] in; reference position [m] and velocity [m/s] out.
    pub fn step(&mut self, f_ext: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Status) {
        if !all_finite(f_ext.as_slice()) {
            return (self.xr, self.vr, Status::NonFiniteInput);
        }
        let p = &self.p;
        // semi-implicit: damping and stiffness at the new velocity/position
        let h = self.dt_s;
        for i in 0..3 {
            let (m, b, k) = (p.mass_kg[i], p.damping_n_s_per_m[i], p.stiffness_n_per_m[i]);
            let num = m * self.vr[i] + h * (f_ext[i] - k * (self.xr[i] - self.x0[i]));
            self.vr[i] = num / (m + h * b + h * h * k);
            self.xr[i] += h * self.vr[i];
        }
        (self.xr, self.vr, Status::Ok)
    }
}

/// Configuration of [`Moughamir`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoughamirConfig {
    /// Desired isotropic inertia M_d [kg] (paper: 1 kg); the impedance mass M = M_d.
    pub mass_kg: f64,
    /// Impedance stiffness k_i [N/m] per axis.
    pub stiffness_n_per_m: Vector3<f64>,
    /// Impedance damping b_i [N·s/m] per axis.
    pub damping_n_s_per_m: Vector3<f64>,
    /// Largest tolerated position error x̃_imax [m] per axis (> 0).
    pub max_error_m: Vector3<f64>,
    /// Gravity g [m/s²] in the task frame (paper: (0, 0, −9.81)).
    pub gravity_m_per_s2: Vector3<f64>,
}

impl MoughamirConfig {
    /// The tuning rules of Moughamir et al.: k_i = f_imax/x̃_imax (eq. (10)) and
    /// b_i = 2 ζ √(k_i m), ζ = 1.55, i.e. b_i = 3.1 √(k_i m).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `mass_kg`, `max_force_n` or `max_error_m`.
    pub fn tuned(mass_kg: f64, max_force_n: f64, max_error_m: f64) -> Result<Self, RehabError> {
        positive("mass_kg", mass_kg)?;
        positive("max_force_n", max_force_n)?;
        positive("max_error_m", max_error_m)?;
        let k = max_force_n / max_error_m;
        let b = 3.1 * (k * mass_kg).sqrt();
        Ok(Self {
            mass_kg,
            stiffness_n_per_m: Vector3::repeat(k),
            damping_n_s_per_m: Vector3::repeat(b),
            max_error_m: Vector3::repeat(max_error_m),
            gravity_m_per_s2: Vector3::new(0.0, 0.0, -9.81),
        })
    }
}

/// Output of [`Moughamir::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoughamirOutput {
    /// Desired task acceleration ẍ [m/s²] (eq. (7)), for inverse dynamics.
    pub accel_m_per_s2: Vector3<f64>,
    /// Weights α_i ∈ [0, 1] (eq. (7)).
    pub alpha: Vector3<f64>,
    /// The scalar α index of the spherical workspace, 1 − ‖x̃‖/x̃max (x̃max the smallest
    /// per-axis limit), clamped to [0, 1]: the "mean α" Moughamir et al. report is its mean.
    pub alpha_index: f64,
    /// Current desired point x_d [m].
    pub x_desired_m: Vector3<f64>,
    /// Its index n in the trajectory.
    pub index: usize,
    /// Health.
    pub status: Status,
}

/// Hybrid force/impedance control of Moughamir et al., eq. (7):
///
/// ```text
/// ẍ_F = α (M_d⁻¹ F + g)
/// ẍ_I = (I − α) M⁻¹ [K (x_d − x) − B ẋ + F]
/// ẍ   = ẍ_F + ẍ_I,     α_i = (x̃_imax − |x̃_i|)/x̃_imax  (clamped to [0, 1])
/// ```
///
/// The force part makes the end-effector an ideal weight machine M_d ẍ = F + M_d g
/// (eqs. (4)–(5)); the impedance part (eq. (6)) pulls back toward the path. The desired point
/// only moves forward: while ‖x_d^n − x‖ > ‖x_d^{n+1} − x‖, n ← n + 1 (§3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moughamir {
    cfg: MoughamirConfig,
    n: usize,
    last: MoughamirOutput,
}

impl Moughamir {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `mass_kg`, `stiffness_n_per_m`,
    /// `damping_n_s_per_m`, `max_error_m` (must be > 0) or `gravity_m_per_s2`.
    pub fn new(cfg: MoughamirConfig) -> Result<Self, RehabError> {
        positive("mass_kg", cfg.mass_kg)?;
        check3("stiffness_n_per_m", &cfg.stiffness_n_per_m, false)?;
        check3("damping_n_s_per_m", &cfg.damping_n_s_per_m, false)?;
        check3("max_error_m", &cfg.max_error_m, true)?;
        if !all_finite(cfg.gravity_m_per_s2.as_slice()) {
            return Err(RehabError::out_of_range(
                "gravity_m_per_s2",
                f64::NAN,
                "finite",
            ));
        }
        Ok(Self {
            cfg,
            n: 0,
            last: MoughamirOutput {
                accel_m_per_s2: Vector3::zeros(),
                alpha: Vector3::repeat(1.0),
                alpha_index: 1.0,
                x_desired_m: Vector3::zeros(),
                index: 0,
                status: Status::Ok,
            },
        })
    }

    /// The index of the desired point.
    #[must_use]
    pub const fn index(&self) -> usize {
        self.n
    }

    /// One sample: the trajectory T_d (N points, base frame [m]), the position x [m] and
    /// velocity ẋ [m/s] of the end-effector and the measured contact force F [N].
    pub fn step(
        &mut self,
        trajectory: &[Vector3<f64>],
        x: &Vector3<f64>,
        xd: &Vector3<f64>,
        f: &Vector3<f64>,
    ) -> MoughamirOutput {
        if trajectory.is_empty()
            || !(all_finite(x.as_slice()) && all_finite(xd.as_slice()) && all_finite(f.as_slice()))
        {
            let mut o = self.last;
            o.status = Status::NonFiniteInput;
            return o;
        }
        // forward-only desired point (the paper's "While" rule)
        self.n = self.n.min(trajectory.len() - 1);
        while self.n + 1 < trajectory.len()
            && (trajectory[self.n] - x).norm() > (trajectory[self.n + 1] - x).norm()
        {
            self.n += 1;
        }
        let x_d = trajectory[self.n];
        let c = &self.cfg;
        let err = x - x_d;
        let alpha = Vector3::from_fn(|i, _| {
            ((c.max_error_m[i] - err[i].abs()) / c.max_error_m[i]).clamp(0.0, 1.0)
        });
        let a_f = alpha.component_mul(&(f / c.mass_kg + c.gravity_m_per_s2));
        let imp = c.stiffness_n_per_m.component_mul(&(x_d - x))
            - c.damping_n_s_per_m.component_mul(xd)
            + f;
        let a_i = (Vector3::repeat(1.0) - alpha).component_mul(&(imp / c.mass_kg));
        let xmax = c.max_error_m.x.min(c.max_error_m.y).min(c.max_error_m.z);
        self.last = MoughamirOutput {
            accel_m_per_s2: a_f + a_i,
            alpha,
            alpha_index: (1.0 - err.norm() / xmax).clamp(0.0, 1.0),
            x_desired_m: x_d,
            index: self.n,
            status: Status::Ok,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tuning_rules_match_the_paper() {
        let c = MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap();
        assert!((c.stiffness_n_per_m.x - 1000.0).abs() < 1e-12);
        assert!((c.damping_n_s_per_m.x - 98.0).abs() < 0.05);
        let c = MoughamirConfig::tuned(1.0, 100.0, 0.05).unwrap();
        assert!((c.stiffness_n_per_m.x - 2000.0).abs() < 1e-12);
        assert!((c.damping_n_s_per_m.x - 139.0).abs() < 0.5);
        assert!(matches!(
            MoughamirConfig::tuned(1.0, 100.0, 0.0),
            Err(RehabError::OutOfRange {
                field: "max_error_m",
                ..
            })
        ));
    }

    #[test]
    fn on_the_path_it_is_an_ideal_weight_machine() {
        let mut m = Moughamir::new(MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap()).unwrap();
        let traj = [Vector3::zeros(), Vector3::new(0.01, 0.0, 0.0)];
        let o = m.step(
            &traj,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 9.81),
        );
        // α = 1 on the path: ẍ = F/M_d + g = 0 for a force that cancels gravity
        assert!(o.accel_m_per_s2.norm() < 1e-12);
        assert_eq!(o.alpha, Vector3::repeat(1.0));
    }

    #[test]
    fn desired_point_never_runs_backwards() {
        let mut m = Moughamir::new(MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap()).unwrap();
        let traj: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(f64::from(i) * 0.1, 0.0, 0.0))
            .collect();
        m.step(
            &traj,
            &Vector3::new(0.52, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        assert_eq!(m.index(), 5);
        m.step(
            &traj,
            &Vector3::new(0.0, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        assert_eq!(m.index(), 5);
    }

    #[test]
    fn admittance_settles_at_f_over_k() {
        let p = ImpedanceParams {
            mass_kg: Vector3::repeat(1.0),
            damping_n_s_per_m: Vector3::repeat(20.0),
            stiffness_n_per_m: Vector3::repeat(100.0),
        };
        let mut a = Admittance::new(p, 0.001, Vector3::zeros()).unwrap();
        let mut x = Vector3::zeros();
        for _ in 0..10_000 {
            x = a.step(&Vector3::new(10.0, 0.0, 0.0)).0;
        }
        assert!((x.x - 0.1).abs() < 1e-6);
    }
}
