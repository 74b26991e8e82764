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

import difflib
import json
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

from waypoint_rl._core import WaypointController
from waypoint_rl.config import SUCCESS_RULES, WaypointConfig, check_bonus, is_count, real_array
from waypoint_rl.robots import ObsPart, RobotInterface, load_robot, reset_env, robot_for

#: Gripper commands that switch open/closed yet leave ``robot.gripper_obs`` unchanged before
#: ``WaypointEnv`` warns that the gripper action seems to have no effect.
GRIPPER_IDLE_SWITCHES = 3


def check_reset_args(seed: Any, options: Any) -> None:
    """``reset``'s arguments as Gymnasium defines them: ``seed`` None or an integer >= 0,
    ``options`` None or a dict. (Gymnasium's own check takes ``1.5`` and ``True`` as seeds;
    a string as options would be ignored or fail deep inside.)"""
    if seed is not None and not is_count(seed):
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


def time_limit(env: gym.Env) -> int | None:
    """The smallest ``max_episode_steps`` of the ``TimeLimit`` wrappers in ``env``'s wrapper
    chain (None: there is none)."""
    limits = []
    e: Any = env
    while e is not None:
        if isinstance(e, gym.wrappers.TimeLimit):
            limits.append(int(e._max_episode_steps))
        e = getattr(e, "env", None)
    return min(limits) if limits else None


def check_episode_budget(env: gym.Env, config: WaypointConfig) -> None:
    """Refuses an episode longer than the inner env's ``TimeLimit``: a waypoint episode
    executes ``num_waypoints * steps_per_waypoint`` low-level steps (open and grip steps
    included), and a limit below that truncates it silently part-way."""
    limit = time_limit(env)
    t, s, budget = config.num_waypoints, config.steps_per_waypoint, config.episode_steps
    if limit is None or budget <= limit:
        return
    fixes = [f"make the env with max_episode_steps >= {budget}"]
    if limit // t >= 1:
        fixes.append(f"give steps_per_waypoint <= {limit // t}")
    if limit // s >= 1:
        fixes.append(f"num_waypoints <= {limit // s}")
    raise ValueError(
        f"steps_per_waypoint: an episode executes num_waypoints x steps_per_waypoint = {t} x {s}"
        f" = {budget} low-level steps (the gripper's open and grip steps count inside "
        f"steps_per_waypoint), but the env's TimeLimit ends episodes after max_episode_steps="
        f"{limit}, so each would be truncated after {limit} of its {budget} steps (in waypoint "
        f"{-(-limit // s)} of {t}); " + ", or ".join(fixes)
    )


def success_key_warning(key: str, info: Mapping[str, Any], where: str) -> str:
    """The message for a ``success_key`` the env's step ``info`` lacks, with the key it
    most likely meant."""
    keys = sorted(str(k) for k in info)
    close = [k for k in keys if "success" in k.lower()] or difflib.get_close_matches(
        key, keys, n=1, cutoff=0.5
    )
    hint = (
        f"; did you mean success_key={close[0]!r}? (generic_robot(..., success_key="
        f"{close[0]!r}) or robot_overrides={{'success_key': {close[0]!r}}})"
        if close
        else "; name the key that reports success (or success_key=None if the env reports none)"
    )
    return (
        f"success_key: the env's step info has no key {key!r}, so {where} never sees a "
        f"success; its keys are {keys}{hint}"
    )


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
    """Success by a rule, and a bonus for it, on a low-level env: the counterpart of
    ``WaypointEnv(success=…, success_bonus=…)``.

    ``success="any"`` (the default): ``info["success"]`` is sticky ("succeeded at any step
    so far") and ``bonus`` is added to the reward of the first step at which
    ``info[success_key]`` is true, once per episode. ``success="final"``:
    ``info["success"]`` is this step's flag, so at the step that ends the episode
    (terminated or truncated) it says whether the episode ended in success, and ``bonus`` is
    added to that step's reward if it did. Either way the step's own flag stays in
    ``info["step_success"]``.

    Example:
        >>> from waypoint_rl.robots.metaworld import make_env
        >>> env = SuccessBonus(make_env("reach-v3", seed=0), bonus=100.0)
    """

    def __init__(
        self, env: gym.Env, bonus: float, success_key: str = "success", success: str = "any"
    ) -> None:
        RecordConstructorArgs.__init__(self, bonus=bonus, success_key=success_key, success=success)
        super().__init__(env)
        if not isinstance(success, str) or success not in SUCCESS_RULES:
            raise ValueError(f"success: expected one of {list(SUCCESS_RULES)}, got {success!r}")
        self.rule = success
        self._success = FirstSuccess(bonus if success == "any" else 0.0)
        self.bonus = check_bonus("bonus", bonus)
        self.success_key = success_key
        self._key_checked = False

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
        if not self._key_checked:
            self._key_checked = True
            if self.success_key is not None and self.success_key not in info:
                warnings.warn(
                    success_key_warning(self.success_key, info, "SuccessBonus"),
                    UserWarning,
                    stacklevel=2,
                )
        now = bool(info.get(self.success_key, False))
        reward = self._success.reward(reward, now)
        if self.rule == "final" and now and (terminated or truncated):
            reward = float(reward) + self.bonus
        info["step_success"] = now
        info["success"] = self._success.seen if self.rule == "any" else now
        return obs, reward, terminated, truncated, info


