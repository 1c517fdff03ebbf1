//! The README's first Rust example: `cargo run --release --example first_steps`.
use rehab::core::analysis::TeachingIn;
use rehab::sim::{scenario::Scenario, session};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Kovács & Stépán's case study: a 3 kg handle on a 1200 N/m relaxer, sampled every 30 ms
    let analysis = TeachingIn::new(3.0, 1200.0, 0.03, None)?;
    let kp_crit = analysis.critical_gain().ok_or("no stable gain")?;
    println!(
        "kp_crit = {kp_crit:.5} s/kg; at kp = 0.01 the force error settles at {:.3} (eq. 7)",
        analysis.force_error_ratio(0.01)
    );
    // the same loop on the simulated UR5, the supervisor last
    let sc = Scenario::from_toml(
        include_str!("../scenarios/teaching_in_stable.toml"),
        "stable",
    )?;
    let summary = session::run(&sc, None, &Default::default(), &mut |_| {})?;
    let measured = summary
        .section
        .teaching_phase()
        .and_then(|t| t.force_error_ratio);
    println!("simulated: {measured:?}, safety {}", summary.safety_state);
    Ok(())
}
