//! Scenario tests of the controllers: the thesis's four patients (§6.1) as measured numbers,
//! the trigger chatter fixes, the stability guard, Moughamir's flexion on an ideal Cartesian
//! robot, and the task-space hybrid controller on the UR5 model.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{DVector, SVector, Vector3};
use rehab::core::analysis::plants;
use rehab::core::control::assist::{Mode, TriggerConfig};
use rehab::core::control::blocks::PidConfig;
use rehab::core::control::force::KovacsStepan1;
use rehab::core::control::guard::{GuardConfig, StabilityGuard};
use rehab::core::control::hybrid::{
    ForceLaw, TangentialForceLaw, ThesisHybrid, ThesisHybridConfig,
};
use rehab::core::control::impedance::{Moughamir, MoughamirConfig};
use rehab::core::control::inverse_dynamics::JointId;
use rehab::core::control::score::Stats;
use rehab::core::control::Status;
use rehab::core::robot::ur5::{self, UR5_DH};
use rehab::core::robot::{Data, Model};
use rehab::core::RehabError;

const DT: f64 = 0.002;

fn pid_law() -> ForceLaw {
    // Blokkum table 9.3: K_p 12, K_i 6, K_d 6 (parallel form), T_f = 0.05 s (ours)
    ForceLaw::Pid(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, DT))
}

fn lp_law() -> ForceLaw {
    // Blokkum appendix B.1: K = 1, τ = 1 s
    ForceLaw::LowPass {
        gain: 1.0,
        tau_s: 1.0,
    }
}

/// The patients' measured force along the path [N] (Blokkum §5.1.2, Figs. 6.1–6.10):
/// 1 weak (rises to 2 N), 2 strong (rises to 9 N), 3 spastic (5 N with 3 N spasms at 4 Hz
/// and a 9 Hz tremor), 4 too weak (0.3 N, below the 0.5 N trigger).
fn patient(k: u8, t: f64) -> f64 {
    let ramp = (t / 1.0).min(1.0);
    match k {
        1 => 2.0 * ramp,
        2 => 9.0 * ramp,
        3 => {
            ramp * (5.0
                + 3.0
                    * (2.0 * std::f64::consts::PI * 4.0 * t).sin().signum()
                    * (2.0 * std::f64::consts::PI * 0.7 * t).sin().max(0.0)
                + 0.8 * (2.0 * std::f64::consts::PI * 9.0 * t).sin())
        }
        _ => 0.3 * ramp,
    }
}

fn run_patient(k: u8, law: ForceLaw) -> (Stats, Stats, f64, f64) {
    let mut c = TangentialForceLaw::new(law, TriggerConfig::thesis(DT)).unwrap();
    let (mut total, mut control) = (Stats::default(), Stats::default());
    let mut last = (0.0, 0.0);
    for i in 0..5000 {
        let t = f64::from(i) * DT;
        let f = patient(k, t);
        let (u, _, _) = c.step(f);
        if t > 4.0 {
            total.add(f + u);
            control.add(u);
        }
        last = (u, f + u);
    }
    (total, control, last.0, last.1)
}

#[test]
fn patient_4_below_the_trigger_gets_no_assistance() {
    for law in [pid_law(), lp_law()] {
        let mut c = TangentialForceLaw::new(law, TriggerConfig::thesis(DT)).unwrap();
        for i in 0..5000 {
            let (u, active, _) = c.step(patient(4, f64::from(i) * DT));
            assert!(!active && u == 0.0);
        }
    }
}

#[test]
fn patients_1_and_2_are_assisted_and_resisted_to_5_n() {
    for law in [pid_law(), lp_law()] {
        let (total, control, _, last_total) = run_patient(1, law);
        assert!(
            control.mean() > 2.9,
            "patient 1 assisted: {}",
            control.mean()
        );
        assert!(
            (last_total - 5.0).abs() < 0.05,
            "patient 1 total {last_total}"
        );
        assert!((total.mean() - 5.0).abs() < 0.1);
        let (total, control, _, last_total) = run_patient(2, law);
        assert!(
            control.mean() < -3.9,
            "patient 2 resisted: {}",
            control.mean()
        );
        assert!(
            (last_total - 5.0).abs() < 0.05,
            "patient 2 total {last_total}"
        );
        assert!((total.mean() - 5.0).abs() < 0.1);
    }
}

