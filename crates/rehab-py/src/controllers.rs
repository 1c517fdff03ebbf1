//! Every controller of `rehab-core`, configurable from keyword arguments or a dict, with a
//! per-sample `step` and a batch `run` over a whole recorded signal (the GIL is released
//! during `run`). Units are those of the Rust fields: SI, angles in radians, frames named.

use nalgebra::{Matrix3, SVector, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehab_core::control::assist::TriggerConfig;
use rehab_core::control::guard::GuardConfig;
use rehab_core::control::hybrid::ThesisHybridConfig;
use rehab_core::control::impedance::ImpedanceParams;
use rehab_core::control::inverse_dynamics::TaskReference;
use rehab_core::control::Status;
use rehab_core::robot::ur5::{ur5_model, UR5_DH};
use rehab_core::robot::Model;
use rehab_core::safety::singularity::{RegionConfig, SlidingImpedanceConfig};
use rehab_core::safety::supervisor::{SafetyInput, SupervisorConfig};

use crate::config::{configure, PyField};
use crate::{arr1, core_err, count, invalid, vecn, Robot};

fn model_of(py: Python<'_>, robot: Option<PyRef<'_, Robot>>) -> PyResult<Model<6>> {
    match robot {
        Some(r) => Ok(r.model.clone()),
        None => ur5_model().map_err(|e| core_err(py, e)),
    }
}

/// The first status other than `Ok` in a run, else `Ok`.
pub(crate) fn first_flag(mut it: impl Iterator<Item = Status>) -> Status {
    it.find(|s| *s != Status::Ok).unwrap_or(Status::Ok)
}

pub(crate) fn status_name(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::NonFiniteInput => "non-finite-input",
        Status::Saturated => "saturated",
        Status::Singular => "singular",
        Status::BufferFull => "buffer-full",
    }
}

/// Batch work with the GIL released, in chunks of 65 536 samples with a signal check
/// between them: a long `run` stops on Ctrl-C with `KeyboardInterrupt` within one chunk
/// (milliseconds). The output is reserved up front and refused, not aborted, when it does
/// not fit in memory.
pub(crate) fn chunked<T: Send>(
    py: Python<'_>,
    n: usize,
    mut f: impl FnMut(usize) -> T + Send,
) -> PyResult<Vec<T>> {
    const CHUNK: usize = 1 << 16;
    let mut out = Vec::new();
    out.try_reserve_exact(n).map_err(|_| {
        invalid(
            py,
            format!("a batch of {n} samples does not fit in memory: run it in parts"),
        )
    })?;
    let mut k = 0;
    while k < n {
        let end = (k + CHUNK).min(n);
        let o = &mut out;
        let g = &mut f;
        py.detach(move || o.extend((k..end).map(g)));
        py.check_signals()?;
        k = end;
    }
    Ok(out)
}

/// A (K, N) float array as K fixed-size rows (copied, so the GIL can be released).
pub(crate) fn rows<const N: usize>(
    ob: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<Vec<SVector<f64, N>>> {
    let a: numpy::PyReadonlyArray2<'_, f64> = ob.extract().map_err(|_| {
        invalid(
            ob.py(),
            format!("`{name}` must be a float64 array of shape (K, {N})"),
        )
    })?;
    let v = a.as_array();
    if v.ncols() != N {
        return Err(invalid(
            ob.py(),
            format!("`{name}` must have shape (K, {N}), got {:?}", v.shape()),
        ));
    }
    Ok((0..v.nrows())
        .map(|r| SVector::<f64, N>::from_fn(|i, _| v[[r, i]]))
        .collect())
}

/// A (K, 3, 3) array of rotations.
fn rotations(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Matrix3<f64>>> {
    let a: numpy::PyReadonlyArray3<'_, f64> = ob.extract().map_err(|_| {
        invalid(
            ob.py(),
            format!("`{name}` must be a float64 array of shape (K, 3, 3)"),
        )
    })?;
    let v = a.as_array();
    if v.shape()[1..] != [3, 3] {
        return Err(invalid(
            ob.py(),
            format!("`{name}` must have shape (K, 3, 3), got {:?}", v.shape()),
        ));
    }
    Ok((0..v.shape()[0])
        .map(|k| Matrix3::from_fn(|r, c| v[[k, r, c]]))
        .collect())
}

/// Several (K, N) inputs of the same length K, named for the errors.
fn columns<const N: usize>(
    py: Python<'_>,
    names: &[&str],
    obs: &[&Bound<'_, PyAny>],
) -> PyResult<(Vec<Vec<SVector<f64, N>>>, usize)> {
    let cols = obs
        .iter()
        .zip(names)
        .map(|(o, n)| rows::<N>(o, n))
        .collect::<PyResult<Vec<_>>>()?;
    let lens: Vec<(&str, usize)> = names
        .iter()
        .zip(&cols)
        .map(|(n, c)| (*n, c.len()))
        .collect();
    let k = same_len(py, &lens)?;
    Ok((cols, k))
}

pub(crate) fn same_len(py: Python<'_>, lens: &[(&str, usize)]) -> PyResult<usize> {
    let k = lens.first().map_or(0, |x| x.1);
    for (n, l) in lens {
        if *l != k {
            return Err(invalid(
                py,
                format!(
                    "`{n}` has {l} rows but `{}` has {k}: batch inputs must have the same length",
                    lens[0].0
                ),
            ));
        }
    }
    Ok(k)
}

pub(crate) fn out_rows<'py, const N: usize>(
    py: Python<'py>,
    v: &[SVector<f64, N>],
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), N), |(r, c)| v[r][c]).into_pyarray(py)
}

