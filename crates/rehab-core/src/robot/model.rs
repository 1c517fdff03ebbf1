//! A fixed-base serial arm with N revolute joints: the model (built once, never changed by an
//! algorithm) and its data (sized once, holds every intermediate), as in Pinocchio's
//! Model/Data split. No call after [`Data::new`] allocates.
//!
//! Frames: the base frame is the root link's frame (for the UR5, DH frame 0). Body i's frame
//! is joint i's frame rotated by q_i about the joint axis. All spatial quantities inside the
//! algorithms are expressed in the base frame at its origin (Featherstone 2008, §2).
//!
//! Algorithms and where they come from:
//! - forward kinematics, T_n^0 = A_1 ⋯ A_n (Blokkum eqs. (4.1)–(4.3));
//! - geometric Jacobian, columns (z_{i−1} × (o_n − o_{i−1}); z_{i−1}) (Blokkum eqs.
//!   (4.7)–(4.10)), its time derivative, and the Jacobian of any point on any link (eqs.
//!   (4.16)–(4.18));
//! - analytic Jacobian with ZYZ Euler angles (eqs. (4.11)–(4.15));
//! - inverse dynamics by the recursive Newton–Euler algorithm (Featherstone Table 5.1), the
//!   mass matrix D(q) by the composite-rigid-body algorithm (Featherstone §6.2), g(q) as the
//!   gradient of the potential (eqs. (4.26)–(4.28));
//! - Coriolis matrix C(q, q̇) from the Christoffel symbols (eqs. (4.29)–(4.30)), with the
//!   partial derivatives ∂D/∂q_i in closed form, so Ṁ − 2C is skew-symmetric
//!   (Sharifi et al., Property 1);
//! - forward dynamics by solving D q̈ = τ − C q̇ − g with a fixed-size Cholesky factorisation;
//! - τ = Jᵀ F for an end-effector wrench (eqs. (3.5), (4.44)).

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Translation3, Unit, UnitQuaternion, Vector3};

use super::spatial::{Force, Motion, SpatialInertia};
use crate::error::RehabError;

/// One revolute joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointModel {
    /// Placement of the joint frame in the parent body frame (for joint 1: in the base).
    pub parent_from_joint: Isometry3<f64>,
    /// Unit rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit [rad] (−∞ for continuous joints).
    pub lower_rad: f64,
    /// Upper position limit [rad] (+∞ for continuous joints).
    pub upper_rad: f64,
    /// Speed limit [rad/s].
    pub velocity_limit_rad_per_s: f64,
    /// Torque limit [N·m].
    pub effort_limit_nm: f64,
}

/// Mass properties of one body, in its body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyInertia {
    /// Mass [kg].
    pub mass_kg: f64,
    /// Centre of mass in the body frame [m].
    pub com_m: Vector3<f64>,
    /// Inertia about the centre of mass, body-frame axes [kg·m²].
    pub inertia_com: Matrix3<f64>,
}

/// The model of an N-joint serial arm. Built once; the algorithms never change it. Joints
/// and bodies are read through accessors because the model caches what the hot paths need
/// (placements as rotation matrices, body inertias about the body origin).
#[derive(Debug, Clone, PartialEq)]
pub struct Model<const N: usize> {
    joints: [JointModel; N],
    bodies: [BodyInertia; N],
    last_from_tip: Isometry3<f64>,
    placement_rot: [Matrix3<f64>; N],
    placement_pos: [Vector3<f64>; N],
    axis_is_z: [bool; N],
    /// Placements that are signed permutations (P e_j = sign_j e_{idx_j}), the common case of
    /// DH-style frames (UR5: identity and Rx(±π/2)): transforms through them cost no products.
    perm: [Option<[(usize, f64); 3]>; N],
    perm_kind: [Perm; N],
    local_inertia: [SpatialInertia; N],
    tip_rot: Matrix3<f64>,
    tip_pos: Vector3<f64>,
    /// Gravity in the base frame [m/s²] (default (0, 0, −9.81)).
    pub gravity_m_per_s2: Vector3<f64>,
    /// Joint names (from the URDF, or `joint{i}`).
    #[cfg(feature = "std")]
    pub joint_names: Vec<String>,
    /// Named frames fixed to bodies: (name, body index or `None` for the base, body_from_frame).
    #[cfg(feature = "std")]
    pub frames: Vec<(String, Option<usize>, Isometry3<f64>)>,
    /// The links rigidly attached beyond the tip that the last body carries as payload (a URDF
    /// model's default, `BeyondTip`); empty for a bare chain.
    #[cfg(feature = "std")]
    pub payload_links: Vec<String>,
}

/// Everything the algorithms compute, sized once from the model.
#[derive(Debug, Clone)]
pub struct Data<const N: usize> {
    /// Body-frame rotations in the base frame (columns: body axes).
    pub rot: [Matrix3<f64>; N],
    /// Body-frame origins in the base frame [m].
    pub pos: [Vector3<f64>; N],
    /// Rotation of body i relative to its parent (placement · joint rotation); set by RNEA
    /// on chains without the structured fast path.
    pub rel_rot: [Matrix3<f64>; N],
    /// Tip rotation in the base frame.
    pub tip_rot: Matrix3<f64>,
    /// Tip position in the base frame [m].
    pub tip_pos: Vector3<f64>,
    /// Joint axes in the base frame (unit).
    pub axis: [Vector3<f64>; N],
    /// Points on the joint axes (joint-frame origins) in the base frame [m].
    pub origin: [Vector3<f64>; N],
    /// Motion subspaces S_i in the base frame.
    pub s: [Motion; N],
    /// Body inertias in the base frame.
    pub inertia: [SpatialInertia; N],
    /// Composite inertias of the subtrees i..N in the base frame.
    pub composite: [SpatialInertia; N],
    /// Body velocities (base frame).
    pub v: [Motion; N],
    /// Body accelerations (base frame, gravity included as a base acceleration).
    pub a: [Motion; N],
    /// Body forces.
    pub f: [Force; N],
    /// Mass matrix D(q) [kg·m²].
    pub mass_matrix: SMatrix<f64, N, N>,
    /// ∂D/∂q_i, one matrix per joint.
    pub dmass: [SMatrix<f64, N, N>; N],
    /// Coriolis matrix C(q, q̇).
    pub coriolis: SMatrix<f64, N, N>,
    /// Geometric Jacobian at the tip in the base frame, linear rows first.
    pub jacobian: SMatrix<f64, 6, N>,
    /// Its time derivative.
    pub jacobian_dot: SMatrix<f64, 6, N>,
    /// The joint angles [rad] whose (sin, cos) are in `trig`: every algorithm on the same q
    /// (the servo's Jacobian, mass matrix and bias; the supervisor's kinematics) takes the
    /// sines and cosines once (bitwise-equal angles only; NaN until the first call).
    trig_q: [f64; N],
    trig: [(f64, f64); N],
}