#[test]
fn patient_3_pid_smooths_the_total_force_more_than_low_pass() {
    let (pid_total, _, _, _) = run_patient(3, pid_law());
    let (lp_total, _, _, _) = run_patient(3, lp_law());
    println!(
        "patient 3 total-force variance: PID {:.4} N², low-pass {:.4} N²",
        pid_total.variance(),
        lp_total.variance()
    );
    assert!(pid_total.variance() < 0.1 * lp_total.variance());
}

/// A spastic patient hovering at the threshold (Blokkum §7): 0.55 N on average with
/// ±0.15 N spasms at 6 Hz and a 0.05 N tremor at 23 Hz, so the raw force crosses 0.5 N twice
/// per spasm.
fn near_threshold(t: f64) -> f64 {
    0.55 + 0.15 * (2.0 * std::f64::consts::PI * 6.0 * t).sin()
        + 0.05 * (2.0 * std::f64::consts::PI * 23.0 * t).sin()
}

fn switches(cfg: TriggerConfig) -> u32 {
    let mut c = TangentialForceLaw::new(pid_law(), cfg).unwrap();
    for i in 0..5000 {
        c.step(near_threshold(f64::from(i) * DT));
    }
    c.switches()
}

#[test]
fn chatter_is_fixed_three_ways() {
    let raw = switches(TriggerConfig::thesis(DT));
    let mut mean = TriggerConfig::thesis(DT);
    mean.mean_window = 250; // 0.5 s, three spasm periods
    let mut dwell = TriggerConfig::thesis(DT);
    dwell.dwell_s = 0.5;
    let mut hyst = TriggerConfig::thesis(DT);
    hyst.hysteresis_n = 0.25; // on above 0.5 N, off below 0.25 N
    let (m, d, h) = (switches(mean), switches(dwell), switches(hyst));
    println!("trigger switches in 10 s: raw {raw}, moving mean {m}, dwell {d}, hysteresis {h}");
    assert!(raw > 100);
    assert!(m <= 2 && h <= 2, "{raw} {m} {d} {h}");
    assert!(d <= 20 && d * 5 < raw); // at most one switch per 0.5 s
}

#[test]
fn adaptive_trigger_memory_rises_to_the_shown_force() {
    let mut cfg = TriggerConfig::thesis(DT);
    cfg.adapt_fraction = 1.0;
    let mut t = rehab::core::control::assist::Trigger::new(cfg).unwrap();
    for _ in 0..100 {
        t.step(1.0);
    }
    let o = t.step(0.8);
    assert!((o.threshold_n - 1.0).abs() < 1e-12);
    // a lazy 0.8 N no longer triggers once the patient has shown 1 N
    let mut t = rehab::core::control::assist::Trigger::new(cfg).unwrap();
    for _ in 0..100 {
        t.step(1.0);
    }
    for _ in 0..100 {
        t.step(0.0);
    }
    assert!(!t.step(0.8).active);
}

/// The teaching-in loop (Kovács & Stépán) with the handle stiffness doubling mid-session,
/// with and without the guard. Exact ZOH propagation of the plant between samples.
fn stiffening_session(with_guard: bool) -> (f64, f64, f64) {
    let (m2, tau) = (3.0, 0.03);
    let zoh = |s: f64| plants::teaching_in(m2, s).unwrap().discretize(tau).unwrap();
    let (z1, z2) = (zoh(1200.0), zoh(2400.0));
    let kp_nominal = 0.018; // stable at 1200 N/m (kp_crit 0.0244), unstable at 2400 (0.0104)
    let mut ctrl = KovacsStepan1::new(kp_nominal, 1).unwrap();
    let mut guard = StabilityGuard::new(GuardConfig {
        m2_kg: m2,
        tau_s: tau,
        kp_nominal_s_per_kg: kp_nominal,
        margin: 0.7,
        forgetting: 0.98,
        s_initial_n_per_m: 1200.0,
        max_gain_rate: 0.05,
    })
    .unwrap();
    let mut x = DVector::from_vec(vec![0.0, 0.0]);
    let (mut peak_late, mut min_margin, mut final_kp) = (0.0f64, f64::INFINITY, kp_nominal);
    for k in 0..2000 {
        let t = f64::from(k) * tau;
        let s = if t < 20.0 { 1200.0 } else { 2400.0 };
        let z = if t < 20.0 { &z1 } else { &z2 };
        let force = s * x[0];
        // a therapist who pushes 5 N on and off every 4 s, with some dither
        let f_ext = if (t / 4.0).floor() as i64 % 2 == 0 {
            5.0
        } else {
            0.0
        } + 0.2 * (7.3 * t).sin();
        if with_guard {
            let g = guard.step(force, x[0]);
            ctrl.set_gain(g.kp_s_per_kg).unwrap();
            min_margin = min_margin.min(g.margin);
            final_kp = g.kp_s_per_kg;
        }
        let (v, _) = ctrl.step(force, x[1]);
        let u = DVector::from_element(1, v);
        let w = DVector::from_element(1, f_ext);
        x = &z.phi * &x + &z.gamma * &u + &z.gamma_w * &w;
        if t > 50.0 {
            peak_late = peak_late.max(force.abs());
        }
    }
    (peak_late, min_margin, final_kp)
}

