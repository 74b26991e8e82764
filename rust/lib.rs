//! `waypoint_rl._core`: the Python face of the engine. Bindings only — every numeric and
//! every decision lives in the modules below; this file converts arguments, releases the
//! GIL around the work, and turns engine errors into precise Python exceptions.

// Index loops over several parallel buffers read more clearly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod bandit;
pub mod controller;
pub mod ensemble;
pub mod error;
pub mod maximize;
pub mod rollout;

use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use rand::SeedableRng;
use rand_pcg::Pcg64;

use crate::bandit::{BanditConfig, Phase, SequentialBandit};
use crate::controller::{ActionLayout, EeState, Gains};
use crate::ensemble::{Ensemble, EnsembleConfig, Head};
use crate::error::Error;
use crate::rollout::{Rollout, RolloutConfig, StepOutcome, Stepper};

type ArrayIn<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

fn to_py(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Runs engine work without the GIL; a panic (a bug) becomes a RuntimeError, never a
/// crash or a PanicException.
fn detached<T: Send, F: FnOnce() -> Result<T, Error> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
    py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)))
        .map_err(|_| {
            PyRuntimeError::new_err("internal error in waypoint_rl._core (a bug: please report it)")
        })?
        .map_err(to_py)
}

fn shape_str(shape: &[usize]) -> String {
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
fn flat(
    name: &str,
    a: &ArrayIn<'_>,
    expected: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let view = a.as_array();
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

fn count(name: &str, v: i64, min: i64) -> PyResult<usize> {
    if v < min {
        return Err(PyValueError::new_err(format!(
            "{name}: expected an integer >= {min}, got {v}"
        )));
    }
    Ok(v as usize)
}

fn seed_of(v: i64) -> PyResult<u64> {
    count("seed", v, 0).map(|s| s as u64)
}

fn array2<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    PyArray1::from_vec(py, data).reshape([rows, cols])
}

/// An ensemble of N MLP reward models trained together (Adam, MSE), with per-member and
/// mean predictions and analytic input gradients.
#[pyclass(name = "Ensemble", module = "waypoint_rl._core")]
struct PyEnsemble {
    inner: Ensemble,
    rng: Pcg64,
}

#[pymethods]
impl PyEnsemble {
    #[new]
    #[pyo3(signature = (input_dim, *, n_members=10, hidden=vec![128, 128], lr=1e-3, batch_size=30, leaky_slope=0.01, seed=0))]
    fn new(
        input_dim: i64,
        n_members: i64,
        hidden: Vec<i64>,
        lr: f64,
        batch_size: i64,
        leaky_slope: f64,
        seed: i64,
    ) -> PyResult<Self> {
        let hidden = hidden
            .iter()
            .map(|&h| count("hidden", h, 1))
            .collect::<PyResult<Vec<_>>>()?;
        let cfg = EnsembleConfig {
            n_members: count("n_members", n_members, 1)?,
            hidden,
            lr: lr as f32,
            batch_size: count("batch_size", batch_size, 1)?,
            leaky_slope: leaky_slope as f32,
            ..EnsembleConfig::default()
        };
        let mut rng = Pcg64::seed_from_u64(seed_of(seed)?);
        let inner =
            Ensemble::new(cfg, count("input_dim", input_dim, 1)?, &mut rng).map_err(to_py)?;
        Ok(Self { inner, rng })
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
    /// `y` (n,); returns the mean last-step minibatch loss.
    #[pyo3(signature = (x, y, steps=100))]
    fn train(
        &mut self,
        py: Python<'_>,
        x: ArrayIn<'_>,
        y: ArrayIn<'_>,
        steps: i64,
    ) -> PyResult<f32> {
        let d = self.inner.input_dim();
        let (xv, xs) = flat("x", &x, &[None, Some(d)])?;
        let (yv, _) = flat("y", &y, &[Some(xs[0])])?;
        let steps = count("steps", steps, 0)?;
        let xf: Vec<f32> = xv.iter().map(|&v| v as f32).collect();
        let yf: Vec<f32> = yv.iter().map(|&v| v as f32).collect();
        let (inner, rng) = (&mut self.inner, &mut self.rng);
        detached(py, move || inner.train(&xf, &yf, steps, rng))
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
        let (v, g) = self.inner.value_and_gradient(head, &xf).map_err(to_py)?;
        Ok((
            v as f64,
            PyArray1::from_vec(py, g.into_iter().map(f64::from).collect()),
        ))
    }

    /// Re-initialises one member (fresh weights and Adam state).
    fn reset_member(&mut self, member: i64) -> PyResult<()> {
        let k = count("member", member, 0)?;
        self.inner.reset_member(k, &mut self.rng).map_err(to_py)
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

/// The sequential waypoint bandit of the paper (Algorithm 1): plan a trajectory of
/// waypoints from a context, observe its return, learn one waypoint at a time.
#[pyclass(name = "SequentialBandit", module = "waypoint_rl._core")]
struct PyBandit {
    inner: SequentialBandit,
    last_phase: Phase,
}

fn episodes_arg(v: &Bound<'_, PyAny>, t: usize) -> PyResult<Vec<usize>> {
    if let Ok(n) = v.extract::<i64>() {
        return Ok(vec![count("episodes_per_waypoint", n, 1)?; t]);
    }
    match v.extract::<Vec<i64>>() {
        Ok(list) => list
            .iter()
            .map(|&n| count("episodes_per_waypoint", n, 1))
            .collect(),
        Err(_) => Err(PyTypeError::new_err(format!(
            "episodes_per_waypoint: expected an int or a list of {t} ints, got {}",
            v.get_type().name()?
        ))),
    }
}

#[pymethods]
impl PyBandit {
    #[new]
    #[pyo3(signature = (
        context_low, context_high, waypoint_low, waypoint_high, *,
        num_waypoints=2, episodes_per_waypoint=None,
        random_episodes=75, thompson_episodes=100, noise_episodes=175,
        n_members=10, hidden=vec![128, 128], lr=1e-3, batch_size=30, train_steps=100, min_samples=30,
        n_starts=5, random_starts=0, start_sigma=0.2, max_iter=100, ftol=1e-6,
        noise_prob=0.5, noise_sigma=0.1, gripper_index=None, gripper_flip_prob=0.5,
        reset_prob=0.05, reset_until=100, return_scale=1.0, normalize_returns=true, seed=0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        context_low: ArrayIn<'_>,
        context_high: ArrayIn<'_>,
        waypoint_low: ArrayIn<'_>,
        waypoint_high: ArrayIn<'_>,
        num_waypoints: i64,
        episodes_per_waypoint: Option<Bound<'_, PyAny>>,
        random_episodes: i64,
        thompson_episodes: i64,
        noise_episodes: i64,
        n_members: i64,
        hidden: Vec<i64>,
        lr: f64,
        batch_size: i64,
        train_steps: i64,
        min_samples: i64,
        n_starts: i64,
        random_starts: i64,
        start_sigma: f64,
        max_iter: i64,
        ftol: f64,
        noise_prob: f64,
        noise_sigma: f64,
        gripper_index: Option<i64>,
        gripper_flip_prob: f64,
        reset_prob: f64,
        reset_until: i64,
        return_scale: f64,
        normalize_returns: bool,
        seed: i64,
    ) -> PyResult<Self> {
        let (cl, _) = flat("context_low", &context_low, &[None])?;
        let (ch, _) = flat("context_high", &context_high, &[Some(cl.len())])?;
        let (wl, _) = flat("waypoint_low", &waypoint_low, &[None])?;
        let (wh, _) = flat("waypoint_high", &waypoint_high, &[Some(wl.len())])?;
        let t = count("num_waypoints", num_waypoints, 1)?;
        let mut c = BanditConfig::new(cl, ch, wl, wh, t);
        if let Some(e) = episodes_per_waypoint {
            c.episodes_per_waypoint = episodes_arg(&e, t)?;
        }
        c.random_episodes = count("random_episodes", random_episodes, 0)?;
        c.thompson_episodes = count("thompson_episodes", thompson_episodes, 0)?;
        c.noise_episodes = count("noise_episodes", noise_episodes, 0)?;
        c.ensemble.n_members = count("n_members", n_members, 1)?;
        c.ensemble.hidden = hidden
            .iter()
            .map(|&h| count("hidden", h, 1))
            .collect::<PyResult<Vec<_>>>()?;
        c.ensemble.lr = lr as f32;
        c.ensemble.batch_size = count("batch_size", batch_size, 1)?;
        c.train_steps = count("train_steps", train_steps, 0)?;
        c.min_samples = count("min_samples", min_samples, 0)?;
        c.n_starts = count("n_starts", n_starts, 1)?;
        c.random_starts = count("random_starts", random_starts, 0)?;
        c.start_sigma = start_sigma;
        c.maximize.max_iter = count("max_iter", max_iter, 1)?;
        c.maximize.ftol = ftol;
        c.noise_prob = noise_prob;
        c.noise_sigma = noise_sigma;
        c.gripper_index = gripper_index
            .map(|g| count("gripper_index", g, 0))
            .transpose()?;
        c.gripper_flip_prob = gripper_flip_prob;
        c.reset_prob = reset_prob;
        c.reset_until = count("reset_until", reset_until, 0)?;
        c.return_scale = return_scale;
        c.normalize_returns = normalize_returns;
        c.seed = seed_of(seed)?;
        let inner = SequentialBandit::new(c).map_err(to_py)?;
        Ok(Self {
            inner,
            last_phase: Phase::Random,
        })
    }

    /// The trajectory to roll out from `context` (context_dim,): an (k, waypoint_dim)
    /// array, frozen waypoints first. `explore=False` gives the greedy plan (every
    /// waypoint from its ensemble mean) without touching the learning random stream. With
    /// `seed`, the plan's random choices come from that seed and the learner is unchanged
    /// (a sample of the exploring policy, for evaluation).
    #[pyo3(signature = (context, explore=true, seed=None))]
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
        context: ArrayIn<'py>,
        explore: bool,
        seed: Option<i64>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let (cv, _) = flat(
            "context",
            &context,
            &[Some(self.inner.config().context_dim())],
        )?;
        let seed = seed.map(seed_of).transpose()?;
        let inner = &mut self.inner;
        let plan = detached(py, move || match seed {
            Some(s) => inner.plan_seeded(&cv, explore, s),
            None => inner.plan(&cv, explore),
        })?;
        self.last_phase = plan.phase;
        let d = self.inner.config().waypoint_dim();
        array2(py, plan.trajectory, plan.num_waypoints, d)
    }

    /// Records the executed `trajectory` (k, waypoint_dim) with k >= current_waypoint + 1
    /// and its return `ret` for `context`, trains, and advances the schedule.
    fn observe(
        &mut self,
        py: Python<'_>,
        context: ArrayIn<'_>,
        trajectory: ArrayIn<'_>,
        ret: f64,
    ) -> PyResult<()> {
        let (cv, _) = flat(
            "context",
            &context,
            &[Some(self.inner.config().context_dim())],
        )?;
        let (tv, _) = flat(
            "trajectory",
            &trajectory,
            &[None, Some(self.inner.config().waypoint_dim())],
        )?;
        let inner = &mut self.inner;
        detached(py, move || inner.observe(&cv, &tv, ret))
    }

    /// Appends `contexts` (n, context_dim), `trajectories` (n, k, waypoint_dim) and
    /// `returns` (n,) to the current waypoint's dataset, without training.
    fn add_samples(
        &mut self,
        contexts: ArrayIn<'_>,
        trajectories: ArrayIn<'_>,
        returns: ArrayIn<'_>,
    ) -> PyResult<()> {
        let c = self.inner.config().context_dim();
        let d = self.inner.config().waypoint_dim();
        let (rv, _) = flat("returns", &returns, &[None])?;
        let n = rv.len();
        let (cv, _) = flat("contexts", &contexts, &[Some(n), Some(c)])?;
        let (tv, ts) = flat("trajectories", &trajectories, &[Some(n), None, Some(d)])?;
        self.inner.add_samples(&cv, &tv, ts[1], &rv).map_err(to_py)
    }

    /// Each member's predicted return for `(context, trajectory)` under the ensemble of
    /// `waypoint` (default: the current one, or the last once done): an (n_members,) array.
    #[pyo3(signature = (context, trajectory, waypoint=None))]
    fn predict_return<'py>(
        &self,
        py: Python<'py>,
        context: ArrayIn<'py>,
        trajectory: ArrayIn<'py>,
        waypoint: Option<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (cv, _) = flat(
            "context",
            &context,
            &[Some(self.inner.config().context_dim())],
        )?;
        let (tv, _) = flat(
            "trajectory",
            &trajectory,
            &[None, Some(self.inner.config().waypoint_dim())],
        )?;
        let last = self
            .inner
            .current_waypoint()
            .min(self.inner.config().num_waypoints - 1);
        let j = match waypoint {
            None => last,
            Some(w) => count("waypoint", w, 0)?,
        };
        let p = self.inner.predict_return(j, &cv, &tv).map_err(to_py)?;
        Ok(PyArray1::from_vec(py, p))
    }

    /// Restarts the learner's random stream from `seed`; data and models are kept.
    fn reseed(&mut self, seed: i64) -> PyResult<()> {
        self.inner.reseed(seed_of(seed)?);
        Ok(())
    }

    /// Samples in a waypoint's dataset (default: the current one).
    #[pyo3(signature = (waypoint=None))]
    fn dataset_size(&self, waypoint: Option<i64>) -> PyResult<usize> {
        let last = self
            .inner
            .current_waypoint()
            .min(self.inner.config().num_waypoints - 1);
        let j = match waypoint {
            None => last,
            Some(w) => count("waypoint", w, 0)?,
        };
        self.inner.dataset_len(j).map_err(to_py)
    }

    /// 0-based index of the waypoint being learned (num_waypoints once done).
    #[getter]
    fn current_waypoint(&self) -> usize {
        self.inner.current_waypoint()
    }

    #[getter]
    fn episode_in_waypoint(&self) -> usize {
        self.inner.episode_in_waypoint()
    }

    #[getter]
    fn total_episodes(&self) -> u64 {
        self.inner.total_episodes()
    }

    #[getter]
    fn done(&self) -> bool {
        self.inner.done()
    }

    #[getter]
    fn num_waypoints(&self) -> usize {
        self.inner.config().num_waypoints
    }

    #[getter]
    fn context_dim(&self) -> usize {
        self.inner.config().context_dim()
    }

    #[getter]
    fn waypoint_dim(&self) -> usize {
        self.inner.config().waypoint_dim()
    }

    /// How the last plan chose its last waypoint: "random", "thompson", "mean+noise",
    /// "mean" or "done".
    #[getter]
    fn last_phase(&self) -> &'static str {
        self.last_phase.name()
    }

    /// The member sampled by the last plan, if it was a Thompson-sampling plan.
    #[getter]
    fn last_member(&self) -> Option<usize> {
        match self.last_phase {
            Phase::Thompson(k) => Some(k),
            _ => None,
        }
    }

    /// The phase the next exploring plan will use.
    #[getter]
    fn next_phase(&self) -> &'static str {
        self.inner.next_phase().name()
    }

    /// The settings, as a dict of plain Python values.
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.inner.config();
        let d = PyDict::new(py);
        d.set_item("context_low", c.context_low.clone())?;
        d.set_item("context_high", c.context_high.clone())?;
        d.set_item("waypoint_low", c.waypoint_low.clone())?;
        d.set_item("waypoint_high", c.waypoint_high.clone())?;
        d.set_item("num_waypoints", c.num_waypoints)?;
        d.set_item("episodes_per_waypoint", c.episodes_per_waypoint.clone())?;
        d.set_item("random_episodes", c.random_episodes)?;
        d.set_item("thompson_episodes", c.thompson_episodes)?;
        d.set_item("noise_episodes", c.noise_episodes)?;
        d.set_item("n_members", c.ensemble.n_members)?;
        d.set_item("hidden", c.ensemble.hidden.clone())?;
        d.set_item("lr", c.ensemble.lr as f64)?;
        d.set_item("batch_size", c.ensemble.batch_size)?;
        d.set_item("train_steps", c.train_steps)?;
        d.set_item("min_samples", c.min_samples)?;
        d.set_item("n_starts", c.n_starts)?;
        d.set_item("random_starts", c.random_starts)?;
        d.set_item("start_sigma", c.start_sigma)?;
        d.set_item("max_iter", c.maximize.max_iter)?;
        d.set_item("ftol", c.maximize.ftol)?;
        d.set_item("noise_prob", c.noise_prob)?;
        d.set_item("noise_sigma", c.noise_sigma)?;
        d.set_item("gripper_index", c.gripper_index)?;
        d.set_item("gripper_flip_prob", c.gripper_flip_prob)?;
        d.set_item("reset_prob", c.reset_prob)?;
        d.set_item("reset_until", c.reset_until)?;
        d.set_item("return_scale", c.return_scale)?;
        d.set_item("normalize_returns", c.normalize_returns)?;
        d.set_item("seed", c.seed)?;
        Ok(d)
    }

    /// The whole learner as bytes (versioned, checksummed; loading executes nothing).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = self.inner.to_bytes().map_err(to_py)?;
        Ok(PyBytes::new(py, &b))
    }

    /// A learner from bytes written by `to_bytes`; a foreign, truncated, corrupted or
    /// newer-format input raises ValueError.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        let inner = detached(py, || SequentialBandit::from_bytes(data))?;
        Ok(Self {
            inner,
            last_phase: Phase::Random,
        })
    }

    /// Pickle support, through the same byte format.
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let py = slf.py();
        let ctor = slf.get_type().getattr("from_bytes")?;
        let bytes = slf.borrow().to_bytes(py)?;
        Ok((ctor, (bytes,)))
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "SequentialBandit(context_dim={}, waypoint_dim={}, num_waypoints={}, current_waypoint={}, episode_in_waypoint={})",
            c.context_dim(),
            c.waypoint_dim(),
            c.num_waypoints,
            self.inner.current_waypoint(),
            self.inner.episode_in_waypoint()
        )
    }
}

