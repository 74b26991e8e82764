//! Conversions and checks shared by the bindings: array-likes in (shapes and finiteness
//! checked, the argument named), arrays out, engine errors to Python exceptions, engine work
//! run without the GIL, and settings deserialised from keyword arguments.

use numpy::{
    AllowTypeChange, PyArray1, PyArrayDescrMethods, PyArrayLikeDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use pyo3::exceptions::{
    PyKeyboardInterrupt, PyOverflowError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyInt, PyList, PyTuple};
use pythonize::{Depythonizer, PythonizeError};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_path_to_error::{Path, Segment};

use crate::bandit::Returns;
use crate::error::Error;
use crate::interrupt::Interrupt;

/// An array-like argument: any numpy array or nested sequence of real numbers (bool, int
/// or float), as float64. Anything else — complex numbers, whose imaginary part a cast to
/// float64 would drop, strings, objects, ragged lists — is refused by [`flat`] with a
/// `TypeError` that names the argument (pyo3 0.30 no longer prefixes extraction errors
/// with it).
pub enum ArrayIn<'py> {
    Real(PyArrayLikeDyn<'py, f64, AllowTypeChange>),
    Refused(String),
}

/// Why an array is not real numbers, if it is not (shared with `obs.rs`).
pub fn not_real(a: &Bound<'_, PyUntypedArray>) -> PyResult<Option<String>> {
    let dtype = a.dtype();
    if matches!(dtype.kind(), b'b' | b'i' | b'u' | b'f') {
        return Ok(None);
    }
    Ok(Some(format!(
        "expected real numbers (bool, int or float), got an array of dtype {}",
        dtype.str()?
    )))
}

impl<'a, 'py> FromPyObject<'a, 'py> for ArrayIn<'py> {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let array = match ob.cast::<PyUntypedArray>() {
            Ok(a) => a.to_owned(),
            // A sequence: what numpy makes of it, checked the same way.
            Err(_) => match ob.py().import("numpy")?.call_method1("asarray", (ob,)) {
                Ok(a) => match a.cast_into::<PyUntypedArray>() {
                    Ok(a) => a,
                    Err(_) => return Ok(Self::Refused("expected an array of real numbers".into())),
                },
                Err(e) => {
                    return Ok(Self::Refused(format!(
                        "expected an array of real numbers ({e})"
                    )))
                }
            },
        };
        if let Some(why) = not_real(&array)? {
            return Ok(Self::Refused(why));
        }
        Ok(Self::Real(array.as_any().as_borrowed().extract()?))
    }
}

impl<'py> ArrayIn<'py> {
    /// The float64 array, or a `TypeError` naming the argument `name`.
    fn real(&self, name: &str) -> PyResult<&PyArrayLikeDyn<'py, f64, AllowTypeChange>> {
        match self {
            Self::Real(a) => Ok(a),
            Self::Refused(why) => Err(PyTypeError::new_err(format!("{name}: {why}"))),
        }
    }
}

/// An engine error as a Python exception: `ValueError("name: message")`.
pub fn to_py(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The exception a panic (a bug) becomes.
fn internal_error() -> PyErr {
    PyRuntimeError::new_err("internal error in waypoint_rl._core (a bug: please report it)")
}

/// Runs a binding's body `f` under a panic guard: a panic (a bug) becomes a RuntimeError,
/// never a crash or a `PanicException` (which `except Exception` does not catch). Every
/// method of the bindings that does more than read a field runs its body through this or
/// through [`detached`] / [`interruptible`].
pub fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err(internal_error()))
}

/// Runs engine work without the GIL; a panic (a bug) becomes a RuntimeError, never a
/// crash or a PanicException.
pub fn detached<T: Send, F: FnOnce() -> Result<T, Error> + Send>(
    py: Python<'_>,
    f: F,
) -> PyResult<T> {
    py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)))
        .map_err(|_| internal_error())?
        .map_err(to_py)
}

/// How often [`interruptible`] looks for a pending signal.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// [`detached`] for work that may run long: `f` runs on a scoped thread while the calling
/// thread waits for it, re-acquiring the GIL every 50 ms to run Python's signal handlers
/// (`Python::check_signals`). When a handler raises (Ctrl-C: `KeyboardInterrupt`), the
/// [`Interrupt`] given to `f` is raised, `f` stops at its next check with
/// [`Error::Interrupted`] (having undone what it changed), and its exception is raised.
/// If `f` finished before it saw the interrupt, its result stands and a
/// `KeyboardInterrupt` is re-armed for the next Python instruction.
pub fn interruptible<T: Send, F: FnOnce(Interrupt<'_>) -> Result<T, Error> + Send>(
    py: Python<'_>,
    f: F,
) -> PyResult<T> {
    let flag = AtomicBool::new(false);
    let (result, signal) = py.detach(|| {
        std::thread::scope(|s| {
            let (tx, rx) = mpsc::channel::<()>();
            let flag = &flag;
            let worker = s.spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    f(Interrupt::new(flag))
                }));
                let _ = tx.send(());
                r
            });
            let mut signal: Option<PyErr> = None;
            while let Err(RecvTimeoutError::Timeout) = rx.recv_timeout(SIGNAL_POLL) {
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        flag.store(true, Ordering::Relaxed);
                        signal = Some(e);
                    }
                }
            }
            let result = worker.join().unwrap_or_else(Err);
            (result, signal)
        })
    });
    match (result, signal) {
        (Err(_), _) => Err(internal_error()),
        (Ok(Ok(v)), Some(e)) => {
            if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                // SAFETY: a plain C call with the GIL held; it only sets Python's flag.
                unsafe { pyo3::ffi::PyErr_SetInterrupt() };
                Ok(v)
            } else {
                Err(e)
            }
        }
        (Ok(_), Some(e)) => Err(e),
        (Ok(Err(Error::Interrupted)), None) => Err(internal_error()),
        (Ok(r), None) => r.map_err(to_py),
    }
}

