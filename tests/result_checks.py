"""Checks shared by the tests of agents' results: numbers that hold together, so that a
count, a rate or a mean that drifts from the episodes it summarises fails a test."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pytest


def check_episodes(
    successes: Sequence[Any], returns: Sequence[Any], episodes: int
) -> tuple[list[bool], list[float]]:
    """``episodes`` successes, each a bool, and as many finite float returns."""
    assert len(successes) == episodes, (len(successes), episodes)
    assert len(returns) == episodes, (len(returns), episodes)
    assert all(type(s) is bool for s in successes), successes
    assert all(type(r) is float and math.isfinite(r) for r in returns), returns
    return list(successes), list(returns)


def check_evaluation(result: Mapping[str, Any], episodes: int) -> None:
    """An ``evaluate`` result (:meth:`BenchAgent.evaluate`, or a benchmark record's
    ``eval``) of ``episodes`` episodes whose rate and mean are those of its episodes."""
    assert result["episodes"] == episodes
    successes, returns = check_episodes(result["successes"], result["returns"], episodes)
    # the fraction of the listed episodes that succeeded, exactly (k / n is one division)
    assert result["success_rate"] == sum(successes) / episodes, result
    assert result["mean_return"] == pytest.approx(math.fsum(returns) / episodes, rel=1e-12)
    steps = result["low_level_steps"]  # the mean per episode
    assert math.isfinite(steps) and steps > 0


def check_training(train: Mapping[str, Any], episodes: int, episode_steps: int) -> None:
    """A benchmark record's ``train``: ``episodes`` episodes of at most ``episode_steps``
    low-level steps each, and the counts that sum them."""
    assert train["episodes"] == episodes
    check_episodes(train["successes"], train["returns"], episodes)
    steps = train["low_level_steps"]
    assert len(steps) == episodes
    assert all(type(s) is int and 0 < s <= episode_steps for s in steps), steps
    assert train["total_low_level_steps"] == sum(steps)
