//! The robot model: UR5 from URDF and DH, kinematics and dynamics identities, the 2-link
//! closed form, IK, singularities, and every bad URDF.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector3};
use rehab::core::robot::model::euler_zyz;
use rehab::core::robot::ur5::{self, Ur5Singularity, UR5_DH};
use rehab::core::robot::urdf::UrdfError;
use rehab::core::robot::{Data, Model};
use rehab::core::RehabError;

const UR5: &str = include_str!("../urdf/ur5.urdf");
const PLANAR2: &str = include_str!("../urdf/planar2.urdf");

/// Deterministic xorshift for reproducible random configurations.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn q<const N: usize>(&mut self, amp: f64) -> SVector<f64, N> {
        SVector::from_fn(|_, _| self.range(-amp, amp))
    }
}

fn ur5() -> Model<6> {
    Model::from_urdf_str_with(
        UR5,
        "base_link",
        "tool0",
        rehab::core::robot::BeyondTip::Excluded,
    )
    .unwrap()
}

#[test]
fn urdf_and_dh_agree_in_forward_kinematics_to_1e9() {
    let m = ur5();
    let dh = ur5::ur5_model().unwrap();
    let (mut d1, mut d2) = (Data::new(&m), Data::new(&dh));
    let mut rng = Rng(7);
    for _ in 0..1000 {
        let q = rng.q::<6>(2.0 * std::f64::consts::PI);
        let a = m.tip_pose(&mut d1, &q).to_homogeneous();
        let b = dh.tip_pose(&mut d2, &q).to_homogeneous();
        let c = ur5::fk_dh(&UR5_DH, &q.into());
        assert!((a - b).abs().max() < 1e-9, "{}", (a - b).abs().max());
        assert!((a - c).abs().max() < 1e-9);
        // every body frame too
        for i in 0..6 {
            let e = (d1.base_from_body(i).to_homogeneous() - d2.base_from_body(i).to_homogeneous())
                .abs()
                .max();
            assert!(e < 1e-9);
        }
    }
    // and in dynamics: same masses, same mass matrix and gravity
    let q = rng.q::<6>(3.0);
    let ma = *m.crba(&mut d1, &q);
    let mb = *dh.crba(&mut d2, &q);
    assert!((ma - mb).abs().max() < 1e-9);
    assert!(
        (m.gravity(&mut d1, &q) - dh.gravity(&mut d2, &q))
            .abs()
            .max()
            < 1e-9
    );
    assert_eq!(m.joint_names[1], "shoulder_lift_joint");
    assert_eq!(m.joints()[3].effort_limit_nm, 28.0);
    assert!((m.joints()[0].velocity_limit_rad_per_s - std::f64::consts::PI).abs() < 1e-12);
}

#[test]
fn tooling_is_folded_when_the_tip_includes_it() {
    let arm = ur5();
    let with = Model::<6>::from_urdf_str(UR5, "base_link", "orthosis").unwrap();
    let total = |m: &Model<6>| m.bodies().iter().map(|b| b.mass_kg).sum::<f64>();
    assert!((total(&with) - total(&arm) - 3.3).abs() < 1e-12);
    assert!((total(&arm) - 16.9939).abs() < 1e-9);
    // the sensor frame is known and sits 37.5 mm above the flange
    let (body, tf) = with.frame("ft_sensor").unwrap();
    assert_eq!(body, Some(5));
    assert!((tf.translation.vector - Vector3::new(0.0, 0.0, 0.0823 + 0.0375)).norm() < 1e-12);
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(11);
    for _ in 0..500 {
        let q = rng.q::<6>(6.0);
        let mm = *m.crba(&mut d, &q);
        assert!((mm - mm.transpose()).abs().max() < 1e-12);
        let eig = mm.symmetric_eigenvalues();
        assert!(eig.min() > 1e-6, "{eig}");
    }
}

