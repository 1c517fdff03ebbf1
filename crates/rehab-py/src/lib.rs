//! Python bindings: the compiled module `rehab._rehab` under the pure-Python package `rehab`.
//! Thin: every call forwards to `rehab-core` / `rehab-sim`; Rust errors become the exception
//! classes of `rehab.errors` (all under `rehab.RehabError`; bad input also `ValueError`).
#![allow(clippy::needless_pass_by_value, clippy::type_complexity, unsafe_code)]

use nalgebra::{Matrix4, SVector};
use numpy::ndarray::{Array1, Array2};
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehab_core::analysis::chart::{Axis, Method, Param, TeachingInChart};
use rehab_core::analysis::sim::simulate_teaching_in;
use rehab_core::analysis::TeachingIn as CoreTeachingIn;
use rehab_core::robot::ur5::{inverse_kinematics_of, Ur5Singularity, UR5_DH};
use rehab_core::robot::{Data, Model};
use rehab_core::RehabError;

mod batch;
mod config;
mod controllers;

use batch::{chunked, rows, same_len};

/// An `InvalidInputError` (also a `ValueError`) with this message.
pub(crate) fn invalid(py: Python<'_>, msg: String) -> PyErr {
    err(py, "InvalidInputError", msg)
}

/// A length-N float vector from any sequence or 1-D array (ints are converted), finite, or an
/// error naming the field.
pub(crate) fn vecn<const N: usize>(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<SVector<f64, N>> {
    let py = ob.py();
    let bad_len = |n: usize| invalid(py, format!("`{name}` must have shape ({N},), got ({n},)"));
    let v = if let Ok(a) = ob.cast::<PyArray1<f64>>() {
        // the fast path: a float64 array, read in place (strided views included).
        // SAFETY: the GIL is held and the values are copied out before returning; no Rust
        // code holds a mutable borrow of a Python array here (numpy's borrow tracking, which
        // `readonly()` would add, costs more than the copy).
        let view = unsafe { a.as_array() };
        if view.len() != N {
            return Err(bad_len(view.len()));
        }
        SVector::<f64, N>::from_iterator(view.iter().copied())
    } else {
        let list: Vec<f64> = ob.extract().map_err(|_| {
            invalid(
                py,
                format!("`{name}` must be a sequence of {N} numbers (shape ({N},))"),
            )
        })?;
        if list.len() != N {
            return Err(bad_len(list.len()));
        }
        SVector::<f64, N>::from_column_slice(&list)
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(invalid(
            py,
            format!("`{name}` must be finite (no NaN or inf)"),
        ));
    }
    Ok(v)
}

/// A count from Python (a delay in samples, a number of modes), or an error naming the
/// keyword: a negative int would otherwise raise a bare `OverflowError` that names nothing.
pub(crate) fn count(py: Python<'_>, v: i64, name: &str) -> PyResult<usize> {
    usize::try_from(v)
        .ok()
        .filter(|&n| n <= 1_000_000)
        .ok_or_else(|| {
            invalid(
                py,
                format!("`{name}` = {v}: expected an integer in 0..=1000000"),
            )
        })
}

/// A 1-D float array.
pub(crate) fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

pub(crate) fn err(py: Python<'_>, class: &str, msg: String) -> PyErr {
    match py.import("rehab.errors").and_then(|m| m.getattr(class)) {
        Ok(cls) => match cls.cast_into::<pyo3::types::PyType>() {
            Ok(t) => PyErr::from_type(t, msg),
            Err(_) => pyo3::exceptions::PyValueError::new_err(msg),
        },
        Err(e) => e,
    }
}

pub(crate) fn core_err(py: Python<'_>, e: RehabError) -> PyErr {
    let msg = e.to_string();
    core_err_msg(py, &e, msg)
}

/// The Python class of a core error, with `msg` (a field renamed to the user's path).
pub(crate) fn core_err_msg(py: Python<'_>, e: &RehabError, msg: String) -> PyErr {
    let class = match e {
        RehabError::Unreachable { .. } => "UnreachableError",
        RehabError::Numerical { .. } | RehabError::Singular { .. } => "NumericalError",
        _ => "InvalidInputError",
    };
    err(py, class, msg)
}

/// The teaching-in loop of Kovács & Stépán (2002) in closed form: the handle mass
/// `m2` [kg] on the relaxer spring `s2` [N/m] (in series with the sensor `s1` [N/m] when
/// given, s = s1·s2/(s1 + s2), else s = s2), a force sampled every `tau` [s] with ZOH and one
/// sample of delay, and the velocity law v = −kp·F + ẋ2 (eq. (3)) with kp [s/kg].
///
/// ωn = √(s/m2) [rad/s] (eq. (5)), γ = ωn·τ and p = kp·s/ωn (eq. (22)), the multipliers
/// (eqs. (23), (28)), the stiffness limit m2·π²/(4τ²) [N/m] (eq. (38)), the critical gain
/// ωn/(s·tan γ) [s/kg] (eq. (39)), the force-error ratio 3τ/(2·kp·m2 + 3τ) (eq. (7)) and
/// the Neimark–Sacker frequency [Hz] (eqs. (32)–(33), (41)).
#[pyclass(module = "rehab._rehab", frozen)]
struct TeachingIn {
    inner: CoreTeachingIn,
}

#[pymethods]
impl TeachingIn {
    #[new]
    #[pyo3(signature = (*, m2, s2, tau, s1=None))]
    fn new(py: Python<'_>, m2: f64, s2: f64, tau: f64, s1: Option<f64>) -> PyResult<Self> {
        CoreTeachingIn::new(m2, s2, tau, s1)
            .map(|inner| Self { inner })
            .map_err(|e| core_err(py, e))
    }
    /// Natural angular frequency ωn = √(s/m2) [rad/s] (eq. (5)).
    #[getter]
    fn omega_n(&self) -> f64 {
        self.inner.omega_n()
    }
    /// Dimensionless sampling time γ = ωn·τ (eq. (22)).
    #[getter]
    fn gamma(&self) -> f64 {
        self.inner.gamma()
    }
    /// Stiffness limit m2·π²/(4τ²) [N/m] (eq. (38)): above it no positive gain is stable.
    #[getter]
    fn stiffness_limit(&self) -> f64 {
        self.inner.stiffness_limit_n_per_m()
    }
    /// Critical gain ωn/(s·tan γ) [s/kg] (eq. (39)); None above the stiffness limit.
    #[getter]
    fn critical_gain(&self) -> Option<f64> {
        self.inner.critical_gain()
    }
    /// Dimensionless Neimark–Sacker frequency ω (eqs. (32)–(33)); None where no NS boundary.
    #[getter]
    fn ns_omega(&self) -> Option<f64> {
        self.inner.ns_omega()
    }
    /// Neimark–Sacker vibration frequency ω/(2πτ) [Hz] (eq. (41)).
    #[getter]
    fn ns_frequency_hz(&self) -> Option<f64> {
        self.inner.ns_frequency_hz()
    }
    /// Dimensionless gain p = kp·s/ωn (eq. (22)) of `kp` [s/kg].
    fn p(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        CoreTeachingIn::check_gain(kp).map_err(|e| core_err(py, e))?;
        let v = self.inner.p(kp);
        finite_result(py, &[v])?;
        Ok(v)
    }
    /// The three multipliers [μ1 = 1, μ2, μ3] at `kp` [s/kg] (eqs. (23), (28)).
    fn multipliers<'py>(
        &self,
        py: Python<'py>,
        kp: f64,
    ) -> PyResult<Bound<'py, PyArray1<Complex64>>> {
        CoreTeachingIn::check_gain(kp).map_err(|e| core_err(py, e))?;
        let m = self.inner.multipliers(kp);
        finite_result(py, &m.iter().flat_map(|z| [z.re, z.im]).collect::<Vec<_>>())?;
        Ok(Array1::from_iter(m.iter().map(|z| Complex64::new(z.re, z.im))).into_pyarray(py))
    }
    /// max(|μ2|, |μ3|) at `kp` [s/kg] (μ1 = 1 is the free translation, §5.3).
    fn spectral_radius(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        CoreTeachingIn::check_gain(kp).map_err(|e| core_err(py, e))?;
        let v = self.inner.spectral_radius(kp);
        finite_result(py, &[v])?;
        Ok(v)
    }
    /// Spectral radius < 1 at `kp` [s/kg].
    fn is_stable(&self, py: Python<'_>, kp: f64) -> PyResult<bool> {
        CoreTeachingIn::check_gain(kp).map_err(|e| core_err(py, e))?;
        finite_result(py, &[self.inner.spectral_radius(kp)])?;
        Ok(self.inner.is_stable(kp))
    }
    /// |ΔF/F0| = 3τ/(2·kp·m2 + 3τ) at `kp` [s/kg] (eq. (7)).
    fn force_error_ratio(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        CoreTeachingIn::check_gain(kp).map_err(|e| core_err(py, e))?;
        let v = self.inner.force_error_ratio(kp);
        finite_result(py, &[v])?;
        Ok(v)
    }
    /// Exact sampled-data simulation (piecewise analytic, ZOH, one sample of delay) at
    /// `kp` [s/kg] under a constant `force` [N] for `duration` [s], `substeps` output points
    /// per sample: (t [s], ΔF [N]). At most 2 000 000 points (refused beyond, before any
    /// allocation).
    #[pyo3(signature = (kp, force, duration, substeps=10))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        kp: f64,
        force: f64,
        duration: f64,
        substeps: i64,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        let substeps = count(py, substeps, "substeps")?;
        if !force.is_finite() {
            return Err(err(
                py,
                "InvalidInputError",
                "`force` must be finite".into(),
            ));
        }
        let ti = self.inner;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (t, fe) = interruptible(py, &stop, move || {
            simulate_teaching_in(&ti, kp, &|_| force, duration, substeps)
        })?
        .map_err(|e| core_err(py, e))?;
        finite_result(py, &fe)?;
        Ok((t.into_pyarray(py), fe.into_pyarray(py)))
    }
}