impl<const N: usize> Data<N> {
    /// Body frame i in the base frame (from the last kinematics call).
    #[must_use]
    pub fn base_from_body(&self, i: usize) -> Isometry3<f64> {
        iso(&self.rot[i], &self.pos[i])
    }

    /// Tip frame in the base frame (from the last kinematics call).
    #[must_use]
    pub fn base_from_tip(&self) -> Isometry3<f64> {
        iso(&self.tip_rot, &self.tip_pos)
    }

    /// Allocate data for `model` (stack-sized; this is the only constructor).
    #[must_use]
    pub fn new(_model: &Model<N>) -> Self {
        Self {
            rot: [Matrix3::identity(); N],
            pos: [Vector3::zeros(); N],
            rel_rot: [Matrix3::identity(); N],
            tip_rot: Matrix3::identity(),
            tip_pos: Vector3::zeros(),
            axis: [Vector3::zeros(); N],
            origin: [Vector3::zeros(); N],
            s: [Motion::zero(); N],
            inertia: [SpatialInertia::zero(); N],
            composite: [SpatialInertia::zero(); N],
            v: [Motion::zero(); N],
            a: [Motion::zero(); N],
            f: [Force::zero(); N],
            mass_matrix: SMatrix::zeros(),
            dmass: [SMatrix::zeros(); N],
            coriolis: SMatrix::zeros(),
            jacobian: SMatrix::zeros(),
            jacobian_dot: SMatrix::zeros(),
            trig_q: [f64::NAN; N],
            trig: [(f64::NAN, f64::NAN); N],
        }
    }

    /// (sin q, cos q) of joint i, from the cache when q is bitwise the last angle seen.
    #[inline]
    fn sincos(&mut self, i: usize, q: f64) -> (f64, f64) {
        if self.trig_q[i].to_bits() != q.to_bits() {
            self.trig[i] = joint_trig(q);
            self.trig_q[i] = q;
        }
        self.trig[i]
    }
}

/// (sin q, cos q) by libm's `sincos` (`cargo bench --bench robot -- joint_trig`: 10 ns a
/// pair, against 15 ns for its `sin` and `cos` apart, which give the same bits).
///
/// With `std`, memoised per thread in a 64-entry table keyed by the angle's bits: the plant,
/// the supervisor and the law of one session each keep their own [`Data`] and take the same
/// joint angles within a step, so only the first pays. The values are a pure function of
/// the bits, so a hit is the computation's own result; a collision only recomputes. The
/// table is a fixed array initialised at compile time: no allocation, no lock.
#[inline]
pub(crate) fn joint_trig(q: f64) -> (f64, f64) {
    #[cfg(feature = "std")]
    {
        use core::cell::Cell;
        std::thread_local! {
            // every entry starts as the angle +0.0 (bits 0) with its own sin 0 and cos 1
            static MEMO: [Cell<(u64, f64, f64)>; 64] =
                const { [const { Cell::new((0, 0.0, 1.0)) }; 64] };
        }
        let bits = q.to_bits();
        // Fibonacci hashing: the top six bits of the product spread nearby angles apart
        #[allow(clippy::cast_possible_truncation)]
        let slot = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as usize;
        MEMO.with(|m| {
            let (k, s, c) = m[slot].get();
            if k == bits {
                (s, c)
            } else {
                let (s, c) = libm::sincos(q);
                m[slot].set((bits, s, c));
                (s, c)
            }
        })
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sincos(q)
    }
}

fn iso(r: &Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*p), rot)
}

/// The signed permutation (idx_j, sign_j) with P e_j = sign_j e_{idx_j}, if P is one.
fn signed_permutation(p: &Matrix3<f64>) -> Option<[(usize, f64); 3]> {
    let mut out = [(0, 0.0); 3];
    for j in 0..3 {
        let mut found = None;
        for i in 0..3 {
            let v = p[(i, j)];
            if (v.abs() - 1.0).abs() < 1e-12 {
                found = Some((i, v.signum()));
            } else if v.abs() > 1e-12 {
                return None;
            }
        }
        out[j] = found?;
    }
    Some(out)
}

/// A signed permutation P (P e_j = s_j e_{idx_j}), with the placements of DH-style frames
/// (identity, Rx(±π/2)) as their own variants so that the shuffles compile to constant
/// moves instead of indexed loads and stores.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Perm {
    Id,
    /// Rx(+π/2): P y = (y0, −y2, y1).
    RxPos,
    /// Rx(−π/2): P y = (y0, y2, −y1).
    RxNeg,
    General([(usize, f64); 3]),
}

/// P y for P e_j = s_j e_{idx_j}.
#[inline(always)]
fn perm_mul(idx: [usize; 3], sg: [f64; 3], y: &Vector3<f64>) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for j in 0..3 {
        out[idx[j]] = sg[j] * y[j];
    }
    out
}

/// Pᵀ u: component j is s_j u_{idx_j}.
#[inline(always)]
fn perm_mul_t(idx: [usize; 3], sg: [f64; 3], u: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(sg[0] * u[idx[0]], sg[1] * u[idx[1]], sg[2] * u[idx[2]])
}