#[test]
fn mdot_minus_2c_is_skew_and_c_matches_rnea() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(13);
    for _ in 0..300 {
        let q = rng.q::<6>(6.0);
        let qd = rng.q::<6>(3.0);
        let c = *m.coriolis(&mut d, &q, &qd);
        let mdot = m.mass_matrix_dot(&d, &qd);
        let n = mdot - 2.0 * c;
        assert!(
            (n + n.transpose()).abs().max() < 1e-10,
            "{}",
            (n + n.transpose()).abs().max()
        );
        // C q̇ + g = RNEA(q, q̇, 0)
        let g = m.gravity(&mut d, &q);
        let bias = m.rnea(&mut d, &q, &qd, &SVector::zeros());
        assert!((c * qd + g - bias).abs().max() < 1e-10);
        // Ṁ against finite differences of M along q̇
        let h = 1e-6;
        let mp = *m.crba(&mut d, &(q + qd * h));
        let mm = *m.crba(&mut d, &(q - qd * h));
        let fd = (mp - mm) / (2.0 * h);
        assert!(
            (fd - mdot).abs().max() < 1e-6,
            "{}",
            (fd - mdot).abs().max()
        );
    }
}

#[test]
fn rnea_inverts_forward_dynamics() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(17);
    for _ in 0..500 {
        let q = rng.q::<6>(6.0);
        let qd = rng.q::<6>(3.0);
        let tau = rng.q::<6>(50.0);
        let qdd = m.forward_dynamics(&mut d, &q, &qd, &tau).unwrap();
        let back = m.rnea(&mut d, &q, &qd, &qdd);
        assert!((back - tau).abs().max() < 1e-9 * (1.0 + tau.abs().max()));
        // and RNEA = M q̈ + C q̇ + g
        let mm = *m.crba(&mut d, &q);
        let c = *m.coriolis(&mut d, &q, &qd);
        let g = m.gravity(&mut d, &q);
        assert!((mm * qdd + c * qd + g - tau).abs().max() < 1e-8);
    }
}

#[test]
fn jacobians_equal_finite_differences() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(19);
    let h = 1e-6;
    for _ in 0..200 {
        let q = rng.q::<6>(3.0);
        let j = *m.jacobian(&mut d, &q);
        let t0 = m.tip_pose(&mut d, &q);
        for i in 0..6 {
            let mut dq = SVector::<f64, 6>::zeros();
            dq[i] = h;
            let tp = m.tip_pose(&mut d, &(q + dq));
            let tm = m.tip_pose(&mut d, &(q - dq));
            let lin = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let ang = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for k in 0..3 {
                assert!((j[(k, i)] - lin[k]).abs() < 1e-7, "lin {i} {k}");
                assert!(
                    (j[(k + 3, i)] - ang[k]).abs() < 1e-7,
                    "ang {i} {k}: {} vs {}",
                    j[(k + 3, i)],
                    ang[k]
                );
            }
        }
        let _ = t0;
        // J̇ against the central difference of J along q̇
        let qd = rng.q::<6>(2.0);
        let jd = *m.jacobian_dot(&mut d, &q, &qd);
        let jp = *m.jacobian(&mut d, &(q + qd * h));
        let jm = *m.jacobian(&mut d, &(q - qd * h));
        let fd = (jp - jm) / (2.0 * h);
        assert!((fd - jd).abs().max() < 1e-6, "{}", (fd - jd).abs().max());
    }
}

#[test]
fn point_jacobian_and_wrench_mapping() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(23);
    let q = rng.q::<6>(3.0);
    // the tip Jacobian equals the point Jacobian of the flange point on the last body
    let j = *m.jacobian(&mut d, &q);
    let jp = m.point_jacobian(&mut d, &q, 5, &m.last_from_tip().translation.vector);
    assert!((j - jp).abs().max() < 1e-12);
    // a point on link 2 has zero columns beyond joint 3
    let jl = m.point_jacobian(&mut d, &q, 2, &Vector3::new(0.1, 0.0, 0.0));
    for c in 3..6 {
        assert!(jl.column(c).norm() == 0.0);
    }
    // τ = Jᵀ F: virtual power balance
    let f = SVector::<f64, 6>::from([10.0, -5.0, 3.0, 0.5, 0.2, -0.1]);
    let tau = m.wrench_to_torque(&mut d, &q, &f);
    let qd = rng.q::<6>(1.0);
    let twist = j * qd;
    assert!((tau.dot(&qd) - f.dot(&twist)).abs() < 1e-10);
}