fn rot(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3<f64>> {
    let mut m = Matrix3::identity();
    m.update(ob, name)?;
    Ok(m)
}

fn task_ref(
    position_m: &Bound<'_, PyAny>,
    rotation: &Bound<'_, PyAny>,
    twist: &Bound<'_, PyAny>,
    accel: &Bound<'_, PyAny>,
) -> PyResult<TaskReference> {
    Ok(TaskReference {
        position_m: vecn::<3>(position_m, "position_m")?,
        rotation: rot(rotation, "rotation")?,
        twist: vecn::<6>(twist, "twist")?,
        accel: vecn::<6>(accel, "accel")?,
    })
}

/// Task references from (K, 3) positions, (K, 3, 3) rotations and (K, 6) twists and
/// accelerations.
fn task_refs(
    py: Python<'_>,
    position_m: &Bound<'_, PyAny>,
    rotation: &Bound<'_, PyAny>,
    twist: &Bound<'_, PyAny>,
    accel: &Bound<'_, PyAny>,
) -> PyResult<Vec<TaskReference>> {
    let (p, r, t, a) = (
        rows::<3>(position_m, "position_m")?,
        rotations(rotation, "rotation")?,
        rows::<6>(twist, "twist")?,
        rows::<6>(accel, "accel")?,
    );
    same_len(
        py,
        &[
            ("position_m", p.len()),
            ("rotation", r.len()),
            ("twist", t.len()),
            ("accel", a.len()),
        ],
    )?;
    Ok((0..p.len())
        .map(|k| TaskReference {
            position_m: p[k],
            rotation: r[k],
            twist: t[k],
            accel: a[k],
        })
        .collect())
}

fn robust_batch<'py>(
    py: Python<'py>,
    outs: &[rehab_core::safety::singularity::RobustOutput],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let cmd: Vec<SVector<f64, 6>> = outs.iter().map(|o| o.command).collect();
    d.set_item("command", out_rows(py, &cmd))?;
    d.set_item(
        "region",
        outs.iter()
            .map(|o| match o.region {
                rehab_core::safety::singularity::Region::Omega0 => 0u8,
                rehab_core::safety::singularity::Region::Omega1 => 1,
                rehab_core::safety::singularity::Region::Omega2 => 2,
            })
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "position_error_m",
        outs.iter()
            .map(|o| o.position_error_m)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(d)
}

/// Joint-space inverse dynamics (computed torque), Blokkum §4.4 / eq. (4.44):
/// τ = M(q)(q̈_r + K1 ė + K0 e) + h(q, q̇), K0 = ω², K1 = 2ω.
#[pyclass(module = "rehab._rehab")]
pub struct JointId {
    status: Status,
    inner: rehab_core::control::inverse_dynamics::JointId<6>,
}

#[pymethods]
impl JointId {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, omega_rad_per_s, robot=None))]
    fn new(
        py: Python<'_>,
        omega_rad_per_s: &Bound<'_, PyAny>,
        robot: Option<PyRef<'_, Robot>>,
    ) -> PyResult<Self> {
        let w = vecn::<6>(omega_rad_per_s, "omega_rad_per_s")?;
        rehab_core::control::inverse_dynamics::JointId::new(model_of(py, robot)?, w)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// One period: q [rad], q̇ [rad/s] and the reference (q_r, q̇_r, q̈_r) → τ [N·m] (6,).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_ref: &Bound<'_, PyAny>,
        qd_ref: &Bound<'_, PyAny>,
        qdd_ref: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (t, st) = self.inner.step(
            &vecn(q, "q")?,
            &vecn(qd, "qd")?,
            &vecn(q_ref, "q_ref")?,
            &vecn(qd_ref, "qd_ref")?,
            &vecn(qdd_ref, "qdd_ref")?,
        );
        self.status = st;
        Ok(arr1(py, t.as_slice()))
    }
    /// Batch over (K, 6) arrays → τ (K, 6).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_ref: &Bound<'_, PyAny>,
        qd_ref: &Bound<'_, PyAny>,
        qdd_ref: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (a, b, c, d, e) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<6>(q_ref, "q_ref")?,
            rows::<6>(qd_ref, "qd_ref")?,
            rows::<6>(qdd_ref, "qdd_ref")?,
        );
        same_len(
            py,
            &[
                ("q", a.len()),
                ("qd", b.len()),
                ("q_ref", c.len()),
                ("qd_ref", d.len()),
                ("qdd_ref", e.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, a.len(), |k| {
            inner.step(&a[k], &b[k], &c[k], &d[k], &e[k])
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// Task-space inverse dynamics with a damped least-squares inverse (Blokkum eqs. 4.45–4.47).
#[pyclass(module = "rehab._rehab")]
pub struct TaskId {
    status: Status,
    inner: rehab_core::control::inverse_dynamics::TaskId,
}

#[pymethods]
impl TaskId {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, omega_rad_per_s, dls_epsilon=0.02, dls_lambda_max=0.05, robot=None))]
    fn new(
        py: Python<'_>,
        omega_rad_per_s: &Bound<'_, PyAny>,
        dls_epsilon: f64,
        dls_lambda_max: f64,
        robot: Option<PyRef<'_, Robot>>,
    ) -> PyResult<Self> {
        let w = vecn::<6>(omega_rad_per_s, "omega_rad_per_s")?;
        rehab_core::control::inverse_dynamics::TaskId::new(
            model_of(py, robot)?,
            w,
            dls_epsilon,
            dls_lambda_max,
        )
        .map(|inner| Self {
            inner,
            status: Status::Ok,
        })
        .map_err(|e| core_err(py, e))
    }
    /// One period: q, q̇ and the tool reference in the base frame (position [m], rotation
    /// (3, 3), twist [m/s, rad/s] (6,), acceleration (6,)) → τ [N·m] (6,).
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let r = task_ref(position_m, rotation, twist, accel)?;
        let (t, st) = self.inner.step(&vecn(q, "q")?, &vecn(qd, "qd")?, &r);
        self.status = st;
        Ok(arr1(py, t.as_slice()))
    }
    /// Batch: q, q̇ (K, 6), position (K, 3), rotation (K, 3, 3), twist, accel (K, 6) → τ (K, 6).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (a, b, p, r, t, acc) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<3>(position_m, "position_m")?,
            rotations(rotation, "rotation")?,
            rows::<6>(twist, "twist")?,
            rows::<6>(accel, "accel")?,
        );
        same_len(
            py,
            &[
                ("q", a.len()),
                ("qd", b.len()),
                ("position_m", p.len()),
                ("rotation", r.len()),
                ("twist", t.len()),
                ("accel", acc.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, a.len(), |k| {
            let rf = TaskReference {
                position_m: p[k],
                rotation: r[k],
                twist: t[k],
                accel: acc[k],
            };
            inner.step(&a[k], &b[k], &rf)
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// Raibert–Craig hybrid position/force control with a selection matrix in a constraint frame
/// (Blokkum §4.5, eq. (4.49)).
#[pyclass(module = "rehab._rehab")]
pub struct RaibertCraig {
    status: Status,
    inner: rehab_core::control::hybrid::RaibertCraig,
}

#[pymethods]
impl RaibertCraig {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, omega_rad_per_s, kf, select, base_from_constraint=None, robot=None))]
    fn new(
        py: Python<'_>,
        omega_rad_per_s: &Bound<'_, PyAny>,
        kf: f64,
        select: &Bound<'_, PyAny>,
        base_from_constraint: Option<&Bound<'_, PyAny>>,
        robot: Option<PyRef<'_, Robot>>,
    ) -> PyResult<Self> {
        let r = match base_from_constraint {
            Some(b) => rot(b, "base_from_constraint")?,
            None => Matrix3::identity(),
        };
        rehab_core::control::hybrid::RaibertCraig::new(
            model_of(py, robot)?,
            vecn(omega_rad_per_s, "omega_rad_per_s")?,
            kf,
            vecn(select, "select")?,
            r,
        )
        .map(|inner| Self {
            inner,
            status: Status::Ok,
        })
        .map_err(|e| core_err(py, e))
    }
    /// One period → τ [N·m] (6,). Wrenches [N, N·m] in the base frame.
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
        wrench_desired: &Bound<'_, PyAny>,
        wrench_measured: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let r = task_ref(position_m, rotation, twist, accel)?;
        let (t, st) = self.inner.step(
            &vecn(q, "q")?,
            &vecn(qd, "qd")?,
            &r,
            &vecn(wrench_desired, "wrench_desired")?,
            &vecn(wrench_measured, "wrench_measured")?,
        );
        self.status = st;
        Ok(arr1(py, t.as_slice()))
    }

    /// Batch: q, q̇ (K, 6), position (K, 3), rotation (K, 3, 3), twist, accel and both
    /// wrenches (K, 6) → τ (K, 6).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
        wrench_desired: &Bound<'_, PyAny>,
        wrench_measured: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let refs = task_refs(py, position_m, rotation, twist, accel)?;
        let (a, b, wd, wm) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<6>(wrench_desired, "wrench_desired")?,
            rows::<6>(wrench_measured, "wrench_measured")?,
        );
        same_len(
            py,
            &[
                ("q", a.len()),
                ("qd", b.len()),
                ("position_m", refs.len()),
                ("wrench_desired", wd.len()),
                ("wrench_measured", wm.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, a.len(), |k| {
            inner.step(&a[k], &b[k], &refs[k], &wd[k], &wm[k])
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// Wedel–Saridis hybrid control in joint space (Blokkum §4.5, eq. (4.50)).
#[pyclass(module = "rehab._rehab")]
pub struct WedelSaridis {
    status: Status,
    inner: rehab_core::control::hybrid::WedelSaridis,
}

#[pymethods]
impl WedelSaridis {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, omega_rad_per_s, kf, robot=None))]
    fn new(
        py: Python<'_>,
        omega_rad_per_s: &Bound<'_, PyAny>,
        kf: f64,
        robot: Option<PyRef<'_, Robot>>,
    ) -> PyResult<Self> {
        rehab_core::control::hybrid::WedelSaridis::new(
            model_of(py, robot)?,
            vecn(omega_rad_per_s, "omega_rad_per_s")?,
            kf,
        )
        .map(|inner| Self {
            inner,
            status: Status::Ok,
        })
        .map_err(|e| core_err(py, e))
    }
    /// One period → τ [N·m] (6,).
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_ref: &Bound<'_, PyAny>,
        qd_ref: &Bound<'_, PyAny>,
        qdd_ref: &Bound<'_, PyAny>,
        wrench_desired: &Bound<'_, PyAny>,
        wrench_measured: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (t, st) = self.inner.step(
            &vecn(q, "q")?,
            &vecn(qd, "qd")?,
            &vecn(q_ref, "q_ref")?,
            &vecn(qd_ref, "qd_ref")?,
            &vecn(qdd_ref, "qdd_ref")?,
            &vecn(wrench_desired, "wrench_desired")?,
            &vecn(wrench_measured, "wrench_measured")?,
        );
        self.status = st;
        Ok(arr1(py, t.as_slice()))
    }

    /// Batch over (K, 6) arrays → τ (K, 6).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_ref: &Bound<'_, PyAny>,
        qd_ref: &Bound<'_, PyAny>,
        qdd_ref: &Bound<'_, PyAny>,
        wrench_desired: &Bound<'_, PyAny>,
        wrench_measured: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let names = [
            "q",
            "qd",
            "q_ref",
            "qd_ref",
            "qdd_ref",
            "wrench_desired",
            "wrench_measured",
        ];
        let obs = [
            q,
            qd,
            q_ref,
            qd_ref,
            qdd_ref,
            wrench_desired,
            wrench_measured,
        ];
        let (cols, k) = columns::<6>(py, &names, &obs)?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, k, |i| {
            inner.step(
                &cols[0][i],
                &cols[1][i],
                &cols[2][i],
                &cols[3][i],
                &cols[4][i],
                &cols[5][i],
                &cols[6][i],
            )
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// The thesis's hybrid position/force controller on the circle (Blokkum ch. 5): task-space
/// inverse dynamics holding the radius and the plane, the tangential force law with
/// triggered assistance, modes and the gravity-aware reference. Configure with keyword
/// arguments patching `ThesisHybridConfig::ur5_circle(dt_s)` (see `default_config`).
#[pyclass(module = "rehab._rehab")]
pub struct ThesisHybrid {
    inner: rehab_core::control::hybrid::ThesisHybrid,
}

fn hybrid_dict<'py>(
    py: Python<'py>,
    o: &rehab_core::control::hybrid::HybridOutput,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("tau_nm", arr1(py, o.tau_nm.as_slice()))?;
    d.set_item("wrench_cmd", arr1(py, o.wrench_cmd.as_slice()))?;
    d.set_item("radial_error_m", o.radial_error_m)?;
    d.set_item("plane_error_m", o.plane_error_m)?;
    d.set_item("phase_rad", o.phase_rad)?;
    d.set_item("patient_force_n", o.patient_force_n)?;
    d.set_item("control_force_n", o.control_force_n)?;
    d.set_item("total_force_n", o.total_force_n)?;
    d.set_item("reference_n", o.reference_n)?;
    d.set_item("triggered", o.triggered)?;
    d.set_item("tangential_speed_m_per_s", o.tangential_speed_m_per_s)?;
    d.set_item("status", status_name(o.status))?;
    Ok(d)
}

#[pymethods]
impl ThesisHybrid {
    #[new]
    #[pyo3(signature = (*, dt_s, robot=None, **config))]
    fn new(
        py: Python<'_>,
        dt_s: f64,
        robot: Option<PyRef<'_, Robot>>,
        config: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let cfg = configure(ThesisHybridConfig::ur5_circle(dt_s), config)?;
        rehab_core::control::hybrid::ThesisHybrid::new(model_of(py, robot)?, cfg)
            .map(|inner| Self { inner })
            .map_err(|e| core_err(py, e))
    }
    /// The preset for a period `dt_s` [s], as a dict of every field.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        ThesisHybridConfig::ur5_circle(dt_s).to_py(py)
    }
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.inner.config().to_py(py)
    }
    /// One period: q [rad], q̇ [rad/s], the patient's force on the handle in the base frame
    /// [N] (3,) → dict(tau_nm, radial_error_m, triggered, ...).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        patient_force_in_base: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let o = self.inner.step(
            &vecn(q, "q")?,
            &vecn(qd, "qd")?,
            &vecn(patient_force_in_base, "patient_force_in_base")?,
        );
        hybrid_dict(py, &o)
    }
    /// Batch: q, q̇ (K, 6), force (K, 3) → dict of arrays (tau_nm (K, 6), the scalars (K,)).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        patient_force_in_base: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (a, b, f) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<3>(patient_force_in_base, "patient_force_in_base")?,
        );
        same_len(
            py,
            &[
                ("q", a.len()),
                ("qd", b.len()),
                ("patient_force_in_base", f.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, a.len(), |k| inner.step(&a[k], &b[k], &f[k]))?;
        let tau: Vec<SVector<f64, 6>> = outs.iter().map(|o| o.tau_nm).collect();
        let d = PyDict::new(py);
        d.set_item("tau_nm", out_rows(py, &tau))?;
        let col = |g: fn(&rehab_core::control::hybrid::HybridOutput) -> f64| {
            outs.iter().map(g).collect::<Vec<f64>>().into_pyarray(py)
        };
        d.set_item("radial_error_m", col(|o| o.radial_error_m))?;
        d.set_item("plane_error_m", col(|o| o.plane_error_m))?;
        d.set_item("phase_rad", col(|o| o.phase_rad))?;
        d.set_item("patient_force_n", col(|o| o.patient_force_n))?;
        d.set_item("control_force_n", col(|o| o.control_force_n))?;
        d.set_item("reference_n", col(|o| o.reference_n))?;
        d.set_item(
            "triggered",
            outs.iter()
                .map(|o| o.triggered)
                .collect::<Vec<bool>>()
                .into_pyarray(py),
        )?;
        Ok(d)
    }
}