/// P M Pᵀ: entry (idx_a, idx_b) = s_a s_b M_ab.
#[inline(always)]
fn perm_conj(idx: [usize; 3], sg: [f64; 3], m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut e = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            e[idx[a]][idx[b]] = sg[a] * sg[b] * m[a][b];
        }
    }
    e
}

const ID_PARTS: ([usize; 3], [f64; 3]) = ([0, 1, 2], [1.0, 1.0, 1.0]);
const RX_POS_PARTS: ([usize; 3], [f64; 3]) = ([0, 2, 1], [1.0, 1.0, -1.0]);
const RX_NEG_PARTS: ([usize; 3], [f64; 3]) = ([0, 2, 1], [1.0, -1.0, 1.0]);

impl Perm {
    fn from_parts(p: [(usize, f64); 3]) -> Self {
        let idx = [p[0].0, p[1].0, p[2].0];
        let sg = [p[0].1, p[1].1, p[2].1];
        if (idx, sg) == ID_PARTS {
            Self::Id
        } else if (idx, sg) == RX_POS_PARTS {
            Self::RxPos
        } else if (idx, sg) == RX_NEG_PARTS {
            Self::RxNeg
        } else {
            Self::General(p)
        }
    }

    #[inline(always)]
    fn mul(&self, y: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Self::Id => *y,
            Self::RxPos => perm_mul(RX_POS_PARTS.0, RX_POS_PARTS.1, y),
            Self::RxNeg => perm_mul(RX_NEG_PARTS.0, RX_NEG_PARTS.1, y),
            Self::General(p) => perm_mul([p[0].0, p[1].0, p[2].0], [p[0].1, p[1].1, p[2].1], y),
        }
    }

    #[inline(always)]
    fn mul_t(&self, u: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Self::Id => *u,
            Self::RxPos => perm_mul_t(RX_POS_PARTS.0, RX_POS_PARTS.1, u),
            Self::RxNeg => perm_mul_t(RX_NEG_PARTS.0, RX_NEG_PARTS.1, u),
            Self::General(p) => perm_mul_t([p[0].0, p[1].0, p[2].0], [p[0].1, p[1].1, p[2].1], u),
        }
    }

    #[inline(always)]
    fn conj(&self, m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        match self {
            Self::Id => *m,
            Self::RxPos => perm_conj(RX_POS_PARTS.0, RX_POS_PARTS.1, m),
            Self::RxNeg => perm_conj(RX_NEG_PARTS.0, RX_NEG_PARTS.1, m),
            Self::General(p) => perm_conj([p[0].0, p[1].0, p[2].0], [p[0].1, p[1].1, p[2].1], m),
        }
    }
}

/// The rotation E = P·Rz(q) of a z-axis joint behind a signed-permutation placement P,
/// applied to vectors without forming it.
#[derive(Clone, Copy)]
struct PermZ {
    perm: Perm,
    s: f64,
    c: f64,
}

impl PermZ {
    /// Eᵀ u = Rz(q)ᵀ Pᵀ u.
    #[inline]
    fn apply_t(&self, u: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.s, self.c);
        let x = self.perm.mul_t(u);
        Vector3::new(c * x[0] + s * x[1], -s * x[0] + c * x[1], x[2])
    }

    /// A spatial inertia of the child (about its origin, child axes) in the parent frame,
    /// whose origin is `r` away: m, h' = E h + m r and
    /// Ī' = E Ī Eᵀ + (m r·r + 2 r·h') I − m r rᵀ − r h'ᵀ − h' rᵀ with h' taken before m r.
    #[inline]
    fn inertia_to_parent(&self, a: &SpatialInertia, r: &Vector3<f64>) -> SpatialInertia {
        let (c, s) = (self.c, self.s);
        let b = &a.ibar;
        // Rz Ī Rzᵀ on the six entries of the symmetric matrix
        let (xx, yy, xy) = (b[(0, 0)], b[(1, 1)], b[(0, 1)]);
        let (xz, yz, zz) = (b[(0, 2)], b[(1, 2)], b[(2, 2)]);
        let cc = c * c;
        let ss = s * s;
        let cs2 = 2.0 * c * s;
        let d = xx - yy;
        let rxx = xx - ss * d - cs2 * xy;
        let ryy = yy + ss * d + cs2 * xy;
        let rxy = 0.5 * cs2 * d + (cc - ss) * xy;
        let rz = [
            [rxx, rxy, c * xz - s * yz],
            [rxy, ryy, s * xz + c * yz],
            [c * xz - s * yz, s * xz + c * yz, zz],
        ];
        // then P (·) Pᵀ
        let e = self.perm.conj(&rz);
        let hh = self.apply(&a.h);
        let m = a.mass;
        // + (m r·r + 2 r·h') I − m r rᵀ − r h'ᵀ − h' rᵀ, six entries
        let diag = m * r.dot(r) + 2.0 * r.dot(&hh);
        let mr = r * m;
        let off = |i: usize, j: usize| -(mr[i] * r[j] + r[i] * hh[j] + hh[i] * r[j]);
        let (o01, o02, o12) = (off(0, 1), off(0, 2), off(1, 2));
        let ibar = Matrix3::new(
            e[0][0] + diag + off(0, 0),
            e[0][1] + o01,
            e[0][2] + o02,
            e[1][0] + o01,
            e[1][1] + diag + off(1, 1),
            e[1][2] + o12,
            e[2][0] + o02,
            e[2][1] + o12,
            e[2][2] + diag + off(2, 2),
        );
        SpatialInertia {
            mass: m,
            h: hh + mr,
            ibar,
        }
    }

    /// E x = P Rz(q) x.
    #[inline]
    fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.s, self.c);
        let y = Vector3::new(c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]);
        self.perm.mul(&y)
    }
}

