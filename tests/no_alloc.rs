//! A counting global allocator proves that no per-step call allocates: thousands of calls of
//! every dynamics routine (and, as they land, every controller step) with zero allocations
//! on the calling thread.
#![allow(clippy::unwrap_used, clippy::expect_used, unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{SVector, Vector3};
use rehab::core::robot::ur5::{self, Ur5Singularity, UR5_DH};
use rehab::core::robot::{Data, Model};

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations<F: FnMut()>(mut f: F) -> u64 {
    let before = COUNT.with(Cell::get);
    f();
    COUNT.with(Cell::get) - before
}

#[test]
fn dynamics_calls_allocate_nothing() {
    let model = rehab::sim::kinds::plant::arm_model().unwrap();
    let mut d = Data::new(&model);
    let mut q = SVector::<f64, 6>::from([0.1, -1.0, 1.2, -0.7, 1.1, 0.3]);
    let qd = SVector::<f64, 6>::from([0.2, -0.1, 0.3, 0.1, -0.2, 0.4]);
    let tau = SVector::<f64, 6>::from([1.0, 20.0, 5.0, 0.5, 0.2, 0.1]);
    let w = SVector::<f64, 6>::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
    let mut sink = 0.0;
    let n = allocations(|| {
        for k in 0..5000 {
            q[0] = 0.1 + 1e-4 * f64::from(k);
            model.forward_kinematics(&mut d, &q);
            sink += model.jacobian(&mut d, &q)[(0, 0)];
            sink += model.jacobian_dot(&mut d, &q, &qd)[(1, 1)];
            sink += model.point_jacobian(&mut d, &q, 3, &Vector3::new(0.1, 0.0, 0.0))[(2, 2)];
            sink += model
                .analytic_jacobian(&mut d, &q)
                .map_or(0.0, |j| j[(3, 0)]);
            sink += model.rnea(&mut d, &q, &qd, &tau)[0];
            sink += model.crba(&mut d, &q)[(0, 0)];
            sink += model.gravity(&mut d, &q)[1];
            sink += model.coriolis(&mut d, &q, &qd)[(1, 2)];
            sink += model.mass_matrix_dot(&d, &qd)[(0, 1)];
            sink += model.forward_dynamics(&mut d, &q, &qd, &tau).unwrap()[2];
            sink += model.wrench_to_torque(&mut d, &q, &w)[3];
            sink += model.kinetic_energy(&mut d, &q, &qd) + model.potential_energy(&mut d, &q);
            let j = *model.jacobian(&mut d, &q);
            let s = Ur5Singularity::at(&UR5_DH, &q);
            let lam = ur5::dls_damping(s.wrist, 0.2, 0.05);
            sink += ur5::damped_pseudo_inverse(&j, lam).map_or(0.0, |m| m[(0, 0)]);
            sink += ur5::manipulability(&j);
            let t = model.tip_pose(&mut d, &q).to_homogeneous();
            sink += ur5::inverse_kinematics_nearest(&UR5_DH, &t, &q).map_or(0.0, |x| x[0]);
        }
    });
    assert!(sink.is_finite());
    assert_eq!(n, 0, "{n} allocations in the dynamics hot path");
}

