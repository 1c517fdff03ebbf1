//! The UR5's own geometry: its standard DH table, a [`Model`] built from it, closed-form
//! singularity measures, damped least squares, and analytic inverse kinematics with all
//! eight solutions.
//!
//! DH convention (Blokkum eq. (4.1)): A_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i), θ_i = q_i.
//! Values: Universal Robots' published "DH parameters for calculations of kinematics and
//! dynamics" for the UR5 (CB3), see `shared/reference/ur5.md`; the thesis rounds them
//! (tables 4.1–4.2).
//!
//! **Singularities of the UR5.** The UR5 has no spherical wrist, so the PUMA conditions of
//! Sharifi et al. eqs. (25)–(27) do not apply. Expanding the determinant of the geometric
//! Jacobian (at the flange, base frame) gives
//!
//! ```text
//! det J = a2·a3·s3·s5·(a2·c2 + a3·c23 + d5·s234)
//! ```
//!
//! (checked numerically in the tests), hence three conditions:
//! - elbow: s3 = 0, the arm fully stretched or folded (cf. the PUMA's γb, eq. (25));
//! - wrist: s5 = 0, axes 4 and 6 parallel (cf. γw, eq. (27));
//! - shoulder: a2·c2 + a3·c23 + d5·s234 = 0 [m], the wrist point (origin of frame 5
//!   projected along the shoulder offset) on the axis of joint 1 (cf. γi, eq. (26)).

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};

use super::model::{BodyInertia, Data, JointModel, Model};
use crate::error::RehabError;

/// The UR5 DH parameters [m] and link twists [rad].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Dh {
    /// d_i [m].
    pub d: [f64; 6],
    /// a_i [m].
    pub a: [f64; 6],
    /// α_i [rad].
    pub alpha: [f64; 6],
}

/// The UR5 (CB3) DH table.
pub const UR5_DH: Ur5Dh = Ur5Dh {
    d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
    a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
    alpha: [
        core::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
        core::f64::consts::FRAC_PI_2,
        -core::f64::consts::FRAC_PI_2,
        0.0,
    ],
};

/// UR5 link masses [kg] (reference table "Dynamics — per DH link frame").
pub const UR5_MASS_KG: [f64; 6] = [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879];

/// UR5 centres of mass in DH frame i [m]. Link 3 uses UR's published 0.15 m (the thesis
/// has 0.1199 m).
pub const UR5_COM_DH_M: [[f64; 3]; 6] = [
    [0.0, -0.02561, 0.00193],
    [0.2125, 0.0, 0.11336],
    [0.15, 0.0, 0.0265],
    [0.0, -0.0018, 0.01634],
    [0.0, 0.0018, 0.01634],
    [0.0, 0.0, -0.001159],
];

/// UR5 inertias about the centre of mass in DH frame i [kg·m²] (thesis appendix C; I5 and
/// I6 as printed there: I5 = I4, I6 = 0.0001·1).
pub const UR5_INERTIA_DH: [[[f64; 3]; 3]; 6] = [
    [[0.0067, 0.0, 0.0], [0.0, 0.0064, 0.0], [0.0, 0.0, 0.0067]],
    [[0.0149, 0.0, 0.0], [0.0, 0.3564, 0.0], [0.0, 0.0, 0.3553]],
    [
        [0.0025, 0.0, 0.0034],
        [0.0, 0.0551, 0.0],
        [0.0034, 0.0, 0.0546],
    ],
    [[0.0012, 0.0, 0.0], [0.0, 0.0012, 0.0], [0.0, 0.0, 0.0009]],
    [[0.0012, 0.0, 0.0], [0.0, 0.0012, 0.0], [0.0, 0.0, 0.0009]],
    [[0.0001, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.0001]],
];

/// Joint torque limits [N·m]: size-3 joints 150, wrist joints 28 (UR5 data sheet).
pub const UR5_EFFORT_NM: [f64; 6] = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];

/// Joint speed limit [rad/s] (π on every joint).
pub const UR5_VELOCITY_RAD_PER_S: f64 = core::f64::consts::PI;

