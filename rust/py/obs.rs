//! Reading a vector out of an observation: the one implementation behind the controller's
//! end-effector pose and Python's `waypoint_rl.robots.ObsPart.read` (through
//! `_core.read_obs_part`).

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};

use super::convert::not_real;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyMapping, PyString};

/// Where a vector lives in an observation: `obs[key][start:stop]`, or `obs[start:stop]`
/// for a flat array observation.
#[derive(Debug, Clone)]
pub struct ObsPart {
    key: Option<String>,
    start: usize,
    stop: usize,
}

impl ObsPart {
    /// The part `(start, stop)` of `len` entries at `key`; `name` is the argument it came
    /// from.
    pub fn new(name: &str, key: Option<String>, slice: (i64, i64), len: usize) -> PyResult<Self> {
        let (a, b) = slice;
        if a < 0 || b - a != len as i64 {
            return Err(PyValueError::new_err(format!("{name}: expected a slice (start, stop) of {len} entries with start >= 0, got ({a}, {b})")));
        }
        Ok(Self {
            key,
            start: a as usize,
            stop: b as usize,
        })
    }

    /// Entries of the part.
    pub fn size(&self) -> usize {
        self.stop.saturating_sub(self.start)
    }

    /// Copies the part of `obs` into `out` (`size()` entries): it is
    /// `np.asarray(obs[key], dtype=np.float64).reshape(-1)[start:stop]` (`obs` itself
    /// without a key). Errors name `name`: a missing key (or an observation that is not a
    /// mapping) and a slice past the end raise ValueError; values that are not real
    /// numbers (complex, strings, objects) raise TypeError; what numpy cannot read as an
    /// array raises what numpy raises.
    pub fn read_into(&self, name: &str, obs: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
        debug_assert_eq!(out.len(), self.size());
        let py = obs.py();
        let owned;
        let part = match &self.key {
            Some(key) => {
                owned = self.item(name, key, obs)?;
                &owned
            }
            None => obs,
        };
        // Float64 arrays (the usual case) are read in place; anything else goes through
        // numpy's own conversion, so it accepts and rejects exactly what numpy does.
        let converted;
        let arr = match part.cast::<PyArrayDyn<f64>>() {
            Ok(a) => a,
            Err(_) => {
                let np = py.import("numpy")?;
                let raw = np
                    .call_method1("asarray", (part,))?
                    .cast_into::<PyUntypedArray>()?;
                if let Some(why) = not_real(&raw)? {
                    return Err(PyTypeError::new_err(format!("{name}: {why}")));
                }
                let kwargs = PyDict::new(py);
                kwargs.set_item("dtype", np.getattr("float64")?)?;
                converted = np
                    .call_method("asarray", (raw,), Some(&kwargs))?
                    .cast_into::<PyArrayDyn<f64>>()?;
                &converted
            }
        };
        let size = arr.len();
        if self.stop > size {
            let at = match &self.key {
                None => "observation".to_string(),
                Some(k) => format!("observation[{}]", PyString::new(py, k).repr()?),
            };
            return Err(PyValueError::new_err(format!(
                "{name}: slice {}:{} is out of range for the {at} of size {size}",
                self.start, self.stop
            )));
        }
        if out.is_empty() {
            return Ok(()); // start >= stop: nothing to copy, as Python's empty slice
        }
        let ro = arr.readonly();
        match ro.as_slice() {
            // C-contiguous: memory order is the order reshape(-1) lists the entries in.
            Ok(v) if arr.is_c_contiguous() => out.copy_from_slice(&v[self.start..self.stop]),
            // Otherwise (Fortran order, strided) the entries in C order.
            _ => {
                for (o, v) in out.iter_mut().zip(ro.as_array().iter().skip(self.start)) {
                    *o = *v;
                }
            }
        }
        Ok(())
    }

    /// `obs[key]`, for a mapping `obs` that has `key`.
    fn item<'py>(
        &self,
        name: &str,
        key: &str,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let py = obs.py();
        let mapping = obs.cast::<PyMapping>().ok();
        if let Some(m) = &mapping {
            if m.contains(key)? {
                return m.get_item(key);
            }
        }
        let keys = match &mapping {
            Some(m) => m.keys()?.str()?.to_string(),
            None => obs.get_type().name()?.to_string(),
        };
        Err(PyValueError::new_err(format!(
            "{name}: the observation has no key {} (it has {keys})",
            PyString::new(py, key).repr()?
        )))
    }
}

/// `obs[key][start:stop]` (or `obs[start:stop]` when `key` is None) as a float64 array,
/// `np.asarray(..., dtype=np.float64).reshape(-1)` first; errors name `name` (see
/// `waypoint_rl.robots.ObsPart.read`).
#[pyfunction]
#[pyo3(signature = (obs, start, stop, key=None, name="observation"))]
pub fn read_obs_part<'py>(
    obs: &Bound<'py, PyAny>,
    start: usize,
    stop: usize,
    key: Option<String>,
    name: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    super::convert::guarded(|| {
        let part = ObsPart { key, start, stop };
        // A slice past the observation's end is refused by `read_into`; this refuses an
        // absurd one before its buffer is allocated.
        crate::limits::at_most("stop - start", part.size(), crate::limits::MAX_INPUT_DIM)
            .map_err(super::convert::to_py)?;
        let mut out = vec![0.0; part.size()];
        part.read_into(name, obs, &mut out)?;
        Ok(PyArray1::from_vec(obs.py(), out))
    })
}
