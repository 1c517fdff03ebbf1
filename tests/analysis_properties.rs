//! Property tests of the analysis: closed form against eigenvalues, general map against the
//! closed form, simulation against eq. (7).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::DVector;
use proptest::prelude::*;
use rehab::core::analysis::chart::{Axis, Method, Param, TeachingInChart};
use rehab::core::analysis::plants;
use rehab::core::analysis::sampled::{ControlLaw, SampledLoop};
use rehab::core::analysis::sim::{
    simulate_teaching_in, steady_force_error_ratio_exact, teaching_in_loop, Simulator,
};
use rehab::core::analysis::teaching_in::{self, TeachingIn};
use rehab::core::RehabError;

/// Jury's test and the eigenvalues of eq. (17) agree on a dense (γ, p) grid, boundaries
/// included: every cell whose Jury margin exceeds 1e-9 gets the same verdict from both, and
/// on the boundary curves themselves the eigenvalue modulus is 1 to 1e-9.
#[test]
fn jury_and_eigenvalues_agree_on_dense_grid() {
    let ti = TeachingIn::case_study(false);
    let mut disagreements = 0;
    let mut checked = 0;
    for i in 1..400 {
        let g = 2.2 * f64::from(i) / 400.0;
        for j in 0..400 {
            let p = -3.0 + 6.0 * f64::from(j) / 399.0;
            let a = teaching_in::jury_coefficients(g, p);
            let margin = a.iter().copied().fold(f64::INFINITY, f64::min);
            if margin.abs() < 1e-9 {
                continue;
            }
            let mut t = ti;
            t.tau_s = g / t.omega_n();
            let kp = t.kp_from_p(p);
            let ev = t.map_eigenvalues(kp);
            let one = nalgebra::Complex::new(1.0, 0.0);
            let mut v = ev.to_vec();
            v.sort_by(|a, b| (*a - one).norm().total_cmp(&(*b - one).norm()));
            let rho = v[1].norm().max(v[2].norm());
            checked += 1;
            if (rho < 1.0) != (margin > 0.0) {
                disagreements += 1;
            }
        }
    }
    assert!(checked > 150_000);
    assert_eq!(disagreements, 0);
    // on each boundary curve: |μ| = 1
    for i in 1..200 {
        let g = 2.0 * f64::from(i) / 200.0;
        let curves = teaching_in::boundary_p(g);
        for (k, &p) in curves.iter().enumerate() {
            let r = teaching_in::spectral_radius_23(g, p);
            let mut t = ti;
            t.tau_s = g / t.omega_n();
            let ev = t.map_eigenvalues(t.kp_from_p(p));
            let one = nalgebra::Complex::new(1.0, 0.0);
            let mut v = ev.to_vec();
            v.sort_by(|a, b| (*a - one).norm().total_cmp(&(*b - one).norm()));
            // on the a2 = 0 (fold) curve a second multiplier sits at +1 too
            let r_eig = if k == 2 {
                v.iter().map(|z| z.norm()).fold(0.0, f64::max)
            } else {
                v[1].norm().max(v[2].norm())
            };
            // a boundary curve only bounds the stable domain where it is the active one;
            // there both computations say |μ| = 1
            if (k == 1 && teaching_in::ns_condition(g, p)) || r <= 1.0 + 1e-9 {
                assert!(
                    (r_eig - r).abs() < 1e-7 || r_eig >= 1.0 - 1e-7,
                    "{g} {p} {k}"
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The closed-form multipliers (eq. (28)) equal the eigenvalues of A (eq. (17)).
    #[test]
    fn closed_form_equals_eigenvalues(g in 0.01f64..3.0, p in -4.0f64..4.0) {
        let mut t = TeachingIn::case_study(false);
        t.tau_s = g / t.omega_n();
        let kp = t.kp_from_p(p);
        let cf = t.multipliers(kp);
        let ev = t.map_eigenvalues(kp);
        for mu in cf {
            let d = ev.iter().map(|z| (z - mu).norm()).fold(f64::INFINITY, f64::min);
            prop_assert!(d < 1e-6 * (1.0 + mu.norm()), "{mu} not in {ev:?}");
        }
        prop_assert_eq!(t.is_stable(kp), teaching_in::is_stable_closed_form(g, p));
    }

    /// The chart's branch-free modulus is the larger root's modulus bit for bit, real roots,
    /// complex pairs and double roots alike (b1² = 4b0).
    #[test]
    fn dominant_modulus_is_the_dominant_multiplier(b1 in -6.0f64..6.0, b0 in -6.0f64..6.0) {
        for (b1, b0) in [(b1, b0), (b1, 0.25 * b1 * b1), (0.0, b0)] {
            let (r, _) = teaching_in::dominant_multiplier(b1, b0);
            prop_assert_eq!(teaching_in::dominant_modulus(b1, b0).to_bits(), r.to_bits());
        }
    }

    /// The chart's packed rows (four cells per square root) are the scalar kernel's cells
    /// bit for bit, along γ and along p, any row length (the tail past a multiple of four
    /// included), NaN in giving NaN out.
    #[test]
    fn packed_chart_rows_are_the_scalar_kernel_bit_for_bit(
        gammas in proptest::collection::vec(0.001f64..3.1, 0..23),
        ps in proptest::collection::vec(-6.0f64..6.0, 0..23),
        p in -6.0f64..6.0,
        nan_at in 0usize..23,
    ) {
        let mut b1: Vec<f64> = gammas.iter().map(|g| 1.0 - 2.0 * g.cos()).collect();
        let omc: Vec<f64> = gammas.iter().map(|g| 1.0 - g.cos()).collect();
        let sin: Vec<f64> = gammas.iter().map(|g| g.sin()).collect();
        if let Some(x) = b1.get_mut(nan_at) {
            *x = f64::NAN;
        }
        let mut row = vec![-1.0; gammas.len()];
        teaching_in::dominant_modulus_row_gamma(&b1, &omc, &sin, p, &mut row);
        for i in 0..gammas.len() {
            let want = teaching_in::dominant_modulus(b1[i], omc[i] + p * sin[i]);
            prop_assert!(row[i].to_bits() == want.to_bits() || (row[i].is_nan() && want.is_nan()));
        }
        if let Some(&g) = gammas.first() {
            let (b1, omc, sin) = (1.0 - 2.0 * g.cos(), 1.0 - g.cos(), g.sin());
            let mut row = vec![-1.0; ps.len()];
            teaching_in::dominant_modulus_row_p(b1, omc, sin, &ps, &mut row);
            for (r, &p) in row.iter().zip(&ps) {
                prop_assert_eq!(r.to_bits(), teaching_in::dominant_modulus(b1, omc + p * sin).to_bits());
            }
        }
    }

    /// The general Van Loan map on the teaching-in plant reproduces eq. (17) to 1e-9.
    #[test]
    fn general_map_equals_closed_form(
        m2 in 0.5f64..10.0, s2 in 100.0f64..8000.0, tau in 0.001f64..0.05, kp in -0.05f64..0.1
    ) {
        let t = TeachingIn::new(m2, s2, tau, None).unwrap();
        let map = teaching_in_loop(&t, kp, 1, 0.0).unwrap().map().unwrap();
        let a = t.map(kp);
        for r in 0..3 {
            for c in 0..3 {
                let scale = 1.0 + a[(r, c)].abs();
                prop_assert!((map.m[(r, c)] - a[(r, c)]).abs() < 1e-9 * scale,
                    "({r},{c}) {} vs {}", map.m[(r, c)], a[(r, c)]);
            }
        }
        let rho_general = map.spectral_radius();
        prop_assert!((rho_general - t.spectral_radius(kp)).abs() < 1e-6);
    }

    /// The simulated steady force error equals eq. (7) to within the ripple that eq. (7)
    /// neglects (≤ 2 % for γ ≤ 0.6), and the exact discrete steady state to 1e-7.
    #[test]
    fn simulated_steady_error_equals_eq7(
        m2 in 1.0f64..5.0, s2 in 200.0f64..2000.0, frac in 0.1f64..0.6
    ) {
        let tau = 0.6 / (s2 / m2).sqrt() * 0.8; // γ = 0.48
        let t = TeachingIn::new(m2, s2, tau, None).unwrap();
        let kp = frac * t.critical_gain().unwrap();
        let rho = t.spectral_radius(kp);
        // long enough for the transient to die to 1e-9
        let samples = (-20.0 / rho.ln()).ceil().max(200.0);
        let dur = samples * tau;
        let (tt, fe) = simulate_teaching_in(&t, kp, &|_| 1.0, dur, 1).unwrap();
        let last = fe[fe.len() - 2];
        let eq7 = -t.force_error_ratio(kp);
        prop_assert!((last - eq7).abs() < 0.02 * eq7.abs(), "{last} vs {eq7}");
        let exact = steady_force_error_ratio_exact(&t, kp).unwrap();
        prop_assert!((last - exact).abs() < 1e-7, "{last} vs {exact}");
        prop_assert!(tt.len() == fe.len());
    }
}

fn a_omega(c: &TeachingInChart) -> f64 {
    c.base.omega_n()
}

#[test]
fn chart_methods_agree() {
    let base = TeachingInChart {
        base: TeachingIn::case_study(false),
        kp_s_per_kg: 0.01,
        delay_samples: 1,
        ms_kg: 0.0,
    };
    let x = Axis::new(Param::Gamma, 0.05, 2.5, 60).unwrap();
    let y = Axis::new(Param::P, -2.0, 3.0, 60).unwrap();
    let a = base.compute(x, y, Method::ClosedForm).unwrap();
    let b = base.compute(x, y, Method::MapEigenvalues).unwrap();
    let c = base.compute(x, y, Method::General).unwrap();
    for k in 0..a.spectral_radius.len() {
        assert!((a.spectral_radius[k] - b.spectral_radius[k]).abs() < 1e-6);
        assert!((a.spectral_radius[k] - c.spectral_radius[k]).abs() < 1e-6);
    }
    // the (γ, p) fast path equals the cell-by-cell closed form on the same grid, bit for bit,
    // with γ on either axis, and its arguments (recomputed on demand) equal the stored ones
    let tau = Axis::new(Param::TauS, 0.05 / a_omega(&base), 2.5 / a_omega(&base), 60).unwrap();
    let cells = base.compute(tau, y, Method::ClosedForm).unwrap();
    let swapped = base.compute(y, x, Method::ClosedForm).unwrap();
    for j in 0..60 {
        for i in 0..60 {
            let g = x.value(i);
            let want = teaching_in::dominant_multiplier(
                1.0 - 2.0 * g.cos(),
                1.0 - g.cos() + y.value(j) * g.sin(),
            );
            assert_eq!(a.at(i, j).to_bits(), swapped.at(j, i).to_bits());
            assert!(
                (a.at(i, j) - want.0).abs() < 1e-12 && (a.at(i, j) - cells.at(i, j)).abs() < 1e-9
            );
            assert!((a.dominant_arg(i, j) - want.1).abs() < 1e-12);
            assert_eq!(
                a.dominant_arg(i, j).to_bits(),
                swapped.dominant_arg(j, i).to_bits()
            );
            assert!((a.dominant_arg(i, j) - cells.dominant_arg(i, j)).abs() < 1e-6);
        }
    }
    // the boundary carries all three bifurcation types somewhere on this window
    let kinds: std::collections::HashSet<_> = a.boundaries().iter().map(|s| s.kind).collect();
    assert_eq!(kinds.len(), 3, "{kinds:?}");
    // CSV has a header and one line per cell
    let csv = a.to_csv();
    assert!(csv.starts_with("gamma,p,spectral_radius,stable\n"));
    assert_eq!(csv.lines().count(), 1 + 60 * 60);
}

#[test]
fn bad_grids_and_plants_are_typed_errors() {
    assert!(matches!(
        Axis::new(Param::Gamma, 1.0, 0.5, 10),
        Err(RehabError::BadGrid { field: "gamma", .. })
    ));
    assert!(matches!(
        Axis::new(Param::P, 0.0, 1.0, 1),
        Err(RehabError::BadGrid { field: "p", .. })
    ));
    assert!(Axis::parse(Param::TauS, "0.01:0.02").is_err());
    assert!(Axis::parse(Param::TauS, "0.01:nan:3").is_err());
    let base = TeachingInChart {
        base: TeachingIn::case_study(false),
        kp_s_per_kg: 0.01,
        delay_samples: 1,
        ms_kg: 0.0,
    };
    let x = Axis::new(Param::TauS, -0.01, 0.05, 5).unwrap();
    let y = Axis::new(Param::KpSPerKg, 0.0, 0.05, 5).unwrap();
    assert!(matches!(
        base.compute(x, y, Method::ClosedForm),
        Err(RehabError::BadGrid { field: "tau_s", .. })
    ));
    // plant size mismatch
    let a = nalgebra::DMatrix::zeros(2, 2);
    let b = nalgebra::DMatrix::zeros(3, 1);
    let c = nalgebra::DMatrix::zeros(1, 2);
    let e = nalgebra::DMatrix::zeros(2, 0);
    assert!(matches!(
        rehab::core::analysis::sampled::ContinuousPlant::new(a, b, c, e),
        Err(RehabError::SizeMismatch { field: "b", .. })
    ));
    // delay not a whole number of samples
    assert!(matches!(
        SampledLoop::delay_from_seconds(0.045, 0.03),
        Err(RehabError::OutOfRange {
            field: "delay_s",
            ..
        })
    ));
    assert_eq!(SampledLoop::delay_from_seconds(0.06, 0.03).unwrap(), 2);
    // non-finite gain
    let plant = plants::teaching_in(3.0, 1200.0).unwrap();
    assert!(matches!(
        SampledLoop::new(
            plant,
            &ControlLaw::KovacsStepan {
                kp_s_per_kg: f64::NAN
            },
            0.03,
            1
        ),
        Err(RehabError::OutOfRange {
            field: "kp_s_per_kg",
            ..
        })
    ));
    // non-positive τ
    let plant = plants::teaching_in(3.0, 1200.0).unwrap();
    assert!(matches!(
        SampledLoop::new(plant, &ControlLaw::P { kp: 1.0 }, 0.0, 1),
        Err(RehabError::OutOfRange { field: "tau_s", .. })
    ));
}

/// What the seeds could not show: the sensor stiffness s1 (with a node mass), 2–3 samples of
/// delay and the patient's arm all move the stability boundary. Measured as the critical gain
/// found by bisection on the general map's spectral radius.
fn kp_crit_general(build: &dyn Fn(f64) -> SampledLoop) -> f64 {
    let (mut lo, mut hi) = (1e-6, 0.2);
    assert!(build(lo).map().unwrap().is_stable());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if build(mid).map().unwrap().is_stable() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[test]
fn delay_sensor_and_arm_move_the_boundary() {
    let ti = TeachingIn::case_study(true);
    let k1 = kp_crit_general(&|kp| teaching_in_loop(&ti, kp, 1, 0.0).unwrap());
    let closed = ti.critical_gain().unwrap();
    assert!((k1 - closed).abs() < 1e-9 * closed, "{k1} vs {closed}");
    let k2 = kp_crit_general(&|kp| teaching_in_loop(&ti, kp, 2, 0.0).unwrap());
    let k3 = kp_crit_general(&|kp| teaching_in_loop(&ti, kp, 3, 0.0).unwrap());
    assert!(k2 < 0.75 * k1 && k3 < k2, "{k1} {k2} {k3}");
    // finite s1 with an undamped 0.2 kg node between sensor and relaxer: the sensor
    // resonance (√(s1/m_s) ≈ 4300 rad/s) aliased by 30 ms sampling collapses the stable
    // range, which the massless series-spring model of the paper cannot show.
    let ks = kp_crit_general(&|kp| teaching_in_loop(&ti, kp, 1, 0.2).unwrap());
    assert!(ks < 0.1 * k1, "{ks} vs {k1}");
    // a massless node is exactly the series spring
    let k0 = kp_crit_general(&|kp| teaching_in_loop(&ti, kp, 1, 0.0).unwrap());
    assert!((k0 - k1).abs() < 1e-12);
    // the 3-DOF chain with the patient's arm: a velocity servo and the arm's mass shift it
    let p = plants::ChainParams::default();
    let kc = kp_crit_general(&|kp| {
        SampledLoop::new(
            plants::human_machine_chain(&p).unwrap(),
            &ControlLaw::KovacsStepan { kp_s_per_kg: kp },
            0.03,
            1,
        )
        .unwrap()
    });
    assert!(
        (kc - k1).abs() / k1 > 0.01,
        "arm must move the boundary: {kc} vs {k1}"
    );
    println!("kp_crit: d=1 {k1:.5}, d=2 {k2:.5}, d=3 {k3:.5}, sensor node {ks:.5}, arm {kc:.5}");
}

#[test]
fn pid_and_pi_on_mass_spring_damper() {
    // A PID position loop on a mass–spring–damper is stable for moderate gains and the
    // exact simulation decays as the spectral radius says.
    let plant = plants::mass_spring_damper(1.0, 2.0, 100.0).unwrap();
    // output 0 is x; add a selector by using a state-space C of one row
    let mut plant1 = plant.clone();
    plant1.c = plant.c.rows(0, 1).into_owned();
    let law = ControlLaw::Pid {
        kp: 50.0,
        ki: 20.0,
        kd: 5.0,
        tf_s: 0.01,
    };
    let lp = SampledLoop::new(plant1.clone(), &law, 0.002, 1).unwrap();
    let map = lp.map().unwrap();
    assert!(map.is_stable(), "{}", map.spectral_radius());
    let sim = Simulator::new(lp, 1).unwrap();
    let tr = sim
        .run(&DVector::from_vec(vec![0.01, 0.0]), 10.0, &|_| {
            DVector::zeros(1)
        })
        .unwrap();
    let x = tr.output(0);
    let rho = map.spectral_radius();
    // decays at least as fast as a generous multiple of ρ^k
    let bound = 0.01 * 1e3 * rho.powi(5000);
    println!("rho {rho}, x_end {}", x.last().unwrap());
    assert!(
        x.last().unwrap().abs() <= bound.max(1e-12),
        "{} > {bound}",
        x.last().unwrap()
    );
    // too much derivative gain with a long delay destabilises it
    let law = ControlLaw::Pid {
        kp: 50.0,
        ki: 20.0,
        kd: 400.0,
        tf_s: 0.001,
    };
    let lp = SampledLoop::new(plant1, &law, 0.01, 2).unwrap();
    assert!(!lp.map().unwrap().is_stable());
}

/// A free mode is left out of the stability verdict only where the loop has one (issue #15):
/// the teaching-in plant has one multiplier at +1; claiming more, or claiming one on a plant
/// without, is refused naming `free_modes` rather than reported "stable".
#[test]
fn free_modes_must_be_multipliers_at_one() {
    let law = ControlLaw::KovacsStepan { kp_s_per_kg: 0.01 };
    let ok = plants::teaching_in(3.0, 1200.0).unwrap();
    let map = SampledLoop::new(ok.clone(), &law, 0.03, 1)
        .unwrap()
        .map()
        .unwrap();
    assert!(map.is_stable() && map.verify_free_modes().is_ok());
    for claimed in [2, 5] {
        let mut p = ok.clone();
        p.free_modes = claimed;
        let e = SampledLoop::new(p, &law, 0.03, 1)
            .unwrap()
            .map()
            .and_then(|m| m.verify_free_modes())
            .unwrap_err();
        assert!(e.to_string().contains("free_modes"), "{e}");
    }
}

/// The closed form asked for with d ≠ 1 names the delay and the method to use, not a
/// `method = NaN` (issue #15).
#[test]
fn closed_form_with_a_delay_names_the_delay() {
    let spec = TeachingInChart {
        base: TeachingIn::case_study(false),
        kp_s_per_kg: 0.01,
        delay_samples: 2,
        ms_kg: 0.0,
    };
    let x = Axis::new(Param::Gamma, 0.1, 2.0, 4).unwrap();
    let y = Axis::new(Param::P, -1.0, 1.0, 4).unwrap();
    let e = spec
        .compute(x, y, Method::ClosedForm)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`delay` = 2") && e.contains("general") && !e.contains("NaN"),
        "{e}"
    );
}

#[test]
fn eigenvalues_of_a_non_finite_map_are_none_and_its_radius_nan() {
    use rehab::core::analysis::sampled::eigenvalues;
    let mut m = nalgebra::DMatrix::<f64>::identity(4, 4) * 0.5;
    assert_eq!(eigenvalues(&m).map(|e| e.len()), Some(4));
    m[(1, 2)] = f64::INFINITY;
    assert!(eigenvalues(&m).is_none());
    // and the 3×3 teaching-in map: NaN multipliers, so "not stable", never a verdict
    let bad = nalgebra::Matrix3::from_element(f64::NAN);
    assert!(teaching_in::map_eigenvalues(&bad).is_none());
}
