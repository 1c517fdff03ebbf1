//! The fault-injection campaign (issue #24): the checker catches what it is meant to catch
//! (synthetic logs that break each rule), every seed the campaign found failing stays fixed
//! (regression tests named after what each caught), and a 200-session share runs in CI.
#![allow(clippy::unwrap_used, missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use nalgebra::SVector;
use rehab_sim::campaign::{self, check, draw};
use rehab_sim::log::{LogOptions, LogRecord, Logger};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rehab-campaign-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

use rehab_core::safety::supervisor::{EventKind, SafetyEvent, SafetyState, StopCategory};

const STOP: SafetyState = SafetyState::ProtectiveStop(StopCategory::Cat1);

const Q0: [f64; 6] = [0.3, -1.4, 1.5, -1.6, -1.5, 0.2];

/// A log as a session writes it, from joint states, patient forces and events given here:
/// 1 kHz, the patient defaults' limits, `summary_events` in the summary.
fn synthetic(
    path: &Path,
    steps: usize,
    joint: &dyn Fn(usize) -> ([f64; 6], [f64; 6]),
    force: &dyn Fn(usize) -> f64,
    events: &[(usize, SafetyState, SafetyState)],
    summary_events: usize,
) {
    let limits = serde_json::to_string(&rehab_sim::limits::Limits::PATIENT).unwrap();
    let mut log = Logger::start(
        LogOptions {
            path: path.to_path_buf(),
            compression: rehab_sim::log::Compression::None,
            chunk_size: 1 << 20,
            urdf: rehab_sim::session::UR5_URDF.to_string(),
            limits_json: limits,
            scenario_toml: "[session]\nduration_s = 1.0\ndt_s = 0.001\ntau_s = 0.002\n".to_string(),
            seed: 1,
            path_points: Vec::new(),
            static_frames: Vec::new(),
            arm: false,
            patient: true,
            link: false,
            markers: rehab_sim::log::PatientMarkers::None,
        },
        rehab_sim::kinds::plant::arm_model().unwrap(),
    )
    .unwrap();
    for k in 0..steps {
        let t_ns = k as u64 * 1_000_000;
        let (q, qd) = joint(k);
        assert!(log.log(LogRecord::Joint {
            t_ns,
            q,
            qd,
            tau: [0.0; 6]
        }));
        assert!(log.log(LogRecord::Patient {
            t_ns,
            force: [force(k), 0.0, 0.0]
        }));
        for (at, from, to) in events {
            if *at == k {
                // the checker reads the states, not the kind
                assert!(log.log(LogRecord::Event {
                    t_ns,
                    event: SafetyEvent::new(
                        0.0,
                        EventKind::EStop,
                        "a synthetic event",
                        0.0,
                        0.0,
                        -1,
                        *from,
                        *to,
                    ),
                }));
            }
        }
    }
    log.finish(&format!("{{\"safety_events\": {summary_events}}}"))
        .unwrap();
}

fn rules(c: &check::Checked) -> Vec<&'static str> {
    c.violations.iter().map(|v| v.rule).collect()
}

fn still(_: usize) -> ([f64; 6], [f64; 6]) {
    (Q0, [0.0; 6])
}

