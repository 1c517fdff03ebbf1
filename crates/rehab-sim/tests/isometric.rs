//! The isometric assessment (`controller.kind = "isometric"`, issue #26): with the
//! articulated arm in the cuff, the maximal voluntary force the F/T sensor measures in each
//! direction is the arm model's own force capacity there, computed here independently (a
//! planar two-link arm from Winter's proportions, its torque-limit box mapped through its
//! Jacobian) at the posture the summary reports, within 2 %.
#![allow(clippy::unwrap_used, missing_docs)]

mod common;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rehab_sim::scenario::Scenario;

const FILE: &str = "isometric_8_directions.toml";

/// The arm's force capacity along the direction at `angle` (base xz, from +x toward +z)
/// at posture q (shoulder, elbow), for body mass `m` [kg], height `h` [m], strength `s` and
/// healthy limits `tmax` [N·m], with its whole weight held up: Winter (2009) Table 4.1, the
/// wrist at l1 (sin q1, −cos q1) + l2 (sin(q1+q2), −cos(q1+q2)) from the shoulder.
fn capacity(q: [f64; 2], angle: f64, m: f64, h: f64, s: f64, tmax: [f64; 2]) -> f64 {
    let (l1, l2) = (0.186 * h, 0.146 * h);
    let (m1, m2) = (0.028 * m, 0.022 * m);
    let (c1, c2) = (0.436, 0.682);
    let g = 9.81;
    let q12 = q[0] + q[1];
    // J = ∂(x, z)/∂q
    let j = [
        [l1 * q[0].cos() + l2 * q12.cos(), l2 * q12.cos()],
        [l1 * q[0].sin() + l2 * q12.sin(), l2 * q12.sin()],
    ];
    // g(q) = ∂V/∂q, V = g (m1 z1 + m2 z2), the centres of mass below the joints
    let grav = [
        m1 * g * c1 * l1 * q[0].sin() + m2 * g * (l1 * q[0].sin() + c2 * l2 * q12.sin()),
        m2 * g * c2 * l2 * q12.sin(),
    ];
    let u = [angle.cos(), angle.sin()];
    let mut alpha = f64::INFINITY;
    for i in 0..2 {
        let a = j[0][i] * u[0] + j[1][i] * u[1];
        if a.abs() > 1e-12 {
            alpha = alpha.min((s * tmax[i] * a.signum() - grav[i]) / a);
        }
    }
    alpha
}

#[test]
fn the_measured_maxima_are_the_arm_models_force_capacity() {
    let sc = common::scenario(FILE, &[]);
    let log = std::env::temp_dir().join(format!("rehab-isometric-{}.mcap", std::process::id()));
    let s = rehab_sim::session::run(
        &sc,
        Some(log.clone()),
        &Arc::new(AtomicBool::new(false)),
        &mut |_| {},
    )
    .unwrap();
    let iso = s.section.isometric().unwrap();
    assert_eq!(s.safety_events, 0, "{s:?}");
    assert_eq!(iso.directions_rad.len(), 8);
    let a = sc.arm;
    for (i, angle) in iso.directions_rad.iter().enumerate() {
        let mvf = iso.max_voluntary_force_n[i].unwrap();
        let q = iso.posture_rad[i].unwrap();
        let cap = capacity(
            q,
            *angle,
            a.body_mass_kg,
            a.height_m,
            a.strength,
            a.max_torque_nm,
        );
        println!(
            "{:>5.1}°: MVF {mvf:.2} N, capacity {cap:.2} N (the model's {:.2} N), posture {:?}",
            angle.to_degrees(),
            iso.model_capacity_n[i].unwrap(),
            q
        );
        assert!(
            (mvf / cap - 1.0).abs() < 0.02,
            "{angle}: MVF {mvf} N against {cap} N"
        );
        // the model's own figure is the same computation, to 0.1 %
        assert!((iso.model_capacity_n[i].unwrap() / cap - 1.0).abs() < 1e-3);
        // a force, not a noise: tens of newtons, and the peak at or above the plateau's mean
        assert!(
            mvf > 30.0 && iso.peak_force_n[i].unwrap() >= mvf - 0.5,
            "{i}"
        );
    }
    // the polygon: its area from the maxima, and its PNG beside the log
    let area = iso.polygon_area_n2.unwrap();
    let mut own = 0.0;
    for i in 0..8 {
        let (a0, a1) = (iso.directions_rad[i], iso.directions_rad[(i + 1) % 8]);
        let (f0, f1) = (
            iso.max_voluntary_force_n[i].unwrap(),
            iso.max_voluntary_force_n[(i + 1) % 8].unwrap(),
        );
        own += 0.5 * f0 * f1 * (a1 - a0).rem_euclid(std::f64::consts::TAU).sin();
    }
    assert!((area / own - 1.0).abs() < 1e-9, "{area} {own}");
    assert_eq!(s.figures.len(), 1);
    let png = std::fs::read(&s.figures[0]).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 10_000, "{} bytes", png.len());
    std::fs::remove_file(&s.figures[0]).ok();
    std::fs::remove_file(&log).ok();
}

