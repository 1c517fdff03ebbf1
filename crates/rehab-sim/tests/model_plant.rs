//! The model plant (`session.plant = "model"`, rehab-core's own dynamics) against the Rapier
//! world it stands in for, and both against the analysis (issue #14's fidelity list).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use nalgebra::{SVector, Vector3};
use rehab_core::robot::{Data, Model};
use rehab_sim::plant::ModelPlant;
use rehab_sim::plant::{
    orthosis_parts, with_parts_on_wrist, Integrator, OrthosisModel, OrthosisParams, Plant, Ur5World,
};
use rehab_sim::scenario::{Scenario, DEFAULT_SCENARIO};

/// The bare arm the plants step (their sensor and orthosis are bodies of their own).
fn arm() -> Model<6> {
    rehab_sim::kinds::plant::arm_model().unwrap()
}

/// One step from the same state, the same torques and patient force: from rest the joint
/// accelerations of the two plants agree to rounding; moving, they differ by O(dt), because
/// Rapier's multibody takes the Coriolis terms semi-implicitly into its augmented mass matrix
/// (`Multibody::update_acceleration`) where the model plant takes them explicitly.
#[test]
fn one_step_from_the_same_state_gives_the_same_accelerations() {
    let m = arm();
    let q0 = SVector::<f64, 6>::from([0.3, -1.1, 1.3, -0.8, 1.2, 0.4]);
    let o = OrthosisParams::default();
    assert_eq!(o.model, OrthosisModel::Rigid);
    let dt = 1e-3;
    let mut rapier = Ur5World::builder(&m)
        .orthosis(o)
        .at(&q0)
        .dt_s(dt)
        .build()
        .unwrap();
    let mut model = ModelPlant::new(&m, o, &q0, dt, 1, 0.0).unwrap();
    let tau = SVector::<f64, 6>::from([5.0, 20.0, 8.0, 1.0, 0.5, 0.2]);
    let f = Vector3::new(2.0, -1.0, 3.0);
    let (mut first, mut worst) = (f64::NAN, 0.0f64);
    for k in 0..3 {
        let (_, v0r) = rapier.joint_state();
        let (_, v0m) = model.joint_state();
        for p in [&mut rapier as &mut dyn Plant, &mut model] {
            p.set_joint_torques(&tau);
            p.set_patient_force(&f);
            p.step();
        }
        let ((qr, v1r), (qm, v1m)) = (rapier.joint_state(), model.joint_state());
        let (ar, am) = ((v1r - v0r) / dt, (v1m - v0m) / dt);
        let rel = (ar - am).norm() / am.norm();
        println!(
            "step {k}: |a_rapier − a_model|/|a_model| = {rel:.2e}, |Δq| = {:.2e} rad",
            (qr - qm).norm()
        );
        if k == 0 {
            first = rel;
            // from rest the sensed force and the handle agree as well
            let d = (rapier.sensor_force_in_sensor() - model.sensor_force_in_sensor()).norm();
            let e = (rapier.relaxer_deflection() - model.relaxer_deflection()).norm();
            assert!(d < 1e-6 && e < 1e-12, "sensor {d} N, relaxer {e} m");
        }
        worst = worst.max(rel);
    }
    assert!(first < 1e-10, "from rest: {first}");
    assert!(worst < 1e-3, "moving: {worst}");
}

/// At rest under gravity compensation (the arm with the orthosis folded in), the model plant
/// stays at rest: no start-up kick, the sensor reads the payload's weight.
#[test]
fn gravity_compensation_holds_the_model_plant() {
    let m = arm();
    let o = OrthosisParams::default();
    let q0 = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let payload = rehab_sim::kinds::plant::supervisor_model(&o).unwrap();
    let g = payload.gravity(&mut Data::new(&payload), &q0);
    let mut p = ModelPlant::new(&m, o, &q0, 1e-3, 1, 0.0).unwrap();
    p.set_joint_torques(&g);
    for _ in 0..2000 {
        p.step();
    }
    let (q, qd) = p.joint_state();
    assert!((q - q0).norm() < 1e-6 && qd.norm() < 1e-6, "{q} {qd}");
    let weight = (o.m2_kg + o.sensor_mass_kg) * 9.81;
    assert!((p.sensor_force_in_sensor().norm() - weight).abs() < 1e-6);
}