/// Impedance control (Blokkum §2.3.2 / Moughamir eq. (3)): F = M(ẍ_r − …) form in 3-D,
/// returns the force to command [N].
#[pyclass(module = "rehab._rehab")]
pub struct Impedance {
    status: Status,
    inner: rehab_core::control::impedance::Impedance,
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

#[pymethods]
impl Impedance {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, mass_kg, damping_n_s_per_m, stiffness_n_per_m))]
    fn new(
        py: Python<'_>,
        mass_kg: &Bound<'_, PyAny>,
        damping_n_s_per_m: &Bound<'_, PyAny>,
        stiffness_n_per_m: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let p = impedance_params(mass_kg, damping_n_s_per_m, stiffness_n_per_m)?;
        rehab_core::control::impedance::Impedance::new(p)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// One sample (all (3,), base frame, SI) → commanded force [N] (3,).
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
        xd: &Bound<'_, PyAny>,
        x_ref: &Bound<'_, PyAny>,
        xd_ref: &Bound<'_, PyAny>,
        xdd_ref: &Bound<'_, PyAny>,
        f_ext: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (f, st) = self.inner.step(
            &vecn(x, "x")?,
            &vecn(xd, "xd")?,
            &vecn(x_ref, "x_ref")?,
            &vecn(xd_ref, "xd_ref")?,
            &vecn(xdd_ref, "xdd_ref")?,
            &vecn(f_ext, "f_ext")?,
        );
        self.status = st;
        Ok(arr1(py, f.as_slice()))
    }

    /// Batch over (K, 3) arrays → force (K, 3).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
        xd: &Bound<'_, PyAny>,
        x_ref: &Bound<'_, PyAny>,
        xd_ref: &Bound<'_, PyAny>,
        xdd_ref: &Bound<'_, PyAny>,
        f_ext: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let names = ["x", "xd", "x_ref", "xd_ref", "xdd_ref", "f_ext"];
        let obs = [x, xd, x_ref, xd_ref, xdd_ref, f_ext];
        let (cols, k) = columns::<3>(py, &names, &obs)?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, k, |i| {
            inner.step(
                &cols[0][i],
                &cols[1][i],
                &cols[2][i],
                &cols[3][i],
                &cols[4][i],
                &cols[5][i],
            )
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// Admittance control: the measured force drives a virtual mass–spring–damper whose motion is
/// the position reference (semi-implicit Euler at `dt_s`).
#[pyclass(module = "rehab._rehab")]
pub struct Admittance {
    status: Status,
    inner: rehab_core::control::impedance::Admittance,
}

#[pymethods]
impl Admittance {
    /// The status of the last `step`, or the first flag of the last `run`.
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, mass_kg, damping_n_s_per_m, stiffness_n_per_m, dt_s, x0_m))]
    fn new(
        py: Python<'_>,
        mass_kg: &Bound<'_, PyAny>,
        damping_n_s_per_m: &Bound<'_, PyAny>,
        stiffness_n_per_m: &Bound<'_, PyAny>,
        dt_s: f64,
        x0_m: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let p = impedance_params(mass_kg, damping_n_s_per_m, stiffness_n_per_m)?;
        rehab_core::control::impedance::Admittance::new(p, dt_s, vecn(x0_m, "x0_m")?)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// One sample: external force [N] (3,) → (x_ref [m] (3,), ẋ_ref [m/s] (3,)).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        f_ext: &Bound<'_, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        let (x, v, st) = self.inner.step(&vecn(f_ext, "f_ext")?);
        self.status = st;
        Ok((arr1(py, x.as_slice()), arr1(py, v.as_slice())))
    }
    /// Batch: force (K, 3) → (x_ref (K, 3), ẋ_ref (K, 3)).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        f_ext: &Bound<'_, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let f = rows::<3>(f_ext, "f_ext")?;
        let inner = &mut self.inner;
        let outs = chunked(py, f.len(), |k| inner.step(&f[k]))?;
        self.status = first_flag(outs.iter().map(|o| o.2));
        let (x, v): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) =
            outs.into_iter().map(|(x, v, _)| (x, v)).unzip();
        Ok((out_rows(py, &x), out_rows(py, &v)))
    }
}

