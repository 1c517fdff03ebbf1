//! What every session kind shares: the Rapier world at the start pose, the sample clock, the
//! F/T sensor, the inner servo and the supervisor's limits, from the scenario.

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};
use rehab_core::control::clock::SampleClock;
use rehab_core::control::servo::{InnerServo, ServoConfig};
use rehab_core::control::settings::TeachReplaySettings;
use rehab_core::robot::ur5::{inverse_kinematics_nearest, UR5_DH};
use rehab_core::robot::{BeyondTip, Data, Model};
use rehab_core::safety::supervisor::SupervisorConfig;

pub use crate::limits::KindLimits;

use crate::engine::{Phase, Sensor, Session};
use crate::error::SimError;
use crate::plant::ur::{RelaxerModel, UrLink, UrPlant};
use crate::plant::ModelPlant;
use crate::plant::{
    orthosis_parts, with_parts_on_wrist, Integrator, OrthosisParams, Plant, PlantKind, Ur5World,
    UR5_URDF,
};
use crate::sensor::FtSensor;
use crate::setup::{SafetyCfg, SensorCfg, Setup};

/// The embedded URDF's chain base_link → `tip`, parsed once per process (a session builds
/// several models; parsing the XML was 7 % of a model-plant session).
fn embedded(
    cell: &'static std::sync::OnceLock<Model<6>>,
    tip: &str,
    beyond: BeyondTip,
) -> Result<Model<6>, SimError> {
    if let Some(m) = cell.get() {
        return Ok(m.clone());
    }
    let m = Model::<6>::from_urdf_str_with(UR5_URDF, "base_link", tip, beyond)?;
    Ok(cell.get_or_init(|| m).clone())
}

/// The bare arm (base_link → tool0, without the sensor and the orthosis, which the plants
/// model as bodies of their own), the plant's and the servo's.
///
/// # Errors
/// [`SimError::Urdf`] (never, for the embedded URDF).
pub fn arm_model() -> Result<Model<6>, SimError> {
    static ARM: std::sync::OnceLock<Model<6>> = std::sync::OnceLock::new();
    embedded(&ARM, "tool0", BeyondTip::Excluded)
}

/// The model with the orthosis frame as tip: the TCP the limits and the therapy laws use.
///
/// # Errors
/// [`SimError::Urdf`] (never, for the embedded URDF).
pub fn tcp_model() -> Result<Model<6>, SimError> {
    static TCP: std::sync::OnceLock<Model<6>> = std::sync::OnceLock::new();
    embedded(&TCP, "orthosis", BeyondTip::Payload)
}

/// The supervisor's model: the bare arm with the world's payload (sensor body and handle)
/// carried rigidly by wrist 3 at their rest positions, so the hold's gains (accelerations
/// scaled by the mass matrix) match the joint inertias the world has. A model with the
/// URDF's case-study orthosis on a light cuff would overstate the wrist's inertia and make
/// the hold too stiff for the real joint (a period-2 oscillation of wrist 3); one without
/// the payload would understate it (an undamped handle then rocks the arm).
///
/// # Errors
/// [`SimError::Urdf`] or a refused model (never, for the embedded URDF).
pub fn supervisor_model(orth: &OrthosisParams) -> Result<Model<6>, SimError> {
    with_parts_on_wrist(&arm_model()?, &orthosis_parts(orth, orth.m2_kg))
}

/// The inertia the supervisor's hold drives: the arm with what is rigidly fixed to it (the
/// welded sensor, the handle's rotational inertia on wrist 3), not the handle's mass, which
/// hangs on the relaxer (with the compliant multibody orthosis the sensor body rides on a
/// stiff s1, 3.7 MN/m by default, whose 560 Hz is past the physics step's Nyquist rate: it
/// counts as welded) (`Supervisor::set_hold_inertia`; `rehab_sim::hold` analyses the
/// loop).
///
/// # Errors
/// [`SimError::Urdf`] or a refused model (never, for the embedded URDF).
pub fn hold_model(orth: &OrthosisParams) -> Result<Model<6>, SimError> {
    with_parts_on_wrist(&arm_model()?, &orthosis_parts(orth, 0.0))
}