#[test]
fn analytic_jacobian_matches_euler_rates_and_flags_singularity() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(29);
    let h = 1e-6;
    for _ in 0..100 {
        let q = rng.q::<6>(3.0);
        let Ok(ja) = m.analytic_jacobian(&mut d, &q) else {
            continue;
        };
        let qd = rng.q::<6>(1.0);
        let ep = euler_zyz(
            m.tip_pose(&mut d, &(q + qd * h))
                .rotation
                .to_rotation_matrix()
                .matrix(),
        );
        let em = euler_zyz(
            m.tip_pose(&mut d, &(q - qd * h))
                .rotation
                .to_rotation_matrix()
                .matrix(),
        );
        let rate = (ep - em) / (2.0 * h);
        let pred = ja * qd;
        if rate.abs().max() > 1e3 {
            continue; // wrapped across ±π between the two samples
        }
        for k in 0..3 {
            assert!((pred[k + 3] - rate[k]).abs() < 1e-5, "{pred} {rate}");
        }
    }
    // a flange pointing straight down (z along −z of the base): sin θ = 0
    let mut t = nalgebra::Matrix4::<f64>::identity();
    t[(1, 1)] = -1.0;
    t[(2, 2)] = -1.0;
    t[(0, 3)] = 0.4;
    t[(1, 3)] = 0.2;
    t[(2, 3)] = 0.3;
    let q = ur5::inverse_kinematics_nearest(
        &UR5_DH,
        &t,
        &SVector::from([0.0, -1.5, 1.5, -1.5, -1.5, 0.0]),
    )
    .unwrap();
    let r = m.analytic_jacobian(&mut d, &q);
    assert!(matches!(r, Err(RehabError::Singular { .. })), "{r:?}");
}

#[test]
fn gravity_is_the_gradient_of_potential_energy() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(31);
    let h = 1e-6;
    for _ in 0..200 {
        let q = rng.q::<6>(6.0);
        let g = m.gravity(&mut d, &q);
        for i in 0..6 {
            let mut dq = SVector::<f64, 6>::zeros();
            dq[i] = h;
            let fd = (m.potential_energy(&mut d, &(q + dq))
                - m.potential_energy(&mut d, &(q - dq)))
                / (2.0 * h);
            assert!((fd - g[i]).abs() < 1e-6, "{i}: {fd} vs {}", g[i]);
        }
        // and equals RNEA at rest
        let r = m.rnea(&mut d, &q, &SVector::zeros(), &SVector::zeros());
        assert!((r - g).abs().max() < 1e-10);
    }
}