/// Where a vector lives in an observation: `obs[key][start:stop]`, or `obs[start:stop]`
/// for a flat array observation.
#[derive(Debug, Clone)]
struct ObsPart {
    key: Option<String>,
    start: usize,
    stop: usize,
}

impl ObsPart {
    fn read(&self, name: &str, obs: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
        let owned;
        let arr = match &self.key {
            Some(k) => {
                owned = obs.get_item(k).map_err(|_| {
                    let keys = obs
                        .call_method0("keys")
                        .and_then(|k| k.str())
                        .map(|s| s.to_string())
                        .unwrap_or_else(|_| {
                            format!(
                                "an observation of type {}",
                                obs.get_type()
                                    .name()
                                    .map(|n| n.to_string())
                                    .unwrap_or_default()
                            )
                        });
                    PyValueError::new_err(format!(
                        "{name}: the observation has no key '{k}' (it has {keys})"
                    ))
                })?;
                &owned
            }
            None => obs,
        };
        if let Ok(a) = arr.cast::<PyArray1<f64>>() {
            let ro = a.readonly();
            let v = ro
                .as_slice()
                .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
            return self.copy(name, v, out);
        }
        let a: ArrayIn<'_> = arr.extract().map_err(|e| {
            PyTypeError::new_err(format!(
                "{name}: expected a numeric array in the observation, got {} ({e})",
                arr.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })?;
        let v: Vec<f64> = a.as_array().iter().copied().collect();
        self.copy(name, &v, out)
    }