#[test]
fn controller_steps_allocate_nothing() {
    use nalgebra::Matrix3;
    use rehab::core::control::assist::{
        GravityAwareReference, Mode, ModeSwitch, Trigger, TriggerConfig,
    };
    use rehab::core::control::blocks::{DelayLine, LowPass, Pid, PidConfig, RateLimiter};
    use rehab::core::control::force::{KovacsStepan1, KovacsStepan6};
    use rehab::core::control::guard::{GuardConfig, StabilityGuard};
    use rehab::core::control::hybrid::{
        ForceLaw, RaibertCraig, TangentialForceLaw, ThesisHybrid, ThesisHybridConfig, WedelSaridis,
    };
    use rehab::core::control::impedance::{
        Admittance, Impedance, ImpedanceParams, Moughamir, MoughamirConfig,
    };
    use rehab::core::control::inverse_dynamics::{JointId, TaskId, TaskReference};
    use rehab::core::control::score::{AssistanceRatio, PathScore, Stats};
    use rehab::core::control::teach::TeachingInRecorder;

    let model =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis")
            .unwrap();
    let dt = 0.002;
    // configure everything first: this may allocate
    let mut pid = Pid::new(PidConfig::parallel(12.0, 6.0, 6.0, 0.05, dt)).unwrap();
    let mut lp = LowPass::new(1.0, 1.0, dt).unwrap();
    let mut rl = RateLimiter::new(10.0, dt).unwrap();
    let mut dl = DelayLine::<f64, 8>::new(3, 0.0).unwrap();
    let mut ks1 = KovacsStepan1::new(0.01, 1).unwrap();
    let mut ks6 = KovacsStepan6::new(SVector::repeat(0.01), 1).unwrap();
    let mut trig = Trigger::new(TriggerConfig {
        mean_window: 100,
        dwell_s: 0.2,
        hysteresis_n: 0.2,
        adapt_fraction: 1.0,
        ..TriggerConfig::thesis(dt)
    })
    .unwrap();
    let grav = GravityAwareReference::new(5.7, 9.81).unwrap();
    let mut modes = ModeSwitch::new(Mode::ActiveAssisted, 0.5).unwrap();
    let mut guard = StabilityGuard::new(GuardConfig {
        m2_kg: 3.0,
        tau_s: 0.03,
        kp_nominal_s_per_kg: 0.01,
        margin: 0.7,
        forgetting: 0.99,
        s_initial_n_per_m: 1200.0,
        max_gain_rate: 0.05,
    })
    .unwrap();
    let mut jid = JointId::new(model.clone(), SVector::repeat(20.0)).unwrap();
    let mut tid = TaskId::new(model.clone(), SVector::repeat(10.0), 1e-3, 0.05).unwrap();
    let rot = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
    let mut rc = RaibertCraig::new(
        model.clone(),
        SVector::repeat(10.0),
        0.5,
        // the thesis's peg-in-hole force selection S (Blokkum §3.2)
        SVector::from([1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        Matrix3::identity(),
    )
    .unwrap();
    let mut ws = WedelSaridis::new(model.clone(), SVector::repeat(10.0), 0.5).unwrap();
    let cfg = ThesisHybridConfig {
        gravity_ref: Some(grav),
        ..ThesisHybridConfig::ur5_circle(dt)
    };
    let mut hyb = ThesisHybrid::new(model.clone(), cfg).unwrap();
    let mut tfl = TangentialForceLaw::new(
        ForceLaw::LowPass {
            gain: 1.0,
            tau_s: 1.0,
        },
        TriggerConfig::thesis(dt),
    )
    .unwrap();
    let ip = ImpedanceParams {
        mass_kg: Vector3::repeat(1.0),
        damping_n_s_per_m: Vector3::repeat(20.0),
        stiffness_n_per_m: Vector3::repeat(100.0),
    };
    let mut imp = Impedance::new(ip).unwrap();
    let mut adm = Admittance::new(ip, dt, Vector3::zeros()).unwrap();
    let mut mou = Moughamir::new(MoughamirConfig::tuned(1.0, 100.0, 0.1).unwrap()).unwrap();
    let traj: Vec<Vector3<f64>> = (0..1000)
        .map(|i| Vector3::new(f64::from(i) * 1e-3, 0.0, 0.0))
        .collect();
    let mut score = PathScore::new(0.05).unwrap();
    let mut stats = Stats::default();
    let mut ratio = AssistanceRatio::default();
    let mut rec = TeachingInRecorder::new(20_000, 0.0).unwrap();
    let q = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let qd = SVector::<f64, 6>::from([0.1, -0.1, 0.2, 0.0, 0.1, 0.0]);
    let tref = TaskReference::hold(Vector3::new(0.1, 0.4, 0.4), rot);
    let w = SVector::<f64, 6>::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
    let mut sink = 0.0;
    let n = allocations(|| {
        for k in 0..10_000 {
            let x = f64::from(k) * 1e-3;
            let e = (x * 3.0).sin();
            sink += pid.step(e).0 + lp.step(e).0 + rl.step(e).0 + dl.step(e);
            sink += pid.affine().0;
            sink += ks1.step(e, 0.1).0;
            sink += ks6.step(&w, &rot, &SVector::zeros()).0[0];
            sink += trig.step(0.5 + 0.2 * e).reference_n;
            sink += grav.reference(5.0, &Vector3::new(e, 0.0, 1.0));
            if k == 5000 {
                modes.set(Mode::Resistive, x);
                hyb.set_mode(Mode::Counterbalance, x);
            }
            sink += modes.step(dt).reference_scale;
            sink += guard.step(100.0 * e, 0.1 * e).kp_s_per_kg;
            sink += jid
                .step(&q, &qd, &q, &SVector::zeros(), &SVector::zeros())
                .0[0];
            sink += tid.step(&q, &qd, &tref).0[1];
            sink += rc.step(&q, &qd, &tref, &w, &w).0[2];
            sink += ws.step(&q, &qd, &q, &qd, &SVector::zeros(), &w, &w).0[3];
            sink += hyb.step(&q, &qd, &Vector3::new(e, 0.0, 2.0)).tau_nm[4];
            sink += tfl.step(3.0 + e).0;
            sink += imp
                .step(
                    &Vector3::zeros(),
                    &Vector3::zeros(),
                    &Vector3::new(e, 0.0, 0.0),
                    &Vector3::zeros(),
                    &Vector3::zeros(),
                    &Vector3::zeros(),
                )
                .0
                .x;
            sink += adm.step(&Vector3::new(e, 0.0, 0.0)).0.x;
            sink += mou
                .step(
                    &traj,
                    &Vector3::new(x * 0.1, 0.0, 0.0),
                    &Vector3::zeros(),
                    &Vector3::new(1.0, 0.0, 9.81),
                )
                .accel_m_per_s2
                .x;
            score.add(x / 10.0, e * 0.01, e > 0.5);
            stats.add(e);
            ratio.add(e, 1.0, 0.1, dt);
            let _ = rec.record(x, &Vector3::new(x, 0.0, 0.0), &w);
        }
    });
    assert!(sink.is_finite());
    assert_eq!(n, 0, "{n} allocations in controller steps");
    assert!(score.total() >= 0.0 && stats.count() > 0 && ratio.ratio() >= 0.0);
}

#[test]
fn safety_steps_allocate_nothing() {
    use nalgebra::Matrix3;
    use rehab::core::control::inverse_dynamics::TaskReference;
    use rehab::core::safety::singularity::{
        RegionConfig, SingularityRobust, SingularityRobustRate, SlidingImpedance,
        SlidingImpedanceConfig,
    };
    use rehab::core::safety::supervisor::{SafetyInput, Supervisor, SupervisorConfig};
    let model =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "orthosis")
            .unwrap();
    let mut sup = Supervisor::new(model.clone(), SupervisorConfig::ur5(0.002)).unwrap();
    let mut rate =
        SingularityRobustRate::new(model.clone(), UR5_DH, RegionConfig::ur5(), 5.0, 20.0, 0.002)
            .unwrap();
    let mut tq = SingularityRobust::new(
        model.clone(),
        UR5_DH,
        RegionConfig::ur5(),
        SVector::repeat(10.0),
        SVector::repeat(20.0),
        0.002,
    )
    .unwrap();
    let mut sl = SlidingImpedance::new(SlidingImpedanceConfig {
        k: SVector::repeat(1.0),
        ..SlidingImpedanceConfig::for_model(&model, 0.002).unwrap()
    })
    .unwrap();
    let r = TaskReference::hold(Vector3::new(0.1, 0.4, 0.4), Matrix3::identity());
    let mut sink = 0.0;
    let n = allocations(|| {
        for k in 0..5000u64 {
            #[allow(clippy::cast_precision_loss)]
            let x = k as f64 * 1e-3;
            let q = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 0.3 - x * 0.1, 0.0]);
            let wrench = SVector::from([200.0 * (x * 2.0).sin(), 0.0, 0.0, 0.0, 0.0, 0.0]);
            let tau = SVector::repeat(200.0 * (x * 3.0).sin());
            let inp = SafetyInput {
                overrun: k % 777 == 0,
                estop: k % 1999 == 0,
                power_ok: k % 2999 != 0,
                ..SafetyInput::nominal(x, q, SVector::repeat(0.1), tau, wrench, k / 2)
            };
            if k % 500 == 0 {
                sup.request_reset();
            }
            sink += sup.step(&inp).tau_nm[0];
            sink += rate.step(&q, &r).command[0];
            sink += tq.step(&q, &SVector::repeat(0.1), &r).command[1];
            sink += sl
                .step(
                    &q,
                    &SVector::zeros(),
                    &q,
                    &SVector::zeros(),
                    &SVector::repeat(0.5),
                )
                .0[2];
        }
    });
    assert!(sink.is_finite());
    assert!(sup.event_count() > 0);
    assert_eq!(n, 0, "{n} allocations in safety steps");
}