/// R·Rot(axis, q), with a fast path for the z axis (every UR5 joint).
#[inline]
fn rotate_about(
    r: &Matrix3<f64>,
    axis: &Unit<Vector3<f64>>,
    is_z: bool,
    sc: (f64, f64),
) -> Matrix3<f64> {
    let (s, c) = sc;
    if is_z {
        let c0 = r.column(0).into_owned();
        let c1 = r.column(1).into_owned();
        let mut out = *r;
        out.set_column(0, &(c0 * c + c1 * s));
        out.set_column(1, &(c1 * c - c0 * s));
        out
    } else {
        // Rodrigues: I + s·[k]× + (1 − c)·[k]×²
        let k = axis.into_inner();
        let kx = k.cross_matrix();
        r * (Matrix3::identity() + kx * s + kx * kx * (1.0 - c))
    }
}

/// Euler angles ZYZ (φ, θ, ψ) of a rotation R = Rz(φ)·Ry(θ)·Rz(ψ), θ ∈ [0, π]
/// (Blokkum eq. (4.11)).
#[must_use]
pub fn euler_zyz(r: &Matrix3<f64>) -> Vector3<f64> {
    let st = (r[(0, 2)] * r[(0, 2)] + r[(1, 2)] * r[(1, 2)]).sqrt();
    let theta = st.atan2(r[(2, 2)]);
    let phi = r[(1, 2)].atan2(r[(0, 2)]);
    let psi = r[(2, 1)].atan2(-r[(2, 0)]);
    Vector3::new(phi, theta, psi)
}

impl<const N: usize> Model<N> {
    /// Build from joints and bodies with gravity (0, 0, −9.81) m/s².
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `bodies.mass_kg` for a negative or non-finite mass.
    pub fn new(
        joints: [JointModel; N],
        bodies: [BodyInertia; N],
        last_from_tip: Isometry3<f64>,
    ) -> Result<Self, RehabError> {
        for b in &bodies {
            if !(b.mass_kg.is_finite() && b.mass_kg >= 0.0) {
                return Err(RehabError::out_of_range(
                    "bodies.mass_kg",
                    b.mass_kg,
                    "a finite mass >= 0",
                ));
            }
        }
        let placement_rot = core::array::from_fn(|i| {
            joints[i]
                .parent_from_joint
                .rotation
                .to_rotation_matrix()
                .into_inner()
        });
        let placement_pos =
            core::array::from_fn(|i| joints[i].parent_from_joint.translation.vector);
        let axis_is_z =
            core::array::from_fn(|i| (joints[i].axis.into_inner() - Vector3::z()).norm() < 1e-15);
        let perm: [Option<[(usize, f64); 3]>; N] =
            core::array::from_fn(|i| signed_permutation(&placement_rot[i]));
        // a placement within 1e-12 of a signed permutation (URDF rpy of ±π/2 leaves 6e-17 where
        // a 0 belongs) is stored as that exact permutation, so the generic and the structured
        // paths compute the same numbers
        let mut placement_rot = placement_rot;
        for i in 0..N {
            if let Some(pm) = perm[i] {
                let mut e = Matrix3::zeros();
                for (j, (idx, sign)) in pm.iter().enumerate() {
                    e[(*idx, j)] = *sign;
                }
                placement_rot[i] = e;
            }
        }
        let local_inertia = core::array::from_fn(|i| {
            SpatialInertia::from_com(bodies[i].mass_kg, &bodies[i].com_m, &bodies[i].inertia_com)
        });
        Ok(Self {
            joints,
            bodies,
            last_from_tip,
            placement_rot,
            placement_pos,
            axis_is_z,
            perm,
            perm_kind: core::array::from_fn(|i| perm[i].map_or(Perm::Id, Perm::from_parts)),
            local_inertia,
            tip_rot: last_from_tip.rotation.to_rotation_matrix().into_inner(),
            tip_pos: last_from_tip.translation.vector,
            gravity_m_per_s2: Vector3::new(0.0, 0.0, -9.81),
            #[cfg(feature = "std")]
            joint_names: (0..N).map(|i| format!("joint{}", i + 1)).collect(),
            #[cfg(feature = "std")]
            frames: Vec::new(),
            #[cfg(feature = "std")]
            payload_links: Vec::new(),
        })
    }

    /// The joints, base to tip.
    #[must_use]
    pub const fn joints(&self) -> &[JointModel; N] {
        &self.joints
    }

    /// The bodies moved by each joint (fixed links folded in).
    #[must_use]
    pub const fn bodies(&self) -> &[BodyInertia; N] {
        &self.bodies
    }

    /// The tip (tool) frame in the last body frame.
    #[must_use]
    pub const fn last_from_tip(&self) -> &Isometry3<f64> {
        &self.last_from_tip
    }

    /// Forward kinematics of every body frame and the tip (Blokkum eq. (4.2)); fills
    /// `rot`, `pos`, `tip_rot`, `tip_pos`, `axis`, `origin` and `s`.
    pub fn forward_kinematics(&self, data: &mut Data<N>, q: &SVector<f64, N>) {
        self.frames(data, q);
        for i in 0..N {
            data.s[i] = Motion::revolute(&data.axis[i], &data.origin[i]);
        }
    }

    /// The frames of [`Model::forward_kinematics`] without the motion subspaces `s`.
    /// A z joint behind a signed-permutation placement (every UR5 joint) costs a column
    /// shuffle and one plane rotation: R_j = R_parent·P has columns ±R_parent e_k.
    fn frames(&self, data: &mut Data<N>, q: &SVector<f64, N>) {
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        for i in 0..N {
            let j = &self.joints[i];
            // joint frame in the base: (R_parent·R_placement, p_parent + R_parent·p_placement)
            let pj = p + r * self.placement_pos[i];
            let (sn, cs) = data.sincos(i, q[i]);
            let z;
            match (self.perm[i], self.axis_is_z[i]) {
                (Some(pm), true) => {
                    let c0 = r.column(pm[0].0) * pm[0].1;
                    let c1 = r.column(pm[1].0) * pm[1].1;
                    let c2 = r.column(pm[2].0) * pm[2].1;
                    z = c2;
                    r.set_column(0, &(c0 * cs + c1 * sn));
                    r.set_column(1, &(c1 * cs - c0 * sn));
                    r.set_column(2, &c2);
                }
                _ => {
                    let rj = r * self.placement_rot[i];
                    z = rj * j.axis.into_inner();
                    r = rotate_about(&rj, &j.axis, self.axis_is_z[i], (sn, cs));
                }
            }
            p = pj;
            data.axis[i] = z;
            data.origin[i] = pj;
            data.rot[i] = r;
            data.pos[i] = p;
        }
        data.tip_pos = p + r * self.tip_pos;
        data.tip_rot = r * self.tip_rot;
    }

