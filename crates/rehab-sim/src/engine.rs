//! The one sampled-session loop. Every session kind (the therapy circle, teaching-in,
//! Moughamir's flexion, teach → replay, the singularity pass) is a [`Law`], a [`Load`] and a
//! builder; none has a loop of its own. One physics step (`shared/STYLE.md`, "one pipeline"):
//!
//! ```text
//! plant.sense → sensor.sample (ZOH at t_k) → law.sample → delay line (d samples)
//!             → inner servo (at dt) → supervisor (always last) → plant.apply → observers
//! ```
//!
//! - The timing is the [`SampleClock`] of `rehab-core` (ARCHITECTURE.md's convention, the
//!   one the analysis uses): the law is sampled every r physics steps, its setpoint held by
//!   the ZOH and released d samples late.
//! - The [`InnerServo`] turns the held setpoint into torque at the physics rate, resolving
//!   task motion with the singularity-robust law (never a plain J⁻¹).
//! - The [`Supervisor`] runs at the physics rate over the torque that reaches the world, in
//!   every phase of every session: joint torque and speed limits, the TCP speed limit of the
//!   mode, the workspace, the singularity distance, the sensor's range and the force limits.
//!   After a stop it holds (and brakes for category 1) until the session ends: later phases
//!   do not start.
//! - Observers (the MCAP log, the statistics, the progress bar, the stop flag) only watch.
//!
//! `run` allocates nothing per step (the counting-allocator test in `tests/no_alloc.rs`).

use nalgebra::{Matrix3, SVector, Vector3};
use rehab_core::control::clock::SampleClock;
use rehab_core::control::servo::{InnerServo, Setpoint};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::limiter::{LimiterConfig, SpeedLimiter};
use rehab_core::safety::supervisor::{
    EventKind, PlantStop, SafetyInput, SafetyOutput, SafetyState, Supervisor, SupervisorConfig,
};

use crate::error::SimError;
use crate::plant::{LinkSample, Plant, PlantFault};
use crate::sensor::{FtSample, FtSensor};

/// What the law sees at a sample t_k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time since the start of the phase [s].
    pub t_s: f64,
    /// Joint positions [rad].
    pub q: SVector<f64, 6>,
    /// Joint velocities [rad/s].
    pub qd: SVector<f64, 6>,
    /// The F/T sample, sensor frame [N].
    pub ft: FtSample,
    /// The same force in the base frame [N].
    pub force_base_n: Vector3<f64>,
    /// The patient's force estimated from it: the sensed force less the payload's weight,
    /// base frame [N].
    pub patient_force_est_n: Vector3<f64>,
    /// Handle position [m] and velocity [m/s], base frame.
    pub handle_m: Vector3<f64>,
    /// Handle velocity [m/s], base frame.
    pub handle_m_per_s: Vector3<f64>,
    /// The safety relaxer's deflection (handle relative to the sensor face), base frame [m].
    pub relaxer_deflection_m: Vector3<f64>,
    /// Rotation base_from_flange.
    pub flange_rotation: Matrix3<f64>,
    /// The supervisor's state after the last physics step.
    pub safety: SafetyState,
    /// The limiter scaled the command at the last physics step: the loop running is not the
    /// unlimited one the analysis describes.
    pub limited: bool,
    /// The loop's delay now [samples]: the scenario's d on a simulated plant; on a robot, d
    /// plus the link's measured round trip beyond one period, rounded up to whole samples
    /// ([`Plant::measured_extra_delay_s`]).
    pub delay_samples: usize,
}

