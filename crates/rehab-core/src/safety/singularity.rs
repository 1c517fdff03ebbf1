//! Singularity-robust control on the UR5 after Sharifi et al. (§§4–5, eqs. (2), (4),
//! (28)–(32)), and their model-free sliding impedance controller (eqs. (6)–(23)).
//!
//! **Regions.** From the UR5's own singularity measures ([`Ur5Singularity`]), normalised by
//! their neighbourhood sizes ε, γ = min(|shoulder|/ε_s, |elbow|/ε_e, |wrist|/ε_w):
//! - Ω0, regular (γ ≥ β): task-level control with J⁻¹ (eq. (4));
//! - Ω1, near singular (α ≤ γ < β): damped least squares J† = (JᵀJ + λ I)⁻¹Jᵀ (eqs. (30)–(31)),
//!   λ = λ_max(1 − (γ/β)²);
//! - Ω2, singular (γ < α): joint-level control (eq. (2)) on a joint reference.
//!
//! **Switching** follows the max-plus switching functions (28)–(29) with hysteresis δ:
//! m_s1 turns on when γ < β and off only when γ > β + δ; m_s2 turns on when γ < α and off
//! only when γ > α + δ. Each crossing of a boundary therefore switches once.
//!
//! **Continuity.** On entering Ω2 the joint reference q_r restarts from the current
//! configuration (the path is re-parameterised, Sharifi §5) and is then integrated by
//! closed-loop inverse kinematics with the damped inverse, q̇_r = J†(q_r)(ẋ_d + K e(q_r));
//! the joint-level law tracks it; on leaving Ω2 the task law resumes from the pose reached.
//! The commanded velocities stay continuous across a switch: both sides use the damped
//! inverse at (nearly) the same configuration. Task commands are saturated in speed, so an
//! unreachable target cannot demand unbounded joint speeds.

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{SMatrix, SVector};

use crate::control::inverse_dynamics::{
    gains_from_omega, joint_acceleration, task_error, Dls, TaskReference,
};
use crate::control::{all_finite, Status};
use crate::error::{non_negative, positive, RehabError};
use crate::robot::ur5::{damped_pseudo_inverse, Ur5Dh, Ur5Singularity};
use crate::robot::{Data, Model};

/// The region a configuration is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Region {
    /// Regular: task-level control.
    Omega0,
    /// Near singular: damped least squares.
    Omega1,
    /// Singular: joint-level control.
    Omega2,
}

/// Region thresholds (normalised measures) and hysteresis.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct RegionConfig {
    /// Neighbourhood sizes ε: shoulder [m], elbow [1], wrist [1].
    pub eps: [f64; 3],
    /// Ω2 boundary α (γ < α: joint level).
    pub alpha: f64,
    /// Ω1 boundary β > α (γ < β: damped least squares).
    pub beta: f64,
    /// Hysteresis δ ≥ 0.
    pub delta: f64,
    /// Largest damping λ_max (of JᵀJ + λ I).
    pub lambda_max: f64,
    /// Largest commanded TCP speed of the task law (feedforward plus error correction)
    /// [m/s]; an unreachable target then cannot ask for unbounded speeds.
    pub max_linear_m_per_s: f64,
    /// Largest commanded angular speed of the task law [rad/s].
    pub max_angular_rad_per_s: f64,
    /// Joint speed limit [rad/s]: a joint command above it is scaled down as a whole
    /// (direction kept, the path is slowed: a time re-parameterisation).
    pub joint_speed_limit_rad_per_s: f64,
}

impl RegionConfig {
    /// Defaults for the UR5: ε = (0.05 m, 0.2, 0.2), α = 0.15, β = 1, δ = 0.1, λ_max = 0.02,
    /// task speed at most 0.5 m/s and 1 rad/s, joint commands at most 0.9π rad/s (the UR5
    /// limit is π).
    #[must_use]
    pub const fn ur5() -> Self {
        Self {
            eps: [0.05, 0.2, 0.2],
            alpha: 0.15,
            beta: 1.0,
            delta: 0.1,
            lambda_max: 0.02,
            max_linear_m_per_s: 0.5,
            max_angular_rad_per_s: 1.0,
            joint_speed_limit_rad_per_s: 0.9 * core::f64::consts::PI,
        }
    }

    /// Check every field.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn validate(&self) -> Result<(), RehabError> {
        for e in self.eps {
            positive("eps", e)?;
        }
        positive("alpha", self.alpha)?;
        if !(self.beta > self.alpha) {
            return Err(RehabError::out_of_range("beta", self.beta, "beta > alpha"));
        }
        non_negative("delta", self.delta)?;
        positive("lambda_max", self.lambda_max)?;
        positive("max_linear_m_per_s", self.max_linear_m_per_s)?;
        positive("max_angular_rad_per_s", self.max_angular_rad_per_s)?;
        positive(
            "joint_speed_limit_rad_per_s",
            self.joint_speed_limit_rad_per_s,
        )?;
        Ok(())
    }
}

/// The switching functions m_s1, m_s2 of Sharifi et al. eqs. (28)–(29) with hysteresis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switching {
    cfg: RegionConfig,
    ms1: bool,
    ms2: bool,
    switches: u32,
}

impl Switching {
    /// Start in Ω0.
    #[must_use]
    pub const fn new(cfg: RegionConfig) -> Self {
        Self {
            cfg,
            ms1: false,
            ms2: false,
            switches: 0,
        }
    }

