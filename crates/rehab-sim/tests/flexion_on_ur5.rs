//! Moughamir et al.'s flexion scenario on the Rapier UR5 against the paper's figures.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use rehab_sim::flexion::{run_with, FlexionRun};

#[test]
fn flexion_on_the_ur5_matches_the_paper() {
    let r10 = run_with(&FlexionRun::paper(0.10), &mut |_, _, _, _, _| true).unwrap();
    let r5 = run_with(&FlexionRun::paper(0.05), &mut |_, _, _, _, _| true).unwrap();
    println!("UR5 flexion: x̃max 10 cm: mean error {:.2} cm, mean α {:.3}, done in {:?} s; 5 cm: {:.2} cm, {:.3}, {:?} s (paper 2.88/0.712, 1.61/0.678); peak joint speed {:.2} rad/s", r10.mean_error_m * 100.0, r10.mean_alpha, r10.completed_s, r5.mean_error_m * 100.0, r5.mean_alpha, r5.completed_s, r10.peak_joint_speed_rad_per_s.max(r5.peak_joint_speed_rad_per_s));
    assert!(r10.completed_s.is_some() && r5.completed_s.is_some());
    assert!(r5.mean_error_m < r10.mean_error_m);
    assert!(
        (r10.mean_error_m - 0.0288).abs() < 0.15 * 0.0288,
        "{}",
        r10.mean_error_m
    );
    assert!(
        (r5.mean_error_m - 0.0161).abs() < 0.15 * 0.0161,
        "{}",
        r5.mean_error_m
    );
    assert!((r10.mean_alpha - 0.712).abs() < 0.05 && (r5.mean_alpha - 0.678).abs() < 0.05);
}
