//! Python bindings: the compiled module `rehab._rehab` under the pure-Python package `rehab`.
//! Thin: every call forwards to `rehab-core` / `rehab-sim`; Rust errors become the exception
//! classes of `rehab.errors` (all under `rehab.RehabError`; bad input also `ValueError`).
#![allow(clippy::needless_pass_by_value, clippy::type_complexity, unsafe_code)]

use nalgebra::SVector;
use numpy::ndarray::Array2;
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehab_core::analysis::chart::{Axis, Method, Param, TeachingInChart};
use rehab_core::analysis::sim::simulate_teaching_in;
use rehab_core::analysis::TeachingIn as CoreTeachingIn;
use rehab_core::robot::ur5::{inverse_kinematics_of, Ur5Singularity, UR5_DH};
use rehab_core::robot::{BeyondTip, Data, Model};
use rehab_core::RehabError;
use std::sync::{atomic::AtomicBool, Arc};

mod batch;
mod config;
mod controllers;
mod errors;

pub(crate) use errors::Exc;

use batch::{chunked, rows, same_len};

/// An `InvalidInputError` (also a `ValueError`) with this message.
pub(crate) fn invalid(py: Python<'_>, msg: String) -> PyErr {
    Exc::InvalidInput.err(py, msg)
}

/// A length-N float vector from any array-like of numbers ([`batch::float_array`]: lists,
/// ints, float32, views), finite, or an error naming the field and the shape.
pub(crate) fn vecn<const N: usize>(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<SVector<f64, N>> {
    let py = ob.py();
    let want = format!("({N},)");
    let v: SVector<f64, N> = if let Ok(a) = ob.cast::<PyArray1<f64>>() {
        // the fast path: a float64 array, read in place (strided views included).
        // SAFETY: the GIL is held and the values are copied out before returning; no Rust
        // code holds a mutable borrow of a Python array here (numpy's borrow tracking, which
        // `readonly()` would add, costs more than the copy).
        let view = unsafe { a.as_array() };
        if view.len() != N {
            return Err(batch::shape_error(py, name, &want, view.shape()));
        }
        SVector::from_iterator(view.iter().copied())
    } else {
        let a = batch::float_array(ob, name, &want)?;
        let ro = a.readonly();
        let view = ro.as_array();
        if view.shape() != [N] {
            return Err(batch::shape_error(py, name, &want, view.shape()));
        }
        SVector::from_iterator(view.iter().copied())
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
    const MAX: usize = 1_000_000;
    match usize::try_from(v) {
        Ok(n) if n <= MAX => Ok(n),
        _ => Err(invalid(
            py,
            format!("`{name}` = {v}: expected an integer in 0..={MAX}"),
        )),
    }
}

/// `core_result.or_raise(py)`: the value, or the core error as its Python exception.
pub(crate) trait OrRaise<T> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> OrRaise<T> for Result<T, RehabError> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| core_err_msg(py, &e, e.to_string()))
    }
}

/// The Python class of a core error, with `msg` (a field renamed to the user's path).
pub(crate) fn core_err_msg(py: Python<'_>, e: &RehabError, msg: String) -> PyErr {
    match e {
        RehabError::Unreachable { .. } => Exc::Unreachable,
        RehabError::Numerical { .. } | RehabError::Singular { .. } => Exc::Numerical,
        _ => Exc::InvalidInput,
    }
    .err(py, msg)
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
    /// The arguments it was built with (repr, pickling).
    init: Option<Py<PyDict>>,
}

impl TeachingIn {
    /// `f` at a checked gain `kp` [s/kg], refused when not finite.
    fn at(&self, py: Python<'_>, kp: f64, f: fn(&CoreTeachingIn, f64) -> f64) -> PyResult<f64> {
        CoreTeachingIn::check_gain(kp).or_raise(py)?;
        let v = f(&self.inner, kp);
        finite_result(py, &[v])?;
        Ok(v)
    }
}

new!(TeachingIn(py, m2: f64, s2: f64, tau: f64, s1: Option<f64> = None) {
    CoreTeachingIn::new(m2, s2, tau, s1)
        .map(|inner| Self { inner, init: None })
        .or_raise(py)
});

