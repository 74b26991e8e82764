//! `waypoint_rl._core`: the engine (reward-model ensembles, the box maximiser, the
//! sequential bandit of Algorithm 1, the waypoint controller and rollout loop) and, in
//! [`py`], its Python bindings.

// Index loops over several parallel buffers read more clearly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod bandit;
pub mod controller;
pub mod ensemble;
pub mod error;
pub mod interrupt;
pub mod kernel;
pub mod limits;
pub mod maximize;
pub mod py;
pub mod rollout;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<py::ensemble::PyEnsemble>()?;
    m.add_class::<py::controller::PyController>()?;
    m.add_class::<py::bandit::PyBandit>()?;
    m.add_function(wrap_pyfunction!(py::obs::read_obs_part, m)?)?;
    m.add_function(wrap_pyfunction!(py::ensemble::sgemm_gflops, m)?)?;
    m.add_function(wrap_pyfunction!(py::ensemble::kernel_variant, m)?)?;
    // The version of the byte format `SequentialBandit.to_bytes` writes.
    m.add("STATE_FORMAT_VERSION", bandit::STATE_FORMAT_VERSION)?;
    m.add("FUSED_MAX_WEIGHTS", ensemble::FUSED_MAX_WEIGHTS)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
