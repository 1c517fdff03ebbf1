//! Inverse dynamics control in joint space and task space (Blokkum §4.3, eqs. (4.31)–(4.43)).
//!
//! Joint space: u = D(q) a_q + C(q, q̇) q̇ + g(q) (4.33), a_q = q̈_d − K0 (q − q_d) − K1 (q̇ − q̇_d)
//! (4.35), with K0 = diag(ω_i²), K1 = diag(2 ω_i) (4.37): every joint a critically damped
//! second-order system of natural frequency ω_i.
//!
//! Task space: a_x = ẍ_d − K0 (X − X_d) − K1 (Ẋ − Ẋ_d) (4.43), a_q = J⁻¹ (a_x − J̇ q̇) (4.41).
//! The orientation error is the rotation vector of R_d Rᵀ with the geometric Jacobian, not
//! ZYZ angles with the analytic one (4.15): the same law without the representation
//! singularity at sin θ = 0. Near a kinematic singularity J⁻¹ becomes damped least squares.

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::{all_finite, Status};
use crate::error::{positive, RehabError};
use crate::robot::ur5::{damped_pseudo_inverse, dls_damping, manipulability};
use crate::robot::{Data, Model};

/// Gains from natural frequencies ω_i [rad/s]: (K0, K1) = (ω², 2ω) (Blokkum eq. (4.37)).
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `omega_rad_per_s` for a value ≤ 0 or non-finite.
pub fn gains_from_omega<const K: usize>(
    omega: &SVector<f64, K>,
) -> Result<(SVector<f64, K>, SVector<f64, K>), RehabError> {
    for w in omega.iter() {
        positive("omega_rad_per_s", *w)?;
    }
    Ok((omega.component_mul(omega), omega * 2.0))
}

/// Joint-space inverse dynamics control.
#[derive(Debug, Clone)]
pub struct JointId<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    k0: SVector<f64, N>,
    k1: SVector<f64, N>,
    last: SVector<f64, N>,
}

impl<const N: usize> JointId<N> {
    /// Configure with the model and one natural frequency per joint [rad/s].
    ///
    /// # Errors
    /// As [`gains_from_omega`].
    pub fn new(model: Model<N>, omega_rad_per_s: SVector<f64, N>) -> Result<Self, RehabError> {
        let (k0, k1) = gains_from_omega(&omega_rad_per_s)?;
        Self::with_gains(model, k0, k1)
    }

    /// Configure with the gains of eq. (4.35) themselves, K0 [1/s²] and K1 [1/s] per joint
    /// (Blokkum appendix B.2 gives K0 = K1 = diag(20, 20) for the 2-link arm: not of the
    /// critically damped form (ω², 2ω) of [`JointId::new`]).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `k0` or `k1` for a value ≤ 0 or non-finite.
    pub fn with_gains(
        model: Model<N>,
        k0: SVector<f64, N>,
        k1: SVector<f64, N>,
    ) -> Result<Self, RehabError> {
        for v in k0.iter() {
            positive("k0", *v)?;
        }
        for v in k1.iter() {
            positive("k1", *v)?;
        }
        let data = Data::new(&model);
        Ok(Self {
            model,
            data,
            k0,
            k1,
            last: SVector::zeros(),
        })
    }

    /// One sample: state (q [rad], q̇ [rad/s]) and reference (q_d, q̇_d, q̈_d); joint torques
    /// [N·m] out.
    pub fn step(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        q_ref: &SVector<f64, N>,
        qd_ref: &SVector<f64, N>,
        qdd_ref: &SVector<f64, N>,
    ) -> (SVector<f64, N>, Status) {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(q_ref.as_slice())
            && all_finite(qd_ref.as_slice())
            && all_finite(qdd_ref.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let a =
            qdd_ref - self.k0.component_mul(&(q - q_ref)) - self.k1.component_mul(&(qd - qd_ref));
        self.last = self.model.rnea(&mut self.data, q, qd, &a);
        (self.last, Status::Ok)
    }
}

/// A task-space reference: pose, twist and acceleration of the tip in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskReference {
    /// Position [m].
    pub position_m: Vector3<f64>,
    /// Orientation (base_from_tip rotation).
    pub rotation: Matrix3<f64>,
    /// Twist (linear [m/s]; angular [rad/s]).
    pub twist: SVector<f64, 6>,
    /// Acceleration (linear [m/s²]; angular [rad/s²]).
    pub accel: SVector<f64, 6>,
}

impl TaskReference {
    /// A pose held still: zero twist and acceleration.
    #[must_use]
    pub fn hold(position_m: Vector3<f64>, rotation: Matrix3<f64>) -> Self {
        Self {
            position_m,
            rotation,
            twist: SVector::zeros(),
            accel: SVector::zeros(),
        }
    }
}

