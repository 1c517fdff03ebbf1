//! One implementation of a controller binding's `step`, `run` and `status`: the
//! [`sampled!`](crate::sampled) macro generates all three from one signature, so that `run`
//! is `step` over a recording by construction.
//!
//! - [`Arg`]: how an argument is read, for one sample (`one`) and stacked by rows (`many`).
//! - [`Out`]: how a result goes back, for one sample and stacked, and whether it is finite.
//! - [`chunked`]: the batch loop, off the GIL in chunks with a signal check between them.
//!
//! A step's result that is not finite (an overflow from finite but enormous inputs) is a
//! `NumericalError`, never a NaN that travels on; a NaN *input* is the core's business: it
//! holds its output and flags `non-finite-input` in `status`.

use crate::Exc;
use nalgebra::{Matrix3, SMatrix, SVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use rehab_core::control::Status;

use crate::{invalid, vecn};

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

/// The Python name of a status.
pub(crate) fn status_name(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::NonFiniteInput => "non-finite-input",
        Status::Saturated => "saturated",
        Status::Singular => "singular",
        Status::BufferFull => "buffer-full",
    }
}

/// Several batch inputs of one length K, named for the error.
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

/// The one conversion of every array argument (issue #28): a float64 array as it is (views
/// and non-contiguous arrays included); lists, tuples, ints, unsigned ints and float32 (any
/// real dtype) converted to float64 by numpy; anything else (strings, bools, complex,
/// objects, ragged lists) refused, naming the argument and the shape it wants (`want`, e.g.
/// "(K, 6)"). The shape itself is the caller's to check, with [`shape_error`].
pub(crate) fn float_array<'py>(
    ob: &Bound<'py, PyAny>,
    name: &str,
    want: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = ob.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let py = ob.py();
    let refuse = |got: String| {
        invalid(
            py,
            format!("`{name}` must be an array of numbers of shape {want}, got {got}"),
        )
    };
    let a = py
        .import("numpy")?
        .call_method1("asarray", (ob,))
        .map_err(|_| {
            refuse(
                ob.get_type()
                    .name()
                    .map_or_else(|_| "?".into(), |n| n.to_string()),
            )
        })?;
    let dtype = a.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f") {
        return Err(refuse(format!("dtype {}", dtype.str()?)));
    }
    a.call_method1("astype", ("float64",))?
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| refuse("an array numpy cannot make float64".into()))
}

/// "`name` must have shape (…), got (…)".
pub(crate) fn shape_error(py: Python<'_>, name: &str, want: &str, got: &[usize]) -> PyErr {
    invalid(py, format!("`{name}` must have shape {want}, got {got:?}"))
}