getters! { TeachingIn {
    /// Natural angular frequency ωn = √(s/m2) [rad/s] (eq. (5)).
    omega_n -> f64 = omega_n;
    /// Dimensionless sampling time γ = ωn·τ (eq. (22)).
    gamma -> f64 = gamma;
    /// Stiffness limit m2·π²/(4τ²) [N/m] (eq. (38)): above it no positive gain is stable.
    stiffness_limit -> f64 = stiffness_limit_n_per_m;
    /// Critical gain ωn/(s·tan γ) [s/kg] (eq. (39)); None above the stiffness limit.
    critical_gain -> Option<f64> = critical_gain;
    /// Dimensionless Neimark–Sacker frequency ω (eqs. (32)–(33)); None where no NS boundary.
    ns_omega -> Option<f64> = ns_omega;
    /// Neimark–Sacker vibration frequency ω/(2πτ) [Hz] (eq. (41)).
    ns_frequency_hz -> Option<f64> = ns_frequency_hz;
} }

#[pymethods]
impl TeachingIn {
    /// Dimensionless gain p = kp·s/ωn (eq. (22)) of `kp` [s/kg].
    fn p(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        self.at(py, kp, CoreTeachingIn::p)
    }
    /// The three multipliers [μ1 = 1, μ2, μ3] at `kp` [s/kg] (eqs. (23), (28)).
    fn multipliers<'py>(
        &self,
        py: Python<'py>,
        kp: f64,
    ) -> PyResult<Bound<'py, PyArray1<Complex64>>> {
        CoreTeachingIn::check_gain(kp).or_raise(py)?;
        let m = self.inner.multipliers(kp); // num-complex's Complex64, numpy's complex128
        finite_result(py, &m.iter().flat_map(|z| [z.re, z.im]).collect::<Vec<_>>())?;
        Ok(PyArray1::from_slice(py, &m))
    }
    /// max(|μ2|, |μ3|) at `kp` [s/kg] (μ1 = 1 is the free translation, §5.3).
    fn spectral_radius(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        self.at(py, kp, CoreTeachingIn::spectral_radius)
    }
    /// Spectral radius < 1 at `kp` [s/kg].
    fn is_stable(&self, py: Python<'_>, kp: f64) -> PyResult<bool> {
        self.at(py, kp, CoreTeachingIn::spectral_radius)?;
        Ok(self.inner.is_stable(kp))
    }
    /// |ΔF/F0| = 3τ/(2·kp·m2 + 3τ) at `kp` [s/kg] (eq. (7)).
    fn force_error_ratio(&self, py: Python<'_>, kp: f64) -> PyResult<f64> {
        self.at(py, kp, CoreTeachingIn::force_error_ratio)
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
            return Err(invalid(py, "`force` must be finite".into()));
        }
        let ti = self.inner;
        let (t, fe) = interruptible(py, move |_| {
            simulate_teaching_in(&ti, kp, &|_| force, duration, substeps)
        })?
        .or_raise(py)?;
        finite_result(py, &fe)?;
        Ok((t.into_pyarray(py), fe.into_pyarray(py)))
    }
}

fn param(py: Python<'_>, name: &str) -> PyResult<Param> {
    Param::from_name(name).ok_or_else(|| {
        invalid(
            py,
            format!("unknown chart axis `{name}`: expected gamma, p, tau, kp, s2, m2 or delay"),
        )
    })
}

