"""Overhead of the waypoint wrapper over bare low-level stepping.

The same fixed waypoints are executed three ways on the same Meta-World task, in one run,
interleaved round by round:

* ``wrapper``  — ``WaypointEnv.step(waypoint)`` (controller and loop in Rust);
* ``python``   — a plain Python loop that computes the same actions with numpy (the same
  proportional law, clipping and gripper phases) and calls the same inner ``env.step``;
* ``replay``   — the inner ``env.step`` fed the recorded actions: the simulator alone, the
  floor under both.

The three must produce the same observations (checked: the benchmark fails otherwise), so
they do the same simulated work. Each round runs every episode the three ways back to back
(rotating the order). Two summaries of the same timings are printed, because they can
disagree on a shared, noisy machine: the ratio of the total times (what a user waits for),
and the median of the paired per-episode ratios with their 10th-90th percentiles (robust to
a burst of load hitting one episode). The target counts as met only when both meet it. The
JSON keeps every episode's three times, so any other summary can be computed from it.

Reproduce::

    make bench-wrapper
    # or
    .venv/bin/python benchmarks/wrapper_overhead.py --tasks reach-v3,pick-place-v3 --rounds 7
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from importlib.metadata import version
from typing import Any

import numpy as np

from waypoint_rl.bench.runner import cpu_model, interpreter
from waypoint_rl.envs import WaypointEnv
from waypoint_rl.robots.metaworld import make_env

TARGET_OVERHEAD = 0.03


def waypoints_for(seed: int, episodes: int, per_episode: int) -> np.ndarray:
    """Fixed normalised waypoints: (episodes, per_episode, 4)."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(-0.8, 0.8, size=(episodes, per_episode, 4))
    w[..., 3] = np.where(rng.random((episodes, per_episode)) < 0.5, -1.0, 1.0)
    return w


def run_wrapper(env: WaypointEnv, plan: np.ndarray, seed: int) -> tuple[float, list[np.ndarray]]:
    observations = []
    start = time.perf_counter()
    for e, episode in enumerate(plan):
        obs, _ = env.reset(seed=seed + e)
        for action in episode:
            obs, *_ = env.step(action)
            observations.append(obs)
    return time.perf_counter() - start, observations


def run_python(
    env: Any, wenv: WaypointEnv, plan: np.ndarray, seed: int, settings: dict[str, Any]
) -> tuple[float, list[np.ndarray], list[list[np.ndarray]]]:
    """The same control law as the Rust controller, in numpy, one env.step per action."""
    robot = wenv.robot
    steps, grip, open_steps = settings["steps"], settings["grip"], settings["open"]
    kp, scale = robot.kp, robot.pos_scale
    lo = np.asarray(wenv.env.action_space.low, dtype=np.float64)
    hi = np.asarray(wenv.env.action_space.high, dtype=np.float64)
    observations, actions = [], []
    start = time.perf_counter()
    for e, episode in enumerate(plan):
        robot.seed_fn(env, seed + e)
        obs, _ = env.reset()
        held, t = robot.gripper_open, 0
        ep_actions = []
        for action in episode:
            target = wenv.to_waypoint(action)
            cmd = robot.gripper_close if target[3] > 0 else robot.gripper_open
            move = steps - grip
            for k in range(steps):
                moving = k < move
                if t < open_steps:
                    g = robot.gripper_open
                elif moving:
                    g = held
                else:
                    g = cmd
                a = np.zeros(4)
                if moving or robot.track_while_gripping:
                    a[:3] = kp * (target[:3] - obs[0:3]) / scale
                a[3] = g
                a = np.clip(a, lo, hi).astype(np.float32)
                ep_actions.append(a)
                obs, _, term, trunc, _ = env.step(a)
                t += 1
                if term or trunc:
                    break
            held = cmd
            observations.append(obs)
        actions.append(ep_actions)
    return time.perf_counter() - start, observations, actions


def run_replay(env: Any, robot: Any, actions: list[list[np.ndarray]], seed: int) -> float:
    start = time.perf_counter()
    for e, ep in enumerate(actions):
        robot.seed_fn(env, seed + e)
        env.reset()
        for a in ep:
            env.step(a)
    return time.perf_counter() - start