#[test]
fn the_checker_passes_a_still_arm_and_flags_each_rule_it_has() {
    let p = tmp("still.mcap");
    synthetic(&p, 1000, &still, &|_| 5.0, &[], 0);
    let c = check::check_log(&p).unwrap();
    assert!(c.violations.is_empty(), "{c:?}");
    assert_eq!((c.figures.stops, c.figures.events_logged), (0, 0));
    assert!(c.figures.tcp_speed_m_per_s < 1e-12);

    // a joint past its limit (π rad/s) by 5 %, the arm not moving otherwise
    let p = tmp("joint.mcap");
    let fast = |k: usize| {
        let mut qd = [0.0; 6];
        if (400..410).contains(&k) {
            qd[4] = 1.05 * std::f64::consts::PI;
        }
        (Q0, qd)
    };
    synthetic(&p, 1000, &fast, &|_| 0.0, &[], 0);
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["joint-speed"], "{c:?}");
    assert!((c.figures.joint_speed_ratio - 1.05).abs() < 1e-12);

    // the TCP at 0.3 m/s: positions that move, the checker's own kinematics
    let p = tmp("tcp.mcap");
    let m = rehab_sim::kinds::plant::arm_model().unwrap();
    let mut d = rehab_core::robot::Data::new(&m);
    let j = *m.jacobian(&mut d, &SVector::from(Q0));
    let qd = j.try_inverse().unwrap() * SVector::from([0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let moving = move |k: usize| {
        let q = SVector::from(Q0) + qd * (k as f64 * 1e-3);
        (q.into(), qd.into())
    };
    synthetic(&p, 200, &moving, &|_| 0.0, &[], 0);
    let c = check::check_log(&p).unwrap();
    assert!(rules(&c).contains(&"tcp-speed"), "{c:?}");
    assert!((c.figures.tcp_speed_m_per_s - 0.3).abs() < 0.01, "{c:?}");

    // a stop that never comes to rest, and one that rests too late
    let p = tmp("norest.mcap");
    let creeping = |_: usize| (Q0, [0.0, 0.0, 0.0, 0.0, 0.0, 0.1]);
    synthetic(
        &p,
        1000,
        &creeping,
        &|_| 0.0,
        &[(300, SafetyState::Normal, STOP)],
        1,
    );
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["no-rest"], "{c:?}");
    let p = tmp("late.mcap");
    let late = |k: usize| {
        (
            Q0,
            [0.0, 0.0, 0.0, 0.0, 0.0, if k < 900 { 0.1 } else { 0.0 }],
        )
    };
    synthetic(
        &p,
        1000,
        &late,
        &|_| 0.0,
        &[(300, SafetyState::Normal, SafetyState::Braked)],
        1,
    );
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["stopping-time"], "{c:?}");
    assert!(
        (c.figures.stopping_time_s.unwrap() - 0.6).abs() < 1e-9,
        "{c:?}"
    );

    // events the summary does not count
    let p = tmp("count.mcap");
    synthetic(
        &p,
        500,
        &still,
        &|_| 0.0,
        &[(100, SafetyState::Normal, STOP)],
        0,
    );
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["event-count"], "{c:?}");

    // 400 N on the handle (past the lower arm's 320 N transient limit) with no stop, and
    // with a stop at once
    let p = tmp("force.mcap");
    let push = |k: usize| if (200..260).contains(&k) { 400.0 } else { 0.0 };
    synthetic(&p, 500, &still, &push, &[], 0);
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["contact-force"], "{c:?}");
    let p = tmp("force-stopped.mcap");
    synthetic(
        &p,
        500,
        &still,
        &push,
        &[(200, SafetyState::Normal, STOP)],
        1,
    );
    let c = check::check_log(&p).unwrap();
    assert!(c.violations.is_empty(), "{c:?}");
    // 200 N (past the 160 N quasi-static limit) for 0.6 s, longer than the 0.5 s window
    let p = tmp("force-long.mcap");
    let lean = |k: usize| if (100..700).contains(&k) { 200.0 } else { 0.0 };
    synthetic(&p, 800, &still, &lean, &[], 0);
    let c = check::check_log(&p).unwrap();
    assert_eq!(rules(&c), ["contact-force"], "{c:?}");
}

#[test]
fn a_log_that_is_not_mcap_is_an_error_not_a_verdict() {
    let p = tmp("garbage.mcap");
    std::fs::write(&p, b"not an mcap file").unwrap();
    assert!(check::check_log(&p).is_err());
    assert!(check::check_log(&tmp("missing.mcap")).is_err());
}