    /// Update with the normalised measure γ; returns the region.
    pub fn update(&mut self, gamma: f64) -> Region {
        let c = self.cfg;
        let g = gamma.abs();
        // m_s1 = sgn(β − |γ|) ⊕ 0, held until |γ| > β + δ
        let ms1 = if self.ms1 {
            g <= c.beta + c.delta
        } else {
            g < c.beta
        };
        // m_s2 = m_s2(t⁻)^{sgn(α+δ−|γ|)⊕0} ⊕ sgn(α − |γ|) ⊕ 0
        let ms2 = if self.ms2 {
            g <= c.alpha + c.delta
        } else {
            g < c.alpha
        };
        if ms1 != self.ms1 || ms2 != self.ms2 {
            self.switches += 1;
        }
        self.ms1 = ms1 || ms2;
        self.ms2 = ms2;
        self.region()
    }

    /// Current region.
    #[must_use]
    pub const fn region(&self) -> Region {
        if self.ms2 {
            Region::Omega2
        } else if self.ms1 {
            Region::Omega1
        } else {
            Region::Omega0
        }
    }

    /// Number of region changes so far.
    #[must_use]
    pub const fn switches(&self) -> u32 {
        self.switches
    }

    /// The damping λ of the current region at γ.
    #[must_use]
    pub fn lambda(&self, gamma: f64) -> f64 {
        if self.ms1 || self.ms2 {
            let r = (gamma.abs() / self.cfg.beta).min(1.0);
            self.cfg.lambda_max * (1.0 - r * r).max(0.05)
        } else {
            0.0
        }
    }
}

/// Scale the linear and angular parts of a twist to at most `v_max` [m/s] and `w_max`
/// [rad/s].
#[must_use]
pub fn saturate_twist(t: &SVector<f64, 6>, v_max: f64, w_max: f64) -> SVector<f64, 6> {
    let v = SVector::<f64, 3>::from([t[0], t[1], t[2]]);
    let w = SVector::<f64, 3>::from([t[3], t[4], t[5]]);
    let sv = if v.norm() > v_max {
        v_max / v.norm()
    } else {
        1.0
    };
    let sw = if w.norm() > w_max {
        w_max / w.norm()
    } else {
        1.0
    };
    SVector::from([
        t[0] * sv,
        t[1] * sv,
        t[2] * sv,
        t[3] * sw,
        t[4] * sw,
        t[5] * sw,
    ])
}

/// The normalised measure γ of the UR5 at q.
#[must_use]
pub fn normalized_measure(dh: &Ur5Dh, q: &SVector<f64, 6>, eps: &[f64; 3]) -> f64 {
    Ur5Singularity::at(dh, q).normalized_min(eps)
}

/// Output of the singularity-robust laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustOutput {
    /// Joint command: velocities [rad/s] ([`SingularityRobustRate`]) or torques [N·m]
    /// ([`SingularityRobust`]).
    pub command: SVector<f64, 6>,
    /// Region.
    pub region: Region,
    /// Normalised singularity measure γ.
    pub gamma: f64,
    /// Task error norm, position part [m].
    pub position_error_m: f64,
    /// Task error norm, orientation part [rad].
    pub orientation_error_rad: f64,
    /// Health.
    pub status: Status,
}

/// Velocity-level (resolved-rate) singularity-robust control: the command for a robot with a
/// joint velocity interface, q̇ = J⁻¹(ẋ_d + K e) in Ω0, J†(ẋ_d + K e) in Ω1, and joint-level
/// tracking of the CLIK reference q̇ = q̇_r + K_q (q_r − q) in Ω2.
#[derive(Debug, Clone)]
pub struct SingularityRobustRate {
    dh: Ur5Dh,
    model: Model<6>,
    data: Data<6>,
    sw: Switching,
    k_task: f64,
    k_joint: f64,
    dt_s: f64,
    q_ref: SVector<f64, 6>,
    started: bool,
    last: SVector<f64, 6>,
}

impl SingularityRobustRate {
    /// Configure: task gain K [1/s], joint gain K_q [1/s], period [s].
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field.
    pub fn new(
        model: Model<6>,
        dh: Ur5Dh,
        regions: RegionConfig,
        k_task: f64,
        k_joint: f64,
        dt_s: f64,
    ) -> Result<Self, RehabError> {
        regions.validate()?;
        positive("k_task", k_task)?;
        positive("k_joint", k_joint)?;
        positive("dt_s", dt_s)?;
        let data = Data::new(&model);
        Ok(Self {
            dh,
            model,
            data,
            sw: Switching::new(regions),
            k_task,
            k_joint,
            dt_s,
            q_ref: SVector::zeros(),
            started: false,
            last: SVector::zeros(),
        })
    }

    /// Region switches so far.
    #[must_use]
    pub const fn switches(&self) -> u32 {
        self.sw.switches()
    }