fn param(py: Python<'_>, name: &str) -> PyResult<Param> {
    Ok(match name {
        "gamma" => Param::Gamma,
        "p" => Param::P,
        "tau" | "tau_s" => Param::TauS,
        "kp" | "kp_s_per_kg" => Param::KpSPerKg,
        "s2" | "s2_n_per_m" => Param::S2NPerM,
        "m2" | "m2_kg" => Param::M2Kg,
        "delay" | "delay_samples" => Param::Delay,
        other => {
            return Err(err(
                py,
                "InvalidInputError",
                format!(
                    "unknown chart axis `{other}`: expected gamma, p, tau, kp, s2, m2 or delay"
                ),
            ))
        }
    })
}

/// A stability chart: dict with x, y (1-D), spectral_radius and stable (2-D, [y, x]).
#[pyfunction]
#[pyo3(signature = (x, y, *, m2=3.0, s2=1200.0, tau=0.03, kp=0.01, delay=1, method="closed-form"))]
#[allow(clippy::too_many_arguments)]
fn chart<'py>(
    py: Python<'py>,
    x: (String, f64, f64, i64),
    y: (String, f64, f64, i64),
    m2: f64,
    s2: f64,
    tau: f64,
    kp: f64,
    delay: i64,
    method: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let delay = count(py, delay, "delay")?;
    let base = CoreTeachingIn::new(m2, s2, tau, None).map_err(|e| core_err(py, e))?;
    let (xn, yn) = (count(py, x.3, "x.n")?, count(py, y.3, "y.n")?);
    let ax = Axis::new(param(py, &x.0)?, x.1, x.2, xn).map_err(|e| core_err(py, e))?;
    let ay = Axis::new(param(py, &y.0)?, y.1, y.2, yn).map_err(|e| core_err(py, e))?;
    let m = match method {
        "closed-form" => Method::ClosedForm,
        "eigen" => Method::MapEigenvalues,
        "general" => Method::General,
        other => {
            return Err(err(
                py,
                "InvalidInputError",
                format!("unknown method `{other}`: closed-form, eigen or general"),
            ))
        }
    };
    let spec = TeachingInChart {
        base,
        kp_s_per_kg: kp,
        delay_samples: delay,
        ms_kg: 0.0,
    };
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    let c = interruptible(py, &stop, move || spec.compute_until(ax, ay, m, &flag))?
        .map_err(|e| core_err(py, e))?;
    let rho = Array2::from_shape_vec((ay.n, ax.n), c.spectral_radius.clone())
        .map_err(|e| err(py, "NumericalError", e.to_string()))?;
    let stable = rho.mapv(|r| r < 1.0);
    let d = PyDict::new(py);
    d.set_item("x", ax.values().into_pyarray(py))?;
    d.set_item("y", ay.values().into_pyarray(py))?;
    d.set_item("spectral_radius", rho.into_pyarray(py))?;
    d.set_item("stable", stable.into_pyarray(py))?;
    Ok(d)
}