/// The flange pointing down (tool z along −z of the base), the teaching-in and flexion pose.
#[must_use]
pub fn flange_down() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
}

/// The configuration nearest `seed` that puts the flange at (`rot`, `p`).
///
/// # Errors
/// [`SimError::Unreachable`] naming `what`.
pub fn ik(
    rot: &Matrix3<f64>,
    p: &Vector3<f64>,
    seed: &SVector<f64, 6>,
    what: &'static str,
) -> Result<SVector<f64, 6>, SimError> {
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(rot);
    t[(0, 3)] = p.x;
    t[(1, 3)] = p.y;
    t[(2, 3)] = p.z;
    inverse_kinematics_nearest(&UR5_DH, &t, seed).map_err(|_| SimError::Unreachable { what })
}

/// The supervisor's limits for `sc`: see [`safety_with`].
///
/// # Errors
/// A `[safety]` refused ([`crate::limits::resolve`]).
pub fn safety(
    sc: &Setup,
    kind: KindLimits,
    start_tcp_m: &Vector3<f64>,
) -> Result<SupervisorConfig, SimError> {
    safety_with(
        &sc.safety,
        kind,
        sc.sensor.range_n,
        sc.session.dt_s,
        start_tcp_m,
    )
}

/// The supervisor's limits: the one set of [`crate::limits`] (the patient default, the
/// kind's tightening `kind`, then `s`), the sensor's range [N], the workspace sphere about
/// `start_tcp_m`.
///
/// # Errors
/// A `[safety]` refused ([`crate::limits::resolve`]).
pub fn safety_with(
    s: &SafetyCfg,
    kind: KindLimits,
    sensor_range_n: f64,
    dt_s: f64,
    start_tcp_m: &Vector3<f64>,
) -> Result<SupervisorConfig, SimError> {
    let l = crate::limits::resolve(s, kind).map_err(SimError::Scenario)?;
    Ok(l.supervisor(dt_s, sensor_range_n, start_tcp_m))
}

/// The orthosis of the scenario on top of `base` (sensor mass, heights and d1 from it).
#[must_use]
pub fn orthosis(sc: &Setup, base: OrthosisParams) -> OrthosisParams {
    OrthosisParams {
        s1_n_per_m: sc.orthosis.s1_n_per_m,
        s2_n_per_m: sc.orthosis.s2_n_per_m,
        m2_kg: sc.orthosis.m2_kg,
        d2_n_s_per_m: sc.orthosis.d2_n_s_per_m,
        model: sc.orthosis.model,
        ..base
    }
}

/// The position of the supervisor's TCP (the flange, tool0) at q [m].
///
/// # Errors
/// [`SimError::Urdf`] (never, for the embedded URDF).
pub fn tcp_at(q: &SVector<f64, 6>) -> Result<Vector3<f64>, SimError> {
    let m = arm_model()?;
    let mut d = Data::new(&m);
    Ok(m.tip_pose(&mut d, q).translation.vector)
}

/// The plant-side settings of a session: clock, world, sensor and servo.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSpec {
    /// Physics step [s].
    pub dt_s: f64,
    /// Controller period [s].
    pub tau_s: f64,
    /// Delay [samples].
    pub delay_samples: usize,
    /// Rapier solver iterations per step.
    pub substeps: usize,
    /// Viscous damping of every arm joint [N·m·s/rad].
    pub joint_damping_nm_s_per_rad: f64,
    /// The F/T sensor model and its seed (`None`: the compliance's force exactly).
    pub sensor: Option<(SensorCfg, u64)>,
    /// The inner position servo's bandwidth [rad/s].
    pub servo_omega_rad_per_s: f64,
    /// Which plant.
    pub plant: PlantKind,
    /// The model plant's integrator (Rapier: semi-implicit Euler only).
    pub integrator: Integrator,
    /// The robot's link (`session.plant = "ur"`).
    pub ur: Option<UrLink>,
}

