//! Hybrid position/force control, all three of Blokkum's:
//! - Raibert & Craig with a selection matrix S in a constraint frame (eqs. (3.4)–(3.5));
//! - the Wedel–Saridis simplification τ = τ_F + τ_P + G (eqs. (3.6)–(3.8));
//! - the thesis's therapy controller on a circle in the xz plane (§5.2, eqs. (5.5)–(5.9)):
//!   a PD position law with a deadband on the radial error, force control along the
//!   tangent (PID on e_f = F_ref − (F_p + u_f), eq. (5.7), or the low-pass law (5.8)),
//!   triggered assistance, a gravity-aware reference and the therapy modes — in 3-D task
//!   space on the UR5, which the thesis never got to work.

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::assist::{
    GravityAwareReference, Mode, ModeEvent, ModeSwitch, Trigger, TriggerConfig, TriggerSource,
};
use super::blocks::{deadband, LowPass, Pid, PidConfig, RateLimiter};
use super::inverse_dynamics::{
    gains_from_omega, joint_acceleration, selection_in_base, task_error, Dls, TaskReference,
};
use super::{all_finite, Status};
use crate::error::{finite, non_negative, positive, RehabError};
use crate::robot::{Data, Model};

/// Raibert–Craig hybrid control (Blokkum eqs. (3.4)–(3.5)), in the thesis's convention: S
/// the *force* selection (1 = force-controlled axis of the constraint frame), P = I − S the
/// position selection: τ = D J⁻¹ (P a_x − J̇ q̇) + C q̇ + g + Jᵀ S (F_d + K_F (F_d − F)).
#[derive(Debug, Clone)]
pub struct RaibertCraig {
    model: Model<6>,
    data: Data<6>,
    k0: SVector<f64, 6>,
    k1: SVector<f64, 6>,
    kf: f64,
    s: SMatrix<f64, 6, 6>,
    dls: Dls,
    last: SVector<f64, 6>,
}

impl RaibertCraig {
    /// The same with J inverted by `dls` (default [`Dls::NAKAMURA`]).
    #[must_use]
    pub const fn with_dls(mut self, dls: Dls) -> Self {
        self.dls = dls;
        self
    }

    /// Configure: task-space natural frequencies ω [rad/s], force gain K_F [1], the thesis's
    /// diagonal *force* selection S (1 = force-controlled axis, 0 = position-controlled; the
    /// peg-in-hole of Blokkum §3.2 is S = diag(1, 1, 0, 1, 1, 1)) in the constraint frame, and
    /// that frame's rotation.
    ///
    /// # Errors
    /// As [`gains_from_omega`]; `kf` not finite ≥ 0; `force_select` entries not 0 or 1.
    pub fn new(
        model: Model<6>,
        omega: SVector<f64, 6>,
        kf: f64,
        force_select: SVector<f64, 6>,
        base_from_constraint: Matrix3<f64>,
    ) -> Result<Self, RehabError> {
        let (k0, k1) = gains_from_omega(&omega)?;
        non_negative("kf", kf)?;
        for v in force_select.iter() {
            if !(*v == 0.0 || *v == 1.0) {
                return Err(RehabError::out_of_range(
                    "force_select",
                    *v,
                    "0 (position-controlled axis) or 1 (force-controlled axis)",
                ));
            }
        }
        // the position selection P = I − S
        let select = SVector::<f64, 6>::repeat(1.0) - force_select;
        let data = Data::new(&model);
        Ok(Self {
            model,
            data,
            k0,
            k1,
            kf,
            s: selection_in_base(&select, &base_from_constraint),
            dls: Dls::NAKAMURA,
            last: SVector::zeros(),
        })
    }

