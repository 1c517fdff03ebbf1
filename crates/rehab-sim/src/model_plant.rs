//! The model plant (`session.plant = "model"`): the UR5 on `rehab-core`'s own forward
//! dynamics (CRBA and RNEA, Featherstone 2008; Blokkum eqs. (4.19)–(4.31)) instead of Rapier,
//! with the same orthosis as the default world: the F/T sensor rigid on the flange, the handle
//! stepped exactly outside the arm ([`crate::handle`]), the same sensed force, and under the
//! same session loop, supervisor and log.
//!
//! Each physics step (split in `substeps` equal parts) is semi-implicit Euler with the joint
//! damping (and the brakes' [`BRAKE_DAMPING_NM_S_PER_RAD`]) taken implicitly, as Rapier takes
//! its joint damping:
//!
//! (M(q) + c·h·I) q̇⁺ = M(q) q̇ + h (τ + Jₚᵀ F̄ − C(q, q̇) q̇ − g(q)),  q⁺ = q + h q̇⁺,
//!
//! with Jₚ the Jacobian of the handle's centre of mass and F̄ its mean pull over the step.
//! What it leaves out that Rapier has: contacts (there are none in the sessions) and Rapier's
//! solver (its multibody integrates the same equations; `tests/model_plant.rs` compares one
//! step and the first second of a session).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rehab_core::robot::{Data, Model};

use crate::error::SimError;
use crate::handle::ExactHandle;
use crate::world::{
    orthosis_parts, with_parts_on_wrist, OrthosisParams, Plant, BRAKE_DAMPING_NM_S_PER_RAD,
    HANDLE_COM,
};

/// The model plant.
#[derive(Debug, Clone)]
pub struct ModelPlant {
    arm: Model<6>,
    /// The arm with the rigid sensor and the handle's inertia folded into wrist 3.
    dynamics: Model<6>,
    data: Data<6>,
    q: SVector<f64, 6>,
    qd: SVector<f64, 6>,
    tau: SVector<f64, 6>,
    f_patient: Vector3<f64>,
    handle: ExactHandle,
    orthosis: OrthosisParams,
    /// The measuring face and the handle's rest point in wrist 3's frame [m].
    face_in_link: Vector3<f64>,
    rest_in_link: Vector3<f64>,
    /// After the last step: wrist 3's pose, the rest point's and the face's velocities and
    /// their accelerations over the step (base frame).
    rot5: Matrix3<f64>,
    pos5: Vector3<f64>,
    rest_v: Vector3<f64>,
    rest_a: Vector3<f64>,
    face_v: Vector3<f64>,
    face_a: Vector3<f64>,
    tip_rot: Matrix3<f64>,
    joint_damping: f64,
    braked: bool,
    h: f64,
    substeps: usize,
}

impl ModelPlant {
    /// The UR5 `arm` (base_link → tool0) at rest at `q0` [rad] with the orthosis `o` (its
    /// sensor rigid), stepped every `dt_s` [s] in `substeps` parts, joint damping
    /// [N·m·s/rad].
    ///
    /// # Errors
    /// [`SimError::World`] for a compliant-multibody orthosis (the model plant has the rigid
    /// sensor only) or a detached one; [`SimError::Rehab`] when the model cannot be built.
    pub fn new(
        arm: &Model<6>,
        o: OrthosisParams,
        q0: &SVector<f64, 6>,
        dt_s: f64,
        substeps: usize,
        joint_damping: f64,
    ) -> Result<Self, SimError> {
        if !o.attached || o.model != crate::world::OrthosisModel::Rigid {
            return Err(SimError::World(
                "the model plant: the orthosis must be attached with a rigid sensor",
            ));
        }
        let dynamics = with_parts_on_wrist(arm, &orthosis_parts(&o, 0.0))?;
        let tip = arm.last_from_tip();
        let tip_r = *tip.rotation.to_rotation_matrix().matrix();
        let tip_p = tip.translation.vector;
        let substeps = substeps.max(1);
        #[allow(clippy::cast_precision_loss)]
        let h = dt_s / substeps as f64;
        let mut data = Data::new(&dynamics);
        dynamics.forward_kinematics(&mut data, q0);
        Ok(Self {
            arm: arm.clone(),
            handle: ExactHandle::at_rest(
                o.m2_kg,
                o.s2_n_per_m,
                o.d2_n_s_per_m,
                h,
                &arm.gravity_m_per_s2,
            ),
            rot5: data.rot[5],
            pos5: data.pos[5],
            dynamics,
            data,
            q: *q0,
            qd: SVector::zeros(),
            tau: SVector::zeros(),
            f_patient: Vector3::zeros(),
            orthosis: o,
            face_in_link: tip_p + tip_r * Vector3::new(0.0, 0.0, o.sensor_height_m),
            rest_in_link: tip_p + tip_r * (Vector3::z() * o.sensor_height_m + HANDLE_COM),
            rest_v: Vector3::zeros(),
            rest_a: Vector3::zeros(),
            face_v: Vector3::zeros(),
            face_a: Vector3::zeros(),
            tip_rot: tip_r,
            joint_damping,
            braked: false,
            h,
            substeps,
        })
    }