#[test]
fn the_counter_counts() {
    let n = allocations(|| {
        let v: Vec<u8> = Vec::with_capacity(16);
        std::hint::black_box(v);
    });
    assert_eq!(n, 1);
}

/// The plants' own steps: the model plant allocates nothing (its FD, the exact handle, the
/// Jacobians are fixed-size); the default Rapier world's step is counted and reported (Rapier
/// is third party: its multibody solver allocates per step).
#[test]
fn the_model_plant_step_allocates_nothing_and_rapiers_is_counted() {
    use rehab::sim::plant::ModelPlant;
    use rehab::sim::plant::{OrthosisParams, Plant, Ur5World};
    let arm = rehab::sim::kinds::plant::arm_model().unwrap();
    let q0 = SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let o = OrthosisParams::default();
    let mut model = ModelPlant::new(&arm, o, &q0, 1e-3, 2, 0.5).unwrap();
    let mut rk4 = ModelPlant::new(&arm, o, &q0, 1e-3, 2, 0.5)
        .unwrap()
        .with_integrator(rehab::sim::plant::Integrator::Rk4);
    let mut rapier = Ur5World::builder(&arm).orthosis(o).at(&q0).build().unwrap();
    let tau = SVector::<f64, 6>::from([1.0, 30.0, 10.0, 1.0, 0.5, 0.1]);
    for p in [&mut model as &mut dyn Plant, &mut rk4, &mut rapier] {
        p.set_joint_torques(&tau);
        p.set_patient_force(&Vector3::new(2.0, 0.0, -1.0));
        p.step(); // Rapier sizes its workspaces on its first step
    }
    let n_model = allocations(|| {
        for k in 0..1000 {
            model.set_brakes(k > 500);
            model.step();
        }
    });
    let n_rk4 = allocations(|| {
        for k in 0..1000 {
            rk4.set_brakes(k > 500);
            rk4.step();
        }
    });
    let n_rapier = allocations(|| {
        for _ in 0..1000 {
            rapier.step();
        }
    });
    println!(
        "allocations in 1000 steps: model plant {n_model} (RK4 {n_rk4}), Rapier world {n_rapier}"
    );
    assert_eq!((n_model, n_rk4), (0, 0));
    assert!(model.joint_state().1.iter().all(|x| x.is_finite()));
    assert!(rk4.joint_state().1.iter().all(|x| x.is_finite()));
}

