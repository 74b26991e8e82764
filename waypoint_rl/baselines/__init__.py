"""Baselines and the common agent interface of the benchmark.

Every agent — ours and the library baselines — is made by :func:`make_agent` for a
:class:`TaskSpec` and run through :class:`BenchAgent` (``train(episodes, on_episode)``,
``evaluate(episodes, seed)``, ``config``, ``close``), each training episode reported as an
:class:`EpisodeRecord`.

Example:
    >>> from waypoint_rl.baselines import AGENTS, TaskSpec, make_agent
    >>> task = TaskSpec("metaworld", "push-v3", num_waypoints=2, success_bonus=100.0)
    >>> for name in AGENTS:
    ...     with make_agent(name, task, seed=0, budget=400) as agent:
    ...         agent.train(400)
    ...         print(name, agent.evaluate(50, seed=1_000_000)["success_rate"])

The registry (:mod:`waypoint_rl.baselines.registry`) imports the agent modules when an agent
is first made, so the library baselines import torch, Stable-Baselines3 and rsl-rl-lib only
then. Evaluation episodes are played by :func:`waypoint_rl.evaluation.evaluate`.
"""

from waypoint_rl.baselines.base import BenchAgent, run_evaluation
from waypoint_rl.baselines.recording import EpisodeRecorder
from waypoint_rl.baselines.registry import AGENTS, make_agent
from waypoint_rl.baselines.tasks import (
    SuccessBonus,
    TaskSpec,
    make_lowlevel_env,
    make_waypoint_env,
)
from waypoint_rl.baselines.types import EpisodeRecord

__all__ = [
    "AGENTS",
    "BenchAgent",
    "EpisodeRecord",
    "EpisodeRecorder",
    "SuccessBonus",
    "TaskSpec",
    "make_agent",
    "make_lowlevel_env",
    "make_waypoint_env",
    "run_evaluation",
]