    /// One period.
    pub fn step(&mut self, q: &SVector<f64, 6>, r: &TaskReference) -> RobustOutput {
        if !(all_finite(q.as_slice())
            && all_finite(r.position_m.as_slice())
            && all_finite(r.rotation.as_slice())
            && all_finite(r.twist.as_slice()))
        {
            return RobustOutput {
                command: self.last,
                region: self.sw.region(),
                gamma: 0.0,
                position_error_m: 0.0,
                orientation_error_rad: 0.0,
                status: Status::NonFiniteInput,
            };
        }
        // Re-parameterise: outside Ω2 the joint reference is the current configuration, so
        // on entering Ω2 the joint-level law starts from where the robot is (Sharifi §5).
        if !self.started || self.sw.region() != Region::Omega2 {
            self.q_ref = *q;
            self.started = true;
        }
        let lam_max = self.sw.cfg.lambda_max;
        // CLIK joint reference with the damped inverse, always integrated (continuity)
        let jr = *self.model.jacobian(&mut self.data, &self.q_ref);
        let er = task_error(
            &self.data.tip_pos,
            &self.data.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let gr = normalized_measure(&self.dh, &self.q_ref, &self.sw.cfg.eps);
        let lam_r = lam_max * (1.0 - (gr / self.sw.cfg.beta).min(1.0).powi(2)).max(0.05);
        let (vmax, wmax) = (
            self.sw.cfg.max_linear_m_per_s,
            self.sw.cfg.max_angular_rad_per_s,
        );
        let xdot_r = saturate_twist(&(r.twist - er * self.k_task), vmax, wmax);
        let qd_ref = damped_pseudo_inverse(&jr, lam_r).map_or(SVector::zeros(), |ji| ji * xdot_r);
        self.q_ref += qd_ref * self.dt_s;
        // the actual configuration
        let j = *self.model.jacobian(&mut self.data, q);
        let e = task_error(
            &self.data.tip_pos,
            &self.data.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let gamma = normalized_measure(&self.dh, q, &self.sw.cfg.eps);
        let region = self.sw.update(gamma);
        let xdot = saturate_twist(&(r.twist - e * self.k_task), vmax, wmax);
        let (cmd, status) = match region {
            Region::Omega0 => match j.try_inverse() {
                Some(ji) => (ji * xdot, Status::Ok),
                None => (qd_ref, Status::Singular),
            },
            Region::Omega1 => {
                let lam = self.sw.lambda(gamma);
                (
                    damped_pseudo_inverse(&j, lam).map_or(qd_ref, |ji| ji * xdot),
                    Status::Singular,
                )
            }
            Region::Omega2 => (qd_ref + (self.q_ref - q) * self.k_joint, Status::Singular),
        };
        let peak = cmd.abs().max();
        let lim = self.sw.cfg.joint_speed_limit_rad_per_s;
        let cmd = if peak > lim { cmd * (lim / peak) } else { cmd };
        self.last = cmd;
        RobustOutput {
            command: cmd,
            region,
            gamma,
            position_error_m: SVector::<f64, 3>::from([e[0], e[1], e[2]]).norm(),
            orientation_error_rad: SVector::<f64, 3>::from([e[3], e[4], e[5]]).norm(),
            status,
        }
    }
}

/// Torque-level singularity-robust control (Sharifi et al. eq. (32)):
/// u = (1 − m_s2) u_d + m_s2 u_j, u_d = M J†(ẍ_d − J̇q̇ + K_V ė + K_P e) + C q̇ + g (eqs. (4),
/// (30)) with J† = J⁻¹ in Ω0, u_j = M(q̈_r + K_V ė_q + K_P e_q) + C q̇ + g (eq. (2)) on the CLIK
/// joint reference.
#[derive(Debug, Clone)]
pub struct SingularityRobust {
    rate: SingularityRobustRate,
    kp_x: SVector<f64, 6>,
    kv_x: SVector<f64, 6>,
    kp_q: SVector<f64, 6>,
    kv_q: SVector<f64, 6>,
    qd_ref_prev: SVector<f64, 6>,
    last: SVector<f64, 6>,
}

impl SingularityRobust {
    /// Configure with task and joint natural frequencies [rad/s] (K_P = ω², K_V = 2ω).
    ///
    /// # Errors
    /// As [`SingularityRobustRate::new`] and [`gains_from_omega`].
    pub fn new(
        model: Model<6>,
        dh: Ur5Dh,
        regions: RegionConfig,
        omega_task: SVector<f64, 6>,
        omega_joint: SVector<f64, 6>,
        dt_s: f64,
    ) -> Result<Self, RehabError> {
        let (kp_x, kv_x) = gains_from_omega(&omega_task)?;
        let (kp_q, kv_q) = gains_from_omega(&omega_joint)?;
        let rate =
            SingularityRobustRate::new(model, dh, regions, omega_task[0], omega_joint[0], dt_s)?;
        Ok(Self {
            rate,
            kp_x,
            kv_x,
            kp_q,
            kv_q,
            qd_ref_prev: SVector::zeros(),
            last: SVector::zeros(),
        })
    }

    /// Region switches so far.
    #[must_use]
    pub const fn switches(&self) -> u32 {
        self.rate.switches()
    }

    /// One period: joint state and task reference in, torques out.
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        r: &TaskReference,
    ) -> RobustOutput {
        let mut o = self.rate.step(q, r);
        if o.status == Status::NonFiniteInput || !all_finite(qd.as_slice()) {
            o.command = self.last;
            o.status = Status::NonFiniteInput;
            return o;
        }
        let rr = &mut self.rate;
        let m = *rr.model.crba(&mut rr.data, q);
        let bias = rr.model.rnea(&mut rr.data, q, qd, &SVector::zeros());
        let jd = *rr.model.jacobian_dot(&mut rr.data, q, qd);
        let j = rr.data.jacobian;
        let e = task_error(
            &rr.data.tip_pos,
            &rr.data.tip_rot,
            &r.position_m,
            &r.rotation,
        );
        let ed = j * qd - r.twist;
        let tau = match o.region {
            Region::Omega0 | Region::Omega1 => {
                let lam = if o.region == Region::Omega0 {
                    0.0
                } else {
                    rr.sw.lambda(o.gamma)
                };
                let a_x = r.accel - self.kv_x.component_mul(&ed) - self.kp_x.component_mul(&e);
                let dls = Dls::Given {
                    lambda_sq: lam,
                    fallback_sq: rr.sw.cfg.lambda_max,
                };
                let a_q = joint_acceleration(&j, &jd, qd, &a_x, &dls)
                    .map_or_else(SVector::zeros, |(a, _)| a);
                m * a_q + bias
            }
            Region::Omega2 => {
                // joint reference velocity and acceleration from the CLIK integrator
                // the rate law's joint-level command is the reference velocity
                let qdr = rr.last;
                let qddr = (qdr - self.qd_ref_prev) / rr.dt_s;
                let a_q = qddr
                    + self.kv_q.component_mul(&(qdr - qd))
                    + self.kp_q.component_mul(&(rr.q_ref - q));
                m * a_q + bias
            }
        };
        self.qd_ref_prev = rr.last;
        self.last = tau;
        o.command = tau;
        o
    }
}

/// Configuration of [`SlidingImpedance`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct SlidingImpedanceConfig {
    /// Desired impedance per joint, as K_d = M_d⁻¹C_d [1/s] and K_p = M_d⁻¹G_d [1/s²] (eq. (9)).
    pub kd: SVector<f64, 6>,
    /// K_p [1/s²].
    pub kp: SVector<f64, 6>,
    /// K_f = M_d⁻¹ [1/(kg·m²)].
    pub kf: SVector<f64, 6>,
    /// Switching gains K1 ≥ k_M [kg·m²], K2 ≥ k_C, K3 ≥ k_G + k_d [N·m] (eq. (22)).
    pub k1: SVector<f64, 6>,
    /// K2 [kg·m²].
    pub k2: SVector<f64, 6>,
    /// K3 [N·m].
    pub k3: SVector<f64, 6>,
    /// Feedback gain K [N·m·s/rad] (eq. (23)).
    pub k: SVector<f64, 6>,
    /// The boundary layer's gain β [N·m·s/rad]: sgn(z̄_i) of eq. (21) is replaced by
    /// sat(z̄_i/φ_i) with φ_i = max(`boundary_layer`_i, g_i/β_i), g_i the switching gain
    /// K1‖q̈_r‖ + K2‖q̇‖‖q̇_r‖ + K3 of the step. Inside the layer the switching term is the
    /// linear −β z̄, whatever g: the layer widens with the gain so that the sampled loop sees
    /// β + K, not K3/φ (Slotine & Li's balance of the layer with the gain, applied at the
    /// sampling rate). See [`SlidingImpedanceConfig::for_model`] for how it is chosen.
    pub layer_gain: SVector<f64, 6>,
    /// The layer's least thickness φ₀ [rad/s].
    pub boundary_layer: SVector<f64, 6>,
    /// The conditional integrator's rate λ_I [1/s] (0: none): inside the layer, σ̇_i = z̄_i
    /// and τ_i gets −λ_I,i (β_i + K_i) σ_i, its size held within the switching gain g_i
    /// (Seshagiri & Khalil's conditional integrator for a boundary layer). The layer alone
    /// leaves z̄ = (what the switching should reject)/(β + K), a steady error the wrist's
    /// small sampled gains make large; the integrator takes z̄ to 0 there, the desired
    /// impedance of eq. (9), and outside the layer it is held, so Theorem 1 holds as before.
    pub integral_rate: SVector<f64, 6>,
    /// The model's bounds the switching gains are checked against (eq. (22)).
    pub bounds: ModelBounds,
    /// k_d,i [N·m]: the bound on the interaction torque's measurement error |τ̂_d,i − τ_d,i|
    /// per joint (Sharifi et al. Assumption 1, componentwise).
    pub k_d_nm: SVector<f64, 6>,
    /// Accept switching gains below the bounds of eq. (22) (default false: refused, naming
    /// the gain and its bound). Below them, Theorem 1 does not hold.
    pub accept_gains_below_bounds: bool,
    /// Period [s].
    pub dt_s: f64,
}

