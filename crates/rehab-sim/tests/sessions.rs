//! Whole sessions on the Rapier UR5: every shipped scenario loads, the thesis's four patients
//! give the qualitative results of §6.1 as measured numbers, the log reads back, and bad
//! scenarios name the file, line and field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rehab_sim::scenario::{Scenario, ScenarioError, DEFAULT_SCENARIO};
use rehab_sim::session::{self, Summary};

mod common;
use common::{run as run_set, scenario};

fn run(file: &str) -> Summary {
    run_set(file, &["session.duration_s=6.0"])
}

#[test]
fn every_shipped_scenario_loads() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            Scenario::from_toml(&text, &p.display().to_string()).unwrap();
            n += 1;
        }
    }
    assert!(n >= 8);
    Scenario::from_toml(DEFAULT_SCENARIO, "<embedded>").unwrap();
    // without a [sensor] section the sensor is the UR5e's built-in one (shared/reference/ur5.md)
    let bare = scenario("moughamir_flexion_10cm.toml", &[]);
    assert_eq!((bare.sensor.range_n, bare.sensor.noise_n), (50.0, 3.5));
    assert_eq!(scenario("spastic_circle_pid.toml", &[]).sensor.noise_n, 0.1);
}

#[test]
fn the_four_patients_on_the_ur5() {
    let weak = run("weak_circle_pid.toml");
    let strong = run("strong_circle_pid.toml");
    let too_weak = run("too_weak_circle_pid.toml");
    let spastic_pid = run("spastic_circle_pid.toml");
    let spastic_lp = run("spastic_circle_lowpass.toml");
    println!("weak: robot {:.2} N, total {:.3} N, {:.2} turns; strong: robot {:.2} N, total {:.3} N; too weak: triggered {:.0} %, {:.3} turns; spastic total-force variance PID {:.4} N², low-pass {:.4} N²", weak.section.circle().unwrap().control_force_mean_n.unwrap(), weak.section.circle().unwrap().total_force_mean_n.unwrap(), weak.section.circle().unwrap().turns, strong.section.circle().unwrap().control_force_mean_n.unwrap(), strong.section.circle().unwrap().total_force_mean_n.unwrap(), too_weak.section.circle().unwrap().triggered_fraction.unwrap() * 100.0, too_weak.section.circle().unwrap().turns, spastic_pid.section.circle().unwrap().total_force_variance_n2.unwrap(), spastic_lp.section.circle().unwrap().total_force_variance_n2.unwrap());
    // patient 1 is assisted, patient 2 resisted, both total forces at 5 N
    assert!(
        weak.section.circle().unwrap().control_force_mean_n.unwrap() > 2.0,
        "{weak:?}"
    );
    assert!(
        strong
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            < -3.0,
        "{strong:?}"
    );
    assert!(
        (weak.section.circle().unwrap().total_force_mean_n.unwrap() - 5.0).abs() < 0.15
            && (strong.section.circle().unwrap().total_force_mean_n.unwrap() - 5.0).abs() < 0.15,
        "{} {}",
        weak.section.circle().unwrap().total_force_mean_n.unwrap(),
        strong.section.circle().unwrap().total_force_mean_n.unwrap()
    );
    // the UR5 follows the circle in task space
    assert!(
        weak.section.circle().unwrap().turns > 0.5
            && weak.section.circle().unwrap().radial_error_peak_m.unwrap() < 0.015,
        "{weak:?}"
    );
    // patient 4 never triggers and gets no help
    assert_eq!(
        too_weak
            .section
            .circle()
            .unwrap()
            .triggered_fraction
            .unwrap(),
        0.0
    );
    assert!(
        too_weak
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            .abs()
            < 1e-9
    );
    // patient 3: the PID law makes the total force smoother than the low-pass law
    assert!(
        spastic_pid
            .section
            .circle()
            .unwrap()
            .total_force_variance_n2
            .unwrap()
            < 0.2
                * spastic_lp
                    .section
                    .circle()
                    .unwrap()
                    .total_force_variance_n2
                    .unwrap()
    );
    for s in [&weak, &strong, &too_weak, &spastic_pid, &spastic_lp] {
        assert_eq!(s.safety_state, "normal", "{s:?}");
    }
    // the low-pass law (eq. 5.8) gives the same outcome by patient, without the PID's
    // exact tracking of the 5 N reference
    let weak_lp = run("weak_circle_lowpass.toml");
    let strong_lp = run("strong_circle_lowpass.toml");
    let too_weak_lp = run("too_weak_circle_lowpass.toml");
    println!(
        "low-pass law: weak robot {:.2} N, total {:.3} N; strong robot {:.2} N, total {:.3} N; too weak triggered {:.0} %",
        weak_lp.section.circle().unwrap().control_force_mean_n.unwrap(),
        weak_lp.section.circle().unwrap().total_force_mean_n.unwrap(),
        strong_lp.section.circle().unwrap().control_force_mean_n.unwrap(),
        strong_lp.section.circle().unwrap().total_force_mean_n.unwrap(),
        too_weak_lp.section.circle().unwrap().triggered_fraction.unwrap() * 100.0
    );
    assert!(
        weak_lp
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            > 1.0,
        "{weak_lp:?}"
    );
    assert!(
        strong_lp
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            < -1.0,
        "{strong_lp:?}"
    );
    assert_eq!(
        too_weak_lp
            .section
            .circle()
            .unwrap()
            .triggered_fraction
            .unwrap(),
        0.0
    );
    assert!(
        too_weak_lp
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            .abs()
            < 1e-9
    );
    for s in [&weak_lp, &strong_lp, &too_weak_lp] {
        assert_eq!(s.safety_state, "normal", "{s:?}");
    }
}