/// One DH transform A(θ, d, a, α) (Blokkum eq. (4.1)).
#[must_use]
pub fn dh_transform(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    #[rustfmt::skip]
    let m = Matrix4::new(
        ct, -st * ca, st * sa, a * ct,
        st, ct * ca, -ct * sa, a * st,
        0.0, sa, ca, d,
        0.0, 0.0, 0.0, 1.0,
    );
    m
}

/// The fixed part F_i = Tz(d_i)·Tx(a_i)·Rx(α_i) of A_i as an isometry.
#[must_use]
pub fn dh_fixed(dh: &Ur5Dh, i: usize) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(dh.a[i], 0.0, dh.d[i]),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), dh.alpha[i]),
    )
}

/// Forward kinematics by the DH product T_6^0 = A_1⋯A_6 (Blokkum eq. (4.2)): the flange
/// (DH frame 6) in the base (DH frame 0).
#[must_use]
pub fn fk_dh(dh: &Ur5Dh, q: &[f64; 6]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    for i in 0..6 {
        t *= dh_transform(q[i], dh.d[i], dh.a[i], dh.alpha[i]);
    }
    t
}

/// The UR5 [`Model`] built from the DH table and the reference mass properties; the tip is
/// the flange (DH frame 6). Body i's frame is DH frame i−1 rotated by q_i, so the DH frame i
/// sits at F_i in it and the reference centres of mass and inertias are mapped through F_i.
///
/// # Errors
/// Never for the built-in values; the signature matches [`Model::new`].
pub fn ur5_model() -> Result<Model<6>, RehabError> {
    let dh = UR5_DH;
    let mut joints = [JointModel {
        parent_from_joint: Isometry3::identity(),
        axis: Vector3::z_axis(),
        lower_rad: -2.0 * core::f64::consts::PI,
        upper_rad: 2.0 * core::f64::consts::PI,
        velocity_limit_rad_per_s: UR5_VELOCITY_RAD_PER_S,
        effort_limit_nm: 0.0,
    }; 6];
    let mut bodies = [BodyInertia {
        mass_kg: 0.0,
        com_m: Vector3::zeros(),
        inertia_com: Matrix3::zeros(),
    }; 6];
    for i in 0..6 {
        if i > 0 {
            joints[i].parent_from_joint = dh_fixed(&dh, i - 1);
        }
        joints[i].effort_limit_nm = UR5_EFFORT_NM[i];
        let f = dh_fixed(&dh, i);
        let c = f * nalgebra::Point3::from(Vector3::from(UR5_COM_DH_M[i]));
        let r = f.rotation.to_rotation_matrix();
        let idh = Matrix3::from_fn(|a, b| UR5_INERTIA_DH[i][a][b]);
        bodies[i] = BodyInertia {
            mass_kg: UR5_MASS_KG[i],
            com_m: c.coords,
            inertia_com: r.matrix() * idh * r.matrix().transpose(),
        };
    }
    Model::new(joints, bodies, dh_fixed(&dh, 5))
}

/// Closed-form singularity measures of the UR5 (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Singularity {
    /// Shoulder: a2·c2 + a3·c23 + d5·s234 [m]; zero at the shoulder singularity.
    pub shoulder_m: f64,
    /// Elbow: sin q3 [1]; zero with the arm stretched or folded.
    pub elbow: f64,
    /// Wrist: sin q5 [1]; zero with axes 4 and 6 parallel.
    pub wrist: f64,
}

impl Ur5Singularity {
    /// The measures at q.
    ///
    /// From the joints' own sines and cosines by the angle-sum identities (c23 = c2c3 − s2s3,
    /// s234 = s23c4 + c23s4): the same memoised values the model's kinematics of this q
    /// take ([`super::model`]), so a step that has already run them pays no trigonometry here.
    #[must_use]
    pub fn at(dh: &Ur5Dh, q: &SVector<f64, 6>) -> Self {
        let (s2, c2) = super::model::joint_trig(q[1]);
        let (s3, c3) = super::model::joint_trig(q[2]);
        let (s4, c4) = super::model::joint_trig(q[3]);
        let (s5, _) = super::model::joint_trig(q[4]);
        let (s23, c23) = (s2 * c3 + c2 * s3, c2 * c3 - s2 * s3);
        let s234 = s23 * c4 + c23 * s4;
        Self {
            shoulder_m: dh.a[1] * c2 + dh.a[2] * c23 + dh.d[4] * s234,
            elbow: s3,
            wrist: s5,
        }
    }