    /// One sample: joint state, motion reference, desired and measured wrench [N; N·m] in the
    /// base frame (measured = what the environment exerts on the robot, negated).
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        r: &TaskReference,
        wrench_desired: &SVector<f64, 6>,
        wrench_measured: &SVector<f64, 6>,
    ) -> (SVector<f64, 6>, Status) {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(wrench_desired.as_slice())
            && all_finite(wrench_measured.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let jd = *self.model.jacobian_dot(&mut self.data, q, qd);
        let j = self.data.jacobian;
        let e = task_error(
            &self.data.tip_pos,
            &self.data.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let ed = j * qd - r.twist;
        let a_x = self.s * (r.accel - self.k0.component_mul(&e) - self.k1.component_mul(&ed));
        // no inverse: no acceleration (the bias torque), as every task-space law
        let (a_q, lam) = joint_acceleration(&j, &jd, qd, &a_x, &self.dls)
            .unwrap_or((SVector::zeros(), f64::INFINITY));
        let tau_motion = self.model.rnea(&mut self.data, q, qd, &a_q);
        let f_cmd = (SMatrix::<f64, 6, 6>::identity() - self.s)
            * (wrench_desired + (wrench_desired - wrench_measured) * self.kf);
        self.last = tau_motion + j.transpose() * f_cmd;
        (
            self.last,
            if lam > 0.0 {
                Status::Singular
            } else {
                Status::Ok
            },
        )
    }
}

/// Wedel–Saridis hybrid control (Blokkum eqs. (3.6)–(3.8)):
/// τ = τ_F + τ_P + G, τ_P = D[q̈_D + K_PP (q_d − q) + K_PV (q̇_d − q̇)],
/// τ_F = Jᵀ[F_D + K_F (F_D − F)]. No Coriolis term and no selection: the simplification.
#[derive(Debug, Clone)]
pub struct WedelSaridis {
    model: Model<6>,
    data: Data<6>,
    kpp: SVector<f64, 6>,
    kpv: SVector<f64, 6>,
    kf: f64,
    last: SVector<f64, 6>,
}

impl WedelSaridis {
    /// Configure with joint natural frequencies ω [rad/s] (K_PP = ω², K_PV = 2ω) and K_F.
    ///
    /// # Errors
    /// As [`gains_from_omega`]; `kf` not finite ≥ 0.
    pub fn new(model: Model<6>, omega: SVector<f64, 6>, kf: f64) -> Result<Self, RehabError> {
        let (kpp, kpv) = gains_from_omega(&omega)?;
        non_negative("kf", kf)?;
        let data = Data::new(&model);
        Ok(Self {
            model,
            data,
            kpp,
            kpv,
            kf,
            last: SVector::zeros(),
        })
    }

    /// One sample.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        q_ref: &SVector<f64, 6>,
        qd_ref: &SVector<f64, 6>,
        qdd_ref: &SVector<f64, 6>,
        wrench_desired: &SVector<f64, 6>,
        wrench_measured: &SVector<f64, 6>,
    ) -> (SVector<f64, 6>, Status) {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(q_ref.as_slice())
            && all_finite(qd_ref.as_slice())
            && all_finite(qdd_ref.as_slice())
            && all_finite(wrench_desired.as_slice())
            && all_finite(wrench_measured.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let d = *self.model.crba(&mut self.data, q);
        let g = self.model.gravity(&mut self.data, q);
        let j = *self.model.jacobian(&mut self.data, q);
        let tau_p = d
            * (qdd_ref
                + self.kpp.component_mul(&(q_ref - q))
                + self.kpv.component_mul(&(qd_ref - qd)));
        let tau_f = j.transpose() * (wrench_desired + (wrench_desired - wrench_measured) * self.kf);
        self.last = tau_f + tau_p + g;
        (self.last, Status::Ok)
    }
}

/// The therapy circle (Blokkum eq. (5.5)): centre (h, y0, k) [m] in the base frame, radius
/// [m], in the plane y = y0 (the xz plane), travelled in `direction` (+1: from +x toward +z).
/// Its `Default` is the thesis circle of [`ThesisHybridConfig::ur5_circle`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct CirclePath {
    /// Centre [m].
    pub center_m: Vector3<f64>,
    /// Radius r_ref [m].
    pub radius_m: f64,
    /// +1 or −1.
    pub direction: f64,
}

impl Default for CirclePath {
    fn default() -> Self {
        ThesisHybridConfig::ur5_circle(1.0).path
    }
}

impl CirclePath {
    /// Validate.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `radius_m` or `direction`.
    pub fn validate(&self) -> Result<(), RehabError> {
        positive("radius_m", self.radius_m)?;
        if !(self.direction == 1.0 || self.direction == -1.0) {
            return Err(RehabError::out_of_range(
                "direction",
                self.direction,
                "+1 or -1",
            ));
        }
        if !all_finite(self.center_m.as_slice()) {
            return Err(RehabError::out_of_range("center_m", f64::NAN, "finite"));
        }
        Ok(())
    }

