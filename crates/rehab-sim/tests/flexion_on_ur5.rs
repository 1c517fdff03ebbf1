//! Moughamir et al.'s sagittal flexion on the full 3-D Rapier UR5, from the shipped scenarios,
//! with the supervisor in the loop. The paper's ideal weight machine (M_d = 1 kg) swings the
//! UR5 past its joint speed limit under the subject's 20 N, 3 Hz disturbance; the shipped
//! scenarios retune M_d to 1.5 kg, and the movement then completes within the UR5's limits.
//! The figures are compared with the paper's (2.88 cm / 0.712 for x̃max = 10 cm, 1.61 cm /
//! 0.678 for 5 cm) with the tolerances the retune leaves: the heavier machine follows the
//! path more closely, so the error is smaller and α larger at 10 cm. The paper's own figures
//! are reproduced on the point mass in `tests/controllers.rs`.
#![allow(clippy::unwrap_used, missing_docs)]

mod common;

fn run(file: &str) -> rehab_sim::session::Summary {
    common::run(file, &[])
}

#[test]
fn flexion_on_the_ur5_matches_the_paper() {
    let s10 = run("moughamir_flexion_10cm.toml");
    let s5 = run("moughamir_flexion_5cm.toml");
    let (e10, e5) = (
        s10.section.flexion().unwrap().mean_position_error_m,
        s5.section.flexion().unwrap().mean_position_error_m,
    );
    println!(
        "flexion on the UR5: x̃max 10 cm: mean error {:.2} cm (paper 2.88), mean α {:.3} (0.712), done in {:.2} s; 5 cm: {:.2} cm (1.61), α {:.3} (0.678), {:.2} s",
        e10 * 100.0,
        s10.section.flexion().unwrap().alpha_index,
        s10.section.flexion().unwrap().completed_s.unwrap_or(f64::NAN),
        e5 * 100.0,
        s5.section.flexion().unwrap().alpha_index,
        s5.section.flexion().unwrap().completed_s.unwrap_or(f64::NAN)
    );
    assert!(
        s10.section.flexion().unwrap().completed_s.is_some()
            && s5.section.flexion().unwrap().completed_s.is_some(),
        "the movement must complete"
    );
    assert!(e5 < e10, "the smaller workspace gives the smaller error");
    // within the UR5's limits, no stop
    for s in [&s10, &s5] {
        assert!(
            s.peak_joint_speed_rad_per_s.unwrap() < std::f64::consts::PI,
            "{s:?}"
        );
        assert!(s.peak_tcp_speed_m_per_s < 1.5, "{s:?}");
        assert_eq!((s.safety_events, s.safety_state.as_str()), (0, "normal"));
    }
    // the 5 cm case, where the impedance part dominates, reproduces the paper's 1.61 cm /
    // 0.678 (measured 1.64 cm / 0.672): within 3 % and 0.01 (docs/sessions.md's table has the
    // figures, held to the code by tests/readme_figures.rs)
    assert!((e5 - 0.0161).abs() < 0.03 * 0.0161, "{e5}");
    assert!(
        (s5.section.flexion().unwrap().alpha_index - 0.678).abs() < 0.01,
        "{}",
        s5.section.flexion().unwrap().alpha_index
    );
    // the 10 cm case: the heavier machine (M_d = 1.5 kg) is pushed less far off the path
    // than the paper's 1 kg, so the error is below the paper's 2.88 cm and α above its 0.712
    // (measured 2.23 cm / 0.777)
    assert!(e10 < 0.0288 && e10 > 0.7 * 0.0288, "{e10}");
    let a10 = s10.section.flexion().unwrap().alpha_index;
    assert!(a10 > 0.712 && a10 < 0.712 + 0.1, "{a10}");
}