    /// det J at the flange from the measures: a2·a3·s3·s5·shoulder.
    #[must_use]
    pub fn det_jacobian(&self, dh: &Ur5Dh) -> f64 {
        dh.a[1] * dh.a[2] * self.elbow * self.wrist * self.shoulder_m
    }

    /// The smallest of the three measures, each divided by its neighbourhood size ε
    /// (`eps = [shoulder_m, elbow, wrist]`): below 1 means inside a neighbourhood.
    #[must_use]
    pub fn normalized_min(&self, eps: &[f64; 3]) -> f64 {
        (self.shoulder_m.abs() / eps[0])
            .min(self.elbow.abs() / eps[1])
            .min(self.wrist.abs() / eps[2])
    }
}

/// Yoshikawa's manipulability index w = √det(J Jᵀ) (for a square J, |det J|).
#[must_use]
pub fn manipulability<const N: usize>(j: &SMatrix<f64, 6, N>) -> f64 {
    if N == 6 {
        let mut sq = SMatrix::<f64, 6, 6>::zeros();
        for c in 0..6 {
            for r in 0..6 {
                sq[(r, c)] = j[(r, c)];
            }
        }
        sq.determinant().abs()
    } else {
        (j * j.transpose()).determinant().max(0.0).sqrt()
    }
}

/// The damping λ² of damped least squares from the distance to the singularity:
/// λ² = λ_max²·(1 − (m/ε)²) inside the neighbourhood m < ε, 0 outside (Nakamura & Hanafusa
/// 1986; Sharifi et al. eq. (30) with m_s1 = 1 inside Ω1).
#[must_use]
pub fn dls_damping(measure: f64, epsilon: f64, lambda_max: f64) -> f64 {
    let m = measure.abs();
    if m >= epsilon {
        0.0
    } else {
        let r = m / epsilon;
        lambda_max * lambda_max * (1.0 - r * r)
    }
}

/// Damped least-squares inverse J† = (JᵀJ + λ² I)⁻¹ Jᵀ (Sharifi et al. eq. (30)).
/// Returns `None` when JᵀJ + λ²I is not positive definite (λ = 0 at a singularity).
#[must_use]
pub fn damped_pseudo_inverse<const N: usize>(
    j: &SMatrix<f64, 6, N>,
    lambda_sq: f64,
) -> Option<SMatrix<f64, N, 6>> {
    let jtj = j.transpose() * j + SMatrix::<f64, N, N>::identity() * lambda_sq;
    let chol = jtj.cholesky()?;
    let mut out = j.transpose();
    chol.solve_mut(&mut out);
    Some(out)
}

/// The eight analytic IK solutions of the UR5 for a flange pose in the base frame
/// (geometric derivation in DH frame 1; cf. Hawkins 2013, "Analytic inverse kinematics for
/// the Universal Robots UR-5/UR-10 arms"). `valid[k]` is false where branch k does not exist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    /// Joint angles [rad] per branch (shoulder ±, wrist ±, elbow ±), wrapped to (−π, π].
    pub q: [SVector<f64, 6>; 8],
    /// Which branches exist.
    pub valid: [bool; 8],
}

fn wrap(a: f64) -> f64 {
    let pi = core::f64::consts::PI;
    let mut x = a % (2.0 * pi);
    if x > pi {
        x -= 2.0 * pi;
    } else if x <= -pi {
        x += 2.0 * pi;
    }
    x
}