/// A 6-joint serial arm from URDF.
#[pyclass(module = "rehab._rehab")]
pub(crate) struct Robot {
    pub(crate) model: Model<6>,
    data: Data<6>,
}

/// A result matrix, refused when not finite: finite inputs far outside what the dynamics
/// can represent (a joint speed of 1e300 rad/s) overflow, and NaN must not travel on.
pub(crate) fn mat<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &nalgebra::SMatrix<f64, R, C>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    finite_result(py, m.as_slice())?;
    Ok(Array2::from_shape_fn((R, C), |(r, c)| m[(r, c)]).into_pyarray(py))
}

fn vec_out<'py>(py: Python<'py>, v: &SVector<f64, 6>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    finite_result(py, v.as_slice())?;
    Ok(Array1::from_iter(v.iter().copied()).into_pyarray(py))
}

/// `NumericalError` when a result computed from finite inputs is not finite (overflow).
pub(crate) fn finite_result(py: Python<'_>, v: &[f64]) -> PyResult<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(err(
            py,
            "NumericalError",
            "the result overflowed (not finite): the inputs are beyond what the model can \
             represent"
                .to_string(),
        ))
    }
}

#[pymethods]
impl Robot {
    /// Load the chain `root` → `tip` from a URDF file.
    #[staticmethod]
    #[pyo3(signature = (path, *, tip="tool0", root="base_link"))]
    fn from_urdf(py: Python<'_>, path: &str, tip: &str, root: &str) -> PyResult<Self> {
        let model = Model::<6>::from_urdf_file(path, root, tip)
            .map_err(|e| err(py, "InvalidInputError", e.to_string()))?;
        let data = Data::new(&model);
        Ok(Self { model, data })
    }
    /// Load the chain `root` → `tip` from URDF text.
    #[staticmethod]
    #[pyo3(signature = (text, *, tip="tool0", root="base_link"))]
    fn from_urdf_str(py: Python<'_>, text: &str, tip: &str, root: &str) -> PyResult<Self> {
        let model = Model::<6>::from_urdf_str(text, root, tip)
            .map_err(|e| err(py, "InvalidInputError", e.to_string()))?;
        let data = Data::new(&model);
        Ok(Self { model, data })
    }
    /// The UR5 from its DH table (base_link → tool0, the flange), with the reference
    /// masses and inertias: the same model the controllers use by default.
    #[staticmethod]
    fn ur5(py: Python<'_>) -> PyResult<Self> {
        let model = rehab_core::robot::ur5::ur5_model().map_err(|e| core_err(py, e))?;
        let data = Data::new(&model);
        Ok(Self { model, data })
    }
    /// Joint names.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joint_names.clone()
    }
    /// IK of a (4, 4) pose of this chain's tip in its base frame [m], nearest to `q_near`
    /// [rad]. The UR5's analytic branches (Hawkins 2013), mapped through the tip's offset
    /// from the flange, seed Newton steps on this model's own kinematics; the result
    /// reproduces the pose within 1e-9, or `UnreachableError` is raised. A pose whose
    /// rotation block is not a rotation (orthonormal within 1e-9, det +1) or that is not
    /// finite raises `InvalidInputError`.
    fn inverse_kinematics<'py>(
        &mut self,
        py: Python<'py>,
        pose: PyReadonlyArray2<'_, f64>,
        q_near: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = pose.as_array();
        if p.shape() != [4, 4] {
            return Err(err(
                py,
                "InvalidInputError",
                format!("`pose` must have shape (4, 4), got {:?}", p.shape()),
            ));
        }
        let t = Matrix4::from_fn(|r, c| p[[r, c]]);
        let qn = vecn::<6>(q_near, "q_near")?;
        let q = inverse_kinematics_of(&self.model, &mut self.data, &t, &qn)
            .map_err(|e| core_err(py, e))?;
        vec_out(py, &q)
    }
    /// UR5 singularity measures: dict(shoulder_m, elbow, wrist).
    fn singularity<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let q = vecn::<6>(q, "q")?;
        let s = Ur5Singularity::at(&UR5_DH, &q);
        let d = PyDict::new(py);
        d.set_item("shoulder_m", s.shoulder_m)?;
        d.set_item("elbow", s.elbow)?;
        d.set_item("wrist", s.wrist)?;
        Ok(d)
    }
}

