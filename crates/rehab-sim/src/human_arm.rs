//! An articulated human arm coupled to the orthosis handle: the musculo-skeletal coupling
//! Moughamir et al. leave to future work (§5), as a rigid two-segment arm in the sagittal
//! plane of the therapy circle.
//!
//! - **Segments** from body mass M and height H by Winter's anthropometric table
//!   (D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., 2009,
//!   Table 4.1): upper arm 0.028 M, length 0.186 H, centre of mass 0.436 L from the shoulder,
//!   radius of gyration 0.322 L about it; forearm and hand together 0.022 M, forearm length
//!   0.146 H, centre of mass 0.682 L from the elbow, radius of gyration 0.468 L. The whole
//!   arm is 5.0 % of M (the thesis's rule of thumb, 6.5 %, includes the shoulder girdle).
//! - **Joints**: shoulder flexion q1 (0: arm hanging, +: forward and up) and elbow flexion q2
//!   (0: straight), both about the base −y axis, i.e. the arm moves in the xz plane of the
//!   circle. Passive visco-elasticity about a rest posture, and stiff end stops.
//! - **Cuff**: the wrist is tied to the handle by a spring–damper k_c, d_c (3-D); its force
//!   pulls the handle in Rapier and, through Jᵀ, the arm here.
//! - **Patient torques**: voluntary effort toward a point a little ahead on the circle
//!   (a task-space PD through Jᵀ, plus support of the arm's own weight), scaled by the
//!   strength 0–1 (weakness) and saturated at the strength-scaled joint torque limits;
//!   spasticity as a velocity-dependent stretch reflex of the elbow flexors and shoulder
//!   flexors (Lance's definition): τ = K_s·max(0, −q̇(t − δ) − ω_th), with threshold ω_th and
//!   reflex delay δ; tremor as a sinusoidal elbow torque.
//!
//! The arm's dynamics are `rehab-core`'s [`Model`] (N = 2), integrated semi-implicitly at the
//! physics step; nothing allocates after [`HumanArm::new`].

use nalgebra::{Isometry3, Matrix3, SVector, Translation3, Unit, UnitQuaternion, Vector3};
use rehab_core::robot::model::{BodyInertia, JointModel};
use rehab_core::robot::{Data, Model};
use serde::{Deserialize, Serialize};

/// `[arm]`: the articulated arm (used when `patient.kind = "articulated"`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmCfg {
    /// Body mass M [kg] (default 75).
    pub body_mass_kg: f64,
    /// Height H [m] (default 1.75).
    pub height_m: f64,
    /// Shoulder joint centre in the base frame [m] (default: 0.3 m behind the circle's
    /// centre along −x, at its height).
    pub shoulder_m: Option<[f64; 3]>,
    /// Passive joint stiffness [N·m/rad] (default 3).
    pub passive_stiffness_nm_per_rad: f64,
    /// Passive joint damping [N·m·s/rad] (default 0.5).
    pub passive_damping_nm_s_per_rad: f64,
    /// Rest posture (shoulder, elbow) of the passive springs [rad] (default: the posture
    /// at the start, with the wrist in the cuff).
    pub rest_rad: Option<[f64; 2]>,
    /// Cuff stiffness [N/m] (default 2000).
    pub cuff_stiffness_n_per_m: f64,
    /// Cuff damping [N·s/m] (default 40).
    pub cuff_damping_n_s_per_m: f64,
    /// Strength 0–1: 1 healthy, 0 no voluntary torque (default 0.5).
    pub strength: f64,
    /// Share of the arm's weight the patient holds up voluntarily, 0–1 (default 1; less
    /// leaves the rest on the cuff and the robot).
    pub weight_support: f64,
    /// Voluntary task-space stiffness toward the target [N/m] (default 500).
    pub effort_stiffness_n_per_m: f64,
    /// Voluntary task-space damping [N·s/m] (default 30).
    pub effort_damping_n_s_per_m: f64,
    /// How far ahead on the circle the patient aims [rad] (default 0.35).
    pub lead_rad: f64,
    /// Healthy joint torque limits (shoulder, elbow) [N·m] (default (60, 40)).
    pub max_torque_nm: [f64; 2],
    /// Stretch-reflex gain K_s [N·m·s/rad] (0: no spasticity; default 0).
    pub spasticity_gain_nm_s_per_rad: f64,
    /// Reflex velocity threshold ω_th [rad/s] (default 0.5).
    pub spasticity_threshold_rad_per_s: f64,
    /// Reflex delay δ [s] (default 0.04; at most 0.2).
    pub spasticity_delay_s: f64,
    /// Tremor torque amplitude at the elbow [N·m] (default 0).
    pub tremor_nm: f64,
    /// Tremor frequency [Hz] (default 5).
    pub tremor_hz: f64,
    /// Teaching-in controller only: the patient reaches this far along the force axis [m]
    /// (default 0.1), the target moving at constant speed …
    pub reach_m: f64,
    /// … over this time [s] (default 4), then staying.
    pub reach_s: f64,
}