/// At the wrist singularity: the q234 nearest to `hint` [rad] for which joint 4's origin
/// o4 = o5 − d5·z4(q234) lies in the elbow's annulus |a2 − a3| ≤ |o4| ≤ a2 + a3 (planar
/// coordinates (x, y) of o5 in DH frame 1). |o4|² = ρ² + d5² − 2·d5·ρ·sin(q234 − β) with
/// (ρ, β) the polar coordinates of o5, so the annulus is an interval of sin(q234 − β).
fn reachable_q234(hint: f64, x: f64, y: f64, d5: f64, a2: f64, a3: f64) -> f64 {
    let rho = x.hypot(y);
    if rho * d5.abs() < 1e-12 {
        return hint;
    }
    let beta = y.atan2(x);
    let k = 2.0 * d5 * rho;
    let base = rho * rho + d5 * d5;
    let (lo, hi) = (
        (base - (a2 + a3) * (a2 + a3)) / k,
        (base - (a2 - a3) * (a2 - a3)) / k,
    );
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let s = (hint - beta).sin();
    if (lo..=hi).contains(&s) {
        return hint;
    }
    let target = if s < lo { lo } else { hi };
    if !(-1.0..=1.0).contains(&target) {
        return hint;
    }
    let a = target.asin();
    let c1 = beta + a;
    let c2 = beta + core::f64::consts::PI - a;
    if wrap(c1 - hint).abs() <= wrap(c2 - hint).abs() {
        c1
    } else {
        c2
    }
}

/// All IK solutions of `base_from_flange` (DH frame 6 in DH frame 0). At the wrist
/// singularity (s5 = 0) q6 is not determined; `q6_hint` [rad] is used there.
#[must_use]
pub fn inverse_kinematics(
    dh: &Ur5Dh,
    base_from_flange: &Matrix4<f64>,
    q6_hint: f64,
) -> IkSolutions {
    let mut out = IkSolutions {
        q: [SVector::zeros(); 8],
        valid: [false; 8],
    };
    let (d1, a2, a3, d4, d5, d6) = (dh.d[0], dh.a[1], dh.a[2], dh.d[3], dh.d[4], dh.d[5]);
    let t = base_from_flange;
    let p06 = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    let z6 = Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
    let p05 = p06 - z6 * d6;
    let r = (p05.x * p05.x + p05.y * p05.y).sqrt();
    // r = |d4| is the shoulder singularity itself: rounding must not push it outside
    if r < d4.abs() - 1e-9 {
        return out;
    }
    let phi = p05.y.atan2(p05.x);
    let asn = (d4 / r.max(d4.abs())).clamp(-1.0, 1.0).asin();
    let q1s = [phi + asn, phi + core::f64::consts::PI - asn];
    let mut k = 0;
    for q1 in q1s {
        let a1 = dh_transform(q1, d1, 0.0, dh.alpha[0]);
        let Some(a1inv) = a1.try_inverse() else {
            k += 4;
            continue;
        };
        let t16 = a1inv * t;
        let p16 = Vector3::new(t16[(0, 3)], t16[(1, 3)], t16[(2, 3)]);
        // c5 from the rotation, R16 = Rz(q234)·Ry(−q5)·Rz(q6): third row (s5 c6, −s5 s6, c5).
        // atan2 of the row keeps q5 exact near the wrist singularity, where acos would not.
        let s5_abs = (t16[(2, 0)] * t16[(2, 0)] + t16[(2, 1)] * t16[(2, 1)]).sqrt();
        let c5 = t16[(2, 2)];
        // the position fixes the same c5: p16_z = d4 + d6·c5 (a pose from FK satisfies it)
        if ((p16.z - d4) / d6 - c5).abs() > 1e-6 {
            k += 4;
            continue;
        }
        let base5 = s5_abs.atan2(c5);
        for q5 in [base5, -base5] {
            let s5 = q5.sin();
            let z6_1 = Vector3::new(t16[(0, 2)], t16[(1, 2)], t16[(2, 2)]);
            let o5 = p16 - z6_1 * d6;
            let (q6, q234) = if s5_abs < 1e-12 {
                // wrist singular: R16 = Rz(q234 + q6) for c5 = 1 and Rz(q234 − q6)·Ry(π)
                // for c5 = −1, so only the sum is fixed. q6 follows the hint, unless the
                // q234 it implies puts joint 4 out of the elbow's reach: then q234 moves to
                // the nearest angle that is within it (a stretched or folded elbow).
                let pi = core::f64::consts::PI;
                let sum = t16[(1, 0)].atan2(t16[(0, 0)]);
                let hint234 = if c5 > 0.0 {
                    sum - q6_hint
                } else {
                    sum - pi + q6_hint
                };
                let q234 = reachable_q234(hint234, o5.x, o5.y, d5, a2, a3);
                let q6 = if c5 > 0.0 {
                    sum - q234
                } else {
                    q234 - sum + pi
                };
                (q6, q234)
            } else {
                let q6 = (-t16[(2, 1)] / s5).atan2(t16[(2, 0)] / s5);
                let q234 = (-t16[(1, 2)] / s5).atan2(-t16[(0, 2)] / s5);
                (q6, q234)
            };
            let z4 = Vector3::new(q234.sin(), -q234.cos(), 0.0);
            let o4 = o5 - z4 * d5;
            let (px, py) = (o4.x, o4.y);
            let c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
            if c3.abs() > 1.0 + 1e-12 {
                k += 2;
                continue;
            }
            let base3 = c3.clamp(-1.0, 1.0).acos();
            for q3 in [base3, -base3] {
                let s3 = q3.sin();
                let q2 = py.atan2(px) - (a3 * s3).atan2(a2 + a3 * c3);
                let q4 = q234 - q2 - q3;
                out.q[k] = SVector::<f64, 6>::from([
                    wrap(q1),
                    wrap(q2),
                    wrap(q3),
                    wrap(q4),
                    wrap(q5),
                    wrap(q6),
                ]);
                out.valid[k] = true;
                k += 1;
            }
        }
    }
    out
}