#[test]
fn unforced_dynamics_conserve_energy() {
    // RK4 at 0.1 ms for 2 s of free swing from a tilted pose; drift within the integrator's
    // error (the model itself conserves energy exactly).
    let m = ur5();
    let mut d = Data::new(&m);
    let mut q = SVector::<f64, 6>::from([0.0, -0.5, 0.8, -0.3, 1.0, 0.0]);
    let mut qd = SVector::<f64, 6>::zeros();
    let energy = |d: &mut Data<6>, q: &SVector<f64, 6>, qd: &SVector<f64, 6>| {
        m.kinetic_energy(d, q, qd) + m.potential_energy(d, q)
    };
    let e0 = energy(&mut d, &q, &qd);
    let dt = 1e-4;
    let zero = SVector::<f64, 6>::zeros();
    let mut peak_ke: f64 = 0.0;
    for _ in 0..20_000 {
        let mut f = |q: &SVector<f64, 6>, qd: &SVector<f64, 6>| {
            (*qd, m.forward_dynamics(&mut d, q, qd, &zero).unwrap())
        };
        let (k1q, k1v) = f(&q, &qd);
        let (k2q, k2v) = f(&(q + k1q * (dt / 2.0)), &(qd + k1v * (dt / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (dt / 2.0)), &(qd + k2v * (dt / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * dt), &(qd + k3v * dt));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        peak_ke = peak_ke.max(m.kinetic_energy(&mut d, &q, &qd));
    }
    let e1 = energy(&mut d, &q, &qd);
    assert!(peak_ke > 10.0, "the arm must really swing: {peak_ke}");
    assert!(
        (e1 - e0).abs() < 1e-6 * peak_ke,
        "drift {} J of {peak_ke} J",
        e1 - e0
    );
}

#[test]
fn two_link_matches_closed_form() {
    let mut m = Model::<2>::from_urdf_str(PLANAR2, "base_link", "tip").unwrap();
    m.gravity_m_per_s2 = Vector3::new(0.0, -9.81, 0.0);
    let mut d = Data::new(&m);
    let (m1, m2, l1, lc1, lc2, i1, i2, g) = (8.0, 8.0, 0.5, 0.25, 0.25, 10.0, 10.0, 9.81);
    let mut rng = Rng(37);
    for _ in 0..200 {
        let q = rng.q::<2>(3.0);
        let qd = rng.q::<2>(2.0);
        let c2 = q[1].cos();
        let s2 = q[1].sin();
        let m11 = m1 * lc1 * lc1 + i1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i2;
        let m12 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
        let m22 = m2 * lc2 * lc2 + i2;
        let mm = Matrix2::new(m11, m12, m12, m22);
        let hh = -m2 * l1 * lc2 * s2;
        let cc = Matrix2::new(hh * qd[1], hh * (qd[0] + qd[1]), -hh * qd[0], 0.0);
        let gg = Vector2::new(
            (m1 * lc1 + m2 * l1) * g * q[0].cos() + m2 * lc2 * g * (q[0] + q[1]).cos(),
            m2 * lc2 * g * (q[0] + q[1]).cos(),
        );
        assert!((*m.crba(&mut d, &q) - mm).abs().max() < 1e-10);
        assert!((*m.coriolis(&mut d, &q, &qd) - cc).abs().max() < 1e-10);
        assert!((m.gravity(&mut d, &q) - gg).abs().max() < 1e-10);
        // tip position
        let p = m.tip_pose(&mut d, &q).translation.vector;
        let px = l1 * q[0].cos() + 0.5 * (q[0] + q[1]).cos();
        let py = l1 * q[0].sin() + 0.5 * (q[0] + q[1]).sin();
        assert!((p.x - px).abs() < 1e-12 && (p.y - py).abs() < 1e-12);
    }
}

#[test]
fn ik_of_fk_is_the_identity() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(41);
    let mut checked = 0;
    for _ in 0..1000 {
        let q = rng.q::<6>(std::f64::consts::PI);
        let t = m.tip_pose(&mut d, &q).to_homogeneous();
        let sols = ur5::inverse_kinematics(&UR5_DH, &t, q[5]);
        let mut found_self = false;
        for k in 0..8 {
            if !sols.valid[k] {
                continue;
            }
            let tk = m.tip_pose(&mut d, &sols.q[k]).to_homogeneous();
            assert!(
                (tk - t).abs().max() < 1e-9,
                "branch {k}: {}",
                (tk - t).abs().max()
            );
            let dq: f64 = (0..6)
                .map(|i| {
                    let e = (sols.q[k][i] - q[i]).rem_euclid(2.0 * std::f64::consts::PI);
                    e.min(2.0 * std::f64::consts::PI - e)
                })
                .fold(0.0, f64::max);
            found_self |= dq < 1e-7;
        }
        assert!(
            found_self,
            "the original configuration must be among the solutions: {q}"
        );
        let near = ur5::inverse_kinematics_nearest(&UR5_DH, &t, &q).unwrap();
        assert!((near - q).abs().max() < 1e-7);
        checked += 1;
    }
    assert_eq!(checked, 1000);
    // full 8 solutions for a generic pose
    let q = SVector::<f64, 6>::from([0.4, -1.2, 1.1, -0.9, 1.3, 0.5]);
    let t = m.tip_pose(&mut d, &q).to_homogeneous();
    assert_eq!(
        ur5::inverse_kinematics(&UR5_DH, &t, 0.0)
            .valid
            .iter()
            .filter(|v| **v)
            .count(),
        8
    );
    // unreachable: 2 m away
    let mut far = t;
    far[(0, 3)] = 2.0;
    assert!(matches!(
        ur5::inverse_kinematics_nearest(&UR5_DH, &far, &q),
        Err(RehabError::Unreachable { .. })
    ));
}

#[test]
fn ik_at_the_wrist_singularity() {
    let m = ur5();
    let mut d = Data::new(&m);
    for q5 in [0.0, std::f64::consts::PI] {
        let q = SVector::<f64, 6>::from([0.4, -1.2, 1.1, -0.9, q5, 0.5]);
        let t = m.tip_pose(&mut d, &q).to_homogeneous();
        let near = ur5::inverse_kinematics_nearest(&UR5_DH, &t, &q).unwrap();
        let tk = m.tip_pose(&mut d, &near).to_homogeneous();
        assert!((tk - t).abs().max() < 1e-9);
    }
}

#[test]
fn ur5_singularity_measures_factor_the_determinant() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(43);
    for _ in 0..500 {
        let q = rng.q::<6>(6.0);
        let j = *m.jacobian(&mut d, &q);
        let det = j.determinant();
        let s = Ur5Singularity::at(&UR5_DH, &q);
        assert!(
            (det - s.det_jacobian(&UR5_DH)).abs() < 1e-10,
            "{det} vs {}",
            s.det_jacobian(&UR5_DH)
        );
        assert!((ur5::manipulability(&j) - det.abs()).abs() < 1e-10);
    }
    // at each singularity the Jacobian loses rank
    for q in [
        [0.3, -1.0, 0.0, -1.0, 1.0, 0.0], // elbow stretched
        [0.3, -1.0, 1.0, -1.0, 0.0, 0.0], // wrist
    ] {
        let q = SVector::<f64, 6>::from(q);
        let sv = m.jacobian(&mut d, &q).singular_values();
        assert!(sv.min() < 1e-9, "{sv}");
    }
}