    /// The linear Jacobian of a point of wrist 3 (its frame) on the kinematics in `data`.
    fn point_jacobian(&self, in_link: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
        Model::point_jacobian_of_fk(&self.data, 5, in_link)
            .fixed_rows::<3>(0)
            .into_owned()
    }

    /// One semi-implicit Euler part of length h (module docs).
    fn substep(&mut self) {
        let g = self.dynamics.gravity_m_per_s2;
        let u = self.f_patient / self.orthosis.m2_kg + g - self.rest_a;
        // the pull acts at the handle's centre of mass: the rest point plus the deflection
        // (the kinematics in `data` are those of the current q, from the last part)
        let at_in_link = self.rest_in_link + self.rot5.transpose() * self.handle.e_m;
        let pull = self.handle.step(&u);
        let tau_ext = self.point_jacobian(&at_in_link).transpose() * pull;
        let c = if self.braked {
            BRAKE_DAMPING_NM_S_PER_RAD
        } else {
            self.joint_damping
        };
        let tau = self.tau + tau_ext;
        if c == 0.0 {
            // no damping: the forward dynamics' one pass (CRBA, bias, Cholesky)
            if let Ok(qdd) = self
                .dynamics
                .forward_dynamics(&mut self.data, &self.q, &self.qd, &tau)
            {
                self.qd += qdd * self.h;
            }
        } else {
            let bias = self
                .dynamics
                .rnea(&mut self.data, &self.q, &self.qd, &SVector::zeros());
            let m = *self.dynamics.crba(&mut self.data, &self.q);
            let a = m + SMatrix::<f64, 6, 6>::identity() * (c * self.h);
            if let Some(chol) = a.cholesky() {
                self.qd = chol.solve(&(m * self.qd + (tau - bias) * self.h));
            }
        }
        self.q += self.qd * self.h;
        // the kinematics of the new q, the points' velocities and accelerations
        self.dynamics.forward_kinematics(&mut self.data, &self.q);
        let vr = self.point_jacobian(&self.rest_in_link) * self.qd;
        let vf = self.point_jacobian(&self.face_in_link) * self.qd;
        self.rest_a = (vr - self.rest_v) / self.h;
        self.face_a = (vf - self.face_v) / self.h;
        self.rest_v = vr;
        self.face_v = vf;
        self.rot5 = self.data.rot[5];
        self.pos5 = self.data.pos[5];
    }
}

impl Plant for ModelPlant {
    fn joint_state(&self) -> (SVector<f64, 6>, SVector<f64, 6>) {
        (self.q, self.qd)
    }
    fn handle_state(&self) -> (Vector3<f64>, Vector3<f64>) {
        let face = self.pos5 + self.rot5 * self.face_in_link;
        (face + self.handle.e_m, self.rest_v + self.handle.ed_m_per_s)
    }
    fn flange_rotation(&self) -> Matrix3<f64> {
        self.rot5 * self.tip_rot
    }
    fn sensor_force_in_sensor(&self) -> Vector3<f64> {
        let inertial =
            (self.dynamics.gravity_m_per_s2 - self.face_a) * self.orthosis.sensor_mass_kg;
        self.flange_rotation().transpose() * (self.handle.coupling_force() + inertial)
    }
    fn relaxer_deflection(&self) -> Vector3<f64> {
        self.handle.e_m
    }
    fn set_brakes(&mut self, on: bool) {
        self.braked = on;
    }
    fn set_joint_torques(&mut self, tau: &SVector<f64, 6>) {
        self.tau = *tau;
    }
    fn set_patient_force(&mut self, f: &Vector3<f64>) {
        self.f_patient = *f;
    }
    fn step(&mut self) {
        for _ in 0..self.substeps {
            self.substep();
        }
    }
    fn model(&self) -> &Model<6> {
        &self.arm
    }
}