class _HookedSteps:
    """The inner env as the controller steps it when a step hook is set: ``step`` steps
    ``env`` and then calls ``hook`` with the step's ``(obs, reward, terminated, truncated,
    info)``."""

    def __init__(self, env: gym.Env, hook: Callable[..., Any]) -> None:
        self.env, self.hook = env, hook

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.hook(*out)
        return out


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
    (by the ``success`` rule), ``success_any`` (at any low-level step so far),
    ``success_final`` (at the last low-level step so far), ``low_level_steps`` (this segment),
    ``total_low_level_steps``, ``segment_return``, ``trajectory_return``,
    ``waypoint_index``, ``waypoint`` (workspace coordinates) and ``tracking_error`` (metres),
    on top of the inner env's last ``info``.

    The gripper's steps count inside ``steps_per_waypoint``: the ``open_steps`` at the start
    of an episode and the ``grip_steps`` at the end of each segment are part of its
    ``steps_per_waypoint`` low-level steps, never added to them, so an episode is exactly
    ``num_waypoints * steps_per_waypoint`` low-level steps (fewer only with a ``tolerance``
    or when the inner env ends first).

    ``success`` says when an episode succeeds: ``"any"`` (the default, as Meta-World scores
    it) if the task succeeded at any low-level step, ``"final"`` if at the episode's last
    step; ``info`` carries both (``success_any``, ``success_final``), ``info["success"]``
    the chosen one.

    Checks when it is built and in its first episodes, each naming the fix: an episode
    longer than the inner env's ``TimeLimit`` (``ValueError``); a context part without a
    box (``context_low`` None) whose observation bounds are infinite (``ValueError``); and,
    warned once (``UserWarning``), a ``success_key`` missing from the first step's ``info``
    (its keys listed), a context outside its box at reset (the value shown), and gripper
    commands that leave ``robot.gripper_obs`` unchanged (when the interface names it).

    ``success_bonus`` (default 0: the env's own reward, as in the paper) is added once to the
    reward of the segment in which the task first succeeds (``success="final"``: to the last
    segment's, if the episode ends in success). Dense rewards of many tasks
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

    ``step_hook`` (default None) is called after every low-level step with that step's
    ``(obs, reward, terminated, truncated, info)`` of the inner env, inside ``step``: what
    :func:`waypoint_rl.record_rollouts` renders its frames with.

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
        elif isinstance(robot, str):
            robot = load_robot(robot)
        elif not isinstance(robot, RobotInterface):
            raise TypeError(
                "robot: expected a RobotInterface, an import path 'module:attr' to one, or "
                f"None, got {type(robot).__name__}"
            )
        if robot_overrides:
            robot = robot.replace(**robot_overrides)
        robot.check_action_space(env.action_space)
        observation_space = (
            env.observation_space
            if robot.observation_space_fn is None
            else robot.observation_space_fn(env)
        )
        robot = robot.with_context_box(observation_space)
        check_episode_budget(env, config)
        self.config = config
        self.robot = robot
        self.num_waypoints = config.num_waypoints
        self.success_bonus = config.success_bonus
        self.success_rule = config.success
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
            self.observation_space = observation_space
        self._obs: Any = None
        self._context: np.ndarray | None = None
        self.step_hook: Callable[..., Any] | None = None
        self._k = 0
        self._done = True
        # Under "final" the bonus is added at the episode's end instead (see step).
        self._success = FirstSuccess(config.success_bonus if config.success == "any" else 0.0)
        self._return = 0.0
        self._steps = 0
        # The one-time checks: done once per env.
        self._success_key_checked = False
        self._context_warned = False
        self._gripper_verdict: str | None = None  # "works" or "warned": no more checks
        self._gripper_idle = 0
        self._gripper_closed = False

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

    # -- the one-time checks
    def _check_success_key(self, info: Mapping[str, Any]) -> None:
        self._success_key_checked = True
        key = self.robot.success_key
        if key is not None and key not in info:
            warnings.warn(success_key_warning(key, info, "WaypointEnv"), UserWarning, stacklevel=3)

    def _check_context(self, context: np.ndarray) -> None:
        outside = np.flatnonzero((context < self.context_low) | (context > self.context_high))
        if outside.size == 0:
            return
        self._context_warned = True
        i = int(outside[0])
        part, first = self._context_part(i)
        warnings.warn(
            f"context: the context at reset, {context.tolist()}, lies outside the context box "
            f"at entr{'y' if outside.size == 1 else 'ies'} {outside.tolist()} (entry {i}, "
            f"{part} [{i - first}]: {context[i]!r} not in [{self.context_low[i]!r}, "
            f"{self.context_high[i]!r}]); the learner normalises contexts by this box, so "
            "widen context_low/context_high (generic_robot(...) or robot_overrides) to cover "
            "every context at reset",
            UserWarning,
            stacklevel=3,
        )

    def _context_part(self, i: int) -> tuple[ObsPart, int]:
        """The context part entry ``i`` of the context comes from, and its first entry."""
        first = 0
        for part in self.robot.context:
            if i < first + part.size:
                return part, first
            first += part.size
        raise IndexError(i)

    def _check_gripper(self, before: Any, after: Any, waypoint: np.ndarray, start: int) -> None:
        """Counts gripper commands that switched open/closed, ran their whole grip phase
        after the open steps, and left ``robot.gripper_obs`` unchanged (by no more than
        ``robot.gripper_obs_change`` over their segment); warns once at
        :data:`GRIPPER_IDLE_SWITCHES` of them unless one ever changed it."""
        closing = bool(waypoint[-1] > 0)
        switched = closing != self._gripper_closed
        self._gripper_closed = closing
        cfg = self.config
        grip_start = start + cfg.steps_per_waypoint - cfg.grip_steps
        if not switched or cfg.grip_steps == 0 or grip_start < cfg.open_steps:
            return
        part = self.robot.gripper_obs
        change = float(np.max(np.abs(part.read(after, "gripper_obs") - part.read(before))))
        if change > self.robot.gripper_obs_change:
            self._gripper_verdict = "works"
            return
        self._gripper_idle += 1
        if self._gripper_idle < GRIPPER_IDLE_SWITCHES:
            return
        self._gripper_verdict = "warned"
        warnings.warn(
            f"gripper_action: {self._gripper_idle} gripper commands that switched between open "
            f"and closed left the gripper's observation {part} unchanged, so action "
            f"{self.robot.gripper_action} seems to have no effect; check gripper_action (the "
            "action index), gripper_open/gripper_close (the values that open and close it), "
            "or whether the env's gripper is blocked",
            UserWarning,
            stacklevel=3,
        )

    # -- coordinates
    def learner_spec(self) -> dict[str, Any]:
        """What a learner needs of this env, as plain data (waypoints, context parts and
        bounds, frames, the ids that rebuild it): a vector env's sub-envs are asked for it
        (``VectorEnv.call("learner_spec")``), since they may live in other processes."""
        return learner_spec_of(self)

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
        if not self._context_warned:
            self._check_context(self._context)
        self._gripper_closed = False
        self._k = 0
        self._done = False
        self._success.reset()
        self._return = 0.0
        self._steps = 0
        info = dict(info)
        info.update(
            context=self._context.copy(),
            success=False,
            success_any=False,
            success_final=False,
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
        before, start = self._obs, self._steps
        inner = self.env if self.step_hook is None else _HookedSteps(self.env, self.step_hook)
        obs, reward, term, trunc, inner_info, steps, success, pos_err, _ = self._controller.execute(
            inner, self._obs, waypoint
        )
        self._obs = obs
        self._k += 1
        self._steps += steps
        info = dict(inner_info) if isinstance(inner_info, dict) else {}
        if not self._success_key_checked:
            self._check_success_key(info)
        if self._gripper_verdict is None and self.robot.gripper_obs is not None and steps:
            self._check_gripper(before, obs, waypoint, start)
        key = self.robot.success_key
        success_final = key is not None and bool(info.get(key, False))
        reward = self._success.reward(reward, success)
        success_any = self._success.seen
        succeeded = success_any if self.success_rule == "any" else success_final
        terminated = bool(
            term or self._k >= self.num_waypoints or (self.terminate_on_success and succeeded)
        )
        truncated = bool(trunc) and not terminated
        self._done = terminated or truncated
        if self.success_rule == "final" and self._done and success_final:
            reward += self.success_bonus
        self._return += reward
        info.update(
            context=self._context.copy(),
            success=succeeded,
            success_any=success_any,
            success_final=success_final,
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

    def learner_spec(self) -> dict[str, Any]:
        """What a learner needs of this env, as plain data (waypoints, context parts and
        bounds, frames, the ids that rebuild it): a vector env's sub-envs are asked for it
        (``VectorEnv.call("learner_spec")``), since they may live in other processes."""
        return learner_spec_of(self)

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


def _json_able(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True


def _find_views(env: gym.Env) -> tuple[WaypointEnv | None, BanditEnv | None]:
    """The outermost BanditEnv and the WaypointEnv in a wrapper chain."""
    bandit = waypoint = None
    e: Any = env
    while e is not None:
        if isinstance(e, BanditEnv) and bandit is None and waypoint is None:
            bandit = e
        if isinstance(e, WaypointEnv):
            waypoint = e
            break
        e = getattr(e, "env", None)
    return waypoint, bandit


def learner_spec_of(env: gym.Env) -> dict[str, Any]:
    """What a learner needs of a (possibly wrapped) WaypointEnv or BanditEnv, as plain data:
    the view (waypoint or bandit), waypoints, frames, context parts and bounds, and the ids
    and kwargs that rebuild it (``make_kwargs``)."""
    waypoint, bandit = _find_views(env)
    if waypoint is None:
        raise TypeError(
            f"env: expected a WaypointEnv or BanditEnv (e.g. gym.make('waypoint_rl/MetaWorld-"
            f"reach-v3')), possibly wrapped, got {env!r}"
        )
    robot = waypoint.robot
    saved = getattr(waypoint, "_saved_kwargs", {})
    wrapper_kwargs = {
        k: (list(v) if isinstance(v, tuple) else v)
        for k, v in saved.items()
        if k not in ("robot", "robot_overrides") and _json_able(v)
    }
    return {
        "mode": "bandit" if bandit is not None else "waypoint",
        "anchors": None if waypoint.anchors is None else list(waypoint.anchors),
        "anchor_box": waypoint.anchor_box.tolist(),
        "wrapper_kwargs": wrapper_kwargs,
        "num_waypoints": waypoint.num_waypoints,
        "waypoint_dim": robot.waypoint_dim,
        "gripper_index": None if robot.gripper_action is None else robot.waypoint_dim - 1,
        "context": [[p.start, p.stop, p.key] for p in robot.context],
        "context_low": list(robot.context_low),
        "context_high": list(robot.context_high),
        "env_id": None if env.spec is None else env.spec.id,
        **_make_kwargs(env),
    }


def _make_kwargs(env: gym.Env) -> dict[str, Any]:
    """``make_kwargs``: the kwargs of ``gym.make`` that built ``env`` beside the wrapper
    settings (those are ``wrapper_kwargs``) — e.g. ``env_id`` and ``robot`` (an import path)
    of ``waypoint_rl/Waypoint-v0``, ``env_kwargs`` and ``seed`` of a suite's id — so that
    the env can be rebuilt from the agent file alone; ``unstored_make_kwargs``: the names of
    those that cannot be stored (a ``robot`` given as an object)."""
    from waypoint_rl.config import WaypointConfig

    stored: dict[str, Any] = {}
    unstored: list[str] = []
    settings = set(WaypointConfig.names()) | {"render_mode"}
    for k, v in ((env.spec.kwargs or {}) if env.spec is not None else {}).items():
        if k in settings:
            continue
        if _json_able(v):
            stored[k] = v
        else:
            unstored.append(k)
    return {"make_kwargs": stored, "unstored_make_kwargs": unstored}