    /// Radial unit vector n̂, tangent t̂, radius r [m] and phase θ [rad] of point p.
    #[must_use]
    pub fn frame_at(&self, p: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64, f64) {
        let dx = p.x - self.center_m.x;
        let dz = p.z - self.center_m.z;
        let r = (dx * dx + dz * dz).sqrt();
        let n = if r > 1e-12 {
            Vector3::new(dx / r, 0.0, dz / r)
        } else {
            Vector3::x()
        };
        let t = Vector3::new(-n.z, 0.0, n.x) * self.direction;
        (n, t, r, dz.atan2(dx))
    }

    /// The point at phase θ [rad].
    #[must_use]
    pub fn point(&self, theta: f64) -> Vector3<f64> {
        self.center_m + Vector3::new(theta.cos(), 0.0, theta.sin()) * self.radius_m
    }
}

/// The force law along the path tangent; serde form `{kind = "pid", <PidConfig>}` or
/// `{kind = "lowpass", gain, tau_s}`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize), serde(tag = "kind"))]
pub enum ForceLaw {
    /// PID on e_f = F_ref − (F_p + u_f) (Blokkum eq. (5.7)), the algebraic loop solved
    /// exactly each sample.
    #[cfg_attr(feature = "serde", serde(rename = "pid"))]
    Pid(PidConfig),
    /// Low-pass of F_ref − F_p (Blokkum eq. (5.8)): gain K, time constant τ [s].
    #[cfg_attr(feature = "serde", serde(rename = "lowpass"))]
    LowPass {
        /// Gain K.
        gain: f64,
        /// Time constant [s].
        tau_s: f64,
    },
}

#[cfg(feature = "serde")]
impl crate::serde_repr::KindFirst for ForceLaw {
    const KINDS: &'static [&'static str] = &["pid", "lowpass"];
    fn rest<'de, A: serde::de::MapAccess<'de>>(kind: usize, rest: A) -> Result<Self, A::Error> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct LowPass {
            gain: f64,
            tau_s: f64,
        }
        use crate::serde_repr::rest_as;
        Ok(if kind == 0 {
            Self::Pid(rest_as(rest)?)
        } else {
            let l: LowPass = rest_as(rest)?;
            Self::LowPass {
                gain: l.gain,
                tau_s: l.tau_s,
            }
        })
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for ForceLaw {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        crate::serde_repr::kind_first(d)
    }
}

impl ForceLaw {
    /// The thesis's PID law (eq. (5.7)) with [`PidConfig::thesis`] gains at `dt_s`.
    #[must_use]
    pub fn thesis_pid(dt_s: f64) -> Self {
        Self::Pid(PidConfig::thesis(dt_s))
    }

    /// The thesis's low-pass law (eq. (5.8)): K = 1, τ = 1 s.
    #[must_use]
    pub const fn thesis_low_pass() -> Self {
        Self::LowPass {
            gain: 1.0,
            tau_s: 1.0,
        }
    }
}

/// Which of the thesis's two hybrid laws [`ThesisHybrid`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
pub enum HybridLaw {
    /// The Jacobian-transpose scheme of Blokkum §5.5 (the default): τ = Jᵀ·[F_radial +
    /// F_plane + F_tangent; torque] + g(q) (+ C(q, q̇) q̇), the position law a stiffness and
    /// a damping at the tip, no mass matrix. The default because it is what the thesis ran
    /// on the UR5 (§5.5) and the law the shipped figures come from, and because it needs no
    /// inverse of J: the arm's own inertia is what the patient moves.
    #[default]
    JacobianTranspose,
    /// The model-based hybrid law of Blokkum eqs. (4.45)–(4.48): u = D(q) a_q + C(q, q̇) q̇ +
    /// g(q) + J_gᵀ a_f, with a_q = J⁻¹(a_x − J̇ q̇) (eq. (4.41), J⁺ damped near a singularity)
    /// and a_x = Ẍ_d − K_0 (X − X_d) − K_1 (Ẋ − Ẋ_d) (eq. (4.43)) in the position-controlled
    /// directions (radial, out of plane, orientation; K_0 = ω², K_1 = 2ω, eq. (4.37)); along
    /// the tangent a_x = 0 and the force law's a_f (eq. (4.46), the force law of §5.2.1)
    /// acts through J_gᵀ (eq. (4.48)). Ẍ_d is the circle's centripetal acceleration at the
    /// tangential speed.
    ModelBased {
        /// The position law's natural frequency ω [rad/s], > 0.
        omega_rad_per_s: f64,
    },
}