    /// The tip pose in the base frame.
    pub fn tip_pose(&self, data: &mut Data<N>, q: &SVector<f64, N>) -> Isometry3<f64> {
        self.frames(data, q);
        data.base_from_tip()
    }

    fn update_inertias(&self, data: &mut Data<N>) {
        for i in 0..N {
            let b = &self.bodies[i];
            let r = &data.rot[i];
            let c = data.pos[i] + r * b.com_m;
            let ic = r * b.inertia_com * r.transpose();
            data.inertia[i] = SpatialInertia::from_com(b.mass_kg, &c, &ic);
        }
        let mut acc = SpatialInertia::zero();
        for i in (0..N).rev() {
            acc = acc.add(&data.inertia[i]);
            data.composite[i] = acc;
        }
    }

    /// Geometric Jacobian of the tip in the base frame, linear rows first (eqs. (4.7)–(4.10)).
    /// Fills the frames of [`Model::forward_kinematics`] except the motion subspaces `s`.
    pub fn jacobian<'d>(
        &self,
        data: &'d mut Data<N>,
        q: &SVector<f64, N>,
    ) -> &'d SMatrix<f64, 6, N> {
        self.frames(data, q);
        let pe = data.tip_pos;
        for i in 0..N {
            let z = data.axis[i];
            let lin = z.cross(&(pe - data.origin[i]));
            data.jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            data.jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        &data.jacobian
    }

    /// Jacobian of a point on body `link` (0-based), given in that body's frame, in the base
    /// frame with linear rows first (Blokkum eqs. (4.16)–(4.18)). Columns of joints after
    /// `link` are zero. `link ≥ N` is clamped to the last body.
    pub fn point_jacobian(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        link: usize,
        point_in_link_m: &Vector3<f64>,
    ) -> SMatrix<f64, 6, N> {
        self.forward_kinematics(data, q);
        Self::point_jacobian_of_fk(data, link, point_in_link_m)
    }

    /// [`Model::point_jacobian`] on the kinematics already in `data` (a
    /// [`Model::forward_kinematics`] at the q wanted): several points for one FK.
    #[must_use]
    pub fn point_jacobian_of_fk(
        data: &Data<N>,
        link: usize,
        point_in_link_m: &Vector3<f64>,
    ) -> SMatrix<f64, 6, N> {
        let link = link.min(N - 1);
        let r = data.pos[link] + data.rot[link] * point_in_link_m;
        let mut j = SMatrix::<f64, 6, N>::zeros();
        for i in 0..=link {
            let z = data.axis[i];
            j.fixed_view_mut::<3, 1>(0, i)
                .copy_from(&z.cross(&(r - data.origin[i])));
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }

    /// Time derivative J̇(q, q̇) of the geometric tip Jacobian. Also leaves J in
    /// `data.jacobian` and the body velocities in `data.v`.
    pub fn jacobian_dot<'d>(
        &self,
        data: &'d mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> &'d SMatrix<f64, 6, N> {
        self.jacobian(data, q);
        let mut v = Motion::zero();
        for i in 0..N {
            data.s[i] = Motion::revolute(&data.axis[i], &data.origin[i]);
            v = v.add_scaled(&data.s[i], qd[i]);
            data.v[i] = v;
        }
        let pe = data.tip_pos;
        let pe_dot = v.point_velocity(&pe);
        for i in 0..N {
            let parent_v = if i == 0 {
                Motion::zero()
            } else {
                data.v[i - 1]
            };
            let z = data.axis[i];
            let zdot = parent_v.w.cross(&z);
            let p_dot = parent_v.point_velocity(&data.origin[i]);
            let lin = zdot.cross(&(pe - data.origin[i])) + z.cross(&(pe_dot - p_dot));
            data.jacobian_dot
                .fixed_view_mut::<3, 1>(0, i)
                .copy_from(&lin);
            data.jacobian_dot
                .fixed_view_mut::<3, 1>(3, i)
                .copy_from(&zdot);
        }
        &data.jacobian_dot
    }

    /// Analytic Jacobian with ZYZ Euler angles, J_a = diag(I, T(α)⁻¹)·J_g, where
    /// ω = T(α)·α̇ with T = [[0, −sφ, cφ sθ], [0, cφ, sφ sθ], [1, 0, cθ]] in the base frame
    /// (Blokkum eqs. (4.11)–(4.15); the thesis prints the body-frame form of T in (4.14)).
    ///
    /// # Errors
    /// [`RehabError::Singular`] at the representation singularity sin θ = 0.
    pub fn analytic_jacobian(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
    ) -> Result<SMatrix<f64, 6, N>, RehabError> {
        let jg = *self.jacobian(data, q);
        let e = euler_zyz(&data.tip_rot);
        let (sp, cp) = e[0].sin_cos();
        let (st, ct) = e[1].sin_cos();
        if st.abs() < 1e-9 {
            return Err(RehabError::Singular {
                what: "ZYZ Euler angles (sin θ = 0)",
                measure: st,
            });
        }
        // T⁻¹ in closed form
        #[rustfmt::skip]
        let tinv = Matrix3::new(
            -cp * ct / st, -sp * ct / st, 1.0,
            -sp,           cp,            0.0,
            cp / st,       sp / st,       0.0,
        );
        let mut ja = jg;
        for i in 0..N {
            let w = Vector3::new(jg[(3, i)], jg[(4, i)], jg[(5, i)]);
            ja.fixed_view_mut::<3, 1>(3, i).copy_from(&(tinv * w));
        }
        Ok(ja)
    }

    /// Inverse dynamics τ = D(q) q̈ + C(q, q̇) q̇ + g(q) by the recursive Newton–Euler
    /// algorithm in body coordinates (Featherstone 2008, Table 5.1; Blokkum eq. (4.19)) [N·m].
    /// Gravity enters as a base acceleration −g. Fills the body forces `f` (body
    /// coordinates; on chains without the structured fast path also `rel_rot`, `v` and `a`)
    /// but not the base-frame kinematics.
    pub fn rnea(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        if self.all_perm_z() {
            return self.rnea_perm_z(data, q, qd, qdd);
        }
        let mut v = Motion::zero();
        let mut a = Motion {
            w: Vector3::zeros(),
            v: -self.gravity_m_per_s2,
        };
        for i in 0..N {
            let j = &self.joints[i];
            let e = rotate_about(
                &self.placement_rot[i],
                &j.axis,
                self.axis_is_z[i],
                data.sincos(i, q[i]),
            );
            data.rel_rot[i] = e;
            let r = self.placement_pos[i];
            let et = e.transpose();
            // parent motion in the child frame: (Eᵀ ω, Eᵀ (v − r × ω))
            let k = j.axis.into_inner();
            let vw = et * v.w;
            let vv = et * (v.v - r.cross(&v.w));
            let aw = et * a.w;
            let av = et * (a.v - r.cross(&a.w));
            let s = Motion {
                w: k,
                v: Vector3::zeros(),
            };
            v = Motion {
                w: vw + k * qd[i],
                v: vv,
            };
            a = Motion {
                w: aw + k * qdd[i],
                v: av,
            }
            .add_scaled(&v.cross_motion(&s), qd[i]);
            data.f[i] = self.body_force(i, &v, &a);
            data.v[i] = v;
            data.a[i] = a;
        }
        let mut tau = SVector::<f64, N>::zeros();
        let mut f = Force::zero();
        for i in (0..N).rev() {
            f = f.add(&data.f[i]);
            tau[i] = self.joints[i].axis.dot(&f.n);
            // to the parent frame: (E n + r × E f, E f)
            let e = &data.rel_rot[i];
            let ff = e * f.f;
            f = Force {
                n: e * f.n + self.placement_pos[i].cross(&ff),
                f: ff,
            };
        }
        tau
    }

    /// Newton–Euler force of body i in its own frame: f = I a + v ×* (I v).
    #[inline]
    fn body_force(&self, i: usize, v: &Motion, a: &Motion) -> Force {
        let inertia = &self.local_inertia[i];
        let iv = inertia.apply(v);
        inertia.apply(a).add(&v.cross_force(&iv))
    }

    /// RNEA for chains whose joints all turn about their local z behind signed-permutation
    /// placements (the UR5 and planar arms): the same recursion with the frame transforms
    /// done as shuffles and plane rotations, and S = (e_z, 0).
    fn rnea_perm_z(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let rel: [PermZ; N] = core::array::from_fn(|i| self.perm_z(data, i, q[i]));
        self.rnea_perm_z_rel(data, &rel, qd, qdd)
    }

    /// [`Model::rnea_perm_z`] on precomputed relative transforms.
    fn rnea_perm_z_rel(
        &self,
        data: &mut Data<N>,
        rel: &[PermZ; N],
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let mut v = Motion::zero();
        let mut a = Motion {
            w: Vector3::zeros(),
            v: -self.gravity_m_per_s2,
        };
        for i in 0..N {
            let e = rel[i];
            let r = &self.placement_pos[i];
            let mut vw = e.apply_t(&v.w);
            let vv = e.apply_t(&(v.v - r.cross(&v.w)));
            let mut aw = e.apply_t(&a.w);
            let mut av = e.apply_t(&(a.v - r.cross(&a.w)));
            vw.z += qd[i];
            // (v × S) q̇ with S = (e_z, 0): (ω × e_z, v × e_z) q̇ = ((ω_y, −ω_x, 0), (v_y, −v_x, 0)) q̇
            aw.z += qdd[i];
            aw.x += vw.y * qd[i];
            aw.y -= vw.x * qd[i];
            av.x += vv.y * qd[i];
            av.y -= vv.x * qd[i];
            v = Motion { w: vw, v: vv };
            a = Motion { w: aw, v: av };
            data.f[i] = self.body_force(i, &v, &a);
        }
        let mut tau = SVector::<f64, N>::zeros();
        let mut f = Force::zero();
        for i in (0..N).rev() {
            f = f.add(&data.f[i]);
            tau[i] = f.n.z;
            let e = &rel[i];
            let ff = e.apply(&f.f);
            f = Force {
                n: e.apply(&f.n) + self.placement_pos[i].cross(&ff),
                f: ff,
            };
        }
        tau
    }

    /// C(q, q̇) q̇ + g(q) by the Newton–Euler recursion in the base frame, reusing the
    /// kinematics and inertias already in `data` (from [`Model::crba`]).
    fn bias_base_frame(&self, data: &mut Data<N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
        let mut v = Motion::zero();
        let mut a = Motion {
            w: Vector3::zeros(),
            v: -self.gravity_m_per_s2,
        };
        for i in 0..N {
            let s = data.s[i];
            v = v.add_scaled(&s, qd[i]);
            a = a.add_scaled(&v.cross_motion(&s), qd[i]);
            let iv = data.inertia[i].apply(&v);
            data.f[i] = data.inertia[i].apply(&a).add(&v.cross_force(&iv));
        }
        let mut tau = SVector::<f64, N>::zeros();
        let mut f = Force::zero();
        for i in (0..N).rev() {
            f = f.add(&data.f[i]);
            tau[i] = data.s[i].dot(&f);
        }
        tau
    }

    /// Mass matrix D(q) by the composite-rigid-body algorithm (Featherstone §6.2;
    /// Blokkum eq. (4.25)).
    ///
    /// Chains of z joints behind signed-permutation placements (the UR5) take the body-frame
    /// recursion of Featherstone Table 6.2, which needs no base-frame kinematics: the
    /// composite inertias are carried to each parent frame by X_iᵀ I^c X_i and the columns
    /// I^c_j S_j up the chain by X_iᵀ, all as shuffles and plane rotations. Other chains, and
    /// [`Model::forward_dynamics`], use the base-frame form.
    pub fn crba<'d>(&self, data: &'d mut Data<N>, q: &SVector<f64, N>) -> &'d SMatrix<f64, N, N> {
        if self.all_perm_z() {
            self.crba_perm_z(data, q);
        } else {
            self.forward_kinematics(data, q);
            self.update_inertias(data);
            self.crba_filled(data);
        }
        &data.mass_matrix
    }

    /// Every joint turns about its local z behind a signed-permutation placement.
    #[inline]
    fn all_perm_z(&self) -> bool {
        (0..N).all(|i| self.axis_is_z[i] && self.perm[i].is_some())
    }

    /// The relative transform of body i (rotation E = P·Rz(q_i) and placement offset r).
    #[inline]
    fn perm_z(&self, data: &mut Data<N>, i: usize, q: f64) -> PermZ {
        // one call for both (libm's sincos shares the argument reduction), cached per q
        let (s, c) = data.sincos(i, q);
        PermZ {
            perm: self.perm_kind[i],
            s,
            c,
        }
    }

    /// Body-frame CRBA for [`Model::all_perm_z`] chains.
    fn crba_perm_z(&self, data: &mut Data<N>, q: &SVector<f64, N>) {
        let rel: [PermZ; N] = core::array::from_fn(|i| self.perm_z(data, i, q[i]));
        self.crba_perm_z_rel(data, &rel);
    }

    /// [`Model::crba_perm_z`] on precomputed relative transforms.
    fn crba_perm_z_rel(&self, data: &mut Data<N>, rel: &[PermZ; N]) {
        let mut ic = self.local_inertia;
        for i in (0..N).rev() {
            // F = I^c_i S_i with S_i = (e_z, 0): (Ī e_z, −h × e_z) = (Ī[:, 2], (−h_y, h_x, 0))
            let c = &ic[i];
            let mut f = Force {
                n: c.ibar.column(2).into_owned(),
                f: Vector3::new(-c.h.y, c.h.x, 0.0),
            };
            data.mass_matrix[(i, i)] = f.n.z;
            for j in (0..i).rev() {
                // to the frame of body j: (E n + r × E f, E f) with body j+1's transform
                let e = &rel[j + 1];
                let ff = e.apply(&f.f);
                f = Force {
                    n: e.apply(&f.n) + self.placement_pos[j + 1].cross(&ff),
                    f: ff,
                };
                data.mass_matrix[(i, j)] = f.n.z;
                data.mass_matrix[(j, i)] = f.n.z;
            }
            if i > 0 {
                let up = rel[i].inertia_to_parent(&ic[i], &self.placement_pos[i]);
                ic[i - 1] = ic[i - 1].add(&up);
            }
        }
    }

    fn crba_filled(&self, data: &mut Data<N>) {
        for j in 0..N {
            let fj = data.composite[j].apply(&data.s[j]);
            for i in 0..=j {
                let mij = data.s[i].dot(&fj);
                data.mass_matrix[(i, j)] = mij;
                data.mass_matrix[(j, i)] = mij;
            }
        }
    }

    /// Gravity vector g(q) = ∂P/∂q (Blokkum eqs. (4.26)–(4.28)) [N·m].
    ///
    /// Chains of z joints behind signed-permutation placements (the UR5) take the
    /// Newton–Euler recursion in body frames with q̇ = q̈ = 0: only the gravity acceleration
    /// travels out and the static forces back, no base-frame kinematics.
    pub fn gravity(&self, data: &mut Data<N>, q: &SVector<f64, N>) -> SVector<f64, N> {
        if self.all_perm_z() {
            return self.gravity_perm_z(data, q);
        }
        self.forward_kinematics(data, q);
        let a = -self.gravity_m_per_s2;
        let mut m = 0.0;
        let mut h = Vector3::zeros();
        let mut g = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            let b = &self.bodies[i];
            let c = data.pos[i] + data.rot[i] * b.com_m;
            m += b.mass_kg;
            h += c * b.mass_kg;
            let f = Force {
                n: h.cross(&a),
                f: a * m,
            };
            g[i] = data.s[i].dot(&f);
        }
        g
    }

    /// g(q) for [`Model::all_perm_z`] chains: a_0 = −g, a_i = E_iᵀ a_{i−1} (no rotation
    /// rates, so no transport terms), f_i = (h_i × a_i, m_i a_i), then f_{i−1} += X_iᵀ f_i and
    /// τ_i = n_i·e_z.
    fn gravity_perm_z(&self, data: &mut Data<N>, q: &SVector<f64, N>) -> SVector<f64, N> {
        let rel: [PermZ; N] = core::array::from_fn(|i| self.perm_z(data, i, q[i]));
        let mut acc = [Vector3::zeros(); N];
        let mut a = -self.gravity_m_per_s2;
        for i in 0..N {
            a = rel[i].apply_t(&a);
            acc[i] = a;
        }
        let mut g = SVector::<f64, N>::zeros();
        let mut f = Force::zero();
        for i in (0..N).rev() {
            let inertia = &self.local_inertia[i];
            f.n += inertia.h.cross(&acc[i]);
            f.f += acc[i] * inertia.mass;
            g[i] = f.n.z;
            let e = &rel[i];
            let ff = e.apply(&f.f);
            f = Force {
                n: e.apply(&f.n) + self.placement_pos[i].cross(&ff),
                f: ff,
            };
        }
        g
    }

    /// Potential energy P(q) = −Σ m_i g·c_i [J] (Blokkum eq. (4.26)).
    pub fn potential_energy(&self, data: &mut Data<N>, q: &SVector<f64, N>) -> f64 {
        self.forward_kinematics(data, q);
        let mut p = 0.0;
        for i in 0..N {
            let b = &self.bodies[i];
            let c = data.pos[i] + data.rot[i] * b.com_m;
            p -= b.mass_kg * self.gravity_m_per_s2.dot(&c);
        }
        p
    }

    /// Kinetic energy ½ q̇ᵀ D(q) q̇ [J] (Blokkum eq. (4.25)).
    pub fn kinetic_energy(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> f64 {
        let m = *self.crba(data, q);
        0.5 * qd.dot(&(m * qd))
    }

    /// ∂D/∂q_i for every i, in closed form, into `data.dmass` (also fills D).
    ///
    /// For entries a ≤ b of D = S_aᵀ I^c_b S_b: a rotation about joint i moves bodies i..N
    /// rigidly, so ∂D_ab/∂q_i = 0 for i ≤ a; S_a·(S_i ×* I^c_b S_b) for a < i ≤ b; and
    /// S_a·(S_i ×* I^c_i S_b) − S_a·I^c_i (S_i × S_b) for b < i.
    pub fn mass_matrix_derivatives(&self, data: &mut Data<N>, q: &SVector<f64, N>) {
        self.forward_kinematics(data, q);
        self.update_inertias(data);
        self.crba_filled(data);
        for i in 0..N {
            let si = data.s[i];
            let ici = data.composite[i];
            let mut dm = SMatrix::<f64, N, N>::zeros();
            for b in 0..N {
                let sb = data.s[b];
                // I^c_i S_b and I^c_i (S_i × S_b), used when b < i
                let (ic_sb, ic_sisb) = if b < i {
                    (ici.apply(&sb), ici.apply(&si.cross_motion(&sb)))
                } else {
                    (Force::zero(), Force::zero())
                };
                let fb = data.composite[b].apply(&sb);
                for a in 0..=b {
                    if i <= a {
                        continue;
                    }
                    let sa = data.s[a];
                    let val = if i <= b {
                        sa.dot(&si.cross_force(&fb))
                    } else {
                        sa.dot(&si.cross_force(&ic_sb)) - sa.dot(&ic_sisb)
                    };
                    dm[(a, b)] = val;
                    dm[(b, a)] = val;
                }
            }
            data.dmass[i] = dm;
        }
    }

    /// Coriolis matrix in Christoffel form, c_kj = Σ_i c_ijk q̇_i with
    /// c_ijk = ½(∂d_kj/∂q_i + ∂d_ki/∂q_j − ∂d_ij/∂q_k) (Blokkum eqs. (4.29)–(4.30)).
    pub fn coriolis<'d>(
        &self,
        data: &'d mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> &'d SMatrix<f64, N, N> {
        self.mass_matrix_derivatives(data, q);
        let mut c = SMatrix::<f64, N, N>::zeros();
        for k in 0..N {
            for j in 0..N {
                let mut s = 0.0;
                for i in 0..N {
                    s += 0.5
                        * (data.dmass[i][(k, j)] + data.dmass[j][(k, i)] - data.dmass[k][(i, j)])
                        * qd[i];
                }
                c[(k, j)] = s;
            }
        }
        data.coriolis = c;
        &data.coriolis
    }

    /// Ṁ(q, q̇) = Σ_i ∂D/∂q_i q̇_i (uses `data.dmass`; call after
    /// [`Model::mass_matrix_derivatives`] or [`Model::coriolis`]).
    #[must_use]
    pub fn mass_matrix_dot(&self, data: &Data<N>, qd: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut m = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            m += data.dmass[i] * qd[i];
        }
        m
    }

    /// Forward dynamics q̈ = D⁻¹(τ − C q̇ − g) with a fixed-size Cholesky solve [rad/s²]; the
    /// kinematics and base-frame inertias are computed once for D and for the bias.
    ///
    /// # Errors
    /// [`RehabError::Numerical`] when D is not positive definite (massless chain or
    /// non-finite input).
    pub fn forward_dynamics(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, RehabError> {
        let bias = if self.all_perm_z() {
            // body frames: one set of relative transforms for the CRBA and the bias RNEA
            let rel: [PermZ; N] = core::array::from_fn(|i| self.perm_z(data, i, q[i]));
            self.crba_perm_z_rel(data, &rel);
            self.rnea_perm_z_rel(data, &rel, qd, &SVector::zeros())
        } else {
            // one pass of kinematics and base-frame inertias serves both D(q) and the bias
            self.forward_kinematics(data, q);
            self.update_inertias(data);
            self.crba_filled(data);
            self.bias_base_frame(data, qd)
        };
        let chol = data.mass_matrix.cholesky().ok_or(RehabError::Numerical {
            what: "Cholesky factorisation of the mass matrix",
        })?;
        let mut qdd = tau - bias;
        chol.solve_mut(&mut qdd);
        Ok(qdd)
    }

    /// Joint torques that balance a wrench F = (force [N]; moment [N·m]) applied at the tip,
    /// expressed in the base frame: τ = Jᵀ F (Blokkum eqs. (3.5), (4.44)).
    pub fn wrench_to_torque(
        &self,
        data: &mut Data<N>,
        q: &SVector<f64, N>,
        wrench_in_base: &SVector<f64, 6>,
    ) -> SVector<f64, N> {
        self.jacobian(data, q).transpose() * wrench_in_base
    }
}

#[cfg(test)]
mod tests {
    use super::joint_trig;

    /// The memoised joint trig is libm's sincos bit for bit: first calls, hits, angles that
    /// share a slot (more angles than slots, in any order), ±0, NaN and huge angles.
    #[test]
    fn memoised_joint_trig_is_libm_bit_for_bit() {
        let mut angles: Vec<f64> = (0..500).map(|i| -3.2 + 0.0129 * f64::from(i)).collect();
        angles.extend([0.0, -0.0, 1e-300, 1e300, f64::NAN, f64::INFINITY, -7.5e5]);
        for round in 0..3 {
            for &q in angles.iter().rev().skip(round).step_by(1 + round) {
                let (s, c) = joint_trig(q);
                let (s0, c0) = (libm::sin(q), libm::cos(q));
                let (ls, lc) = libm::sincos(q);
                for (a, b) in [(s, s0), (c, c0), (s0, ls), (c0, lc)] {
                    assert!(
                        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                        "q = {q}"
                    );
                }
            }
        }
    }
}