/// The dynamics of a [`Robot`], each as a per-configuration method and its `_batch` twin
/// ((K, 6) arguments → results stacked, without the GIL, Ctrl-C honoured) from one body.
/// Arguments are finite (6,) vectors; a result that is not finite is a `NumericalError`.
macro_rules! dynamics {
    ($($doc:literal $one:ident / $many:ident => |$m:ident, $d:ident $(, $arg:ident)+| $body:expr;)+) => {
        #[pymethods]
        impl Robot {
            $(
            #[doc = $doc]
            fn $one<'py>(
                &mut self,
                py: Python<'py>,
                $($arg: &Bound<'_, PyAny>),+
            ) -> PyResult<Bound<'py, PyAny>> {
                $(let $arg = vecn::<6>($arg, stringify!($arg))?;)+
                let ($m, $d) = (&self.model, &mut self.data);
                let out = ($body).map_err(|e| core_err(py, e))?;
                batch::emit_one(py, &out)
            }
            #[doc = concat!("`", stringify!($one), "` of a batch: ", $(stringify!($arg), " ",)+
                "each (K, 6) → the results stacked (K, ...), without the GIL.")]
            fn $many<'py>(
                &self,
                py: Python<'py>,
                $($arg: &Bound<'_, PyAny>),+
            ) -> PyResult<Bound<'py, PyAny>> {
                $(let $arg = rows::<6>($arg, stringify!($arg))?;
                  finite_rows(py, &$arg, stringify!($arg))?;)+
                let k = same_len(py, &[$((stringify!($arg), $arg.len())),+])?;
                let $m = &self.model;
                let mut data = Data::new($m);
                let outs = chunked(py, k, |i| {
                    let $d = &mut data;
                    $(let $arg = $arg[i];)+
                    $body
                })?;
                let outs: Vec<_> = outs.into_iter().collect::<Result<_, _>>()
                    .map_err(|e| core_err(py, e))?;
                batch::emit_many(py, outs)
            }
            )+
        }
    };
}