/// A (K, N) array of numbers as K fixed-size rows (copied, so the GIL can be released).
/// Rows may hold NaN: the controller flags them.
pub(crate) fn rows<const N: usize>(
    ob: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<Vec<SVector<f64, N>>> {
    let want = format!("(K, {N})");
    let a = float_array(ob, name, &want)?;
    let ro = a.readonly();
    let v = ro.as_array();
    if v.ndim() != 2 || v.shape()[1] != N {
        return Err(shape_error(ob.py(), name, &want, v.shape()));
    }
    Ok((0..v.shape()[0])
        .map(|r| SVector::<f64, N>::from_fn(|i, _| v[[r, i]]))
        .collect())
}

/// An (R, C) matrix (a rotation, a pose) from any array-like of numbers, finite.
pub(crate) fn fixed<const R: usize, const C: usize>(
    ob: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<SMatrix<f64, R, C>> {
    let want = format!("({R}, {C})");
    let a = float_array(ob, name, &want)?;
    let ro = a.readonly();
    let v = ro.as_array();
    if v.shape() != [R, C] {
        return Err(shape_error(ob.py(), name, &want, v.shape()));
    }
    let m = SMatrix::<f64, R, C>::from_fn(|r, c| v[[r, c]]);
    if m.iter().any(|x| !x.is_finite()) {
        return Err(invalid(ob.py(), format!("`{name}` must be finite")));
    }
    Ok(m)
}

/// A (K, 3, 3) array of rotations.
pub(crate) fn rotations(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Matrix3<f64>>> {
    let want = "(K, 3, 3)";
    let a = float_array(ob, name, want)?;
    let ro = a.readonly();
    let v = ro.as_array();
    if v.ndim() != 3 || v.shape()[1..] != [3, 3] {
        return Err(shape_error(ob.py(), name, want, v.shape()));
    }
    Ok((0..v.shape()[0])
        .map(|k| Matrix3::from_fn(|r, c| v[[k, r, c]]))
        .collect())
}

/// A 2-D array of numbers, any shape (R, C) (a state-space matrix), copied.
pub(crate) fn matrix(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Array2<f64>> {
    let a = float_array(ob, name, "(R, C)")?;
    let ro = a.readonly();
    let v = ro.as_array();
    let shape = v.shape().to_vec();
    v.into_dimensionality::<numpy::ndarray::Ix2>()
        .map(|m| m.to_owned())
        .map_err(|_| shape_error(ob.py(), name, "(R, C)", &shape))
}

/// An argument of a `step`: one sample, or K of them stacked by rows for `run`.
pub(crate) trait Arg: Sized + Copy + Send + Sync {
    /// One sample.
    fn one(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Self>;
    /// K samples (rows).
    fn many(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Self>>;
}

impl Arg for f64 {
    /// A number (a bool is refused); NaN and ±inf pass, for the controller to flag.
    fn one(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        if ob.is_instance_of::<pyo3::types::PyBool>() {
            return Err(invalid(
                ob.py(),
                format!("`{name}` must be a number, got bool"),
            ));
        }
        ob.extract()
            .map_err(|_| invalid(ob.py(), format!("`{name}` must be a number")))
    }
    fn many(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Self>> {
        let a = float_array(ob, name, "(K,)")?;
        let ro = a.readonly();
        let v = ro.as_array();
        if v.ndim() != 1 {
            return Err(shape_error(ob.py(), name, "(K,)", v.shape()));
        }
        Ok(v.iter().copied().collect())
    }
}

impl Arg for u64 {
    fn one(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        ob.extract::<i64>()
            .ok()
            .and_then(|v| u64::try_from(v).ok())
            .ok_or_else(|| invalid(ob.py(), format!("`{name}` must be an integer >= 0")))
    }
    fn many(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Self>> {
        let v: Vec<i64> = ob.extract().map_err(|_| {
            invalid(
                ob.py(),
                format!("`{name}` must be a 1-D sequence of integers"),
            )
        })?;
        v.into_iter()
            .map(|x| {
                u64::try_from(x).map_err(|_| {
                    invalid(
                        ob.py(),
                        format!("`{name}` holds {x}: expected integers >= 0"),
                    )
                })
            })
            .collect()
    }
}

impl<const N: usize> Arg for SVector<f64, N> {
    /// (N,), finite ([`vecn`]).
    fn one(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        vecn::<N>(ob, name)
    }
    /// (K, N) ([`rows`]).
    fn many(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Self>> {
        rows::<N>(ob, name)
    }
}

impl Arg for Matrix3<f64> {
    /// (3, 3) ([`fixed`]); (K, 3, 3) stacked ([`rotations`]).
    fn one(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        fixed(ob, name)
    }
    fn many(ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Self>> {
        rotations(ob, name)
    }
}

/// A `step`'s result: to Python for one sample, stacked for K, and whether it is finite.
pub(crate) trait Out: Sized + Clone + Send {
    /// Every number in it finite.
    fn finite(&self) -> bool;
    /// One sample's value.
    fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
    /// K samples: arrays with K rows (tuples and dicts of them).
    /// Takes the vector: a scalar column becomes the array without a copy.
    fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
}

macro_rules! scalar_out {
    ($($t:ty => $fin:expr),*) => {$(
        impl Out for $t {
            fn finite(&self) -> bool {
                ($fin)(self)
            }
            fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(self.into_pyobject(py)?.to_owned().into_any())
            }
            fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(PyArray1::from_vec(py, v).into_any())
            }
        }
    )*};
}
scalar_out!(f64 => |x: &f64| x.is_finite(), bool => |_: &bool| true, u8 => |_: &u8| true,
            u64 => |_: &u64| true, i64 => |_: &i64| true);

impl Out for &'static str {
    fn finite(&self) -> bool {
        true
    }
    fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pyo3::types::PyString::new(py, self).into_any())
    }
    fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pyo3::types::PyList::new(py, v)?.into_any())
    }
}

impl<const R: usize, const C: usize> Out for SMatrix<f64, R, C> {
    fn finite(&self) -> bool {
        self.iter().all(|x| x.is_finite())
    }
    /// (R,) for a vector, (R, C) for a matrix.
    fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(if C == 1 {
            PyArray1::from_slice(py, self.as_slice()).into_any()
        } else {
            Array2::from_shape_fn((R, C), |(r, c)| self[(r, c)])
                .into_pyarray(py)
                .into_any()
        })
    }
    /// (K, R) for vectors, (K, R, C) for matrices.
    fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(if C == 1 {
            Array2::from_shape_fn((v.len(), R), |(k, r)| v[k][r])
                .into_pyarray(py)
                .into_any()
        } else {
            numpy::ndarray::Array3::from_shape_fn((v.len(), R, C), |(k, r, c)| v[k][(r, c)])
                .into_pyarray(py)
                .into_any()
        })
    }
}

macro_rules! tuple_out {
    ($($n:tt $t:ident),*) => {
        impl<$($t: Out),*> Out for ($($t,)*) {
            fn finite(&self) -> bool {
                true $(&& self.$n.finite())*
            }
            fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(PyTuple::new(py, [$(self.$n.one(py)?),*])?.into_any())
            }
            fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(PyTuple::new(py, [$(
                    $t::many(v.iter().map(|o| o.$n.clone()).collect::<Vec<_>>(), py)?
                ),*])?.into_any())
            }
        }
    };
}
tuple_out!(0 A, 1 B);
tuple_out!(0 A, 1 B, 2 C);

