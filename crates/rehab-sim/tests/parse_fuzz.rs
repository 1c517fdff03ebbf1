//! proptest over the Rust entry points that parse what a user types (issue #15): scenario
//! text and `--set` overrides, URDF, and the CLI's grids and intervals. Each input gives a
//! value or a typed error with a message, never a panic; what parses is usable (a scenario
//! that loads validated, a URDF model whose kinematics are finite, an interval with
//! finite MIN ≤ MAX). 256 cases per property.
#![allow(clippy::unwrap_used, missing_docs)]

use proptest::prelude::*;
use rehab_core::robot::{Data, Model};
#[cfg(feature = "robust")]
use rehab_sim::certify::parse_interval;
use rehab_sim::scenario::Scenario;
use rehab_sim::sweep::Axis;

const SCENARIOS: [&str; 4] = [
    "teaching_in_stable.toml",
    "spastic_circle_pid.toml",
    "singularity_pass_wrist.toml",
    "teaching_then_replay.toml",
];
const UR5: &str = include_str!("../../../urdf/ur5.urdf");

fn scenario_text(file: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../scenarios/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// A value a user might type after `=`: numbers of every size and sign, NaN and inf, strings,
/// booleans, arrays and tables, and malformed text.
fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-1e4..1e4f64).prop_map(|v| format!("{v}")),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("true".to_string()),
        "[a-z\\-]{0,12}".prop_map(|s| format!("\"{s}\"")),
        prop::collection::vec(-10.0..10.0f64, 0..5).prop_map(|v| format!("{v:?}")),
        Just("{ x = 1 }".to_string()),
        "[^\n]{0,8}",
    ]
}

fn field_path() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("session.duration_s".to_string()),
        Just("session.dt_s".to_string()),
        Just("session.tau_s".to_string()),
        Just("session.delay_samples".to_string()),
        Just("session.seed".to_string()),
        Just("sensor.noise_n".to_string()),
        Just("sensor.range_n".to_string()),
        Just("patient.kind".to_string()),
        Just("patient.force_n".to_string()),
        Just("controller.kind".to_string()),
        Just("controller.kp_s_per_kg".to_string()),
        Just("path.kind".to_string()),
        Just("orthosis.s2_n_per_m".to_string()),
        "[a-z_]{1,8}\\.[a-z_]{1,10}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn overrides_load_or_name_their_field(
        file in prop::sample::select(SCENARIOS.to_vec()),
        sets in prop::collection::vec((field_path(), toml_value()), 1..4),
    ) {
        let text = scenario_text(file);
        let sets: Vec<String> = sets.iter().map(|(p, v)| format!("{p}={v}")).collect();
        match Scenario::apply_overrides(&text, &sets, file) {
            Err(e) => prop_assert!(!e.to_string().is_empty()),
            Ok(t) => match Scenario::from_toml(&t, file) {
                Ok(sc) => prop_assert!(sc.session.duration_s > 0.0 && sc.session.dt_s > 0.0),
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            },
        }
    }

    #[test]
    fn mangled_scenario_text_is_refused_not_panicked(
        file in prop::sample::select(SCENARIOS.to_vec()),
        cut in 0.0..1.0f64,
        len in 0usize..40,
        insert in "[^\u{0}]{0,6}",
    ) {
        // a piece cut out of the file and something typed in its place
        let text = scenario_text(file);
        let mut at = (cut * text.len() as f64) as usize;
        while !text.is_char_boundary(at) {
            at -= 1;
        }
        let mut end = (at + len).min(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mangled = format!("{}{insert}{}", &text[..at], &text[end..]);
        if let Err(e) = Scenario::from_toml(&mangled, file) {
            prop_assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn mangled_urdf_is_refused_or_gives_finite_kinematics(
        cut in 0.0..1.0f64,
        len in 0usize..200,
        insert in prop_oneof![Just(String::new()), Just("<joint".to_string()),
                              Just("nan".to_string()), Just("1e400".to_string()),
                              "[ -~]{0,10}"],
        tip in prop::sample::select(vec!["tool0", "orthosis", "wrist_3_link", "nope"]),
    ) {
        let mut at = (cut * UR5.len() as f64) as usize;
        while !UR5.is_char_boundary(at) {
            at -= 1;
        }
        let end = (at + len).min(UR5.len());
        let mangled = format!("{}{insert}{}", &UR5[..at], &UR5[end..]);
        match Model::<6>::from_urdf_str(&mangled, "base_link", tip) {
            Err(e) => prop_assert!(!e.to_string().is_empty()),
            Ok(m) => {
                let mut d = Data::new(&m);
                let q = nalgebra::SVector::<f64, 6>::from_element(0.3);
                let t = m.tip_pose(&mut d, &q).to_homogeneous();
                prop_assert!(t.iter().all(|v| v.is_finite()), "{t}");
            }
        }
    }

    #[test]
    fn cli_intervals_and_grids_parse_or_name_the_flag(
        text in prop_oneof![
            "[0-9eE.+\\-:, a-z]{0,16}",
            (any::<f64>(), any::<f64>()).prop_map(|(a, b)| format!("{a}:{b}")),
            (-1e4..1e4f64, -1e4..1e4f64).prop_map(|(a, b)| format!("{a}:{b}")),
        ],
    ) {
        #[cfg(feature = "robust")] // the certify subcommand's intervals
        match parse_interval(&text, "--s2") {
            Ok((lo, hi)) => prop_assert!(lo.is_finite() && hi.is_finite() && lo <= hi),
            Err(e) => prop_assert!(e.to_string().contains("--s2"), "{e}"),
        }
        match Axis::parse(&text) {
            Ok(a) => prop_assert!(!a.path.is_empty() && !a.values.is_empty()),
            Err(e) => prop_assert!(e.contains("--grid"), "{e}"),
        }
    }
}
