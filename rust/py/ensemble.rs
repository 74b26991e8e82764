//! `waypoint_rl._core.Ensemble`: the reward-model ensemble on its own.

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_pcg::Pcg64;

use super::convert::{
    array2, count, detached, flat, from_kwargs, guarded, interruptible, seed_of, to_dict, to_py,
    ArrayIn,
};
use crate::ensemble::{Ensemble, EnsembleConfig, Head, TrainKernel};
use crate::kernel::{square_gflops, Isa, Product};

/// The `kernel` argument of `Ensemble.train`: "auto", "fused" or "reference".
fn train_kernel(name: &str) -> PyResult<TrainKernel> {
    match name {
        "auto" => Ok(TrainKernel::Auto),
        "fused" => Ok(TrainKernel::Fused),
        "reference" => Ok(TrainKernel::Reference),
        _ => Err(PyValueError::new_err(format!(
            "kernel: expected \"auto\", \"fused\" or \"reference\", got {name:?}"
        ))),
    }
}

/// GFLOP/s of an `n` × `n` single-precision matrix product on the calling thread (one
/// core), the best of repetitions for at least `seconds`: through the engine's fused
/// micro-kernel (`kernel="fused"`, what `Ensemble.train` uses up to 512 × 512 weights) or
/// `matrixmultiply` (`kernel="reference"`). The GIL is released meanwhile.
#[pyfunction]
#[pyo3(signature = (n=1024, seconds=1.0, kernel="fused"))]
pub fn sgemm_gflops(py: Python<'_>, n: i64, seconds: f64, kernel: &str) -> PyResult<f64> {
    let product = match kernel {
        "fused" => Product::Fused,
        "reference" => Product::Matrixmultiply,
        _ => {
            return Err(PyValueError::new_err(format!(
                "kernel: expected \"fused\" or \"reference\", got {kernel:?}"
            )))
        }
    };
    let n = count("n", n, 1)?;
    if n > 8192 {
        return Err(PyValueError::new_err(format!(
            "n: expected at most 8192 (three n × n float32 matrices), got {n}"
        )));
    }
    if !(seconds.is_finite() && (0.0..=60.0).contains(&seconds)) {
        return Err(PyValueError::new_err(format!(
            "seconds: expected a time in [0, 60], got {seconds}"
        )));
    }
    detached(py, || Ok(square_gflops(product, n, seconds)))
}

/// The vector unit the fused kernel runs on here ("avx512f", "avx2+fma", "avx", "scalar…").
#[pyfunction]
pub fn kernel_variant() -> &'static str {
    Isa::detect().name()
}

/// An ensemble of N MLP reward models trained together (Adam, MSE), with per-member and
/// mean predictions and analytic input gradients.
#[pyclass(name = "Ensemble", module = "waypoint_rl._core")]
pub struct PyEnsemble {
    inner: Ensemble,
    rng: Pcg64,
}

#[pymethods]
impl PyEnsemble {
    /// A fresh ensemble for inputs of `input_dim` entries; `settings` are keyword arguments
    /// named as the fields of the engine's `EnsembleConfig` (n_members, hidden, lr,
    /// batch_size, leaky_slope, beta1, beta2, eps, prior_scale), each defaulting to its
    /// value there (`Ensemble.default_settings()`).
    #[new]
    #[pyo3(signature = (input_dim, *, seed=0, **settings))]
    fn new(
        py: Python<'_>,
        input_dim: i64,
        seed: i64,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guarded(|| {
            let cfg: EnsembleConfig = from_kwargs(py, settings)?;
            let mut rng = Pcg64::seed_from_u64(seed_of(seed)?);
            let input_dim = count("input_dim", input_dim, 1)?;
            let inner = Ensemble::new(cfg, input_dim, &mut rng).map_err(to_py)?;
            Ok(Self { inner, rng })
        })
    }

    /// The settings and their defaults, as a dict of plain Python values.
    #[staticmethod]
    fn default_settings(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        to_dict(py, &EnsembleConfig::default())
    }

    #[getter]
    fn input_dim(&self) -> usize {
        self.inner.input_dim()
    }

    #[getter]
    fn n_members(&self) -> usize {
        self.inner.n_members()
    }

    /// Adam steps taken so far (each updates every member once).
    #[getter]
    fn train_steps(&self) -> u64 {
        self.inner.train_steps()
    }

