"""The benchmark's agents by name: :data:`AGENTS` and :func:`make_agent`.

The agent modules (``ours``, and ``sb3`` / ``rsl`` with torch, Stable-Baselines3 and
rsl-rl-lib) are imported when an agent of theirs is first made, so importing the registry
(the benchmark runner does, to check agent names) imports no learning library. ``ours``
needs only the core install; the library baselines need the ``baselines`` extra (``pip
install "waypoint_rl[baselines]"``), and making one without it raises an ``ImportError``
that says so.

Example:
    >>> from waypoint_rl.baselines import AGENTS, TaskSpec, make_agent
    >>> task = TaskSpec("metaworld", "reach-v3", num_waypoints=1)
    >>> with make_agent("sac", task, seed=0) as agent:
    ...     agent.train(2)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from waypoint_rl.baselines.base import BenchAgent
from waypoint_rl.baselines.tasks import TaskSpec
from waypoint_rl.evaluation import check_count

__all__ = ["AGENTS", "hyperparameter_names", "make_agent"]

#: Every agent :func:`make_agent` builds.
AGENTS: tuple[str, ...] = (
    "ours",
    "ours-paper",
    "sac",
    "ppo",
    "sac-wp",
    "ppo-wp",
    "rsl-ppo",
    "rsl-ppo-wp",
)


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or name not in AGENTS:
        raise ValueError(f"name: expected one of {list(AGENTS)}, got {name!r}")
    return name


def _backend(name: str) -> tuple[Callable[..., BenchAgent], Callable[[TaskSpec], list[str]]]:
    """Agent ``name``'s constructor ``(task, seed, overrides, budget)`` and the keys it takes
    on a task, importing its module (and checking its extra's libraries) on first use: the
    one place that knows which module builds which agent."""
    if name in ("ours", "ours-paper"):
        from waypoint_rl.baselines.ours import OursAgent
        from waypoint_rl.baselines.ours import hyperparameter_names as ours_names

        method = "paper" if name == "ours-paper" else "default"
        return (
            lambda task, seed, overrides, budget: OursAgent(
                task, seed, overrides, budget=budget, method=method
            ),
            lambda task: ours_names(method),
        )
    from waypoint_rl._extras import require

    what = f"the {name!r} agent"
    require("torch", "baselines", what)
    if name.startswith("rsl-"):
        require("rsl_rl", "baselines", what)
        from waypoint_rl.baselines.rsl import RslPPOAgent as AgentClass
        from waypoint_rl.baselines.rsl import default_config
    else:
        require("stable_baselines3", "baselines", what)
        from waypoint_rl.baselines.sb3 import SB3Agent as AgentClass
        from waypoint_rl.baselines.sb3 import default_config
    return (
        lambda task, seed, overrides, budget: AgentClass(name, task, seed, overrides),
        lambda task: sorted(default_config(name, task)),
    )


def make_agent(
    name: str,
    task: TaskSpec,
    seed: int,
    overrides: dict[str, Any] | None = None,
    *,
    budget: int | None = None,
) -> BenchAgent:
    """The agent ``name`` (one of :data:`AGENTS`) for ``task``, seeded by ``seed``.

    ``overrides`` changes hyperparameters (see each agent's ``config``; unknown keys raise
    ``ValueError``). ``budget`` is the total number of training episodes the caller plans:
    ``ours`` sizes its per-waypoint schedule by it (``budget // num_waypoints`` episodes per
    waypoint; without it, by its first ``train`` call); the library baselines ignore it.
    """
    name = _check_name(name)
    if not isinstance(task, TaskSpec):
        raise ValueError(f"task: expected a TaskSpec, got {type(task).__name__}")
    seed = check_count("seed", seed)
    if budget is not None:
        budget = check_count("budget", budget)
    build, _ = _backend(name)
    return build(task, seed, overrides, budget)


def hyperparameter_names(name: str, task: TaskSpec) -> list[str]:
    """The keys agent ``name`` takes in ``overrides`` on ``task``, sorted: what
    :func:`make_agent` checks them against, without building the agent or its envs (the
    bench checks ``--set`` with it before a sweep starts)."""
    _, names = _backend(_check_name(name))
    return names(task)
