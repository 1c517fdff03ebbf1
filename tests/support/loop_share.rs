//! The session loop's own share of a physics step, without Rapier: the kind's law at a
//! sample, the inner servo on its setpoint, the supervisor over the torque, the load and the
//! statistics observer, on a session built from a scenario and a state held near its start.
//! One implementation for `tests/no_alloc.rs` (it allocates nothing) and `benches/session.rs`
//! (what it costs).
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::{Matrix3, SVector, Vector3};
use rehab::core::control::servo::Setpoint;
use rehab::core::safety::supervisor::{SafetyInput, SafetyState, Supervisor};
use rehab::sim::engine::{LawSource, LoadInput, Measurement, Observer, Session, StepRecord};
use rehab::sim::observe::SafetyStats;
use rehab::sim::scenario::Scenario;
use rehab::sim::sensor::FtSample;

/// A session, its supervisor and the state the steps perturb.
pub struct LoopShare {
    session: Session,
    sup: Supervisor,
    stats: SafetyStats,
    q0: SVector<f64, 6>,
    handle: (Vector3<f64>, Vector3<f64>),
    rotation: Matrix3<f64>,
    payload_n: Vector3<f64>,
    payload_wrench: SVector<f64, 6>,
    held: Setpoint,
    k: u64,
}

impl LoopShare {
    /// Built (allocating) from a scenario.
    pub fn new(sc: &Scenario) -> Self {
        let session = rehab::sim::session::build(sc).unwrap();
        let sup = Supervisor::new(session.tcp_model.clone(), session.phases[0].safety).unwrap();
        let (q0, _) = session.world.joint_state();
        Self {
            handle: session.world.handle_state(),
            rotation: session.world.flange_rotation(),
            payload_n: session.world.payload_force_on_flange(),
            payload_wrench: session.world.payload_wrench_on_flange(),
            session,
            sup,
            stats: SafetyStats::default(),
            q0,
            held: Setpoint::Torque(SVector::zeros()),
            k: 0,
        }
    }

    /// The supervisor's state.
    pub fn state(&self) -> SafetyState {
        self.sup.state()
    }

    /// One physics step at 1 ms: the law sampled every `every` steps, the patient's force
    /// `wrench_x_n` along base x as the sensed wrench. Returns the torque on joint 1 [N·m].
    pub fn step(&mut self, every: u64, wrench_x_n: f64) -> f64 {
        let k = self.k;
        self.k += 1;
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * 1e-3;
        let mut q = self.q0;
        q[4] += 0.05 * (t * 3.0).sin();
        let qd = SVector::repeat(0.2 * (t * 2.0).cos());
        let (hp, hv) = self.handle;
        let f = self.payload_n;
        let phase = &mut self.session.phases[0];
        let LawSource::Ready(law) = &mut phase.law else {
            return 0.0;
        };
        if k % every.max(1) == 0 {
            self.held = law.sample(&Measurement {
                t_s: t,
                q,
                qd,
                ft: FtSample {
                    force_n: self.rotation.transpose() * f,
                    seq: k,
                    stale: false,
                    saturated: false,
                },
                force_base_n: f,
                patient_force_est_n: Vector3::new(2.0 * (t * 5.0).sin(), 0.0, 0.0),
                handle_m: hp,
                handle_m_per_s: hv,
                relaxer_deflection_m: Vector3::zeros(),
                flange_rotation: self.rotation,
                safety: self.sup.state(),
                limited: false,
            });
        }
        let so = self
            .session
            .servo
            .torque(&self.held, &q, &qd, &self.payload_wrench);
        let wrench = SVector::from([wrench_x_n, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let out = self.sup.step(&SafetyInput {
            path_point_m: law.path_point(),
            singularity_measure: so.gamma,
            ..SafetyInput::nominal(t, q, qd, so.tau_nm, wrench, k / every.max(1))
        });
        let load = phase.load.force(&LoadInput {
            t_s: t,
            handle_m: hp,
            handle_m_per_s: hv,
            aim: law.aim(),
        });
        self.stats.step(&StepRecord {
            k,
            t_s: t,
            t_ns: k * 1_000_000,
            phase: 0,
            progress: 0.5,
            q,
            qd,
            tau_nm: out.tau_nm,
            load_n: load,
            arm: phase.load.arm(),
            sample: None,
            safety: out,
            limited: false,
            supervisor: &self.sup,
        });
        out.tau_nm[0] + load.x
    }
}
