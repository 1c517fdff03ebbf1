//! Moughamir et al.'s sagittal flexion on the full 3-D Rapier UR5, from the shipped scenarios:
//! the mean position error and mean α are comparable to the paper's (2.88 cm / 0.712 for
//! x̃max = 10 cm, 1.61 cm / 0.678 for 5 cm), and the smaller workspace gives the smaller
//! error.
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
        s10.mean_position_error_m.unwrap(),
        s5.mean_position_error_m.unwrap(),
    );
    println!(
        "flexion on the UR5: x̃max 10 cm: mean error {:.2} cm (paper 2.88), mean α {:.3} (0.712), done in {:.2} s; 5 cm: {:.2} cm (1.61), α {:.3} (0.678), {:.2} s",
        e10 * 100.0,
        s10.alpha_index,
        s10.completed_s.unwrap_or(f64::NAN),
        e5 * 100.0,
        s5.alpha_index,
        s5.completed_s.unwrap_or(f64::NAN)
    );
    assert!(
        s10.completed_s.is_some() && s5.completed_s.is_some(),
        "the movement must complete"
    );
    assert!(e5 < e10, "the smaller workspace gives the smaller error");
    // ±10 % on the error, ±0.03 on α (the point-mass test in tests/controllers.rs uses the same)
    assert!((e10 - 0.0288).abs() < 0.1 * 0.0288, "{e10}");
    assert!((e5 - 0.0161).abs() < 0.1 * 0.0161, "{e5}");
    assert!(
        (s10.alpha_index - 0.712).abs() < 0.03,
        "{}",
        s10.alpha_index
    );
    assert!((s5.alpha_index - 0.678).abs() < 0.03, "{}", s5.alpha_index);
}