/// Configuration of [`ThesisHybrid`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ThesisHybridConfig {
    /// Sample time [s].
    pub dt_s: f64,
    /// The circle.
    pub path: CirclePath,
    /// Deadband half-width d around the circle [m] (Fig. 5.7).
    pub deadband_m: f64,
    /// Radial PD: stiffness [N/m] (negative: error amplification, §2.3.3) and damping [N·s/m].
    pub radial_kp_n_per_m: f64,
    /// Radial damping [N·s/m].
    pub radial_kd_n_s_per_m: f64,
    /// Out-of-plane PD along y [N/m].
    pub plane_kp_n_per_m: f64,
    /// Out-of-plane damping [N·s/m].
    pub plane_kd_n_s_per_m: f64,
    /// Orientation hold: stiffness [N·m/rad].
    pub rot_kp_nm_per_rad: f64,
    /// Orientation hold: damping [N·m·s/rad].
    pub rot_kd_nm_s_per_rad: f64,
    /// Desired tool orientation (base_from_tip).
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_repr::rows3"))]
    pub rotation_ref: Matrix3<f64>,
    /// Viscous guide along the tangent [N·s/m]: with a constant total force F the speed
    /// settles at F/b.
    pub tangential_damping_n_s_per_m: f64,
    /// The tangential force law.
    pub force_law: ForceLaw,
    /// Triggered assistance (reference, threshold, anti-chatter).
    pub trigger: TriggerConfig,
    /// Gravity-aware reference (eq. (5.9)); `None`: off.
    pub gravity_ref: Option<GravityAwareReference>,
    /// Initial therapy mode.
    pub mode: Mode,
    /// Mode-change ramp [s].
    pub mode_ramp_s: f64,
    /// Compensate C(q, q̇) q̇ as well as g(q) (the Jacobian-transpose law; the model-based
    /// law always does, eq. (4.45)).
    pub coriolis_compensation: bool,
    /// Which of the thesis's laws (default the Jacobian-transpose scheme of §5.5).
    #[cfg_attr(feature = "serde", serde(default))]
    pub law: HybridLaw,
    /// Where the patient's arm rests, in the tip frame [m] (default (0, 0, 0.1): the
    /// orthosis shell's centre in `urdf/ur5.urdf`, 0.1 m along the tool axis): with
    /// `gravity_ref`, the law carries the arm's weight there, off the path and its moment
    /// about the tip.
    #[cfg_attr(feature = "serde", serde(default = "arm_rest_default"))]
    pub arm_rest_in_tip_m: Vector3<f64>,
}

/// [`ThesisHybridConfig::arm_rest_in_tip_m`]'s default.
#[cfg(feature = "serde")]
fn arm_rest_default() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.1)
}

impl ThesisHybridConfig {
    /// Check the gains, the path and the sample time (what [`ThesisHybrid::new`] refuses
    /// before it builds the force law and the trigger).
    ///
    /// # Errors
    /// As [`ThesisHybrid::new`].
    pub fn validate(&self) -> Result<(), RehabError> {
        positive("dt_s", self.dt_s)?;
        self.path.validate()?;
        non_negative("deadband_m", self.deadband_m)?;
        finite("radial_kp_n_per_m", self.radial_kp_n_per_m)?;
        non_negative("radial_kd_n_s_per_m", self.radial_kd_n_s_per_m)?;
        non_negative("plane_kp_n_per_m", self.plane_kp_n_per_m)?;
        non_negative("plane_kd_n_s_per_m", self.plane_kd_n_s_per_m)?;
        non_negative("rot_kp_nm_per_rad", self.rot_kp_nm_per_rad)?;
        non_negative("rot_kd_nm_s_per_rad", self.rot_kd_nm_s_per_rad)?;
        non_negative(
            "tangential_damping_n_s_per_m",
            self.tangential_damping_n_s_per_m,
        )?;
        non_negative("mode_ramp_s", self.mode_ramp_s)?;
        if !all_finite(self.arm_rest_in_tip_m.as_slice()) {
            return Err(RehabError::out_of_range(
                "arm_rest_in_tip_m",
                f64::NAN,
                "a finite point in the tip frame [m]",
            ));
        }
        if let HybridLaw::ModelBased { omega_rad_per_s } = self.law {
            positive("law.omega_rad_per_s", omega_rad_per_s)?;
        }
        if !all_finite(self.rotation_ref.as_slice()) {
            return Err(RehabError::out_of_range(
                "rotation_ref",
                f64::NAN,
                "a finite rotation",
            ));
        }
        Ok(())
    }