/// Refuses an array-like of more than `max` entries, before it is copied.
pub fn at_most_entries(name: &str, a: &ArrayIn<'_>, max: usize) -> PyResult<()> {
    let n = a.real(name)?.len();
    if n > max {
        return Err(PyValueError::new_err(format!(
            "{name}: expected at most {max} entries (the engine's limit), got {n}"
        )));
    }
    Ok(())
}

pub fn shape_str(shape: &[usize]) -> String {
    match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Flattens an array-like after checking its shape; `None` in `expected` matches any size.
pub fn flat(
    name: &str,
    a: &ArrayIn<'_>,
    expected: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let view = a.real(name)?.as_array();
    let shape = view.shape().to_vec();
    let ok = shape.len() == expected.len()
        && shape
            .iter()
            .zip(expected)
            .all(|(s, e)| e.is_none_or(|e| *s == e));
    if !ok {
        let want: Vec<String> = expected
            .iter()
            .enumerate()
            .map(|(i, e)| {
                e.map_or_else(|| ["n", "k", "m"][i.min(2)].to_string(), |v| v.to_string())
            })
            .collect();
        let want = if want.len() == 1 {
            format!("({},)", want[0])
        } else {
            format!("({})", want.join(", "))
        };
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {want}, got {}",
            shape_str(&shape)
        )));
    }
    let v: Vec<f64> = view.iter().copied().collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected finite values, got {} at flat index {i}",
            v[i]
        )));
    }
    Ok((v, shape))
}

/// An argument of shape (n,) or (n, s), flattened: its values, n, and s for the second
/// form (per-sample returns, or each sample's segment returns).
pub fn flat_rows(name: &str, a: &ArrayIn<'_>) -> PyResult<(Vec<f64>, usize, Option<usize>)> {
    let shape = a.real(name)?.as_array().shape().to_vec();
    match shape[..] {
        [n] => Ok((flat(name, a, &[None])?.0, n, None)),
        [n, s] => Ok((flat(name, a, &[None, None])?.0, n, Some(s))),
        _ => Err(PyValueError::new_err(format!(
            "{name}: expected shape (n,) (one return per sample) or (n, s) (each sample's \
             segment returns), got {}",
            shape_str(&shape)
        ))),
    }
}

/// A return argument as passed: the episode's total or its segment returns (owned; the
/// engine borrows it as [`Returns`]).
pub enum ReturnArg {
    Total(f64),
    Segments(Vec<f64>),
}

impl ReturnArg {
    pub fn as_returns(&self) -> Returns<'_> {
        match self {
            ReturnArg::Total(t) => Returns::Total(*t),
            ReturnArg::Segments(s) => Returns::Segments(s),
        }
    }
}

/// A return argument: a number (its finiteness left to the engine) or a 1-D sequence of
/// segment returns.
pub fn total_or_segments(name: &str, a: &ArrayIn<'_>) -> PyResult<ReturnArg> {
    let view = a.real(name)?.as_array();
    match view.ndim() {
        0 => Ok(ReturnArg::Total(
            view.iter().copied().next().unwrap_or(f64::NAN),
        )),
        1 => Ok(ReturnArg::Segments(flat(name, a, &[None])?.0)),
        _ => Err(PyValueError::new_err(format!(
            "{name}: expected a number (the episode's return) or shape (s,) (the return of \
             each executed segment), got {}",
            shape_str(view.shape())
        ))),
    }
}

/// An integer argument `v >= min` as a count (ValueError naming `name` otherwise).
pub fn count(name: &str, v: i64, min: i64) -> PyResult<usize> {
    if v < min {
        return Err(PyValueError::new_err(format!(
            "{name}: expected an integer >= {min}, got {v}"
        )));
    }
    Ok(v as usize)
}

/// A seed argument: an integer >= 0.
pub fn seed_of(v: i64) -> PyResult<u64> {
    count("seed", v, 0).map(|s| s as u64)
}

