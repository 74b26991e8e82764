"""Seeded evaluation: the one routine that plays a policy's evaluation episodes.

Every evaluation the package reports comes from :func:`evaluate`: ``waypoint-rl eval``
(:func:`waypoint_rl.cli.evaluate`, the greedy plan of a :class:`~waypoint_rl.ThompsonEnsemble`)
and every benchmark agent's ``evaluate`` (:func:`waypoint_rl.baselines.base.run_evaluation`,
a deterministic policy stepped through a recorded env). Episode ``i`` of an evaluation is
played from the reset seed ``seed + i``, so every agent of a task meets the same start states;
:class:`Evaluation` holds what each episode gave and the means reported from them.

Example:
    >>> from waypoint_rl.evaluation import Episode, evaluate
    >>> result = evaluate(lambda s: Episode(ret=float(s % 3), success=s % 2 == 0,
    ...                                     low_level_steps=50), episodes=4, seed=10)
    >>> result.seeds, result.returns, result.success_rate
    ([10, 11, 12, 13], [1.0, 2.0, 0.0, 1.0], 0.5)

This module imports nothing of the package, so any module may use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Episode", "Evaluation", "check_count", "evaluate"]


class Episode(NamedTuple):
    """What one evaluation episode gave: ``ret`` (the sum of the env's rewards, success
    bonus included), ``success`` (the task succeeded during the episode) and
    ``low_level_steps`` (the simulator steps it executed)."""

    ret: float
    success: bool
    low_level_steps: int


@dataclass(frozen=True)
class Evaluation:
    """The episodes of one :func:`evaluate` call, in order: episode ``i`` was played from the
    reset seed ``seed + i``. The means are ``nan`` when there is no episode."""

    seed: int
    returns: list[float]
    successes: list[bool]
    low_level_steps: list[int]

    @property
    def episodes(self) -> int:
        """The number of episodes played."""
        return len(self.returns)

    @property
    def seeds(self) -> list[int]:
        """The reset seed of every episode: ``seed, seed + 1, …``."""
        return [self.seed + i for i in range(self.episodes)]

    @property
    def success_rate(self) -> float:
        """The fraction of episodes that succeeded."""
        return float(np.mean(self.successes)) if self.episodes else math.nan

    @property
    def mean_return(self) -> float:
        """The mean return per episode."""
        return float(np.mean(self.returns)) if self.episodes else math.nan

    @property
    def mean_low_level_steps(self) -> float:
        """The mean number of simulator steps per episode."""
        return float(np.mean(self.low_level_steps)) if self.episodes else math.nan


def evaluate(play: Callable[[int], Episode], episodes: int, seed: int) -> Evaluation:
    """Plays ``episodes`` evaluation episodes, episode ``i`` by ``play(seed + i)``.

    ``play(s)`` is the policy under evaluation: it resets its env with seed ``s``, runs one
    episode deterministically and returns its :class:`Episode`. ``episodes`` and ``seed``
    must be non-negative integers and ``play`` callable, else ``ValueError`` names the
    argument.
    """
    if not callable(play):
        raise ValueError(f"play: expected a callable play(seed) -> Episode, got {play!r}")
    episodes = check_count("episodes", episodes)
    seed = check_count("seed", seed)
    returns: list[float] = []
    successes: list[bool] = []
    steps: list[int] = []
    for i in range(episodes):
        ret, success, low_level_steps = play(seed + i)
        returns.append(float(ret))
        successes.append(bool(success))
        steps.append(int(low_level_steps))
    return Evaluation(seed=seed, returns=returns, successes=successes, low_level_steps=steps)


def check_count(name: str, value: Any) -> int:
    """``value`` as a non-negative int, or ``ValueError`` naming ``name`` (the check of every
    count and seed an evaluation or a benchmark agent takes: episodes, seeds, budgets)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
    return int(value)