    fn copy(&self, name: &str, v: &[f64], out: &mut [f64]) -> PyResult<()> {
        if self.stop > v.len() {
            let at = self.key.as_ref().map_or_else(
                || "observation".to_string(),
                |k| format!("observation[{k:?}]"),
            );
            return Err(PyValueError::new_err(format!(
                "{name}: slice {}:{} is out of range for the {at} of size {}",
                self.start,
                self.stop,
                v.len()
            )));
        }
        out.copy_from_slice(&v[self.start..self.stop]);
        Ok(())
    }
}

fn obs_part(name: &str, key: Option<String>, slice: (i64, i64), len: usize) -> PyResult<ObsPart> {
    let (a, b) = slice;
    if a < 0 || b - a != len as i64 {
        return Err(PyValueError::new_err(format!("{name}: expected a slice (start, stop) of {len} entries with start >= 0, got ({a}, {b})")));
    }
    Ok(ObsPart {
        key,
        start: a as usize,
        stop: b as usize,
    })
}

/// What `env.step` returns, unpacked.
type StepTuple<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
);
/// An end-effector pose for Python: position and optional quaternion.
type PoseOut<'py> = (Bound<'py, PyArray1<f64>>, Option<Bound<'py, PyArray1<f64>>>);

/// The Python env behind a [`Stepper`]: calls `env.step`, keeps the latest observation.
struct PyStepper<'py, 'a> {
    env: &'a Bound<'py, PyAny>,
    obs: Bound<'py, PyAny>,
    info: Option<Bound<'py, PyAny>>,
    ctl: &'a PyController,
}

