//! `waypoint_rl._core.WaypointController`: the controller and segment loop of the waypoint
//! wrapper, stepping a Python env.

use numpy::PyArray1;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use super::convert::{count, flat, guarded, to_py, ArrayIn};
use super::obs::ObsPart;
use crate::controller::{ActionLayout, EeState, Gains};
use crate::rollout::{Rollout, RolloutConfig, StepOutcome, Stepper};

/// What `env.step` returns, unpacked.
type StepTuple<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
);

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
pub struct PyController {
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
        self.ee_pos.read_into("ee_pos", obs, &mut pos)?;
        let quat = match &self.ee_quat {
            Some(part) => {
                let mut q = [0.0; 4];
                part.read_into("ee_quat", obs, &mut q)?;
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
    // Every argument is required: their defaults live where they are settings (the robot
    // interface, `waypoint_rl.config.WaypointConfig`), and `WaypointEnv` passes them all.
    #[pyo3(signature = (
        *, action_low, action_high, pos_index, pos_scale, rot_index, rot_scale, gripper_index,
        gripper_open, gripper_close, absolute, ee_pos, ee_key, ee_quat, ee_quat_key, quat_order,
        steps_per_waypoint, grip_steps, open_steps, tolerance, rot_tolerance, kp, kp_rot,
        relative_to_start, orientation, gripper, track_while_gripping, success_key,
        float32_actions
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
        guarded(|| {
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
                ee_pos: ObsPart::new("ee_pos", ee_key, ee_pos, 3)?,
                ee_quat: ee_quat
                    .map(|q| ObsPart::new("ee_quat", ee_quat_key, q, 4))
                    .transpose()?,
                quat_xyzw,
                success_key,
                f32_actions: float32_actions,
            })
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

    /// Starts an episode from its first observation.
    fn reset(&mut self, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        guarded(|| {
            let ee = self.ee_state(obs)?;
            self.rollout.reset(ee);
            Ok(())
        })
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
        guarded(|| {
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
        })
    }
}