/// The online stability guard: RLS estimate of the contact stiffness and the gain scheduled
/// under the Kovács–Stépán critical gain (eq. (39)) with a margin.
#[pyclass(module = "rehab._rehab")]
pub struct StabilityGuard {
    inner: rehab_core::control::guard::StabilityGuard,
    cfg: GuardConfig,
}

fn guard_dict<'py>(
    py: Python<'py>,
    o: &rehab_core::control::guard::GuardOutput,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kp_s_per_kg", o.kp_s_per_kg)?;
    d.set_item("stiffness_n_per_m", o.stiffness_n_per_m)?;
    d.set_item("kp_crit_s_per_kg", o.kp_crit_s_per_kg)?;
    d.set_item("margin", o.margin)?;
    d.set_item("status", status_name(o.status))?;
    Ok(d)
}

#[pymethods]
impl StabilityGuard {
    #[new]
    #[pyo3(signature = (*, m2_kg, tau_s, kp_nominal_s_per_kg, margin=0.7, forgetting=0.995, s_initial_n_per_m=1000.0, max_gain_rate=0.05, table_s_range_n_per_m=None, table_delay_samples=1, table_node_mass_kg=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        m2_kg: f64,
        tau_s: f64,
        kp_nominal_s_per_kg: f64,
        margin: f64,
        forgetting: f64,
        s_initial_n_per_m: f64,
        max_gain_rate: f64,
        table_s_range_n_per_m: Option<(f64, f64)>,
        table_delay_samples: i64,
        table_node_mass_kg: f64,
    ) -> PyResult<Self> {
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
                .map_err(|e| core_err(py, e))?;
            rehab_core::control::guard::StabilityGuard::with_table(cfg, t)
        } else {
            rehab_core::control::guard::StabilityGuard::new(cfg)
        }
        .map_err(|e| core_err(py, e))?;
        Ok(Self { inner, cfg })
    }
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cfg.to_py(py)
    }
    /// One sample: measured force [N], handle displacement [m] → dict(kp_s_per_kg, ...).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        force_n: f64,
        displacement_m: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let o = self.inner.step(force_n, displacement_m);
        guard_dict(py, &o)
    }
    /// Batch over (K,) arrays → dict of (K,) arrays.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        force_n: Vec<f64>,
        displacement_m: Vec<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        same_len(
            py,
            &[
                ("force_n", force_n.len()),
                ("displacement_m", displacement_m.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, force_n.len(), |k| {
            inner.step(force_n[k], displacement_m[k])
        })?;
        let d = PyDict::new(py);
        let col = |g: fn(&rehab_core::control::guard::GuardOutput) -> f64| {
            outs.iter().map(g).collect::<Vec<f64>>().into_pyarray(py)
        };
        d.set_item("kp_s_per_kg", col(|o| o.kp_s_per_kg))?;
        d.set_item("stiffness_n_per_m", col(|o| o.stiffness_n_per_m))?;
        d.set_item("kp_crit_s_per_kg", col(|o| o.kp_crit_s_per_kg))?;
        d.set_item("margin", col(|o| o.margin))?;
        Ok(d)
    }
}

