//! The plants a session runs on, behind one interface ([`Plant`]): one file per plant.
//!
//! - [`rapier`]: the UR5 as a Rapier multibody with the compliant orthosis
//!   (`session.plant = "rapier"`, the default);
//! - [`model`]: the UR5 on `rehab-core`'s own forward dynamics (`session.plant = "model"`);
//! - [`ur`]: a Universal Robots arm over RTDE (`session.plant = "ur"`): the real robot, or
//!   `rehab-sim serve-ur`'s. It needs neither Rapier nor the model plant.
//!
//! The session loop ([`crate::engine`]) knows only the trait: the law and the supervisor do
//! not know which plant runs.

use nalgebra::{Matrix3, SVector, Vector3};
use rehab_core::robot::Model;

use crate::error::SimError;
use crate::handle::{handle_inertia, ExactHandle, RigidOrthosis, HANDLE_COM};

pub mod model;
pub mod rapier;
pub mod ur;

pub use model::ModelPlant;
pub use rapier::{Ur5World, Ur5WorldBuilder, BRAKE_DAMPING_NM_S_PER_RAD};

/// The URDF every session uses (`urdf/ur5.urdf`: the UR5 with the F/T sensor and the
/// orthosis as fixed frames tool0 → ft_sensor → orthosis).
pub const UR5_URDF: &str = include_str!("../../../../urdf/ur5.urdf");

/// What the session loop needs of a plant, the UR5 with its orthosis: one interface for the
/// Rapier world ([`Ur5World`]) and the model plant ([`crate::plant::ModelPlant`]).
/// Frames: the base frame unless a name says otherwise.
pub trait Plant: Send {
    /// Joint positions [rad] and velocities [rad/s].
    fn joint_state(&self) -> (SVector<f64, 6>, SVector<f64, 6>);
    /// Handle position (the relaxer's end) [m] and velocity [m/s].
    fn handle_state(&self) -> (Vector3<f64>, Vector3<f64>);
    /// Rotation base_from_flange.
    fn flange_rotation(&self) -> Matrix3<f64>;
    /// The F/T sensor's force, sensor (flange) frame [N]: what the payload exerts on the flange.
    fn sensor_force_in_sensor(&self) -> Vector3<f64>;
    /// The same force in the base frame [N].
    fn payload_force_on_flange(&self) -> Vector3<f64> {
        self.flange_rotation() * self.sensor_force_in_sensor()
    }
    /// The payload's whole wrench on the flange, base frame: [that force [N]; its moment
    /// about the flange origin [N·m]], what a 6-axis F/T sensor measures (the inner servo
    /// holds it).
    fn payload_wrench_on_flange(&self) -> SVector<f64, 6>;
    /// The wrench on the arm's rigid part (the supervisor's hold model: the arm with the
    /// sensor welded and the handle's rotation on wrist 3), base frame [force [N]; moment
    /// about the flange origin [N·m]]: what the relaxer pulls, without the sensor housing's
    /// own m_s·(g − a) that the sensor reads too. The limiter predicts, and the hold holds,
    /// on that model with this wrench (default: the payload's wrench, the sensor body then
    /// counted twice, as on the compliant multibody orthosis, where it hangs on s1).
    fn rigid_part_wrench(&self) -> SVector<f64, 6> {
        self.payload_wrench_on_flange()
    }
    /// The relaxer's deflection, handle relative to the measuring face [m].
    fn relaxer_deflection(&self) -> Vector3<f64>;
    /// Engage or release the joint brakes.
    fn set_brakes(&mut self, on: bool);
    /// The joint torques for the next steps [N·m].
    fn set_joint_torques(&mut self, tau: &SVector<f64, 6>);
    /// The patient's force on the handle [N].
    fn set_patient_force(&mut self, f: &Vector3<f64>);
    /// One physics step.
    fn step(&mut self);
    /// The arm model (base_link → tool0) the plant was built from.
    fn model(&self) -> &Model<6>;
    /// The plant applies [`Plant::set_patient_force`] (a simulation); false on a real robot,
    /// where the patient is real and the session's load model is not applied (its force is
    /// then not logged as the patient's).
    fn applies_patient_force(&self) -> bool {
        true
    }
    /// The plant's own clock: the time of the state now since the session's start [s]
    /// (None: the loop's clock, k·dt; a robot's `timestamp` otherwise).
    fn time_s(&self) -> Option<f64> {
        None
    }
    /// Physics steps the link below the loop already delays a command by (a robot's RTDE
    /// link: one period); the loop releases its commands that much earlier, so that the
    /// plant's delay stays the scenario's d·τ exactly (`SampleClock::linked_delay`).
    fn transport_delay_steps(&self) -> u64 {
        0
    }
    /// The delay the link measured beyond the one [`Plant::transport_delay_steps`] stands
    /// for [s]: a robot's 99th-percentile round trip beyond one period, so far (0: none, and
    /// on every simulated plant). The loop's measured delay is d·τ plus this.
    fn measured_extra_delay_s(&self) -> f64 {
        0.0
    }
    /// A fault at the plant's boundary (a lost link, a robot not running), latched: the
    /// supervisor stops on it and the plant commands nothing more.
    fn fault(&self) -> Option<PlantFault> {
        None
    }
    /// The link's figures for the step just taken (None: no link).
    fn link_sample(&self) -> Option<LinkSample> {
        None
    }
    /// What a real robot says of itself (None: a simulation).
    fn robot(&self) -> Option<ur::RobotInfo> {
        None
    }
}

