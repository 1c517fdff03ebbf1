//! Every controller of `rehab-core`, configurable from keyword arguments or a dict. Each
//! class's `step` (one sample), `run` (a whole recording, GIL released, Ctrl-C honoured) and
//! `status` come from one signature through [`sampled!`](crate::sampled), so `run` equals
//! stepping sample by sample by construction. Units are those of the Rust fields: SI, angles
//! in radians, frames named.

use nalgebra::{Matrix3, SVector, Vector3};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehab_core::control::assist::{TriggerConfig, TriggerOutput};
use rehab_core::control::guard::{GuardConfig, GuardOutput};
use rehab_core::control::hybrid::{HybridOutput, ThesisHybridConfig};
use rehab_core::control::impedance::{ImpedanceParams, MoughamirOutput};
use rehab_core::control::inverse_dynamics::TaskReference;
use rehab_core::control::Status;
use rehab_core::robot::ur5::UR5_DH;
use rehab_core::robot::Model;
use rehab_core::safety::singularity::{RegionConfig, RobustOutput, SlidingImpedanceConfig};
use rehab_core::safety::supervisor::{SafetyEvent, SafetyInput, SafetyOutput, SupervisorConfig};

use crate::batch::{fixed, rows, same_len};
use crate::config::{configure, dict, named_field};
use crate::{count, getters, invalid, new, record, sampled, vecn, OrRaise, Robot};

type V3 = SVector<f64, 3>;
type V6 = SVector<f64, 6>;
type M3 = Matrix3<f64>;
const INF: f64 = f64::INFINITY;
const NEG_INF: f64 = f64::NEG_INFINITY;

fn model_of(py: Python<'_>, robot: Option<PyRef<'_, Robot>>) -> PyResult<Model<6>> {
    match robot {
        Some(r) => Ok(r.model.clone()),
        // the UR5 with its tooling, as `Robot.ur5()` (issue #28: right by default)
        None => crate::ur5_with_tooling().map_err(|e| invalid(py, e.to_string())),
    }
}

/// A binding built from its core controller (`status` starts "ok").
trait Wrap<I> {
    fn wrap(inner: I) -> Self;
}