#[test]
fn damped_least_squares_is_bounded_at_singularity() {
    let m = ur5();
    let mut d = Data::new(&m);
    let q = SVector::<f64, 6>::from([0.3, -1.0, 1.0, -1.0, 1e-7, 0.0]);
    let j = *m.jacobian(&mut d, &q);
    let s = Ur5Singularity::at(&UR5_DH, &q);
    let lam = ur5::dls_damping(s.wrist, 0.1, 0.05);
    assert!(lam > 0.0);
    let jd = ur5::damped_pseudo_inverse(&j, lam).unwrap();
    // bounded by 1/(2λ)
    let bound = 1.0 / (2.0 * lam.sqrt());
    assert!(jd.norm() <= 6.0 * bound, "{} vs {bound}", jd.norm());
    // far from singularity λ = 0 and J† = J⁻¹
    let q = SVector::<f64, 6>::from([0.4, -1.2, 1.1, -0.9, 1.3, 0.5]);
    let j = *m.jacobian(&mut d, &q);
    let s = Ur5Singularity::at(&UR5_DH, &q);
    assert_eq!(
        ur5::dls_damping(s.normalized_min(&[0.05, 0.1, 0.1]), 1.0, 0.05),
        0.0
    );
    let jd = ur5::damped_pseudo_inverse(&j, 0.0).unwrap();
    assert!((jd * j - SMatrix::<f64, 6, 6>::identity()).abs().max() < 1e-9);
}

fn bad(text: &str, tip: &str) -> UrdfError {
    Model::<2>::from_urdf_str(text, "base", tip).unwrap_err()
}

fn two_link(j2_type: &str, extra: &str, mass2: &str, inertia2: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="l2"><inertial><mass value="{mass2}"/><inertia {inertia2}/></inertial></link>
  {extra}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="{j2_type}"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#
    )
}

const GOOD_I: &str = r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#;

