"""``waypoint-rl demo``: the engine alone on a synthetic two-waypoint task with a known
optimum (no simulator): waypoint 1 must land on a point that depends on the context,
waypoint 2 pays only once waypoint 1 is within 0.25 of it. The best return is 3.

Example:
    >>> from waypoint_rl.demo import run_demo
    >>> result = run_demo(episodes=150, seed=0)      # prints progress, returns the numbers
    >>> result["eval_mean_return"] > 2.5
    True
"""

from __future__ import annotations

import sys
import time

import numpy as np


def _targets(context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    first = np.array([0.5 * context[0], 0.3, -0.2 * context[1]])
    second = np.array([-0.4, 0.5 * context[1], 0.2 + 0.3 * context[0]])
    return first, second


def demo_segments(context: np.ndarray, trajectory: np.ndarray) -> list[float]:
    """The return each executed waypoint of `trajectory` earns on the demo task, in order
    (the second pays only once the first is within 0.25 of its target)."""
    first, second = _targets(context)
    d1 = float(np.linalg.norm(trajectory[0] - first))
    segments = [1.0 - d1**2]
    if len(trajectory) > 1:
        pays = d1 < 0.25
        segments.append(2.0 * (1.0 - float(np.sum((trajectory[1] - second) ** 2))) if pays else 0.0)
    return segments


def demo_return(context: np.ndarray, trajectory: np.ndarray) -> float:
    """Return of a trajectory on the demo task (higher is better, at most 3)."""
    return float(sum(demo_segments(context, trajectory)))


def run_demo(episodes: int, seed: int, out=sys.stdout) -> dict[str, float]:
    """The engine alone on a synthetic two-waypoint task with a known optimum: waypoint 1
    must land on a point that depends on the context, waypoint 2 pays only once waypoint 1
    is within 0.25 of it."""
    from waypoint_rl import SequentialBandit

    bandit = SequentialBandit(
        [-1.0, -1.0],
        [1.0, 1.0],
        [-1.0] * 3,
        [1.0] * 3,
        num_waypoints=2,
        episodes_per_waypoint=episodes,
        random_episodes=episodes // 5,
        thompson_episodes=episodes,
        noise_episodes=episodes,
        seed=seed,
    )
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    returns: list[float] = []
    print(f"waypoint_rl demo: 2 waypoints x {episodes} episodes, seed {seed}", file=out)
    while not bandit.done:
        context = rng.uniform(-1, 1, size=2)
        trajectory = bandit.plan(context)
        segments = demo_segments(context, trajectory)  # the default learns on its prefix
        bandit.observe(context, trajectory, segments)
        returns.append(sum(segments))
    elapsed = time.perf_counter() - start
    contexts = np.random.default_rng(seed + 1).uniform(-1, 1, size=(50, 2))
    greedy = [demo_return(c, bandit.plan(c, explore=False)) for c in contexts]
    result = {
        "episodes": float(len(returns)),
        "seconds": elapsed,
        "eval_mean_return": float(np.mean(greedy)),
        "eval_success_rate": float(np.mean(np.array(greedy) > 2.5)),
    }
    print(
        f"done in {elapsed:.1f} s; greedy plan on 50 new contexts: mean return "
        f"{result['eval_mean_return']:.3f} of 3.0",
        file=out,
    )
    return result
