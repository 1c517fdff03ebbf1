//! Controller configurations to and from Python dicts.
//!
//! Every config of `rehab-core` is built from a preset (the same presets the Rust side uses)
//! and updated from keyword arguments or a dict: `update` walks the dict, names an unknown
//! field together with the accepted ones, and converts each value with a message that names
//! the dotted path of the field (`trigger.dt_s must be a number`). `to_py` gives the complete
//! configuration back as a dict, so `Cls(**cls.default_config(...))` round-trips.

use nalgebra::{Matrix3, SVector, Vector3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use rehab_core::control::assist::{GravityAwareReference, Mode, TriggerConfig};
use rehab_core::control::blocks::{AntiWindup, PidConfig};
use rehab_core::control::guard::GuardConfig;
use rehab_core::control::hybrid::{CirclePath, ForceLaw, ThesisHybridConfig};
use rehab_core::control::impedance::{ImpedanceParams, MoughamirConfig};
use rehab_core::safety::singularity::{RegionConfig, SlidingImpedanceConfig};
use rehab_core::safety::supervisor::{
    BodyRegion, LimitAction, StopCategory, SupervisorConfig, Workspace,
};

use crate::invalid;

/// A value that a Python object can update in place and that converts back to Python.
pub trait PyField: Sized {
    /// Replace (or, for structs, patch) `self` from `ob`; `name` is the dotted field path.
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()>;
    /// The value as a Python object.
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
    /// A starting value when an `Option` field is set from `None` to something.
    fn blank() -> Option<Self> {
        None
    }
}

fn expected(ob: &Bound<'_, PyAny>, name: &str, what: &str) -> PyErr {
    let got = ob
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    invalid(ob.py(), format!("`{name}` must be {what}, got {got}"))
}

impl PyField for f64 {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        if ob.is_instance_of::<pyo3::types::PyBool>() {
            return Err(expected(ob, name, "a number"));
        }
        let v: f64 = ob.extract().map_err(|_| expected(ob, name, "a number"))?;
        if v.is_nan() {
            return Err(invalid(ob.py(), format!("`{name}` must not be NaN")));
        }
        *self = v;
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(self.into_pyobject(py)?.into_any())
    }
    fn blank() -> Option<Self> {
        Some(0.0)
    }
}

impl PyField for bool {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        *self = ob
            .cast::<pyo3::types::PyBool>()
            .map_err(|_| expected(ob, name, "True or False"))?
            .is_true();
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pyo3::types::PyBool::new(py, *self).to_owned().into_any())
    }
}

macro_rules! int_field {
    ($t:ty) => {
        impl PyField for $t {
            fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
                if ob.is_instance_of::<pyo3::types::PyBool>() {
                    return Err(expected(ob, name, "a non-negative integer"));
                }
                *self = ob
                    .extract()
                    .map_err(|_| expected(ob, name, "a non-negative integer"))?;
                Ok(())
            }
            fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(self.into_pyobject(py)?.into_any())
            }
        }
    };
}
int_field!(usize);
int_field!(u32);

impl<const N: usize> PyField for SVector<f64, N> {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        *self = crate::vecn::<N>(ob, name)?;
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(crate::arr1(py, self.as_slice()).into_any())
    }
    fn blank() -> Option<Self> {
        Some(Self::zeros())
    }
}

impl PyField for Matrix3<f64> {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        let rows: Vec<Vec<f64>> = ob
            .extract()
            .map_err(|_| expected(ob, name, "a (3, 3) array of numbers"))?;
        if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
            return Err(invalid(ob.py(), format!("`{name}` must have shape (3, 3)")));
        }
        let m = Self::from_fn(|r, c| rows[r][c]);
        if m.iter().any(|x| !x.is_finite()) {
            return Err(invalid(ob.py(), format!("`{name}` must be finite")));
        }
        *self = m;
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(crate::mat(py, self)?.into_any())
    }
}