/// What a law reports at a sample, for `/controller/state` (`docs/logging.md`): the
/// message's fields by name. A field the kind does not have stays NaN (never a 0 or a
/// neutral 1 that reads as a measurement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawReport {
    /// The mode name.
    pub mode: &'static str,
    /// The assistance trigger is on.
    pub triggered: bool,
    /// Force reference along the path [N].
    pub force_reference_n: f64,
    /// The patient's force along the path (or the axis, or the push) [N].
    pub patient_force_n: f64,
    /// The robot's force along the path [N].
    pub robot_force_n: f64,
    /// Their total [N].
    pub total_force_n: f64,
    /// Radial (or tracking) error [m].
    pub radial_error_m: f64,
    /// Out-of-plane error [m].
    pub out_of_plane_m: f64,
    /// Phase on the path, the leg, or the push's direction [rad].
    pub phase_rad: f64,
    /// Tangential (or commanded) speed [m/s].
    pub speed_m_per_s: f64,
    /// Moughamir's α index, or the circle's 1.
    pub alpha: f64,
    /// The guard's stability margin 1 − kp/kp_crit.
    pub margin: f64,
}

impl LawReport {
    /// A report with only the mode: no trigger, every field NaN; a law sets its own.
    #[must_use]
    pub const fn mode(mode: &'static str) -> Self {
        Self {
            mode,
            triggered: false,
            force_reference_n: f64::NAN,
            patient_force_n: f64::NAN,
            robot_force_n: f64::NAN,
            total_force_n: f64::NAN,
            radial_error_m: f64::NAN,
            out_of_plane_m: f64::NAN,
            phase_rad: f64::NAN,
            speed_m_per_s: f64::NAN,
            alpha: f64::NAN,
            margin: f64::NAN,
        }
    }

    /// The ten float fields in the message's order (force_reference, patient_force,
    /// robot_force, total_force, radial_error, out_of_plane_error, phase, tangential_speed,
    /// alpha, stability_margin).
    #[must_use]
    pub const fn fields(&self) -> [f64; 10] {
        [
            self.force_reference_n,
            self.patient_force_n,
            self.robot_force_n,
            self.total_force_n,
            self.radial_error_m,
            self.out_of_plane_m,
            self.phase_rad,
            self.speed_m_per_s,
            self.alpha,
            self.margin,
        ]
    }
}

/// Where a phase starts: the plant at q0 [rad] moving at q̇0 [rad/s] (at rest when a
/// session starts; as the last phase left it otherwise), g0 the gravity torque there [N·m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseStart {
    /// q0 [rad].
    pub q: SVector<f64, 6>,
    /// q̇0 [rad/s].
    pub qd: SVector<f64, 6>,
    /// g(q0) with the payload [N·m].
    pub gravity_nm: SVector<f64, 6>,
}

/// `Any` for every law, so a later phase's builder can read the law before it.
pub trait AsAny {
    /// The law as `Any`.
    fn as_any(&self) -> &dyn std::any::Any;
}

impl<T: std::any::Any> AsAny for T {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// A sampled law: called at every controller sample, it returns the setpoint the inner
/// servo holds until the next one. It never builds torques itself for another servo's
/// interface, and never overrides the supervisor.
pub trait Law: AsAny {
    /// The setpoint held before the first d samples are released (default: the gravity
    /// torque, the arm held where it is).
    fn initial(&mut self, start: &PhaseStart) -> Setpoint {
        Setpoint::Torque(start.gravity_nm)
    }
    /// One sample.
    fn sample(&mut self, m: &Measurement) -> Setpoint;
    /// What the last sample reported.
    fn report(&self) -> LawReport;
    /// The current path point [m] (for a workspace sphere around the path).
    fn path_point(&self) -> Vector3<f64>;
    /// A point for the patient to aim at (Moughamir's subject pushes toward the next point).
    fn aim(&self) -> Option<Vector3<f64>> {
        None
    }
    /// The law has finished its task (the session's phase ends).
    fn done(&self) -> bool {
        false
    }
    /// The phase's own duration [s], when the law knows it better than the phase (a replay
    /// of a path taught a moment ago).
    fn duration_s(&self) -> Option<f64> {
        None
    }
    /// The supervisor's limits for the phase, from the phase's (the replay adds the taught
    /// thresholds).
    fn safety(&self, phase: SupervisorConfig) -> SupervisorConfig {
        phase
    }
    /// New limits for the supervisor from this sample on (`None`: unchanged). The replay
    /// arms its taught thresholds here once its lead-in is over.
    fn safety_update(&mut self, phase: &SupervisorConfig) -> Option<SupervisorConfig> {
        let _ = phase;
        None
    }
}

/// The articulated arm's state at a step (shoulder, elbow).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSample {
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub qd: [f64; 2],
    /// The patient's joint torques [N·m].
    pub tau: [f64; 2],
    /// Shoulder, elbow and wrist centres [m], base frame (the log's `/patient/markers`).
    pub joints_m: [[f64; 3]; 3],
}