def bench_task(task: str, args: argparse.Namespace) -> dict[str, Any]:
    settings = {"steps": args.steps_per_waypoint, "grip": args.grip_steps, "open": args.open_steps}
    wenv = WaypointEnv(
        make_env(task, seed=args.seed),
        num_waypoints=args.waypoints,
        steps_per_waypoint=settings["steps"],
        grip_steps=settings["grip"],
        open_steps=settings["open"],
    )
    bare = make_env(task, seed=args.seed)
    plan = waypoints_for(args.seed, args.episodes, args.waypoints)
    times: dict[str, list[float]] = {"wrapper": [], "python": [], "replay": []}
    per_episode: list[dict[str, Any]] = []
    # Warm-up, and the equivalence check.
    _, obs_w = run_wrapper(wenv, plan, args.seed)
    _, obs_p, actions = run_python(bare, wenv, plan, args.seed, settings)
    identical = all(np.array_equal(a, b) for a, b in zip(obs_w, obs_p, strict=True))
    if not identical:
        raise SystemExit(f"{task}: the wrapper and the Python loop diverged: not the same work")
    low_level_steps = sum(len(ep) for ep in actions)
    # Paired measurement: each round runs every episode three ways back to back (rotating
    # the order), so slow drifts of a shared machine hit all three alike; the ratios are
    # medians of the per-episode, per-round ratios.
    ratios: dict[str, list[float]] = {
        "wrapper/python": [],
        "wrapper/replay": [],
        "python/replay": [],
    }
    for r in range(args.rounds):
        for e in range(len(plan)):
            one = plan[e : e + 1]
            runners = {
                "wrapper": lambda one=one, e=e: run_wrapper(wenv, one, args.seed + e)[0],
                "python": lambda one=one, e=e: run_python(bare, wenv, one, args.seed + e, settings)[
                    0
                ],
                "replay": lambda e=e: run_replay(
                    bare, wenv.robot, actions[e : e + 1], args.seed + e
                ),
            }
            order = list(runners)
            k = (r + e) % 3
            t = {name: runners[name]() for name in order[k:] + order[:k]}
            for name, v in t.items():
                times[name].append(v)
            per_episode.append({"round": r, "episode": e, "order": list(t), **t})
            ratios["wrapper/python"].append(t["wrapper"] / t["python"])
            ratios["wrapper/replay"].append(t["wrapper"] / t["replay"])
            ratios["python/replay"].append(t["python"] / t["replay"])
    total = {k: sum(v) for k, v in times.items()}
    steps_timed = low_level_steps * args.rounds
    spread = {
        k: [float(np.percentile(v, 10)), float(np.percentile(v, 90))] for k, v in ratios.items()
    }
    return {
        "task": task,
        "low_level_steps_per_round": low_level_steps,
        "us_per_step": {k: 1e6 * v / steps_timed for k, v in total.items()},
        "total_ratio": {
            "wrapper/python": total["wrapper"] / total["python"],
            "wrapper/replay": total["wrapper"] / total["replay"],
            "python/replay": total["python"] / total["replay"],
        },
        "wrapper_over_python": statistics.median(ratios["wrapper/python"]),
        "wrapper_over_replay": statistics.median(ratios["wrapper/replay"]),
        "python_over_replay": statistics.median(ratios["python/replay"]),
        "ratio_p10_p90": spread,
        "identical_observations": identical,
        "episodes_s": per_episode,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="reach-v3,pick-place-v3")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--waypoints", type=int, default=4)
    p.add_argument("--steps-per-waypoint", type=int, default=50)
    p.add_argument("--grip-steps", type=int, default=10)
    p.add_argument("--open-steps", type=int, default=10)
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the results here")
    args = p.parse_args(argv)
    config = {k: v for k, v in vars(args).items() if k != "json"}
    versions = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": version("mujoco"),
        "metaworld": version("metaworld"),
        "waypoint_rl": version("waypoint_rl"),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
    }
    print("# waypoint_rl wrapper overhead: WaypointEnv vs a plain Python loop vs replay")
    print("command:", " ".join([interpreter(), *sys.argv]))
    print("config:", json.dumps(config))
    print("versions:", json.dumps(versions))
    rows = [bench_task(t.strip(), args) for t in args.tasks.split(",") if t.strip()]
    print()
    print(
        "| task | low-level steps | wrapper µs/step | Python loop µs/step | replay µs/step "
        "| wrapper / Python loop: totals | median per episode (p10-p90) "
        "| wrapper / replay: totals, median | Python loop / replay: totals, median |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        u, sp, tr = r["us_per_step"], r["ratio_p10_p90"]["wrapper/python"], r["total_ratio"]
        print(
            f"| {r['task']} | {r['low_level_steps_per_round']} | {u['wrapper']:.1f} | "
            f"{u['python']:.1f} | {u['replay']:.1f} | {tr['wrapper/python']:.3f} | "
            f"{r['wrapper_over_python']:.3f} ({sp[0]:.3f}-{sp[1]:.3f}) | "
            f"{tr['wrapper/replay']:.3f}, {r['wrapper_over_replay']:.3f} | "
            f"{tr['python/replay']:.3f}, {r['python_over_replay']:.3f} |"
        )
    print()
    for r in rows:
        totals = r["total_ratio"]["wrapper/python"] - 1.0
        median = r["wrapper_over_python"] - 1.0
        verdict = "meets" if max(totals, median) <= TARGET_OVERHEAD else "MISSES"
        print(
            f"{r['task']}: wrapper overhead over the Python loop {100 * totals:+.1f}% in total "
            f"time, {100 * median:+.1f}% per episode (median) ({verdict} the "
            f"<= {100 * TARGET_OVERHEAD:.0f}% target on both); over pure replay "
            f"{100 * (r['total_ratio']['wrapper/replay'] - 1):+.1f}% in total time; "
            f"observations identical: {r['identical_observations']}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"config": config, "versions": versions, "results": rows}, f, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