    /// The thesis's set-up on the UR5 (Blokkum §5.1, §6.1): a 15 cm circle in the xz plane
    /// centred at (0, 0.45, 0.35) m in front of the robot, the tool along +y, deadband 5 mm,
    /// radial and out-of-plane PD 2000 N/m / 80 N·s/m, orientation hold 5 N·m/rad /
    /// 0.2 N·m·s/rad, a 20 N·s/m viscous guide, the force PID of table 9.3 (K_p 12, K_i 6,
    /// K_d 6, T_f 0.05 s) and the 0.5 N / 5 N trigger, on the Jacobian-transpose scheme of
    /// [`ThesisHybrid`] (gravity compensated, no D(q)).
    #[must_use]
    pub fn ur5_circle(dt_s: f64) -> Self {
        Self {
            dt_s,
            path: CirclePath {
                center_m: Vector3::new(0.0, 0.45, 0.35),
                radius_m: 0.15,
                direction: 1.0,
            },
            deadband_m: 0.005,
            radial_kp_n_per_m: 2000.0,
            radial_kd_n_s_per_m: 80.0,
            plane_kp_n_per_m: 2000.0,
            plane_kd_n_s_per_m: 80.0,
            rot_kp_nm_per_rad: 5.0,
            rot_kd_nm_s_per_rad: 0.2,
            rotation_ref: Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
            tangential_damping_n_s_per_m: 20.0,
            force_law: ForceLaw::thesis_pid(dt_s),
            trigger: TriggerConfig::thesis(dt_s),
            gravity_ref: None,
            mode: Mode::ActiveAssisted,
            mode_ramp_s: 0.5,
            coriolis_compensation: true,
            law: HybridLaw::JacobianTranspose,
            arm_rest_in_tip_m: Vector3::new(0.0, 0.0, 0.1),
        }
    }
}

/// Everything a step reports, for logs and scoring.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HybridOutput {
    /// Joint torques [N·m].
    pub tau_nm: SVector<f64, 6>,
    /// Commanded wrench at the tip, base frame [N; N·m] (before gravity compensation).
    pub wrench_cmd: SVector<f64, 6>,
    /// Radial position error e_p = r_ref − r [m] (eq. (5.6)).
    pub radial_error_m: f64,
    /// Out-of-plane error [m].
    pub plane_error_m: f64,
    /// Phase on the circle θ [rad].
    pub phase_rad: f64,
    /// Patient force along the tangent F_p [N].
    pub patient_force_n: f64,
    /// Controller force along the tangent u_f [N].
    pub control_force_n: f64,
    /// Total F_p + u_f [N].
    pub total_force_n: f64,
    /// The reference tracked (after trigger, mode and gravity) [N].
    pub reference_n: f64,
    /// Trigger state.
    pub triggered: bool,
    /// Speed along the tangent [m/s].
    pub tangential_speed_m_per_s: f64,
    /// Health.
    pub status: Status,
}

/// The thesis's hybrid position/force therapy controller, in 3-D task space on a 6-joint arm,
/// by either of the thesis's laws ([`HybridLaw`]): the Jacobian-transpose scheme of Blokkum
/// §5.5, τ = Jᵀ·[F_radial + F_plane + F_tangent; torque] + g(q) (with
/// `coriolis_compensation`, + C(q, q̇) q̇), the default; or the model-based law of eqs.
/// (4.45)–(4.48), u = D(q) a_q + C q̇ + g + J_gᵀ a_f. Both share the force law along the
/// tangent, the trigger, the modes and the gravity-aware reference.
#[derive(Debug, Clone)]
pub struct ThesisHybrid {
    cfg: ThesisHybridConfig,
    model: Model<6>,
    data: Data<6>,
    pid: Pid,
    lp: LowPass,
    trigger: Trigger,
    modes: ModeSwitch,
    reference: RateLimiter,
    u_f: f64,
    last: HybridOutput,
}