/// What a load sees at a physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadInput {
    /// Time since the start of the phase [s].
    pub t_s: f64,
    /// Handle position [m], base frame.
    pub handle_m: Vector3<f64>,
    /// Handle velocity [m/s], base frame.
    pub handle_m_per_s: Vector3<f64>,
    /// The law's aim ([`Law::aim`]).
    pub aim: Option<Vector3<f64>>,
}

/// A patient (or therapist) acting on the handle: force profiles, the therapist's steps and
/// ramps, the articulated arm in the cuff.
pub trait Load: Send {
    /// The force on the handle, base frame [N].
    fn force(&mut self, at: &LoadInput) -> Vector3<f64>;
    /// The articulated arm's state, if there is one.
    fn arm(&self) -> Option<ArmSample> {
        None
    }
    /// The largest stretch-reflex torque so far [N·m], if there is an arm.
    fn reflex_peak_nm(&self) -> Option<f64> {
        None
    }
}

/// The F/T sensor between the compliance and the law.
#[derive(Debug, Clone)]
pub enum Sensor {
    /// The model: bias, noise, saturation, dropouts ([`FtSensor`]).
    Model(FtSensor),
    /// The compliance's force exactly, a fresh sample every period.
    Ideal {
        /// Samples so far.
        seq: u64,
    },
}

impl Sensor {
    fn sample(&mut self, f: &Vector3<f64>) -> FtSample {
        match self {
            Self::Model(s) => s.sample(f),
            Self::Ideal { seq } => {
                *seq += 1;
                FtSample {
                    force_n: *f,
                    seq: *seq,
                    stale: false,
                    saturated: false,
                }
            }
        }
    }
}

/// A later phase's law, built from the previous phase's law and the configuration reached.
pub type LawAfter = Box<dyn FnOnce(&dyn Law, &SVector<f64, 6>) -> Result<Box<dyn Law>, SimError>>;

/// Where a phase's law comes from.
pub enum LawSource {
    /// Built with the session.
    Ready(Box<dyn Law>),
    /// Built when the phase starts.
    After(LawAfter),
    /// Taken by the running phase (never seen outside `run`).
    Taken,
}

/// One phase of a session (teach → replay is two).
pub struct Phase {
    /// Its name (`teaching-in`, `replay`, …).
    pub name: &'static str,
    /// Longest duration [s] (the law may finish earlier).
    pub duration_s: f64,
    /// The law.
    pub law: LawSource,
    /// Who acts on the handle.
    pub load: Box<dyn Load>,
    /// The supervisor's limits for this phase (its `dt_s` is the physics step).
    pub safety: SupervisorConfig,
}