#[test]
fn every_bad_urdf_gets_its_error() {
    assert!(
        Model::<2>::from_urdf_str(&two_link("revolute", "", "1", GOOD_I), "base", "l2").is_ok()
    );
    assert!(
        Model::<2>::from_urdf_str(&two_link("continuous", "", "1", GOOD_I), "base", "l2").is_ok()
    );
    // unsupported joint, named
    assert_eq!(
        bad(&two_link("prismatic", "", "1", GOOD_I), "l2"),
        UrdfError::UnsupportedJoint {
            joint: "j2".into(),
            kind: "prismatic".into()
        }
    );
    // missing link (as tip, and as a joint's child)
    assert!(matches!(
        bad(&two_link("revolute", "", "1", GOOD_I), "nope"),
        UrdfError::MissingLink { .. }
    ));
    let missing = two_link(
        "revolute",
        r#"<joint name="j3" type="fixed"><parent link="l2"/><child link="ghost"/></joint>"#,
        "1",
        GOOD_I,
    );
    assert_eq!(
        bad(&missing, "l2"),
        UrdfError::MissingLink {
            link: "ghost".into()
        }
    );
    // duplicated link
    let dup = two_link("revolute", r#"<link name="l1"/>"#, "1", GOOD_I);
    assert_eq!(
        bad(&dup, "l2"),
        UrdfError::DuplicateLink { link: "l1".into() }
    );
    // cycle: l2 → l1 gives l1 a second parent
    let cyc = two_link(
        "revolute",
        r#"<joint name="j3" type="fixed"><parent link="l2"/><child link="l1"/></joint>"#,
        "1",
        GOOD_I,
    );
    assert!(matches!(bad(&cyc, "l2"), UrdfError::Cycle { .. }));
    // chain length ≠ N
    assert!(matches!(
        Model::<3>::from_urdf_str(&two_link("revolute", "", "1", GOOD_I), "base", "l2")
            .unwrap_err(),
        UrdfError::ChainLength {
            got: 2,
            expected: 3,
            ..
        }
    ));
    assert!(matches!(
        Model::<2>::from_urdf_str(&two_link("fixed", "", "1", GOOD_I), "base", "l2").unwrap_err(),
        UrdfError::ChainLength {
            got: 1,
            expected: 2,
            ..
        }
    ));
    // negative and non-finite mass
    assert!(matches!(
        bad(&two_link("revolute", "", "-1", GOOD_I), "l2"),
        UrdfError::BadMass { .. }
    ));
    assert!(matches!(
        bad(&two_link("revolute", "", "NaN", GOOD_I), "l2"),
        UrdfError::BadMass { .. }
    ));
    // inertia not positive definite
    let npd = r#"ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1""#;
    assert!(matches!(
        bad(&two_link("revolute", "", "1", npd), "l2"),
        UrdfError::BadInertia { .. }
    ));
    // no chain from root to tip (tip above root)
    assert!(matches!(
        Model::<2>::from_urdf_str(&two_link("revolute", "", "1", GOOD_I), "l2", "base")
            .unwrap_err(),
        UrdfError::NoChain { .. }
    ));
    // not XML
    assert!(matches!(
        Model::<2>::from_urdf_str("<robot", "base", "l2").unwrap_err(),
        UrdfError::Parse(_)
    ));
    // file errors name the path
    assert!(matches!(
        Model::<2>::from_urdf_file("/no/such/file.urdf", "base", "l2").unwrap_err(),
        UrdfError::Io { .. }
    ));
}

/// The body-frame fast paths the UR5 takes (CRBA, gravity, RNEA, forward dynamics for z
/// joints behind signed-permutation placements) equal the base-frame forms: the mass matrix
/// of the closed-form ∂M/∂q pass, the bias C q̇ + g from the Christoffel C and ∇P.
#[test]
fn structured_fast_paths_equal_the_base_frame_forms() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(31);
    for _ in 0..200 {
        let q = rng.q::<6>(3.0);
        let qd = rng.q::<6>(2.0);
        let tau = rng.q::<6>(20.0);
        let fast_m = *m.crba(&mut d, &q);
        m.mass_matrix_derivatives(&mut d, &q); // FK + base-frame inertias + base-frame CRBA
        let base_m = d.mass_matrix;
        assert!(
            (fast_m - base_m).abs().max() < 1e-12,
            "{}",
            (fast_m - base_m).abs().max()
        );
        let c = *m.coriolis(&mut d, &q, &qd);
        let g = m.gravity(&mut d, &q);
        let bias = c * qd + g;
        let rnea_bias = m.rnea(&mut d, &q, &qd, &SVector::zeros());
        assert!(
            (rnea_bias - bias).abs().max() < 1e-9,
            "{}",
            (rnea_bias - bias).abs().max()
        );
        let qdd = m.forward_dynamics(&mut d, &q, &qd, &tau).unwrap();
        let base_qdd = base_m.cholesky().unwrap().solve(&(tau - bias));
        // relative: the wrist's small inertias make q̈ reach 10³ rad/s² for random τ
        let scale = base_qdd.abs().max().max(1.0);
        assert!(
            (qdd - base_qdd).abs().max() < 1e-8 * scale,
            "{} of {scale}",
            (qdd - base_qdd).abs().max()
        );
        // gravity = the generic Newton–Euler force balance of the potential
        let h = 1e-6;
        for i in 0..6 {
            let mut dq = SVector::<f64, 6>::zeros();
            dq[i] = h;
            let grad = (m.potential_energy(&mut d, &(q + dq))
                - m.potential_energy(&mut d, &(q - dq)))
                / (2.0 * h);
            assert!((g[i] - grad).abs() < 1e-6, "g[{i}] {} vs ∇P {grad}", g[i]);
        }
    }
}