/// The rotation vector θ·k of a rotation matrix R (the log map), robust to rounding: with
/// v = vee(R − Rᵀ)/2 = sin θ·k and cos θ = (tr R − 1)/2, θ = atan2(|v|, cos θ). An acos of
/// (tr R − 1)/2 turns into NaN when rounding pushes it past 1 (nalgebra's `scaled_axis` does
/// that for rotations a few ulps from the identity). Near θ = π the axis comes from the
/// symmetric part instead.
#[must_use]
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let sin = v.norm();
    let cos = 0.5 * (r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0);
    let theta = sin.atan2(cos);
    if sin > 1e-6 {
        return v * (theta / sin);
    }
    if cos > 0.0 {
        // θ ≈ 0: θ/sin θ → 1
        return v;
    }
    // θ ≈ π: R ≈ 2kkᵀ − I; take the largest diagonal entry for k
    let d = [r[(0, 0)], r[(1, 1)], r[(2, 2)]];
    let i = if d[0] >= d[1] && d[0] >= d[2] {
        0
    } else if d[1] >= d[2] {
        1
    } else {
        2
    };
    let mut k = Vector3::zeros();
    k[i] = (0.5 * (d[i] + 1.0)).max(0.0).sqrt();
    for j in 0..3 {
        if j != i && k[i] > 0.0 {
            k[j] = (r[(i, j)] + r[(j, i)]) / (4.0 * k[i]);
        }
    }
    let kn = k.norm();
    if kn > 0.0 {
        k /= kn;
    }
    // keep the sign consistent with v where it is informative
    if k.dot(&v) < 0.0 {
        k = -k;
    }
    k * theta
}

/// The 6-D task error e = (p − p_d; −log(R_d Rᵀ)) used by the task-space laws.
#[must_use]
pub fn task_error(
    p: &Vector3<f64>,
    r: &Matrix3<f64>,
    p_d: &Vector3<f64>,
    r_d: &Matrix3<f64>,
) -> SVector<f64, 6> {
    let rot = rotation_vector(&(r_d * r.transpose()));
    let e = p - p_d;
    SVector::from([e.x, e.y, e.z, -rot.x, -rot.y, -rot.z])
}

/// How the task-space inverse dynamics inverts J: its damped-least-squares settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dls {
    /// Damped as the manipulability |det J| falls below `epsilon`, with λ² up to
    /// `lambda_max`² ([`dls_damping`]: Nakamura & Hanafusa 1986).
    Manipulability {
        /// The manipulability below which it damps (> 0).
        epsilon: f64,
        /// λ_max (> 0).
        lambda_max: f64,
    },
    /// The damping λ² given, a singularity region's (Sharifi et al. eqs. (30)–(31)): 0 is
    /// the plain inverse, `fallback_sq` where J is exactly singular.
    Given {
        /// λ² (0: J⁻¹).
        lambda_sq: f64,
        /// λ² where the inverse does not exist.
        fallback_sq: f64,
    },
}

impl Dls {
    /// The thesis controllers' default: ε = 1e-3, λ_max = 0.05.
    pub const NAKAMURA: Self = Self::Manipulability {
        epsilon: 1e-3,
        lambda_max: 0.05,
    };

    /// J⁺x with these settings, and the λ² used (`None`: no inverse exists).
    #[must_use]
    pub fn solve(
        &self,
        j: &SMatrix<f64, 6, 6>,
        x: &SVector<f64, 6>,
    ) -> Option<(SVector<f64, 6>, f64)> {
        let inv = match *self {
            Self::Manipulability {
                epsilon,
                lambda_max,
            } => {
                let lam = dls_damping(manipulability(j), epsilon, lambda_max);
                damped_pseudo_inverse(j, lam).map(|ji| (ji, lam))
            }
            Self::Given {
                lambda_sq,
                fallback_sq,
            } => if lambda_sq > 0.0 {
                damped_pseudo_inverse(j, lambda_sq).map(|ji| (ji, lambda_sq))
            } else {
                j.try_inverse().map(|ji| (ji, 0.0))
            }
            .or_else(|| damped_pseudo_inverse(j, fallback_sq).map(|ji| (ji, fallback_sq))),
        };
        inv.map(|(ji, lam)| (ji * x, lam))
    }
}

/// Task-space inverse dynamics, the one implementation every controller uses: the joint
/// acceleration q̈ = J⁺(ẍ − J̇q̇) that realises the tip acceleration ẍ (Blokkum eq. (4.33);
/// Sharifi et al. eq. (22), J⁺ damped by `dls`), J and J̇ at the state; with the λ² used.
/// The torque is then τ = M(q) q̈ + C(q, q̇) q̇ + g(q) (RNEA at q̈). `None`: J⁺ does not
/// exist; the callers then command no acceleration (the bias torque) and report
/// `Status::Singular`.
#[must_use]
pub fn joint_acceleration(
    j: &SMatrix<f64, 6, 6>,
    jd: &SMatrix<f64, 6, 6>,
    qd: &SVector<f64, 6>,
    a_x: &SVector<f64, 6>,
    dls: &Dls,
) -> Option<(SVector<f64, 6>, f64)> {
    dls.solve(j, &(a_x - jd * qd))
}

/// Task-space inverse dynamics control of a 6-joint arm.
#[derive(Debug, Clone)]
pub struct TaskId {
    model: Model<6>,
    data: Data<6>,
    k0: SVector<f64, 6>,
    k1: SVector<f64, 6>,
    /// How J is inverted.
    dls: Dls,
    last: SVector<f64, 6>,
}