/// A chart axis given as a tuple `(name, start, stop, n)`, checked by its argument's name.
fn axis_spec(ob: &Bound<'_, PyAny>, arg: &str) -> PyResult<(String, f64, f64, i64)> {
    let py = ob.py();
    let form = "a tuple (name, start, stop, n), e.g. (\"kp\", 0.0, 0.05, 100)";
    let items: Vec<Bound<'_, PyAny>> = if ob.is_instance_of::<pyo3::types::PyString>() {
        return Err(invalid(py, format!("`{arg}` must be {form}, got a string")));
    } else {
        ob.try_iter()
            .and_then(|it| it.collect::<PyResult<Vec<_>>>())
            .map_err(|_| invalid(py, format!("`{arg}` must be {form}")))?
    };
    if items.len() != 4 {
        return Err(invalid(
            py,
            format!("`{arg}` must be {form}, got {} items", items.len()),
        ));
    }
    let name: String = items[0].extract().map_err(|_| {
        invalid(
            py,
            format!("`{arg}[0]` (the parameter's name) must be a string"),
        )
    })?;
    let num = |i: usize, what: &str| -> PyResult<f64> {
        if items[i].is_instance_of::<pyo3::types::PyBool>() {
            return Err(invalid(
                py,
                format!("`{arg}[{i}]` ({what}) must be a number, got bool"),
            ));
        }
        items[i]
            .extract()
            .map_err(|_| invalid(py, format!("`{arg}[{i}]` ({what}) must be a number")))
    };
    let (lo, hi) = (num(1, "start")?, num(2, "stop")?);
    let n: i64 = items[3].extract().map_err(|_| {
        invalid(
            py,
            format!("`{arg}[3]` (n, the number of points) must be an integer"),
        )
    })?;
    Ok((name, lo, hi, n))
}

/// A stability chart: dict with x, y (1-D), x_name, y_name (the parameters), spectral_radius
/// and stable (2-D, [y, x]).
#[pyfunction]
#[pyo3(signature = (x, y, *, m2=3.0, s2=1200.0, tau=0.03, kp=0.01, delay=1, method="closed-form"))]
#[allow(clippy::too_many_arguments)]
fn chart<'py>(
    py: Python<'py>,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    m2: f64,
    s2: f64,
    tau: f64,
    kp: f64,
    delay: i64,
    method: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let delay = count(py, delay, "delay")?;
    let (x, y) = (axis_spec(x, "x")?, axis_spec(y, "y")?);
    if x.0 == y.0 {
        return Err(invalid(
            py,
            format!(
                "`x` and `y` are both `{}`: a chart needs two different parameters",
                x.0
            ),
        ));
    }
    let base = CoreTeachingIn::new(m2, s2, tau, None).or_raise(py)?;
    let (xn, yn) = (count(py, x.3, "x.n")?, count(py, y.3, "y.n")?);
    let ax = Axis::new(param(py, &x.0)?, x.1, x.2, xn).or_raise(py)?;
    let ay = Axis::new(param(py, &y.0)?, y.1, y.2, yn).or_raise(py)?;
    let m = Method::from_name(method).ok_or_else(|| {
        invalid(
            py,
            format!("unknown method `{method}`: closed-form, eigen or general"),
        )
    })?;
    let spec = TeachingInChart {
        base,
        kp_s_per_kg: kp,
        delay_samples: delay,
        ms_kg: 0.0,
    };
    let c = interruptible(py, move |stop| spec.compute_until(ax, ay, m, stop))?.or_raise(py)?;
    let rho = Array2::from_shape_vec((ay.n, ax.n), c.spectral_radius)
        .map_err(|e| Exc::Numerical.err(py, e.to_string()))?;
    let stable = rho.mapv(|r| r < 1.0);
    let d = PyDict::new(py);
    d.set_item("x", ax.values().into_pyarray(py))?;
    d.set_item("y", ay.values().into_pyarray(py))?;
    d.set_item("x_name", &x.0)?;
    d.set_item("y_name", &y.0)?;
    d.set_item("spectral_radius", rho.into_pyarray(py))?;
    d.set_item("stable", stable.into_pyarray(py))?;
    Ok(d)
}

/// A 6-joint serial arm from URDF.
#[pyclass(module = "rehab._rehab")]
pub(crate) struct Robot {
    pub(crate) model: Model<6>,
    data: Data<6>,
    /// Where it came from, to rebuild it (pickling) and to show it (`repr`).
    source: Source,
}

/// A [`Robot`]'s source.
#[derive(Clone)]
enum Source {
    /// URDF text, its chain and what it carries beyond the tip.
    Urdf {
        text: String,
        root: String,
        tip: String,
        bare: bool,
    },
    /// The UR5's DH table (the bare arm to its flange).
    Dh,
}