/// Everything one session needs; built by a kind's builder, run by [`run`].
pub struct Session {
    /// The plant: the Rapier world or the model plant, behind one interface.
    pub world: Box<dyn Plant>,
    /// The sample clock.
    pub clock: SampleClock,
    /// The sensor.
    pub sensor: Sensor,
    /// The inner servo (its model's tip is the flange).
    pub servo: InnerServo,
    /// The supervisor's model (its tip is the TCP the limits refer to: the flange).
    pub tcp_model: Model<6>,
    /// The inertia the supervisor's hold drives: the arm's rigid part, without the payload
    /// that hangs on a spring.
    pub hold_model: Model<6>,
    /// Payload below the sensor [kg] (its weight is not the patient's force).
    pub payload_kg: f64,
    /// The force resting on the handle from the start, base frame [N]: the weight of an arm
    /// strapped into the orthosis ([`crate::plant::OrthosisParams::resting_n`], which the
    /// plant's handle starts at rest under). The sensor's tare takes it off the laws'
    /// readings, as a clinic zeroes the sensor with the arm in place; the supervisor's
    /// readings get it back (its contact and cross-checks see the whole force).
    pub resting_n: Vector3<f64>,
    /// The phases, in order.
    pub phases: Vec<Phase>,
}

/// One sample as observers see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRecord {
    /// The F/T sample, sensor frame [N].
    pub ft_sensor_n: Vector3<f64>,
    /// The inner servo's torque command at this step [N·m] (before the supervisor).
    pub command_nm: SVector<f64, 6>,
    /// The law's report.
    pub law: LawReport,
}

/// One physics step as observers see it.
pub struct StepRecord<'a> {
    /// Global physics step.
    pub k: u64,
    /// Session time [s].
    pub t_s: f64,
    /// Session time [ns] (monotonic in k).
    pub t_ns: u64,
    /// Phase index.
    pub phase: usize,
    /// Fraction of the planned session done (0–1).
    pub progress: f64,
    /// Joint positions [rad].
    pub q: SVector<f64, 6>,
    /// Joint velocities [rad/s].
    pub qd: SVector<f64, 6>,
    /// The torque that reached the world [N·m].
    pub tau_nm: SVector<f64, 6>,
    /// The load's force on the handle, base frame [N].
    pub load_n: Vector3<f64>,
    /// The articulated arm, if any.
    pub arm: Option<ArmSample>,
    /// At a controller sample: what it sampled and commanded.
    pub sample: Option<SampleRecord>,
    /// The supervisor's output at this step.
    pub safety: SafetyOutput,
    /// The limiter scaled the command at this step (before the supervisor).
    pub limited: bool,
    /// The supervisor (its events; the last `safety.new_events` are new at this step).
    pub supervisor: &'a Supervisor,
    /// A robot's link at this step (None on a simulated plant).
    pub link: Option<LinkSample>,
}

/// Watches the loop; never changes a command.
pub trait Observer {
    /// One physics step; false ends the session (Ctrl-C, a log that cannot be written).
    fn step(&mut self, r: &StepRecord<'_>) -> bool;
}

/// Several observers, each told every step, in order.
pub struct Observers<'a>(pub Vec<&'a mut dyn Observer>);

impl Observer for Observers<'_> {
    fn step(&mut self, r: &StepRecord<'_>) -> bool {
        let mut go = true;
        for o in &mut self.0 {
            go &= o.step(r);
        }
        go
    }
}

/// What a run ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Physics steps run.
    pub steps: u64,
    /// Simulated time [s].
    pub simulated_s: f64,
    /// An observer ended the session early.
    pub interrupted: bool,
    /// Phases started.
    pub phases_started: usize,
    /// Supervisor events.
    pub safety_events: usize,
    /// The final supervisor state.
    pub safety_state: SafetyState,
    /// The offset the sensor's tare took off every sample, sensor frame [N] (None: the
    /// ideal sensor, nothing to tare).
    pub tare_n: Option<Vector3<f64>>,
}