/// Triggered assistance (Blokkum §2.3, §5.1): the robot engages once the patient's force
/// along the path exceeds the trigger threshold; below it (patient 4) it does nothing.
/// Keyword arguments patch
/// `TriggerConfig::thesis(dt_s)`.
#[pyclass(module = "rehab._rehab")]
pub struct Trigger {
    inner: rehab_core::control::assist::Trigger,
    cfg: TriggerConfig,
}

#[pymethods]
impl Trigger {
    #[new]
    #[pyo3(signature = (*, dt_s, **config))]
    fn new(py: Python<'_>, dt_s: f64, config: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let cfg = configure(TriggerConfig::thesis(dt_s), config)?;
        rehab_core::control::assist::Trigger::new(cfg)
            .map(|inner| Self { inner, cfg })
            .map_err(|e| core_err(py, e))
    }
    /// The thesis preset as a dict.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        TriggerConfig::thesis(dt_s).to_py(py)
    }
    /// The configuration in use.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cfg.to_py(py)
    }
    /// One sample of the patient's force along the path [N] → (active, reference [N]).
    fn step(&mut self, patient_force_n: f64) -> (bool, f64) {
        let o = self.inner.step(patient_force_n);
        (o.active, o.reference_n)
    }
    /// Batch (K,) → (active (K,), reference_n (K,), threshold_n (K,)).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        patient_force_n: Vec<f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, patient_force_n.len(), |k| {
            inner.step(patient_force_n[k])
        })?;
        Ok((
            outs.iter()
                .map(|o| o.active)
                .collect::<Vec<_>>()
                .into_pyarray(py),
            outs.iter()
                .map(|o| o.reference_n)
                .collect::<Vec<_>>()
                .into_pyarray(py),
            outs.iter()
                .map(|o| o.threshold_n)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        ))
    }
    /// Switches so far.
    #[getter]
    fn switches(&self) -> u32 {
        self.inner.switches()
    }
}

/// The safety supervisor: ISO/TS 15066 contact limits, taught thresholds, torque/speed/
/// workspace limits, sensor faults, stop categories and the hold → passive sequence.
/// Keyword arguments patch `SupervisorConfig::ur5(dt_s)`.
#[pyclass(module = "rehab._rehab")]
pub struct Supervisor {
    inner: rehab_core::safety::supervisor::Supervisor,
}

