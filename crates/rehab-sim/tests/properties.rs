//! Property tests of what a user types: any physics step, controller period and delay either
//! makes a scenario that runs or is refused with an error naming the field; never a panic
//! (issue #13: teaching-in computed `k % ratio` with ratio 0 when τ < dt/2).
#![allow(clippy::unwrap_used, missing_docs)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use proptest::prelude::*;
use rehab_sim::scenario::Scenario;

mod common;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn any_clock_runs_or_is_refused(
        file in prop_oneof![
            Just("teaching_in_stable.toml"),
            Just("spastic_circle_pid.toml"),
            Just("singularity_pass_wrist.toml"),
        ],
        dt in prop_oneof![Just(0.0), Just(-1e-3), 1e-5..2e-2f64],
        r in prop_oneof![Just(0.0), Just(0.4), 0.0..3.0f64, (1u32..40).prop_map(f64::from)],
        d in 0usize..12,
    ) {
        // τ = r·dt: whole ratios run, fractional and sub-step ones are refused
        let tau = r * dt;
        let path = format!("{}/../../scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap();
        let sets = vec![
            format!("session.dt_s={dt:e}"),
            format!("session.tau_s={tau:e}"),
            format!("session.delay_samples={d}"),
            "session.duration_s=0.01".to_string(),
        ];
        let text = Scenario::apply_overrides(&text, &sets, file).unwrap();
        match Scenario::from_toml(&text, file) {
            Ok(sc) => {
                let r = rehab_sim::session::run(&sc, None, &Arc::new(AtomicBool::new(false)), &mut |_| {});
                let s = r.unwrap();
                prop_assert!(s.simulated_s > 0.0 && s.peak_joint_speed_rad_per_s.unwrap().is_finite());
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.contains("session."), "{m}");
            }
        }
    }
}
