//! Robust stability by SDP (clarabel): a common quadratic Lyapunov function over an interval
//! of patient stiffness.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use rehab::core::analysis::robust::{
    certify_maps, certify_teaching_in, max_certified_gain, verified_decay, Uncertainty,
};
use rehab::core::analysis::TeachingIn;
use rehab::core::RehabError;

fn unc(s2: (f64, f64)) -> Uncertainty {
    Uncertainty {
        s2_n_per_m: s2,
        tau_s: (0.03, 0.03),
        delays: vec![1],
        points: 12,
    }
}

#[test]
fn case_study_gain_is_certified_over_stiffness_interval() {
    let base = TeachingIn::case_study(false);
    let rep = certify_teaching_in(&base, 0.01, &unc((800.0, 1600.0)), 1e-3).unwrap();
    assert!(rep.certified);
    let rho = rep.decay_rate.unwrap();
    // the common decay rate is no better than the worst frozen map, and below 1
    assert!(
        rho >= rep.worst_frozen_radius - 1e-9 && rho < 1.0,
        "{rho} {}",
        rep.worst_frozen_radius
    );
    // (arbitrary switching among the sampled values is what is proven; see module docs)
    let p = rep.lyapunov.unwrap();
    let maps = unc((800.0, 1600.0)).teaching_in_maps(&base, 0.01).unwrap();
    assert_eq!(maps.len(), 12);
    // quotient maps are 2×2 here; P must be 2×2
    assert_eq!(p.nrows(), 2);
    // P is symmetric positive definite and the check finds no decay rate without maps
    assert!(p.clone().symmetric_eigen().eigenvalues.min() >= 1.0 - 1e-6);
    assert_eq!(verified_decay(&p, &[]), Some(0.0));
}

#[test]
fn unstable_corner_is_not_certified() {
    // kp = 0.02 is stable at s2 = 1200 N/m but not at 1800 N/m (frozen kp_crit < 0.02 there)
    let base = TeachingIn::case_study(false);
    let stiff = TeachingIn::new(3.0, 1800.0, 0.03, None).unwrap();
    assert!(!stiff.is_stable(0.02));
    let rep = certify_teaching_in(&base, 0.02, &unc((1000.0, 1800.0)), 1e-3).unwrap();
    assert!(!rep.certified);
    assert!(rep.worst_frozen_radius >= 1.0);
}

#[test]
fn largest_certified_gain_is_below_the_stiffest_frozen_limit() {
    let base = TeachingIn::case_study(false);
    let u = unc((800.0, 1600.0));
    let (kp, rep) = max_certified_gain(&base, &u, 1e-3).unwrap();
    let stiff = TeachingIn::new(3.0, 1600.0, 0.03, None).unwrap();
    let frozen = stiff.critical_gain().unwrap();
    assert!(rep.certified);
    assert!(kp < frozen && kp > 0.5 * frozen, "{kp} vs frozen {frozen}");
    println!("max certified kp over s2 ∈ [800, 1600] N/m: {kp:.5} s/kg (frozen limit {frozen:.5})");
}

#[test]
fn delay_interval_embeds_in_one_state_space() {
    let base = TeachingIn::case_study(false);
    let u = Uncertainty {
        s2_n_per_m: (1000.0, 1400.0),
        tau_s: (0.025, 0.03),
        delays: vec![1, 2],
        points: 4,
    };
    let maps = u.teaching_in_maps(&base, 0.005).unwrap();
    assert_eq!(maps.len(), 4 * 4 * 2);
    assert!(maps.iter().all(|m| m.nrows() == 4));
    let rep = certify_teaching_in(&base, 0.005, &u, 1e-2).unwrap();
    assert!(rep.certified, "{rep:?}");
}

#[test]
fn bad_intervals_are_typed_errors() {
    let base = TeachingIn::case_study(false);
    assert!(matches!(
        certify_teaching_in(&base, 0.01, &unc((1600.0, 800.0)), 1e-3),
        Err(RehabError::BadGrid {
            field: "s2_n_per_m",
            ..
        })
    ));
    assert!(matches!(
        certify_teaching_in(&base, 0.01, &unc((-1.0, 800.0)), 1e-3),
        Err(RehabError::OutOfRange {
            field: "s2_n_per_m.min",
            ..
        })
    ));
    let mut u = unc((800.0, 1600.0));
    u.delays.clear();
    assert!(matches!(
        certify_teaching_in(&base, 0.01, &u, 1e-3),
        Err(RehabError::BadGrid {
            field: "delays",
            ..
        })
    ));
}

#[test]
fn a_family_beyond_f64_is_refused_not_hung() {
    // found by the fuzz suite: kp = −1e300 over s2 up to 5.7e16 made maps of inf and NaN, on
    // which nalgebra's SVD and Schur iterate without bound
    let base = TeachingIn::new(3.0, 551.86, 0.03, None).unwrap();
    let mut u = unc((551.86, 5.68e16));
    u.delays = vec![0, 3];
    u.points = 3;
    let r = certify_teaching_in(&base, -1e300, &u, 1e-3);
    assert!(matches!(r, Err(RehabError::Numerical { .. })), "{r:?}");
    let nan = nalgebra::DMatrix::from_element(3, 3, f64::NAN);
    assert!(matches!(
        certify_maps(&[nan], 1e-3),
        Err(RehabError::Numerical { .. })
    ));
}