dynamics! {
    "(4, 4) pose of the tip in the base frame [m]."
    forward_kinematics / forward_kinematics_batch => |m, d, q| Ok(m.tip_pose(d, &q).to_homogeneous());
    "(6, 6) geometric Jacobian in the base frame, linear rows first (Blokkum eqs. (4.7)–(4.10))."
    jacobian / jacobian_batch => |m, d, q| Ok(*m.jacobian(d, &q));
    "Inverse dynamics τ [N·m] by RNEA of q [rad], q̇ [rad/s], q̈ [rad/s²]."
    rnea / rnea_batch => |m, d, q, qd, qdd| Ok(m.rnea(d, &q, &qd, &qdd));
    "Mass matrix D(q) [kg·m²] (CRBA)."
    mass_matrix / mass_matrix_batch => |m, d, q| Ok(*m.crba(d, &q));
    "Gravity torques g(q) [N·m]."
    gravity / gravity_batch => |m, d, q| Ok(m.gravity(d, &q));
    "Coriolis matrix C(q, q̇) (Christoffel form) [kg·m²/s]."
    coriolis / coriolis_batch => |m, d, q, qd| Ok(*m.coriolis(d, &q, &qd));
    "Forward dynamics q̈ [rad/s²] of q [rad], q̇ [rad/s], τ [N·m]."
    forward_dynamics / forward_dynamics_batch => |m, d, q, qd, tau| m.forward_dynamics(d, &q, &qd, &tau);
}

