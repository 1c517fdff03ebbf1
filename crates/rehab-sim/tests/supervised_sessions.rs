//! The supervisor in charge of every session (issue #13): every shipped scenario and every
//! session kind, plus therapists who push too long, run through the one loop with their log
//! read back. Each asserts: joint speeds within the UR5's π rad/s, the TCP within the mode's
//! speed limit (the step that crosses it, then the stop), the arm at rest (every joint below
//! 0.02 rad/s) within 1 s of a stop and staying so, the events on `/safety/events` equal to
//! the summary's count, monotonic times, the full TF tree and QoS on every channel. The rows
//! are docs/safety.md's per-kind table (`cargo test -p rehab-sim --test supervised_sessions --
//! --nocapture` prints them).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rehab_sim::session;

mod common;

/// The TCP speed overshoot a stop allows: the limit is checked every physics step, so the
/// step that crosses it is logged just above it [fraction].
const TCP_OVERSHOOT: f64 = 0.02;

/// The session's TCP limit, resolved (the patient default, the kind, the scenario).
fn tcp_limit(sc: &rehab_sim::scenario::Scenario) -> f64 {
    rehab_sim::session::limits(sc)
        .unwrap()
        .tcp_speed_limit_m_per_s
}

fn check(file: &str, sets: &[&str]) -> String {
    let sc = common::scenario(file, sets);
    static CASE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let case = CASE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("rehab-supervised-{}-{case}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("session.mcap");
    let s = session::run(
        &sc,
        Some(out.clone()),
        &Arc::new(AtomicBool::new(false)),
        &mut |_| {},
    )
    .unwrap();
    let what = format!("{file} {sets:?}: {s:?}");
    let back = rehab_sim::log::read_counts(&out).unwrap();
    let (frames, qos) = rehab_sim::log::read_static_frames(&out).unwrap();
    // joint speeds within the UR5's limit, from the log itself
    let joints = &back["/joint_states"];
    let peak = joints
        .1
        .iter()
        .map(|r| r[6..12].iter().fold(0.0f64, |a, x| a.max(x.abs())))
        .fold(0.0f64, f64::max);
    assert!(peak < std::f64::consts::PI, "joint speed {peak}: {what}");
    assert!(
        (peak - s.peak_joint_speed_rad_per_s.unwrap()).abs() < 1e-12,
        "{what}"
    );
    // the sensed force never beyond the sensor's range (each axis, its own frame)
    let ft_peak = back["/ft_sensor/wrench"]
        .1
        .iter()
        .map(|r| r[..3].iter().fold(0.0f64, |a, x| a.max(x.abs())))
        .fold(0.0f64, f64::max);
    assert!(ft_peak <= sc.sensor.range_n, "sensed {ft_peak} N: {what}");
    // the TCP within the mode's limit
    let limit = tcp_limit(&sc);
    assert!(
        s.peak_tcp_speed_m_per_s <= limit * (1.0 + TCP_OVERSHOOT),
        "TCP {} > {limit}: {what}",
        s.peak_tcp_speed_m_per_s
    );
    // at rest within 1 s of a stop, and staying so to the end (when the session ran on)
    if let Some(t_stop) = s.stopped_at_s {
        let rest = s.rest_after_stop_s.unwrap_or(f64::INFINITY);
        assert!(rest <= 1.0, "rest after stop {rest}: {what}");
        #[allow(clippy::cast_precision_loss)]
        for (t, r) in joints.0.iter().zip(&joints.1) {
            let t = *t as f64 * 1e-9;
            if t > t_stop + 1.0 {
                let v = r[6..12].iter().fold(0.0f64, |a, x| a.max(x.abs()));
                assert!(v < 0.02, "moving at {v} rad/s at {t} s: {what}");
            }
        }
    }
    // every event logged, counted in the summary and in the file's own summary
    let events = back.get("/safety/events").map_or(0, |e| e.0.len());
    assert_eq!(events, s.safety_events, "{what}");
    assert_eq!(
        s.messages.get("/safety/events").copied().unwrap_or(0) as usize,
        events
    );
    // monotonic time on every stream
    for topic in [
        "/joint_states",
        "/controller/state",
        "/ft_sensor/wrench",
        "/clock",
    ] {
        let t = &back[topic].0;
        assert!(
            t.windows(2).all(|w| w[0] < w[1]),
            "{topic} not monotonic: {what}"
        );
    }
    // the static chain as the URDF has it, and QoS on every channel
    for pc in [
        ("world", "base_link"),
        ("wrist_3_link", "tool0"),
        ("tool0", "ft_sensor"),
        ("ft_sensor", "orthosis"),
    ] {
        assert!(
            frames.iter().any(|(p, c)| p == pc.0 && c == pc.1),
            "{pc:?} missing from /tf_static {frames:?}"
        );
    }
    assert!(qos.values().all(|q| *q), "a channel without QoS: {qos:?}");
    std::fs::remove_dir_all(&dir).ok();
    format!(
        "| {} | `{}`{} | {:.3} | {:.3} | {} | {} |",
        sc.controller.name(),
        file,
        if sets.is_empty() {
            String::new()
        } else {
            format!(" `{}`", sets.join(" "))
        },
        peak,
        s.peak_tcp_speed_m_per_s,
        s.safety_events,
        s.rest_after_stop_s
            .map_or_else(|| "no stop".to_string(), |r| format!("{r:.2} s")),
    )
}

fn table(cases: &[(&str, &[&str])]) {
    let rows: Vec<String> = cases.iter().map(|(f, s)| check(f, s)).collect();
    for r in rows {
        println!("{r}");
    }
}

#[test]
fn circle_sessions_are_supervised() {
    table(&[
        ("spastic_circle_pid.toml", &["session.duration_s=6.0"]),
        ("weak_circle_lowpass.toml", &["session.duration_s=6.0"]),
        (
            "articulated_spastic_circle.toml",
            &["session.duration_s=6.0"],
        ),
    ]);
}

#[test]
fn teaching_in_sessions_are_supervised() {
    table(&[
        ("teaching_in_stable.toml", &[]),
        ("teaching_in_oscillating.toml", &[]),
        ("teaching_in_steps.toml", &[]),
        ("articulated_spastic_guarded.toml", &[]),
        ("articulated_spastic_guarded.toml", &["guard.enabled=false"]),
    ]);
}

/// Found by running the shipped teaching scenario as a therapist would: a 5 N push held for
/// 8 s walked the TCP into the stretched-elbow singularity at 21 642 rad/s; a 3 N push at
/// τ = 50 ms reached 8 980 rad/s. Now the supervisor stops it at the hand-guiding speed and
/// the arm is at rest within 1 s.
#[test]
fn regression_a_therapist_pushing_too_long_is_stopped_cleanly() {
    table(&[
        (
            "teaching_in_stable.toml",
            &["patient.force_n=5.0", "session.duration_s=8"],
        ),
        (
            "teaching_in_stable.toml",
            &[
                "patient.force_n=3.0",
                "session.duration_s=8",
                "session.tau_s=0.05",
            ],
        ),
        // a slow push toward the edge of the workspace: the sphere stops it
        (
            "teaching_in_stable.toml",
            &[
                "patient.force_n=0.5",
                "session.duration_s=12",
                "safety.workspace_radius_m=0.1",
            ],
        ),
    ]);
}

#[test]
fn flexion_replay_and_singularity_pass_are_supervised() {
    table(&[
        ("moughamir_flexion_10cm.toml", &[]),
        ("moughamir_flexion_5cm.toml", &[]),
        ("teaching_then_replay.toml", &[]),
        ("teaching_then_replay.toml", &["patient.push_n=8.0"]),
        ("singularity_pass_wrist.toml", &[]),
    ]);
}