/// A fault at a plant's boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantFault {
    /// The link is gone: no package in time, a FIN or a reset.
    LinkLost(&'static str),
    /// Packages missing for more than the link's timeout, by the robot's own timestamps (the
    /// periods between two packages): the link is still up, so the stop is watched.
    LinkGap(u32),
    /// `safety_mode` left NORMAL (its value).
    SafetyMode(i32),
    /// `robot_mode` left RUNNING (its value).
    RobotMode(i32),
    /// The robot program is not playing (`runtime_state`).
    ProgramStopped(u32),
}

impl PlantFault {
    /// The reason, for the safety event.
    #[must_use]
    pub const fn reason(&self) -> &'static str {
        match self {
            Self::LinkLost(why) => why,
            Self::LinkGap(_) => "packages missing for more than 3 periods (robot timestamps)",
            Self::SafetyMode(_) => {
                "the robot left safety_mode NORMAL: commands zero until re-armed"
            }
            Self::RobotMode(_) => "the robot left robot_mode RUNNING: commands zero until re-armed",
            Self::ProgramStopped(_) => "the robot program stopped: commands zero until re-armed",
        }
    }

    /// The offending value and the one expected.
    #[must_use]
    pub fn value_and_limit(&self) -> (f64, f64) {
        match *self {
            Self::LinkLost(_) => (f64::NAN, f64::NAN),
            Self::LinkGap(n) => (f64::from(n), 3.0),
            Self::SafetyMode(m) => (f64::from(m), 1.0),
            Self::RobotMode(m) => (f64::from(m), 7.0),
            Self::ProgramStopped(s) => (f64::from(s), 2.0),
        }
    }
}

/// One cycle of a robot's link.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkSample {
    /// The robot's `timestamp` [s].
    pub robot_time_s: f64,
    /// The host's monotonic clock when the package came in, since the connection [s].
    pub host_time_s: f64,
    /// The round trip of the command sent before this package [periods].
    pub round_trip_periods: f64,
    /// The host's compute time of the cycle (package in → command out) [s].
    pub compute_s: f64,
    /// The counter sent.
    pub counter: i32,
    /// The counter the robot echoed.
    pub echo: i32,
}

/// Which plant a session runs on (`session.plant` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The Rapier multibody UR5 ([`Ur5World`]): contacts, Rapier's implicit joint damping.
    #[default]
    Rapier,
    /// `rehab-core`'s own forward dynamics stepped semi-implicitly, with the same handle,
    /// sensor, supervisor and log ([`crate::plant::ModelPlant`]); for sweeps and fast
    /// studies. Rigid sensor only.
    Model,
    /// A Universal Robots arm over RTDE ([`ur::UrPlant`]), with `[ur]` saying where and how
    /// it is commanded: a real robot, or `rehab-sim serve-ur`'s.
    Ur,
}

/// How the model plant integrates each part of a step (`session.integrator` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Semi-implicit (symplectic) Euler with the joint damping and brakes implicit, as Rapier
    /// steps its multibody (the only scheme of `session.plant = "rapier"`).
    #[default]
    SemiImplicitEuler,
    /// The classical fourth-order Runge–Kutta method on the undamped dynamics, with the joint
    /// damping as an implicit half step before and after it (Strang splitting; Hairer,
    /// Lubich & Wanner, *Geometric Numerical Integration* (2006) §II.5); braked parts are
    /// semi-implicit Euler (the brakes' 10⁵ N·m·s/rad would make any explicit treatment of
    /// the damping unstable). Model plant only; four forward dynamics per part.
    Rk4,
}

/// The arm model with parts folded rigidly into wrist 3 (the last body): each (mass [kg],
/// centre of mass in the flange frame [m], inertia about it in the flange frame [kg·m²]).
///
/// # Errors
/// [`SimError::Rehab`] when the model cannot be rebuilt (never, for a valid arm).
pub fn with_parts_on_wrist(
    arm: &Model<6>,
    parts: &[(f64, Vector3<f64>, Matrix3<f64>)],
) -> Result<Model<6>, SimError> {
    let mut bodies = *arm.bodies();
    let tip = arm.last_from_tip();
    let r = *tip.rotation.to_rotation_matrix().matrix();
    let b = &mut bodies[5];
    for (m, c_tip, i_tip) in parts {
        let c = tip * nalgebra::Point3::from(*c_tip);
        let total = b.mass_kg + m;
        let com = if total > 0.0 {
            (b.com_m * b.mass_kg + c.coords * *m) / total
        } else {
            b.com_m
        };
        let shift = |mass: f64, d: Vector3<f64>| {
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass
        };
        b.inertia_com = b.inertia_com
            + shift(b.mass_kg, b.com_m - com)
            + r * i_tip * r.transpose()
            + shift(*m, c.coords - com);
        b.com_m = com;
        b.mass_kg = total;
    }
    let mut m = Model::new(*arm.joints(), bodies, *tip)?;
    m.gravity_m_per_s2 = arm.gravity_m_per_s2;
    Ok(m)
}