impl Default for ArmCfg {
    fn default() -> Self {
        Self {
            body_mass_kg: 75.0,
            height_m: 1.75,
            shoulder_m: None,
            passive_stiffness_nm_per_rad: 3.0,
            passive_damping_nm_s_per_rad: 0.5,
            rest_rad: None,
            cuff_stiffness_n_per_m: 2000.0,
            cuff_damping_n_s_per_m: 40.0,
            strength: 0.5,
            weight_support: 1.0,
            effort_stiffness_n_per_m: 500.0,
            effort_damping_n_s_per_m: 30.0,
            lead_rad: 0.35,
            max_torque_nm: [60.0, 40.0],
            spasticity_gain_nm_s_per_rad: 0.0,
            spasticity_threshold_rad_per_s: 0.5,
            spasticity_delay_s: 0.04,
            tremor_nm: 0.0,
            tremor_hz: 5.0,
            reach_m: 0.1,
            reach_s: 4.0,
        }
    }
}

impl ArmCfg {
    /// The first invalid field, as (dotted name, value, accepted range).
    #[must_use]
    pub fn invalid(&self) -> Option<(&'static str, f64, &'static str)> {
        let pos = [
            ("arm.body_mass_kg", self.body_mass_kg, "a mass > 0 kg"),
            ("arm.height_m", self.height_m, "0.5 < H < 2.5 m"),
            (
                "arm.cuff_stiffness_n_per_m",
                self.cuff_stiffness_n_per_m,
                "> 0 N/m",
            ),
            ("arm.tremor_hz", self.tremor_hz, "> 0 Hz"),
        ];
        for (n, v, e) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Some((n, v, e));
            }
        }
        if !(self.height_m > 0.5 && self.height_m < 2.5) {
            return Some(("arm.height_m", self.height_m, "0.5 < H < 2.5 m"));
        }
        let nonneg = [
            (
                "arm.passive_stiffness_nm_per_rad",
                self.passive_stiffness_nm_per_rad,
            ),
            (
                "arm.passive_damping_nm_s_per_rad",
                self.passive_damping_nm_s_per_rad,
            ),
            ("arm.cuff_damping_n_s_per_m", self.cuff_damping_n_s_per_m),
            (
                "arm.effort_stiffness_n_per_m",
                self.effort_stiffness_n_per_m,
            ),
            (
                "arm.effort_damping_n_s_per_m",
                self.effort_damping_n_s_per_m,
            ),
            (
                "arm.spasticity_gain_nm_s_per_rad",
                self.spasticity_gain_nm_s_per_rad,
            ),
            ("arm.reach_s", self.reach_s),
            (
                "arm.spasticity_threshold_rad_per_s",
                self.spasticity_threshold_rad_per_s,
            ),
            ("arm.tremor_nm", self.tremor_nm),
            ("arm.max_torque_nm", self.max_torque_nm[0]),
            ("arm.max_torque_nm", self.max_torque_nm[1]),
        ];
        for (n, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Some((n, v, "a finite value >= 0"));
            }
        }
        for (n, v) in [
            ("arm.strength", self.strength),
            ("arm.weight_support", self.weight_support),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Some((n, v, "0 <= value <= 1"));
            }
        }
        if !(self.spasticity_delay_s >= 0.0 && self.spasticity_delay_s <= 0.2) {
            return Some((
                "arm.spasticity_delay_s",
                self.spasticity_delay_s,
                "0 <= delay <= 0.2 s",
            ));
        }
        if !self.reach_m.is_finite() {
            return Some(("arm.reach_m", self.reach_m, "a finite length [m]"));
        }
        if let Some(r) = self.rest_rad {
            if !(r[0].is_finite() && r[1].is_finite()) {
                return Some(("arm.rest_rad", r[0], "finite angles [rad]"));
            }
        }
        if !self.lead_rad.is_finite() {
            return Some(("arm.lead_rad", self.lead_rad, "a finite angle [rad]"));
        }
        None
    }
}