#[test]
fn ik_refuses_what_is_not_a_rigid_transform() {
    let m = ur5();
    let mut d = Data::new(&m);
    let q = SVector::<f64, 6>::from([0.4, -1.2, 1.1, -0.9, 1.3, 0.5]);
    let t = m.tip_pose(&mut d, &q).to_homogeneous();
    let refused = |t: &nalgebra::Matrix4<f64>| {
        let r = ur5::inverse_kinematics_nearest(&UR5_DH, t, &q);
        assert!(
            matches!(r, Err(RehabError::OutOfRange { field: "pose", .. })),
            "{r:?}"
        );
        let r = ur5::inverse_kinematics_of(&m, &mut Data::new(&m), t, &q);
        assert!(
            matches!(r, Err(RehabError::OutOfRange { field: "pose", .. })),
            "{r:?}"
        );
    };
    // the rotation block scaled by 1.5 (a user's "pose" that FK can never reach)
    let mut scaled = t;
    scaled.fixed_view_mut::<3, 3>(0, 0).scale_mut(1.5);
    refused(&scaled);
    // a reflection: orthonormal, det −1
    let mut mirrored = t;
    mirrored.fixed_view_mut::<3, 1>(0, 0).neg_mut();
    refused(&mirrored);
    // NaN and ∞ anywhere
    for (r, c) in [(0, 3), (1, 1), (3, 3)] {
        let mut bad = t;
        bad[(r, c)] = f64::NAN;
        refused(&bad);
        bad[(r, c)] = f64::INFINITY;
        refused(&bad);
    }
    // a bottom row that is not (0, 0, 0, 1)
    let mut skew = t;
    skew[(3, 0)] = 0.1;
    refused(&skew);
    // a non-finite seed names it
    let r = ur5::inverse_kinematics_nearest(&UR5_DH, &t, &SVector::from_element(f64::NAN));
    assert!(
        matches!(
            r,
            Err(RehabError::OutOfRange {
                field: "q_current",
                ..
            })
        ),
        "{r:?}"
    );
}

#[test]
fn ik_reaches_poses_on_the_shoulder_and_wrist_singularities() {
    // q = (0, 0, 0, −1.43, 0, 0) is on the shoulder and wrist singularities at once: the
    // analytic branches lose digits there (asin of 1), the polishing brings them back
    let m = ur5();
    let mut d = Data::new(&m);
    let mut rng = Rng(43);
    let mut cases = vec![SVector::<f64, 6>::from([0.0, 0.0, 0.0, -1.43, 0.0, 0.0])];
    for _ in 0..200 {
        // random points on the wrist singularity (q5 = 0) and the elbow's (q3 = 0)
        let mut q = rng.q::<6>(std::f64::consts::PI);
        q[4] = 0.0;
        cases.push(q);
        q[2] = 0.0;
        cases.push(q);
    }
    for q in cases {
        let t = m.tip_pose(&mut d, &q).to_homogeneous();
        for seed in [SVector::from_element(1.0), SVector::zeros(), q] {
            let sol = ur5::inverse_kinematics_nearest(&UR5_DH, &t, &seed)
                .unwrap_or_else(|e| panic!("{q} from {seed}: {e}"));
            let tk = m.tip_pose(&mut d, &sol).to_homogeneous();
            assert!(
                (tk - t).abs().max() <= ur5::IK_TOLERANCE,
                "{q}: {tk} vs {t}"
            );
        }
    }
}