/// The UR5 with its tooling: the embedded `urdf/ur5.urdf`, base_link → tool0, with the F/T
/// sensor and the orthosis beyond the flange as payload (the default of `Robot.ur5()` and of
/// every controller given no robot).
pub(crate) fn ur5_with_tooling() -> Result<Model<6>, rehab_core::robot::urdf::UrdfError> {
    static UR5: std::sync::OnceLock<Model<6>> = std::sync::OnceLock::new();
    if let Some(m) = UR5.get() {
        return Ok(m.clone());
    }
    let m = Model::from_urdf_str(rehab_sim::session::UR5_URDF, "base_link", "tool0")?;
    Ok(UR5.get_or_init(|| m).clone())
}

/// `NumericalError` when a result computed from finite inputs is not finite (overflow).
pub(crate) fn finite_result(py: Python<'_>, v: &[f64]) -> PyResult<()> {
    let finite = v.iter().all(|x| x.is_finite());
    finite
        .then_some(())
        .ok_or_else(|| batch::overflow(py, "the result"))
}

impl Robot {
    fn of(model: Model<6>, source: Source) -> Self {
        let data = Data::new(&model);
        Self {
            model,
            data,
            source,
        }
    }

    fn urdf(py: Python<'_>, text: String, root: &str, tip: &str, bare: bool) -> PyResult<Self> {
        let beyond = if bare {
            BeyondTip::Excluded
        } else {
            BeyondTip::Payload
        };
        Model::from_urdf_str_with(&text, root, tip, beyond)
            .map(|m| {
                let source = Source::Urdf {
                    text,
                    root: root.to_string(),
                    tip: tip.to_string(),
                    bare,
                };
                Self::of(m, source)
            })
            .map_err(|e| invalid(py, e.to_string()))
    }
}