/// `core_result.wrapped(py)`: the binding, or the core error as a Python exception.
trait Wrapped<I> {
    fn wrapped<B: Wrap<I>>(self, py: Python<'_>) -> PyResult<B>;
}

impl<I> Wrapped<I> for Result<I, rehab_core::RehabError> {
    fn wrapped<B: Wrap<I>>(self, py: Python<'_>) -> PyResult<B> {
        self.map(B::wrap).or_raise(py)
    }
}

/// A controller binding: the core controller and the status of its last step, and its
/// constructor after `; new` ([`new!`](crate::new)'s argument list and body).
macro_rules! binding {
    ($(#[$doc:meta])* $cls:ident($inner:ty) $(; new $args:tt $body:block)?) => {
        binding!(@struct $(#[$doc])* $cls($inner));
        impl Wrap<$inner> for $cls {
            fn wrap(inner: $inner) -> Self {
                Self {
                    inner,
                    status: Status::Ok,
                    init: None,
                }
            }
        }
        $(new!($cls $args $body);)?
    };
    ($(#[$doc:meta])* $cls:ident($inner:ty) $(, $extra:ident: $et:ty)+
        $(; new $args:tt $body:block)?) => {
        binding!(@struct $(#[$doc])* $cls($inner) $(, $extra: $et)+);
        $(new!($cls $args $body);)?
    };
    (@struct $(#[$doc:meta])* $cls:ident($inner:ty) $(, $extra:ident: $et:ty)*) => {
        $(#[$doc])*
        #[pyclass(module = "rehab._rehab")]
        pub struct $cls {
            inner: $inner,
            status: Status,
            /// The arguments it was built with (repr, pickling).
            init: Option<Py<PyDict>>,
            $($extra: $et,)*
        }
    };
}

/// A config patched from keyword arguments, and the controller built from it; a core error
/// names the dotted path the user gave (`trigger.threshold_n`, `mode_ramp_s`).
fn build<C: serde::Serialize + serde::de::DeserializeOwned + Clone, T>(
    py: Python<'_>,
    preset: C,
    kwargs: Option<&Bound<'_, PyDict>>,
    make: impl FnOnce(C) -> Result<T, rehab_core::RehabError>,
) -> PyResult<(T, C)> {
    let (cfg, table) = configure(py, &preset, kwargs)?;
    make(cfg.clone())
        .map(|t| (t, cfg))
        .map_err(|e| named_field(py, e, &table))
}

fn task(position_m: V3, rotation: M3, twist: V6, accel: V6) -> TaskReference {
    TaskReference {
        twist,
        accel,
        ..TaskReference::hold(position_m, rotation)
    }
}

record! { HybridOutput {
    tau_nm, wrench_cmd, radial_error_m, plane_error_m, phase_rad, patient_force_n,
    control_force_n, total_force_n, reference_n, triggered, tangential_speed_m_per_s,
} }
record! { GuardOutput {
    kp_s_per_kg, stiffness_n_per_m, kp_crit_s_per_kg, margin,
} }
record! { RobustOutput {
    command,
    region: |o: &RobustOutput| o.region as u8, // Ω0, Ω1, Ω2 as 0, 1, 2
    gamma, position_error_m, orientation_error_rad,
} }
record! { MoughamirOutput {
    accel: |o: &MoughamirOutput| o.accel_m_per_s2,
    alpha, alpha_index, x_desired_m,
    index: |o: &MoughamirOutput| o.index as u64,
} }

// ---------------------------------------------------------------- scalar laws

binding!(
    /// Discrete PID with filtered derivative (Blokkum eqs. (5.1)–(5.4)), parallel gains
    /// kp, ki [1/s], kd [s], derivative filter `tf_s` [s], period `dt_s` [s], output limits.
    Pid(rehab_core::control::blocks::Pid);
    new(py, kp: f64, ki: f64 = 0.0, kd: f64 = 0.0, tf_s: f64 = 0.05, dt_s: f64,
        out_min: Option<f64> = None, out_max: Option<f64> = None) {
        let mut cfg = rehab_core::control::blocks::PidConfig::parallel(kp, ki, kd, tf_s, dt_s);
        // None: unbounded
        cfg.out_min = out_min.unwrap_or(NEG_INF);
        cfg.out_max = out_max.unwrap_or(INF);
        rehab_core::control::blocks::Pid::new(cfg).wrapped(py)
    }
);

#[pymethods]
impl Pid {
    /// Change gains without a bump (parallel form).
    fn set_gains(&mut self, py: Python<'_>, kp: f64, ki: f64, kd: f64) -> PyResult<()> {
        let ti = if ki == 0.0 { f64::INFINITY } else { kp / ki };
        let td = if kp == 0.0 { 0.0 } else { kd / kp };
        self.inner.set_gains(kp, ti, td).or_raise(py)?;
        // the repr and a pickle show the gains in use
        if let Some(init) = &self.init {
            let d = init.bind(py);
            d.set_item("kp", kp)?;
            d.set_item("ki", ki)?;
            d.set_item("kd", kd)?;
        }
        Ok(())
    }
}
sampled! {
    Pid,
    "The error e → the output (held, with `status` \"non-finite-input\", for a non-finite e).",
    |c, e: f64| c.step(e)
}

binding!(
    /// The Kovács–Stépán velocity law (eq. (3)), one axis: v = −kp·F + ẋ2 with kp [s/kg],
    /// delayed `delay_samples` samples.
    KovacsStepan(rehab_core::control::force::KovacsStepan1);
    new(py, kp_s_per_kg: f64, delay_samples: i64 = 1) {
        let delay_samples = count(py, delay_samples, "delay_samples")?;
        rehab_core::control::force::KovacsStepan1::new(kp_s_per_kg, delay_samples).wrapped(py)
    }
);
sampled! {
    KovacsStepan,
    "The sensed force [N] and the handle velocity [m/s] → the commanded TCP velocity [m/s].",
    |c, force_n: f64, handle_velocity_m_per_s: f64| c.step(force_n, handle_velocity_m_per_s)
}

binding!(
    /// First-order low-pass y' = (g·x − y)/T, backward Euler at `dt_s` [s] (Blokkum's
    /// low-pass law), time constant `tau_s` [s].
    LowPass(rehab_core::control::blocks::LowPass);
    new(py, gain: f64 = 1.0, tau_s: f64, dt_s: f64) {
        rehab_core::control::blocks::LowPass::new(gain, tau_s, dt_s).wrapped(py)
    }
);
sampled! {
    LowPass,
    "The input x → the output y.",
    |c, x: f64| c.step(x)
}

binding!(
    /// Triggered assistance with the thesis's force law along the path (Blokkum §5.1: the PID
    /// of table 9.3 or the low-pass), forces [N], times [s].
    ForceLaw(rehab_core::control::hybrid::TangentialForceLaw);
    new(py, law: &str = "pid", dt_s: f64; **trigger) {
        use rehab_core::control::hybrid::ForceLaw as L;
        let l = match law {
            "pid" => L::thesis_pid(dt_s),
            "lowpass" => L::thesis_low_pass(),
            other => return Err(invalid(py, format!("`law` = {other}: expected pid or lowpass"))),
        };
        let (mut t, table) = configure(py, &TriggerConfig::thesis(dt_s), trigger)?;
        if !trigger.is_some_and(|d| d.contains("adapt_max_n").unwrap_or(false)) {
            t.adapt_max_n = t.threshold_n.max(t.reference_n);
        }
        rehab_core::control::hybrid::TangentialForceLaw::new(l, t)
            .map(Self::wrap)
            .map_err(|e| named_field(py, e, &table))
    }
);

getters! { ForceLaw {
    /// Trigger switches so far.
    switches -> u32 = switches;
} }
sampled! {
    ForceLaw,
    "The patient's force along the path [N] → (the robot's force u_f [N], triggered).",
    |c, patient_force_n: f64| {
        let (u, active, st) = c.step(patient_force_n);
        ((u, active), st)
    }
}

binding!(
    /// Triggered assistance (Blokkum §2.3, §5.1): the robot engages once the patient's force
    /// along the path exceeds the trigger threshold; below it (patient 4) it does nothing.
    /// Keyword arguments patch `TriggerConfig::thesis(dt_s)`; `source={"kind": "time",
    /// "after_s": 2.0}` triggers on time instead (§2.3.2).
    Trigger(rehab_core::control::assist::Trigger),
    cfg: TriggerConfig;
    new(py, dt_s: f64; **config) {
        let (inner, cfg) = build(py, TriggerConfig::thesis(dt_s), config, |c| {
            rehab_core::control::assist::Trigger::new(c)
        })?;
        if matches!(cfg.source, rehab_core::control::assist::TriggerSource::Speed { .. }) {
            // its `step` takes the force only: a speed trigger would never see a speed
            return Err(invalid(
                py,
                "`source` = speed: Trigger.step takes the force only; a speed trigger runs in \
                 ThesisHybrid, which gives it the speed along the path"
                    .to_string(),
            ));
        }
        Ok(Self {
            inner,
            status: Status::Ok,
            init: None,
            cfg,
        })
    }
);

#[pymethods]
impl Trigger {
    /// The thesis preset as a dict.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        dict(py, &TriggerConfig::thesis(dt_s))
    }
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dict(py, &self.cfg)
    }
    /// Switches so far.
    #[getter]
    fn switches(&self) -> u32 {
        self.inner.switches()
    }
}
sampled! {
    Trigger,
    "The patient's force along the path [N] → (active, reference [N], threshold [N]).",
    |c, patient_force_n: f64| {
        let o: TriggerOutput = c.step(patient_force_n);
        ((o.active, o.reference_n, o.threshold_n), o.status)
    }
}

binding!(
    /// The online stability guard: RLS estimate of the contact stiffness [N/m] and the gain
    /// [s/kg] scheduled under the Kovács–Stépán critical gain (eq. (39)) with a margin.
    StabilityGuard(rehab_core::control::guard::StabilityGuard),
    cfg: GuardConfig;
    new(py, m2_kg: f64, tau_s: f64, kp_nominal_s_per_kg: f64, margin: f64 = 0.7,
        forgetting: f64 = 0.995, s_initial_n_per_m: f64 = 1000.0, max_gain_rate: f64 = 0.05,
        table_s_range_n_per_m: Option<(f64, f64)> = None, table_delay_samples: i64 = 1,
        table_node_mass_kg: f64 = 0.0) {
        let cfg = GuardConfig {
            m2_kg,
            tau_s,
            kp_nominal_s_per_kg,
            margin,
            forgetting,
            s_initial_n_per_m,
            max_gain_rate,
        };
        let table_delay_samples = count(py, table_delay_samples, "table_delay_samples")?;
        let inner = if let Some((lo, hi)) = table_s_range_n_per_m {
            let t = py
                .detach(|| {
                    rehab_core::analysis::table::kp_crit_table(
                        m2_kg,
                        tau_s,
                        table_delay_samples,
                        table_node_mass_kg,
                        lo,
                        hi,
                    )
                })
                .or_raise(py)?;
            rehab_core::control::guard::StabilityGuard::with_table(cfg, t)
        } else {
            rehab_core::control::guard::StabilityGuard::new(cfg)
        }
        .or_raise(py)?;
        Ok(Self {
            inner,
            status: Status::Ok,
            init: None,
            cfg,
        })
    }
);

#[pymethods]
impl StabilityGuard {
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dict(py, &self.cfg)
    }
}
sampled! {
    StabilityGuard,
    "The measured force [N] and the handle displacement [m] → dict(kp_s_per_kg, \
    stiffness_n_per_m, kp_crit_s_per_kg, margin).",
    |c, force_n: f64, displacement_m: f64| {
        let o = c.step(force_n, displacement_m);
        (o, o.status)
    }
}

// ---------------------------------------------------------------- model-based laws

binding!(
    /// Joint-space inverse dynamics (computed torque), Blokkum §4.3, eqs. (4.31)–(4.37):
    /// τ = M(q)(q̈_r + K1 ė + K0 e) + h(q, q̇), K0 = ω², K1 = 2ω, ω [rad/s] per joint.
    JointId(rehab_core::control::inverse_dynamics::JointId<6>);
    new(py, omega_rad_per_s: &Bound<'_, PyAny>, robot: Option<PyRef<'_, Robot>> = None) {
        let w = vecn::<6>(omega_rad_per_s, "omega_rad_per_s")?;
        rehab_core::control::inverse_dynamics::JointId::new(model_of(py, robot)?, w).wrapped(py)
    }
);
sampled! {
    JointId,
    "q [rad], q̇ [rad/s] and the reference (q_r, q̇_r, q̈_r) → τ [N·m] (6,).",
    |c, q: V6, qd: V6, q_ref: V6, qd_ref: V6, qdd_ref: V6|
        c.step(&q, &qd, &q_ref, &qd_ref, &qdd_ref)
}

binding!(
    /// Task-space inverse dynamics with a damped least-squares inverse (Blokkum §4.3, eqs.
    /// (4.38)–(4.43)); ω [rad/s] per task axis.
    TaskId(rehab_core::control::inverse_dynamics::TaskId);
    new(py, omega_rad_per_s: &Bound<'_, PyAny>, dls_epsilon: f64 = 0.02,
        dls_lambda_max: f64 = 0.05, robot: Option<PyRef<'_, Robot>> = None) {
        let w = vecn::<6>(omega_rad_per_s, "omega_rad_per_s")?;
        rehab_core::control::inverse_dynamics::TaskId::new(
            model_of(py, robot)?,
            w,
            dls_epsilon,
            dls_lambda_max,
        )
        .wrapped(py)
    }
);
sampled! {
    TaskId,
    "q [rad], q̇ [rad/s] and the tool reference in the base frame (position [m], \
    rotation (3, 3), twist [m/s, rad/s] (6,), acceleration (6,)) → τ [N·m] (6,).",
    |c, q: V6, qd: V6, position_m: V3, rotation: M3, twist: V6, accel: V6|
        c.step(&q, &qd, &task(position_m, rotation, twist, accel))
}

binding!(
    /// Raibert–Craig hybrid position/force control (Blokkum eqs. (3.4)–(3.5)) in the thesis's
    /// convention: `force_select` is S, the force selection (1 = force-controlled axis, 0 =
    /// position; the peg-in-hole is [1, 1, 0, 1, 1, 1]) in the constraint frame, P = I − S;
    /// task-space inverse dynamics with ω [rad/s] per axis, and a force gain kf
    /// (dimensionless) on F_d − F [N, N·m]. The former `select` (1 = position) is refused.
    RaibertCraig(rehab_core::control::hybrid::RaibertCraig);
    new(py, omega_rad_per_s: &Bound<'_, PyAny>, kf: f64,
        force_select: Option<&Bound<'_, PyAny>> = None,
        base_from_constraint: Option<&Bound<'_, PyAny>> = None,
        robot: Option<PyRef<'_, Robot>> = None,
        select: Option<&Bound<'_, PyAny>> = None) {
        if select.is_some() {
            return Err(invalid(py, "`select` (1 = position) is gone: give `force_select`, the thesis's S (1 = force-controlled axis, P = I − S), i.e. 1 − select".to_string()));
        }
        let Some(force_select) = force_select else {
            return Err(invalid(py, "`force_select`: the thesis's force selection S, 6 entries of 0 or 1 (1 = force-controlled axis)".to_string()));
        };
        let r = match base_from_constraint {
            Some(b) => fixed(b, "base_from_constraint")?,
            None => Matrix3::identity(),
        };
        rehab_core::control::hybrid::RaibertCraig::new(
            model_of(py, robot)?,
            vecn(omega_rad_per_s, "omega_rad_per_s")?,
            kf,
            vecn(force_select, "force_select")?,
            r,
        )
        .wrapped(py)
    }
);
sampled! {
    RaibertCraig,
    "q, q̇, the tool reference (position [m], rotation, twist, accel) and the desired and \
    measured wrenches [N, N·m] in the base frame → τ [N·m] (6,).",
    |c, q: V6, qd: V6, position_m: V3, rotation: M3, twist: V6, accel: V6,
     wrench_desired: V6, wrench_measured: V6| {
        let reference = task(position_m, rotation, twist, accel);
        c.step(&q, &qd, &reference, &wrench_desired, &wrench_measured)
    }
}

binding!(
    /// The Wedel–Saridis simplification of hybrid control, τ = τ_F + τ_P + G (Blokkum eqs.
    /// (3.6)–(3.8)): joint-space position control with ω [rad/s] per joint and a force
    /// gain kf (dimensionless) on the wrench error [N, N·m].
    WedelSaridis(rehab_core::control::hybrid::WedelSaridis);
    new(py, omega_rad_per_s: &Bound<'_, PyAny>, kf: f64,
        robot: Option<PyRef<'_, Robot>> = None) {
        rehab_core::control::hybrid::WedelSaridis::new(
            model_of(py, robot)?,
            vecn(omega_rad_per_s, "omega_rad_per_s")?,
            kf,
        )
        .wrapped(py)
    }
);
sampled! {
    WedelSaridis,
    "q, q̇, the joint reference (q_r, q̇_r, q̈_r) and the desired and measured wrenches \
    [N, N·m] → τ [N·m] (6,).",
    |c, q: V6, qd: V6, q_ref: V6, qd_ref: V6, qdd_ref: V6, wrench_desired: V6,
     wrench_measured: V6|
        c.step(&q, &qd, &q_ref, &qd_ref, &qdd_ref, &wrench_desired, &wrench_measured)
}

binding!(
    /// The thesis's hybrid position/force controller on the circle (Blokkum ch. 5): task-space
    /// inverse dynamics holding the radius and the plane, the tangential force law with
    /// triggered assistance, modes and the gravity-aware reference. Configure with keyword
    /// arguments patching `ThesisHybridConfig::ur5_circle(dt_s)` (see `default_config`).
    ThesisHybrid(rehab_core::control::hybrid::ThesisHybrid);
    new(py, dt_s: f64, robot: Option<PyRef<'_, Robot>> = None; **config) {
        let model = model_of(py, robot)?;
        let (inner, _) = build(py, ThesisHybridConfig::ur5_circle(dt_s), config, |c| {
            rehab_core::control::hybrid::ThesisHybrid::new(model, c)
        })?;
        Ok(Self::wrap(inner))
    }
);

#[pymethods]
impl ThesisHybrid {
    /// The preset for a period `dt_s` [s], as a dict of every field.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        dict(py, &ThesisHybridConfig::ur5_circle(dt_s))
    }
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dict(py, self.inner.config())
    }
}
sampled! {
    ThesisHybrid,
    "q [rad], q̇ [rad/s] and the patient's force on the handle in the base frame [N] (3,) → \
    dict(tau_nm, wrench_cmd, radial_error_m, plane_error_m, phase_rad, patient_force_n, \
    control_force_n, total_force_n, reference_n, triggered, tangential_speed_m_per_s).",
    |c, q: V6, qd: V6, patient_force_in_base: V3| {
        let o = c.step(&q, &qd, &patient_force_in_base);
        (o, o.status)
    }
}

fn impedance_params(
    mass_kg: &Bound<'_, PyAny>,
    damping_n_s_per_m: &Bound<'_, PyAny>,
    stiffness_n_per_m: &Bound<'_, PyAny>,
) -> PyResult<ImpedanceParams> {
    Ok(ImpedanceParams {
        mass_kg: vecn(mass_kg, "mass_kg")?,
        damping_n_s_per_m: vecn(damping_n_s_per_m, "damping_n_s_per_m")?,
        stiffness_n_per_m: vecn(stiffness_n_per_m, "stiffness_n_per_m")?,
    })
}

binding!(
    /// Impedance control (Blokkum eqs. (3.1)–(3.3) / Moughamir eq. (3)) in 3-D: mass [kg],
    /// damping [N·s/m] and stiffness [N/m] per axis; `step` returns the task acceleration to
    /// command [m/s²] (what the inverse dynamics turns into torque), not a force.
    Impedance(rehab_core::control::impedance::Impedance);
    new(py, mass_kg: &Bound<'_, PyAny>, damping_n_s_per_m: &Bound<'_, PyAny>,
        stiffness_n_per_m: &Bound<'_, PyAny>) {
        let p = impedance_params(mass_kg, damping_n_s_per_m, stiffness_n_per_m)?;
        rehab_core::control::impedance::Impedance::new(p).wrapped(py)
    }
);
sampled! {
    Impedance,
    "x [m], ẋ [m/s], the reference (x_r, ẋ_r, ẍ_r) and the external force [N], all (3,) \
    in the base frame → the commanded force [N] (3,).",
    |c, x: V3, xd: V3, x_ref: V3, xd_ref: V3, xdd_ref: V3, f_ext: V3|
        c.step(&x, &xd, &x_ref, &xd_ref, &xdd_ref, &f_ext)
}

binding!(
    /// Admittance control, the dual of impedance control (Blokkum eqs. (3.1)–(3.3)): the
    /// measured force drives M v̇_r = F_ext − B v_r − K (x_r − x0) (per axis: mass [kg],
    /// damping [N·s/m], stiffness [N/m]) whose motion, from `x0_m` [m], is the position
    /// reference (semi-implicit Euler at `dt_s` [s]).
    Admittance(rehab_core::control::impedance::Admittance);
    new(py, mass_kg: &Bound<'_, PyAny>, damping_n_s_per_m: &Bound<'_, PyAny>,
        stiffness_n_per_m: &Bound<'_, PyAny>, dt_s: f64, x0_m: &Bound<'_, PyAny>) {
        let p = impedance_params(mass_kg, damping_n_s_per_m, stiffness_n_per_m)?;
        rehab_core::control::impedance::Admittance::new(p, dt_s, vecn(x0_m, "x0_m")?).wrapped(py)
    }
);
sampled! {
    Admittance,
    "The external force [N] (3,) → (x_ref [m] (3,), ẋ_ref [m/s] (3,)).",
    |c, f_ext: V3| {
        let (x, v, st) = c.step(&f_ext);
        ((x, v), st)
    }
}

binding!(
    /// Moughamir et al.'s hybrid force/impedance control weighted by the position error
    /// (eqs. (5)–(12)) along a recorded `trajectory` [m] (N, 3) that never runs backwards,
    /// tuned by the paper's rules from the mass [kg], the force bound [N] and the error bound
    /// [m].
    Moughamir((rehab_core::control::impedance::Moughamir, Vec<Vector3<f64>>))
);

#[pymethods]
impl Moughamir {
    #[new]
    #[pyo3(signature = (trajectory, *, mass_kg=1.0, max_force_n=100.0, max_error_m))]
    fn new(
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        mass_kg: f64,
        max_force_n: f64,
        max_error_m: f64,
    ) -> PyResult<Self> {
        let traj = rows::<3>(trajectory, "trajectory")?;
        if traj.is_empty() {
            return Err(invalid(
                py,
                "`trajectory` must have shape (N, 3), N >= 1".into(),
            ));
        }
        crate::finite_rows(py, &traj, "trajectory")?;
        let cfg = rehab_core::control::impedance::MoughamirConfig::tuned(
            mass_kg,
            max_force_n,
            max_error_m,
        )
        .or_raise(py)?;
        let m = rehab_core::control::impedance::Moughamir::new(cfg).or_raise(py)?;
        let init = PyDict::new(py);
        init.set_item("trajectory", trajectory)?;
        init.set_item("mass_kg", mass_kg)?;
        init.set_item("max_force_n", max_force_n)?;
        init.set_item("max_error_m", max_error_m)?;
        Ok(Self {
            inner: (m, traj),
            status: Status::Ok,
            init: Some(init.unbind()),
        })
    }
    /// `Moughamir(trajectory=…, mass_kg=…, …)`: the arguments it was built with.
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        crate::batch::init_repr(py, "Moughamir", self.init.as_ref())
    }
    /// Pickling through the configuration (its running state starts over).
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyAny>, Bound<'py, PyAny>))> {
        crate::batch::rebuild(
            slf.py(),
            slf.get_type().into_any(),
            slf.borrow().init.as_ref(),
        )
    }
}
sampled! {
    Moughamir,
    "x [m], ẋ [m/s] and the measured force F [N], all (3,) → dict(accel [m/s²], alpha, \
    alpha_index, x_desired_m, index).",
    |c, x: V3, xd: V3, f: V3| {
        let o = c.0.step(&c.1, &x, &xd, &f);
        (o, o.status)
    }
}

// ---------------------------------------------------------------- singularities

binding!(
    /// Sharifi et al.'s singularity-robust control (eqs. (28)–(33)): task-space control with
    /// a damped least-squares inverse away from singularities, joint-level control near them,
    /// switched with hysteresis (regions Ω0, Ω1, Ω2). Torque output [N·m]; region settings
    /// patch `RegionConfig::ur5()`.
    SingularityRobust(rehab_core::safety::singularity::SingularityRobust);
    new(py, dt_s: f64, omega_task: &Bound<'_, PyAny>,
        omega_joint: &Bound<'_, PyAny>, robot: Option<PyRef<'_, Robot>> = None; **regions) {
        let (model, wt, wj) = (
            model_of(py, robot)?,
            vecn(omega_task, "omega_task")?,
            vecn(omega_joint, "omega_joint")?,
        );
        let (inner, _) = build(py, RegionConfig::ur5(), regions, |reg| {
            rehab_core::safety::singularity::SingularityRobust::new(
                model, UR5_DH, reg, wt, wj, dt_s,
            )
        })?;
        Ok(Self::wrap(inner))
    }
);

#[pymethods]
impl SingularityRobust {
    /// The UR5 region preset as a dict.
    #[staticmethod]
    fn default_regions(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
        dict(py, &RegionConfig::ur5())
    }
    /// Region switches so far.
    #[getter]
    fn switches(&self) -> u32 {
        self.inner.switches()
    }
}
sampled! {
    SingularityRobust,
    "q [rad], q̇ [rad/s] and the tool reference (position [m], rotation, twist, accel) → \
    dict(command (τ [N·m]), region (0, 1, 2), gamma, position_error_m, \
    orientation_error_rad).",
    |c, q: V6, qd: V6, position_m: V3, rotation: M3, twist: V6, accel: V6| {
        let o = c.step(&q, &qd, &task(position_m, rotation, twist, accel));
        (o, o.status)
    }
}

binding!(
    /// The same switching at the velocity level (joint-rate command [rad/s]), for a robot
    /// whose inner loop takes joint speeds; gains `k_task`, `k_joint` [1/s].
    SingularityRobustRate(rehab_core::safety::singularity::SingularityRobustRate);
    new(py, dt_s: f64, k_task: f64, k_joint: f64,
        robot: Option<PyRef<'_, Robot>> = None; **regions) {
        let model = model_of(py, robot)?;
        let (inner, _) = build(py, RegionConfig::ur5(), regions, |reg| {
            rehab_core::safety::singularity::SingularityRobustRate::new(
                model, UR5_DH, reg, k_task, k_joint, dt_s,
            )
        })?;
        Ok(Self::wrap(inner))
    }
);

getters! { SingularityRobustRate {
    /// Region switches so far.
    switches -> u32 = switches;
} }
sampled! {
    SingularityRobustRate,
    "q [rad] and the tool reference (position [m], rotation, twist) → dict(command (q̇ \
    [rad/s]), region, gamma, position_error_m, orientation_error_rad).",
    |c, q: V6, position_m: V3, rotation: M3, twist: V6| {
        let o = c.step(&q, &task(position_m, rotation, twist, V6::zeros()));
        (o, o.status)
    }
}

binding!(
    /// Sharifi et al.'s model-free sliding impedance control (eqs. (16)–(23)). All gains are
    /// per joint (6,); see `SlidingImpedanceConfig` for the units and `default_config`. The
    /// preset's gains come from the bounds of eq. (22) of `robot` (default: the UR5 with its
    /// tooling); gains below them are refused unless `accept_gains_below_bounds=True`.
    SlidingImpedance(rehab_core::safety::singularity::SlidingImpedance);
    new(py, dt_s: f64, robot: Option<PyRef<'_, Robot>> = None; **config) {
        let model = model_of(py, robot)?;
        let preset = SlidingImpedanceConfig::for_model(&model, dt_s).or_raise(py)?;
        let (inner, _) = build(
            py,
            preset,
            config,
            rehab_core::safety::singularity::SlidingImpedance::new,
        )?;
        Ok(Self::wrap(inner))
    }
);

#[pymethods]
impl SlidingImpedance {
    /// The default tuning for a period `dt_s` [s] on `robot` (default: the UR5 with its
    /// tooling; `SlidingImpedanceConfig::for_model`), as a dict of every field, the bounds of
    /// eq. (22) among them: `SlidingImpedance(**default_config(dt))` round-trips.
    #[staticmethod]
    #[pyo3(signature = (dt_s, robot=None))]
    fn default_config<'py>(
        py: Python<'py>,
        dt_s: f64,
        robot: Option<PyRef<'_, Robot>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let model = model_of(py, robot)?;
        dict(
            py,
            &SlidingImpedanceConfig::for_model(&model, dt_s).or_raise(py)?,
        )
    }

    /// Bumpless transfer: start the conditional integrator so that its torque is `tau_nm`
    /// [N·m] (6,), e.g. the gravity torque the arm was held with before.
    fn preload(&mut self, tau_nm: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.preload(&vecn(tau_nm, "tau_nm")?);
        Ok(())
    }

    /// The last step's sliding variable z̄ [rad/s] and boundary layer φ [rad/s], each (6,).
    fn sliding(&self) -> ([f64; 6], [f64; 6]) {
        let (z, phi) = self.inner.sliding();
        (z.into(), phi.into())
    }
}
sampled! {
    SlidingImpedance,
    "q [rad], q̇ [rad/s], the rest trajectory (q_d, q̇_d) and τ̂_d [N·m] → τ [N·m] (6,).",
    |c, q: V6, qd: V6, q_d: V6, qd_d: V6, tau_d_hat: V6| c.step(&q, &qd, &q_d, &qd_d, &tau_d_hat)
}

binding!(
    /// The Kovács–Stépán law on all six axes: v = −K_p·F + ẋ_handle (eq. (3), per axis,
    /// gains [s/kg] and [s/(kg·m²)]), the wrench rotated from the sensor frame to the base
    /// frame, `delay_samples` samples of delay.
    KovacsStepan6(rehab_core::control::force::KovacsStepan6);
    new(py, gains: &Bound<'_, PyAny>, delay_samples: i64 = 1) {
        let delay_samples = count(py, delay_samples, "delay_samples")?;
        rehab_core::control::force::KovacsStepan6::new(vecn(gains, "gains")?, delay_samples)
            .wrapped(py)
    }
);
sampled! {
    KovacsStepan6,
    "The wrench in the sensor frame [N, N·m] (6,), the sensor's rotation in the base frame \
    (3, 3) and the handle twist in the base frame (6,) → the commanded TCP twist [m/s, \
    rad/s] in the base frame (6,).",
    |c, wrench_in_sensor: V6, base_from_sensor: M3, handle_twist_in_base: V6|
        c.step(&wrench_in_sensor, &base_from_sensor, &handle_twist_in_base)
}

// ---------------------------------------------------------------- the supervisor

/// The safety supervisor: ISO/TS 15066 contact limits, taught thresholds, torque/speed/
/// workspace limits, sensor faults, stop categories and the hold → passive sequence.
/// Keyword arguments patch `SupervisorConfig::ur5(dt_s)`. Its `step` takes the optional
/// inputs (path point, overrun, e-stop, power) as keywords; `run` leaves them out.
#[pyclass(module = "rehab._rehab")]
pub struct Supervisor {
    inner: rehab_core::safety::supervisor::Supervisor,
    /// The arguments it was built with (repr, pickling).
    init: Option<Py<PyDict>>,
}

record! { SafetyOutput {
    tau_nm, brake,
    state: |o: &SafetyOutput| o.state.name(),
    clipped,
    new_events: |o: &SafetyOutput| u64::from(o.new_events),
} }
record! { SafetyEvent {
    t_s,
    kind: |e: &SafetyEvent| e.kind.name(),
    reason, value, limit,
    index: |e: &SafetyEvent| i64::from(e.index),
    from: |e: &SafetyEvent| e.from.name(),
    to: |e: &SafetyEvent| e.to.name(),
} }

new!(Supervisor(py, dt_s: f64, robot: Option<PyRef<'_, Robot>> = None; **config) {
    let model = model_of(py, robot)?;
    let (inner, _) = build(py, SupervisorConfig::ur5(dt_s), config, |c| {
        rehab_core::safety::supervisor::Supervisor::new(model, c)
    })?;
    Ok(Self { inner, init: None })
});

#[pymethods]
impl Supervisor {
    /// The UR5 preset as a dict.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        dict(py, &SupervisorConfig::ur5(dt_s))
    }
    /// One period. Time [s], q [rad], q̇ [rad/s], commanded τ [N·m], sensed wrench [N, N·m]
    /// in the base frame, the sensor's sample counter, the nearest path point [m] →
    /// dict(tau_nm, brake, state, clipped, new_events).
    #[pyo3(signature = (t_s, q, qd, tau_cmd, wrench, sensor_seq, *, path_point_m=None, overrun=false, estop=false, power_ok=true))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t_s: f64,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        tau_cmd: &Bound<'_, PyAny>,
        wrench: &Bound<'_, PyAny>,
        sensor_seq: u64,
        path_point_m: Option<&Bound<'_, PyAny>>,
        overrun: bool,
        estop: bool,
        power_ok: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let inp = SafetyInput {
            path_point_m: path_point_m.map_or(Ok(Vector3::zeros()), |p| vecn(p, "path_point_m"))?,
            overrun,
            estop,
            power_ok,
            ..SafetyInput::nominal(
                t_s,
                vecn(q, "q")?,
                vecn(qd, "qd")?,
                vecn(tau_cmd, "tau_cmd")?,
                vecn(wrench, "wrench")?,
                sensor_seq,
            )
        };
        crate::batch::emit_one(py, &self.inner.step(&inp))
    }
    /// Ask for a reset (leaves a protective stop through hold → passive).
    fn request_reset(&mut self) {
        self.inner.request_reset();
    }
    /// The state name.
    #[getter]
    fn state(&self) -> &'static str {
        self.inner.state().name()
    }
    /// The events so far: list of dicts (t_s, kind, reason, value, limit, index, from, to).
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        use crate::batch::Out;
        self.inner.events().map(|e| e.one(py)).collect()
    }
    /// Batch: t_s (K,), q, q̇, τ_cmd, wrench (K, 6), sensor_seq (K,) → dict(tau_nm (K, 6),
    /// brake (K,), state (list of K names), clipped (K,), new_events (K,)); no path point,
    /// e-stop or faults.
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        t_s: Vec<f64>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        tau_cmd: &Bound<'_, PyAny>,
        wrench: &Bound<'_, PyAny>,
        sensor_seq: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        use crate::batch::Arg;
        let (a, b, c, w) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<6>(tau_cmd, "tau_cmd")?,
            rows::<6>(wrench, "wrench")?,
        );
        let seq = u64::many(sensor_seq, "sensor_seq")?;
        let k = same_len(
            py,
            &[
                ("t_s", t_s.len()),
                ("q", a.len()),
                ("qd", b.len()),
                ("tau_cmd", c.len()),
                ("wrench", w.len()),
                ("sensor_seq", seq.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let outs = crate::batch::chunked(py, k, |i| {
            inner.step(&SafetyInput::nominal(
                t_s[i], a[i], b[i], c[i], w[i], seq[i],
            ))
        })?;
        crate::batch::emit_many(py, outs)
    }
}

/// Register the classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Pid>()?;
    m.add_class::<KovacsStepan>()?;
    m.add_class::<LowPass>()?;
    m.add_class::<ForceLaw>()?;
    m.add_class::<Trigger>()?;
    m.add_class::<StabilityGuard>()?;
    m.add_class::<JointId>()?;
    m.add_class::<TaskId>()?;
    m.add_class::<RaibertCraig>()?;
    m.add_class::<WedelSaridis>()?;
    m.add_class::<ThesisHybrid>()?;
    m.add_class::<Impedance>()?;
    m.add_class::<Admittance>()?;
    m.add_class::<Moughamir>()?;
    m.add_class::<SingularityRobust>()?;
    m.add_class::<SingularityRobustRate>()?;
    m.add_class::<SlidingImpedance>()?;
    m.add_class::<KovacsStepan6>()?;
    m.add_class::<Supervisor>()?;
    Ok(())
}