/// How closely an IK result reproduces its pose: the largest entry of FK(q) − T
/// (metres in the position column, dimensionless in the rotation block).
pub const IK_TOLERANCE: f64 = 1e-9;

/// How far a pose's rotation block may be from a rotation: the largest entry of RᵀR − I.
pub const POSE_ROTATION_TOLERANCE: f64 = 1e-9;

/// Checks that `t` is a rigid transform: every entry finite, the bottom row (0, 0, 0, 1),
/// and the rotation block orthonormal within [`POSE_ROTATION_TOLERANCE`] with det +1.
///
/// # Errors
/// [`RehabError::OutOfRange`] for `field`, with the offending entry or deviation as value.
pub fn check_pose(t: &Matrix4<f64>, field: &'static str) -> Result<(), RehabError> {
    if let Some(v) = t.iter().find(|v| !v.is_finite()) {
        return Err(RehabError::out_of_range(
            field,
            *v,
            "a rigid transform with finite entries",
        ));
    }
    let bottom = (t[(3, 0)].abs())
        .max(t[(3, 1)].abs())
        .max(t[(3, 2)].abs())
        .max((t[(3, 3)] - 1.0).abs());
    if bottom > POSE_ROTATION_TOLERANCE {
        return Err(RehabError::out_of_range(
            field,
            bottom,
            "a rigid transform: bottom row (0, 0, 0, 1) within 1e-9",
        ));
    }
    let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
    let dev = (r.transpose() * r - Matrix3::identity()).abs().max();
    if dev > POSE_ROTATION_TOLERANCE {
        return Err(RehabError::out_of_range(
            field,
            dev,
            "a rotation block with RᵀR = I within 1e-9 (the largest entry of RᵀR − I is given)",
        ));
    }
    let det = r.determinant();
    if det < 0.0 {
        return Err(RehabError::out_of_range(
            field,
            det,
            "a proper rotation block (det +1, not a reflection)",
        ));
    }
    Ok(())
}