/// Run `session` to its end (every phase, unless a stop or an observer ends it), telling
/// `observer` every step. The laws stay in the session afterwards, for their summaries.
///
/// # Errors
/// A later phase's builder failing, or a supervisor configuration refused.
pub fn run(session: &mut Session, observer: &mut dyn Observer) -> Result<Outcome, SimError> {
    let mut lp = Loop::new(session)?;
    lp.resting_n = session.resting_n;
    // tare the sensor at rest before the patient's force, the payload's weight known; the
    // resting arm is in the tare, so the laws read the patient's own force
    let tare_n = match &mut session.sensor {
        Sensor::Model(s) => {
            let r = session.world.flange_rotation();
            let expected = r.transpose() * (lp.g * session.payload_kg);
            Some(s.tare(&session.world.sensor_force_in_sensor(), &expected))
        }
        Sensor::Ideal { .. } => None,
    };
    let mut started = 0usize;
    let mut prev: Option<Box<dyn Law>> = None;
    let mut end = PhaseEnd::Done;
    for pi in 0..session.phases.len() {
        if lp.sup.state() != SafetyState::Normal || end != PhaseEnd::Done {
            break;
        }
        let mut law = take_law(session, pi, &mut prev)?;
        started += 1;
        end = lp.run_phase(session, pi, law.as_mut(), observer)?;
        prev = Some(law);
    }
    if let Some(p) = prev {
        if let Some(i) = (0..session.phases.len())
            .rev()
            .find(|i| matches!(session.phases[*i].law, LawSource::Taken))
        {
            session.phases[i].law = LawSource::Ready(p);
        }
    }
    Ok(Outcome {
        steps: lp.k,
        simulated_s: lp.clock.time_s(lp.k),
        interrupted: end == PhaseEnd::Interrupted,
        phases_started: started,
        safety_events: lp.sup.event_count(),
        safety_state: lp.sup.state(),
        tare_n,
    })
}

/// How a phase ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PhaseEnd {
    /// Its time was up, its law done, or a stop came to rest.
    Done,
    /// An observer ended the session.
    Interrupted,
    /// The robot's link was lost: nothing more comes in.
    LinkLost,
}

/// Phase `pi`'s law: ready, or built from the one before (which goes back to its phase).
fn take_law(
    session: &mut Session,
    pi: usize,
    prev: &mut Option<Box<dyn Law>>,
) -> Result<Box<dyn Law>, SimError> {
    let (q0, _) = session.world.joint_state();
    let law = match std::mem::replace(&mut session.phases[pi].law, LawSource::Taken) {
        LawSource::Ready(l) => l,
        LawSource::After(f) => match prev.as_deref() {
            Some(p) => f(p, &q0)?,
            None => return Err(SimError::World("a later phase with no phase before it")),
        },
        LawSource::Taken => return Err(SimError::World("a phase run twice")),
    };
    if let Some(p) = prev.take() {
        session.phases[pi - 1].law = LawSource::Ready(p);
    }
    Ok(law)
}

/// The loop's own state across phases: the clock, the supervisor and the limiter (always
/// last before the plant), the model that holds the arm at rest, the global step.
struct Loop {
    clock: SampleClock,
    sup: Supervisor,
    limiter: SpeedLimiter,
    held_model: Model<6>,
    data: Data<6>,
    g: Vector3<f64>,
    /// The force resting on the handle at the tare, base frame [N] ([`Session::resting_n`]).
    resting_n: Vector3<f64>,
    k: u64,
    planned: f64,
}

/// What one controller sample hands the rest of the step.
struct Sampled {
    /// The law's command, fresh or held.
    command: Setpoint,
    /// The F/T sample, sensor frame [N].
    ft_sensor_n: Vector3<f64>,
}

/// The sensor's reading the supervisor checks until the next sample.
#[derive(Clone, Copy)]
struct Reading {
    wrench: SVector<f64, 6>,
    seq: u64,
    saturated: bool,
}