/// The default session on `plant` ("rapier", "model", or "rk4": the model plant by RK4).
fn session(plant: &str, duration: f64, out: Option<std::path::PathBuf>) -> serde_json::Value {
    let mut sets = vec![format!("session.duration_s={duration}")];
    if plant == "rk4" {
        sets.push("session.plant=\"model\"".into());
        sets.push("session.integrator=\"rk4\"".into());
    } else {
        sets.push(format!("session.plant=\"{plant}\""));
    }
    let text = Scenario::apply_overrides(DEFAULT_SCENARIO, &sets, "t").unwrap();
    let sc = Scenario::from_toml(&text, "t").unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let s = rehab_sim::session::run(&sc, out, &stop, &mut |_| {}).unwrap();
    serde_json::to_value(&s).unwrap()
}

/// The first second of the default session: the joints of the two plants within 1e-4 rad at
/// every logged sample.
#[test]
fn the_first_second_of_the_default_session_agrees_joint_by_joint() {
    let dir = std::env::temp_dir().join(format!("rehab-model-plant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let q = |plant: &str| {
        let out = dir.join(format!("{plant}.mcap"));
        session(plant, 1.0, Some(out.clone()));
        let ch = rehab_sim::log::read_counts(&out).unwrap();
        ch["/joint_states"]
            .1
            .iter()
            .map(|r| r[..6].to_vec())
            .collect::<Vec<_>>()
    };
    let (a, b) = (q("rapier"), q("model"));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
        .fold(0.0f64, f64::max);
    println!("default session, first second: largest joint difference {worst:.2e} rad");
    assert!(worst < 1e-4, "{worst}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Every summary figure of the default 10 s session within 2 %, a figure near zero within 2 %
/// of a floor in its unit: for a force the session's total force (the spastic default
/// patient's mean control force is the small difference of two 5 N forces), 1 mm for a length,
/// 0.01 for the rest; and the teaching-in loop against the analysis on the model plant.
#[test]
fn summaries_agree_and_the_analysis_holds_on_the_model_plant() {
    let a = session("rapier", 10.0, None);
    let mut bad = Vec::new();
    for plant in ["model", "rk4"] {
        let b = session(plant, 10.0, None);
        let total_n = a["total_force_mean_n"].as_f64().unwrap().abs();
        for (k, va) in a.as_object().unwrap() {
            let (Some(x), Some(y)) = (va.as_f64(), b[k].as_f64()) else {
                continue;
            };
            if ["wall_s", "real_time_factor"].contains(&k.as_str()) {
                continue;
            }
            let floor = if k.ends_with("_n") {
                total_n
            } else if k.ends_with("_n2") {
                0.01 * total_n * total_n
            } else if k.ends_with("_m") {
                1e-3
            } else {
                0.01
            };
            let ok = (x - y).abs() <= 0.02 * x.abs().max(floor);
            println!(
                "{k}: Rapier {x:.6}, {plant} {y:.6}{}",
                if ok { "" } else { "  <-- beyond 2 %" }
            );
            if !ok {
                bad.push(format!("{plant}: {k}"));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
    for integrator in ["semi_implicit_euler", "rk4"] {
        let text = include_str!("../../../scenarios/teaching_in_stable.toml");
        let sets = [
            "session.plant=\"model\"".into(),
            format!("session.integrator=\"{integrator}\""),
        ];
        let text = Scenario::apply_overrides(text, &sets, "t").unwrap();
        let sc = Scenario::from_toml(&text, "t").unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let s =
            serde_json::to_value(rehab_sim::session::run(&sc, None, &stop, &mut |_| {}).unwrap())
                .unwrap();
        let (ratio, g, rho) = (
            s["force_error_ratio"].as_f64().unwrap(),
            s["growth_per_sample"].as_f64().unwrap(),
            s["spectral_radius"].as_f64().unwrap(),
        );
        let exact = -rehab_core::analysis::sim::steady_force_error_ratio_exact(
            &rehab_core::analysis::TeachingIn::case_study(true),
            0.01,
        )
        .unwrap();
        println!("model plant ({integrator}), teaching_in_stable: ratio {ratio:.4} (exact map {exact:.4}), growth {g:.4} vs ρ {rho:.4}");
        assert!((ratio - exact).abs() / exact < 0.005 && (g - rho).abs() / rho < 0.01);
    }
}

/// RK4 is the model plant's: with Rapier it is refused, naming the field.
#[test]
fn rk4_is_refused_on_rapier() {
    let text = Scenario::apply_overrides(
        DEFAULT_SCENARIO,
        &["session.integrator=\"rk4\"".into()],
        "t",
    )
    .unwrap();
    let e = Scenario::from_toml(&text, "t").unwrap_err().to_string();
    assert!(
        e.contains("session.integrator") && e.contains("model"),
        "{e}"
    );
}

/// A compliant-multibody orthosis has no model plant: refused, naming the field.
#[test]
fn the_model_plant_refuses_a_compliant_sensor() {
    let text = Scenario::apply_overrides(
        DEFAULT_SCENARIO,
        &[
            "session.plant=\"model\"".into(),
            "orthosis.model=\"multibody\"".into(),
        ],
        "t",
    )
    .unwrap();
    let e = Scenario::from_toml(&text, "t").unwrap_err().to_string();
    assert!(e.contains("orthosis.model"), "{e}");
}

/// s1 belongs to the compliant sensor: set with the rigid default it is refused by name, with
/// the multibody it is taken.
#[test]
fn s1_is_refused_where_the_sensor_is_rigid() {
    let with = |extra: &str| {
        let text = format!("{DEFAULT_SCENARIO}\n[orthosis]\ns1_n_per_m = 2.0e5\n{extra}");
        Scenario::from_toml(&text, "t").map(|s| s.orthosis.s1_n_per_m)
    };
    let e = with("").unwrap_err().to_string();
    assert!(
        e.contains("orthosis.s1_n_per_m") && e.contains("multibody"),
        "{e}"
    );
    assert_eq!(with("model = \"multibody\"").unwrap(), 2.0e5);
}

/// The free swing's energy drift per plant (issue #14): the arm released from rest at a
/// stretched pose with no torque and no damping for 2 s at 1 ms, E = T + V of the arm model
/// (the orthosis reduced to 1 mg so that the arm's own energy is what is stepped). Semi-implicit
/// Euler and Rapier's multibody both conserve a nearby energy: the drift stays bounded.
#[test]
fn free_swing_energy_drift_per_plant() {
    let m = arm();
    let q0 = SVector::<f64, 6>::from([0.3, -0.4, 0.9, -0.8, 1.2, 0.4]);
    let light = OrthosisParams {
        m2_kg: 1e-6,
        sensor_mass_kg: 1e-6,
        s2_n_per_m: 1.0,
        d2_n_s_per_m: 0.0,
        ..OrthosisParams::default()
    };
    let bare = OrthosisParams {
        attached: false,
        ..OrthosisParams::default()
    };
    let mut plants: Vec<(&str, Box<dyn Plant>)> = vec![
        (
            "Rapier, bare arm",
            Box::new(
                Ur5World::builder(&m)
                    .orthosis(bare)
                    .at(&q0)
                    .build()
                    .unwrap(),
            ),
        ),
        (
            "Rapier, default world",
            Box::new(
                Ur5World::builder(&m)
                    .orthosis(light)
                    .at(&q0)
                    .build()
                    .unwrap(),
            ),
        ),
        (
            "model plant, semi-implicit Euler",
            Box::new(ModelPlant::new(&m, light, &q0, 1e-3, 1, 0.0).unwrap()),
        ),
        (
            "model plant, 10 substeps",
            Box::new(ModelPlant::new(&m, light, &q0, 1e-3, 10, 0.0).unwrap()),
        ),
        (
            "model plant, RK4",
            Box::new(
                ModelPlant::new(&m, light, &q0, 1e-3, 1, 0.0)
                    .unwrap()
                    .with_integrator(Integrator::Rk4),
            ),
        ),
    ];
    let mut drifts = Vec::new();
    // the energy of what each plant steps: the bare arm, or the arm with the (light) sensor
    // and the handle's inertia folded into wrist 3
    let folded = with_parts_on_wrist(&m, &orthosis_parts(&light, 0.0)).unwrap();
    let mut d = Data::new(&m);
    for (name, p) in &mut plants {
        let m = if name.contains("bare") { &m } else { &folded };
        let energy = |p: &dyn Plant, d: &mut Data<6>| {
            let (q, qd) = p.joint_state();
            m.kinetic_energy(d, &q, &qd) + m.potential_energy(d, &q)
        };
        let e0 = energy(p.as_ref(), &mut d);
        let (mut drift, mut t_max) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            p.step();
            let (q, qd) = p.joint_state();
            drift = drift.max((energy(p.as_ref(), &mut d) - e0).abs());
            t_max = t_max.max(m.kinetic_energy(&mut d, &q, &qd));
        }
        println!("{name}: free swing 2 s, largest |ΔE| {drift:.4} J against a largest kinetic energy {t_max:.2} J ({:.2} %)", 100.0 * drift / t_max);
        assert!(
            t_max > 1.0 && drift < 0.05 * t_max,
            "{name}: {drift} J of {t_max} J"
        );
        drifts.push(drift / t_max);
    }
    // first order: ten parts drift about a tenth; fourth order: RK4 at 1 ms drifts under
    // 1e-4 of the kinetic energy (measured 1.7e-5, against 1.3e-3 for Euler in ten parts)
    assert!(drifts[3] < 0.2 * drifts[2], "{drifts:?}");
    assert!(
        drifts[4] < 1e-4 && drifts[4] < 0.05 * drifts[3],
        "{drifts:?}"
    );
}

/// RK4 holds the arm under the brakes (10⁵ N·m·s/rad, far past any explicit scheme's limit at
/// 1 ms) as semi-implicit Euler does, and its damping split damps a joint-damped swing.
#[test]
fn rk4_is_stable_under_the_brakes_and_damping() {
    let m = arm();
    let q0 = SVector::<f64, 6>::from([0.3, -0.4, 0.9, -0.8, 1.2, 0.4]);
    let o = OrthosisParams::default();
    let mut peaks = Vec::new();
    for integrator in [Integrator::SemiImplicitEuler, Integrator::Rk4] {
        let mut p = ModelPlant::new(&m, o, &q0, 1e-3, 1, 0.0)
            .unwrap()
            .with_integrator(integrator);
        p.set_brakes(true);
        for _ in 0..1000 {
            p.step();
        }
        let (q, qd) = p.joint_state();
        assert!(
            (q - q0).amax() < 1e-2 && qd.amax() < 1e-2,
            "{integrator:?} braked: moved {} rad, {} rad/s",
            (q - q0).amax(),
            qd.amax()
        );
        let mut p = ModelPlant::new(&m, o, &q0, 1e-3, 1, 5.0)
            .unwrap()
            .with_integrator(integrator);
        let mut peak = 0.0f64;
        for k in 0..3000 {
            p.step();
            if k > 2500 {
                peak = peak.max(p.joint_state().1.amax());
            }
        }
        println!("{integrator:?}: damped swing, last 0.5 s peak {peak} rad/s");
        peaks.push(peak);
    }
    // c = 5 N·m·s/rad: the largest joint speed of the last half second, the same in both
    // (1.1746 and 1.1753 rad/s)
    assert!(
        peaks[0] < 2.0 && (peaks[1] - peaks[0]).abs() < 0.01 * peaks[0],
        "{peaks:?}"
    );
}