#[test]
fn stability_guard_keeps_a_stiffening_patient_stable() {
    let (peak_without, _, _) = stiffening_session(false);
    let (peak_with, margin, kp) = stiffening_session(true);
    println!("force peak after stiffening: without guard {peak_without:.3e} N, with guard {peak_with:.2} N (kp {kp:.5}, min margin {margin:.3})");
    assert!(
        peak_without > 1e3,
        "without the guard the loop must blow up: {peak_without}"
    );
    assert!(peak_with < 10.0, "{peak_with}");
    // the guard converged on the new stiffness and kept its margin there
    let kc_new = StabilityGuard::new(GuardConfig {
        m2_kg: 3.0,
        tau_s: 0.03,
        kp_nominal_s_per_kg: 0.018,
        margin: 0.7,
        forgetting: 0.98,
        s_initial_n_per_m: 2400.0,
        max_gain_rate: 0.05,
    })
    .unwrap()
    .kp_crit(2400.0);
    assert!(
        (kp - 0.7 * kc_new).abs() < 0.05 * kc_new,
        "{kp} vs {}",
        0.7 * kc_new
    );
}

/// Moughamir et al. §4: sagittal flexion from −90° to 45°, arm 50 → 60 cm, N = 1000 points,
/// Te = 1 ms, M = 1 kg, f_max = 100 N, the subject of eq. (11) with the 20 N · sin(6πt)
/// vertical disturbance, on a robot whose dynamics are exactly compensated (ẍ = command).
fn moughamir_flexion(max_error_m: f64) -> (f64, f64, f64) {
    let n = 1000;
    let traj: Vec<Vector3<f64>> = (0..n)
        .map(|i| {
            let f = f64::from(i) / f64::from(n - 1);
            let th = (-90.0 + 135.0 * f).to_radians();
            let l = 0.5 + 0.1 * f;
            Vector3::new(l * th.cos(), 0.0, l * th.sin())
        })
        .collect();
    let cfg = MoughamirConfig::tuned(1.0, 100.0, max_error_m).unwrap();
    let mut c = Moughamir::new(cfg).unwrap();
    let dt = 0.001;
    let mut x = traj[0];
    let mut v = Vector3::zeros();
    let (mut err, mut alpha) = (Stats::default(), Stats::default());
    let mut t = 0.0;
    while c.index() < n as usize - 1 && t < 30.0 {
        let next = traj[(c.index() + 1).min(n as usize - 1)];
        let d = next - x;
        let dir = if d.norm() > 0.0 {
            d / d.norm()
        } else {
            Vector3::zeros()
        };
        // eq. (11): 1 N toward the next point, gravity compensated, + 20 N sin(6πt) vertically
        let f = dir
            + Vector3::new(
                0.0,
                0.0,
                9.81 + 20.0 * (6.0 * std::f64::consts::PI * t).sin(),
            );
        let o = c.step(&traj, &x, &v, &f);
        v += o.accel_m_per_s2 * dt;
        x += v * dt;
        t += dt;
        err.add((x - o.x_desired_m).norm());
        alpha.add(o.alpha_index);
    }
    (err.mean(), alpha.mean(), t)
}