impl Loop {
    fn new(session: &Session) -> Result<Self, SimError> {
        let clock = session.clock;
        let Some(first) = session.phases.first() else {
            return Err(SimError::World("a session needs at least one phase"));
        };
        let first_cfg = at_physics_rate(&first.safety, &clock);
        let mut sup = Supervisor::new(session.tcp_model.clone(), first_cfg)?;
        sup.set_hold_inertia(session.hold_model.clone());
        sup.set_flange_model(session.hold_model.clone());
        let limiter = SpeedLimiter::new(
            session.hold_model.clone(),
            LimiterConfig::for_supervisor(&first_cfg),
        )?;
        // gravity with the payload carried (the supervisor's model): what holds the arm at
        // rest before the first command
        let held_model = session.tcp_model.clone();
        let data = Data::new(&held_model);
        let g = held_model.gravity_m_per_s2;
        Ok(Self {
            clock,
            sup,
            limiter,
            data,
            g,
            held_model,
            k: 0,
            resting_n: Vector3::zeros(),
            planned: session.phases.iter().map(|p| p.duration_s).sum(),
        })
    }

    /// The supervisor's and the limiter's limits from `cfg` (at the controller's rate).
    fn reconfigure(&mut self, cfg: &SupervisorConfig) -> Result<SupervisorConfig, SimError> {
        let c = at_physics_rate(cfg, &self.clock);
        self.sup.reconfigure(c)?;
        self.limiter
            .reconfigure(LimiterConfig::for_supervisor(&c))?;
        Ok(c)
    }

    /// Phase `pi` under `law`, step by step, until its time is up (and a stop in progress
    /// has come to rest), its law is done, or the session ends.
    fn run_phase(
        &mut self,
        session: &mut Session,
        pi: usize,
        law: &mut dyn Law,
        observer: &mut dyn Observer,
    ) -> Result<PhaseEnd, SimError> {
        let clock = self.clock;
        let (q0, qd0) = session.world.joint_state();
        let phase_safety = session.phases[pi].safety;
        let cfg = self.reconfigure(&law.safety(phase_safety))?;
        let phase_duration = session.phases[pi].duration_s;
        let duration = law
            .duration_s()
            .map_or(phase_duration, |d| d.min(phase_duration));
        self.planned += duration - phase_duration;
        let mut g0 = self.held_model.gravity(&mut self.data, &q0);
        if self.resting_n != Vector3::zeros() {
            // and the force resting on the handle, held where it acts
            let j = *self.held_model.jacobian(&mut self.data, &q0);
            let lever = session.world.handle_state().0 - self.data.tip_pos;
            let (f, m) = (self.resting_n, lever.cross(&self.resting_n));
            g0 -= j.transpose() * SVector::<f64, 6>::from([f.x, f.y, f.z, m.x, m.y, m.z]);
        }
        // c_{−d} … c_{−1}: what the plant sees before the first d samples are released
        let initial = law.initial(&PhaseStart {
            q: q0,
            qd: qd0,
            gravity_nm: g0,
        });
        // on a robot the link is part of the d samples (one period of them)
        let mut delay = clock.linked_delay(initial, session.world.transport_delay_steps())?;
        // the law's last command: a dropped or stale sample holds it (the law is not run on
        // a sample that is not fresh)
        let mut last_cmd = initial;
        let mut was_limited = false;
        // before the first sample: the sensor's reading at rest
        let mut reading = Reading {
            wrench: SVector::zeros(),
            seq: 0,
            saturated: false,
        };
        let n = clock.steps_for(duration).unwrap_or(1);
        // a stop still in progress when the phase's time is up runs on until the arm is at
        // rest, at most the stopping time limit and as long again (the log then shows the
        // whole stop: it comes to rest, or the brakes take it at the limit)
        let overtime = clock.steps_for(2.0 * cfg.max_stopping_time_s).unwrap_or(1);
        let mut j = 0;
        while j < n || (self.sup.stop_in_progress() && j < n + overtime) {
            let fault = session.world.fault();
            let sampled = if clock.is_sample(j) {
                let s = self.sample(session, law, j, &mut last_cmd, was_limited, &mut reading);
                if let Some(c) = law.safety_update(&phase_safety) {
                    self.reconfigure(&c)?;
                }
                Some(s)
            } else {
                None
            };
            let held = delay.step(j, sampled.as_ref().map(|s| s.command));
            let (ok, limited) = self.apply(
                session, pi, law, j, &held, fault, sampled, reading, observer,
            );
            was_limited = limited;
            if !ok {
                return Ok(PhaseEnd::Interrupted);
            }
            // a lost link ends the session once its event is out: nothing more comes in,
            // and the robot's watchdog stops the arm
            if matches!(fault, Some(PlantFault::LinkLost(_))) {
                return Ok(PhaseEnd::LinkLost);
            }
            session.world.step();
            self.k += 1;
            j += 1;
            // a robot's fault ends the session once its stop is over (the arm at rest)
            if (law.done() || fault.is_some()) && !self.sup.stop_in_progress() {
                break;
            }
        }
        Ok(PhaseEnd::Done)
    }

