"""Every Gymnasium id of waypoint_rl, registered in one place.

A suite enters through one module in ``waypoint_rl/robots/`` (its ``TASKS`` and a
``waypoint_parts(task, config, *, seed, env_kwargs, render_mode, robot, **options)`` that
builds the suite env and, where it needs one, its robot interface) and one line of
:data:`SUITES`. For each suite and task this registers

- ``waypoint_rl/<Prefix>-<task>``: a :class:`~waypoint_rl.envs.WaypointEnv`;
- ``waypoint_rl/<Prefix>Bandit-<task>``: its :class:`~waypoint_rl.envs.BanditEnv`;

and, for any registered env, ``waypoint_rl/Waypoint-v0`` and ``waypoint_rl/Bandit-v0``
(``gym.make("waypoint_rl/Waypoint-v0", env_id="MyArm-v0", robot=my_robot)``).

The kwargs of ``gym.make`` are the wrapper's settings (:class:`~waypoint_rl.config.
WaypointConfig`), ``robot`` / ``robot_overrides``, ``seed`` (the make-time seed of the suite
env), ``env_kwargs`` (to the suite's maker), ``render_mode`` and the suite's own options
(robosuite: ``reward``, ``gym_wrapper``, ``orientation``, ``paper_placement``).

Example:
    >>> import gymnasium as gym, waypoint_rl
    >>> env = gym.make("waypoint_rl/MetaWorld-push-v3", num_waypoints=2, anchors="object,goal")
    >>> waypoint_rl.registration.env_id("robosuite", "Lift")
    'waypoint_rl/Robosuite-Lift'
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from waypoint_rl.config import WaypointConfig
from waypoint_rl.envs import BanditEnv, WaypointEnv
from waypoint_rl.robots import load_robot

NAMESPACE = "waypoint_rl"


@dataclass(frozen=True)
class SuiteEntry:
    """A suite: the prefix of its ids and the robots module that knows it."""

    prefix: str
    module: str

    def load(self) -> Any:
        return importlib.import_module(self.module)


#: The suites, by the name a ``TaskSpec`` and a suites file use (``suite_env``).
SUITES: dict[str, SuiteEntry] = {
    "metaworld": SuiteEntry("MetaWorld", "waypoint_rl.robots.metaworld"),
    "robosuite": SuiteEntry("Robosuite", "waypoint_rl.robots.robosuite"),
}

#: The generic views of any registered env.
GENERIC_IDS = (f"{NAMESPACE}/Waypoint-v0", f"{NAMESPACE}/Bandit-v0")


def _suite(suite: str) -> SuiteEntry:
    if suite not in SUITES:
        raise ValueError(f"suite_env: expected one of {list(SUITES)}, got {suite!r}")
    return SUITES[suite]


def suite_tasks(suite: str) -> tuple[str, ...]:
    """The task names of a suite (none of the suites' simulators is imported)."""
    return tuple(_suite(suite).load().TASKS)


def env_id(suite: str, task: str, bandit: bool = False) -> str:
    """The id of a suite task's waypoint (or bandit) view."""
    return f"{NAMESPACE}/{_suite(suite).prefix}{'Bandit' if bandit else ''}-{task}"


def _options(maker: Any, options: dict[str, Any], where: str) -> None:
    params = inspect.signature(maker).parameters
    unknown = [k for k in options if k not in params]
    if unknown:
        raise WaypointConfig.unknown_error(unknown, where)


def make_waypoint_env(
    suite: str,
    task: str,
    *,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    render_mode: str | None = None,
    robot: Any = None,
    robot_overrides: dict[str, Any] | None = None,
    **kwargs: Any,
) -> WaypointEnv:
    """Entry point of ``waypoint_rl/<Prefix>-<task>``: the suite task as waypoints."""
    config, options = WaypointConfig.split(kwargs)
    maker = _suite(suite).load().waypoint_parts
    _options(maker, options, f"{_suite(suite).prefix}-{task}")
    env, robot = maker(
        task,
        config,
        seed=seed,
        env_kwargs=env_kwargs,
        render_mode=render_mode,
        robot=robot,
        **options,
    )
    return WaypointEnv(env, robot, config, robot_overrides=robot_overrides)


def make_bandit_env(suite: str, task: str, **kwargs: Any) -> BanditEnv:
    """Entry point of ``waypoint_rl/<Prefix>Bandit-<task>``."""
    return BanditEnv(make_waypoint_env(suite, task, **kwargs))


def make_generic_waypoint_env(
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    render_mode: str | None = None,
    robot: Any = None,
    robot_overrides: dict[str, Any] | None = None,
    **kwargs: Any,
) -> WaypointEnv:
    """Entry point of ``waypoint_rl/Waypoint-v0``: any registered env id as waypoints,
    e.g. ``gym.make("waypoint_rl/Waypoint-v0", env_id="MyArm-v0", robot=my_robot)``.
    ``robot`` may be an import path (``"mypkg.robots:my_arm"``, see
    :func:`~waypoint_rl.robots.load_robot`); it is imported before the env is made, so a
    module that registers the env on import can name both."""
    if not isinstance(env_id, str):
        raise TypeError(
            f"env_id: expected the id of a registered env (gym.make('{GENERIC_IDS[0]}', "
            f"env_id='MyArm-v0', robot=...)), got {env_id!r}"
        )
    config, unknown = WaypointConfig.split(kwargs)
    if unknown:
        raise WaypointConfig.unknown_error(list(unknown), env_id)
    if isinstance(robot, str):
        robot = load_robot(robot)
    inner_kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        inner_kwargs["render_mode"] = render_mode
    return WaypointEnv(
        gym.make(env_id, **inner_kwargs), robot, config, robot_overrides=robot_overrides
    )


def make_generic_bandit_env(**kwargs: Any) -> BanditEnv:
    """Entry point of ``waypoint_rl/Bandit-v0``."""
    return BanditEnv(make_generic_waypoint_env(**kwargs))


def register_all() -> None:
    """Registers every id (idempotent; ``import waypoint_rl`` calls it)."""
    here = __name__
    for suite in SUITES:
        for task in suite_tasks(suite):
            for bandit, entry in ((False, "make_waypoint_env"), (True, "make_bandit_env")):
                name = env_id(suite, task, bandit=bandit)
                if name not in registry:
                    register(
                        id=name,
                        entry_point=f"{here}:{entry}",
                        kwargs={"suite": suite, "task": task},
                    )
    for name, entry in zip(
        GENERIC_IDS, ("make_generic_waypoint_env", "make_generic_bandit_env"), strict=True
    ):
        if name not in registry:
            register(id=name, entry_point=f"{here}:{entry}")


def list_env_ids(view: str | None = None) -> list[str]:
    """The registered waypoint_rl ids, optionally of one view: ``"waypoint"`` (every suite
    task as a WaypointEnv), ``"bandit"`` (as a BanditEnv) or ``"generic"``."""
    if view is None:
        return sorted(k for k in registry if k.startswith(f"{NAMESPACE}/"))
    if view in ("waypoint", "bandit"):
        return sorted(
            env_id(suite, task, bandit=view == "bandit")
            for suite in SUITES
            for task in suite_tasks(suite)
        )
    if view == "generic":
        return list(GENERIC_IDS)
    raise ValueError(f"view: expected None, 'waypoint', 'bandit' or 'generic', got {view!r}")


__all__ = [
    "GENERIC_IDS",
    "NAMESPACE",
    "SUITES",
    "env_id",
    "list_env_ids",
    "make_bandit_env",
    "make_generic_bandit_env",
    "make_generic_waypoint_env",
    "make_waypoint_env",
    "register_all",
    "suite_tasks",
]