/// The session loop that ships (`rehab_sim::engine::run`, the one every kind and the
/// binary run) allocates nothing per step: on the model plant a session allocates exactly
/// as much over 3 s as over 1 s (its setup only), with the sensor, the delay line, the
/// limiter, the supervisor and the observers `session::run` uses (the stop flag, the
/// statistics, the progress callback and the MCAP log's queue; the writer's own thread is
/// not the loop's), and a stop in both (400 N on the handle from 0.5 s: past the lower arm's
/// transient limit, so the ramp, the hold and the brakes all run).
#[test]
fn the_shipped_session_loop_allocates_nothing_per_step() {
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    use rehab::sim::engine::{Observer, Observers};
    use rehab::sim::log::{LogOptions, Logger};
    use rehab::sim::observe::{LogObserver, Progress, SafetyStats, StopFlag};
    use rehab::sim::scenario::Scenario;
    for file in [
        "spastic_circle_pid.toml",
        "articulated_spastic_circle.toml",
        "teaching_in_stable.toml",
        "moughamir_flexion_10cm.toml",
        "singularity_pass_wrist.toml",
        "teaching_then_replay.toml",
    ] {
        let path = format!("{}/scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap();
        let count = |duration: f64| {
            let sets = [
                "session.plant=\"model\"".to_string(),
                format!("session.duration_s={duration:.1}"),
                "disturbance.offset_n=400.0".to_string(),
                "disturbance.start_s=0.5".to_string(),
            ];
            let t = Scenario::apply_overrides(&text, &sets, &path).unwrap();
            let sc = Scenario::from_toml(&t, &path).unwrap();
            let mut s = rehab::sim::session::build(&sc).unwrap();
            let out = std::env::temp_dir().join(format!(
                "rehab-no-alloc-{}-{file}-{duration}.mcap",
                std::process::id()
            ));
            let mut log = LogObserver {
                logger: Logger::start(
                    LogOptions {
                        path: out.clone(),
                        compression: rehab::sim::log::Compression::Zstd,
                        chunk_size: 1 << 20,
                        urdf: rehab::sim::session::UR5_URDF.to_string(),
                        limits_json: String::new(),
                        scenario_toml: String::new(),
                        seed: 1,
                        path_points: Vec::new(),
                        static_frames: Vec::new(),
                        arm: true,
                        patient: true,
                        link: false,
                        markers: rehab::sim::log::PatientMarkers::Arm,
                    },
                    s.world.model().clone(),
                )
                .unwrap(),
                tf_every: 10,
                ok: true,
            };
            let mut stats = SafetyStats::default();
            let mut flag = StopFlag {
                flag: Arc::new(AtomicBool::new(false)),
                interrupted: false,
            };
            let mut calls = 0u64;
            let mut progress = |_: f64| calls += 1;
            let mut prog = Progress {
                progress: &mut progress,
            };
            let n = {
                let list: Vec<&mut dyn Observer> = vec![&mut flag, &mut stats, &mut prog, &mut log];
                let mut all = Observers(list);
                allocations(|| {
                    rehab::sim::engine::run(&mut s, &mut all).unwrap();
                })
            };
            assert!(stats.stopped_at_s.is_some(), "{file}: no stop");
            assert!(log.ok, "{file}: the log's queue refused a record");
            log.logger.finish("{}").unwrap();
            let _ = std::fs::remove_file(&out);
            n
        };
        let (short, long) = (count(1.0), count(3.0));
        assert_eq!(
            short, long,
            "{file}: {short} allocations over 1 s, {long} over 3 s"
        );
    }
}

/// The session loop on a UR over RTDE (the client, the command, the link's statistics and
/// the /ur/link records) allocates nothing per step either: the same count over 0.4 s and
/// 1.2 s of the case study against serve-ur's robot in lockstep (its thread's allocations
/// are its own).
#[test]
fn the_session_loop_on_a_ur_allocates_nothing_per_step() {
    use rehab::rtde::server::{Pacing, Server, ServerConfig};
    use rehab::sim::engine::{Observer, Observers};
    use rehab::sim::log::{LogOptions, Logger};
    use rehab::sim::observe::{LogObserver, SafetyStats};
    use rehab::sim::scenario::Scenario;
    use rehab::sim::serve_ur::{SimRobot, SimRobotCfg};
    let path = format!(
        "{}/scenarios/ur_teaching_in.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let count = |duration: f64| {
        let sets = [format!("session.duration_s={duration:.1}")];
        let t = Scenario::apply_overrides(&text, &sets, &path).unwrap();
        let mut sc = Scenario::from_toml(&t, &path).unwrap();
        let robot = SimRobot::new(&sc, SimRobotCfg::default()).unwrap();
        let mut server = Server::bind(
            "127.0.0.1:0",
            Box::new(robot),
            ServerConfig {
                pacing: Pacing::Lockstep,
                ..ServerConfig::default()
            },
        )
        .unwrap();
        sc.ur.as_mut().unwrap().port = server.port();
        let h = std::thread::spawn(move || server.serve_one().unwrap());
        let mut s = rehab::sim::session::build(&sc).unwrap();
        let out = std::env::temp_dir().join(format!(
            "rehab-no-alloc-ur-{}-{duration}.mcap",
            std::process::id()
        ));
        let mut log = LogObserver {
            logger: Logger::start(
                LogOptions {
                    path: out.clone(),
                    compression: rehab::sim::log::Compression::Zstd,
                    chunk_size: 1 << 20,
                    urdf: rehab::sim::session::UR5_URDF.to_string(),
                    limits_json: String::new(),
                    scenario_toml: String::new(),
                    seed: 1,
                    path_points: Vec::new(),
                    static_frames: Vec::new(),
                    arm: false,
                    patient: false,
                    link: true,
                    markers: rehab::sim::log::PatientMarkers::None,
                },
                s.world.model().clone(),
            )
            .unwrap(),
            tf_every: 10,
            ok: true,
        };
        let mut stats = SafetyStats::default();
        let n = {
            let list: Vec<&mut dyn Observer> = vec![&mut stats, &mut log];
            let mut all = Observers(list);
            allocations(|| {
                rehab::sim::engine::run(&mut s, &mut all).unwrap();
            })
        };
        assert!(log.ok);
        drop(s);
        h.join().unwrap();
        let stats = log.logger.finish("{}").unwrap();
        let _ = std::fs::remove_file(&out);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let cycles = (duration / 0.002).round() as u64;
        // every step's cycle but the first (the connection's package: no round trip yet)
        assert_eq!(stats.counts["/ur/link"], cycles - 1);
        n
    };
    let (short, long) = (count(0.4), count(1.2));
    assert_eq!(
        short, long,
        "{short} allocations over 0.4 s, {long} over 1.2 s"
    );
}