/// [`Out`] for a core output struct as a dict of its fields (`key: |o| value` for one
/// computed from the struct); stacked, a dict of arrays. Its `status` goes to the binding's
/// `status` property, not into the dict.
#[macro_export]
macro_rules! record {
    ($t:ty { $($key:ident $(: $get:expr)?),* $(,)? }) => {
        impl $crate::batch::Out for $t {
            fn finite(&self) -> bool {
                true $(&& $crate::batch::Out::finite(&$crate::record!(@get self, $key $(, $get)?)))*
            }
            fn one<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                let d = pyo3::types::PyDict::new(py);
                $(d.set_item(stringify!($key),
                    $crate::batch::Out::one(&$crate::record!(@get self, $key $(, $get)?), py)?)?;)*
                Ok(d.into_any())
            }
            fn many<'py>(v: Vec<Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                let d = pyo3::types::PyDict::new(py);
                $(d.set_item(stringify!($key), $crate::batch::Out::many(
                    v.iter().map(|o| $crate::record!(@get o, $key $(, $get)?)).collect::<Vec<_>>(),
                    py,
                )?)?;)*
                Ok(d.into_any())
            }
        }
    };
    (@get $o:expr, $key:ident) => { $o.$key };
    (@get $o:expr, $key:ident, $get:expr) => { ($get)($o) };
}

/// One sample's result to Python, refused when not finite.
pub(crate) fn emit_one<'py, T: Out>(py: Python<'py>, out: &T) -> PyResult<Bound<'py, PyAny>> {
    if !out.finite() {
        return Err(overflow(py, "the result"));
    }
    out.one(py)
}