#[pymethods]
impl Supervisor {
    #[new]
    #[pyo3(signature = (*, dt_s, robot=None, **config))]
    fn new(
        py: Python<'_>,
        dt_s: f64,
        robot: Option<PyRef<'_, Robot>>,
        config: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let cfg = configure(SupervisorConfig::ur5(dt_s), config)?;
        rehab_core::safety::supervisor::Supervisor::new(model_of(py, robot)?, cfg)
            .map(|inner| Self { inner })
            .map_err(|e| core_err(py, e))
    }
    /// The UR5 preset as a dict.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        SupervisorConfig::ur5(dt_s).to_py(py)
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
    ) -> PyResult<Bound<'py, PyDict>> {
        let inp = SafetyInput {
            t_s,
            q: vecn(q, "q")?,
            qd: vecn(qd, "qd")?,
            tau_cmd: vecn(tau_cmd, "tau_cmd")?,
            wrench: vecn(wrench, "wrench")?,
            sensor_seq,
            path_point_m: match path_point_m {
                Some(p) => vecn(p, "path_point_m")?,
                None => Vector3::zeros(),
            },
            overrun,
            estop,
            power_ok,
            sensor_saturated: false,
            singularity_measure: f64::INFINITY,
        };
        let o = self.inner.step(&inp);
        let d = PyDict::new(py);
        d.set_item("tau_nm", arr1(py, o.tau_nm.as_slice()))?;
        d.set_item("brake", o.brake)?;
        d.set_item("state", o.state.name())?;
        d.set_item("clipped", o.clipped)?;
        d.set_item("new_events", o.new_events)?;
        Ok(d)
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
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .events()
            .map(|e| {
                let d = PyDict::new(py);
                d.set_item("t_s", e.t_s)?;
                d.set_item("kind", e.kind.name())?;
                d.set_item("reason", e.reason)?;
                d.set_item("value", e.value)?;
                d.set_item("limit", e.limit)?;
                d.set_item("index", e.index)?;
                d.set_item("from", e.from.name())?;
                d.set_item("to", e.to.name())?;
                Ok(d)
            })
            .collect()
    }

    /// Batch: t_s (K,), q, q̇, τ_cmd, wrench (K, 6), sensor_seq (K,) → dict(tau_nm (K, 6),
    /// brake (K,), clipped (K,), state (list of K names)); no path point, e-stop or faults.
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        t_s: Vec<f64>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        tau_cmd: &Bound<'_, PyAny>,
        wrench: &Bound<'_, PyAny>,
        sensor_seq: Vec<u64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (a, b, c, w) = (
            rows::<6>(q, "q")?,
            rows::<6>(qd, "qd")?,
            rows::<6>(tau_cmd, "tau_cmd")?,
            rows::<6>(wrench, "wrench")?,
        );
        let k = same_len(
            py,
            &[
                ("t_s", t_s.len()),
                ("q", a.len()),
                ("qd", b.len()),
                ("tau_cmd", c.len()),
                ("wrench", w.len()),
                ("sensor_seq", sensor_seq.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, k, |i| {
            inner.step(&SafetyInput {
                t_s: t_s[i],
                q: a[i],
                qd: b[i],
                tau_cmd: c[i],
                wrench: w[i],
                sensor_seq: sensor_seq[i],
                path_point_m: Vector3::zeros(),
                overrun: false,
                estop: false,
                power_ok: true,
                sensor_saturated: false,
                singularity_measure: f64::INFINITY,
            })
        })?;
        let d = PyDict::new(py);
        let tau: Vec<SVector<f64, 6>> = outs.iter().map(|o| o.tau_nm).collect();
        d.set_item("tau_nm", out_rows(py, &tau))?;
        d.set_item(
            "brake",
            outs.iter()
                .map(|o| o.brake)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "clipped",
            outs.iter()
                .map(|o| o.clipped)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "state",
            outs.iter().map(|o| o.state.name()).collect::<Vec<_>>(),
        )?;
        Ok(d)
    }
}

fn robust_dict<'py>(
    py: Python<'py>,
    o: &rehab_core::safety::singularity::RobustOutput,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("command", arr1(py, o.command.as_slice()))?;
    d.set_item(
        "region",
        match o.region {
            rehab_core::safety::singularity::Region::Omega0 => 0,
            rehab_core::safety::singularity::Region::Omega1 => 1,
            rehab_core::safety::singularity::Region::Omega2 => 2,
        },
    )?;
    d.set_item("gamma", o.gamma)?;
    d.set_item("position_error_m", o.position_error_m)?;
    d.set_item("orientation_error_rad", o.orientation_error_rad)?;
    d.set_item("status", status_name(o.status))?;
    Ok(d)
}

/// Sharifi et al.'s singularity-robust control (eqs. (28)–(33)): task-space control with a
/// damped least-squares inverse away from singularities, joint-level control near them,
/// switched with hysteresis (regions Ω0, Ω1, Ω2). Torque output; region settings patch
/// `RegionConfig::ur5()`.
#[pyclass(module = "rehab._rehab")]
pub struct SingularityRobust {
    inner: rehab_core::safety::singularity::SingularityRobust,
}

#[pymethods]
impl SingularityRobust {
    #[new]
    #[pyo3(signature = (*, dt_s, omega_task, omega_joint, robot=None, **regions))]
    fn new(
        py: Python<'_>,
        dt_s: f64,
        omega_task: &Bound<'_, PyAny>,
        omega_joint: &Bound<'_, PyAny>,
        robot: Option<PyRef<'_, Robot>>,
        regions: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let reg = configure(RegionConfig::ur5(), regions)?;
        rehab_core::safety::singularity::SingularityRobust::new(
            model_of(py, robot)?,
            UR5_DH,
            reg,
            vecn(omega_task, "omega_task")?,
            vecn(omega_joint, "omega_joint")?,
            dt_s,
        )
        .map(|inner| Self { inner })
        .map_err(|e| core_err(py, e))
    }
    /// The UR5 region preset as a dict.
    #[staticmethod]
    fn default_regions(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
        RegionConfig::ur5().to_py(py)
    }
    /// One period → dict(command (τ [N·m]), region, gamma, position_error_m, ...).
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let r = task_ref(position_m, rotation, twist, accel)?;
        let o = self.inner.step(&vecn(q, "q")?, &vecn(qd, "qd")?, &r);
        robust_dict(py, &o)
    }
    /// Region switches so far.
    #[getter]
    fn switches(&self) -> u32 {
        self.inner.switches()
    }

    /// Batch: q, q̇ (K, 6), position (K, 3), rotation (K, 3, 3), twist, accel (K, 6) →
    /// dict(command (K, 6), region (K,), position_error_m (K,)).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let refs = task_refs(py, position_m, rotation, twist, accel)?;
        let (a, b) = (rows::<6>(q, "q")?, rows::<6>(qd, "qd")?);
        same_len(
            py,
            &[("q", a.len()), ("qd", b.len()), ("position_m", refs.len())],
        )?;
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, a.len(), |k| inner.step(&a[k], &b[k], &refs[k]))?;
        robust_batch(py, &outs)
    }
}

