"""Type stubs of the Rust extension `waypoint_rl._core` (kept in step with rust/py/)."""

from typing import Any

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]

#: Version of the byte format `SequentialBandit.to_bytes` writes.
STATE_FORMAT_VERSION: int
#: Ensemble.train(kernel="auto") uses the fused kernel up to this many entries per weight matrix.
FUSED_MAX_WEIGHTS: int
__version__: str

def read_obs_part(
    obs: Any, start: int, stop: int, key: str | None = None, name: str = "observation"
) -> FloatArray:
    """``np.asarray(obs[key], dtype=np.float64).reshape(-1)[start:stop]`` (``obs`` itself
    when `key` is None), a copy; a missing key or a slice past the end raises ValueError
    naming `name`."""

def sgemm_gflops(n: int = 1024, seconds: float = 1.0, kernel: str = "fused") -> float:
    """GFLOP/s of an n x n float32 matrix product on one core, the best repetition over at
    least `seconds`: through the fused kernel (`kernel="fused"`) or "reference"
    (matrixmultiply)."""

def kernel_variant() -> str:
    """The vector unit the fused kernel runs on: "avx512f", "avx2+fma", "avx" or scalar."""

class Ensemble:
    """N MLP reward models trained together (Adam, MSE), LeakyReLU, Xavier init."""

    def __init__(self, input_dim: int, *, seed: int = 0, **settings: Any) -> None:
        """`settings`: n_members, hidden, lr, batch_size, leaky_slope, beta1, beta2, eps,
        prior_scale, each defaulting to its value in `Ensemble.default_settings()`."""
    @staticmethod
    def default_settings() -> dict[str, Any]:
        """The settings and their defaults (the authors')."""
    @property
    def input_dim(self) -> int: ...
    @property
    def n_members(self) -> int: ...
    @property
    def train_steps(self) -> int: ...
    def train(self, x: ArrayLike, y: ArrayLike, steps: int = 100, *, kernel: str = "auto") -> float:
        """Train every member `steps` Adam steps on its own minibatches; returns the loss.
        `kernel`: "fused" (the engine's micro-kernel), "reference" (matrixmultiply) or
        "auto" (default: "fused" unless a weight matrix holds more than 512 x 512
        entries, then "reference"); the same numbers, only the speed differs."""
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
    """The controller and segment loop of the waypoint wrapper (see waypoint_rl.envs); built
    by WaypointEnv, which passes every argument."""

    def __init__(
        self,
        *,
        action_low: ArrayLike,
        action_high: ArrayLike,
        pos_index: int,
        pos_scale: float,
        rot_index: int | None,
        rot_scale: float,
        gripper_index: int | None,
        gripper_open: float,
        gripper_close: float,
        absolute: bool,
        ee_pos: tuple[int, int],
        ee_key: str | None,
        ee_quat: tuple[int, int] | None,
        ee_quat_key: str | None,
        quat_order: str,
        steps_per_waypoint: int,
        grip_steps: int,
        open_steps: int,
        tolerance: float | None,
        rot_tolerance: float,
        kp: float,
        kp_rot: float,
        relative_to_start: bool,
        orientation: bool,
        gripper: bool,
        track_while_gripping: bool,
        success_key: str | None,
        float32_actions: bool,
    ) -> None: ...
    @property
    def waypoint_dim(self) -> int: ...
    @property
    def steps_per_waypoint(self) -> int: ...
    @property
    def episode_steps(self) -> int: ...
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
        method: str = "default",
        **settings: Any,
    ) -> None:
        """A fresh learner for the context and waypoint bounds. `method`: "default" (this
        package's learner) or "paper" (Algorithm 1 with the authors' schedule). `settings`:
        keyword arguments named and defaulting as in `default_settings(method)` (each
        documented in rust/bandit/config.rs, `Settings`); `episodes_per_waypoint` may also
        be a list of one count per waypoint. A bad value raises ValueError or TypeError
        naming the setting; an unknown one raises TypeError."""
    @staticmethod
    def default_settings(method: str = "default") -> dict[str, Any]:
        """Every setting the constructor takes besides the bounds and the method, with its
        default under `method`, as plain Python values."""
    @staticmethod
    def methods() -> list[str]:
        """The names `method` may take."""
    def plan(self, context: ArrayLike, explore: bool = True, seed: int | None = None) -> FloatArray:
        """(k, waypoint_dim) trajectory for `context`; frozen waypoints first. With `seed`,
        the plan's random choices come from it and the learner is left unchanged."""
    def reseed(self, seed: int) -> None:
        """Restart the learner's random stream from `seed` (data and models are kept)."""
    def observe(self, context: ArrayLike, trajectory: ArrayLike, ret: float | ArrayLike) -> None:
        """Record an executed trajectory and its return (a number, or each executed
        segment's return in order: needed by `learn_on_prefix` while a waypoint before the
        last is learned); train; advance the schedule."""
    def add_samples(self, contexts: ArrayLike, trajectories: ArrayLike, returns: ArrayLike) -> None:
        """Append (n, c) contexts, (n, k, d) trajectories, (n,) returns (or (n, s) segment
        returns) without training."""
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
    def config(self) -> dict[str, Any]:
        """The bounds and the settings (`episodes_per_waypoint` one count per waypoint)."""
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(data: bytes) -> SequentialBandit: ...
    def __reduce__(self) -> tuple[Any, tuple[bytes]]: ...
