"""The ``waypoint-rl`` command line.

    waypoint-rl demo [--episodes 150] [--seed 0]

``demo`` runs the Rust engine (Algorithm 1 with the authors' settings) on a synthetic
two-waypoint contextual task whose optimum is known: waypoint 1 must land on a point that
depends on the context, and waypoint 2 pays only once waypoint 1 is within 0.25 of it.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from waypoint_rl import SequentialBandit


def _targets(context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    first = np.array([0.5 * context[0], 0.3, -0.2 * context[1]])
    second = np.array([-0.4, 0.5 * context[1], 0.2 + 0.3 * context[0]])
    return first, second


def demo_return(context: np.ndarray, trajectory: np.ndarray) -> float:
    """Return of a trajectory on the demo task (higher is better, at most 3)."""
    first, second = _targets(context)
    d1 = float(np.linalg.norm(trajectory[0] - first))
    ret = 1.0 - d1**2
    if len(trajectory) > 1 and d1 < 0.25:
        ret += 2.0 * (1.0 - float(np.sum((trajectory[1] - second) ** 2)))
    return ret


def run_demo(episodes: int, seed: int, out=sys.stdout) -> dict[str, float]:
    """Learns the demo task with ``episodes`` interactions per waypoint; returns metrics."""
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
    print(
        f"waypoint_rl demo: 2 waypoints x {episodes} episodes, ensemble of 10 x [128, 128], "
        f"seed {seed}",
        file=out,
    )
    while not bandit.done:
        context = rng.uniform(-1, 1, size=2)
        trajectory = bandit.plan(context)
        ret = demo_return(context, trajectory)
        bandit.observe(context, trajectory, ret)
        returns.append(ret)
        if len(returns) % 25 == 0:
            print(
                f"  episode {len(returns):4d}  waypoint {min(bandit.current_waypoint + 1, 2)}  "
                f"phase {bandit.last_phase:10s}  "
                f"mean return (last 25) {np.mean(returns[-25:]):6.3f}",
                file=out,
            )
    elapsed = time.perf_counter() - start
    eval_rng = np.random.default_rng(seed + 1)
    contexts = eval_rng.uniform(-1, 1, size=(50, 2))
    greedy = [demo_return(c, bandit.plan(c, explore=False)) for c in contexts]
    result = {
        "episodes": float(len(returns)),
        "seconds": elapsed,
        "seconds_per_episode": elapsed / len(returns),
        "eval_mean_return": float(np.mean(greedy)),
        "eval_optimum": 3.0,
        "eval_success_rate": float(np.mean(np.array(greedy) > 2.5)),
    }
    print(
        f"done in {elapsed:.1f} s ({1000 * result['seconds_per_episode']:.1f} ms per interaction); "
        f"greedy plan on 50 new contexts: mean return {result['eval_mean_return']:.3f} of 3.0, "
        f"{100 * result['eval_success_rate']:.0f}% within 0.5 of the optimum",
        file=out,
    )
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="waypoint-rl", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_demo = sub.add_parser("demo", help="learn a synthetic two-waypoint task with the engine")
    p_demo.add_argument("--episodes", type=int, default=150, help="interactions per waypoint")
    p_demo.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.command == "demo":
        if args.episodes < 2:
            parser.error("--episodes: expected an integer >= 2")
        run_demo(args.episodes, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