/// The model bounds of Sharifi et al. Property 3 that the switching gains must cover: as the
/// paper states them, ‖M(q)‖ ≤ k_M, ‖C(q, q̇)‖ ≤ k_C ‖q̇‖ (C in Christoffel form, as eq. (35)
/// uses it) and ‖G(q)‖ ≤ k_G (spectral and Euclidean norms), and per joint, the rows'
/// ‖M_i·(q)‖ ≤ k_M,i, ‖C_i·(q, q̇)‖ ≤ k_C,i ‖q̇‖, |G_i(q)| ≤ k_G,i.
///
/// The per-joint bounds are eq. (22) in componentwise form: bounding eq. (34)'s
/// z̄ᵀ(M q̈_r + C q̇_r + G − τ̃_d) by Σ_i |z̄_i| (k_M,i‖q̈_r‖ + k_C,i‖q̇‖‖q̇_r‖ + k_G,i + k_d,i)
/// instead of by ‖z̄‖(k_M‖q̈_r‖ + …) as eq. (35) does, Theorem 1's Ẇ ≤ −z̄ᵀKz̄ (eq. (37))
/// follows from k_{1,i} ≥ k_M,i, k_{2,i} ≥ k_C,i, k_{3,i} ≥ k_G,i + k_d,i. Each row bound is
/// at most the paper's norm bound, so the paper's gains meet them too; a wrist, whose row
/// of M and gravity torque are small, then needs small switching gains, which its small
/// inertia can take at a sampled rate.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ModelBounds {
    /// k_M [kg·m²], the paper's.
    pub k_m: f64,
    /// k_C [kg·m²] (per rad/s of ‖q̇‖, giving N·m per (rad/s)²), the paper's.
    pub k_c: f64,
    /// k_G [N·m], the paper's.
    pub k_g: f64,
    /// k_M,i [kg·m²]: the largest ‖M_i·(q)‖, row i.
    pub joint_k_m: SVector<f64, 6>,
    /// k_C,i [kg·m²]: the largest ‖C_i·(q, u)‖ over unit u.
    pub joint_k_c: SVector<f64, 6>,
    /// k_G,i [N·m]: the largest |G_i(q)|.
    pub joint_k_g: SVector<f64, 6>,
    /// The largest distance from joint i's axis to the model's tip, ‖J_v,i(q)‖ [m]: the
    /// lever of a force error at the tip on joint i (for k_d,i).
    pub reach_m: SVector<f64, 6>,
    /// The least apparent inertia of each joint, min over q of 1/(M⁻¹(q))_ii [kg·m²]: the
    /// inertia a torque on joint i alone meets with the other joints free. It limits the
    /// velocity-feedback gain a sampled loop can take on that joint.
    pub apparent_inertia_min: SVector<f64, 6>,
}

