"""Benchmark tasks: one :class:`TaskSpec` builds the same task as waypoints and as low-level
control, so every agent of the benchmark meets the same episodes.

A waypoint episode executes ``num_waypoints`` waypoints of ``steps_per_waypoint`` low-level
steps each; the low-level view of the same task is the raw suite env cut to exactly
``num_waypoints * steps_per_waypoint`` steps (a time limit, reported as ``truncated``), so a
budget in episodes is the same budget in simulator steps for both kinds of agent. Both views
count success by the same rule (``success``: ``"any"``, the default, "succeeded at any step
so far"; ``"final"``, "succeeded at the episode's last step") in ``info["success"]``, and add
the same ``success_bonus`` once (at the first success; under ``"final"`` at the last step,
if the episode ends in success).

Example:
    >>> from waypoint_rl.baselines import TaskSpec, make_lowlevel_env, make_waypoint_env
    >>> spec = TaskSpec("metaworld", "push-v3", num_waypoints=2, success_bonus=100.0)
    >>> wp = make_waypoint_env(spec, seed=0)        # one step = one waypoint, 2 steps/episode
    >>> ll = make_lowlevel_env(spec, seed=0)        # one step = one action, 100 steps/episode
    >>> obs, info = ll.reset(seed=7)                # the same start state as wp.reset(seed=7)

Any registered Gymnasium arm is a ``"generic"`` task: ``env_id`` names it and ``robot`` the
import path of its robot interface (``waypoint_rl.robots.load_robot``); both views then make
it with ``gym.make(env_id, **env_kwargs)``, a Dict observation flattened for the agents'
MLP policies (the waypoint view still reads its context from the Dict)::

    >>> spec = TaskSpec("generic", "toy-arm", num_waypoints=3, steps_per_waypoint=25,
    ...                 env_id="WaypointToyArm-v0", robot="tests.arm_env:toy_arm_robot")
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from waypoint_rl.config import WaypointConfig
from waypoint_rl.envs import SuccessBonus, check_episode_budget
from waypoint_rl.registration import GENERIC_IDS, SUITES, env_id, suite_tasks
from waypoint_rl.robots import load_robot, reset_env, robot_for

#: The suite of any registered Gymnasium env (``TaskSpec(env_id=…, robot=…)``).
GENERIC = "generic"
#: Every ``suite_env`` a TaskSpec takes.
SUITE_ENVS = (*SUITES, GENERIC)
#: Fields that only a generic task has, left out of ``to_dict`` when unset (so the specs,
#: and the config hashes of results, of the other suites stay as they were).
GENERIC_FIELDS = ("env_id", "robot")

#: The wrapper settings a TaskSpec carries (the others keep WaypointConfig's defaults).
WAYPOINT_FIELDS = (
    "num_waypoints",
    "steps_per_waypoint",
    "success_bonus",
    "success",
    "anchors",
    "anchor_box",
    "grip_steps",
)
_DEFAULT = WaypointConfig()
#: Fields left out of ``to_dict`` at their default (added after results were committed: a
#: spec that does not use them hashes as it did before they existed).
OPTIONAL_FIELDS = {"success": _DEFAULT.success, "grip_steps": _DEFAULT.grip_steps}


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One benchmark task: which suite and task, and how it is cut into waypoints.

    Args:
        suite_env: the simulator suite: ``"metaworld"``, ``"robosuite"`` (its tasks:
            ``waypoint_rl.robots.robosuite.TASKS``, e.g. ``"Lift"``, ``"DoorSimple"``) or
            ``"generic"`` (any registered Gymnasium env: ``env_id`` and ``robot``).
        task: the suite's task name, e.g. ``"push-v3"`` (generic: a label of your choice).
        num_waypoints: waypoints per episode (T).
        steps_per_waypoint: low-level steps per waypoint; a low-level episode has
            ``num_waypoints * steps_per_waypoint`` steps (:attr:`episode_steps`).
        success_bonus: added once to the reward when the task first succeeds (both views;
            under ``success="final"``: at the last step, if the episode ends in success).
        anchors: waypoint frames for the waypoint view (see ``WaypointEnv``), e.g.
            ``("object", "goal")``; None = the workspace box. A single string is accepted.
        anchor_box: half-extent in metres of an anchored waypoint's offset box.
        env_kwargs: passed to the suite's env maker (Meta-World: ``metaworld.make_mt_envs``;
            robosuite: ``robosuite.make``; generic: ``gym.make(env_id, …)``). Its
            ``"reward"`` picks the reward in both views: Meta-World's
            ``waypoint_rl.robots.metaworld.REWARDS``; robosuite's ``"authors"`` (the
            authors' reward changes, ``waypoint_rl.robots.robosuite_rewards``).
        env_id: generic only: the registered Gymnasium id of the arm (``module:Id`` imports
            the module that registers it).
        robot: generic only: the import path of its robot interface or of a factory
            returning one (``"mypkg.robots:my_arm"``); None: a built-in one (``robot_for``).
        success: when an episode counts as a success, in both views, in training records
            and in the evaluation: ``"any"`` (at any low-level step, as Meta-World scores
            it) or ``"final"`` (at its last low-level step).
        grip_steps: the waypoint view's last low-level steps of each segment in which the
            arm holds still while the gripper executes the waypoint's command (inside
            ``steps_per_waypoint``; ``WaypointEnv``'s default 10). The authors' controller
            used the last 10 to 15; the robosuite tasks that release an object at the end
            of a segment (Stack, NutAssemblyRound) need 15 to earn the paper's return with
            scripted waypoints (``tests/test_robosuite.py``).

    Raises ``ValueError`` naming the field for an unknown suite or task or a bad number.

    Example:
        >>> TaskSpec("metaworld", "reach-v3", num_waypoints=1).episode_steps
        50
    """

    suite_env: str
    task: str
    num_waypoints: int
    steps_per_waypoint: int = _DEFAULT.steps_per_waypoint
    success_bonus: float = _DEFAULT.success_bonus
    anchors: tuple[str | None, ...] | None = _DEFAULT.anchors
    anchor_box: float | tuple[float, float, float] = _DEFAULT.anchor_box
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    env_id: str | None = None
    robot: str | None = None
    success: str = _DEFAULT.success
    grip_steps: int = _DEFAULT.grip_steps

    def __post_init__(self) -> None:
        if self.suite_env not in SUITE_ENVS:
            raise ValueError(
                f"suite_env: expected one of {list(SUITE_ENVS)}, got {self.suite_env!r}"
            )
        if self.suite_env == GENERIC:
            self._check_generic()
        else:
            for name in GENERIC_FIELDS:
                if getattr(self, name) is not None:
                    raise ValueError(
                        f"{name}: only a {GENERIC!r} task takes one ({self.suite_env} tasks "
                        f"are named by task), got {getattr(self, name)!r}"
                    )
        tasks = () if self.suite_env == GENERIC else suite_tasks(self.suite_env)
        if self.suite_env != GENERIC and self.task not in tasks:
            import difflib

            close = difflib.get_close_matches(str(self.task), tasks, n=3)
            hint = f"; did you mean {close}?" if close else f"; the tasks are {list(tasks)}"
            raise ValueError(f"task: {self.task!r} is not a {self.suite_env} task{hint}")
        config = WaypointConfig(**{k: getattr(self, k) for k in WAYPOINT_FIELDS})
        for k in WAYPOINT_FIELDS:
            object.__setattr__(self, k, getattr(config, k))
        if not isinstance(self.env_kwargs, Mapping):
            raise ValueError(f"env_kwargs: expected a dict, got {self.env_kwargs!r}")
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))

    def _check_generic(self) -> None:
        if not isinstance(self.task, str) or not self.task:
            raise ValueError(f"task: expected a label for the generic task, got {self.task!r}")
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ValueError(
                f"env_id: a generic task needs the registered Gymnasium id of its env, got "
                f"{self.env_id!r}"
            )
        if self.env_id in GENERIC_IDS:
            raise ValueError(f"env_id: expected the arm's own id, not {self.env_id!r}")
        if self.robot is not None and (not isinstance(self.robot, str) or ":" not in self.robot):
            raise ValueError(
                "robot: expected the import path 'module:attr' of a RobotInterface or a "
                f"factory returning one (or None: a built-in interface), got {self.robot!r}"
            )

    @property
    def waypoint_config(self) -> WaypointConfig:
        """The wrapper settings of the waypoint view."""
        return WaypointConfig(**{k: getattr(self, k) for k in WAYPOINT_FIELDS})

    def __hash__(self) -> int:  # env_kwargs is a dict: hash the JSON form instead
        return hash(json.dumps(self.to_dict(), sort_keys=True, default=repr))

    @property
    def episode_steps(self) -> int:
        """Low-level steps of one episode: ``num_waypoints * steps_per_waypoint``."""
        return self.waypoint_config.episode_steps

    @property
    def name(self) -> str:
        """A short label, e.g. ``"metaworld/push-v3/T2"``."""
        return f"{self.suite_env}/{self.task}/T{self.num_waypoints}"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict; ``TaskSpec(**spec.to_dict())`` rebuilds the spec."""
        d = dataclasses.asdict(self)
        for k in GENERIC_FIELDS:
            if d[k] is None:
                del d[k]
        for k, default in OPTIONAL_FIELDS.items():
            if d[k] == default:
                del d[k]
        for k in ("anchors", "anchor_box"):
            if isinstance(d[k], tuple):
                d[k] = list(d[k])
        return d


class _SeededLowLevel(gym.Wrapper):
    """A suite env with a fixed, finite float32 observation space whose ``reset(seed=…)``
    seeds it through ``seed_fn`` (Meta-World ignores ``reset(seed=…)``)."""

    def __init__(
        self,
        env: gym.Env,
        observation_space: gym.spaces.Box,
        seed_fn: Callable[[gym.Env, int], None] | None,
    ) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Box(
            observation_space.low.astype(np.float32),
            observation_space.high.astype(np.float32),
            dtype=np.float32,
        )
        self._seed_fn = seed_fn

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = reset_env(self.env, seed=seed, options=options, seed_fn=self._seed_fn)
        return np.asarray(obs, dtype=np.float32), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return np.asarray(obs, dtype=np.float32), float(reward), terminated, truncated, info


def make_waypoint_env(spec: TaskSpec, seed: int) -> gym.Env:
    """The waypoint view of ``spec``: ``gym.make("waypoint_rl/MetaWorld-<task>", …)``, a
    :class:`~waypoint_rl.envs.WaypointEnv` (one step = one waypoint; ``num_waypoints``
    steps per episode). ``seed`` is the make-time seed (Meta-World draws MT1's task variations
    from it); episodes are seeded by ``reset(seed=…)``."""
    import waypoint_rl  # noqa: F401  (registers the ids)

    _check_spec(spec)
    if spec.suite_env == GENERIC:
        env = gym.make(
            GENERIC_IDS[0],
            env_id=spec.env_id,
            robot=spec.robot,
            env_kwargs=dict(spec.env_kwargs),
            **{k: getattr(spec, k) for k in WAYPOINT_FIELDS},
        )
        return _flat(env)
    extra: dict[str, Any] = {}
    env_kwargs = dict(spec.env_kwargs)
    if spec.suite_env == "robosuite":
        extra["gym_wrapper"] = True  # flat observations, as the SB3 / rsl-rl MLP policies need
        if "reward" in env_kwargs:  # the reward wrapper's, not robosuite.make's
            extra["reward"] = env_kwargs.pop("reward")
    return gym.make(
        env_id(spec.suite_env, spec.task),
        **extra,
        **{k: getattr(spec, k) for k in WAYPOINT_FIELDS},
        seed=int(seed),
        env_kwargs=env_kwargs,
    )


def make_lowlevel_env(spec: TaskSpec, seed: int) -> gym.Env:
    """The low-level view of ``spec``: the suite env (Meta-World: the MT1 env of
    ``waypoint_rl.robots.metaworld.make_env``, action ``Box(-1, 1, (4,))``, 39-dim
    observation) with a fixed, finite float32 observation space, ``reset(seed=…)`` that
    seeds it, a time limit of :attr:`TaskSpec.episode_steps` steps (``truncated=True``) and
    :class:`SuccessBonus`. With the same ``seed`` and reset seed it starts where
    :func:`make_waypoint_env`'s env starts."""
    _check_spec(spec)
    if spec.suite_env == GENERIC:
        return _generic_lowlevel(spec)
    if spec.suite_env == "robosuite":
        # robosuite's horizon ends the episode as truncated (our adapter); its flat
        # GymWrapper observation suits the MLP policies; reset(seed=…) seeds it.
        from waypoint_rl.robots import robosuite as rs

        kwargs = dict(spec.env_kwargs)
        kwargs.setdefault("horizon", spec.episode_steps)
        reward = kwargs.pop("reward", None)
        inner_rs: gym.Env = rs.make_env(spec.task, seed=int(seed), gym_wrapper=True, **kwargs)
        if reward is not None:  # the same reward as the waypoint view's
            from waypoint_rl.robots.robosuite_rewards import reward_wrapper

            inner_rs = reward_wrapper(inner_rs, reward)
        return SuccessBonus(
            inner_rs, spec.success_bonus, success_key="success", success=spec.success
        )
    from waypoint_rl.robots.metaworld import _observation_space, _seed, make_env

    inner = make_env(spec.task, seed=int(seed), **spec.env_kwargs)
    limit = int(inner.unwrapped.max_path_length)
    if spec.env_kwargs.get("max_episode_steps"):
        limit = min(limit, int(spec.env_kwargs["max_episode_steps"]))
    if spec.episode_steps > limit:
        inner.close()
        raise ValueError(
            f"num_waypoints: {spec.num_waypoints} x steps_per_waypoint {spec.steps_per_waypoint}"
            f" = {spec.episode_steps} low-level steps exceed the env's limit of {limit}"
        )
    env: gym.Env = _SeededLowLevel(inner, _observation_space(inner), _seed)
    env = gym.wrappers.TimeLimit(env, max_episode_steps=spec.episode_steps)
    return SuccessBonus(env, spec.success_bonus, success_key="success", success=spec.success)