/// A Python value as a TOML value, `at` (its dotted path) named in errors: dicts → tables,
/// `bool` (numpy's too), ints (anything with `__index__`), floats (anything with
/// `__float__`: numpy scalars too), `str`, and lists, tuples and arrays → arrays.
fn to_toml(ob: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyList, PyString, PyTuple};
    let py = ob.py();
    if let Ok(d) = ob.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let k: String = k.extract().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(format!("`{at}`: keys must be strings"))
            })?;
            let path = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            let v = to_toml(&v, &path)?;
            t.insert(k, v);
        }
        return Ok(toml::Value::Table(t));
    }
    let is_numpy_bool = ob
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>())
        .is_ok_and(|k| k == "b")
        && ob.hasattr("item")?;
    if ob.is_instance_of::<PyBool>() || is_numpy_bool {
        return Ok(toml::Value::Boolean(ob.is_truthy()?));
    }
    if let Ok(s) = ob.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_str()?.to_string()));
    }
    if ob.is_instance_of::<PyList>() || ob.is_instance_of::<PyTuple>() || ob.hasattr("tolist")? {
        let items = if ob.hasattr("tolist")? {
            ob.call_method0("tolist")?
        } else {
            ob.clone()
        };
        if items.is_instance_of::<PyList>() || items.is_instance_of::<PyTuple>() {
            let v = items
                .try_iter()?
                .enumerate()
                .map(|(i, x)| to_toml(&x?, &format!("{at}[{i}]")))
                .collect::<PyResult<Vec<_>>>()?;
            return Ok(toml::Value::Array(v));
        }
        // a numpy scalar's tolist() is its Python value
        return to_toml(&items, at);
    }
    if ob.hasattr("__index__")? {
        let i: i64 = ob
            .call_method0("__index__")?
            .extract()
            .map_err(|_| invalid(py, format!("`{at}`: an integer beyond ±2^63")))?;
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = ob.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "`{at}`: a {} is not a scenario value (expected a dict, bool, int, float, str or sequence)",
        ob.get_type().name()?
    )))
}

/// Run `work` on its own thread with the GIL released, checking for signals every 20 ms: on
/// Ctrl-C, `stop` is set (a session finishes its log cleanly, a chart stops between rows;
/// work that reads no flag runs to its end) and `KeyboardInterrupt` is raised once the
/// thread has ended.
pub(crate) fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    stop: &std::sync::Arc<std::sync::atomic::AtomicBool>,
    work: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let handle = std::thread::spawn(work);
    loop {
        if handle.is_finished() {
            break;
        }
        py.detach(|| std::thread::sleep(std::time::Duration::from_millis(20)));
        if let Err(e) = py.check_signals() {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            py.detach(|| handle.join()).ok();
            return Err(e);
        }
    }
    py.detach(|| handle.join()).map_err(|_| {
        err(
            py,
            "SimulationError",
            "the worker thread panicked".to_string(),
        )
    })
}

/// Run a session from a scenario (TOML text, or a dict read by serde as the typed scenario)
/// with overrides {dotted.path: value}; writes MCAP to `out` when given. Releases the GIL
/// and stops cleanly on Ctrl-C (`KeyboardInterrupt`, the log finished). Returns the summary
/// as JSON text.
#[pyfunction]
#[pyo3(signature = (scenario, name, overrides=None, out=None))]
fn run_session(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    name: String,
    overrides: Option<&Bound<'_, PyDict>>,
    out: Option<String>,
) -> PyResult<String> {
    use rehab_sim::scenario::Scenario;
    let text = if let Ok(s) = scenario.extract::<String>() {
        s
    } else {
        match to_toml(scenario, "")? {
            toml::Value::Table(t) => {
                toml::to_string(&t).map_err(|e| invalid(py, format!("{name}: {e}")))?
            }
            _ => {
                return Err(pyo3::exceptions::PyTypeError::new_err(
                    "`scenario`: a dict, TOML text or a path",
                ))
            }
        }
    };
    let mut sets = Vec::new();
    if let Some(o) = overrides {
        for (k, v) in o.iter() {
            let k: String = k.extract().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err("`overrides`: keys are dotted paths (str)")
            })?;
            sets.push(format!("{k}={}", to_toml(&v, &k)?));
        }
    }
    let text = Scenario::apply_overrides(&text, &sets, &name)
        .map_err(|e| err(py, "InvalidInputError", e.to_string()))?;
    let sc = Scenario::from_toml(&text, &name)
        .map_err(|e| err(py, "InvalidInputError", e.to_string()))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    let summary = interruptible(py, &stop, move || {
        rehab_sim::session::run(&sc, out.map(Into::into), &flag, &mut |_| {})
            .map_err(|e| e.to_string())
    })?
    .map_err(|e| err(py, "SimulationError", e))?;
    serde_json::to_string(&summary).map_err(|e| err(py, "NumericalError", e.to_string()))
}