/// The samples [`ModelBounds::of_model`] takes: configurations, and joint-velocity
/// directions per configuration.
pub const BOUND_SAMPLES: (usize, usize) = (600, 12);

/// The margin [`ModelBounds::of_model`] puts on its sampled maxima (and under its minima).
pub const BOUND_MARGIN: f64 = 1.1;

/// The workspace samples of [`ModelBounds::of_model`]: configurations uniform in each
/// joint's range clipped to ±π, and joint-velocity directions.
fn workspace_samples_of(
    model: &Model<6>,
) -> (
    [SVector<f64, 6>; BOUND_SAMPLES.0],
    [SVector<f64, 6>; BOUND_SAMPLES.1],
) {
    let mut u = Uniform(0x2545_f491_4f6c_dd1d);
    let mut qs = [SVector::<f64, 6>::zeros(); BOUND_SAMPLES.0];
    for q in &mut qs {
        for (i, j) in model.joints().iter().enumerate() {
            let pi = core::f64::consts::PI;
            let (lo, hi) = (j.lower_rad.max(-pi), j.upper_rad.min(pi));
            q[i] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * u.next();
        }
    }
    let mut us = [SVector::<f64, 6>::zeros(); BOUND_SAMPLES.1];
    for d in &mut us {
        *d = SVector::from_fn(|_, _| u.next());
    }
    (qs, us)
}

/// A xorshift64 stream of uniform numbers in [−1, 1): deterministic samples for the bounds.
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        #[allow(clippy::cast_precision_loss)]
        let u = (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * u - 1.0
    }
}

impl ModelBounds {
    /// For a 6-joint arm (the sliding impedance's): the largest ‖M(q)‖₂, ‖C(q, u)‖₂ and
    /// ‖G(q)‖, and the least 1/(M⁻¹)_ii, over the configurations `qs` [rad] and, for
    /// k_C, the unit joint-velocity directions `us` (normalised here), times `margin` (≥ 1;
    /// the inertias divided by its square, as their minima converge slowest): a sampled maximum estimates the bound from below, the
    /// margin covers what the samples missed. Non-finite samples are skipped.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `margin` (below 1 or not finite), `qs` or `us`
    /// (empty); [`RehabError::Numerical`] for a mass matrix that does not invert.
    pub fn sampled(
        model: &Model<6>,
        qs: &[SVector<f64, 6>],
        us: &[SVector<f64, 6>],
        margin: f64,
    ) -> Result<Self, RehabError> {
        if !(margin.is_finite() && margin >= 1.0) {
            return Err(RehabError::out_of_range("margin", margin, ">= 1"));
        }
        for (name, n) in [("qs", qs.len()), ("us", us.len())] {
            if n == 0 {
                return Err(RehabError::out_of_range(name, 0.0, "at least one sample"));
            }
        }
        let mut data = Data::new(model);
        let z = SVector::<f64, 6>::zeros();
        let mut b = Self {
            k_m: 0.0,
            k_c: 0.0,
            k_g: 0.0,
            joint_k_m: z,
            joint_k_c: z,
            joint_k_g: z,
            reach_m: z,
            apparent_inertia_min: SVector::repeat(f64::INFINITY),
        };
        for q in qs.iter().filter(|q| all_finite(q.as_slice())) {
            let m = *model.crba(&mut data, q);
            b.k_m = b.k_m.max(m.symmetric_eigenvalues().amax());
            for i in 0..6 {
                b.joint_k_m[i] = b.joint_k_m[i].max(m.row(i).norm());
            }
            let mi = m.try_inverse().ok_or(RehabError::Numerical {
                what: "the mass matrix M(q) of the bounds",
            })?;
            let g = model.gravity(&mut data, q);
            b.k_g = b.k_g.max(g.norm());
            let j = *model.jacobian(&mut data, q);
            for i in 0..6 {
                b.apparent_inertia_min[i] = b.apparent_inertia_min[i].min(1.0 / mi[(i, i)]);
                b.joint_k_g[i] = b.joint_k_g[i].max(g[i].abs());
                b.reach_m[i] = b.reach_m[i].max(j.fixed_view::<3, 1>(0, i).norm());
            }
            for u in us
                .iter()
                .filter(|u| u.norm() > 0.0 && all_finite(u.as_slice()))
            {
                let c = *model.coriolis(&mut data, q, &u.normalize());
                b.k_c = b.k_c.max(c.singular_values().max());
            }
            // C is linear in q̇: row i of C(q, u) is Σ_k u_k row i of C(q, e_k), so its
            // largest norm over unit u is the largest singular value of that map, exact
            let mut basis = [SMatrix::<f64, 6, 6>::zeros(); 6];
            for (k, c) in basis.iter_mut().enumerate() {
                *c = *model.coriolis(&mut data, q, &SVector::<f64, 6>::ith(k, 1.0));
            }
            for i in 0..6 {
                let map = SMatrix::<f64, 6, 6>::from_fn(|j, k| basis[k][(i, j)]);
                b.joint_k_c[i] = b.joint_k_c[i].max(map.singular_values().max());
            }
        }
        // a matrix's spectral norm is at least each row's norm: the sampled k_C is lifted to
        // the largest exact row bound
        b.k_c = b.k_c.max(b.joint_k_c.max());
        Ok(Self {
            k_m: b.k_m * margin,
            k_c: b.k_c * margin,
            k_g: b.k_g * margin,
            joint_k_m: b.joint_k_m * margin,
            joint_k_c: b.joint_k_c * margin,
            joint_k_g: b.joint_k_g * margin,
            reach_m: b.reach_m * margin,
            apparent_inertia_min: b.apparent_inertia_min / (margin * margin),
        })
    }