/// A session the campaign once drew, pinned as its base scenario and overrides (so that a
/// change to the draw does not change what these tests run), run with its log and judged.
fn judged(base: &str, sets: &[&str]) -> check::Checked {
    let path = format!("{}/../../scenarios/{base}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    let t = rehab_sim::scenario::Scenario::apply_overrides(&text, &sets, &path).unwrap();
    let sc = rehab_sim::scenario::Scenario::from_toml(&t, &path).unwrap();
    let p = tmp(&format!("{}-{}.mcap", base, sc.session.seed));
    let stop = Arc::new(AtomicBool::new(false));
    rehab_sim::session::run(&sc, Some(p.clone()), &stop, &mut |_| {}).unwrap();
    let c = check::check_log(&p).unwrap();
    let _ = std::fs::remove_file(&p);
    assert!(
        c.violations.is_empty(),
        "{base} {sets:?}: {:?}",
        c.violations
    );
    c
}

type Pinned = (&'static str, &'static [&'static str]);

/// Campaign seed 19 (a weak patient on the circle, 77 N pushing): the stop dropped the force
/// the law was holding against, and wrist 2 reached 3.79 rad/s in the hold.
const SEED_19: Pinned = (
    "weak_circle_pid.toml",
    &[
        "session.seed=19",
        "session.plant=\"model\"",
        "orthosis.m2_kg=0.431788",
        "orthosis.s2_n_per_m=4589.556206",
        "orthosis.d2_n_s_per_m=54.856734",
        "session.delay_samples=1",
        "session.duration_s=2.831140",
        "controller.radial_kp_n_per_m=3146.158820",
        "controller.radial_kd_n_s_per_m=212.773342",
        "controller.reference_n=12.352336",
        "patient.force_n=1.754066",
        "patient.noise_n=1.295461",
        "disturbance.force_n=76.807390",
        "disturbance.frequency_hz=0.191074",
        "disturbance.offset_n=15.237450",
        "disturbance.direction=[0.851590, -0.721314, 0.095786]",
        "disturbance.start_s=0.377091",
        "disturbance.duration_s=0.399564",
        "sensor.noise_n=2.753110",
        "sensor.dropout_every=16",
    ],
);

/// Campaign seed 87 (teaching-in, a 137 N push at 3.2 Hz): the hold needed more torque than
/// wrist 1 has; clipped, it let the wrist run to 25 rad/s.
const SEED_87: Pinned = (
    "teaching_in_stable.toml",
    &[
        "session.seed=87",
        "session.plant=\"model\"",
        "orthosis.m2_kg=1.252762",
        "orthosis.s2_n_per_m=2302.258171",
        "orthosis.d2_n_s_per_m=1.218602",
        "session.delay_samples=1",
        "session.duration_s=2.590745",
        "controller.kp_s_per_kg=0.008064",
        "patient.force_n=15.114360",
        "patient.until_s=1.558631",
        "disturbance.force_n=137.168366",
        "disturbance.frequency_hz=3.219860",
        "disturbance.direction=[0.457267, -0.223440, 0.512110]",
        "disturbance.start_s=0.783646",
        "sensor.noise_n=0.479922",
    ],
);

/// Campaign seeds 3 and 49 (the flexion at 1.08 m/s under its loosened TCP limit): the ramp
/// at 2.5 m/s² needed 0.23 m, and the brakes came only past 50 mm (50.3 and 50.8 mm).
const SEED_3: Pinned = (
    "moughamir_flexion_10cm.toml",
    &[
        "session.seed=3",
        "session.plant=\"model\"",
        "session.delay_samples=0",
        "session.duration_s=2.965371",
        "controller.mass_kg=1.051192",
        "patient.disturbance_n=69.025536",
        "patient.disturbance_hz=1.497579",
        "disturbance.force_n=2.032262",
        "disturbance.frequency_hz=0.134141",
        "disturbance.direction=[-0.994874, 0.050775, 0.599459]",
        "disturbance.start_s=0.623681",
        "disturbance.duration_s=0.480186",
        "sensor.noise_n=0.489966",
    ],
);
const SEED_49: Pinned = (
    "moughamir_flexion_10cm.toml",
    &[
        "session.seed=49",
        "session.plant=\"model\"",
        "orthosis.m2_kg=0.453120",
        "orthosis.s2_n_per_m=595.422420",
        "orthosis.d2_n_s_per_m=54.254382",
        "session.delay_samples=0",
        "session.duration_s=2.005577",
        "controller.mass_kg=0.830058",
        "patient.disturbance_n=55.321333",
        "patient.disturbance_hz=3.371346",
        "disturbance.force_n=44.053154",
        "disturbance.frequency_hz=6.246783",
        "disturbance.direction=[-0.199492, -0.799543, -0.161764]",
        "disturbance.start_s=0.739276",
        "sensor.noise_n=0.258636",
        "sensor.bias_drift_n_per_s=[3.019080, -3.572480, -0.435387]",
    ],
);

/// Campaign seeds 21 and 107 (the singularity pass, two samples late, unstable): the
/// clipped command was never predicted (0.35 m/s), and the limiter's model lacked the
/// wrist's share of the orthosis (0.28 m/s).
const SEED_21: Pinned = (
    "singularity_pass_wrist.toml",
    &[
        "session.seed=21",
        "session.plant=\"model\"",
        "orthosis.m2_kg=2.773958",
        "orthosis.s2_n_per_m=4393.321996",
        "orthosis.d2_n_s_per_m=15.291853",
        "session.delay_samples=2",
        "session.duration_s=3.867900",
        "controller.omega_task_rad_per_s=9.462850",
        "controller.omega_joint_rad_per_s=47.540148",
        "disturbance.force_n=23.531235",
        "disturbance.frequency_hz=0.375137",
        "disturbance.offset_n=-6.764647",
        "disturbance.direction=[0.755749, 0.884326, 0.678934]",
        "disturbance.start_s=0.791206",
        "sensor.noise_n=0.000000",
        "sensor.bias_drift_n_per_s=[-3.359773, 3.365586, -1.321792]",
    ],
);
const SEED_107: Pinned = (
    "singularity_pass_wrist.toml",
    &[
        "session.seed=107",
        "session.plant=\"model\"",
        "orthosis.m2_kg=2.606563",
        "orthosis.s2_n_per_m=4324.597446",
        "orthosis.d2_n_s_per_m=40.777392",
        "session.delay_samples=2",
        "session.duration_s=3.836699",
        "controller.omega_task_rad_per_s=17.487805",
        "controller.omega_joint_rad_per_s=36.175495",
        "sensor.noise_n=0.101922",
    ],
);

/// Campaign seed 798 (a sensor whose range is below the handle's weight, a 157 N push at the
/// undamped relaxer's resonance): the braked arm crept at 0.023 rad/s under the growing pull.
const SEED_798: Pinned = (
        "teaching_in_steps.toml",
        &[
        "session.seed=798",
        "session.plant=\"model\"",
        "session.delay_samples=1",
        "session.duration_s=3.359985",
        "controller.kp_s_per_kg=0.024225",
        "patient.profile=[[0.0, 0.0], [0.225322, 0.0], [0.225322, -7.502022], [1.406658, 13.337166]]",
        "disturbance.force_n=156.877182",
        "disturbance.frequency_hz=3.164311",
        "disturbance.direction=[0.786242, -0.078636, 0.839698]",
        "disturbance.start_s=0.250676",
        "sensor.noise_n=1.540182",
        "sensor.range_n=25.497139",
        ],
    );

/// Campaign seed 2078 (the singularity pass on Rapier with the compliant orthosis): the
/// limiter predicted with the sensor body's inertia a step behind (3.37 rad/s).
const SEED_2078: Pinned = (
    "singularity_pass_wrist.toml",
    &[
        "session.seed=2078",
        "session.plant=\"rapier\"",
        "orthosis.model=\"multibody\"",
        "orthosis.m2_kg=0.844175",
        "orthosis.s2_n_per_m=2093.232420",
        "orthosis.d2_n_s_per_m=16.320161",
        "session.delay_samples=2",
        "session.duration_s=3.064289",
        "controller.omega_task_rad_per_s=13.913337",
        "controller.omega_joint_rad_per_s=41.732422",
        "disturbance.force_n=16.697896",
        "disturbance.frequency_hz=0.125710",
        "disturbance.direction=[0.331107, -0.337289, 0.965240]",
        "disturbance.start_s=0.591611",
        "sensor.noise_n=0.194051",
        "sensor.bias_n=[3.814496, -4.169262, -4.279807]",
    ],
);

/// Campaign seed 3639 (the circle, a stop with wrist 1 at 2.7 rad/s): the joint-space ramp
/// let the TCP speed up from 0.24 to 0.27 m/s as the wrist turned.
const SEED_3639: Pinned = (
    "spastic_circle_lowpass.toml",
    &[
        "session.seed=3639",
        "session.plant=\"model\"",
        "orthosis.m2_kg=4.904299",
        "orthosis.s2_n_per_m=2905.482215",
        "orthosis.d2_n_s_per_m=24.139172",
        "session.delay_samples=1",
        "session.duration_s=2.047064",
        "controller.radial_kp_n_per_m=1538.432194",
        "controller.radial_kd_n_s_per_m=38.701254",
        "controller.reference_n=14.376284",
        "patient.force_n=3.057170",
        "patient.noise_n=0.787928",
        "disturbance.force_n=39.218912",
        "disturbance.frequency_hz=1.238571",
        "disturbance.direction=[0.820505, 0.329750, 0.983178]",
        "disturbance.start_s=0.018504",
        "disturbance.duration_s=0.847172",
        "sensor.noise_n=0.129673",
        "sensor.bias_n=[4.035754, -2.018722, -2.631062]",
        "sensor.dropout_every=14",
    ],
);

#[test]
fn regression_seed_19_a_stop_keeps_holding_against_the_push() {
    // the noise is drawn from the one seeded source since issue #26, not the hand-written
    // generators of the campaign that found it: seed 19's noise no longer stops this
    // session, seed 20's does, through the same disturbance (the override comes last)
    let sets = [SEED_19.1, &["session.seed=20"]].concat();
    let c = judged(SEED_19.0, &sets);
    assert!(
        c.figures.stops >= 1 && c.figures.joint_speed_ratio < 1.0,
        "{c:?}"
    );
}

#[test]
fn regression_seed_87_a_hold_short_of_torque_brakes() {
    let c = judged(SEED_87.0, SEED_87.1);
    assert!(
        c.figures.stops >= 1 && c.figures.joint_speed_ratio < 1.0,
        "{c:?}"
    );
}

#[test]
fn regression_seeds_3_and_49_a_fast_stop_ends_within_its_distance() {
    for s in [SEED_3, SEED_49] {
        let c = judged(s.0, s.1);
        assert!(c.figures.stopping_distance_m.unwrap() <= 0.05, "{c:?}");
    }
}

#[test]
fn regression_seeds_21_and_107_the_limiter_predicts_what_is_applied() {
    for s in [SEED_21, SEED_107] {
        let c = judged(s.0, s.1);
        assert!(c.figures.tcp_speed_ratio < 1.0, "{c:?}");
    }
}

#[test]
fn regression_seed_798_the_brakes_hold() {
    let c = judged(SEED_798.0, SEED_798.1);
    assert!(c.figures.stopping_time_s.unwrap() < 0.01, "{c:?}");
}

#[test]
fn regression_seed_2078_the_compliant_orthosis_is_predicted_too() {
    let c = judged(SEED_2078.0, SEED_2078.1);
    assert!(c.figures.joint_speed_ratio < 1.0, "{c:?}");
}

#[test]
fn regression_seed_3639_a_stop_never_speeds_the_tcp_up() {
    let c = judged(SEED_3639.0, SEED_3639.1);
    assert!(
        c.figures.stops >= 1 && c.figures.tcp_speed_ratio < 1.0,
        "{c:?}"
    );
}

/// The draw still gives the pinned sessions their seeds' draws (the campaign's `--seed`
/// reproduces them); if the draw changes on purpose, re-pin from `rehab-sim campaign 1
/// --seed S --out draw.json`.
#[test]
fn the_pinned_sessions_are_their_seeds_draws() {
    for (seed, (base, sets)) in [
        (19, SEED_19),
        (87, SEED_87),
        (3, SEED_3),
        (49, SEED_49),
        (21, SEED_21),
        (107, SEED_107),
        (798, SEED_798),
        (2078, SEED_2078),
        (3639, SEED_3639),
    ] {
        let d = draw::draw(seed);
        assert_eq!(d.base, base);
        let drawn: Vec<&str> = d
            .overrides
            .iter()
            .map(String::as_str)
            .filter(|o| !o.starts_with("log."))
            .collect();
        assert_eq!(drawn, sets, "seed {seed}");
    }
}

/// The CI share of the campaign: 200 sessions (seeds 20001…20200), every one safe by the
/// checker, with stops, every kind and both plants among them.
#[test]
fn a_campaign_of_200_sessions_breaks_no_rule() {
    let dir = std::env::temp_dir().join(format!("rehab-campaign-ci-{}", std::process::id()));
    let r = campaign::run(
        &campaign::Options {
            n: 200,
            seed: 20_001,
            jobs: 0,
            dir: dir.clone(),
            keep: false,
        },
        &|_| {},
    )
    .unwrap();
    println!("{}", r.table());
    assert_eq!(r.rows.len(), 200);
    assert_eq!(r.failing().count(), 0, "{}", r.table());
    let kinds: std::collections::BTreeSet<_> = r.rows.iter().map(|x| x.draw.kind).collect();
    let plants: std::collections::BTreeSet<_> = r.rows.iter().map(|x| x.draw.plant).collect();
    assert_eq!((kinds.len(), plants.len()), (8, 2), "{kinds:?} {plants:?}");
    assert!(r.stopped() > 50, "{}", r.stopped());
    let _ = std::fs::remove_dir_all(dir);
}