impl<T: PyField> PyField for Option<T> {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        if ob.is_none() {
            *self = None;
            return Ok(());
        }
        let mut v = match self.take() {
            Some(v) => v,
            None => T::blank().ok_or_else(|| {
                invalid(
                    ob.py(),
                    format!("`{name}` cannot be set from None; give the whole value"),
                )
            })?,
        };
        v.update(ob, name)?;
        *self = Some(v);
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self {
            Some(v) => v.to_py(py),
            None => Ok(py.None().into_bound(py)),
        }
    }
}

/// Unit enums as strings.
macro_rules! name_enum {
    ($t:ty { $($s:literal => $v:expr),* $(,)? }) => {
        impl PyField for $t {
            fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
                let s: String = ob.extract().map_err(|_| expected(ob, name, "a string"))?;
                *self = match s.as_str() {
                    $($s => $v,)*
                    other => {
                        return Err(invalid(
                            ob.py(),
                            format!(
                                "`{name}` = {other:?}: expected one of {}",
                                [$($s),*].join(", ")
                            ),
                        ))
                    }
                };
                Ok(())
            }
            fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                $(if *self == $v {
                    return Ok(PyString::new(py, $s).into_any());
                })*
                Ok(py.None().into_bound(py))
            }
        }
    };
}

name_enum!(Mode {
    "passive" => Mode::Passive,
    "active-assisted" => Mode::ActiveAssisted,
    "resistive" => Mode::Resistive,
    "error-amplification" => Mode::ErrorAmplification,
    "counterbalance" => Mode::Counterbalance,
});
name_enum!(LimitAction {
    "clip" => LimitAction::Clip,
    "stop" => LimitAction::Stop,
});
name_enum!(StopCategory {
    "cat0" => StopCategory::Cat0,
    "cat1" => StopCategory::Cat1,
    "cat2" => StopCategory::Cat2,
});
name_enum!(BodyRegion {
    "upper-arm" => BodyRegion::UpperArm,
    "lower-arm" => BodyRegion::LowerArm,
    "hand" => BodyRegion::Hand,
});

fn as_dict<'a, 'py>(ob: &'a Bound<'py, PyAny>, name: &str) -> PyResult<&'a Bound<'py, PyDict>> {
    ob.cast::<PyDict>()
        .map_err(|_| expected(ob, name, "a dict"))
}

fn join(prefix: &str, field: &str) -> String {
    if prefix.is_empty() {
        field.to_string()
    } else {
        format!("{prefix}.{field}")
    }
}

/// Patch a struct field by field from a dict; unknown keys are errors listing the fields.
pub fn patch<F>(ob: &Bound<'_, PyAny>, name: &str, fields: &[&str], mut set: F) -> PyResult<()>
where
    F: FnMut(&str, &Bound<'_, PyAny>, &str) -> PyResult<()>,
{
    for (k, v) in as_dict(ob, name)?.iter() {
        let key: String = k
            .extract()
            .map_err(|_| invalid(ob.py(), format!("keys of `{name}` must be strings")))?;
        if !fields.contains(&key.as_str()) {
            return Err(invalid(
                ob.py(),
                format!(
                    "unknown field `{}`; expected one of: {}",
                    join(name, &key),
                    fields.join(", ")
                ),
            ));
        }
        set(&key, &v, &join(name, &key))?;
    }
    Ok(())
}

/// Plain structs: every named field is itself a [`PyField`].
macro_rules! struct_field {
    ($t:ty { $($f:ident),* $(,)? }) => {
        impl PyField for $t {
            fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
                patch(ob, name, &[$(stringify!($f)),*], |k, v, path| match k {
                    $(stringify!($f) => self.$f.update(v, path),)*
                    _ => Ok(()),
                })
            }
            fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                let d = PyDict::new(py);
                $(d.set_item(stringify!($f), self.$f.to_py(py)?)?;)*
                Ok(d.into_any())
            }
        }
    };
}