/// The embedded default scenario (TOML text).
#[pyfunction]
fn default_scenario() -> &'static str {
    rehab_sim::scenario::DEFAULT_SCENARIO
}

/// Read an MCAP session log: {topic: (t_ns (N,), data (N, k))}.
#[pyfunction]
fn read_mcap<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyDict>> {
    let p = std::path::PathBuf::from(path);
    let chans = py
        .detach(move || rehab_sim::log::read_counts(&p).map_err(|e| e.to_string()))
        .map_err(|e| err(py, "InvalidInputError", format!("{path}: {e}")))?;
    let d = PyDict::new(py);
    for (topic, (t, rows)) in chans {
        let k = rows.first().map_or(0, Vec::len);
        let flat: Vec<f64> = if rows.iter().all(|r| r.len() == k) {
            rows.into_iter().flatten().collect()
        } else {
            Vec::new()
        };
        let n = flat.len().checked_div(k).unwrap_or(0);
        let data = Array2::from_shape_vec((n, k), flat)
            .map_err(|e| err(py, "NumericalError", e.to_string()))?;
        d.set_item(topic, (t.into_pyarray(py), data.into_pyarray(py)))?;
    }
    Ok(d)
}

fn dmat(
    py: Python<'_>,
    a: &PyReadonlyArray2<'_, f64>,
    name: &str,
) -> PyResult<nalgebra::DMatrix<f64>> {
    let v = a.as_array();
    let (r, c) = (v.nrows(), v.ncols());
    if v.iter().any(|x| !x.is_finite()) {
        return Err(err(
            py,
            "InvalidInputError",
            format!("`{name}` must be finite"),
        ));
    }
    Ok(nalgebra::DMatrix::from_fn(r, c, |i, j| v[[i, j]]))
}

/// The exact discrete map of a sampled loop: plant (A, B, C, E), ZOH over `tau` [s], `delay`
/// samples, and a law (p, pi, pid, kovacs-stepan). Returns dict(map, multipliers,
/// spectral_radius, stable).
#[pyfunction]
#[pyo3(signature = (a, b, c, e=None, *, law="p", kp=0.0, ki=0.0, kd=0.0, tf_s=0.01, tau, delay=1, free_modes=0))]
#[allow(clippy::too_many_arguments)]
fn sampled_loop<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    e: Option<PyReadonlyArray2<'_, f64>>,
    law: &str,
    kp: f64,
    ki: f64,
    kd: f64,
    tf_s: f64,
    tau: f64,
    delay: i64,
    free_modes: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let (delay, free_modes) = (
        count(py, delay, "delay")?,
        count(py, free_modes, "free_modes")?,
    );
    use rehab_core::analysis::sampled::{ContinuousPlant, ControlLaw, SampledLoop};
    let am = dmat(py, &a, "a")?;
    let em = match &e {
        Some(x) => dmat(py, x, "e")?,
        None => nalgebra::DMatrix::zeros(am.nrows(), 0),
    };
    let mut plant = ContinuousPlant::new(am, dmat(py, &b, "b")?, dmat(py, &c, "c")?, em)
        .map_err(|x| core_err(py, x))?;
    plant.free_modes = free_modes;
    let l = match law {
        "p" => ControlLaw::P { kp },
        "pi" => ControlLaw::Pi { kp, ki },
        "pid" => ControlLaw::Pid { kp, ki, kd, tf_s },
        "kovacs-stepan" => ControlLaw::KovacsStepan { kp_s_per_kg: kp },
        other => {
            return Err(err(
                py,
                "InvalidInputError",
                format!("`law` = {other}: expected p, pi, pid or kovacs-stepan"),
            ))
        }
    };
    let lp = SampledLoop::new(plant, &l, tau, delay).map_err(|x| core_err(py, x))?;
    let map = lp.map().map_err(|x| core_err(py, x))?;
    map.verify_free_modes().map_err(|x| core_err(py, x))?;
    let d = PyDict::new(py);
    let n = map.m.nrows();
    d.set_item(
        "map",
        Array2::from_shape_fn((n, n), |(i, j)| map.m[(i, j)]).into_pyarray(py),
    )?;
    let mu: Vec<Complex64> = map
        .multipliers()
        .iter()
        .map(|z| Complex64::new(z.re, z.im))
        .collect();
    d.set_item("multipliers", mu.into_pyarray(py))?;
    let rho = map.spectral_radius();
    if rho.is_nan() {
        return Err(err(
            py,
            "NumericalError",
            format!("the multipliers of the {n}×{n} map did not converge"),
        ));
    }
    d.set_item("spectral_radius", rho)?;
    d.set_item("stable", map.is_stable())?;
    Ok(d)
}