    /// [`ModelBounds::sampled`] over the model's whole workspace: [`BOUND_SAMPLES`]
    /// configurations drawn uniformly in each joint's range (clipped to ±π, where M, C and G
    /// repeat), the directions uniform on the sphere's cube, with the margin
    /// [`BOUND_MARGIN`]. Deterministic: the same model gives the same bounds.
    ///
    /// # Errors
    /// As [`ModelBounds::sampled`].
    pub fn of_model(model: &Model<6>) -> Result<Self, RehabError> {
        let (qs, us) = workspace_samples_of(model);
        Self::sampled(model, &qs, &us, BOUND_MARGIN)
    }

    fn check(&self) -> Result<(), RehabError> {
        for (n, v) in [
            ("bounds.k_m", self.k_m),
            ("bounds.k_c", self.k_c),
            ("bounds.k_g", self.k_g),
        ] {
            non_negative(n, v)?;
        }
        for i in 0..6 {
            for (n, v) in [
                ("bounds.joint_k_m", self.joint_k_m[i]),
                ("bounds.joint_k_c", self.joint_k_c[i]),
                ("bounds.joint_k_g", self.joint_k_g[i]),
                ("bounds.reach_m", self.reach_m[i]),
            ] {
                non_negative(n, v)?;
            }
            positive("bounds.apparent_inertia_min", self.apparent_inertia_min[i])?;
        }
        Ok(())
    }
}

/// The sampled loop gain inside the layer, ρ(dt·M⁻¹(q)·(β + K)) at its worst over the
/// workspace, that [`SlidingImpedanceConfig::for_model`] tunes β + K to: z̄ₙ₊₁ = (I − A) z̄ₙ
/// is stable for ρ(A) < 2, and with one sample of delay for ρ(A) < 1; 0.5 leaves a factor 2
/// for what the samples missed and the model got wrong.
pub const LAYER_LOOP_GAIN: f64 = 0.5;

/// The share of that feedback given to K (eq. (23)); the rest is the layer's β.
pub const FEEDBACK_SHARE: f64 = 0.2;

/// The F/T sensor's force error [N] the default k_d is made of (Assumption 1).
pub const FORCE_ERROR_N: f64 = 2.0;

/// The F/T sensor's moment error [N·m] the default k_d is made of (Assumption 1).
pub const MOMENT_ERROR_NM: f64 = 0.2;

impl SlidingImpedanceConfig {
    /// The default tuning for `model` at period `dt_s` [s], derived from the model's bounds
    /// ([`ModelBounds::of_model`]):
    /// - the desired impedance, the same on every joint: critically damped K_d = 30 1/s,
    ///   K_p = 100 1/s² (K_d² ≥ 4K_p, Sharifi et al. eq. (10)), K_f = 1;
    /// - the measurement error per joint, k_d,i = [`FORCE_ERROR_N`]·reach_i +
    ///   [`MOMENT_ERROR_NM`] (Assumption 1);
    /// - the switching gains at their per-joint bounds (eq. (22), componentwise, see
    ///   [`ModelBounds`]): K1_i = k_M,i, K2_i = k_C,i, K3_i = k_G,i + k_d,i;
    /// - per joint, the velocity feedback the layer and K give together,
    ///   β_i + K_i ∝ I_min,i/dt, scaled so that the layer's sampled loop gain
    ///   ([`SlidingImpedanceConfig::layer_loop_gain`]) is [`LAYER_LOOP_GAIN`] at its worst
    ///   over the workspace samples, with K_i its [`FEEDBACK_SHARE`]: the wrist's small
    ///   inertias (a few 0.001 kg·m²) take a few N·m·s/rad at 1 ms, the shoulder's over 100. A switching torque g on a wrist moves it by g·dt/I in one sample;
    ///   the layer φ_i = g_i/β_i is then wider than that step, so the sampled sgn does not
    ///   chatter;
    /// - the layer's floor φ₀ = 1e-3 rad/s;
    /// - the conditional integrator at λ_I = 10 1/s, below the impedance's slower root E
    ///   and far below the layer's sampled bandwidth.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `dt_s`; those of [`ModelBounds::of_model`].
    pub fn for_model(model: &Model<6>, dt_s: f64) -> Result<Self, RehabError> {
        positive("dt_s", dt_s)?;
        Self::from_bounds(model, ModelBounds::of_model(model)?, dt_s)
    }