impl Stepper for PyStepper<'_, '_> {
    type Error = PyErr;

    fn ee(&mut self) -> PyResult<EeState> {
        self.ctl.ee_state(&self.obs)
    }

    fn step(&mut self, action: &[f64]) -> PyResult<StepOutcome> {
        let py = self.env.py();
        let a: Bound<'_, PyAny> = if self.ctl.f32_actions {
            PyArray1::from_vec(py, action.iter().map(|&v| v as f32).collect::<Vec<f32>>())
                .into_any()
        } else {
            PyArray1::from_slice(py, action).into_any()
        };
        let out = self.env.call_method1("step", (a,))?;
        let (obs, reward, terminated, truncated, info): StepTuple<'_> =
            out.extract().map_err(|_| {
                PyTypeError::new_err(
                    "env.step must return (obs, reward, terminated, truncated, info)",
                )
            })?;
        let reward: f64 = reward
            .extract()
            .map_err(|_| PyTypeError::new_err("env.step returned a reward that is not a number"))?;
        let success = match &self.ctl.success_key {
            Some(k) => match info.get_item(k) {
                Ok(v) => v.is_truthy()?,
                Err(_) => false,
            },
            None => false,
        };
        let terminated = terminated.is_truthy()?;
        let truncated = truncated.is_truthy()?;
        self.obs = obs;
        self.info = Some(info);
        Ok(StepOutcome {
            reward,
            terminated,
            truncated,
            success,
        })
    }
}