/// The flange pose and the geometric Jacobian (base frame, linear rows first) from the DH
/// table: column i is (z_{i−1} × (p − o_{i−1}), z_{i−1}) (Blokkum eqs. (4.7)–(4.10)).
#[must_use]
pub fn fk_jacobian_dh(dh: &Ur5Dh, q: &SVector<f64, 6>) -> (Matrix4<f64>, SMatrix<f64, 6, 6>) {
    let mut t = Matrix4::identity();
    let mut z = [Vector3::zeros(); 6];
    let mut o = [Vector3::zeros(); 6];
    for i in 0..6 {
        z[i] = Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
        o[i] = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        t *= dh_transform(q[i], dh.d[i], dh.a[i], dh.alpha[i]);
    }
    let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    for i in 0..6 {
        j.fixed_view_mut::<3, 1>(0, i)
            .copy_from(&z[i].cross(&(p - o[i])));
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z[i]);
    }
    (t, j)
}

/// Newton polishing of an IK branch on the forward kinematics `fkj` (pose and geometric
/// Jacobian, base frame): damped least squares steps on the pose error (position, and the
/// rotation vector of R_target·Rᵀ), at most 12 of them. Returns the best joint vector met
/// and its residual (largest entry of FK(q) − T). Analytic branches near a singularity
/// lose digits to `asin`/`acos`; this brings them back to the pose's own precision.
fn polish(
    t: &Matrix4<f64>,
    q0: &SVector<f64, 6>,
    mut fkj: impl FnMut(&SVector<f64, 6>) -> (Matrix4<f64>, SMatrix<f64, 6, 6>),
) -> (SVector<f64, 6>, f64) {
    let rt: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
    let pt = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    let mut q = *q0;
    let mut best = (q, f64::INFINITY);
    for _ in 0..12 {
        let (tk, j) = fkj(&q);
        let res = (tk - t).abs().max();
        if !res.is_finite() {
            break;
        }
        if res < best.1 {
            best = (q, res);
        }
        if res < 1e-14 {
            break;
        }
        let rk: Matrix3<f64> = tk.fixed_view::<3, 3>(0, 0).into_owned();
        let w = Rotation3::from_matrix_unchecked(rt * rk.transpose()).scaled_axis();
        let p = Vector3::new(tk[(0, 3)], tk[(1, 3)], tk[(2, 3)]);
        let mut e = SVector::<f64, 6>::zeros();
        e.fixed_view_mut::<3, 1>(0, 0).copy_from(&(pt - p));
        e.fixed_view_mut::<3, 1>(3, 0).copy_from(&w);
        let jt = j.transpose();
        let Some(ch) = (jt * j + SMatrix::<f64, 6, 6>::identity() * 1e-12).cholesky() else {
            break;
        };
        q += ch.solve(&(jt * e));
    }
    best
}

/// Each angle of `q` as the representative nearest to `q_current`, and the squared distance.
fn nearest_representative(
    q: &SVector<f64, 6>,
    q_current: &SVector<f64, 6>,
) -> (SVector<f64, 6>, f64) {
    let mut out = *q;
    let mut dist = 0.0;
    for i in 0..6 {
        let d = wrap(q[i] - q_current[i]);
        out[i] = q_current[i] + d;
        dist += d * d;
    }
    (out, dist)
}

fn check_seed(q: &SVector<f64, 6>) -> Result<(), RehabError> {
    match q.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(RehabError::out_of_range(
            "q_current",
            *v,
            "six finite joint angles [rad]",
        )),
        None => Ok(()),
    }
}

/// The IK solution nearest to `q_current` (each angle compared modulo 2π, and returned
/// as the representative nearest to the current angle). Every analytic branch is polished
/// by Newton steps on the DH kinematics and kept only if it reproduces the pose within
/// [`IK_TOLERANCE`], so a result is always a solution.
///
/// # Errors
/// [`RehabError::OutOfRange`] for a pose that is not a rigid transform ([`check_pose`], field
/// `pose`) or a non-finite `q_current`; [`RehabError::Unreachable`] when no branch reproduces
/// the pose.
pub fn inverse_kinematics_nearest(
    dh: &Ur5Dh,
    base_from_flange: &Matrix4<f64>,
    q_current: &SVector<f64, 6>,
) -> Result<SVector<f64, 6>, RehabError> {
    check_pose(base_from_flange, "pose")?;
    check_seed(q_current)?;
    let sols = inverse_kinematics(dh, base_from_flange, q_current[5]);
    nearest_verified(base_from_flange, valid_branches(&sols), q_current, |q| {
        fk_jacobian_dh(dh, q)
    })
    .ok_or(RehabError::Unreachable {
        what: "pose: no joint vector reproduces it within 1e-9 (outside the UR5 workspace)",
    })
}