    /// Trains every member `steps` Adam steps on its own minibatches of `x` (n, d) and
    /// `y` (n,); returns the mean last-step minibatch loss. Interruptible (Ctrl-C): an
    /// interrupted or failed call leaves the ensemble as it was. `kernel`: "fused" (one
    /// function per member step compiled for the CPU's vector unit), "reference" (products
    /// through the `matrixmultiply` crate, the engine's earlier path) or "auto" (the
    /// default: "fused" unless a weight matrix holds more than 512 × 512 entries, where
    /// "reference" is faster); all train bit-for-bit the same ensemble, the choice only
    /// changes the speed.
    #[pyo3(signature = (x, y, steps=100, *, kernel="auto"))]
    fn train(
        &mut self,
        py: Python<'_>,
        x: ArrayIn<'_>,
        y: ArrayIn<'_>,
        steps: i64,
        kernel: &str,
    ) -> PyResult<f32> {
        let kernel = train_kernel(kernel)?;
        let d = self.inner.input_dim();
        let (xv, xs) = flat("x", &x, &[None, Some(d)])?;
        let (yv, _) = flat("y", &y, &[Some(xs[0])])?;
        let steps = count("steps", steps, 0)?;
        let xf: Vec<f32> = xv.iter().map(|&v| v as f32).collect();
        let yf: Vec<f32> = yv.iter().map(|&v| v as f32).collect();
        let backup = (self.inner.clone(), self.rng.clone());
        let (inner, rng) = (&mut self.inner, &mut self.rng);
        let r = interruptible(py, move |it| {
            inner.train_with(&xf, &yf, steps, rng, it, kernel)
        });
        if r.is_err() {
            (self.inner, self.rng) = backup;
        }
        r
    }

    /// Predictions for `x` (n, d) — of member `member`, or of the ensemble mean when
    /// `member` is None — as an (n,) array.
    #[pyo3(signature = (x, member=None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: ArrayIn<'py>,
        member: Option<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let head = self.head(member)?;
        let d = self.inner.input_dim();
        let (xv, xs) = flat("x", &x, &[None, Some(d)])?;
        let xf: Vec<f32> = xv.iter().map(|&v| v as f32).collect();
        let inner = &self.inner;
        let p = detached(py, || inner.predict(head, &xf, xs[0]))?;
        Ok(PyArray1::from_vec(
            py,
            p.into_iter().map(f64::from).collect(),
        ))
    }

    /// Every member's predictions for `x` (n, d), as an (n_members, n) array.
    fn predict_members<'py>(
        &self,
        py: Python<'py>,
        x: ArrayIn<'py>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let d = self.inner.input_dim();
        let (xv, xs) = flat("x", &x, &[None, Some(d)])?;
        let xf: Vec<f32> = xv.iter().map(|&v| v as f32).collect();
        let inner = &self.inner;
        let p = detached(py, || inner.predict_members(&xf, xs[0]))?;
        array2(
            py,
            p.into_iter().map(f64::from).collect(),
            self.inner.n_members(),
            xs[0],
        )
    }

    /// `(value, d value / d x)` at one input `x` (d,) for a member or the mean.
    #[pyo3(signature = (x, member=None))]
    fn value_and_gradient<'py>(
        &self,
        py: Python<'py>,
        x: ArrayIn<'py>,
        member: Option<i64>,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>)> {
        let head = self.head(member)?;
        let (xv, _) = flat("x", &x, &[Some(self.inner.input_dim())])?;
        let xf: Vec<f32> = xv.iter().map(|&v| v as f32).collect();
        let inner = &self.inner;
        let (v, g) = detached(py, || inner.value_and_gradient(head, &xf))?;
        Ok((
            v as f64,
            PyArray1::from_vec(py, g.into_iter().map(f64::from).collect()),
        ))
    }

    /// Re-initialises one member (fresh weights and Adam state).
    fn reset_member(&mut self, member: i64) -> PyResult<()> {
        let k = count("member", member, 0)?;
        guarded(|| self.inner.reset_member(k, &mut self.rng).map_err(to_py))
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "Ensemble(input_dim={}, n_members={}, hidden={:?}, lr={}, batch_size={})",
            self.inner.input_dim(),
            c.n_members,
            c.hidden,
            c.lr,
            c.batch_size
        )
    }
}

impl PyEnsemble {
    fn head(&self, member: Option<i64>) -> PyResult<Head> {
        match member {
            None => Ok(Head::Mean),
            Some(k) if k >= 0 && (k as usize) < self.inner.n_members() => {
                Ok(Head::Member(k as usize))
            }
            Some(k) => Err(PyValueError::new_err(format!(
                "member: expected None or an index in [0, {}), got {k}",
                self.inner.n_members()
            ))),
        }
    }
}