/// K samples' results to Python, refused at the first that is not finite.
pub(crate) fn emit_many<'py, T: Out>(py: Python<'py>, outs: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    if let Some(i) = outs.iter().position(|o| !o.finite()) {
        return Err(overflow(py, &format!("the result of sample {i}")));
    }
    T::many(outs, py)
}

pub(crate) fn overflow(py: Python<'_>, what: &str) -> PyErr {
    Exc::Numerical.err(
        py,
        format!(
            "{what} overflowed (not finite): the inputs or gains are beyond what the \
             model or controller can represent"
        ),
    )
}

/// `step`, `run` and `status` of a controller binding from one signature:
///
/// ```ignore
/// sampled!(JointId, "One period → τ [N·m] (6,).",
///     |c, q: V6, qd: V6, q_ref: V6, qd_ref: V6, qdd_ref: V6|
///         c.step(&q, &qd, &q_ref, &qd_ref, &qdd_ref));
/// ```
///
/// The class holds `inner` (what the body steps, as `c`) and `status`; the body returns
/// (result, status) for one sample. `run` reads every argument stacked by rows, checks the
/// lengths, steps sample by sample off the GIL ([`chunked`]) and stacks the results.
#[macro_export]
macro_rules! sampled {
    ($cls:ident, $doc:literal, |$c:ident $(, $arg:ident : $ty:ty)+ $(,)?| $body:expr) => {
        #[pymethods]
        impl $cls {
            #[doc = concat!($doc, "\n\nOne sample of (", $(stringify!($arg), ", ",)+
                "); `status` then holds its status.")]
            #[allow(clippy::too_many_arguments)]
            fn step<'py>(
                &mut self,
                py: Python<'py>,
                $($arg: &Bound<'_, PyAny>),+
            ) -> PyResult<Bound<'py, PyAny>> {
                $(let $arg = <$ty as $crate::batch::Arg>::one($arg, stringify!($arg))?;)+
                let $c = &mut self.inner;
                let (out, status) = $body;
                self.status = status;
                $crate::batch::emit_one(py, &out)
            }
            #[doc = concat!("`step` over a recording: (", $(stringify!($arg), ", ",)+
                ") each stacked by rows (K samples) → the results of `step` stacked (arrays \
                with K rows; tuples and dicts of them). The GIL is released and Ctrl-C \
                raises KeyboardInterrupt; `status` then holds the first flag met, else \"ok\".")]
            #[allow(clippy::too_many_arguments)]
            fn run<'py>(
                &mut self,
                py: Python<'py>,
                $($arg: &Bound<'_, PyAny>),+
            ) -> PyResult<Bound<'py, PyAny>> {
                $(let $arg: Vec<$ty> = <$ty as $crate::batch::Arg>::many($arg, stringify!($arg))?;)+
                let k = $crate::batch::same_len(py, &[$((stringify!($arg), $arg.len())),+])?;
                let $c = &mut self.inner;
                // the first flag is kept as the samples go: one pass, one output vector
                let mut flag = rehab_core::control::Status::Ok;
                let outs = $crate::batch::chunked(py, k, |i| {
                    $(let $arg = $arg[i];)+
                    let (out, status) = $body;
                    if flag == rehab_core::control::Status::Ok {
                        flag = status;
                    }
                    out
                })?;
                self.status = flag;
                $crate::batch::emit_many(py, outs)
            }
            /// The status of the last `step`, or the first flag of the last `run`: "ok",
            /// "non-finite-input" (the output held), "saturated", "singular" or
            /// "buffer-full".
            #[getter]
            fn status(&self) -> &'static str {
                $crate::batch::status_name(self.status)
            }
        }
    };
}