    /// A controller sample at phase step `j`: the sensor read, the measurement built, the
    /// law run on a fresh sample (a stale one holds its last command), the reading the
    /// supervisor checks until the next.
    fn sample(
        &mut self,
        session: &mut Session,
        law: &mut dyn Law,
        j: u64,
        last_cmd: &mut Setpoint,
        was_limited: bool,
        reading: &mut Reading,
    ) -> Sampled {
        let (q, qd) = session.world.joint_state();
        let ft = session
            .sensor
            .sample(&session.world.sensor_force_in_sensor());
        let r = session.world.flange_rotation();
        let f_base = r * ft.force_n;
        let est = f_base - self.g * session.payload_kg;
        let (hp, hv) = session.world.handle_state();
        let m = Measurement {
            t_s: self.clock.time_s(j),
            q,
            qd,
            ft,
            force_base_n: f_base,
            patient_force_est_n: est,
            handle_m: hp,
            handle_m_per_s: hv,
            relaxer_deflection_m: session.world.relaxer_deflection(),
            flange_rotation: r,
            safety: self.sup.state(),
            limited: was_limited,
            delay_samples: self.clock.delay_samples()
                + extra_samples(session.world.measured_extra_delay_s(), self.clock.tau_s()),
        };
        if !ft.stale || j == 0 {
            *last_cmd = law.sample(&m);
        }
        let whole = est + self.resting_n;
        *reading = Reading {
            wrench: SVector::from([whole.x, whole.y, whole.z, 0.0, 0.0, 0.0]),
            seq: ft.seq,
            saturated: ft.saturated,
        };
        Sampled {
            command: *last_cmd,
            ft_sensor_n: ft.force_n,
        }
    }