/// Segment parameters from Winter (2009) Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segments {
    /// Upper-arm mass [kg], length [m].
    pub upper_kg: f64,
    /// Upper-arm length, shoulder to elbow [m].
    pub upper_m: f64,
    /// Forearm-and-hand mass [kg].
    pub forearm_kg: f64,
    /// Forearm length, elbow to wrist [m].
    pub forearm_m: f64,
}

impl Segments {
    /// Winter's proportions for body mass `m` [kg] and height `h` [m].
    #[must_use]
    pub fn winter(m: f64, h: f64) -> Self {
        Self {
            upper_kg: 0.028 * m,
            upper_m: 0.186 * h,
            forearm_kg: 0.022 * m,
            forearm_m: 0.146 * h,
        }
    }
}

/// Reflex delay capacity [samples] (0.2 s at 1 ms, or less time at finer steps).
const DELAY_CAP: usize = 256;

/// The arm's state and its patient model.
#[derive(Debug, Clone)]
pub struct HumanArm {
    cfg: ArmCfg,
    model: Model<2>,
    data: Data<2>,
    /// Joint angles (shoulder, elbow) [rad].
    pub q: SVector<f64, 2>,
    /// Joint rates [rad/s].
    pub qd: SVector<f64, 2>,
    /// The patient's last joint torques (voluntary + reflex + tremor + passive) [N·m].
    pub tau_patient: SVector<f64, 2>,
    /// The stretch-reflex part of it [N·m].
    pub reflex_nm: SVector<f64, 2>,
    rest: SVector<f64, 2>,
    shoulder: Vector3<f64>,
    /// Shoulder, elbow and wrist [m], base frame, at `q` (for the log's markers).
    joints_m: [[f64; 3]; 3],
    qd_hist: [[f64; 2]; DELAY_CAP],
    hist_head: usize,
    delay_steps: usize,
    dt_s: f64,
}

fn rot_about_minus_y() -> Unit<Vector3<f64>> {
    Unit::new_unchecked(-Vector3::y())
}