impl ThesisHybrid {
    /// Configure.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the bad field (`dt_s`, `deadband_m`, damping or
    /// stiffness ≥ 0 except `radial_kp_n_per_m`, which may be negative), or the errors of the
    /// path, the PID, the low-pass and the trigger.
    pub fn new(model: Model<6>, cfg: ThesisHybridConfig) -> Result<Self, RehabError> {
        cfg.validate()?;
        let (pid_cfg, lp) = match cfg.force_law {
            ForceLaw::Pid(p) => (p, LowPass::new(1.0, 1.0, cfg.dt_s)?),
            ForceLaw::LowPass { gain, tau_s } => (
                PidConfig::parallel(0.0, 0.0, 0.0, 1.0, cfg.dt_s),
                LowPass::new(gain, tau_s, cfg.dt_s)?,
            ),
        };
        let mut trig = Trigger::new(cfg.trigger)?;
        let modes = ModeSwitch::new(cfg.mode, cfg.mode_ramp_s)?;
        trig.set_enabled(cfg.trigger.enabled && cfg.mode.settings().trigger);
        let data = Data::new(&model);
        // references change at most |F_ref|/ramp per second: trigger and mode changes are
        // bumpless for the patient
        let ramp = if cfg.mode_ramp_s > 0.0 {
            cfg.mode_ramp_s
        } else {
            cfg.dt_s
        };
        let rate = (cfg.trigger.reference_n.abs() / ramp).max(1e-6);
        let mut reference = RateLimiter::new(rate, cfg.dt_s)?;
        reference.reset_to(0.0);
        Ok(Self {
            cfg,
            model,
            data,
            pid: Pid::new(pid_cfg)?,
            lp,
            trigger: trig,
            modes,
            reference,
            u_f: 0.0,
            last: HybridOutput::default(),
        })
    }

    /// The configuration.
    #[must_use]
    pub const fn config(&self) -> &ThesisHybridConfig {
        &self.cfg
    }

    /// Switch the therapy mode at time `t_s` (bumpless, ramped); the event for the log.
    pub fn set_mode(&mut self, mode: Mode, t_s: f64) -> Option<ModeEvent> {
        let ev = self.modes.set(mode, t_s);
        if ev.is_some() {
            self.trigger
                .set_enabled(self.cfg.trigger.enabled && mode.settings().trigger);
        }
        ev
    }

    /// Current mode.
    #[must_use]
    pub const fn mode(&self) -> Mode {
        self.modes.mode()
    }

    /// Trigger switches so far.
    #[must_use]
    pub const fn trigger_switches(&self) -> u32 {
        self.trigger.switches()
    }

