"""Type stubs of the Rust extension `waypoint_rl._core` (kept in step with rust/lib.rs)."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]

FORMAT_VERSION: int
__version__: str

class Ensemble:
    """N MLP reward models trained together (Adam, MSE), LeakyReLU, Xavier init."""

    def __init__(
        self,
        input_dim: int,
        *,
        n_members: int = 10,
        hidden: Sequence[int] = (128, 128),
        lr: float = 1e-3,
        batch_size: int = 30,
        leaky_slope: float = 0.01,
        seed: int = 0,
    ) -> None: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def n_members(self) -> int: ...
    @property
    def train_steps(self) -> int: ...
    def train(self, x: ArrayLike, y: ArrayLike, steps: int = 100) -> float:
        """Train every member `steps` Adam steps on its own minibatches; returns the loss."""
    def predict(self, x: ArrayLike, member: int | None = None) -> FloatArray:
        """(n,) predictions of one member, or of the mean when `member` is None."""
    def predict_members(self, x: ArrayLike) -> FloatArray:
        """(n_members, n) predictions of every member."""
    def value_and_gradient(
        self, x: ArrayLike, member: int | None = None
    ) -> tuple[float, FloatArray]:
        """Value at one input (input_dim,) and its analytic gradient."""
    def reset_member(self, member: int) -> None:
        """Re-initialise one member: fresh weights and Adam state."""

class WaypointController:
    """The controller and segment loop of the waypoint wrapper (see waypoint_rl.envs)."""

    def __init__(
        self,
        *,
        action_low: ArrayLike,
        action_high: ArrayLike,
        pos_index: int,
        pos_scale: float,
        rot_index: int | None = None,
        rot_scale: float = 1.0,
        gripper_index: int | None = None,
        gripper_open: float = -1.0,
        gripper_close: float = 1.0,
        absolute: bool = False,
        ee_pos: tuple[int, int] = (0, 3),
        ee_key: str | None = None,
        ee_quat: tuple[int, int] | None = None,
        ee_quat_key: str | None = None,
        quat_order: str = "wxyz",
        steps_per_waypoint: int = 50,
        grip_steps: int = 10,
        open_steps: int = 10,
        tolerance: float | None = None,
        rot_tolerance: float = 0.05,
        kp: float = 1.0,
        kp_rot: float = 1.0,
        relative_to_start: bool = False,
        orientation: bool = False,
        gripper: bool = True,
        track_while_gripping: bool = False,
        success_key: str | None = "success",
        float32_actions: bool = True,
    ) -> None: ...
    @property
    def waypoint_dim(self) -> int: ...
    @property
    def steps_per_waypoint(self) -> int: ...
    @property
    def episode_steps(self) -> int: ...
    def end_effector(self, obs: Any) -> tuple[FloatArray, FloatArray | None]:
        """End-effector position (3,) and quaternion (4,, w x y z) or None."""
    def reset(self, obs: Any) -> None:
        """Start an episode from its first observation."""
    def execute(
        self, env: Any, obs: Any, waypoint: ArrayLike
    ) -> tuple[Any, float, bool, bool, dict[str, Any] | None, int, bool, float, float]:
        """Execute one waypoint: (obs, reward, terminated, truncated, info, steps, success,
        pos_error, rot_error)."""

class SequentialBandit:
    """The sequential waypoint bandit of the paper (Algorithm 1)."""

    def __init__(
        self,
        context_low: ArrayLike,
        context_high: ArrayLike,
        waypoint_low: ArrayLike,
        waypoint_high: ArrayLike,
        *,
        num_waypoints: int = 2,
        episodes_per_waypoint: int | Sequence[int] | None = None,
        random_episodes: int = 75,
        thompson_episodes: int = 100,
        noise_episodes: int = 175,
        n_members: int = 10,
        hidden: Sequence[int] = (128, 128),
        lr: float = 1e-3,
        batch_size: int = 30,
        train_steps: int = 100,
        min_samples: int = 30,
        n_starts: int = 5,
        random_starts: int = 0,
        start_sigma: float = 0.2,
        max_iter: int = 100,
        ftol: float = 1e-6,
        noise_prob: float = 0.5,
        noise_sigma: float = 0.1,
        gripper_index: int | None = None,
        gripper_flip_prob: float = 0.5,
        reset_prob: float = 0.05,
        reset_until: int = 100,
        return_scale: float = 1.0,
        normalize_returns: bool = True,
        seed: int = 0,
    ) -> None: ...
    def plan(self, context: ArrayLike, explore: bool = True, seed: int | None = None) -> FloatArray:
        """(k, waypoint_dim) trajectory for `context`; frozen waypoints first. With `seed`,
        the plan's random choices come from it and the learner is left unchanged."""
    def reseed(self, seed: int) -> None:
        """Restart the learner's random stream from `seed` (data and models are kept)."""
    def observe(self, context: ArrayLike, trajectory: ArrayLike, ret: float) -> None:
        """Record an executed trajectory and its return; train; advance the schedule."""
    def add_samples(self, contexts: ArrayLike, trajectories: ArrayLike, returns: ArrayLike) -> None:
        """Append (n, c) contexts, (n, k, d) trajectories, (n,) returns without training."""
    def predict_return(
        self, context: ArrayLike, trajectory: ArrayLike, waypoint: int | None = None
    ) -> FloatArray:
        """(n_members,) predicted returns under one waypoint's ensemble."""
    def dataset_size(self, waypoint: int | None = None) -> int: ...
    @property
    def current_waypoint(self) -> int: ...
    @property
    def episode_in_waypoint(self) -> int: ...
    @property
    def total_episodes(self) -> int: ...
    @property
    def done(self) -> bool: ...
    @property
    def num_waypoints(self) -> int: ...
    @property
    def context_dim(self) -> int: ...
    @property
    def waypoint_dim(self) -> int: ...
    @property
    def last_phase(self) -> str: ...
    @property
    def last_member(self) -> int | None: ...
    @property
    def next_phase(self) -> str: ...
    def config(self) -> dict[str, Any]: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(data: bytes) -> SequentialBandit: ...
    def __reduce__(self) -> tuple[Any, tuple[bytes]]: ...