struct_field!(TriggerConfig {
    threshold_n,
    reference_n,
    enabled,
    mean_window,
    dwell_s,
    hysteresis_n,
    adapt_fraction,
    adapt_max_n,
    dt_s
});
struct_field!(GuardConfig {
    m2_kg,
    tau_s,
    kp_nominal_s_per_kg,
    margin,
    forgetting,
    s_initial_n_per_m,
    max_gain_rate
});
struct_field!(ImpedanceParams {
    mass_kg,
    damping_n_s_per_m,
    stiffness_n_per_m
});
struct_field!(MoughamirConfig {
    mass_kg,
    stiffness_n_per_m,
    damping_n_s_per_m,
    max_error_m,
    gravity_m_per_s2
});
struct_field!(CirclePath {
    center_m,
    radius_m,
    direction
});
struct_field!(ThesisHybridConfig {
    dt_s,
    path,
    deadband_m,
    radial_kp_n_per_m,
    radial_kd_n_s_per_m,
    plane_kp_n_per_m,
    plane_kd_n_s_per_m,
    rot_kp_nm_per_rad,
    rot_kd_nm_s_per_rad,
    rotation_ref,
    tangential_damping_n_s_per_m,
    force_law,
    trigger,
    gravity_ref,
    mode,
    mode_ramp_s,
    coriolis_compensation
});
struct_field!(SupervisorConfig {
    dt_s,
    taught_thresholds,
    taught_norm_n,
    taught_margin,
    region,
    transient_s,
    torque_limit_nm,
    torque_action,
    speed_limit_rad_per_s,
    speed_action,
    tcp_speed_limit_m_per_s,
    tcp_speed_action,
    workspace,
    workspace_action,
    wall_stiffness_n_per_m,
    brake_damping_nm_s_per_rad,
    sensor_range_n,
    stale_periods,
    hold_kp,
    hold_kd,
    force_stop,
    fault_stop,
    estop_stop,
    limit_stop,
    hold_before_passive_s,
    min_singularity_measure,
    brake_after_s
});
struct_field!(SlidingImpedanceConfig {
    kd,
    kp,
    kf,
    k1,
    k2,
    k3,
    k,
    boundary_layer,
    dt_s
});

impl PyField for GravityAwareReference {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        patch(ob, name, &["arm_mass_kg", "g_m_per_s2"], |k, v, path| {
            if k == "arm_mass_kg" {
                self.arm_mass_kg.update(v, path)
            } else {
                self.g_m_per_s2.update(v, path)
            }
        })
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = PyDict::new(py);
        d.set_item("arm_mass_kg", self.arm_mass_kg)?;
        d.set_item("g_m_per_s2", self.g_m_per_s2)?;
        Ok(d.into_any())
    }
    fn blank() -> Option<Self> {
        Some(Self {
            arm_mass_kg: 0.0,
            g_m_per_s2: 9.81,
        })
    }
}

impl PyField for RegionConfig {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        const F: [&str; 8] = [
            "eps",
            "alpha",
            "beta",
            "delta",
            "lambda_max",
            "max_linear_m_per_s",
            "max_angular_rad_per_s",
            "joint_speed_limit_rad_per_s",
        ];
        patch(ob, name, &F, |k, v, path| match k {
            "eps" => {
                let mut e = SVector::<f64, 3>::from(self.eps);
                e.update(v, path)?;
                self.eps = [e[0], e[1], e[2]];
                Ok(())
            }
            "alpha" => self.alpha.update(v, path),
            "beta" => self.beta.update(v, path),
            "delta" => self.delta.update(v, path),
            "lambda_max" => self.lambda_max.update(v, path),
            "max_linear_m_per_s" => self.max_linear_m_per_s.update(v, path),
            "max_angular_rad_per_s" => self.max_angular_rad_per_s.update(v, path),
            _ => self.joint_speed_limit_rad_per_s.update(v, path),
        })
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = PyDict::new(py);
        d.set_item("eps", crate::arr1(py, &self.eps))?;
        d.set_item("alpha", self.alpha)?;
        d.set_item("beta", self.beta)?;
        d.set_item("delta", self.delta)?;
        d.set_item("lambda_max", self.lambda_max)?;
        d.set_item("max_linear_m_per_s", self.max_linear_m_per_s)?;
        d.set_item("max_angular_rad_per_s", self.max_angular_rad_per_s)?;
        d.set_item(
            "joint_speed_limit_rad_per_s",
            self.joint_speed_limit_rad_per_s,
        )?;
        Ok(d.into_any())
    }
}