impl TaskId {
    /// Configure with six task-space natural frequencies [rad/s] (x, y, z, rx, ry, rz), the
    /// manipulability ε below which DLS damps (> 0) and λ_max.
    ///
    /// # Errors
    /// As [`gains_from_omega`]; `dls_epsilon`/`dls_lambda_max` ≤ 0.
    pub fn new(
        model: Model<6>,
        omega: SVector<f64, 6>,
        dls_epsilon: f64,
        dls_lambda_max: f64,
    ) -> Result<Self, RehabError> {
        let (k0, k1) = gains_from_omega(&omega)?;
        positive("dls_epsilon", dls_epsilon)?;
        positive("dls_lambda_max", dls_lambda_max)?;
        let data = Data::new(&model);
        Ok(Self {
            model,
            data,
            k0,
            k1,
            dls: Dls::Manipulability {
                epsilon: dls_epsilon,
                lambda_max: dls_lambda_max,
            },
            last: SVector::zeros(),
        })
    }

    /// One sample: joint state in, joint torques [N·m] out.
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        r: &TaskReference,
    ) -> (SVector<f64, 6>, Status) {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(r.position_m.as_slice())
            && all_finite(r.rotation.as_slice())
            && all_finite(r.twist.as_slice())
            && all_finite(r.accel.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let jd = *self.model.jacobian_dot(&mut self.data, q, qd);
        let j = self.data.jacobian;
        let e = task_error(
            &self.data.tip_pos,
            &self.data.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let ed = j * qd - r.twist;
        let a_x = r.accel - self.k0.component_mul(&e) - self.k1.component_mul(&ed);
        let (status, a_q) = match joint_acceleration(&j, &jd, qd, &a_x, &self.dls) {
            Some((a_q, lam)) => (
                if lam > 0.0 {
                    Status::Singular
                } else {
                    Status::Ok
                },
                a_q,
            ),
            None => (Status::Singular, SVector::zeros()),
        };
        self.last = self.model.rnea(&mut self.data, q, qd, &a_q);
        (self.last, status)
    }
}

/// The 6×6 selection matrix S of Raibert & Craig (Blokkum eq. (3.4)) expressed in the base
/// frame from a diagonal selection in a constraint frame: S_base = R S Rᵀ per 3×3 block.
#[must_use]
pub fn selection_in_base(
    select: &SVector<f64, 6>,
    base_from_constraint: &Matrix3<f64>,
) -> SMatrix<f64, 6, 6> {
    let r = base_from_constraint;
    let sl = Matrix3::from_diagonal(&Vector3::new(select[0], select[1], select[2]));
    let sa = Matrix3::from_diagonal(&Vector3::new(select[3], select[4], select[5]));
    let mut s = SMatrix::<f64, 6, 6>::zeros();
    s.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(r * sl * r.transpose()));
    s.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(r * sa * r.transpose()));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::ur5::ur5_model;

    /// The one task-space inverse dynamics realises the tip acceleration, J q̈ + J̇ q̇ = ẍ to
    /// 1e-9, with either damping away from a singularity (where both are the plain inverse);
    /// at the wrist singularity the manipulability damping is on (λ² > 0) and the plain
    /// inverse falls back to its given damping.
    #[test]
    fn the_joint_acceleration_realises_the_tip_acceleration() {
        let m = ur5_model().unwrap();
        let mut d = Data::new(&m);
        let q = SVector::from([0.3, -1.2, 1.4, -1.7, -1.5, 0.4]);
        let qd = SVector::from([0.2, -0.1, 0.3, 0.1, -0.2, 0.25]);
        let a = SVector::from([0.5, -0.2, 0.3, 0.1, 0.4, -0.3]);
        let jd = *m.jacobian_dot(&mut d, &q, &qd);
        let j = d.jacobian;
        for dls in [
            Dls::NAKAMURA,
            Dls::Given {
                lambda_sq: 0.0,
                fallback_sq: 0.01,
            },
        ] {
            let (qdd, lam) = joint_acceleration(&j, &jd, &qd, &a, &dls).unwrap();
            assert_eq!(lam, 0.0);
            assert!((j * qdd + jd * qd - a).norm() < 1e-9, "{dls:?}");
        }
        // q5 = 0: the wrist singularity
        let qs = SVector::from([0.3, -1.2, 1.4, -1.7, 0.0, 0.4]);
        let jd = *m.jacobian_dot(&mut d, &qs, &qd);
        let j = d.jacobian;
        let (_, lam) = joint_acceleration(&j, &jd, &qd, &a, &Dls::NAKAMURA).unwrap();
        assert!(lam > 0.0);
        let given = Dls::Given {
            lambda_sq: 0.0,
            fallback_sq: 0.01,
        };
        let (v, lam) = joint_acceleration(&j, &jd, &qd, &a, &given).unwrap();
        assert!(v.iter().all(|x| x.is_finite()));
        assert!(lam == 0.0 || lam == 0.01);
    }
}