/// The same switching at the velocity level (joint-rate command [rad/s]), for a robot whose
/// inner loop takes joint speeds.
#[pyclass(module = "rehab._rehab")]
pub struct SingularityRobustRate {
    inner: rehab_core::safety::singularity::SingularityRobustRate,
}

#[pymethods]
impl SingularityRobustRate {
    #[new]
    #[pyo3(signature = (*, dt_s, k_task, k_joint, robot=None, **regions))]
    fn new(
        py: Python<'_>,
        dt_s: f64,
        k_task: f64,
        k_joint: f64,
        robot: Option<PyRef<'_, Robot>>,
        regions: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let reg = configure(RegionConfig::ur5(), regions)?;
        rehab_core::safety::singularity::SingularityRobustRate::new(
            model_of(py, robot)?,
            UR5_DH,
            reg,
            k_task,
            k_joint,
            dt_s,
        )
        .map(|inner| Self { inner })
        .map_err(|e| core_err(py, e))
    }
    /// One period: q and the tool reference (position, rotation, twist) → dict(command
    /// (q̇ [rad/s]), region, ...).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let r = TaskReference {
            position_m: vecn::<3>(position_m, "position_m")?,
            rotation: rot(rotation, "rotation")?,
            twist: vecn::<6>(twist, "twist")?,
            accel: SVector::zeros(),
        };
        let o = self.inner.step(&vecn(q, "q")?, &r);
        robust_dict(py, &o)
    }
    /// Region switches so far.
    #[getter]
    fn switches(&self) -> u32 {
        self.inner.switches()
    }

    /// Batch: q (K, 6), position (K, 3), rotation (K, 3, 3), twist (K, 6) → dict(command
    /// (K, 6), region (K,), position_error_m (K,)).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        position_m: &Bound<'_, PyAny>,
        rotation: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let a = rows::<6>(q, "q")?;
        let zeros = numpy::ndarray::Array2::<f64>::zeros((a.len(), 6)).into_pyarray(py);
        let refs = task_refs(py, position_m, rotation, twist, zeros.as_any())?;
        same_len(py, &[("q", a.len()), ("position_m", refs.len())])?;
        let inner = &mut self.inner;
        let outs: Vec<_> = chunked(py, a.len(), |k| inner.step(&a[k], &refs[k]))?;
        robust_batch(py, &outs)
    }
}

/// Sharifi et al.'s model-free sliding impedance control (eqs. (16)–(23)). All gains are
/// per joint (6,); see `SlidingImpedanceConfig` for the units.
#[pyclass(module = "rehab._rehab")]
pub struct SlidingImpedance {
    status: Status,
    inner: rehab_core::safety::singularity::SlidingImpedance,
}

#[pymethods]
impl SlidingImpedance {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, dt_s, **config))]
    fn new(py: Python<'_>, dt_s: f64, config: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let cfg = configure(SlidingImpedanceConfig::joint_default(dt_s), config)?;
        rehab_core::safety::singularity::SlidingImpedance::new(cfg)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// The default tuning for a period `dt_s` [s] (`SlidingImpedanceConfig::joint_default`),
    /// as a dict of every field: `SlidingImpedance(dt_s=dt, **default_config(dt))`
    /// round-trips.
    #[staticmethod]
    fn default_config(py: Python<'_>, dt_s: f64) -> PyResult<Bound<'_, PyAny>> {
        SlidingImpedanceConfig::joint_default(dt_s).to_py(py)
    }
    /// One period: q, q̇, the rest trajectory (q_d, q̇_d) and τ̂_d [N·m] → τ [N·m] (6,).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_d: &Bound<'_, PyAny>,
        qd_d: &Bound<'_, PyAny>,
        tau_d_hat: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (t, st) = self.inner.step(
            &vecn(q, "q")?,
            &vecn(qd, "qd")?,
            &vecn(q_d, "q_d")?,
            &vecn(qd_d, "qd_d")?,
            &vecn(tau_d_hat, "tau_d_hat")?,
        );
        self.status = st;
        Ok(arr1(py, t.as_slice()))
    }

    /// Batch over (K, 6) arrays → τ (K, 6).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        q_d: &Bound<'_, PyAny>,
        qd_d: &Bound<'_, PyAny>,
        tau_d_hat: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let names = ["q", "qd", "q_d", "qd_d", "tau_d_hat"];
        let obs = [q, qd, q_d, qd_d, tau_d_hat];
        let (cols, k) = columns::<6>(py, &names, &obs)?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, k, |i| {
            inner.step(
                &cols[0][i],
                &cols[1][i],
                &cols[2][i],
                &cols[3][i],
                &cols[4][i],
            )
        })?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// The Kovács–Stépán law on all six axes: v = −K_p F + ẋ_handle, F rotated from the sensor
/// frame to the base frame, d samples of delay (eq. (3), per axis).
#[pyclass(module = "rehab._rehab")]
pub struct KovacsStepan6 {
    status: Status,
    inner: rehab_core::control::force::KovacsStepan6,
}

#[pymethods]
impl KovacsStepan6 {
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
    #[new]
    #[pyo3(signature = (*, gains, delay_samples=1))]
    fn new(py: Python<'_>, gains: &Bound<'_, PyAny>, delay_samples: i64) -> PyResult<Self> {
        let delay_samples = count(py, delay_samples, "delay_samples")?;
        rehab_core::control::force::KovacsStepan6::new(vecn(gains, "gains")?, delay_samples)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// One sample → commanded TCP twist [m/s, rad/s] in the base frame (6,).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        wrench_in_sensor: &Bound<'_, PyAny>,
        base_from_sensor: &Bound<'_, PyAny>,
        handle_twist_in_base: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (v, st) = self.inner.step(
            &vecn(wrench_in_sensor, "wrench_in_sensor")?,
            &rot(base_from_sensor, "base_from_sensor")?,
            &vecn(handle_twist_in_base, "handle_twist_in_base")?,
        );
        self.status = st;
        Ok(arr1(py, v.as_slice()))
    }

