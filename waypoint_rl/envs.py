"""Gymnasium views of a manipulation env as waypoints.

:class:`WaypointEnv` — one ``step`` is one waypoint, an episode is ``num_waypoints`` of
them; :class:`BanditEnv` — the sequential-bandit view: ``reset`` gives the context, one
``step`` executes a whole trajectory of waypoints and returns its return.

Actions are waypoints normalised to ``[-1, 1]`` per entry, so SB3 algorithms work
unmodified; entry ``i`` maps linearly onto the robot's waypoint box::

    waypoint[i] = low[i] + (action[i] + 1) / 2 * (high[i] - low[i])

(``env.waypoint_low`` / ``env.waypoint_high``; ``env.to_waypoint`` / ``env.to_action``
convert). Out-of-range actions are clipped to ``[-1, 1]``, as Gymnasium's ``ClipAction``
would; non-finite ones raise ``ValueError``. The low-level control loop runs in Rust
(``waypoint_rl._core.WaypointController``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

from waypoint_rl._core import WaypointController
from waypoint_rl.config import WaypointConfig, check_bonus, real_array
from waypoint_rl.robots import RobotInterface, reset_env, robot_for


def check_reset_args(seed: Any, options: Any) -> None:
    """``reset``'s arguments as Gymnasium defines them: ``seed`` None or an integer >= 0,
    ``options`` None or a dict. (Gymnasium's own check takes ``1.5`` and ``True`` as seeds;
    a string as options would be ignored or fail deep inside.)"""
    if seed is not None and (
        isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"seed: expected None or an integer >= 0, got {seed!r}")
    if options is not None and not isinstance(options, Mapping):
        raise TypeError(f"options: expected None or a dict, got {type(options).__name__}")


def check_render_mode(env: gym.Env) -> None:
    """Refuses a ``render_mode`` the env does not list in ``metadata["render_modes"]``
    (Meta-World, for one, accepts any string and fails only when rendering)."""
    mode = getattr(env, "render_mode", None)
    modes = list((getattr(env, "metadata", None) or {}).get("render_modes") or [])
    if mode is not None and modes and mode not in modes:
        raise ValueError(f"render_mode: expected one of {modes} or None, got {mode!r}")


class FirstSuccess:
    """Success within an episode, latched: ``reward(r, success)`` adds ``bonus`` to ``r`` at
    the first success of the episode (and only then); ``seen`` says whether it has come.
    The one rule of the success bonus, for waypoint segments and low-level steps alike."""

    def __init__(self, bonus: float) -> None:
        self.bonus = check_bonus("success_bonus", bonus)
        self.seen = False

    def reset(self) -> None:
        self.seen = False

    def reward(self, reward: float, success: bool) -> float:
        if success and not self.seen:
            reward = float(reward) + self.bonus
        self.seen = self.seen or bool(success)
        return float(reward)


class SuccessBonus(gym.Wrapper, RecordConstructorArgs):
    """Adds ``bonus`` to the reward of the first step at which ``info[success_key]`` is true,
    once per episode, and makes ``info["success"]`` sticky ("succeeded at any step so far",
    as :class:`WaypointEnv` reports it); the step's own flag stays in
    ``info["step_success"]``. The low-level counterpart of ``WaypointEnv(success_bonus=…)``.

    Example:
        >>> from waypoint_rl.robots.metaworld import make_env
        >>> env = SuccessBonus(make_env("reach-v3", seed=0), bonus=100.0)
    """

    def __init__(self, env: gym.Env, bonus: float, success_key: str = "success") -> None:
        RecordConstructorArgs.__init__(self, bonus=bonus, success_key=success_key)
        super().__init__(env)
        self._success = FirstSuccess(bonus)
        self.bonus = self._success.bonus
        self.success_key = success_key

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._success.reset()
        info = dict(info)
        info["success"] = False
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        now = bool(info.get(self.success_key, False))
        reward = self._success.reward(reward, now)
        info["step_success"] = now
        info["success"] = self._success.seen
        return obs, reward, terminated, truncated, info


class WaypointEnv(gym.Wrapper, RecordConstructorArgs):
    """A manipulation env whose actions are waypoints.

    ``WaypointEnv(env, robot=None, config=None, *, robot_overrides=None, **settings)``: the
    settings are the fields of :class:`~waypoint_rl.config.WaypointConfig` (their defaults
    and checks live there), given as a ``config`` or as keyword arguments (with a ``config``,
    keyword arguments change it); ``robot`` defaults to the suite's interface
    (:func:`~waypoint_rl.robots.robot_for`), ``robot_overrides`` replaces some of its fields.

    Each ``step(action)`` drives the arm towards one waypoint for ``steps_per_waypoint``
    low-level steps (proportional control; gripper held open for the first ``open_steps``
    steps of an episode; in the last ``grip_steps`` of each segment the arm holds still while
    the gripper executes the waypoint's command) and returns the observation after it, the
    summed low-level reward of the segment, and an ``info`` with ``context``, ``success``
    (at any low-level step so far), ``low_level_steps`` (this segment),
    ``total_low_level_steps``, ``segment_return``, ``trajectory_return``,
    ``waypoint_index``, ``waypoint`` (workspace coordinates) and ``tracking_error`` (metres),
    on top of the inner env's last ``info``.

    ``success_bonus`` (default 0: the env's own reward, as in the paper) is added once to the
    reward of the segment in which the task first succeeds. Dense rewards of many tasks
    (Meta-World's among them) do not rank trajectories by success — a trajectory that hovers
    near the goal can out-earn one that completes it — and the authors changed rewards of
    their robosuite tasks for the same reason; a bonus of a few segments' worth of the
    maximal reward makes the summed return rank successful trajectories first.

    ``anchors`` (default None: every waypoint in the workspace box, as in the paper) gives
    waypoints in object frames: one name of ``robot.anchors`` (or None) per waypoint, e.g.
    ``("object", "goal")`` for Meta-World push — a waypoint's position is then the anchor's
    position at reset plus an offset in ``±anchor_box`` metres, so the bandit learns offsets
    that hardly depend on where the objects are. A single name applies to every waypoint.

    The episode ends with ``terminated=True`` after ``num_waypoints`` waypoints (a fixed
    number of waypoints is the task's horizon), or on success with
    ``terminate_on_success=True``, or when the inner env terminates; ``truncated=True`` when
    the inner env truncates first (e.g. Meta-World's 500-step limit) — the wrapper never
    steps an env past its end.

    Example:
        >>> import gymnasium as gym, waypoint_rl
        >>> env = gym.make("waypoint_rl/MetaWorld-reach-v3", seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    """

    def __init__(
        self,
        env: gym.Env,
        robot: RobotInterface | None = None,
        config: WaypointConfig | None = None,
        *,
        robot_overrides: dict[str, Any] | None = None,
        **settings: Any,
    ) -> None:
        if config is None:
            config, unknown = WaypointConfig.split(settings)
            if unknown:
                raise WaypointConfig.unknown_error(list(unknown), "WaypointEnv")
        elif not isinstance(config, WaypointConfig):
            raise TypeError(f"config: expected a WaypointConfig or None, got {config!r}")
        elif settings:
            config = config.replace(**settings)
        RecordConstructorArgs.__init__(
            self, robot=robot, robot_overrides=robot_overrides, **config.to_kwargs()
        )
        gym.Wrapper.__init__(self, env)
        check_render_mode(env)
        if robot is None:
            robot = robot_for(env)
        elif not isinstance(robot, RobotInterface):
            raise TypeError(f"robot: expected a RobotInterface or None, got {type(robot).__name__}")
        if robot_overrides:
            robot = robot.replace(**robot_overrides)
        robot.check_action_space(env.action_space)
        self.config = config
        self.robot = robot
        self.num_waypoints = config.num_waypoints
        self.success_bonus = config.success_bonus
        self.terminate_on_success = config.terminate_on_success
        space = env.action_space
        self._controller = WaypointController(
            action_low=np.asarray(space.low, dtype=np.float64),
            action_high=np.asarray(space.high, dtype=np.float64),
            pos_index=robot.pos_action,
            pos_scale=robot.pos_scale,
            rot_index=robot.rot_action,
            rot_scale=robot.rot_scale,
            gripper_index=robot.gripper_action,
            gripper_open=robot.gripper_open,
            gripper_close=robot.gripper_close,
            absolute=robot.absolute,
            ee_pos=(robot.ee_pos.start, robot.ee_pos.stop),
            ee_key=robot.ee_pos.key,
            ee_quat=None if robot.ee_quat is None else (robot.ee_quat.start, robot.ee_quat.stop),
            ee_quat_key=None if robot.ee_quat is None else robot.ee_quat.key,
            quat_order=robot.quat_order,
            steps_per_waypoint=config.steps_per_waypoint,
            grip_steps=config.grip_steps,
            open_steps=config.open_steps,
            tolerance=config.tolerance,
            rot_tolerance=config.rot_tolerance,
            kp=robot.kp if config.kp is None else config.kp,
            kp_rot=robot.kp_rot if config.kp_rot is None else config.kp_rot,
            relative_to_start=robot.relative_to_start,
            orientation=robot.orientation,
            gripper=robot.gripper_action is not None,
            track_while_gripping=robot.track_while_gripping,
            success_key=robot.success_key,
            float32_actions=space.dtype == np.float32,
        )
        self.waypoint_low = np.asarray(robot.waypoint_low, dtype=np.float64)
        self.waypoint_high = np.asarray(robot.waypoint_high, dtype=np.float64)
        self.context_low = np.asarray(robot.context_low, dtype=np.float64)
        self.context_high = np.asarray(robot.context_high, dtype=np.float64)
        d = robot.waypoint_dim
        self.anchors = self._check_anchors(robot, config.anchors)
        self.anchor_box = np.broadcast_to(
            np.asarray(config.anchor_box, dtype=np.float64), (3,)
        ).copy()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(d,), dtype=np.float32)
        if robot.observation_space_fn is not None:
            self.observation_space = robot.observation_space_fn(env)
        self._obs: Any = None
        self._context: np.ndarray | None = None
        self._k = 0
        self._done = True
        self._success = FirstSuccess(config.success_bonus)
        self._return = 0.0
        self._steps = 0

    @staticmethod
    def _check_anchors(
        robot: RobotInterface, anchors: tuple[str | None, ...] | None
    ) -> tuple[str | None, ...] | None:
        if anchors is None:
            return None
        if robot.relative_to_start:
            raise ValueError("anchors: not available with a relative_to_start robot interface")
        for a in anchors:
            if a is not None and a not in robot.anchors:
                raise ValueError(
                    f"anchors: {a!r} is not an anchor of {robot.name} (known: "
                    f"{sorted(robot.anchors) or 'none'}; None means the workspace frame)"
                )
        return anchors

    def _anchor(self, k: int) -> np.ndarray | None:
        """The anchor position of waypoint ``k`` this episode (None: workspace frame)."""
        if self.anchors is None or self._context is None:
            return None
        name = self.config.anchor_of(k)
        if name is None:
            return None
        i = self.robot.anchors[name]
        return self._context[i : i + 3]

    # -- coordinates
    def to_waypoint(self, action: np.ndarray, index: int | None = None) -> np.ndarray:
        """Workspace waypoint of a normalised action (clipped to [-1, 1] first), for waypoint
        ``index`` of the episode (default: the next one). Without anchors the action maps
        affinely onto the waypoint box; with an anchor its position part maps onto the
        ``anchor ± anchor_box`` cube (then clipped to the box)."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        w = self.waypoint_low + (a + 1.0) * 0.5 * (self.waypoint_high - self.waypoint_low)
        anchor = self._anchor(self._k if index is None else index)
        if anchor is not None:
            w[..., 0:3] = np.clip(
                anchor + a[..., 0:3] * self.anchor_box,
                self.waypoint_low[0:3],
                self.waypoint_high[0:3],
            )
        return w

    def to_action(self, waypoint: np.ndarray, index: int | None = None) -> np.ndarray:
        """Normalised action of a workspace waypoint (the inverse of :meth:`to_waypoint`)."""
        w = np.asarray(waypoint, dtype=np.float64)
        a = 2.0 * (w - self.waypoint_low) / (self.waypoint_high - self.waypoint_low) - 1.0
        anchor = self._anchor(self._k if index is None else index)
        if anchor is not None:
            a = np.array(a, dtype=np.float64)
            a[..., 0:3] = (w[..., 0:3] - anchor) / self.anchor_box
        return a

    @property
    def context(self) -> np.ndarray:
        """The bandit context of the current episode (read at reset)."""
        if self._context is None:
            raise RuntimeError("context: call reset() first")
        return self._context.copy()

    @property
    def low_level_steps(self) -> int:
        """Low-level steps taken in the current episode."""
        return self._steps

    def _validate_action(self, action: Any) -> np.ndarray:
        a = real_array("action", action)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action: expected shape {self.action_space.shape} (one normalised waypoint), "
                f"got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected finite values, got {a.tolist()}")
        return a

    # -- Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        check_reset_args(seed, options)
        obs, info = reset_env(self.env, seed=seed, options=options, seed_fn=self.robot.seed_fn)
        self._controller.reset(obs)
        self._obs = obs
        self._context = self.robot.read_context(obs)
        self._k = 0
        self._done = False
        self._success.reset()
        self._return = 0.0
        self._steps = 0
        info = dict(info)
        info.update(
            context=self._context.copy(),
            success=False,
            low_level_steps=0,
            total_low_level_steps=0,
            trajectory_return=0.0,
        )
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError(
                "step() after the episode ended (terminated or truncated): call reset() first"
            )
        a = self._validate_action(action)
        waypoint = self.to_waypoint(a)
        obs, reward, term, trunc, inner_info, steps, success, pos_err, _ = self._controller.execute(
            self.env, self._obs, waypoint
        )
        self._obs = obs
        self._k += 1
        self._steps += steps
        reward = self._success.reward(reward, success)
        self._return += reward
        terminated = bool(
            term
            or self._k >= self.num_waypoints
            or (self.terminate_on_success and self._success.seen)
        )
        truncated = bool(trunc) and not terminated
        self._done = terminated or truncated
        info = dict(inner_info) if isinstance(inner_info, dict) else {}
        info.update(
            context=self._context.copy(),
            success=self._success.seen,
            segment_success=bool(success),
            low_level_steps=int(steps),
            total_low_level_steps=self._steps,
            segment_return=float(reward),
            trajectory_return=self._return,
            waypoint_index=self._k - 1,
            waypoint=waypoint,
            tracking_error=float(pos_err),
        )
        return obs, float(reward), terminated, truncated, info


class BanditEnv(gym.Wrapper, RecordConstructorArgs):
    """The sequential-bandit view of a :class:`WaypointEnv`.

    ``reset()`` returns the context (the observation parts the robot interface names, read
    at reset); one ``step(trajectory)`` executes the first ``k`` waypoints of a normalised
    trajectory ``(num_waypoints, waypoint_dim)`` — ``k = num_waypoints`` unless
    ``reset(options={"num_waypoints": k})`` asked for fewer — and ends the episode
    (``terminated=True``) with the trajectory's return as reward. ``info`` holds
    ``success``, ``low_level_steps``, ``segment_returns``, ``waypoints`` (workspace
    coordinates), ``num_executed`` and ``truncated_inner`` (the inner env ran out of steps
    before the trajectory ended).

    Example:
        >>> env = gym.make("waypoint_rl/MetaWorldBandit-reach-v3", seed=0)
        >>> context, info = env.reset(seed=0, options={"num_waypoints": 1})
        >>> _, ret, terminated, _, info = env.step(env.action_space.sample())
    """

    def __init__(self, env: WaypointEnv) -> None:
        RecordConstructorArgs.__init__(self)
        if not isinstance(env, WaypointEnv):
            raise TypeError(
                f"env: expected a WaypointEnv (wrap your env with WaypointEnv(env, robot) "
                f"first), got {type(env).__name__}"
            )
        gym.Wrapper.__init__(self, env)
        self.num_waypoints = env.num_waypoints
        d = env.action_space.shape[0]
        self.action_space = gym.spaces.Box(
            -1.0, 1.0, shape=(self.num_waypoints, d), dtype=np.float32
        )
        self.observation_space = gym.spaces.Box(env.context_low, env.context_high, dtype=np.float64)
        self.waypoint_low, self.waypoint_high = env.waypoint_low, env.waypoint_high
        self.context_low, self.context_high = env.context_low, env.context_high
        self._k = self.num_waypoints
        self._context: np.ndarray | None = None
        self._done = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_reset_args(seed, options)
        options = dict(options or {})
        k = options.pop("num_waypoints", self.num_waypoints)
        if (
            isinstance(k, bool | np.bool_)
            or not isinstance(k, int | np.integer)
            or not 1 <= k <= self.num_waypoints
        ):
            raise ValueError(
                f"options['num_waypoints']: expected an integer in [1, {self.num_waypoints}], "
                f"got {k!r}"
            )
        self._k = int(k)
        _, info = self.env.reset(seed=seed, options=options or None)
        self._context = info["context"]
        self._done = False
        info["num_waypoints"] = self._k
        return self._context.copy(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        traj = real_array("action", action)
        d = self.action_space.shape[1]
        if (
            traj.ndim != 2
            or traj.shape[1] != d
            or not self._k <= traj.shape[0] <= self.num_waypoints
        ):
            raise ValueError(
                f"action: expected a trajectory of shape ({self.num_waypoints}, {d}) (or "
                f"({self._k}, {d}) for the {self._k} waypoints this episode executes), got "
                f"{traj.shape}"
            )
        if not np.all(np.isfinite(traj)):
            raise ValueError("action: expected finite values")
        ret, segments, waypoints = 0.0, [], []
        info: dict[str, Any] = {}
        truncated_inner = False
        for i in range(self._k):
            _, r, term, trunc, info = self.env.step(traj[i])
            ret += r
            segments.append(r)
            waypoints.append(info["waypoint"])
            if term or trunc:
                truncated_inner = bool(trunc) or (term and i + 1 < self._k)
                break
        self._done = True
        out = {
            "context": self._context.copy(),
            "success": bool(info.get("success", False)),
            "low_level_steps": int(info.get("total_low_level_steps", 0)),
            "segment_returns": segments,
            "waypoints": np.array(waypoints),
            "num_executed": len(segments),
            "truncated_inner": truncated_inner,
        }
        return self._context.copy(), float(ret), True, False, out