#[test]
fn a_weaker_arm_has_a_proportionally_smaller_polygon_on_either_plant() {
    // strength scales the torque limits; the weight held up is the same, so the capacity
    // is not simply proportional: the independent model says by how much
    for plant in ["rapier", "model"] {
        let sets = [
            "arm.strength=0.3",
            "controller.directions_rad=[0.0, 1.5707963267948966, 3.141592653589793, 4.71238898038469]",
            "session.duration_s=15.0",
            &format!("session.plant=\"{plant}\""),
        ];
        let sc = common::scenario(FILE, &sets);
        let s = common::run(FILE, &sets);
        let iso = s.section.isometric().unwrap();
        for (i, angle) in iso.directions_rad.iter().enumerate() {
            let mvf = iso.max_voluntary_force_n[i].unwrap();
            let cap = capacity(
                iso.posture_rad[i].unwrap(),
                *angle,
                sc.arm.body_mass_kg,
                sc.arm.height_m,
                0.3,
                sc.arm.max_torque_nm,
            );
            assert!(
                (mvf / cap - 1.0).abs() < 0.02,
                "{plant} {angle}: {mvf} against {cap}"
            );
        }
        assert!(s.figures.is_empty(), "no log, no figure");
    }
}

/// A push the robot cannot hold (strength 0.5: 134 N pulled back takes the UR5's wrist 1 to
/// its 28 N·m) moves the hold, and is reported unmeasured rather than as the patient's
/// force; the pushes it holds are measured as before.
#[test]
fn a_push_the_robot_cannot_hold_is_not_reported_as_the_patients() {
    let s = common::run(FILE, &["arm.strength=0.5"]);
    let iso = s.section.isometric().unwrap();
    let back = iso
        .directions_rad
        .iter()
        .position(|a| (a - std::f64::consts::PI).abs() < 1e-9)
        .unwrap();
    // docs/sessions.md's and the scenario's 134 N: the arm's capacity pulling back at strength 0.5
    let cap = iso.model_capacity_n[back].unwrap();
    assert!((cap - 134.0).abs() < 1.0, "{cap}");
    let moved = iso.hold_moved_m[back].unwrap();
    assert!(
        moved > rehab_sim::kinds::isometric::MAX_HOLD_MOVE_M,
        "{moved}"
    );
    assert!(iso.max_voluntary_force_n[back].is_none());
    assert!(iso.polygon_area_n2.is_none());
    for (i, f) in iso.max_voluntary_force_n.iter().enumerate() {
        if i != back {
            assert!(
                f.is_some() && iso.hold_moved_m[i].unwrap() < 0.001,
                "{i}: {iso:?}"
            );
        }
    }
}

#[test]
fn what_the_assessment_does_not_take_is_refused_by_name() {
    let path = format!("{}/../../scenarios/{FILE}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let refused = |set: &str| -> String {
        Scenario::with_overrides(&text, &[set.to_string()], FILE)
            .unwrap_err()
            .to_string()
    };
    for (set, field) in [
        ("session.duration_s=10.0", "session.duration_s"),
        ("controller.directions_rad=[]", "controller.directions_rad"),
        ("controller.rest_s=0.1", "controller.rest_s"),
        ("controller.hold_s=nan", "controller.hold_s"),
        ("arm.lead_rad=0.3", "arm.lead_rad"),
        (
            "arm.effort_stiffness_n_per_m=100.0",
            "arm.effort_stiffness_n_per_m",
        ),
        ("controller.kp_s_per_kg=0.01", "controller.kp_s_per_kg"),
        ("guard.enabled=true", "guard"),
        ("path.kind=\"circle\"", "path"),
    ] {
        let e = refused(set);
        assert!(e.contains(field), "{set}: {e}");
    }
    let constant = text.replace("kind = \"articulated\"", "kind = \"constant\"");
    let e = Scenario::from_toml(&constant, FILE)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("patient.kind") && e.contains("articulated"),
        "{e}"
    );
}