impl PlantSpec {
    /// The scenario's.
    #[must_use]
    pub fn of(sc: &Setup) -> Self {
        let s = &sc.session;
        Self {
            dt_s: s.dt_s,
            tau_s: s.tau_s,
            delay_samples: s.delay_samples,
            substeps: s.substeps,
            joint_damping_nm_s_per_rad: s.joint_damping_nm_s_per_rad,
            sensor: Some((sc.sensor, s.seed)),
            plant: s.plant,
            integrator: s.integrator,
            ur: sc.ur.as_ref().map(crate::setup::UrCfg::link),
            // the replay's servo sets its own ([`super::replay`])
            servo_omega_rad_per_s: TeachReplaySettings::default().servo_omega_rad_per_s,
        }
    }
}

/// The session at `q0` with the payload `orth` and the phases: the world, the clock, the
/// sensor, the servo.
///
/// # Errors
/// A clock, servo or world refused.
pub fn session(
    spec: &PlantSpec,
    q0: &SVector<f64, 6>,
    orth: OrthosisParams,
    phases: Vec<Phase>,
) -> Result<Session, SimError> {
    let arm = arm_model()?;
    let world: Box<dyn Plant> = match spec.plant {
        PlantKind::Rapier => Box::new(
            Ur5World::builder(&arm)
                .orthosis(orth)
                .at(q0)
                .dt_s(spec.dt_s)
                .substeps(spec.substeps)
                .joint_damping(spec.joint_damping_nm_s_per_rad)
                .build()?,
        ),
        PlantKind::Model => Box::new(
            ModelPlant::new(
                &arm,
                orth,
                q0,
                spec.dt_s,
                spec.substeps,
                spec.joint_damping_nm_s_per_rad,
            )?
            .with_integrator(spec.integrator),
        ),
        PlantKind::Ur => {
            let link = spec.ur.as_ref().ok_or(SimError::World(
                "session.plant = \"ur\" needs the [ur] table (the scenario check refuses it)",
            ))?;
            Box::new(UrPlant::connect(
                link,
                spec.dt_s,
                q0,
                &arm,
                &supervisor_model(&orth)?,
                RelaxerModel {
                    s2_n_per_m: orth.s2_n_per_m,
                    sensor_mass_kg: orth.sensor_mass_kg,
                },
            )?)
        }
    };
    let clock = SampleClock::new(spec.dt_s, spec.tau_s, spec.delay_samples)?;
    let servo = InnerServo::new(
        arm,
        UR5_DH,
        ServoConfig {
            position_omega_rad_per_s: spec.servo_omega_rad_per_s,
            ..ServoConfig::ur5(spec.dt_s)
        },
    )?;
    Ok(Session {
        world,
        clock,
        sensor: match spec.sensor {
            Some((c, seed)) => Sensor::Model(FtSensor::new(&c, seed, spec.tau_s)),
            None => Sensor::Ideal { seq: 0 },
        },
        servo,
        tcp_model: supervisor_model(&orth)?,
        hold_model: hold_model(&orth)?,
        payload_kg: orth.sensor_mass_kg + orth.m2_kg,
        resting_n: orth.resting_n,
        phases,
    })
}

/// The articulated arm's state for the log (`/patient/arm`): shoulder and elbow angles,
/// rates, the patient's torques, and where its joints are (`/patient/markers`).
#[must_use]
pub fn arm_sample(a: &crate::human_arm::HumanArm) -> crate::engine::ArmSample {
    crate::engine::ArmSample {
        q: a.q.into(),
        qd: a.qd.into(),
        tau: a.tau_patient.into(),
        joints_m: a.joints_m(),
    }
}