    /// One physics step's command to the plant: the inner servo on the delayed setpoint
    /// `held`, the limiter, the supervisor last; the load on the handle; the observers
    /// told. Returns whether the observers go on, and whether the limiter shaped the
    /// command.
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &mut self,
        session: &mut Session,
        pi: usize,
        law: &mut dyn Law,
        j: u64,
        held: &Setpoint,
        fault: Option<PlantFault>,
        sampled: Option<Sampled>,
        reading: Reading,
        observer: &mut dyn Observer,
    ) -> (bool, bool) {
        let clock = self.clock;
        let t_phase = clock.time_s(j);
        // the session clock: the plant's own (a robot's timestamp) where it has one
        let (t_now, t_ns) = match session.world.time_s() {
            Some(t) => (t, seconds_to_ns(t)),
            None => (clock.time_s(self.k), clock.time_ns(self.k)),
        };
        let (q, qd) = session.world.joint_state();
        let payload = session.world.payload_wrench_on_flange();
        let rigid_wrench = session.world.rigid_part_wrench();
        let so = session.servo.torque(held, &q, &qd, &payload);
        // limiting before stopping: only while the supervisor lets commands through
        let lim = if self.sup.state() == SafetyState::Normal {
            self.limiter.limit(
                &q,
                &qd,
                &so.tau_nm,
                &rigid_wrench,
                reading.wrench.fixed_rows::<3>(0).norm(),
            )
        } else {
            rehab_core::safety::limiter::Limited {
                tau_nm: so.tau_nm,
                active: false,
                tcp_speed_m_per_s: f64::NAN,
            }
        };
        let out = self.sup.step(&SafetyInput {
            path_point_m: law.path_point(),
            sensor_saturated: reading.saturated,
            singularity_measure: so.gamma,
            flange_wrench: Some(rigid_wrench),
            plant_fault: fault.map(plant_stop),
            ..SafetyInput::nominal(t_now, q, qd, lim.tau_nm, reading.wrench, reading.seq)
        });
        session.world.set_brakes(out.brake);
        session.world.set_joint_torques(&out.tau_nm);
        // on a real robot the patient is real: the load model is not applied, and its
        // force is not reported as the patient's
        let phase = &mut session.phases[pi];
        let f_load = if session.world.applies_patient_force() {
            let (hp, hv) = session.world.handle_state();
            let f = phase.load.force(&LoadInput {
                t_s: t_phase,
                handle_m: hp,
                handle_m_per_s: hv,
                aim: law.aim(),
            });
            session.world.set_patient_force(&f);
            f
        } else {
            Vector3::repeat(f64::NAN)
        };
        let rec = StepRecord {
            k: self.k,
            t_s: t_now,
            t_ns,
            phase: pi,
            progress: if self.planned > 0.0 {
                (clock.time_s(self.k) / self.planned).min(1.0)
            } else {
                1.0
            },
            q,
            qd,
            tau_nm: out.tau_nm,
            load_n: f_load,
            arm: if session.world.applies_patient_force() {
                phase.load.arm()
            } else {
                None
            },
            sample: sampled.map(|s| SampleRecord {
                ft_sensor_n: s.ft_sensor_n,
                command_nm: so.tau_nm,
                law: law.report(),
            }),
            safety: out,
            limited: lim.active,
            supervisor: &self.sup,
            link: session.world.link_sample(),
        };
        (observer.step(&rec), lim.active)
    }
}

/// [s] → [ns], rounded (negative and non-finite times are 0).
fn seconds_to_ns(t: f64) -> u64 {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

/// A delay [s] in whole samples of τ, rounded up (a few ns below a whole sample count as
/// that sample).
fn extra_samples(extra_s: f64, tau_s: f64) -> usize {
    if extra_s > 0.0 && extra_s.is_finite() {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let n = (extra_s / tau_s - 1e-9).ceil().max(0.0) as usize;
        n
    } else {
        0
    }
}

/// A plant's fault as the supervisor's stop.
fn plant_stop(f: PlantFault) -> PlantStop {
    let (value, limit) = f.value_and_limit();
    PlantStop {
        kind: if matches!(f, PlantFault::LinkLost(_) | PlantFault::LinkGap(_)) {
            EventKind::RobotLink
        } else {
            EventKind::RobotState
        },
        reason: f.reason(),
        value,
        limit,
    }
}

/// The supervisor runs at the physics rate: its period is dt, and a sample is stale after
/// `stale_periods` controller periods (r physics steps each).
fn at_physics_rate(c: &SupervisorConfig, clock: &SampleClock) -> SupervisorConfig {
    let r = u32::try_from(clock.steps_per_sample()).unwrap_or(u32::MAX);
    SupervisorConfig {
        dt_s: clock.dt_s(),
        stale_periods: c.stale_periods.max(1).saturating_mul(r),
        ..*c
    }
}

impl Session {
    /// The laws of the phases that ran, in order.
    pub fn laws(&self) -> impl Iterator<Item = &dyn Law> {
        self.phases.iter().filter_map(|p| match &p.law {
            LawSource::Ready(l) => Some(l.as_ref()),
            _ => None,
        })
    }
}