/// A class's `#[new]` from one list: the keyword-only arguments, each `name: Type` with an
/// optional `= default` (one token, so that the text signature shows it: a literal, `None`
/// or a constant's name), then optionally `; **kwargs` (a dict of the rest); the body gives
/// `PyResult<Self>`.
///
/// ```ignore
/// new!(LowPass(py, gain: f64 = 1.0, tau_s: f64, dt_s: f64) {
///     core::LowPass::new(gain, tau_s, dt_s).wrapped(py)
/// });
/// ```
#[macro_export]
macro_rules! new {
    ($cls:ident($py:ident $(, $arg:ident: $ty:ty $(= $def:tt)?)* $(; **$kw:ident)?)
        $body:block) => {
        #[pymethods]
        impl $cls {
            #[new]
            #[pyo3(signature = (*, $($arg $(= $def)?,)* $(**$kw)?))]
            // the body runs in a closure of its own, so that its `?` and `return` end the body
            // only, and the recorded arguments are attached to what it built
            #[allow(clippy::too_many_arguments, clippy::redundant_closure_call)]
            fn new(
                $py: Python<'_>,
                $($arg: $ty,)*
                $($kw: Option<&Bound<'_, pyo3::types::PyDict>>)?
            ) -> PyResult<Self> {
                // the constructor's arguments as given (defaults filled in): its repr and its
                // pickle ([`crate::batch::init_repr`], [`crate::batch::rebuild`])
                let init = pyo3::types::PyDict::new($py);
                $(init.set_item(stringify!($arg), &$arg)?;)*
                $(if let Some(k) = $kw {
                    init.update(k.as_mapping())?;
                })?
                let mut me: Self = (|| -> PyResult<Self> { $body })()?;
                me.init = Some(init.unbind());
                Ok(me)
            }
            /// `Cls(field=value, …)`: the arguments it was built with.
            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                $crate::batch::init_repr(py, stringify!($cls), self.init.as_ref())
            }
            /// Pickling through the configuration: the same arguments build it again, fresh
            /// (a controller's running state, its integrators and delay lines, starts over).
            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyAny>, Bound<'py, PyAny>))> {
                $crate::batch::rebuild(slf.py(), slf.get_type().into_any(), slf.borrow().init.as_ref())
            }
        }
    };
}

/// `Cls(a=1.0, b='x', …)` from the arguments a class was built with.
pub(crate) fn init_repr(
    py: Python<'_>,
    cls: &str,
    init: Option<&Py<pyo3::types::PyDict>>,
) -> PyResult<String> {
    let mut parts = Vec::new();
    if let Some(d) = init {
        for (k, v) in d.bind(py).iter() {
            parts.push(format!("{}={}", k.str()?, v.repr()?));
        }
    }
    Ok(format!("{cls}({})", parts.join(", ")))
}

/// `(rehab._rehab._rebuild, (cls, kwargs))`: what `__reduce__` returns.
pub(crate) fn rebuild<'py>(
    py: Python<'py>,
    cls: Bound<'py, PyAny>,
    init: Option<&Py<pyo3::types::PyDict>>,
) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyAny>, Bound<'py, PyAny>))> {
    let f = py.import("rehab._rehab")?.getattr("_rebuild")?;
    let kw = init.map_or_else(
        || pyo3::types::PyDict::new(py).into_any(),
        |d| {
            d.bind(py)
                .copy()
                .map_or_else(|_| pyo3::types::PyDict::new(py).into_any(), Bound::into_any)
        },
    );
    Ok((f, (cls, kw)))
}

/// Read-only properties that forward to `self.inner`, each with its docstring:
/// `getters! { Cls { /// doc
///     name -> Type = inner_method; } }`.
#[macro_export]
macro_rules! getters {
    ($cls:ident { $($(#[$doc:meta])* $name:ident -> $t:ty = $call:ident;)* }) => {
        #[pymethods]
        impl $cls {
            $($(#[$doc])* #[getter] fn $name(&self) -> $t { self.inner.$call() })*
        }
    };
}