    /// One sample: joint state and the patient's force on the handle, base frame [N].
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        patient_force_in_base: &Vector3<f64>,
    ) -> HybridOutput {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(patient_force_in_base.as_slice()))
        {
            let mut o = self.last;
            o.status = Status::NonFiniteInput;
            return o;
        }
        let c = self.cfg;
        let settings = self.modes.step(c.dt_s);
        let j = *self.model.jacobian(&mut self.data, q);
        let p = self.data.tip_pos;
        let r_now = self.data.tip_rot;
        let twist = j * qd;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let w = Vector3::new(twist[3], twist[4], twist[5]);
        let (n, t, r, phase) = c.path.frame_at(&p);
        // position law: radial PD with deadband (eqs. (5.5)–(5.6), Fig. 5.7)
        let e_p = c.path.radius_m - r;
        let kp_r = c.radial_kp_n_per_m * settings.position_gain_sign;
        let f_radial = n * (kp_r * deadband(e_p, c.deadband_m) - c.radial_kd_n_s_per_m * v.dot(&n));
        let e_y = p.y - c.path.center_m.y;
        let f_plane = Vector3::y() * (-c.plane_kp_n_per_m * e_y - c.plane_kd_n_s_per_m * v.y);
        // force law along the tangent
        let f_p = patient_force_in_base.dot(&t);
        // the trigger watches the force, the time or the speed along the path (§2.3.2)
        let trig = self.trigger.step_with_speed(f_p, v.dot(&t));
        // the trigger's and the modes' reference is rate-limited (bumpless switches); the
        // arm's weight along the path (eq. (5.9)) is a function of where the handle is, and
        // follows it unlimited: the reference F_ref − F_g. The law's error is on the total
        // F_p + u, its own output inside it, so the −F_g part is fed forward into u (the
        // force law then tracks F_ref − F_p and sees it cancel): the reference is met at once
        // instead of after the force law's lag.
        let f_g = c
            .gravity_ref
            .filter(|g| g.along_path)
            .map_or(0.0, |g| g.gravity_along_path(&t));
        let (limited, _) = self.reference.step(trig.reference_n);
        let reference = limited - f_g;
        let u_law = if !trig.active && limited.abs() < 1e-12 {
            // no help below the trigger: hold the force law at rest (the arm's weight along
            // the path still carried)
            self.pid.reset();
            self.lp.set_output(0.0);
            -f_g
        } else {
            -f_g + match c.force_law {
                ForceLaw::Pid(_) => {
                    // e = r − (F_p + u), u = α e + β  ⇒  e = (r − F_p − β)/(1 + α)
                    let (alpha, beta) = self.pid.affine();
                    let e = (limited - f_p - beta) / (1.0 + alpha);
                    self.pid.step(e).0
                }
                ForceLaw::LowPass { .. } => self.lp.step(limited - f_p).0,
            }
        };
        // counterbalance blends toward u = −F_g (the robot only carries the arm's weight)
        let s_ref = settings.reference_scale;
        let u_f = if settings.counterbalance {
            s_ref * u_law + (1.0 - s_ref) * (-f_g)
        } else {
            u_law
        };
        self.u_f = u_f;
        // the arm's weight where it rests: its part off the path (normal to the tangent) and
        // its moment about the tip are carried here; its part along the path is the force
        // law's, through the reference of eq. (5.9)
        let w_arm = c.gravity_ref.map_or_else(Vector3::zeros, |g| {
            Vector3::z() * (-g.arm_mass_kg * g.g_m_per_s2)
        });
        let f_carry = -(w_arm - t * w_arm.dot(&t));
        let m_carry = -(r_now * c.arm_rest_in_tip_m).cross(&w_arm);
        let f_tan = t * (u_f - c.tangential_damping_n_s_per_m * v.dot(&t)) + f_carry;
        // orientation hold
        let e_task = task_error(&p, &r_now, &p, &c.rotation_ref);
        let e_rot = Vector3::new(e_task[3], e_task[4], e_task[5]);
        let torque = -e_rot * c.rot_kp_nm_per_rad - w * c.rot_kd_nm_s_per_rad + m_carry;
        let mut singular = false;
        let (tau, wrench) = match c.law {
            HybridLaw::JacobianTranspose => {
                let f = f_radial + f_plane + f_tan;
                let wrench = SVector::<f64, 6>::from([f.x, f.y, f.z, torque.x, torque.y, torque.z]);
                // g(q), or C(q, q̇) q̇ + g(q) in one RNEA pass with q̈ = 0
                let bias = if c.coriolis_compensation {
                    self.model.rnea(&mut self.data, q, qd, &SVector::zeros())
                } else {
                    self.model.gravity(&mut self.data, q)
                };
                (j.transpose() * wrench + bias, wrench)
            }
            HybridLaw::ModelBased {
                omega_rad_per_s: w0,
            } => {
                // eq. (4.43) in the position-controlled directions, K_0 = ω², K_1 = 2ω; Ẍ_d
                // the centripetal acceleration of the circle at the tangential speed
                let (k0, k1) = (w0 * w0, 2.0 * w0);
                let v_t = v.dot(&t);
                let a_radial = n
                    * (k0 * settings.position_gain_sign * deadband(e_p, c.deadband_m)
                        - k1 * v.dot(&n)
                        - v_t * v_t / c.path.radius_m);
                let a_plane = Vector3::y() * (-k0 * e_y - k1 * v.y);
                let alpha = -e_rot * k0 - w * k1;
                let a_lin = a_radial + a_plane;
                let a_x =
                    SVector::<f64, 6>::from([a_lin.x, a_lin.y, a_lin.z, alpha.x, alpha.y, alpha.z]);
                let jd = *self.model.jacobian_dot(&mut self.data, q, qd);
                // eq. (4.41); no inverse: no acceleration (the bias torque)
                let a_q = joint_acceleration(&j, &jd, qd, &a_x, &Dls::NAKAMURA).map_or_else(
                    || {
                        singular = true;
                        SVector::zeros()
                    },
                    |(a, _)| a,
                );
                // eq. (4.48): the force law's a_f along the tangent, through J_gᵀ
                let wrench = SVector::<f64, 6>::from([
                    f_tan.x, f_tan.y, f_tan.z, m_carry.x, m_carry.y, m_carry.z,
                ]);
                // eq. (4.47): D(q) a_q + C(q, q̇) q̇ + g(q), one RNEA pass at q̈ = a_q
                let u_position = self.model.rnea(&mut self.data, q, qd, &a_q);
                (u_position + j.transpose() * wrench, wrench)
            }
        };
        self.last = HybridOutput {
            tau_nm: tau,
            wrench_cmd: wrench,
            radial_error_m: e_p,
            plane_error_m: e_y,
            phase_rad: phase,
            patient_force_n: f_p,
            control_force_n: u_f,
            total_force_n: f_p + u_f,
            reference_n: reference,
            triggered: trig.active,
            tangential_speed_m_per_s: v.dot(&t),
            status: if singular {
                Status::Singular
            } else {
                trig.status
            },
        };
        self.last
    }
}