/// `data` (row-major) as a `rows × cols` float64 array.
pub fn array2<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    PyArray1::from_vec(py, data).reshape([rows, cols])
}

/// Keyword arguments deserialised into `T` (a `#[serde(default, deny_unknown_fields)]`
/// settings struct such as [`crate::bandit::Settings`]): missing keys take their default.
/// numpy scalars count as the Python numbers they hold. Errors name the setting (and the
/// entry, as in `hidden[1]`): a value of the wrong type raises TypeError, a value out of
/// range ValueError, an unknown key TypeError listing the known ones.
pub fn from_kwargs<T: DeserializeOwned + Serialize + Default>(
    py: Python<'_>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<T> {
    from_kwargs_over(py, kwargs, &T::default())
}

/// [`from_kwargs`] with the missing keys taken from `base` instead of `T::default()`.
pub fn from_kwargs_over<T: DeserializeOwned + Serialize>(
    py: Python<'_>,
    kwargs: Option<&Bound<'_, PyDict>>,
    base: &T,
) -> PyResult<T> {
    // Only known keys are ever set, so `dict`'s keys stay those of `base`.
    let dict = to_dict(py, base)?;
    if let Some(kwargs) = kwargs {
        let generic = py.import("numpy")?.getattr("generic")?;
        for (k, v) in kwargs.iter() {
            if !dict.contains(&k)? {
                let names: Vec<String> = dict.keys().iter().map(|n| n.to_string()).collect();
                return Err(PyTypeError::new_err(format!(
                    "{k}: not a setting (the settings are {})",
                    names.join(", ")
                )));
            }
            let v = if v.is_instance(&generic)? {
                v.call_method0("item")?
            } else {
                v
            };
            // Python's bool is an int: serde would read True as 1 where a count is asked.
            if holds_bool(&v)? && !holds_bool(&dict.as_any().get_item(&k)?)? {
                return Err(PyTypeError::new_err(format!(
                    "{k}: expected {}, got {} (True and False are not numbers here)",
                    if v.is_instance_of::<PyBool>() {
                        "a number"
                    } else {
                        "numbers"
                    },
                    v.repr()?
                )));
            }
            dict.set_item(k, v)?;
        }
    }
    let obj = dict.into_any();
    serde_path_to_error::deserialize(&mut Depythonizer::from_object(&obj))
        .map_err(|e| settings_error(&obj, e))
}

/// Whether `v` is a bool or a list or tuple that holds one (at any depth).
fn holds_bool(v: &Bound<'_, PyAny>) -> PyResult<bool> {
    if v.is_instance_of::<PyBool>() {
        return Ok(true);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        for item in v.try_iter()? {
            if holds_bool(&item?)? {
                return Ok(true);
            }
        }
    }
    Ok(false)
}

/// The value at `path` in `obj`, if it can be found.
fn locate<'py>(obj: &Bound<'py, PyAny>, path: &Path) -> Option<Bound<'py, PyAny>> {
    let mut v = obj.clone();
    for segment in path {
        v = match segment {
            Segment::Map { key } => v.get_item(key).ok()?,
            Segment::Seq { index } => v.get_item(index).ok()?,
            _ => return None,
        };
    }
    Some(v)
}

fn settings_error(obj: &Bound<'_, PyAny>, e: serde_path_to_error::Error<PythonizeError>) -> PyErr {
    let py = obj.py();
    let path = e.path().clone();
    let value = locate(obj, &path);
    let err: PyErr = e.into_inner().into();
    let msg = err
        .value(py)
        .str()
        .map(|s| s.to_string())
        .unwrap_or_default();
    let name = match path.iter().next() {
        Some(_) => path.to_string(),
        None => "settings".to_string(),
    };
    if err.is_instance_of::<PyOverflowError>(py) {
        // Python's "can't convert negative int to unsigned", said as the other checks say it.
        return match value {
            Some(v) if v.is_instance_of::<PyInt>() && v.lt(0).unwrap_or(false) => {
                PyValueError::new_err(format!("{name}: expected an integer >= 0, got {v}"))
            }
            Some(v) => PyValueError::new_err(format!("{name}: {msg} (got {v})")),
            None => PyValueError::new_err(format!("{name}: {msg}")),
        };
    }
    // serde's own messages ("invalid type: …", "invalid value: …", "unknown field …") come
    // as plain Exceptions.
    let type_error = err.is_instance_of::<PyTypeError>(py)
        || (!err.is_instance_of::<PyValueError>(py)
            && (msg.starts_with("invalid type") || msg.starts_with("unknown field")));
    let text = format!("{name}: {msg}");
    if type_error {
        PyTypeError::new_err(text)
    } else {
        PyValueError::new_err(text)
    }
}

/// `value` serialised into a dict of plain Python values (ints, floats, bools, None, lists).
pub fn to_dict<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyDict>> {
    Ok(pythonize::pythonize(py, value)?.cast_into::<PyDict>()?)
}
