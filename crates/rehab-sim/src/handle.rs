//! The orthosis handle outside Rapier: the mass m2 on the safety relaxer (s2, d2) relative to
//! the F/T sensor's measuring face (Kovács & Stépán Fig. 3), integrated exactly.
//!
//! In the face's coordinates (base-frame axes, the face accelerating with a_f) the handle's
//! deflection e = x_h − x_face obeys, on each axis,
//!
//! m2·ë = F_p + m2·g − s2·e − d2·ė − m2·a_f,
//!
//! a linear system with the input u = (F_p + m2·g)/m2 − a_f held over one physics step (ZOH).
//! Its exact step is the matrix exponential of the augmented system (Van Loan) over
//! [e, ė, u, ∫e, ∫ė]: it gives the state after the step and the step's mean coupling force
//! s2·ē + d2·ē̇, which is what the face (wrist 3) receives. Exact in the state, so any s2 is
//! stable at any step, stiff relaxers included.

use nalgebra::{SMatrix, Vector3};

/// The handle's state and its exact one-step map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactHandle {
    /// Deflection e = x_handle − x_face, base frame [m].
    pub e_m: Vector3<f64>,
    /// Its rate ė [m/s].
    pub ed_m_per_s: Vector3<f64>,
    step: SMatrix<f64, 5, 5>,
    s2: f64,
    d2: f64,
    dt: f64,
}

impl ExactHandle {
    /// The handle m2 [kg] on s2 [N/m] and d2 [N·s/m] stepped every `dt_s` [s], at rest under
    /// gravity `g` [m/s²] (base frame): e = m2·g/s2.
    #[must_use]
    pub fn at_rest(
        m2_kg: f64,
        s2_n_per_m: f64,
        d2_n_s_per_m: f64,
        dt_s: f64,
        g: &Vector3<f64>,
    ) -> Self {
        let mut a = SMatrix::<f64, 5, 5>::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -s2_n_per_m / m2_kg;
        a[(1, 1)] = -d2_n_s_per_m / m2_kg;
        a[(1, 2)] = 1.0;
        a[(3, 0)] = 1.0;
        a[(4, 1)] = 1.0;
        Self {
            e_m: g * (m2_kg / s2_n_per_m),
            ed_m_per_s: Vector3::zeros(),
            step: (a * dt_s).exp(),
            s2: s2_n_per_m,
            d2: d2_n_s_per_m,
            dt: dt_s,
        }
    }

    /// One step with the input `u` [m/s²] (see the module docs) held: the state moves on and
    /// the step's mean force of the relaxer on the face [N] (base frame) is returned.
    pub fn step(&mut self, u: &Vector3<f64>) -> Vector3<f64> {
        let mut mean = Vector3::zeros();
        for k in 0..3 {
            let z = self.step
                * SMatrix::<f64, 5, 1>::from([self.e_m[k], self.ed_m_per_s[k], u[k], 0.0, 0.0]);
            self.e_m[k] = z[0];
            self.ed_m_per_s[k] = z[1];
            mean[k] = (self.s2 * z[3] + self.d2 * z[4]) / self.dt;
        }
        mean
    }

    /// The relaxer's force on the face now [N]: s2·e + d2·ė.
    #[must_use]
    pub fn coupling_force(&self) -> Vector3<f64> {
        self.e_m * self.s2 + self.ed_m_per_s * self.d2
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::ExactHandle;
    use nalgebra::Vector3;

    /// Free oscillation against the closed form x(t) = x0·e^(−ζωt)(cos ωd t + ζω/ωd sin ωd t),
    /// and a relaxer stiff enough to make explicit Euler explode stays bounded.
    #[test]
    fn steps_are_exact_and_stiff_relaxers_stay_bounded() {
        let (m, s, d, dt) = (3.0, 1200.0, 2.0, 1e-3);
        let mut h = ExactHandle::at_rest(m, s, d, dt, &Vector3::zeros());
        h.e_m = Vector3::new(0.01, 0.0, 0.0);
        let (w, z) = ((s / m).sqrt(), d / (2.0 * (s * m).sqrt()));
        let wd = w * (1.0 - z * z).sqrt();
        for k in 1..=2000 {
            h.step(&Vector3::zeros());
            let t = f64::from(k) * dt;
            let x = 0.01 * (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin());
            assert!((h.e_m.x - x).abs() < 1e-12, "t = {t}: {} vs {x}", h.e_m.x);
        }
        // at rest under gravity: nothing moves, the mean force is the weight
        let g = Vector3::new(0.0, 0.0, -9.81);
        let mut h = ExactHandle::at_rest(m, s, d, dt, &g);
        let f = h.step(&g);
        assert!((f - g * m).norm() < 1e-9 && h.ed_m_per_s.norm() < 1e-12);
        // s2 = 1e9 N/m at 1 ms: ω·dt = 18, far past explicit Euler's limit of 2
        let mut h = ExactHandle::at_rest(m, 1e9, 0.0, dt, &Vector3::zeros());
        h.e_m = Vector3::new(1e-3, 0.0, 0.0);
        for _ in 0..10_000 {
            h.step(&Vector3::zeros());
        }
        let energy = 0.5 * 1e9 * h.e_m.x * h.e_m.x + 0.5 * m * h.ed_m_per_s.x * h.ed_m_per_s.x;
        assert!((energy - 0.5 * 1e9 * 1e-6).abs() < 1e-6 * 500.0, "{energy}");
    }
}