impl HumanArm {
    /// Build from the configuration, with the shoulder at `shoulder_m` (base frame), placed
    /// by inverse kinematics so that the wrist is at `wrist_m` (elbow down, i.e. flexed), at
    /// rest, for physics step `dt_s`.
    ///
    /// # Errors
    /// When the wrist is out of the arm's reach or the model cannot be built.
    pub fn new(
        cfg: ArmCfg,
        shoulder_m: Vector3<f64>,
        wrist_m: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<Self, crate::error::SimError> {
        let seg = Segments::winter(cfg.body_mass_kg, cfg.height_m);
        let joint = |p: Vector3<f64>, lo: f64, hi: f64, tmax: f64| JointModel {
            parent_from_joint: Isometry3::from_parts(
                Translation3::from(p),
                UnitQuaternion::identity(),
            ),
            axis: rot_about_minus_y(),
            lower_rad: lo,
            upper_rad: hi,
            velocity_limit_rad_per_s: 10.0,
            effort_limit_nm: tmax,
        };
        let rod = |m: f64, l: f64, com: f64, rho: f64| {
            let i = m * (rho * l).powi(2);
            BodyInertia {
                mass_kg: m,
                com_m: Vector3::new(0.0, 0.0, -com * l),
                inertia_com: Matrix3::from_diagonal(&Vector3::new(i, i, 0.1 * i)),
            }
        };
        let joints = [
            joint(shoulder_m, -1.0, 3.0, cfg.max_torque_nm[0]),
            joint(
                Vector3::new(0.0, 0.0, -seg.upper_m),
                0.0,
                2.6,
                cfg.max_torque_nm[1],
            ),
        ];
        let bodies = [
            rod(seg.upper_kg, seg.upper_m, 0.436, 0.322),
            rod(seg.forearm_kg, seg.forearm_m, 0.682, 0.468),
        ];
        let tip = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -seg.forearm_m),
            UnitQuaternion::identity(),
        );
        let model = Model::new(joints, bodies, tip)?;
        let data = Data::new(&model);
        // planar IK in the xz plane: x forward, z up; q1 from the hanging posture
        let d = wrist_m - shoulder_m;
        let (l1, l2) = (seg.upper_m, seg.forearm_m);
        let r2 = d.x * d.x + d.z * d.z;
        let c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c2) {
            return Err(crate::error::SimError::ArmOutOfReach {
                x_m: d.x,
                z_m: d.z,
                min_m: (l1 - l2).abs(),
                max_m: l1 + l2,
            });
        }
        let q2 = c2.acos();
        // wrist = shoulder + l1 (sin q1, −cos q1) + l2 (sin(q1+q2), −cos(q1+q2)) in (x, z)
        let phi = d.x.atan2(-d.z);
        let q1 = phi - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let delay_steps = ((cfg.spasticity_delay_s / dt_s).round() as usize).min(DELAY_CAP - 1);
        let mut arm = Self {
            cfg,
            model,
            data,
            joints_m: [shoulder_m.into(); 3],
            q: SVector::from([q1, q2]),
            qd: SVector::zeros(),
            tau_patient: SVector::zeros(),
            reflex_nm: SVector::zeros(),
            rest: cfg.rest_rad.map_or(SVector::from([q1, q2]), SVector::from),
            shoulder: shoulder_m,
            qd_hist: [[0.0; 2]; DELAY_CAP],
            hist_head: 0,
            delay_steps,
            dt_s,
        };
        arm.place_joints();
        Ok(arm)
    }

    /// The forward kinematics of `q` into [`HumanArm::joints_m`].
    fn place_joints(&mut self) {
        self.model.forward_kinematics(&mut self.data, &self.q);
        self.joints_m = [
            self.shoulder.into(),
            self.data.pos[1].into(),
            self.data.tip_pos.into(),
        ];
    }

    /// Shoulder, elbow and wrist centres [m], base frame, at the present `q` (after the last
    /// step): what the log draws as the patient's arm (`/patient/markers`).
    #[must_use]
    pub const fn joints_m(&self) -> [[f64; 3]; 3] {
        self.joints_m
    }

    /// The segments in use.
    #[must_use]
    pub fn segments(&self) -> Segments {
        Segments::winter(self.cfg.body_mass_kg, self.cfg.height_m)
    }

    /// The shoulder centre [m], base frame.
    #[must_use]
    pub const fn shoulder(&self) -> Vector3<f64> {
        self.shoulder
    }

    /// Elbow and wrist positions [m] and the wrist velocity [m/s], base frame.
    pub fn points(&mut self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        self.model.forward_kinematics(&mut self.data, &self.q);
        let elbow = self.data.pos[1];
        let wrist = self.data.tip_pos;
        let j = *self.model.jacobian(&mut self.data, &self.q);
        let v = j.fixed_rows::<3>(0) * self.qd;
        (elbow, wrist, v)
    }

    /// The cuff's force on the handle [N] (base frame) for the handle's position and
    /// velocity; the arm feels the opposite.
    pub fn cuff_force_on_handle(
        &mut self,
        handle_p: &Vector3<f64>,
        handle_v: &Vector3<f64>,
    ) -> Vector3<f64> {
        let (_, w, wv) = self.points();
        (w - handle_p) * self.cfg.cuff_stiffness_n_per_m
            + (wv - handle_v) * self.cfg.cuff_damping_n_s_per_m
    }

    /// One physics step at time `t_s` [s]: the patient's torques toward `target_m` (a point
    /// on the path ahead of the wrist), the cuff force `f_on_handle` (so −f on the wrist),
    /// then q̈ = FD(q, q̇, τ) and a semi-implicit Euler step.
    pub fn step(&mut self, t_s: f64, target_m: &Vector3<f64>, f_on_handle: &Vector3<f64>) {
        let c = self.cfg;
        let (_, w, wv) = self.points();
        let j = self.data.jacobian;
        let jt = j.fixed_rows::<3>(0).transpose();
        // voluntary: task-space PD toward the target, and weight support, within the
        // strength-scaled limits
        let f_vol = (target_m - w) * c.effort_stiffness_n_per_m - wv * c.effort_damping_n_s_per_m;
        let g = self.model.gravity(&mut self.data, &self.q);
        let mut tau_v = jt * f_vol * c.strength + g * c.weight_support;
        let lim = self.voluntary_limits_nm();
        for i in 0..2 {
            tau_v[i] = tau_v[i].clamp(-lim[i], lim[i]);
        }
        self.step_voluntary(t_s, &tau_v, f_on_handle);
    }

    /// The strength-scaled voluntary torque limits (shoulder, elbow) [N·m].
    #[must_use]
    pub fn voluntary_limits_nm(&self) -> [f64; 2] {
        [
            self.cfg.max_torque_nm[0] * self.cfg.strength,
            self.cfg.max_torque_nm[1] * self.cfg.strength,
        ]
    }

    /// The share of its weight the patient holds up (`arm.weight_support`).
    #[must_use]
    pub const fn weight_support(&self) -> f64 {
        self.cfg.weight_support
    }

    /// At the current posture: the wrist's linear Jacobian transposed (2×3, base frame) and
    /// the gravity torque g(q) [N·m], for a voluntary torque built outside
    /// ([`HumanArm::step_voluntary`]).
    pub fn statics(&mut self) -> (nalgebra::Matrix2x3<f64>, SVector<f64, 2>) {
        let j = *self.model.jacobian(&mut self.data, &self.q);
        let jt = j.fixed_rows::<3>(0).transpose();
        let g = self.model.gravity(&mut self.data, &self.q);
        (jt, g)
    }

    /// One physics step with the voluntary torque `tau_v` [N·m] given (clamped to the
    /// voluntary limits): the stretch reflex, the tremor and the passive joints added, the
    /// cuff force `f_on_handle` felt through Jᵀ, then q̈ = FD(q, q̇, τ) and a semi-implicit
    /// Euler step.
    pub fn step_voluntary(
        &mut self,
        t_s: f64,
        tau_v: &SVector<f64, 2>,
        f_on_handle: &Vector3<f64>,
    ) {
        let c = self.cfg;
        let j = *self.model.jacobian(&mut self.data, &self.q);
        let jt = j.fixed_rows::<3>(0).transpose();
        let lim = self.voluntary_limits_nm();
        let tau_v = SVector::from([
            tau_v[0].clamp(-lim[0], lim[0]),
            tau_v[1].clamp(-lim[1], lim[1]),
        ]);
        // stretch reflex of the flexors: extension faster than the threshold, δ ago
        self.hist_head = (self.hist_head + 1) % DELAY_CAP;
        self.qd_hist[self.hist_head] = [self.qd[0], self.qd[1]];
        let past = (self.hist_head + DELAY_CAP - self.delay_steps) % DELAY_CAP;
        let qd_past = self.qd_hist[past];
        let mut tau_s = SVector::<f64, 2>::zeros();
        for i in 0..2 {
            tau_s[i] = c.spasticity_gain_nm_s_per_rad
                * (-qd_past[i] - c.spasticity_threshold_rad_per_s).max(0.0);
        }
        let tremor = c.tremor_nm * (2.0 * std::f64::consts::PI * c.tremor_hz * t_s).sin();
        // passive visco-elasticity and end stops (a stiff spring past the range)
        let mut tau_p = -(self.q - self.rest) * c.passive_stiffness_nm_per_rad
            - self.qd * c.passive_damping_nm_s_per_rad;
        for i in 0..2 {
            let jm = &self.model.joints()[i];
            if self.q[i] < jm.lower_rad {
                tau_p[i] += 200.0 * (jm.lower_rad - self.q[i]) - 5.0 * self.qd[i].min(0.0);
            } else if self.q[i] > jm.upper_rad {
                tau_p[i] -= 200.0 * (self.q[i] - jm.upper_rad) + 5.0 * self.qd[i].max(0.0);
            }
        }
        self.reflex_nm = tau_s;
        let mut tau_patient = tau_v + tau_s;
        tau_patient[1] += tremor;
        self.tau_patient = tau_patient + tau_p;
        let tau = self.tau_patient - jt * f_on_handle;
        if let Ok(qdd) = self
            .model
            .forward_dynamics(&mut self.data, &self.q, &self.qd, &tau)
        {
            self.qd += qdd * self.dt_s;
            self.q += self.qd * self.dt_s;
        }
        self.place_joints();
    }
}