#[test]
fn moughamir_flexion_smaller_workspace_smaller_error() {
    let (e10, a10, t10) = moughamir_flexion(0.10);
    let (e5, a5, t5) = moughamir_flexion(0.05);
    println!("Moughamir flexion: x̃max 10 cm: mean error {:.2} cm, mean α {a10:.3} ({t10:.1} s); 5 cm: {:.2} cm, {a5:.3} ({t5:.1} s); paper 2.88/0.712 and 1.61/0.678", e10 * 100.0, e5 * 100.0);
    assert!(e5 < e10);
    assert!(t10 < 30.0 && t5 < 30.0, "the movement must complete");
    // the paper: 2.88 cm and 1.61 cm (α 0.712, 0.678); we allow ±10 %
    assert!(
        (e10 - 0.0288).abs() < 0.1 * 0.0288 && (e5 - 0.0161).abs() < 0.1 * 0.0161,
        "{e10} {e5}"
    );
    assert!(
        (a10 - 0.712).abs() < 0.03 && (a5 - 0.678).abs() < 0.03,
        "{a10} {a5}"
    );
}

fn ur5() -> Model<6> {
    rehab::sim::kinds::plant::arm_model().unwrap()
}

/// The UR5 carrying its F/T sensor and orthosis (3.3 kg folded into the last body).
fn ur5_with_orthosis() -> Model<6> {
    Model::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis").unwrap()
}

/// RK4 of the model's forward dynamics under constant torques over dt.
fn rk4(
    m: &Model<6>,
    d: &mut Data<6>,
    q: &mut SVector<f64, 6>,
    qd: &mut SVector<f64, 6>,
    tau: &SVector<f64, 6>,
    dt: f64,
) {
    let mut f = |q: &SVector<f64, 6>, qd: &SVector<f64, 6>| {
        (*qd, m.forward_dynamics(d, q, qd, tau).unwrap())
    };
    let (k1q, k1v) = f(q, qd);
    let (k2q, k2v) = f(&(*q + k1q * (dt / 2.0)), &(*qd + k1v * (dt / 2.0)));
    let (k3q, k3v) = f(&(*q + k2q * (dt / 2.0)), &(*qd + k2v * (dt / 2.0)));
    let (k4q, k4v) = f(&(*q + k3q * dt), &(*qd + k3v * dt));
    *q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
    *qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
}

#[test]
fn joint_space_inverse_dynamics_tracks_critically_damped() {
    let m = ur5();
    let mut d = Data::new(&m);
    let mut ctrl = JointId::new(m.clone(), SVector::repeat(20.0)).unwrap();
    let q_ref = SVector::<f64, 6>::from([0.2, -1.2, 1.4, -1.0, 1.2, 0.3]);
    let mut q = q_ref + SVector::repeat(0.05);
    let mut qd = SVector::zeros();
    for _ in 0..1000 {
        let (tau, s) = ctrl.step(&q, &qd, &q_ref, &SVector::zeros(), &SVector::zeros());
        assert_eq!(s, Status::Ok);
        rk4(&m, &mut d, &mut q, &mut qd, &tau, 0.001);
    }
    // 1 s at ω = 20 rad/s: e(t) = e0 (1 + ωt) e^{−ωt} = 0.05 · 21 · e^{−20} ≈ 2.2e-9
    assert!(
        (q - q_ref).abs().max() < 1e-6,
        "{}",
        (q - q_ref).abs().max()
    );
}

fn hybrid_cfg(law: ForceLaw) -> ThesisHybridConfig {
    ThesisHybridConfig {
        force_law: law,
        ..ThesisHybridConfig::ur5_circle(DT)
    }
}