fn kind_of(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<String>> {
    match as_dict(ob, name)?.get_item("kind")? {
        Some(k) => {
            Ok(Some(k.extract().map_err(|_| {
                expected(&k, &join(name, "kind"), "a string")
            })?))
        }
        None => Ok(None),
    }
}

/// Copy of a dict without its `kind` key.
fn without_kind<'py>(ob: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let d = as_dict(ob, name)?.copy()?;
    if d.contains("kind")? {
        d.del_item("kind")?;
    }
    Ok(d.into_any())
}

impl PyField for PidConfig {
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        const F: [&str; 9] = [
            "kp",
            "ti_s",
            "td_s",
            "tf_s",
            "dt_s",
            "out_min",
            "out_max",
            "anti_windup",
            "tt_s",
        ];
        patch(ob, name, &F, |k, v, path| match k {
            "kp" => self.kp.update(v, path),
            "ti_s" => self.ti_s.update(v, path),
            "td_s" => self.td_s.update(v, path),
            "tf_s" => self.tf_s.update(v, path),
            "dt_s" => self.dt_s.update(v, path),
            "out_min" => self.out_min.update(v, path),
            "out_max" => self.out_max.update(v, path),
            "anti_windup" => {
                let s: String = v.extract().map_err(|_| expected(v, path, "a string"))?;
                self.anti_windup = match s.as_str() {
                    "clamping" => AntiWindup::Clamping,
                    "back-calculation" => match self.anti_windup {
                        a @ AntiWindup::BackCalculation { .. } => a,
                        AntiWindup::Clamping => AntiWindup::BackCalculation { tt_s: 1.0 },
                    },
                    other => {
                        return Err(invalid(
                            v.py(),
                            format!("`{path}` = {other:?}: expected clamping or back-calculation"),
                        ))
                    }
                };
                Ok(())
            }
            _ => {
                let mut tt = match self.anti_windup {
                    AntiWindup::BackCalculation { tt_s } => tt_s,
                    AntiWindup::Clamping => 1.0,
                };
                tt.update(v, path)?;
                self.anti_windup = AntiWindup::BackCalculation { tt_s: tt };
                Ok(())
            }
        })
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = PyDict::new(py);
        d.set_item("kp", self.kp)?;
        d.set_item("ti_s", self.ti_s)?;
        d.set_item("td_s", self.td_s)?;
        d.set_item("tf_s", self.tf_s)?;
        d.set_item("dt_s", self.dt_s)?;
        d.set_item("out_min", self.out_min)?;
        d.set_item("out_max", self.out_max)?;
        match self.anti_windup {
            AntiWindup::Clamping => d.set_item("anti_windup", "clamping")?,
            AntiWindup::BackCalculation { tt_s } => {
                d.set_item("anti_windup", "back-calculation")?;
                d.set_item("tt_s", tt_s)?;
            }
        }
        Ok(d.into_any())
    }
}

impl PyField for ForceLaw {
    /// `{"kind": "pid", kp, ti_s, ...}` or `{"kind": "lowpass", "gain": .., "tau_s": ..}`.
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        let kind = kind_of(ob, name)?;
        let rest = without_kind(ob, name)?;
        match (kind.as_deref(), &mut *self) {
            (Some("pid") | None, Self::Pid(p)) => p.update(&rest, name),
            (Some("pid"), Self::LowPass { tau_s, .. }) => {
                let mut p = PidConfig::thesis((*tau_s).min(0.002));
                p.update(&rest, name)?;
                *self = Self::Pid(p);
                Ok(())
            }
            (Some("lowpass") | None, Self::LowPass { gain, tau_s }) => {
                patch(&rest, name, &["gain", "tau_s"], |k, v, path| {
                    if k == "gain" {
                        gain.update(v, path)
                    } else {
                        tau_s.update(v, path)
                    }
                })
            }
            (Some("lowpass"), Self::Pid(_)) => {
                let (mut gain, mut tau_s) = (1.0, 1.0);
                patch(&rest, name, &["gain", "tau_s"], |k, v, path| {
                    if k == "gain" {
                        gain.update(v, path)
                    } else {
                        tau_s.update(v, path)
                    }
                })?;
                *self = Self::LowPass { gain, tau_s };
                Ok(())
            }
            (Some(other), _) => Err(invalid(
                ob.py(),
                format!("`{name}.kind` = {other:?}: expected pid or lowpass"),
            )),
        }
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self {
            Self::Pid(p) => {
                let d = p.to_py(py)?;
                d.set_item("kind", "pid")?;
                Ok(d)
            }
            Self::LowPass { gain, tau_s } => {
                let d = PyDict::new(py);
                d.set_item("kind", "lowpass")?;
                d.set_item("gain", gain)?;
                d.set_item("tau_s", tau_s)?;
                Ok(d.into_any())
            }
        }
    }
}