    /// [`SlidingImpedanceConfig::for_model`] on bounds `b` already computed for `model` (a
    /// caller that builds several controllers on one model samples it once).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `dt_s` or a field of `b`;
    /// [`RehabError::Numerical`] for a mass matrix that does not factor.
    pub fn from_bounds(model: &Model<6>, b: ModelBounds, dt_s: f64) -> Result<Self, RehabError> {
        positive("dt_s", dt_s)?;
        b.check()?;
        let k_d = b.reach_m * FORCE_ERROR_N + SVector::repeat(MOMENT_ERROR_NM);
        let total = b.apparent_inertia_min / dt_s;
        let mut c = Self {
            kd: SVector::repeat(30.0),
            kp: SVector::repeat(100.0),
            kf: SVector::repeat(1.0),
            k1: b.joint_k_m,
            k2: b.joint_k_c,
            k3: b.joint_k_g + k_d,
            k: total * FEEDBACK_SHARE,
            layer_gain: total * (1.0 - FEEDBACK_SHARE),
            boundary_layer: SVector::repeat(1e-3),
            integral_rate: SVector::repeat(3.0),
            bounds: b,
            k_d_nm: k_d,
            accept_gains_below_bounds: false,
            dt_s,
        };
        // scale β + K so that the loop gain's worst over the workspace is LAYER_LOOP_GAIN
        let mut data = Data::new(model);
        let mut worst = 0.0f64;
        for q in &workspace_samples_of(model).0 {
            worst = worst.max(c.layer_loop_gain(model, &mut data, q)?);
        }
        let scale = LAYER_LOOP_GAIN / worst;
        c.k *= scale;
        c.layer_gain *= scale;
        Ok(c)
    }

    /// The spectral radius of dt·M⁻¹(q)·diag(β + K) at `q`: the sampled loop's gain inside
    /// the layer, which must stay below 1 (one sample of delay) for the loop to be stable.
    ///
    /// # Errors
    /// [`RehabError::Numerical`] for a mass matrix that does not invert.
    pub fn layer_loop_gain(
        &self,
        model: &Model<6>,
        data: &mut Data<6>,
        q: &SVector<f64, 6>,
    ) -> Result<f64, RehabError> {
        let m = *model.crba(data, q);
        let ch = m.cholesky().ok_or(RehabError::Numerical {
            what: "the mass matrix M(q) of the layer's loop gain",
        })?;
        // dt·M⁻¹G is similar to dt·G^½ M⁻¹ G^½, symmetric
        let g_half =
            SMatrix::<f64, 6, 6>::from_diagonal(&(self.layer_gain + self.k).map(libm::sqrt));
        let a = g_half * ch.inverse() * g_half * self.dt_s;
        Ok(a.symmetric_eigenvalues().amax())
    }
}

/// The model-free sliding impedance controller of Sharifi et al. eqs. (16)–(23):
/// τ = τ_s + τ_f + τ̂_d, with Υ, E from Υ + E = K_d, EΥ = K_p (eq. (10), constant), the
/// filter τ̂_l' + E τ̂_l = K_f τ̂_d (18), q̇_r = q̇_d − Υ e − τ̂_l (17), z̄ = q̇ − q̇_r (20),
/// τ_s = −(K1‖q̈_r‖ + K2‖q̇‖‖q̇_r‖ + K3) sat(z̄/φ) (21, with the boundary layer of
/// [`SlidingImpedanceConfig::layer_gain`]) and τ_f = −K z̄ (23). It needs only the bounds
/// k_M, k_C, k_G of the model (eq. (22)), not the model; outside the layer, Theorem 1's
/// W = ½ z̄ᵀ M(q) z̄ (eq. (33)) does not increase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingImpedance {
    cfg: SlidingImpedanceConfig,
    upsilon: SVector<f64, 6>,
    e_gain: SVector<f64, 6>,
    tau_l: SVector<f64, 6>,
    qd_r_prev: SVector<f64, 6>,
    started: bool,
    last: SVector<f64, 6>,
    z: SVector<f64, 6>,
    phi: SVector<f64, 6>,
    sigma: SVector<f64, 6>,
}