/// Robust certificate of the teaching-in loop over an interval of s2 [N/m] (clarabel SDP):
/// dict(certified, decay_rate, worst_frozen_radius, lyapunov, maps).
#[pyfunction]
#[pyo3(signature = (*, m2, kp, tau, s2_range, tau_range=None, delays=vec![1], points=12))]
#[allow(clippy::too_many_arguments)]
fn certify<'py>(
    py: Python<'py>,
    m2: f64,
    kp: f64,
    tau: f64,
    s2_range: (f64, f64),
    tau_range: Option<(f64, f64)>,
    delays: Vec<i64>,
    points: i64,
) -> PyResult<Bound<'py, PyDict>> {
    use rehab_core::analysis::robust::{certify_teaching_in, Uncertainty};
    let delays = delays
        .into_iter()
        .map(|d| count(py, d, "delays"))
        .collect::<PyResult<Vec<usize>>>()?;
    let points = count(py, points, "points")?;
    let base =
        CoreTeachingIn::new(m2, s2_range.0.max(1e-9), tau, None).map_err(|e| core_err(py, e))?;
    let unc = Uncertainty {
        s2_n_per_m: s2_range,
        tau_s: tau_range.unwrap_or((tau, tau)),
        delays,
        points,
    };
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rep = interruptible(py, &stop, move || {
        certify_teaching_in(&base, kp, &unc, 1e-3)
    })?
    .map_err(|e| core_err(py, e))?;
    let d = PyDict::new(py);
    d.set_item("certified", rep.certified)?;
    d.set_item("decay_rate", rep.decay_rate)?;
    d.set_item("worst_frozen_radius", rep.worst_frozen_radius)?;
    d.set_item("maps", rep.maps)?;
    if let Some(p) = rep.lyapunov {
        let n = p.nrows();
        d.set_item(
            "lyapunov",
            Array2::from_shape_fn((n, n), |(i, j)| p[(i, j)]).into_pyarray(py),
        )?;
    }
    Ok(d)
}

#[pymodule]
fn _rehab(m: &Bound<'_, PyModule>) -> PyResult<()> {
    controllers::register(m)?;
    m.add_function(wrap_pyfunction!(sampled_loop, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_class::<TeachingIn>()?;
    m.add_class::<Robot>()?;
    m.add_function(wrap_pyfunction!(chart, m)?)?;
    m.add_function(wrap_pyfunction!(run_session, m)?)?;
    m.add_function(wrap_pyfunction!(default_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(read_mcap, m)?)?;
    Ok(())
}

/// Every row finite, or an error naming the field and the row.
pub(crate) fn finite_rows<const N: usize>(
    py: Python<'_>,
    v: &[SVector<f64, N>],
    name: &str,
) -> PyResult<()> {
    if let Some(i) = v.iter().position(|r| r.iter().any(|x| !x.is_finite())) {
        return Err(invalid(
            py,
            format!("`{name}` row {i} is not finite (NaN or inf)"),
        ));
    }
    Ok(())
}