    /// Batch: wrench (K, 6), base_from_sensor (K, 3, 3), handle twist (K, 6) → twist (K, 6).
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        wrench_in_sensor: &Bound<'_, PyAny>,
        base_from_sensor: &Bound<'_, PyAny>,
        handle_twist_in_base: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (w, r, v) = (
            rows::<6>(wrench_in_sensor, "wrench_in_sensor")?,
            rotations(base_from_sensor, "base_from_sensor")?,
            rows::<6>(handle_twist_in_base, "handle_twist_in_base")?,
        );
        same_len(
            py,
            &[
                ("wrench_in_sensor", w.len()),
                ("base_from_sensor", r.len()),
                ("handle_twist_in_base", v.len()),
            ],
        )?;
        let inner = &mut self.inner;
        let out: Vec<_> = chunked(py, w.len(), |k| inner.step(&w[k], &r[k], &v[k]))?;
        self.status = first_flag(out.iter().map(|o| o.1));
        let out: Vec<_> = out.into_iter().map(|o| o.0).collect();
        Ok(out_rows(py, &out))
    }
}

/// First-order low-pass y' = (g x − y)/T, backward Euler at `dt_s` (Blokkum's low-pass law).
#[pyclass(module = "rehab._rehab")]
pub struct LowPass {
    inner: rehab_core::control::blocks::LowPass,
    status: Status,
}

#[pymethods]
impl LowPass {
    #[new]
    #[pyo3(signature = (*, gain=1.0, tau_s, dt_s))]
    fn new(py: Python<'_>, gain: f64, tau_s: f64, dt_s: f64) -> PyResult<Self> {
        rehab_core::control::blocks::LowPass::new(gain, tau_s, dt_s)
            .map(|inner| Self {
                inner,
                status: Status::Ok,
            })
            .map_err(|e| core_err(py, e))
    }
    /// One sample (the status of it in `status`).
    fn step(&mut self, x: f64) -> f64 {
        let (y, st) = self.inner.step(x);
        self.status = st;
        y
    }
    /// Batch (K,) → (K,); `status` is the first status other than "ok" met, else "ok".
    fn run<'py>(&mut self, py: Python<'py>, x: Vec<f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let inner = &mut self.inner;
        let outs = chunked(py, x.len(), |k| inner.step(x[k]))?;
        self.status = first_flag(outs.iter().map(|o| o.1));
        Ok(outs
            .iter()
            .map(|o| o.0)
            .collect::<Vec<f64>>()
            .into_pyarray(py))
    }
    /// The status of the last `step`, or the first flag of the last `run`: "ok",
    /// "non-finite-input" (the output held), "saturated", "singular" or "buffer-full".
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.status)
    }
}

/// The forward kinematics of a batch of configurations: (K, 6) → (K, 4, 4).
pub fn fk_batch<'py>(
    py: Python<'py>,
    model: &Model<6>,
    q: &Bound<'_, PyAny>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let qs = rows::<6>(q, "q")?;
    finite_rows(py, &qs, "q")?;
    let mut d = rehab_core::robot::Data::new(model);
    let poses = chunked(py, qs.len(), |k| {
        model.tip_pose(&mut d, &qs[k]).to_homogeneous()
    })?;
    // row-major (K, 4, 4)
    let out: Vec<f64> = poses
        .iter()
        .flat_map(|t| (0..16).map(move |i| t[(i / 4, i % 4)]))
        .collect();
    let k = out.len() / 16;
    numpy::ndarray::Array3::from_shape_vec((k, 4, 4), out)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| invalid(py, e.to_string()))
}

/// Every row finite, or an error naming the field and the row.
pub fn finite_rows<const N: usize>(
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

/// A batch of a per-configuration dynamics call with R×C outputs: (K, 6) inputs → (K, R, C)
/// (or (K, R) when C = 1).
pub fn batch<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    model: &Model<6>,
    inputs: &[(&Bound<'_, PyAny>, &str)],
    f: fn(
        &Model<6>,
        &mut rehab_core::robot::Data<6>,
        &[SVector<f64, 6>],
    ) -> Result<nalgebra::SMatrix<f64, R, C>, rehab_core::RehabError>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut cols = Vec::with_capacity(inputs.len());
    for (ob, name) in inputs {
        let r = rows::<6>(ob, name)?;
        finite_rows(py, &r, name)?;
        cols.push(r);
    }
    let lens: Vec<(&str, usize)> = inputs
        .iter()
        .zip(&cols)
        .map(|((_, n), c)| (*n, c.len()))
        .collect();
    let k = same_len(py, &lens)?;
    let mut d = rehab_core::robot::Data::new(model);
    let mut args = Vec::with_capacity(cols.len());
    let mats = chunked(py, k, |i| {
        args.clear();
        args.extend(cols.iter().map(|c| c[i]));
        f(model, &mut d, &args)
    })?;
    let mut out = Vec::with_capacity(k * R * C);
    for m in mats {
        let m = m.map_err(|e| core_err(py, e))?;
        crate::finite_result(py, m.as_slice())?;
        for r in 0..R {
            for c in 0..C {
                out.push(m[(r, c)]);
            }
        }
    }
    if C == 1 {
        Array2::from_shape_vec((k, R), out)
            .map(|a| a.into_pyarray(py).into_any())
            .map_err(|e| invalid(py, e.to_string()))
    } else {
        numpy::ndarray::Array3::from_shape_vec((k, R, C), out)
            .map(|a| a.into_pyarray(py).into_any())
            .map_err(|e| invalid(py, e.to_string()))
    }
}

/// Register the classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<JointId>()?;
    m.add_class::<TaskId>()?;
    m.add_class::<RaibertCraig>()?;
    m.add_class::<WedelSaridis>()?;
    m.add_class::<ThesisHybrid>()?;
    m.add_class::<Impedance>()?;
    m.add_class::<Admittance>()?;
    m.add_class::<StabilityGuard>()?;
    m.add_class::<Trigger>()?;
    m.add_class::<Supervisor>()?;
    m.add_class::<SingularityRobust>()?;
    m.add_class::<SingularityRobustRate>()?;
    m.add_class::<SlidingImpedance>()?;
    m.add_class::<KovacsStepan6>()?;
    m.add_class::<LowPass>()?;
    Ok(())
}