#[test]
fn ik_of_another_tip_solves_for_that_tip() {
    // the orthosis frame is 3.7 cm past the flange: solving it as a flange pose would miss
    let m = Model::<6>::from_urdf_str(UR5, "base_link", "orthosis").unwrap();
    let mut d = Data::new(&m);
    let mut rng = Rng(47);
    for _ in 0..200 {
        let q = rng.q::<6>(std::f64::consts::PI);
        let t = m.tip_pose(&mut d, &q).to_homogeneous();
        let seed = q + SVector::from_element(0.05);
        let sol = ur5::inverse_kinematics_of(&m, &mut d, &t, &seed).unwrap();
        let tk = m.tip_pose(&mut d, &sol).to_homogeneous();
        assert!(
            (tk - t).abs().max() <= ur5::IK_TOLERANCE,
            "{q}: {}",
            (tk - t).abs().max()
        );
        // nearest to the seed: the original configuration (within the seed's offset)
        assert!((sol - q).abs().max() < 1e-6, "{q} → {sol}");
    }
    // out of reach: unreachable, not a wrong answer
    let q = SVector::<f64, 6>::from([0.4, -1.2, 1.1, -0.9, 1.3, 0.5]);
    let mut far = m.tip_pose(&mut d, &q).to_homogeneous();
    far[(0, 3)] = 2.0;
    assert!(matches!(
        ur5::inverse_kinematics_of(&m, &mut d, &far, &q),
        Err(RehabError::Unreachable { .. })
    ));
}

#[test]
fn a_non_finite_origin_is_refused() {
    // found by the proptest of mangled URDF: `1e400` parses as infinity, and a joint origin
    // of inf gave NaN kinematics instead of an error
    let good = two_link("revolute", "", "1", GOOD_I);
    let inf = good.replacen(
        r#"<parent link="l1"/>"#,
        r#"<parent link="l1"/><origin xyz="1e400 0 0" rpy="0 0 0"/>"#,
        1,
    );
    let r = Model::<2>::from_urdf_str(&inf, "base", "l2");
    assert_eq!(
        r.err(),
        Some(UrdfError::BadOrigin {
            element: "joint `j2`".into()
        })
    );
    let ur5 = UR5.replacen(r#"rpy=""#, r#"rpy="nan "#, 1);
    assert!(matches!(
        Model::<6>::from_urdf_str(&ur5, "base_link", "tool0"),
        Err(UrdfError::BadOrigin { .. }) | Err(UrdfError::Parse(_))
    ));
}

/// A URDF model carries what is rigidly attached beyond its tip as payload by default
/// (issue #28, as Pinocchio's whole-tree model): the UR5 to its flange has the dynamics of the
/// chain to the orthosis, its frames at the flange; the bare chain is asked for by name.
#[test]
fn a_urdf_model_carries_its_tooling_unless_asked_for_the_bare_chain() {
    use rehab::core::robot::BeyondTip;
    let whole = Model::<6>::from_urdf_str(UR5, "base_link", "tool0").unwrap();
    let to_orthosis = Model::<6>::from_urdf_str(UR5, "base_link", "orthosis").unwrap();
    let bare =
        Model::<6>::from_urdf_str_with(UR5, "base_link", "tool0", BeyondTip::Excluded).unwrap();
    assert_eq!(whole.payload_links, ["ft_sensor", "orthosis"]);
    assert!(bare.payload_links.is_empty() && to_orthosis.payload_links.is_empty());
    let mass = |m: &Model<6>| m.bodies().iter().map(|b| b.mass_kg).sum::<f64>();
    assert!((mass(&whole) - mass(&bare) - 3.3).abs() < 1e-12);
    let mut rng = Rng(11);
    let dh = ur5::ur5_model().unwrap();
    for _ in 0..20 {
        let q = rng.q::<6>(3.0);
        let g = |m: &Model<6>| m.gravity(&mut Data::new(m), &q);
        assert!((g(&whole) - g(&to_orthosis)).amax() < 1e-12);
        assert!((g(&bare) - g(&dh)).amax() < 1e-9);
        // the tip chooses the frame: the flange, 37.5 mm short of the orthosis frame
        let (a, b) = (
            whole.tip_pose(&mut Data::new(&whole), &q),
            to_orthosis.tip_pose(&mut Data::new(&to_orthosis), &q),
        );
        assert!(((a.translation.vector - b.translation.vector).norm() - 0.0375).abs() < 1e-12);
    }
}