#[pymethods]
impl Robot {
    /// Load a URDF file: the chain `root` → `tip`, with everything rigidly attached beyond
    /// the tip (fixed joints: an F/T sensor, a tool, an orthosis) folded into the last body as
    /// payload, as Pinocchio's whole-tree model carries it. `tip` chooses the frame that
    /// forward kinematics, the Jacobian and IK speak of; it does not drop what hangs below it.
    /// `bare=True` leaves the links beyond the tip out (the bare arm); `payload_links` lists
    /// what was folded.
    #[staticmethod]
    #[pyo3(signature = (path, *, tip="tool0", root="base_link", bare=false))]
    fn from_urdf(py: Python<'_>, path: &str, tip: &str, root: &str, bare: bool) -> PyResult<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            let msg = format!("cannot read URDF {path}: {e}");
            if e.kind() == std::io::ErrorKind::NotFound {
                pyo3::exceptions::PyFileNotFoundError::new_err(msg)
            } else {
                invalid(py, msg)
            }
        })?;
        Self::urdf(py, text, root, tip, bare)
    }
    /// [`Robot.from_urdf`] on URDF text.
    #[staticmethod]
    #[pyo3(signature = (text, *, tip="tool0", root="base_link", bare=false))]
    fn from_urdf_str(
        py: Python<'_>,
        text: &str,
        tip: &str,
        root: &str,
        bare: bool,
    ) -> PyResult<Self> {
        Self::urdf(py, text.to_string(), root, tip, bare)
    }
    /// The UR5 to its flange (tool0) with its tooling: the F/T sensor (0.3 kg) and the
    /// orthosis (3 kg) of `urdf/ur5.urdf` as payload. This is the model the controllers use
    /// when given no robot. `bare=True`: the arm alone, from UR's DH table and the reference
    /// masses and inertias (equal to the URDF's chain to 1e-9).
    #[staticmethod]
    #[pyo3(signature = (*, bare=false))]
    fn ur5(py: Python<'_>, bare: bool) -> PyResult<Self> {
        if bare {
            rehab_core::robot::ur5::ur5_model()
                .map(|m| Self::of(m, Source::Dh))
                .or_raise(py)
        } else {
            Self::urdf(
                py,
                rehab_sim::session::UR5_URDF.to_string(),
                "base_link",
                "tool0",
                false,
            )
        }
    }
    /// The links rigidly attached beyond the tip that the model carries as payload (empty
    /// for a bare arm).
    #[getter]
    fn payload_links(&self) -> Vec<String> {
        self.model.payload_links.clone()
    }
    /// Its total mass [kg]: every body of the chain, the payload included (the base aside).
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.model.bodies().iter().map(|b| b.mass_kg).sum()
    }
    fn __repr__(&self) -> String {
        let what = match &self.source {
            Source::Dh => "Robot.ur5(bare=True)".to_string(),
            Source::Urdf {
                text,
                root,
                tip,
                bare,
            } => {
                let ur5 = text == rehab_sim::session::UR5_URDF;
                let head = if ur5 && root == "base_link" && tip == "tool0" && !bare {
                    "Robot.ur5()".to_string()
                } else {
                    format!(
                        "Robot.from_urdf_str(<{} URDF>, tip={tip:?}, root={root:?}, bare={})",
                        if ur5 { "the UR5" } else { "a" },
                        if *bare { "True" } else { "False" }
                    )
                };
                head
            }
        };
        let payload = if self.model.payload_links.is_empty() {
            "no payload".to_string()
        } else {
            format!("payload {}", self.model.payload_links.join(", "))
        };
        format!(
            "<{what}: {} joints, {:.3} kg, {payload}>",
            self.model.joint_names.len(),
            self.mass_kg()
        )
    }
    /// Pickling: a Robot travels as its source (URDF text and chain, or the DH model), and
    /// is rebuilt from it.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let me = slf.borrow();
        let state = match &me.source {
            Source::Dh => (
                "dh".to_string(),
                String::new(),
                String::new(),
                String::new(),
                true,
            ),
            Source::Urdf {
                text,
                root,
                tip,
                bare,
            } => (
                "urdf".to_string(),
                text.clone(),
                root.clone(),
                tip.clone(),
                *bare,
            ),
        };
        let g = me.model.gravity_m_per_s2;
        let rebuild = py.import("rehab._rehab")?.getattr("_robot_from_state")?;
        Ok((
            rebuild,
            (state, (g.x, g.y, g.z)).into_pyobject(py)?.into_any(),
        ))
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
        pose: &Bound<'_, PyAny>,
        q_near: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let t = batch::fixed::<4, 4>(pose, "pose")?;
        let qn = vecn::<6>(q_near, "q_near")?;
        let q = inverse_kinematics_of(&self.model, &mut self.data, &t, &qn).or_raise(py)?;
        batch::emit_one(py, &q)
    }
    /// UR5 singularity measures: dict(shoulder_m, elbow, wrist).
    fn singularity<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        batch::emit_one(py, &Ur5Singularity::at(&UR5_DH, &vecn::<6>(q, "q")?))
    }
}

record! { Ur5Singularity { shoulder_m, elbow, wrist } }

/// Rebuild a pickled controller or analysis object: `cls(**kwargs)` (their `__reduce__`).
#[pyfunction]
fn _rebuild<'py>(
    cls: &Bound<'py, PyAny>,
    kwargs: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyAny>> {
    cls.call((), Some(kwargs))
}

