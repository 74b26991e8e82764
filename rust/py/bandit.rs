//! `waypoint_rl._core.SequentialBandit`: the learner of Algorithm 1.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use super::convert::{
    array2, at_most_entries, count, detached, flat, flat_rows, from_kwargs_over, guarded,
    interruptible, seed_of, to_dict, to_py, total_or_segments, ArrayIn,
};
use crate::bandit::{BanditConfig, Bounds, Phase, SequentialBandit, Settings, METHODS};
use crate::limits;

/// The sequential waypoint bandit of the paper (Algorithm 1): plan a trajectory of
/// waypoints from a context, observe its return, learn one waypoint at a time. Built from
/// the context and waypoint bounds and keyword settings (see `default_settings()`).
#[pyclass(name = "SequentialBandit", module = "waypoint_rl._core")]
pub struct PyBandit {
    inner: SequentialBandit,
}

#[pymethods]
impl PyBandit {
    /// A fresh learner for the given bounds; `settings` are keyword arguments named as in
    /// `default_settings(method)`, each defaulting to its value there. `method`: "default"
    /// (this package's learner) or "paper" (Algorithm 1 with the authors' schedule).
    #[new]
    #[pyo3(signature = (context_low, context_high, waypoint_low, waypoint_high, *, method="default", **settings))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        context_low: ArrayIn<'_>,
        context_high: ArrayIn<'_>,
        waypoint_low: ArrayIn<'_>,
        waypoint_high: ArrayIn<'_>,
        method: &str,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guarded(|| {
            for (name, a, max) in [
                ("context_low", &context_low, limits::MAX_CONTEXT_DIM),
                ("context_high", &context_high, limits::MAX_CONTEXT_DIM),
                ("waypoint_low", &waypoint_low, limits::MAX_WAYPOINT_DIM),
                ("waypoint_high", &waypoint_high, limits::MAX_WAYPOINT_DIM),
            ] {
                at_most_entries(name, a, max)?;
            }
            let (cl, _) = flat("context_low", &context_low, &[None])?;
            let (ch, _) = flat("context_high", &context_high, &[Some(cl.len())])?;
            let (wl, _) = flat("waypoint_low", &waypoint_low, &[None])?;
            let (wh, _) = flat("waypoint_high", &waypoint_high, &[Some(wl.len())])?;
            let bounds = Bounds {
                context_low: cl,
                context_high: ch,
                waypoint_low: wl,
                waypoint_high: wh,
            };
            let base = Settings::for_method(method).map_err(to_py)?;
            let settings: Settings = from_kwargs_over(py, settings, &base)?;
            let config = BanditConfig::from_settings(bounds, settings);
            let inner = SequentialBandit::new(config).map_err(to_py)?;
            Ok(Self { inner })
        })
    }

    /// The settings and their defaults under `method` ("default" or "paper"), as a dict of
    /// plain Python values: every keyword argument the constructor takes besides the bounds
    /// and the method.
    #[staticmethod]
    #[pyo3(signature = (method="default"))]
    fn default_settings<'py>(py: Python<'py>, method: &str) -> PyResult<Bound<'py, PyDict>> {
        to_dict(py, &Settings::for_method(method).map_err(to_py)?)
    }

    /// The methods `method` may name.
    #[staticmethod]
    fn methods() -> Vec<&'static str> {
        METHODS.to_vec()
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
        let plan = interruptible(py, move |it| {
            inner.plan_interruptible(&cv, explore, seed, it)
        })?;
        let d = self.inner.config().waypoint_dim();
        array2(py, plan.trajectory, plan.num_waypoints, d)
    }

    /// Plans for a batch of episodes (a vector env's round), one per row of `contexts`
    /// (k, context_dim): a list of k `(trajectory, phase, member)` tuples, each trajectory
    /// an (rows, waypoint_dim) array as `plan` returns it, `phase` its name and `member` the
    /// sampled member of a Thompson-sampling plan (else None). Exploring, plan j is the
    /// plan of the episode j after the next one (batch Thompson sampling: each its own
    /// member), and k may not exceed the episodes left of the current waypoint; k = 1 is
    /// exactly `plan(context, explore)`. The plans run in parallel, without the GIL.
    #[pyo3(signature = (contexts, explore=true))]
    #[allow(clippy::type_complexity)]
    fn plan_batch<'py>(
        &mut self,
        py: Python<'py>,
        contexts: ArrayIn<'py>,
        explore: bool,
    ) -> PyResult<
        Vec<(
            Bound<'py, numpy::PyArray2<f64>>,
            &'static str,
            Option<usize>,
        )>,
    > {
        let c = self.inner.config().context_dim();
        let (cv, shape) = flat("contexts", &contexts, &[None, Some(c)])?;
        let k = shape[0];
        let inner = &mut self.inner;
        let plans = interruptible(py, move |it| {
            inner.plan_batch_interruptible(&cv, k, explore, it)
        })?;
        let d = self.inner.config().waypoint_dim();
        plans
            .into_iter()
            .map(|p| {
                let member = match p.phase {
                    Phase::Thompson(m) => Some(m),
                    _ => None,
                };
                Ok((
                    array2(py, p.trajectory, p.num_waypoints, d)?,
                    p.phase.name(),
                    member,
                ))
            })
            .collect()
    }

    /// Records a batch of executed episodes — `contexts` (k, context_dim), `trajectories`
    /// (k, rows, waypoint_dim) with rows >= current_waypoint + 1, `returns` (k,), or (k, s)
    /// for each episode's segment returns (zeros past the segments it executed) — then
    /// trains once, with the Adam steps of k single observations, and advances the schedule
    /// by k. k = 1 is exactly `observe`. Everything is checked first; a failed or
    /// interrupted call leaves the learner as it was.
    fn observe_batch(
        &mut self,
        py: Python<'_>,
        contexts: ArrayIn<'_>,
        trajectories: ArrayIn<'_>,
        returns: ArrayIn<'_>,
    ) -> PyResult<()> {
        let c = self.inner.config().context_dim();
        let d = self.inner.config().waypoint_dim();
        let (rv, k, segments) = flat_rows("returns", &returns)?;
        let (cv, _) = flat("contexts", &contexts, &[Some(k), Some(c)])?;
        let (tv, _) = flat("trajectories", &trajectories, &[Some(k), None, Some(d)])?;
        let inner = &mut self.inner;
        interruptible(py, move |it| {
            inner.observe_batch_returns(&cv, &tv, &rv, segments, it)
        })
    }

    /// Records the executed `trajectory` (k, waypoint_dim) with k >= current_waypoint + 1
    /// and its return `ret` for `context` — a number, or the return of each executed
    /// segment in order (which `learn_on_prefix` needs while a waypoint before the last is
    /// learned) — trains, and advances the schedule.
    fn observe(
        &mut self,
        py: Python<'_>,
        context: ArrayIn<'_>,
        trajectory: ArrayIn<'_>,
        ret: ArrayIn<'_>,
    ) -> PyResult<()> {
        let ret = total_or_segments("ret", &ret)?;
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
        interruptible(py, move |it| {
            inner.observe_returns(&cv, &tv, ret.as_returns(), it)
        })
    }

    /// Appends `contexts` (n, context_dim), `trajectories` (n, k, waypoint_dim) and
    /// `returns` (n,), or (n, s) for each sample's segment returns, to the current
    /// waypoint's dataset, without training.
    fn add_samples(
        &mut self,
        contexts: ArrayIn<'_>,
        trajectories: ArrayIn<'_>,
        returns: ArrayIn<'_>,
    ) -> PyResult<()> {
        guarded(|| {
            let c = self.inner.config().context_dim();
            let d = self.inner.config().waypoint_dim();
            let (rv, n, segments) = flat_rows("returns", &returns)?;
            let (cv, _) = flat("contexts", &contexts, &[Some(n), Some(c)])?;
            let (tv, ts) = flat("trajectories", &trajectories, &[Some(n), None, Some(d)])?;
            self.inner
                .add_samples_returns(&cv, &tv, ts[1], &rv, segments)
                .map_err(to_py)
        })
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
        guarded(|| {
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
        })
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
        self.inner.last_phase().name()
    }

    /// The member sampled by the last plan, if it was a Thompson-sampling plan.
    #[getter]
    fn last_member(&self) -> Option<usize> {
        match self.inner.last_phase() {
            Phase::Thompson(k) => Some(k),
            _ => None,
        }
    }

    /// The phase the next exploring plan will use.
    #[getter]
    fn next_phase(&self) -> &'static str {
        self.inner.next_phase().name()
    }

    /// The bounds and the settings, as a dict of plain Python values (the settings as in
    /// `default_settings()`, with `episodes_per_waypoint` one count per waypoint and `lr`
    /// the float32 rate the networks use).
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| {
            let c = self.inner.config();
            let d = to_dict(py, &c.bounds())?;
            d.update(to_dict(py, &c.settings())?.as_mapping())?;
            Ok(d)
        })
    }

    /// The whole learner as bytes (versioned, checksummed; loading executes nothing).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let inner = &self.inner;
        let b = detached(py, || inner.to_bytes())?;
        Ok(PyBytes::new(py, &b))
    }

    /// A learner from bytes written by `to_bytes`; a foreign, truncated, corrupted or
    /// newer-format input raises ValueError.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        let inner = detached(py, || SequentialBandit::from_bytes(data))?;
        Ok(Self { inner })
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