#[test]
fn ur5_follows_the_circle_in_task_space() {
    let m = ur5_with_orthosis();
    let mut d = Data::new(&m);
    let cfg = hybrid_cfg(pid_law());
    let mut ctrl = ThesisHybrid::new(m.clone(), cfg).unwrap();
    // start on the circle at θ = 0 with the tool pointing along +y
    let mut t = nalgebra::Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&cfg.rotation_ref);
    let p0 = cfg.path.point(0.0);
    t[(0, 3)] = p0.x;
    t[(1, 3)] = p0.y;
    t[(2, 3)] = p0.z;
    let mut q = ur5::inverse_kinematics_nearest(
        &UR5_DH,
        &t,
        &SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]),
    )
    .unwrap();
    let mut qd = SVector::<f64, 6>::zeros();
    let (mut worst_radial, mut worst_plane) = (0.0f64, 0.0f64);
    let mut phase_travelled = 0.0;
    let mut last_phase = 0.0;
    let mut total = Stats::default();
    for k in 0..4000 {
        // a weak patient (patient 1) pushing 2 N along the tangent
        let p = m.tip_pose(&mut d, &q).translation.vector;
        let (_, tan, _, _) = cfg.path.frame_at(&p);
        let f_patient = tan * 2.0;
        let o = ctrl.step(&q, &qd, &f_patient);
        assert_eq!(o.status, Status::Ok);
        let tau = o.tau_nm
            + m.wrench_to_torque(
                &mut d,
                &q,
                &SVector::from([f_patient.x, f_patient.y, f_patient.z, 0.0, 0.0, 0.0]),
            );
        for _ in 0..2 {
            rk4(&m, &mut d, &mut q, &mut qd, &tau, DT / 2.0);
        }
        if k > 500 {
            worst_radial = worst_radial.max(o.radial_error_m.abs());
            worst_plane = worst_plane.max(o.plane_error_m.abs());
        }
        if k > 1000 {
            total.add(o.total_force_n);
        }
        let mut dphi = o.phase_rad - last_phase;
        if dphi > std::f64::consts::PI {
            dphi -= 2.0 * std::f64::consts::PI;
        }
        if dphi < -std::f64::consts::PI {
            dphi += 2.0 * std::f64::consts::PI;
        }
        phase_travelled += dphi;
        last_phase = o.phase_rad;
    }
    println!("UR5 on the circle, 8 s: {:.2} turns, worst radial error {:.2} mm, out of plane {:.2} mm, total force {:.3} N", phase_travelled / (2.0 * std::f64::consts::PI), worst_radial * 1e3, worst_plane * 1e3, total.mean());
    assert!(
        phase_travelled > 2.0 * std::f64::consts::PI,
        "at least one full turn: {phase_travelled}"
    );
    assert!(worst_radial < 0.010, "{worst_radial}");
    assert!(worst_plane < 0.005, "{worst_plane}");
    assert!((total.mean() - 5.0).abs() < 0.05);
}

#[test]
fn non_finite_measurements_never_become_non_finite_commands() {
    let m = ur5();
    let mut ctrl = ThesisHybrid::new(m.clone(), hybrid_cfg(pid_law())).unwrap();
    let q = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let good = ctrl.step(&q, &SVector::zeros(), &Vector3::new(1.0, 0.0, 0.0));
    let bad = ctrl.step(&q, &SVector::zeros(), &Vector3::new(f64::NAN, 0.0, 0.0));
    assert_eq!(bad.status, Status::NonFiniteInput);
    assert_eq!(bad.tau_nm, good.tau_nm);
    let mut ks = KovacsStepan1::new(0.01, 1).unwrap();
    ks.step(1.0, 0.0);
    let (v, s) = ks.step(f64::INFINITY, 0.0);
    assert!(v.is_finite() && s == Status::NonFiniteInput);
    let mut j = JointId::new(m, SVector::repeat(10.0)).unwrap();
    let (tau, s) = j.step(
        &SVector::repeat(f64::NAN),
        &SVector::zeros(),
        &q,
        &SVector::zeros(),
        &SVector::zeros(),
    );
    assert!(tau.iter().all(|x| x.is_finite()) && s == Status::NonFiniteInput);
}