/// Rebuild a pickled [`Robot`] (its `__reduce__`).
#[pyfunction]
fn _robot_from_state(
    py: Python<'_>,
    state: (String, String, String, String, bool),
    gravity: (f64, f64, f64),
) -> PyResult<Robot> {
    let (kind, text, root, tip, bare) = state;
    let mut r = if kind == "dh" {
        Robot::ur5(py, true)?
    } else {
        Robot::urdf(py, text, &root, &tip, bare)?
    };
    r.model.gravity_m_per_s2 = nalgebra::Vector3::new(gravity.0, gravity.1, gravity.2);
    Ok(r)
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
                let out = ($body).or_raise(py)?;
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
                    .or_raise(py)?;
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

/// Run `work` on its own thread with the GIL released, checking for signals every 20 ms: on
/// Ctrl-C, `stop` is set (a session finishes its log cleanly, a chart stops between rows;
/// work that reads no flag runs to its end) and `KeyboardInterrupt` is raised once the
/// thread has ended.
pub(crate) fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce(&Arc<AtomicBool>) -> T + Send + 'static,
) -> PyResult<T> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // back as soon as done (a sleep-then-poll loop added up to 20 ms to every call)
    let (tx, mut rx) = std::sync::mpsc::sync_channel(1);
    let handle = std::thread::spawn(move || tx.send(work(&flag)).ok());
    loop {
        let wait = std::time::Duration::from_millis(20);
        let (got, back) = py.detach(move || (rx.recv_timeout(wait), rx));
        rx = back;
        match got {
            Ok(v) => return Ok(v),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(Exc::Simulation.err(py, "the worker panicked"));
            }
        }
        if let Err(e) = py.check_signals() {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            py.detach(|| handle.join()).ok();
            return Err(e);
        }
    }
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
        match config::to_toml(scenario, "")? {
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
            sets.push(format!("{k}={}", config::to_toml(&v, &k)?));
        }
    }
    let sc =
        Scenario::with_overrides(&text, &sets, &name).map_err(|e| invalid(py, e.to_string()))?;
    let summary = interruptible(py, move |stop| {
        rehab_sim::session::run(&sc, out.map(Into::into), stop, &mut |_| {})
            .map_err(|e| e.to_string())
    })?
    .map_err(|e| Exc::Simulation.err(py, e))?;
    serde_json::to_string(&summary).map_err(|e| Exc::Numerical.err(py, e.to_string()))
}

/// The summary's fields as JSON: [{name, kind, json_type, description}] (`rehab-sim fields`).
#[pyfunction]
fn summary_fields() -> PyResult<String> {
    serde_json::to_string(&rehab_sim::summary::fields())
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// The embedded default scenario (TOML text).
#[pyfunction]
fn default_scenario() -> &'static str {
    rehab_sim::scenario::DEFAULT_SCENARIO
}

/// Read an MCAP session log: ({topic: (t_ns (N,), data (N, k))}, truncated, events),
/// `truncated` None for a whole file and, for one cut short, where the reading stopped;
/// `events` the decoded `/safety/events` as columns. A missing file raises
/// FileNotFoundError.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn read_mcap<'py>(
    py: Python<'py>,
    path: &str,
) -> PyResult<(Bound<'py, PyDict>, Option<String>, Bound<'py, PyDict>)> {
    let p = std::path::PathBuf::from(path);
    let read = py
        .detach(move || rehab_sim::log::read_log(&p))
        .map_err(|e| match &e {
            rehab_sim::error::SimError::Io { err, .. }
                if err.kind() == std::io::ErrorKind::NotFound =>
            {
                pyo3::exceptions::PyFileNotFoundError::new_err((
                    2,
                    "No such file or directory",
                    path.to_string(),
                ))
            }
            _ => invalid(py, e.to_string()),
        })?;
    let d = PyDict::new(py);
    for (topic, (t, rows)) in read.channels {
        let k = rows.first().map_or(0, Vec::len);
        let flat: Vec<f64> = if rows.iter().all(|r| r.len() == k) {
            rows.into_iter().flatten().collect()
        } else {
            Vec::new()
        };
        let n = flat.len().checked_div(k).unwrap_or(0);
        let data = Array2::from_shape_vec((n, k), flat)
            .map_err(|e| Exc::Numerical.err(py, e.to_string()))?;
        d.set_item(topic, (t.into_pyarray(py), data.into_pyarray(py)))?;
    }
    let ev = PyDict::new(py);
    let e = &read.events;
    ev.set_item(
        "t_ns",
        e.iter()
            .map(|r| r.t_ns)
            .collect::<Vec<u64>>()
            .into_pyarray(py),
    )?;
    ev.set_item(
        "kind",
        e.iter().map(|r| r.kind.clone()).collect::<Vec<String>>(),
    )?;
    ev.set_item(
        "reason",
        e.iter().map(|r| r.reason.clone()).collect::<Vec<String>>(),
    )?;
    ev.set_item(
        "value",
        e.iter()
            .map(|r| r.value)
            .collect::<Vec<f64>>()
            .into_pyarray(py),
    )?;
    ev.set_item(
        "limit",
        e.iter()
            .map(|r| r.limit)
            .collect::<Vec<f64>>()
            .into_pyarray(py),
    )?;
    ev.set_item(
        "index",
        e.iter()
            .map(|r| r.index)
            .collect::<Vec<i32>>()
            .into_pyarray(py),
    )?;
    ev.set_item(
        "from_state",
        e.iter().map(|r| r.from.clone()).collect::<Vec<String>>(),
    )?;
    ev.set_item(
        "to_state",
        e.iter().map(|r| r.to.clone()).collect::<Vec<String>>(),
    )?;
    ev.set_item(
        "stopping_time_s",
        e.iter()
            .map(|r| r.stopping_time_s)
            .collect::<Vec<f64>>()
            .into_pyarray(py),
    )?;
    ev.set_item(
        "stopping_distance_m",
        e.iter()
            .map(|r| r.stopping_distance_m)
            .collect::<Vec<f64>>()
            .into_pyarray(py),
    )?;
    Ok((d, read.truncated, ev))
}