/// The thesis's force law alone on the tangential force (for 1-D studies of §6.1): the same
/// trigger, reference and PID/low-pass as [`ThesisHybrid`], without the robot.
#[derive(Debug, Clone, Copy)]
pub struct TangentialForceLaw {
    law: ForceLaw,
    pid: Pid,
    lp: LowPass,
    trigger: Trigger,
}

impl TangentialForceLaw {
    /// Configure.
    ///
    /// # Errors
    /// As the PID, low-pass and trigger constructors; [`RehabError::OutOfRange`] naming
    /// `trigger.source.threshold_m_per_s` for a speed trigger, which this law alone, given
    /// only the force, cannot see ([`ThesisHybrid`] gives its trigger the speed).
    pub fn new(law: ForceLaw, trigger: TriggerConfig) -> Result<Self, RehabError> {
        if let TriggerSource::Speed { threshold_m_per_s } = trigger.source {
            return Err(RehabError::out_of_range(
                "trigger.source.threshold_m_per_s",
                threshold_m_per_s,
                "no speed trigger: the force law alone sees no speed (ThesisHybrid's does)",
            ));
        }
        let dt = trigger.dt_s;
        let (pid_cfg, lp) = match law {
            ForceLaw::Pid(p) => (p, LowPass::new(1.0, 1.0, dt)?),
            ForceLaw::LowPass { gain, tau_s } => (
                PidConfig::parallel(0.0, 0.0, 0.0, 1.0, dt),
                LowPass::new(gain, tau_s, dt)?,
            ),
        };
        Ok(Self {
            law,
            pid: Pid::new(pid_cfg)?,
            lp,
            trigger: Trigger::new(trigger)?,
        })
    }

    /// One sample: the patient's force F_p [N] along the path; (u_f [N], triggered, status).
    pub fn step(&mut self, f_p: f64) -> (f64, bool, Status) {
        let trig = self.trigger.step(f_p);
        if trig.status != Status::Ok {
            return (
                self.pid.output().max(self.lp.output()),
                trig.active,
                trig.status,
            );
        }
        if !trig.active {
            self.pid.reset();
            self.lp.set_output(0.0);
            return (0.0, false, Status::Ok);
        }
        let u = match self.law {
            ForceLaw::Pid(_) => {
                let (alpha, beta) = self.pid.affine();
                let e = (trig.reference_n - f_p - beta) / (1.0 + alpha);
                self.pid.step(e).0
            }
            ForceLaw::LowPass { .. } => self.lp.step(trig.reference_n - f_p).0,
        };
        (u, true, Status::Ok)
    }

    /// Trigger switches so far.
    #[must_use]
    pub const fn switches(&self) -> u32 {
        self.trigger.switches()
    }
}