#[test]
fn bad_configurations_name_the_field_and_range() {
    let m = ur5();
    let mut c = hybrid_cfg(pid_law());
    c.dt_s = 0.0;
    assert!(matches!(
        ThesisHybrid::new(m.clone(), c),
        Err(RehabError::OutOfRange { field: "dt_s", .. })
    ));
    let mut c = hybrid_cfg(pid_law());
    c.radial_kd_n_s_per_m = -1.0;
    assert!(matches!(
        ThesisHybrid::new(m.clone(), c),
        Err(RehabError::OutOfRange {
            field: "radial_kd_n_s_per_m",
            ..
        })
    ));
    let c = hybrid_cfg(ForceLaw::LowPass {
        gain: 1.0,
        tau_s: 0.0,
    });
    assert!(matches!(
        ThesisHybrid::new(m.clone(), c),
        Err(RehabError::OutOfRange { field: "tau_s", .. })
    ));
    let mut c = hybrid_cfg(pid_law());
    c.path.radius_m = f64::NAN;
    assert!(matches!(
        ThesisHybrid::new(m.clone(), c),
        Err(RehabError::OutOfRange {
            field: "radius_m",
            ..
        })
    ));
    // error amplification: a negative position gain is allowed
    let mut c = hybrid_cfg(pid_law());
    c.radial_kp_n_per_m = -500.0;
    assert!(ThesisHybrid::new(m.clone(), c).is_ok());
    assert!(matches!(
        JointId::new(m, SVector::repeat(-1.0)),
        Err(RehabError::OutOfRange {
            field: "omega_rad_per_s",
            ..
        })
    ));
    assert!(matches!(
        MoughamirConfig::tuned(1.0, 100.0, -0.1),
        Err(RehabError::OutOfRange {
            field: "max_error_m",
            ..
        })
    ));
    let mut g = GuardConfig {
        m2_kg: 3.0,
        tau_s: 0.03,
        kp_nominal_s_per_kg: 0.01,
        margin: 1.5,
        forgetting: 0.99,
        s_initial_n_per_m: 1000.0,
        max_gain_rate: 0.1,
    };
    assert!(matches!(
        StabilityGuard::new(g),
        Err(RehabError::OutOfRange {
            field: "margin",
            ..
        })
    ));
    g.margin = 0.5;
    g.tau_s = f64::NAN;
    assert!(matches!(
        StabilityGuard::new(g),
        Err(RehabError::OutOfRange { field: "tau_s", .. })
    ));
    let mut t = TriggerConfig::thesis(DT);
    t.mean_window = 0;
    assert!(matches!(
        rehab::core::control::assist::Trigger::new(t),
        Err(RehabError::OutOfRange {
            field: "mean_window",
            ..
        })
    ));
}

#[test]
fn mode_switch_is_bumpless_on_the_robot() {
    let m = ur5();
    let cfg = hybrid_cfg(pid_law());
    let mut ctrl = ThesisHybrid::new(m.clone(), cfg).unwrap();
    let q = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let mut d = Data::new(&m);
    let (_, tan, _, _) = cfg
        .path
        .frame_at(&m.tip_pose(&mut d, &q).translation.vector);
    let f = tan * 3.0;
    let mut last = ctrl.step(&q, &SVector::zeros(), &f);
    for _ in 0..1000 {
        last = ctrl.step(&q, &SVector::zeros(), &f);
    }
    assert!(last.triggered);
    let ev = ctrl.set_mode(Mode::Counterbalance, 0.2).unwrap();
    assert_eq!(ev.to, Mode::Counterbalance);
    let next = ctrl.step(&q, &SVector::zeros(), &f);
    // the reference ramps: one sample after the switch the force changes by little
    assert!(
        (next.reference_n - last.reference_n).abs() < 0.1,
        "{} -> {}",
        last.reference_n,
        next.reference_n
    );
    assert!(
        (next.control_force_n - last.control_force_n).abs() < 0.5,
        "{} -> {}",
        last.control_force_n,
        next.control_force_n
    );
}

/// The task-space rotation error stays finite for rotations a few ulps from the identity,
/// where acos((tr R − 1)/2) of nalgebra's `scaled_axis` gives NaN (found by the elbow
/// singularity pass once the UR5 placements were exact permutations), and is right at π.
#[test]
fn rotation_error_is_finite_at_rounding_noise_and_exact_at_pi() {
    use rehab::core::control::inverse_dynamics::rotation_vector;
    let mut r = nalgebra::Matrix3::<f64>::identity();
    r[(0, 0)] = 1.0 + 4.0 * f64::EPSILON;
    r[(1, 1)] = 1.0 + 4.0 * f64::EPSILON;
    r[(0, 1)] = -1e-12;
    r[(1, 0)] = 1e-12;
    let naive = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis();
    let ours = rotation_vector(&r);
    assert!(ours.iter().all(|x| x.is_finite()), "{ours}");
    assert!(
        (ours - nalgebra::Vector3::new(0.0, 0.0, 1e-12)).norm() < 1e-15,
        "{ours}"
    );
    println!("near identity: nalgebra scaled_axis {naive:?}, ours {ours:?}");
    for axis in [
        nalgebra::Vector3::new(1.0, 2.0, -0.5).normalize(),
        nalgebra::Vector3::x(),
    ] {
        for angle in [0.3, 2.0, std::f64::consts::PI - 1e-9, std::f64::consts::PI] {
            let rot =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let v = rotation_vector(rot.matrix());
            assert!((v.norm() - angle).abs() < 1e-9, "{angle}: {v}");
            assert!(v.normalize().cross(&axis).norm() < 1e-6, "{angle}: {v}");
        }
    }
}