/// Drives a Python env towards waypoints: the controller and segment loop of the
/// waypoint wrapper, run in Rust. Built by `waypoint_rl.envs.WaypointEnv` from a robot
/// interface; see `waypoint_rl/robots/`.
#[pyclass(name = "WaypointController", module = "waypoint_rl._core")]
struct PyController {
    rollout: Rollout,
    ee_pos: ObsPart,
    ee_quat: Option<ObsPart>,
    quat_xyzw: bool,
    success_key: Option<String>,
    f32_actions: bool,
}

impl PyController {
    fn ee_state(&self, obs: &Bound<'_, PyAny>) -> PyResult<EeState> {
        let mut pos = [0.0; 3];
        self.ee_pos.read("ee_pos", obs, &mut pos)?;
        let quat = match &self.ee_quat {
            Some(part) => {
                let mut q = [0.0; 4];
                part.read("ee_quat", obs, &mut q)?;
                Some(if self.quat_xyzw {
                    [q[3], q[0], q[1], q[2]]
                } else {
                    q
                })
            }
            None => None,
        };
        if pos
            .iter()
            .chain(quat.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(PyValueError::new_err(format!(
                "observation: the end-effector pose is not finite ({pos:?}, {quat:?})"
            )));
        }
        Ok(EeState { pos, quat })
    }
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (
        *, action_low, action_high, pos_index, pos_scale, rot_index=None, rot_scale=1.0, gripper_index=None,
        gripper_open=-1.0, gripper_close=1.0, absolute=false,
        ee_pos=(0, 3), ee_key=None, ee_quat=None, ee_quat_key=None, quat_order="wxyz",
        steps_per_waypoint=50, grip_steps=10, open_steps=10, tolerance=None, rot_tolerance=0.05,
        kp=1.0, kp_rot=1.0, relative_to_start=false, orientation=false, gripper=true,
        track_while_gripping=false, success_key=Some("success".to_string()), float32_actions=true
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        action_low: ArrayIn<'_>,
        action_high: ArrayIn<'_>,
        pos_index: i64,
        pos_scale: f64,
        rot_index: Option<i64>,
        rot_scale: f64,
        gripper_index: Option<i64>,
        gripper_open: f64,
        gripper_close: f64,
        absolute: bool,
        ee_pos: (i64, i64),
        ee_key: Option<String>,
        ee_quat: Option<(i64, i64)>,
        ee_quat_key: Option<String>,
        quat_order: &str,
        steps_per_waypoint: i64,
        grip_steps: i64,
        open_steps: i64,
        tolerance: Option<f64>,
        rot_tolerance: f64,
        kp: f64,
        kp_rot: f64,
        relative_to_start: bool,
        orientation: bool,
        gripper: bool,
        track_while_gripping: bool,
        success_key: Option<String>,
        float32_actions: bool,
    ) -> PyResult<Self> {
        let (lo, _) = flat("action_low", &action_low, &[None])?;
        let (hi, _) = flat("action_high", &action_high, &[Some(lo.len())])?;
        let layout = ActionLayout {
            action_dim: lo.len(),
            pos_index: count("pos_index", pos_index, 0)?,
            rot_index: rot_index.map(|r| count("rot_index", r, 0)).transpose()?,
            gripper_index: gripper_index
                .map(|g| count("gripper_index", g, 0))
                .transpose()?,
            absolute,
            pos_scale,
            rot_scale,
            action_low: lo,
            action_high: hi,
            gripper_open,
            gripper_close,
        };
        let cfg = RolloutConfig {
            steps_per_waypoint: count("steps_per_waypoint", steps_per_waypoint, 1)?,
            grip_steps: count("grip_steps", grip_steps, 0)?,
            open_steps: count("open_steps", open_steps, 0)?,
            tolerance,
            rot_tolerance,
            gains: Gains { kp, kp_rot },
            relative_to_start,
            orientation,
            gripper,
            track_while_gripping,
        };
        let quat_xyzw = match quat_order {
            "wxyz" => false,
            "xyzw" => true,
            other => {
                return Err(PyValueError::new_err(format!(
                    "quat_order: expected 'wxyz' or 'xyzw', got {other:?}"
                )))
            }
        };
        if orientation && ee_quat.is_none() {
            return Err(PyValueError::new_err("ee_quat: orientation waypoints need the end-effector quaternion's place in the observation"));
        }
        Ok(Self {
            rollout: Rollout::new(cfg, layout).map_err(to_py)?,
            ee_pos: obs_part("ee_pos", ee_key, ee_pos, 3)?,
            ee_quat: ee_quat
                .map(|q| obs_part("ee_quat", ee_quat_key, q, 4))
                .transpose()?,
            quat_xyzw,
            success_key,
            f32_actions: float32_actions,
        })
    }