def _flat(env: gym.Env) -> gym.Env:
    """``env`` with a Dict observation flattened into one Box (the MLP policies need one)."""
    if isinstance(env.observation_space, gym.spaces.Dict):
        return gym.wrappers.FlattenObservation(env)
    return env


def _generic_lowlevel(spec: TaskSpec) -> gym.Env:
    """The low-level view of a generic task: ``gym.make(env_id, **env_kwargs)`` (the robot's
    module imported first), observation flattened, seeded through the robot's ``seed_fn``,
    cut to ``episode_steps`` (refused above the env's own ``TimeLimit``), success from the
    robot's ``success_key``."""
    import waypoint_rl  # noqa: F401  (registers the ids)

    robot = None if spec.robot is None else load_robot(spec.robot)
    inner = gym.make(spec.env_id, **spec.env_kwargs)
    try:
        check_episode_budget(inner, spec.waypoint_config)
        if robot is None:
            robot = robot_for(inner)
    except (TypeError, ValueError):
        inner.close()
        raise
    space = (
        inner.observation_space
        if robot.observation_space_fn is None
        else robot.observation_space_fn(inner)
    )
    if isinstance(space, gym.spaces.Dict):
        inner = gym.wrappers.FlattenObservation(inner)
        space = inner.observation_space
    env: gym.Env = _SeededLowLevel(inner, space, robot.seed_fn)
    env = gym.wrappers.TimeLimit(env, max_episode_steps=spec.episode_steps)
    return SuccessBonus(
        env, spec.success_bonus, success_key=robot.success_key, success=spec.success
    )


def _check_spec(spec: Any) -> None:
    if not isinstance(spec, TaskSpec):
        raise ValueError(f"task: expected a TaskSpec, got {type(spec).__name__}")