fn dmat_out<'py>(py: Python<'py>, m: &nalgebra::DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A 2-D array-like of numbers ([`batch::matrix`]), finite, as a matrix.
fn dmat(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<nalgebra::DMatrix<f64>> {
    let v = batch::matrix(ob, name)?;
    let (r, c) = (v.nrows(), v.ncols());
    if v.iter().any(|x| !x.is_finite()) {
        return Err(invalid(ob.py(), format!("`{name}` must be finite")));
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
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    c: &Bound<'_, PyAny>,
    e: Option<&Bound<'_, PyAny>>,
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
    let am = dmat(a, "a")?;
    let em = match e {
        Some(x) => dmat(x, "e")?,
        None => nalgebra::DMatrix::zeros(am.nrows(), 0),
    };
    let mut plant = ContinuousPlant::new(am, dmat(b, "b")?, dmat(c, "c")?, em).or_raise(py)?;
    plant.free_modes = free_modes;
    let l = ControlLaw::from_name(law, kp, ki, kd, tf_s).ok_or_else(|| {
        invalid(
            py,
            format!("`law` = {law}: expected p, pi, pid or kovacs-stepan"),
        )
    })?;
    let lp = SampledLoop::new(plant, &l, tau, delay).or_raise(py)?;
    let map = lp.map().or_raise(py)?;
    map.verify_free_modes().or_raise(py)?;
    let d = PyDict::new(py);
    let n = map.m.nrows();
    d.set_item("map", dmat_out(py, &map.m))?;
    d.set_item("multipliers", map.multipliers().into_pyarray(py))?;
    let rho = map.spectral_radius();
    if rho.is_nan() {
        return Err(Exc::Numerical.err(
            py,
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
#[pyo3(signature = (*, m2, kp, tau, s2_range, tau_range=None, delays=vec![1], points=12), text_signature = "(*, m2, kp, tau, s2_range, tau_range=None, delays=[1], points=12)")]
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
    let base = CoreTeachingIn::new(m2, s2_range.0.max(1e-9), tau, None).or_raise(py)?;
    let unc = Uncertainty {
        s2_n_per_m: s2_range,
        tau_s: tau_range.unwrap_or((tau, tau)),
        delays,
        points,
    };
    let rep =
        interruptible(py, move |_| certify_teaching_in(&base, kp, &unc, 1e-3))?.or_raise(py)?;
    let d = PyDict::new(py);
    d.set_item("certified", rep.certified)?;
    d.set_item("decay_rate", rep.decay_rate)?;
    d.set_item("worst_frozen_radius", rep.worst_frozen_radius)?;
    d.set_item("maps", rep.maps)?;
    if let Some(p) = rep.lyapunov {
        d.set_item("lyapunov", dmat_out(py, &p))?;
    }
    Ok(d)
}

#[pymodule]
fn _rehab(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    controllers::register(m)?;
    m.add_function(wrap_pyfunction!(sampled_loop, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_class::<TeachingIn>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Robot>()?;
    m.add_function(wrap_pyfunction!(_robot_from_state, m)?)?;
    m.add_function(wrap_pyfunction!(_rebuild, m)?)?;
    m.add_function(wrap_pyfunction!(chart, m)?)?;
    m.add_function(wrap_pyfunction!(run_session, m)?)?;
    m.add_function(wrap_pyfunction!(default_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(summary_fields, m)?)?;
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