/// Raibert–Craig in the thesis's convention (Blokkum §3.2): the peg-in-hole's force
/// selection S = diag(1, 1, 0, 1, 1, 1), P = I − S. At rest on its reference pose, a
/// desired wrench passes through S only: its z force (a position axis of the peg) is blocked,
/// its x force and z moment (force axes) reach the joints as Jᵀ S (1 + K_F) F_d.
#[test]
fn raibert_craig_takes_the_theses_force_selection() {
    use nalgebra::Matrix3;
    use rehab::core::control::hybrid::RaibertCraig;
    use rehab::core::control::inverse_dynamics::TaskReference;
    let model = ur5();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::from([0.1, -1.2, 1.5, -1.9, -1.57, 0.3]);
    let pose = model.tip_pose(&mut d, &q);
    let j = *model.jacobian(&mut d, &q);
    let g = model.gravity(&mut d, &q);
    let kf = 0.5;
    let mut rc = RaibertCraig::new(
        model.clone(),
        SVector::repeat(10.0),
        kf,
        SVector::from([1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        Matrix3::identity(),
    )
    .unwrap();
    let r = TaskReference {
        position_m: pose.translation.vector,
        rotation: *pose.rotation.to_rotation_matrix().matrix(),
        twist: SVector::zeros(),
        accel: SVector::zeros(),
    };
    let wd = SVector::<f64, 6>::from([4.0, 0.0, 9.0, 0.0, 0.0, 0.7]);
    let (tau, _) = rc.step(&q, &SVector::zeros(), &r, &wd, &SVector::zeros());
    let passed = SVector::<f64, 6>::from([4.0, 0.0, 0.0, 0.0, 0.0, 0.7]) * (1.0 + kf);
    let want = g + j.transpose() * passed;
    assert!((tau - want).amax() < 1e-8, "{tau} vs {want}");
    // the former position-selection meaning would pass the z force instead
    let wrong =
        g + j.transpose() * SVector::<f64, 6>::from([0.0, 0.0, 9.0, 0.0, 0.0, 0.0]) * (1.0 + kf);
    assert!((tau - wrong).amax() > 1.0);
    assert!(RaibertCraig::new(
        model,
        SVector::repeat(10.0),
        kf,
        SVector::repeat(0.5),
        Matrix3::identity()
    )
    .unwrap_err()
    .to_string()
    .contains("force_select"));
}

/// Blokkum §6.2.1, Figs. 6.13–6.14: the hybrid controller on the 2-link planar arm of
/// appendix B (`urdf/planar2.urdf`): joint 2 held by joint-space inverse dynamics with the
/// appendix's K0 = K1 = diag(20, 20) (`JointId::with_gains`) at its reference 2π/3, joint 1
/// left free and driven by the force law's total force at the tip (patient 1 and the PID of
/// table 9.3, which tracks 5 N) against a viscous joint friction. The thesis's figures: joint 2
/// converges to 2π/3; joint 1, with no reference, turns at a constant speed once the force
/// balances the friction, its angle rising linearly. The friction, 20 N·m·s/rad, is ours (the
/// thesis gives none); joint 1 settles in a few seconds, so the speed is judged over 12–15 s.
#[test]
fn the_two_link_run_of_section_6_2_1() {
    let arm = Model::<2>::from_urdf_str(include_str!("../urdf/planar2.urdf"), "base_link", "tip")
        .unwrap();
    let k = SVector::<f64, 2>::from([20.0, 20.0]);
    let mut pos = JointId::with_gains(arm.clone(), k, k).unwrap();
    let mut force = TangentialForceLaw::new(pid_law(), TriggerConfig::thesis(DT)).unwrap();
    let friction = 20.0;
    let target = 2.0 * std::f64::consts::PI / 3.0;
    let (mut q, mut qd) = (
        SVector::<f64, 2>::from([0.0, 0.5]),
        SVector::<f64, 2>::zeros(),
    );
    let mut data = Data::new(&arm);
    let (mut speeds, mut angles) = (Vec::new(), Vec::new());
    let physics = 10; // physics steps per controller sample (0.2 ms)
    for i in 0..7500 {
        let t = f64::from(i) * DT;
        // joint 1 has no reference: its row of the position law asks for no acceleration
        let q_ref = SVector::<f64, 2>::from([q[0], target]);
        let qd_ref = SVector::<f64, 2>::from([qd[0], 0.0]);
        let (u, st) = pos.step(&q, &qd, &q_ref, &qd_ref, &SVector::zeros());
        assert_eq!(st, Status::Ok);
        // the total tangential force at the tip, about joint 1 with the tip's radius as lever
        let p = patient(1, t);
        let (f_robot, _, _) = force.step(p);
        arm.forward_kinematics(&mut data, &q);
        let lever = data.tip_pos.xy().norm();
        let tau = SVector::<f64, 2>::from([(p + f_robot) * lever, u[1]]);
        for _ in 0..physics {
            let applied = tau - SVector::<f64, 2>::from([friction * qd[0], 0.0]);
            let qdd = arm.forward_dynamics(&mut data, &q, &qd, &applied).unwrap();
            qd += qdd * (DT / f64::from(physics));
            q += qd * (DT / f64::from(physics));
        }
        if t >= 12.0 {
            speeds.push(qd[0]);
            angles.push((t, q[0]));
        }
    }
    // joint 2 at 2π/3 (the appendix's gains put its poles at −1.06 and −18.9 1/s)
    assert!(
        (q[1] - target).abs() < 1e-4,
        "q2 = {} against {target}",
        q[1]
    );
    // joint 1 at a constant speed: 5 N at the tip's radius (0.5 m at q2 = 2π/3) over the friction
    #[allow(clippy::cast_precision_loss)]
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    let spread = speeds.iter().fold(0.0f64, |a, v| a.max((v - mean).abs()));
    assert!(
        mean > 0.0 && spread < 0.01 * mean,
        "speed {mean} ± {spread}"
    );
    assert!(
        (mean - 5.0 * 0.5 / friction).abs() < 0.01 * mean,
        "speed {mean}"
    );
    // its angle rises linearly: the slope over the last 3 s is that speed
    let (t0, a0) = angles[0];
    let (t1, a1) = *angles.last().unwrap();
    assert!(((a1 - a0) / (t1 - t0) - mean).abs() < 0.01 * mean);
}

/// The gravity-aware reference of Blokkum eq. (5.9) follows the handle's place on the
/// circle from the first sample: F_ref − m g cos θ, the trigger's F_ref rate-limited (its
/// switches are bumpless) and the arm's weight along the path not (issue #29: it was
/// rate-limited with the trigger, so a 5.7 kg arm's 56 N took 5.6 s to reach the reference).
#[test]
fn the_gravity_aware_reference_follows_the_path_unlimited() {
    let m = ur5_with_orthosis();
    let grav = rehab::core::control::assist::GravityAwareReference::new(5.7, 9.81).unwrap();
    let cfg = ThesisHybridConfig {
        gravity_ref: Some(grav),
        ..hybrid_cfg(pid_law())
    };
    let mut ctrl = ThesisHybrid::new(m.clone(), cfg).unwrap();
    // at θ = 0 the tangent is vertical: the path climbs against the arm's whole weight
    let mut t = nalgebra::Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&cfg.rotation_ref);
    let p0 = cfg.path.point(0.0);
    t[(0, 3)] = p0.x;
    t[(1, 3)] = p0.y;
    t[(2, 3)] = p0.z;
    let q = ur5::inverse_kinematics_nearest(
        &UR5_DH,
        &t,
        &SVector::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]),
    )
    .unwrap();
    let tangent = cfg.path.frame_at(&p0).1;
    let f_g = grav.gravity_along_path(&tangent);
    assert!((f_g.abs() - 5.7 * 9.81).abs() < 1e-6, "{f_g}");
    // below the trigger (no patient force): the reference is −F_g at once
    let o = ctrl.step(&q, &SVector::zeros(), &Vector3::zeros());
    assert!(
        (o.reference_n + f_g).abs() < 1e-9,
        "{} {f_g}",
        o.reference_n
    );
}