impl SlidingImpedance {
    /// Configure. Υ and E are the roots of λ² − K_d λ + K_p = 0 (real and positive: needs
    /// K_d² ≥ 4 K_p, an overdamped or critically damped impedance). The switching gains must
    /// meet eq. (22) against `cfg.bounds` on every joint (componentwise, see
    /// [`ModelBounds`]), unless
    /// `cfg.accept_gains_below_bounds`.
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming the field (`kd` when K_d² < 4 K_p);
    /// [`RehabError::BelowBound`] naming the switching gain, its joint and its bound.
    pub fn new(cfg: SlidingImpedanceConfig) -> Result<Self, RehabError> {
        positive("dt_s", cfg.dt_s)?;
        cfg.bounds.check()?;
        let mut upsilon = SVector::zeros();
        let mut e_gain = SVector::zeros();
        for i in 0..6 {
            positive("kd", cfg.kd[i])?;
            positive("kp", cfg.kp[i])?;
            positive("kf", cfg.kf[i])?;
            for (n, v) in [
                ("k1", cfg.k1[i]),
                ("k2", cfg.k2[i]),
                ("k3", cfg.k3[i]),
                ("k", cfg.k[i]),
            ] {
                non_negative(n, v)?;
            }
            non_negative("k_d_nm", cfg.k_d_nm[i])?;
            positive("layer_gain", cfg.layer_gain[i])?;
            positive("boundary_layer", cfg.boundary_layer[i])?;
            non_negative("integral_rate", cfg.integral_rate[i])?;
            let b = &cfg.bounds;
            for (field, value, bound_name, bound) in [
                ("k1", cfg.k1[i], "k_M,i", b.joint_k_m[i]),
                ("k2", cfg.k2[i], "k_C,i", b.joint_k_c[i]),
                (
                    "k3",
                    cfg.k3[i],
                    "k_G,i + k_d,i",
                    b.joint_k_g[i] + cfg.k_d_nm[i],
                ),
            ] {
                if value < bound && !cfg.accept_gains_below_bounds {
                    return Err(RehabError::BelowBound {
                        field,
                        joint: i,
                        value,
                        bound_name,
                        bound,
                    });
                }
            }
            let disc = cfg.kd[i] * cfg.kd[i] - 4.0 * cfg.kp[i];
            if disc < 0.0 {
                return Err(RehabError::out_of_range(
                    "kd",
                    cfg.kd[i],
                    "kd^2 >= 4 kp (real Upsilon, E)",
                ));
            }
            let s = libm::sqrt(disc);
            upsilon[i] = 0.5 * (cfg.kd[i] + s);
            e_gain[i] = 0.5 * (cfg.kd[i] - s);
        }
        Ok(Self {
            cfg,
            upsilon,
            e_gain,
            tau_l: SVector::zeros(),
            qd_r_prev: SVector::zeros(),
            started: false,
            last: SVector::zeros(),
            z: SVector::zeros(),
            phi: cfg.boundary_layer,
            sigma: SVector::zeros(),
        })
    }

    /// The configuration.
    #[must_use]
    pub const fn config(&self) -> &SlidingImpedanceConfig {
        &self.cfg
    }

    /// Bumpless transfer: start the integrator so that its torque is `tau` [N·m] (e.g. the
    /// torque the arm was held with before this controller took over). Joints without an
    /// integrator are left as they are.
    pub fn preload(&mut self, tau: &SVector<f64, 6>) {
        let c = &self.cfg;
        for i in 0..6 {
            let ki = c.integral_rate[i] * (c.layer_gain[i] + c.k[i]);
            if ki > 0.0 && tau[i].is_finite() {
                self.sigma[i] = -tau[i] / ki;
            }
        }
    }

    /// The last step's sliding variable z̄ = q̇ − q̇_r [rad/s] (eq. (20)) and boundary layer
    /// φ [rad/s]: joint i is outside the layer when |z̄_i| > φ_i, where τ_s is eq. (21)'s sgn.
    #[must_use]
    pub const fn sliding(&self) -> (SVector<f64, 6>, SVector<f64, 6>) {
        (self.z, self.phi)
    }

    /// One period: joint state, the rest trajectory (q_d, q̇_d) and the estimated interaction
    /// torque τ̂_d [N·m] (e.g. Jᵀ F from the F/T sensor).
    pub fn step(
        &mut self,
        q: &SVector<f64, 6>,
        qd: &SVector<f64, 6>,
        q_d: &SVector<f64, 6>,
        qd_d: &SVector<f64, 6>,
        tau_d_hat: &SVector<f64, 6>,
    ) -> (SVector<f64, 6>, Status) {
        if !(all_finite(q.as_slice())
            && all_finite(qd.as_slice())
            && all_finite(q_d.as_slice())
            && all_finite(qd_d.as_slice())
            && all_finite(tau_d_hat.as_slice()))
        {
            return (self.last, Status::NonFiniteInput);
        }
        let c = &self.cfg;
        let dt = c.dt_s;
        // (18): τ̂_l' = K_f τ̂_d − E τ̂_l, exact for a held input
        for i in 0..6 {
            let a = libm::exp(-self.e_gain[i] * dt);
            let target = if self.e_gain[i] > 0.0 {
                c.kf[i] * tau_d_hat[i] / self.e_gain[i]
            } else {
                0.0
            };
            self.tau_l[i] = if self.e_gain[i] > 0.0 {
                target + (self.tau_l[i] - target) * a
            } else {
                self.tau_l[i] + c.kf[i] * tau_d_hat[i] * dt
            };
        }
        let e = q - q_d;
        let qd_r = qd_d - self.upsilon.component_mul(&e) - self.tau_l;
        let qdd_r = if self.started {
            (qd_r - self.qd_r_prev) / dt
        } else {
            SVector::zeros()
        };
        self.qd_r_prev = qd_r;
        self.started = true;
        let z = qd - qd_r;
        let mut tau = *tau_d_hat;
        let (nqdd, nqd, nqdr) = (qdd_r.norm(), qd.norm(), qd_r.norm());
        for i in 0..6 {
            let gain = c.k1[i] * nqdd + c.k2[i] * nqd * nqdr + c.k3[i];
            let phi = c.boundary_layer[i].max(gain / c.layer_gain[i]);
            let sat = (z[i] / phi).clamp(-1.0, 1.0);
            let ki = c.integral_rate[i] * (c.layer_gain[i] + c.k[i]);
            if ki > 0.0 {
                if z[i].abs() < phi {
                    self.sigma[i] += z[i] * dt;
                }
                // anti-windup: the integral's torque within the switching gain
                let lim = gain / ki;
                self.sigma[i] = self.sigma[i].clamp(-lim, lim);
            }
            tau[i] += -gain * sat - c.k[i] * z[i] - ki * self.sigma[i];
            self.phi[i] = phi;
        }
        self.z = z;
        self.last = tau;
        (tau, Status::Ok)
    }
}