/// The orthosis parts on wrist 3: the sensor (mass at half its height) and the handle (mass
/// `handle_mass_kg` and its inertia at its centre of mass), flange frame.
#[must_use]
pub fn orthosis_parts(
    o: &OrthosisParams,
    handle_mass_kg: f64,
) -> [(f64, Vector3<f64>, Matrix3<f64>); 2] {
    let h = o.sensor_height_m;
    [
        (
            o.sensor_mass_kg,
            Vector3::new(0.0, 0.0, h / 2.0),
            Matrix3::identity() * 1e-4,
        ),
        (
            handle_mass_kg,
            Vector3::z() * h + HANDLE_COM,
            handle_inertia(o.m2_kg),
        ),
    ]
}

impl OrthosisParams {
    /// The rigid orthosis ([`OrthosisModel::Rigid`]) on an arm whose flange is
    /// `last_from_tip` in wrist 3's frame, at rest under gravity `g` [m/s²], its handle
    /// stepped every `dt_s` [s]: the one construction of both plants.
    #[must_use]
    pub fn rigid(
        &self,
        last_from_tip: &nalgebra::Isometry3<f64>,
        dt_s: f64,
        g: &Vector3<f64>,
    ) -> RigidOrthosis {
        let tip_r = last_from_tip.rotation.to_rotation_matrix().into_inner();
        let tip_p = last_from_tip.translation.vector;
        let face = Vector3::z() * self.sensor_height_m;
        RigidOrthosis::new(
            // at rest under its own weight and the force resting on it
            ExactHandle::at_rest(
                self.m2_kg,
                self.s2_n_per_m,
                self.d2_n_s_per_m,
                dt_s,
                &(g + self.resting_n / self.m2_kg),
            ),
            self.m2_kg,
            self.sensor_mass_kg,
            [
                tip_p,
                tip_p + tip_r * face,
                tip_p + tip_r * (face + HANDLE_COM),
            ],
            g,
        )
    }
}

/// Parameters of the compliant orthosis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthosisParams {
    /// F/T sensor stiffness s1 [N/m].
    pub s1_n_per_m: f64,
    /// Sensor damping [N·s/m].
    pub d1_n_s_per_m: f64,
    /// Sensor body mass [kg].
    pub sensor_mass_kg: f64,
    /// Safety-relaxer stiffness s2 [N/m].
    pub s2_n_per_m: f64,
    /// Relaxer damping [N·s/m].
    pub d2_n_s_per_m: f64,
    /// Handle (orthosis shell) mass m2 [kg].
    pub m2_kg: f64,
    /// Sensor height: flange to the sensor's measuring face [m].
    pub sensor_height_m: f64,
    /// Attach the sensor and orthosis at all (false: the bare arm, for fidelity checks).
    pub attached: bool,
    /// How the sensor and the handle are simulated.
    pub model: OrthosisModel,
    /// A force resting on the handle from the start, base frame [N] (default none): the
    /// weight of a patient's arm strapped in ([`crate::engine::Load::resting_force`]). The
    /// rigid orthosis's handle starts at rest under it, so the sensor reads it from the first
    /// sample and the tare takes it off (the sensor zeroed with the arm in place).
    pub resting_n: Vector3<f64>,
}

/// How the F/T sensor and the handle are simulated (`orthosis.model` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OrthosisModel {
    /// The sensor rigid on the flange (its mass part of wrist 3, as MuJoCo welds an F/T
    /// sensor and Drake uses a weld joint), the handle m2 on s2, d2 outside Rapier,
    /// integrated exactly over each step ([`crate::handle`]), its pull applied to wrist 3 at
    /// the handle's centre of mass and its inertia about it carried by wrist 3 (the relaxer
    /// frees translations only). The sensed force is the reaction at the measuring face, from
    /// the simulated state: the relaxer's pull plus the sensor mass's m_s·(g − a). The
    /// default: the arm is Rapier's only multibody (6 DOFs).
    #[default]
    Rigid,
    /// The reference: the sensor body on s1 and the handle on s2 as compliant joints of the
    /// arm's multibody (12 DOFs), the sensed force s1 times the sensor's deflection.
    Multibody,
}

impl Default for OrthosisParams {
    /// The case study of Kovács & Stépán (s1 = 3.7e6 N/m, s2 = 1200 N/m, m2 = 3 kg) with the
    /// 0.3 kg sensor of `urdf/ur5.urdf`.
    fn default() -> Self {
        Self {
            s1_n_per_m: 3.7e6,
            d1_n_s_per_m: 200.0,
            sensor_mass_kg: 0.3,
            s2_n_per_m: 1200.0,
            d2_n_s_per_m: 2.0,
            m2_kg: 3.0,
            sensor_height_m: 0.0375,
            attached: true,
            model: OrthosisModel::default(),
            resting_n: Vector3::zeros(),
        }
    }
}