    /// Entries of one waypoint vector: position (3), rotation vector (3, if orientation),
    /// gripper command (1, if gripper).
    #[getter]
    fn waypoint_dim(&self) -> usize {
        self.rollout.config().waypoint_dim()
    }

    #[getter]
    fn steps_per_waypoint(&self) -> usize {
        self.rollout.config().steps_per_waypoint
    }

    /// Low-level steps since the last reset.
    #[getter]
    fn episode_steps(&self) -> usize {
        self.rollout.episode_steps()
    }

    /// The end-effector position (3,) and quaternion (4,, w x y z, or None) in `obs`.
    fn end_effector<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<PoseOut<'py>> {
        let ee = self.ee_state(obs)?;
        Ok((
            PyArray1::from_slice(py, &ee.pos),
            ee.quat.map(|q| PyArray1::from_slice(py, &q)),
        ))
    }

    /// Starts an episode from its first observation.
    fn reset(&mut self, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        let ee = self.ee_state(obs)?;
        self.rollout.reset(ee);
        Ok(())
    }

    /// Executes one waypoint (waypoint_dim,) in workspace coordinates on `env` from `obs`.
    /// Returns (obs, reward, terminated, truncated, info, steps, success, pos_error,
    /// rot_error); `info` is the last low-level step's (None if no step was taken).
    #[allow(clippy::type_complexity)]
    fn execute<'py>(
        &mut self,
        env: &Bound<'py, PyAny>,
        obs: Bound<'py, PyAny>,
        waypoint: ArrayIn<'py>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        f64,
        bool,
        bool,
        Option<Bound<'py, PyAny>>,
        usize,
        bool,
        f64,
        f64,
    )> {
        let d = self.rollout.config().waypoint_dim();
        let (w, _) = flat("waypoint", &waypoint, &[Some(d)])?;
        let target = self.rollout.target(&w).map_err(to_py)?;
        let mut rollout = self.rollout.clone();
        let mut stepper = PyStepper {
            env,
            obs,
            info: None,
            ctl: self,
        };
        let res = rollout.run(&mut stepper, &target)?;
        let (obs, info) = (stepper.obs, stepper.info);
        self.rollout = rollout;
        Ok((
            obs,
            res.reward,
            res.terminated,
            res.truncated,
            info,
            res.steps,
            res.success,
            res.pos_error,
            res.rot_error,
        ))
    }
}

/// The byte-format version `SequentialBandit.to_bytes` writes.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnsemble>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PyBandit>()?;
    m.add("FORMAT_VERSION", bandit::FORMAT_VERSION)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