impl PyField for Workspace {
    /// `{"kind": "none"}`, `{"kind": "box", "min_m": .., "max_m": ..}` or
    /// `{"kind": "around-path", "radius_m": ..}` or
    /// `{"kind": "sphere", "center_m": .., "radius_m": ..}`.
    fn update(&mut self, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        let kind = kind_of(ob, name)?;
        let rest = without_kind(ob, name)?;
        let kind = kind.unwrap_or_else(|| {
            match self {
                Self::None => "none",
                Self::Box { .. } => "box",
                Self::AroundPath { .. } => "around-path",
                Self::Sphere { .. } => "sphere",
            }
            .to_string()
        });
        match kind.as_str() {
            "none" => {
                patch(&rest, name, &[], |_, _, _| Ok(()))?;
                *self = Self::None;
            }
            "box" => {
                let (mut lo, mut hi) = match *self {
                    Self::Box { min_m, max_m } => (min_m, max_m),
                    _ => (Vector3::repeat(-1.0), Vector3::repeat(1.0)),
                };
                patch(&rest, name, &["min_m", "max_m"], |k, v, path| {
                    if k == "min_m" {
                        lo.update(v, path)
                    } else {
                        hi.update(v, path)
                    }
                })?;
                *self = Self::Box {
                    min_m: lo,
                    max_m: hi,
                };
            }
            "around-path" => {
                let mut r = match *self {
                    Self::AroundPath { radius_m } => radius_m,
                    _ => 0.1,
                };
                patch(&rest, name, &["radius_m"], |_, v, path| r.update(v, path))?;
                *self = Self::AroundPath { radius_m: r };
            }
            "sphere" => {
                let (mut c, mut r) = match *self {
                    Self::Sphere { center_m, radius_m } => (center_m, radius_m),
                    _ => (Vector3::zeros(), 0.1),
                };
                patch(&rest, name, &["center_m", "radius_m"], |k, v, path| {
                    if k == "center_m" {
                        c.update(v, path)
                    } else {
                        r.update(v, path)
                    }
                })?;
                *self = Self::Sphere {
                    center_m: c,
                    radius_m: r,
                };
            }
            other => {
                return Err(invalid(
                    ob.py(),
                    format!("`{name}.kind` = {other:?}: expected none, box, around-path or sphere"),
                ))
            }
        }
        Ok(())
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = PyDict::new(py);
        match self {
            Self::None => d.set_item("kind", "none")?,
            Self::Box { min_m, max_m } => {
                d.set_item("kind", "box")?;
                d.set_item("min_m", crate::arr1(py, min_m.as_slice()))?;
                d.set_item("max_m", crate::arr1(py, max_m.as_slice()))?;
            }
            Self::AroundPath { radius_m } => {
                d.set_item("kind", "around-path")?;
                d.set_item("radius_m", radius_m)?;
            }
            Self::Sphere { center_m, radius_m } => {
                d.set_item("kind", "sphere")?;
                d.set_item("center_m", crate::arr1(py, center_m.as_slice()))?;
                d.set_item("radius_m", radius_m)?;
            }
        }
        Ok(d.into_any())
    }
}

/// Start from `preset`, apply `kwargs` (may be None), return the config.
pub fn configure<T: PyField>(mut preset: T, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<T> {
    if let Some(k) = kwargs {
        preset.update(k.as_any(), "")?;
    }
    Ok(preset)
}
