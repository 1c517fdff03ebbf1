//! The singularity pass on the Rapier UR5 from the shipped scenario: Sharifi et al.'s
//! singularity-robust law takes the orthosis through the wrist singularity twice within the
//! UR5's joint speed limit and a few millimetres of the line; the plain task-space inverse
//! dynamics on the same pass does not.
#![allow(clippy::unwrap_used, missing_docs)]

mod common;

fn run(sets: &[&str]) -> rehab_sim::session::Summary {
    common::run("singularity_pass_wrist.toml", sets)
}

#[test]
fn wrist_singularity_pass_on_the_ur5() {
    let ours = run(&[]);
    let plain = run(&["controller.robust=false"]);
    let (speed, mean, peak) = (
        ours.peak_joint_speed_rad_per_s.unwrap(),
        ours.singular_pass.unwrap().mean_position_error_m,
        ours.singular_pass.unwrap().radial_error_peak_m,
    );
    let switches = ours.singular_pass.unwrap().region_switches;
    println!(
        "wrist pass on the UR5: singularity-robust peak joint speed {speed:.3} rad/s, tracking mean {:.2} mm, peak {:.2} mm, {switches} region switches; plain J⁻¹ peak {:.1} rad/s, peak error {:.1} mm",
        mean * 1e3,
        peak * 1e3,
        plain.peak_joint_speed_rad_per_s.unwrap(),
        plain.singular_pass.unwrap().radial_error_peak_m * 1e3
    );
    assert!(speed < std::f64::consts::PI, "{speed}");
    assert!(mean < 0.003 && peak < 0.01, "{mean} {peak}");
    // two passes through the singular region, each in and out through Ω1 and Ω2
    assert!(
        (4..=8).contains(&switches) && switches % 2 == 0,
        "{switches}"
    );
    assert_eq!(ours.safety_events, 0);
    // the plain law drives a joint past π rad/s (the limiter's correction of the predicted
    // speed cannot hold a law that ill-conditioned): the supervisor stops it on that step
    // (category 1: the ramp, then the brakes), and the arm is at rest within 1 s: the stop's
    // event and its at-rest event
    assert!(plain.peak_joint_speed_rad_per_s.unwrap() > std::f64::consts::PI);
    assert!(plain.peak_joint_speed_rad_per_s.unwrap() < 1.05 * std::f64::consts::PI);
    assert_eq!(
        (plain.safety_events, plain.safety_state.as_str()),
        (2, "braked")
    );
    assert!(plain.rest_after_stop_s.unwrap() <= 1.0, "{plain:?}");
}
