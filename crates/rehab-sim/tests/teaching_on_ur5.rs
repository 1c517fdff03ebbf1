//! The analysis holds on the real thing: the Kovács–Stépán teaching-in loop on the full 3-D
//! Rapier UR5 against `rehab-core`'s predictions for the same τ, d, m2 and s2.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use rehab_core::analysis::sim::{measure_period, steady_force_error_ratio_exact};
use rehab_core::analysis::TeachingIn;
use rehab_sim::teaching::{run, TeachingInRun};

fn ti() -> TeachingIn {
    TeachingIn::case_study(true)
}

/// The steady force error at the samples against the exact sampled map's (the sensed force
/// is sampled, so the reference is the map's fixed point, 0.6073 here, not eq. (7)'s
/// mean-delay 0.6000): within 0.5 % at the physics steps of 0.1 ms and of 1 ms (the inner
/// servo holds the payload's whole wrench and the handle follows the face's own motion, so
/// the coarse step adds no parallel admittance and no step of lag).
#[test]
fn steady_force_error_ratio_within_half_a_percent_of_the_exact_map() {
    let eq7 = ti().force_error_ratio(0.01);
    let exact = -steady_force_error_ratio_exact(&ti(), 0.01).unwrap();
    for dt in [1e-4, 1e-3] {
        let mut r = TeachingInRun::case_study(0.01);
        r.duration_s = 1.6;
        r.dt_s = dt;
        let (t, f) = run(&r).unwrap();
        let late: Vec<f64> = t
            .iter()
            .zip(&f)
            .filter(|(t, _)| **t > 1.0)
            .map(|(_, f)| *f)
            .collect();
        let ratio = -late.iter().sum::<f64>() / late.len() as f64 / r.force_n;
        println!("UR5 teaching-in, kp = 0.01, dt = {dt} s: force error ratio {ratio:.4} (exact sampled map: {exact:.4}, eq. 7: {eq7:.4})");
        assert!(
            (ratio - exact).abs() / exact < 0.005,
            "dt {dt}: {ratio} vs {exact}"
        );
    }
}

fn growth(kp: f64) -> (f64, Vec<f64>, Vec<f64>) {
    let mut r = TeachingInRun::case_study(kp);
    r.force_n = 2.0;
    r.force_until_s = 0.09;
    r.duration_s = 6.0;
    // a bench run of the loop's growth: the supervisor still runs, with its TCP speed,
    // workspace, sensor-range and vibration limits opened so that a growing vibration is
    // seen, not stopped (a vibration monitor at 1 kHz counts no half-cycle)
    r.safety.tcp_speed_limit_m_per_s = Some(5.0);
    r.safety.workspace_radius_m = Some(1.5);
    r.safety.vibration_min_hz = Some(1000.0);
    r.safety.loosen = vec![
        "tcp_speed_limit_m_per_s".to_string(),
        "vibration_min_hz".to_string(),
    ];
    r.sensor_range_n = 1e6;
    let (t, f) = run(&r).unwrap();
    // the growth per sample while the vibration is small (before the UR5's joint speed
    // limit stops a growing one), as the summary measures it
    // (and up to where it reaches 10 N, a large one's stop comes later)
    let to = t
        .iter()
        .zip(&f)
        .find(|(_, f)| f.abs() > 10.0)
        .map_or(3.0, |(t, _)| t.min(3.0));
    let g = rehab_core::analysis::sim::measure_growth_per_sample(&t, &f, 0.2, to, r.tau_s).unwrap();
    (g, t, f)
}

#[test]
fn self_excited_vibration_at_the_ns_frequency_within_3_percent() {
    let kc = ti().critical_gain().unwrap();
    let (g, t, f) = growth(1.08 * kc);
    assert!(g > 1.0, "above kp_crit the vibration grows: {g}");
    // the period while the vibration is small (below 10 N and t < 3 s, the window the growth is
    // measured in): once it has grown until the inner servo meets the UR5's torque limits, the
    // commanded TCP speed is reached late and the vibration slows (a real limit the analysis'
    // ideal velocity source does not have)
    let n = t
        .iter()
        .zip(&f)
        .take_while(|(t, f)| **t < 3.0 && f.abs() <= 10.0)
        .count();
    let period = measure_period(&t[..n], &f[..n], 1.0).unwrap();
    let f_meas = 1.0 / period;
    let f_ns = ti().ns_frequency_hz().unwrap();
    println!("UR5 teaching-in at 1.08 kp_crit: vibration {f_meas:.3} Hz, Neimark–Sacker prediction {f_ns:.3} Hz");
    assert!((f_meas - f_ns).abs() / f_ns < 0.03, "{f_meas} vs {f_ns}");
}

#[test]
fn stability_boundary_by_bisection_within_3_percent_of_kp_crit() {
    let kc = ti().critical_gain().unwrap();
    let (mut lo, mut hi) = (0.7 * kc, 1.3 * kc);
    assert!(growth(lo).0 < 1.0 && growth(hi).0 > 1.0);
    for _ in 0..7 {
        let mid = 0.5 * (lo + hi);
        if growth(mid).0 < 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let found = 0.5 * (lo + hi);
    println!("UR5 teaching-in: stability boundary by bisection {found:.5} s/kg, analytic kp_crit {kc:.5} s/kg ({:+.2} %)", (found - kc) / kc * 100.0);
    assert!((found - kc).abs() / kc < 0.03, "{found} vs {kc}");
}