#[test]
fn a_logged_session_reads_back() {
    let sc = scenario("weak_circle_pid.toml", &["session.duration_s=1.0"]);
    let out = std::env::temp_dir().join(format!("rehab-sess-{}.mcap", std::process::id()));
    let s = session::run(
        &sc,
        Some(out.clone()),
        &Arc::new(AtomicBool::new(false)),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(s.messages["/joint_states"], 1000);
    let back = rehab_sim::log::read_counts(&out).unwrap();
    assert_eq!(back["/joint_states"].0.len(), 1000);
    assert_eq!(back["/ft_sensor/wrench"].0.len(), 500);
    assert_eq!(back["/joint_states"].1[0].len(), 18);
    assert!(back["/joint_states"].0.windows(2).all(|w| w[0] < w[1]));
    // /controller/state decodes to mode code, safety code, triggered, then the ten floats
    let st = &back["/controller/state"].1;
    assert_eq!(st.len(), 500);
    let last = st.last().unwrap();
    assert_eq!(last.len(), 13);
    assert_eq!(last[0], 1.0, "mode: active-assisted");
    assert_eq!(last[1], 0.0, "safety state: normal");
    assert!(last[2] == 0.0 || last[2] == 1.0);
    assert!((last[3] - 5.0).abs() < 1.0, "force reference {}", last[3]);
    std::fs::remove_file(out).ok();
}

#[test]
fn bad_scenarios_name_file_line_and_field() {
    let err = |t: &str| Scenario::from_toml(t, "bad.toml").unwrap_err().to_string();
    // missing field
    let e = err("[session]\nduration_s = 1.0\n[patient]\nkind = \"weak\"\n[path]\ncenter_m = [0.0, 0.45, 0.35]\nradius_m = 0.15\n");
    assert!(e.contains("bad.toml") && e.contains("controller"), "{e}");
    // wrong type, with its line
    let bad_type = DEFAULT_SCENARIO.replace("duration_s = 10.0", "duration_s = \"long\"");
    let e = err(&bad_type);
    assert!(
        e.contains("bad.toml") && e.contains("line") && e.contains("duration_s"),
        "{e}"
    );
    // τ not a multiple of dt
    let e = err(&DEFAULT_SCENARIO.replace("tau_s = 0.002", "tau_s = 0.0025"));
    assert!(e.contains("session.tau_s") && e.contains("multiple"), "{e}");
    // unknown patient, unknown field, unknown controller law
    let e = err(&DEFAULT_SCENARIO.replace("kind = \"spastic\"", "kind = \"sleepy\""));
    assert!(e.contains("sleepy") || e.contains("kind"), "{e}");
    let e = err(&DEFAULT_SCENARIO.replace("seed = 1", "seed = 1\nspeed = 3"));
    assert!(e.contains("speed"), "{e}");
    let e = err(&DEFAULT_SCENARIO.replace("force_law = \"pid\"", "force_law = \"magic\""));
    assert!(e.contains("controller.force_law"), "{e}");
    assert!(matches!(
        Scenario::from_toml("[session", "x.toml"),
        Err(ScenarioError::Parse { .. })
    ));
}

#[test]
fn teaching_in_scenarios_confirm_the_analysis() {
    let stop = Arc::new(AtomicBool::new(false));
    let ti = rehab_core::analysis::TeachingIn::case_study(true);
    let stable = session::run(
        &scenario("teaching_in_stable.toml", &[]),
        None,
        &stop,
        &mut |_| {},
    )
    .unwrap();
    // the sensed force is sampled: its steady error is the exact map's fixed point (0.6073),
    // eq. (7)'s 0.6 the mean-delay approximation of it; within 0.5 % at the scenario's 1 ms
    let ratio = stable
        .section
        .teaching()
        .unwrap()
        .force_error_ratio
        .unwrap();
    let exact = -rehab_core::analysis::sim::steady_force_error_ratio_exact(&ti, 0.01).unwrap();
    assert!((ratio - exact).abs() / exact < 0.005, "{ratio} vs {exact}");
    let osc = session::run(
        &scenario("teaching_in_oscillating.toml", &[]),
        None,
        &stop,
        &mut |_| {},
    )
    .unwrap();
    let f = osc.section.teaching_phase().unwrap().vibration_hz.unwrap();
    let f_ns = ti.ns_frequency_hz().unwrap();
    println!("teaching-in scenarios: ratio {ratio:.4} (exact map {exact:.4}, eq. 7: 0.6), vibration {f:.3} Hz (NS {f_ns:.3} Hz)");
    assert!((f - f_ns).abs() / f_ns < 0.03, "{f}");
    // the growth per sample, measured from the envelope of the sensed force, against the
    // spectral radius of the exact map for the same loop (issue #13: within 1 %)
    let steps = session::run(
        &scenario("teaching_in_steps.toml", &[]),
        None,
        &stop,
        &mut |_| {},
    )
    .unwrap();
    for (name, s) in [
        ("stable", &stable),
        ("oscillating", &osc),
        ("steps", &steps),
    ] {
        let (g, rho) = (
            s.section
                .teaching_phase()
                .unwrap()
                .growth_per_sample
                .unwrap(),
            s.section.teaching_phase().unwrap().spectral_radius.unwrap(),
        );
        println!(
            "{name}: growth per sample {g:.4}, spectral radius {rho:.4} ({:+.2} %)",
            (g - rho) / rho * 100.0
        );
        assert!((g - rho).abs() / rho < 0.01, "{name}: {g} vs {rho}");
    }
    // a decaying oscillation is no vibration
    assert!(
        stable
            .section
            .teaching()
            .unwrap()
            .growth_per_sample
            .unwrap()
            < 1.0
            && stable
                .section
                .teaching_phase()
                .unwrap()
                .vibration_hz
                .is_none()
    );
}

/// The therapist of the case study with steps and ramps (`kind = "profile"`): the profile
/// interpolates as written, and at its final level the UR5 gives eq. (7)'s ratio again.
#[test]
fn therapist_steps_and_ramps() {
    use rehab_sim::patient::Profile;
    let p = Profile::new(&[[0.0, 0.0], [0.2, 0.0], [0.2, 1.0], [0.8, 1.0], [1.1, 2.0]]).unwrap();
    assert_eq!(p.at(-1.0), 0.0);
    assert_eq!(p.at(0.1999), 0.0);
    assert_eq!(p.at(0.2), 1.0); // the step
    assert!((p.at(0.95) - 1.5).abs() < 1e-12); // half-way up the ramp
    assert_eq!(p.at(5.0), 2.0);
    assert!(Profile::new(&[[1.0, 0.0], [0.5, 1.0]]).is_none());
    assert!(Profile::new(&[]).is_none());
    assert!(Profile::new(&[[0.0, f64::NAN]]).is_none());
    let sc = scenario("teaching_in_steps.toml", &[]);
    let s = session::run(&sc, None, &Arc::new(AtomicBool::new(false)), &mut |_| {}).unwrap();
    let ratio = s
        .section
        .teaching_phase()
        .unwrap()
        .force_error_ratio
        .unwrap();
    let ti = rehab_core::analysis::TeachingIn::case_study(true);
    println!("steps and ramps: ratio at the final 1.5 N level {ratio:.4} (eq. 7: 0.6)");
    assert!(
        (ratio - ti.force_error_ratio(0.01)).abs() / 0.6 < 0.02,
        "{ratio}"
    );
    // a profile needs its points, and only a profile patient takes them
    let text = std::fs::read_to_string(format!(
        "{}/../../scenarios/teaching_in_steps.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let e = Scenario::from_toml(
        &text.replace("kind = \"profile\"", "kind = \"constant\""),
        "p.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("patient.profile"), "{e}");
    let e = Scenario::from_toml(&text.replace("[0.8, 1.5]]", "[0.1, 1.5]]"), "p.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("patient.profile") && e.contains("non-decreasing"),
        "{e}"
    );
}

/// The articulated arm: Winter's segments, the stretch reflex with its threshold and delay,
/// and on the UR5 the thesis's qualitative outcome by strength (a strong arm is resisted, a
/// weak one assisted); the spastic scenario runs with the reflex engaged and logs
/// /patient/arm.
#[test]
fn articulated_arm_on_the_ur5() {
    use nalgebra::Vector3;
    use rehab_sim::human_arm::{ArmCfg, HumanArm, Segments};
    let seg = Segments::winter(75.0, 1.75);
    assert!((seg.upper_kg - 2.1).abs() < 1e-12 && (seg.forearm_kg - 1.65).abs() < 1e-12);
    assert!((seg.upper_m - 0.3255).abs() < 1e-12 && (seg.forearm_m - 0.2555).abs() < 1e-12);
    // the reflex: nothing below threshold, K_s (ω − ω_th) after the delay above it
    let cfg = ArmCfg {
        spasticity_gain_nm_s_per_rad: 5.0,
        spasticity_threshold_rad_per_s: 0.5,
        spasticity_delay_s: 0.04,
        ..ArmCfg::default()
    };
    let shoulder = Vector3::new(-0.3, 0.45, 0.35);
    let wrist = Vector3::new(0.1, 0.45, 0.35);
    let mut a = HumanArm::new(cfg, shoulder, &wrist, 0.001).unwrap();
    let mut onset = None;
    for k in 0..100 {
        a.qd = nalgebra::SVector::from([0.0, if k < 10 { -0.3 } else { -1.0 }]);
        let target = a.points().1;
        a.step(f64::from(k) * 0.001, &target, &Vector3::zeros());
        if onset.is_none() && a.reflex_nm[1] > 0.0 {
            onset = Some(k);
        }
    }
    // extension at 1 rad/s from sample 10 on: the reflex starts 40 samples later at 2.5 N·m
    assert_eq!(onset, Some(50), "reflex onset");
    assert!((a.reflex_nm[1] - 2.5).abs() < 1e-9, "{}", a.reflex_nm[1]);
    assert_eq!(a.reflex_nm[0], 0.0);
    assert!(HumanArm::new(cfg, shoulder, &Vector3::new(1.0, 0.45, 0.35), 0.001).is_err());
    // on the UR5: a strong arm gets resistance, a weak one assistance
    let stop = Arc::new(AtomicBool::new(false));
    let run_with = |sets: &[&str]| {
        let mut all = vec!["session.duration_s=6.0"];
        all.extend_from_slice(sets);
        run_set("articulated_spastic_circle.toml", &all)
    };
    let strong = run_with(&[
        "arm.strength=1.0",
        "arm.spasticity_gain_nm_s_per_rad=0.0",
        "arm.tremor_nm=0.0",
    ]);
    let weak = run_with(&[
        "arm.strength=0.2",
        "arm.spasticity_gain_nm_s_per_rad=0.0",
        "arm.tremor_nm=0.0",
    ]);
    println!(
        "articulated arm, strength 1.0: robot force {:.2} N, assistance {:.3}, triggered {:.2}, {:.2} turns; strength 0.2: robot force {:.2} N, assistance {:.3}, triggered {:.2}, {:.2} turns",
        strong.section.circle().unwrap().control_force_mean_n.unwrap(), strong.section.circle().unwrap().assistance_ratio, strong.section.circle().unwrap().triggered_fraction.unwrap(), strong.section.circle().unwrap().turns,
        weak.section.circle().unwrap().control_force_mean_n.unwrap(), weak.section.circle().unwrap().assistance_ratio, weak.section.circle().unwrap().triggered_fraction.unwrap(), weak.section.circle().unwrap().turns
    );
    assert!(
        strong
            .section
            .circle()
            .unwrap()
            .control_force_mean_n
            .unwrap()
            < -1.0
            && strong.section.circle().unwrap().triggered_fraction.unwrap() > 0.9,
        "{strong:?}"
    );
    assert!(
        weak.section.circle().unwrap().assistance_ratio > 0.3
            && weak.section.circle().unwrap().turns < strong.section.circle().unwrap().turns,
        "{weak:?}"
    );
    for s in [&strong, &weak] {
        assert!(
            s.section.circle().unwrap().radial_error_rms_m.unwrap() < 0.01 && s.safety_events == 0,
            "{s:?}"
        );
    }
    // the spastic scenario with its log
    let out = std::env::temp_dir().join(format!("rehab-arm-{}.mcap", std::process::id()));
    let sc = scenario(
        "articulated_spastic_circle.toml",
        &["session.duration_s=4.0"],
    );
    let s = session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap();
    assert!(
        s.section.circle().unwrap().turns > 0.2
            && s.section.circle().unwrap().radial_error_rms_m.unwrap() < 0.01,
        "{s:?}"
    );
    let back = rehab_sim::log::read_counts(&out).unwrap();
    let arm = &back["/patient/arm"];
    assert_eq!(arm.0.len(), 4000);
    assert_eq!(arm.1[0].len(), 6);
    assert!(arm.1.iter().flatten().all(|x| x.is_finite()));
    std::fs::remove_file(out).ok();
}

/// The shipped "articulated spastic arm with the stability guard on": the gain asked for
/// (0.03 s/kg) is above the critical gain of the stiffer relaxer (1800 N/m). The guard finds
/// the stiffness from the sensed force and the relaxer's deflection, schedules 0.7 kp_crit of
/// Kovács & Stépán eq. (39), and the session stays quiet; without it the loop diverges, the
/// spastic reflex fires, and the protective stop cuts the law at the sensor's range.
#[test]
fn articulated_spastic_arm_with_the_guard_on() {
    let stop = Arc::new(AtomicBool::new(false));
    let out = std::env::temp_dir().join(format!("rehab-guard-{}.mcap", std::process::id()));
    let on = session::run(
        &scenario("articulated_spastic_guarded.toml", &[]),
        Some(out.clone()),
        &stop,
        &mut |_| {},
    )
    .unwrap();
    let off = session::run(
        &scenario("articulated_spastic_guarded.toml", &["guard.enabled=false"]),
        None,
        &stop,
        &mut |_| {},
    )
    .unwrap();
    let g = on.section.teaching_phase().unwrap().guard.unwrap();
    let crit = rehab_core::analysis::TeachingIn::new(3.0, 1800.0, 0.03, None)
        .unwrap()
        .critical_gain()
        .unwrap();
    println!(
        "guard on: ŝ {:.1} N/m, kp_crit {:.5} (analysis {crit:.5}) s/kg, kp {:.5} s/kg, \
         margin ≥ {:.3}, force peak {:.2} N, rms {:.2} N, reflex peak {:.2} N·m; \
         guard off: force peak {:.1} N, reflex peak {:.2} N·m, {} ({} event)",
        g.stiffness_n_per_m,
        g.kp_crit_s_per_kg,
        g.kp_s_per_kg,
        g.margin_min,
        on.section
            .teaching_phase()
            .unwrap()
            .force_error_peak_n
            .unwrap(),
        on.section
            .teaching_phase()
            .unwrap()
            .force_error_rms_n
            .unwrap(),
        on.reflex_peak_nm.unwrap(),
        off.section
            .teaching_phase()
            .unwrap()
            .force_error_peak_n
            .unwrap(),
        off.reflex_peak_nm.unwrap(),
        off.safety_state,
        off.safety_events
    );
    // the estimate is the relaxer's stiffness, and the schedule is the chart's
    assert!((g.stiffness_n_per_m - 1800.0).abs() < 18.0, "{g:?}");
    assert!(
        (g.kp_crit_s_per_kg - crit).abs() / crit < 0.01,
        "{g:?} vs {crit}"
    );
    assert!(
        (g.kp_s_per_kg - 0.7 * g.kp_crit_s_per_kg).abs() < 1e-9,
        "{g:?}"
    );
    assert!((g.margin_min - 0.3).abs() < 1e-6, "{g:?}");
    assert_eq!(g.kp_nominal_s_per_kg, 0.03);
    // guarded (with a 0.1 N-noise sensor): bounded by the tremor's response, no stop, a
    // quiet reflex
    assert!(
        on.section
            .teaching_phase()
            .unwrap()
            .force_error_peak_n
            .unwrap()
            < 5.0
            && on.safety_events == 0,
        "{on:?}"
    );
    assert!(on.reflex_peak_nm.unwrap() < 2.0, "{on:?}");
    // unguarded: the loop diverges; the limiter holds it at the hand-guiding TCP speed (90 %
    // of 0.25 m/s), well below the contact limit, and the vibration monitor stops it: six
    // half-cycles in a row reversing at 75 mm/s or more, faster than 4 Hz (issue #24: an
    // unstable loop held by the limiter vibrated on, 4.4 s limited)
    assert!(off.safety_events >= 1, "{off:?}");
    let at = off.stopped_at_s.unwrap();
    assert!((0.5..1.5).contains(&at), "{off:?}");
    assert!(off.peak_tcp_speed_m_per_s <= 0.25, "{off:?}");
    assert!(off.worst_stopping_distance_m.unwrap() <= 0.05, "{off:?}");
    assert!(
        off.section
            .teaching_phase()
            .unwrap()
            .force_error_peak_n
            .unwrap()
            < 160.0,
        "{off:?}"
    );
    assert!(
        off.section
            .teaching_phase()
            .unwrap()
            .force_error_peak_n
            .unwrap()
            > 3.0
                * on.section
                    .teaching_phase()
                    .unwrap()
                    .force_error_peak_n
                    .unwrap(),
        "{off:?}"
    );
    // the log carries the arm and the guard's margin at every controller sample
    let back = rehab_sim::log::read_counts(&out).unwrap();
    assert_eq!(back["/patient/arm"].0.len(), 80_000);
    let st = &back["/controller/state"];
    assert_eq!(st.0.len(), 267);
    for (t, row) in st.0.iter().zip(&st.1) {
        let margin = row[12];
        assert!(margin.is_finite() && margin > 0.0, "{t} {row:?}");
        if *t >= 4_000_000_000 {
            assert!(margin >= 0.3 - 1e-9, "{t} {row:?}");
        }
    }
    std::fs::remove_file(out).ok();
}

/// Dropouts as an injectable fault: a dropped F/T sample repeats the last one with the same
/// sequence number. One in ten is tolerated (the supervisor's staleness limit is three
/// periods); a sensor that stops delivering is a protective stop.
#[test]
fn sensor_dropouts_and_stale_samples() {
    let go = |sets: &[&str]| {
        let mut all = vec!["session.duration_s=1.0"];
        all.extend_from_slice(sets);
        run_set("spastic_circle_pid.toml", &all)
    };
    let clean = go(&[]);
    let some = go(&["sensor.dropout_every=10"]);
    let dead = go(&["sensor.dropout_every=1"]);
    println!(
        "dropouts: none → {} ({} events); 1 in 10 → {} ({}); every sample → {} ({})",
        clean.safety_state,
        clean.safety_events,
        some.safety_state,
        some.safety_events,
        dead.safety_state,
        dead.safety_events
    );
    assert_eq!((clean.safety_events, some.safety_events), (0, 0));
    assert!(
        dead.safety_events >= 1 && dead.safety_state != "normal",
        "{dead:?}"
    );
}

/// Nothing meaningless goes out (issue #13): a teaching-in run reported score 0 and α 1.0,
/// and a circle run of 2 s or less a force error of 0. The summary has the common fields and
/// one section per kind; the others are absent, in Rust and in the JSON, and a figure with
/// no samples behind it is None.
#[test]
fn summaries_carry_only_what_applies() {
    let ti = run_set("teaching_in_stable.toml", &["session.duration_s=0.6"]);
    assert!(
        ti.section.circle().is_none()
            && ti.section.flexion().is_none()
            && ti.section.replay().is_none()
    );
    let t = ti.section.teaching_phase().unwrap();
    assert!(t.force_error_peak_n.is_some() && t.spectral_radius.is_some());
    assert_eq!(ti.kind, "kovacs-stepan");
    let json = serde_json::to_value(&ti).unwrap();
    for key in [
        "score",
        "turns",
        "alpha_index",
        "triggered_fraction",
        "assistance_ratio",
        "radial_error_peak_m",
    ] {
        assert!(json.get(key).is_none(), "teaching-in reports {key}: {json}");
    }
    assert!(json["force_error_ratio"].is_number());
    let short = run_set("spastic_circle_pid.toml", &["session.duration_s=1.5"]);
    let c = short.section.circle().unwrap();
    assert!(c.score.is_finite() && c.turns.is_finite());
    assert!(
        c.force_error_rms_n.is_none() && c.total_force_mean_n.is_none(),
        "{short:?}"
    );
    assert!(short.section.teaching_phase().is_none() && short.section.flexion().is_none());
    let json = serde_json::to_value(&short).unwrap();
    assert!(json["force_error_rms_n"].is_null() && json["score"].is_number());
    assert!(json.get("force_error_ratio").is_none() && json.get("alpha_index").is_none());
}

/// Every documented field either reaches the session of its kind or is refused for that
/// kind with an error that names it (issue #13): for each shipped kind, every field of every
/// kind's `[controller]`, `[patient]` and `[path]` type is set in turn; the ones the kind
/// does not use are refused (`NotForKind`, naming the field), the ones it uses load.
#[test]
fn every_field_reaches_its_kind_or_is_refused() {
    use rehab_core::control::settings::{
        FlexionPath, KovacsStepanSettings, MoughamirSettings, SingularityPassSettings,
        TeachReplaySettings, ThesisHybridSettings,
    };
    use rehab_sim::scenario::{
        fields_for, ArticulatedPatient, ControllerCfg, ForcePatient, JointLine, MoughamirPatient,
        PathCfg, PatientCfg, ProfilePatient, RecordedPath,
    };
    let table = |v: toml::Value| match v {
        toml::Value::Table(mut t) => {
            t.remove("kind");
            t
        }
        _ => panic!("not a table"),
    };
    let union = |values: Vec<toml::Value>| {
        let mut all = toml::Table::new();
        for v in values {
            for (k, x) in table(v) {
                all.entry(k).or_insert(x);
            }
        }
        all
    };
    // every field of every kind, with a valid value
    let every = [
        union(vec![
            toml::Value::try_from(ControllerCfg::ThesisHybrid(ThesisHybridSettings::default()))
                .unwrap(),
            toml::Value::try_from(ControllerCfg::KovacsStepan(KovacsStepanSettings::default()))
                .unwrap(),
            toml::Value::try_from(ControllerCfg::Moughamir(MoughamirSettings::default())).unwrap(),
            toml::Value::try_from(ControllerCfg::TeachReplay(TeachReplaySettings::default()))
                .unwrap(),
            toml::Value::try_from(ControllerCfg::SingularityRobust(
                SingularityPassSettings::default(),
            ))
            .unwrap(),
        ]),
        union(vec![
            toml::Value::try_from(PatientCfg::Spastic(ForcePatient {
                force_n: Some(5.0),
                until_s: Some(1.0),
                ..ForcePatient::default()
            }))
            .unwrap(),
            toml::Value::try_from(PatientCfg::Profile(ProfilePatient {
                profile: vec![[0.0, 1.0]],
                noise_n: 0.0,
                push_n: 0.0,
                push_at_s: 1.0,
            }))
            .unwrap(),
            toml::Value::try_from(PatientCfg::Articulated(ArticulatedPatient {
                until_s: Some(1.0),
                ..ArticulatedPatient::default()
            }))
            .unwrap(),
            toml::Value::try_from(PatientCfg::Moughamir(MoughamirPatient::default())).unwrap(),
        ]),
        union(vec![
            toml::Value::try_from(PathCfg::Circle(Default::default())).unwrap(),
            toml::Value::try_from(PathCfg::Flexion(FlexionPath::default())).unwrap(),
            toml::Value::try_from(PathCfg::Recorded(RecordedPath {})).unwrap(),
            toml::Value::try_from(PathCfg::JointLine(JointLine {
                q_start_rad: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
                q_end_rad: [0.0, -1.57, 1.57, -1.57, -1.2, 0.0],
            }))
            .unwrap(),
        ]),
    ];
    let sizes: Vec<usize> = every.iter().map(toml::Table::len).collect();
    assert!(
        sizes[0] >= 20 && sizes[1] >= 9 && sizes[2] >= 9,
        "{sizes:?}"
    );
    let files = [
        "spastic_circle_pid.toml",
        "articulated_spastic_circle.toml",
        "articulated_spastic_guarded.toml",
        "teaching_in_stable.toml",
        "teaching_then_replay.toml",
        "moughamir_flexion_10cm.toml",
        "singularity_pass_wrist.toml",
    ];
    let (mut refused, mut loaded) = (0, 0);
    for file in files {
        let sc = scenario(file, &[]);
        let path = format!("{}/../../scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap();
        let allowed = fields_for(sc.controller.name(), sc.patient.kind());
        // the scenario's own values where its kinds have the field
        let own = [
            table(toml::Value::try_from(&sc.controller).unwrap()),
            table(toml::Value::try_from(&sc.patient).unwrap()),
            sc.path.as_ref().map_or_else(toml::Table::new, |p| {
                table(toml::Value::try_from(p).unwrap())
            }),
        ];
        for (((name, all), own), ok) in ["controller", "patient", "path"]
            .iter()
            .zip(&every)
            .zip(&own)
            .zip(&allowed)
        {
            for (key, v) in all {
                let v = own.get(key).unwrap_or(v);
                let set = format!("{name}.{key}={v}");
                let over =
                    Scenario::apply_overrides(&text, std::slice::from_ref(&set), file).unwrap();
                let res = Scenario::from_toml(&over, file);
                if ok.contains(&key.as_str()) {
                    assert!(res.is_ok(), "{file}: {set} refused: {:?}", res.err());
                    loaded += 1;
                } else {
                    let e = res.expect_err(&format!("{file}: {set} accepted, ignored"));
                    let msg = e.to_string();
                    assert!(
                        matches!(e, ScenarioError::NotForKind { .. })
                            && msg.contains(&format!("`{name}.{key}`")),
                        "{file}: {set}: {msg}"
                    );
                    refused += 1;
                }
            }
        }
        // [guard] only with the Kovács–Stépán law (teach-replay's teaching-in has none)
        let over =
            Scenario::apply_overrides(&text, &["guard.margin=0.6".to_string()], file).unwrap();
        let res = Scenario::from_toml(&over, file);
        assert_eq!(
            res.is_ok(),
            sc.controller.name() == "kovacs-stepan",
            "{file}: {res:?}"
        );
        // [arm] only with the articulated arm
        if sc.patient.kind() != rehab_sim::patient::PatientKind::Articulated {
            let over =
                Scenario::apply_overrides(&text, &["arm.strength=0.5".to_string()], file).unwrap();
            assert!(Scenario::from_toml(&over, file)
                .unwrap_err()
                .to_string()
                .contains("`arm`"));
        }
        // within [arm]: the circle's arm aims ahead, teaching-in's reaches forward
        if sc.patient.kind() == rehab_sim::patient::PatientKind::Articulated {
            let (used, unused) = if sc.controller.name() == "thesis-hybrid" {
                ("arm.lead_rad=0.2", "arm.reach_m=0.1")
            } else {
                ("arm.reach_m=0.05", "arm.lead_rad=0.2")
            };
            let ok = Scenario::apply_overrides(&text, &[used.to_string()], file).unwrap();
            Scenario::from_toml(&ok, file).unwrap();
            let bad = Scenario::apply_overrides(&text, &[unused.to_string()], file).unwrap();
            let e = Scenario::from_toml(&bad, file).unwrap_err().to_string();
            assert!(
                e.contains(&format!("`{}`", unused.split('=').next().unwrap())),
                "{e}"
            );
        }
        // the resolved scenario loads again as it is
        Scenario::from_toml(&sc.to_toml(), file).unwrap();
    }
    assert!(
        refused > 100 && loaded > 40,
        "{refused} refused, {loaded} loaded"
    );
}

/// `log.compression` (issue #27): zstd, lz4 and none each read back whole through rehab's
/// reader and the campaign's independent checker (the Python readers in
/// `tests/python/test_mcap_log.py`).
#[test]
fn every_compression_reads_back() {
    for comp in ["zstd", "lz4", "none"] {
        let mut sc = scenario(
            "teaching_in_stable.toml",
            &[&format!("log.compression=\"{comp}\"")],
        );
        sc.session.duration_s = 0.3;
        let out =
            std::env::temp_dir().join(format!("rehab-comp-{}-{comp}.mcap", std::process::id()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        rehab_sim::session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap();
        let back = rehab_sim::log::read_counts(&out).unwrap();
        assert_eq!(back["/joint_states"].0.len(), 300, "{comp}");
        let c = rehab_sim::campaign::check::check_log(&out).unwrap();
        assert!(c.violations.is_empty(), "{comp}: {:?}", c.violations);
        std::fs::remove_file(&out).ok();
    }
    let e = Scenario::from_toml("[log]\nzstd = true\n", "old")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown field `zstd`") && e.contains("compression"),
        "{e}"
    );
}

/// A log cut short, as a SIGKILL leaves it, reads up to its last complete chunk, and says
/// where it ended (issue #27); a missing file keeps its `NotFound`.
#[test]
fn a_killed_log_reads_up_to_its_last_chunk() {
    let mut sc = scenario("spastic_circle_pid.toml", &[]);
    sc.session.duration_s = 3.0;
    let dir = std::env::temp_dir().join(format!("rehab-cut-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("whole.mcap");
    let stop = Arc::new(AtomicBool::new(false));
    session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let whole = rehab_sim::log::read_log(&out).unwrap();
    assert!(whole.truncated.is_none());
    let n_whole = whole.channels["/joint_states"].0.len();
    let mut last = 0;
    for frac in [0.35, 0.6, 0.85] {
        let p = dir.join(format!("cut{frac}.mcap"));
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        std::fs::write(&p, &bytes[..(bytes.len() as f64 * frac) as usize]).unwrap();
        let r = rehab_sim::log::read_log(&p).unwrap();
        let why = r.truncated.unwrap();
        assert!(why.contains("read up to its last complete chunk"), "{why}");
        let n = r.channels["/joint_states"].0.len();
        assert!(
            n > 0 && n < n_whole && n >= last,
            "{frac}: {n} of {n_whole}"
        );
        assert_eq!(
            r.channels["/joint_states"].1[..n],
            whole.channels["/joint_states"].1[..n]
        );
        last = n;
    }
    match rehab_sim::log::read_log(&dir.join("missing.mcap")) {
        Err(rehab_sim::error::SimError::Io { err, .. }) => {
            assert_eq!(err.kind(), std::io::ErrorKind::NotFound)
        }
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Blokkum §2.3.2's other triggers on the UR5 (issue #29): the too-weak patient (0.3 N,
/// under the 0.5 N force trigger) gets no help from the force trigger, help from 1 s on with
/// the time trigger (three quarters of a 4 s session, to the sample), and help once the
/// handle moves faster than 1 cm/s with the speed trigger.
#[test]
fn time_and_speed_triggers_on_the_ur5() {
    let triggered = |source: &str| {
        let set = format!("controller.trigger_source={source}");
        let s = run_set(
            "too_weak_circle_pid.toml",
            &["session.duration_s=4.0", &set],
        );
        let c = *s.section.circle().unwrap();
        (c.triggered_fraction.unwrap(), c.turns)
    };
    let (force, turns_alone) = triggered("{kind=\"force\"}");
    assert_eq!(force, 0.0);
    let (time, turns_helped) = triggered("{kind=\"time\", after_s=1.0}");
    assert!((time - 0.75).abs() < 1e-3, "{time}");
    assert!(
        turns_helped > 5.0 * turns_alone,
        "{turns_helped} against {turns_alone}"
    );
    let (speed, _) = triggered("{kind=\"speed\", threshold_m_per_s=0.01}");
    assert!(speed > 0.3 && speed < 1.0, "{speed}");
}

/// Both of the thesis's hybrid laws on the four patients (issue #29): the model-based law of
/// Blokkum eqs. (4.45)–(4.48) (`controller.law = { kind = "model-based" }`) gives the same
/// outcome by patient as the Jacobian-transpose scheme of §5.5 (the default, which
/// `the_four_patients_on_the_ur5` runs): the weak patient assisted, the strong resisted,
/// both totals at the 5 N reference, the too-weak one never triggered, the spastic one
/// smoothed; and the arm on the circle.
#[test]
fn the_four_patients_under_both_hybrid_laws() {
    let laws = [
        "{kind=\"jacobian-transpose\"}",
        "{kind=\"model-based\", omega_rad_per_s=20.0}",
    ];
    for law in laws {
        let set = format!("controller.law={law}");
        let run = |file: &str| {
            *run_set(file, &["session.duration_s=6.0", &set])
                .section
                .circle()
                .unwrap()
        };
        let (weak, strong, too_weak, spastic) = (
            run("weak_circle_pid.toml"),
            run("strong_circle_pid.toml"),
            run("too_weak_circle_pid.toml"),
            run("spastic_circle_pid.toml"),
        );
        println!(
            "{law}: weak robot {:.2} N, total {:.3} N, radial rms {:.2} mm, {:.2} turns; strong \
             robot {:.2} N, total {:.3} N; too weak triggered {:.0} %; spastic total-force \
             variance {:.4} N², radial rms {:.2} mm",
            weak.control_force_mean_n.unwrap(),
            weak.total_force_mean_n.unwrap(),
            weak.radial_error_rms_m.unwrap() * 1e3,
            weak.turns,
            strong.control_force_mean_n.unwrap(),
            strong.total_force_mean_n.unwrap(),
            too_weak.triggered_fraction.unwrap() * 100.0,
            spastic.total_force_variance_n2.unwrap(),
            spastic.radial_error_rms_m.unwrap() * 1e3
        );
        assert!(weak.control_force_mean_n.unwrap() > 2.0, "{law}: {weak:?}");
        assert!(
            strong.control_force_mean_n.unwrap() < -3.0,
            "{law}: {strong:?}"
        );
        for c in [&weak, &strong] {
            assert!(
                (c.total_force_mean_n.unwrap() - 5.0).abs() < 0.15,
                "{law}: {c:?}"
            );
            assert!(c.radial_error_peak_m.unwrap() < 0.015, "{law}: {c:?}");
        }
        assert!(weak.turns > 0.5, "{law}: {weak:?}");
        assert_eq!(too_weak.triggered_fraction.unwrap(), 0.0, "{law}");
        assert!(too_weak.control_force_mean_n.unwrap().abs() < 1e-9, "{law}");
        assert!(
            spastic.total_force_variance_n2.unwrap() < 1.0,
            "{law}: {spastic:?}"
        );
    }
}

/// Sharifi et al.'s model-free sliding impedance holds its rest pose on both simulated plants
/// (issue #29): `scenarios/sliding_impedance_hold.toml`, the default preset (gains from the
/// bounds of eq. (22) of the arm with its tooling, at the 2 ms control period) under a 10 N
/// push up for 2 s. Stated: the joints follow the desired impedance of eq. (6) within
/// 20 mrad while the push moves them by more than 30 mrad; no safety event; the Rapier
/// multibody and the model plant agree to 1 %.
#[test]
fn the_sliding_impedance_holds_its_rest_pose_on_both_plants() {
    let run = |plant: &str| {
        let set = format!("session.plant=\"{plant}\"");
        let s = run_set("sliding_impedance_hold.toml", &[&set]);
        assert_eq!(s.safety_state, "normal", "{plant}: {s:?}");
        assert_eq!(s.safety_events, 0, "{plant}: {s:?}");
        let c = *s.section.sliding_hold().unwrap();
        println!(
            "{plant}: impedance error peak {:.2} mrad (rms {:.2}), deflection peak {:.2} mrad, \
             tip {:.1} mm, push peak {:.1} N",
            c.impedance_error_peak_rad.unwrap() * 1e3,
            c.impedance_error_rms_rad.unwrap() * 1e3,
            c.deflection_peak_rad.unwrap() * 1e3,
            c.tip_deflection_peak_m.unwrap() * 1e3,
            c.push_peak_n.unwrap()
        );
        assert!(c.impedance_error_peak_rad.unwrap() < 0.02, "{plant}: {c:?}");
        assert!(c.deflection_peak_rad.unwrap() > 0.03, "{plant}: {c:?}");
        assert!(c.push_peak_n.unwrap() > 9.0, "{plant}: {c:?}");
        c
    };
    let (rapier, model) = (run("rapier"), run("model"));
    for (a, b) in [
        (
            rapier.impedance_error_peak_rad,
            model.impedance_error_peak_rad,
        ),
        (rapier.deflection_peak_rad, model.deflection_peak_rad),
    ] {
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!((a - b).abs() < 0.01 * a, "{a} {b}");
    }
}

/// Gravity on the vertical circle (Blokkum §5.2.2, eq. (5.9); issue #29):
/// `scenarios/gravity_circle_pid.toml`, the weak patient with a 5.7 kg arm resting in the
/// orthosis. With the gravity-aware reference, under either hybrid law, the whole force along
/// the path (the patient's, the robot's and the arm's weight) stays within 0.5 N (a tenth of
/// the 5 N reference) of F_ref all round, over more than a turn and a half, with no safety
/// event. Without it (`controller.gravity_reference = false`: the weight still carried off
/// the path), the weight along the path rolls the arm back down the circle against the
/// patient: the force along the path is off by more than 2 N where it is measured, or the
/// session never gets round.
#[test]
fn gravity_on_the_circle_with_and_without_the_reference() {
    for law in [
        "{kind=\"jacobian-transpose\"}",
        "{kind=\"model-based\", omega_rad_per_s=20.0}",
    ] {
        let set = format!("controller.law={law}");
        let with = run_set("gravity_circle_pid.toml", &[&set]);
        let without = run_set(
            "gravity_circle_pid.toml",
            &[&set, "controller.gravity_reference=false"],
        );
        let (a, b) = (
            *with.section.circle().unwrap(),
            *without.section.circle().unwrap(),
        );
        println!(
            "{law}: with the reference {:.2} turns, path force error rms {:.3} N (peak {:.3} N), \
             radial rms {:.2} mm, {}; without: {:.2} turns, path force error rms {:?} N, {}",
            a.turns,
            a.path_force_error_rms_n.unwrap(),
            a.path_force_error_peak_n.unwrap(),
            a.radial_error_rms_m.unwrap() * 1e3,
            with.safety_state,
            b.turns,
            b.path_force_error_rms_n,
            without.safety_state
        );
        assert_eq!(
            (with.safety_state.as_str(), with.safety_events),
            ("normal", 0),
            "{law}"
        );
        assert!(a.turns > 1.5, "{law}: {a:?}");
        assert!(a.path_force_error_rms_n.unwrap() < 0.5, "{law}: {a:?}");
        assert!(a.path_force_error_peak_n.unwrap() < 1.0, "{law}: {a:?}");
        assert!(b.turns < 0.0, "{law}: {b:?}");
        assert!(
            b.path_force_error_rms_n.is_none_or(|e| e > 2.0),
            "{law}: {b:?}"
        );
    }
    // refused, by name: an arm on the multibody orthosis (its handle starts unloaded), a
    // modelled patient's arm on a real robot, no arm without the reference
    let path = format!(
        "{}/../../scenarios/gravity_circle_pid.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    for (sets, field) in [
        (vec!["orthosis.model=\"multibody\""], "patient.arm_mass_kg"),
        (
            vec![
                "session.plant=\"ur\"",
                "ur.host=\"127.0.0.1\"",
                "sensor.noise_n=0.0",
            ],
            "patient.arm_mass_kg",
        ),
        (
            vec![
                "controller.arm_mass_kg=0.0",
                "controller.gravity_reference=false",
            ],
            "controller.gravity_reference",
        ),
    ] {
        let sets: Vec<String> = sets.into_iter().map(String::from).collect();
        let t = Scenario::apply_overrides(&text, &sets, &path).unwrap();
        let e = Scenario::from_toml(&t, &path).unwrap_err().to_string();
        assert!(e.contains(field), "{sets:?}: {e}");
    }
}