/// The branches that exist.
fn valid_branches(sols: &IkSolutions) -> impl Iterator<Item = SVector<f64, 6>> + '_ {
    sols.q
        .iter()
        .zip(sols.valid)
        .filter_map(|(q, v)| v.then_some(*q))
}

/// Of the `seeds`, polished on `fkj`, those that reproduce `t` within [`IK_TOLERANCE`]: the
/// one nearest to `q_current` (angles as their representatives nearest to it).
fn nearest_verified(
    t: &Matrix4<f64>,
    seeds: impl Iterator<Item = SVector<f64, 6>>,
    q_current: &SVector<f64, 6>,
    mut fkj: impl FnMut(&SVector<f64, 6>) -> (Matrix4<f64>, SMatrix<f64, 6, 6>),
) -> Option<SVector<f64, 6>> {
    let mut best: Option<(f64, SVector<f64, 6>)> = None;
    for seed in seeds {
        let (q, res) = polish(t, &seed, &mut fkj);
        if res > IK_TOLERANCE {
            continue;
        }
        let (q, dist) = nearest_representative(&q, q_current);
        if best.as_ref().is_none_or(|(b, _)| dist < *b) {
            best = Some((dist, q));
        }
    }
    best.map(|(_, q)| q)
}

/// IK of `model`'s own tip (any fixed frame after the UR5's sixth joint, e.g. a tool or
/// the orthosis handle) nearest to `q_current`. The tip's offset from the DH flange,
/// O = fk_dh(q)⁻¹·FK_model(q) at `q_current`, maps the target to a flange pose T·O⁻¹
/// whose analytic branches seed Newton steps on the model's own kinematics; a branch (or
/// `q_current` itself) is accepted only if the model's FK reproduces `base_from_tip`
/// within [`IK_TOLERANCE`]. A chain that is not a UR5 therefore gets a verified answer
/// or [`RehabError::Unreachable`], never an unchecked one.
///
/// # Errors
/// As [`inverse_kinematics_nearest`].
pub fn inverse_kinematics_of(
    model: &Model<6>,
    data: &mut Data<6>,
    base_from_tip: &Matrix4<f64>,
    q_current: &SVector<f64, 6>,
) -> Result<SVector<f64, 6>, RehabError> {
    check_pose(base_from_tip, "pose")?;
    check_seed(q_current)?;
    let dh = &UR5_DH;
    let tip_now = model.tip_pose(data, q_current).to_homogeneous();
    let flange_now = fk_dh(dh, &(*q_current).into());
    let Some(flange_inv) = flange_now.try_inverse() else {
        return Err(RehabError::Numerical {
            what: "the flange pose at q_current",
        });
    };
    let offset = flange_inv * tip_now;
    let Some(offset_inv) = offset.try_inverse() else {
        return Err(RehabError::Numerical {
            what: "the tip offset from the flange",
        });
    };
    let sols = inverse_kinematics(dh, &(base_from_tip * offset_inv), q_current[5]);
    let seeds = valid_branches(&sols).chain(core::iter::once(*q_current));
    nearest_verified(base_from_tip, seeds, q_current, |q| {
        let j = *model.jacobian(data, q);
        (data.base_from_tip().to_homogeneous(), j)
    })
    .ok_or(RehabError::Unreachable {
        what: "pose: no joint vector of this chain reproduces it within 1e-9",
    })
}

/// The flange pose as a 4×4 matrix from an isometry.
#[must_use]
pub fn to_matrix(iso: &Isometry3<f64>) -> Matrix4<f64> {
    iso.to_homogeneous()
}
