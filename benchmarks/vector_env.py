"""Wall-clock per training episode of ThompsonEnsemble on K sub-envs at once.

The default learner trains on ``push-v3`` (its preset: 2 waypoints, object and goal
frames) for the first ``--episodes`` episodes of its schedule — the random phase and the
start of Thompson sampling, planning and training as a real run does — once on a single
env (K = 1) and once on a Gymnasium vector env of K sub-envs for each K in ``--ks``
(``--vectorization async``: one process per sub-env). The configurations run in turn,
round-robin, ``--repeats`` times; the report is the median seconds per training episode
of each and its ratio to K = 1 measured in the same run, beside the CPU seconds an episode
costs in the learner's process (every thread) and in the sub-env processes (the
simulators), and the floor they set: that CPU time spread over the usable cores, as a ratio
to K = 1's wall-clock (no overlap of the same work can beat it). Every run learns the same
episodes (the same seeds, so the same contexts); K = 1 on a vector env is checked to be
the single env's learner, byte for byte.

Do not time it while other heavy jobs share the machine. Success after the same number of
episodes for K = 1 and K = 4 comes from the bench runner instead (``--set ours.num_envs=4``;
the README has the command).

    .venv/bin/python benchmarks/vector_env.py --ks 1,2,4 --episodes 60 --repeats 3 \\
        --json benchmarks/results/vector_env.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import warnings
from typing import Any

import gymnasium as gym

import waypoint_rl  # noqa: F401  (registers the ids)
from waypoint_rl import ThompsonEnsemble
from waypoint_rl.bench.runner import git_commit, interpreter, machine_info, package_versions
from waypoint_rl.robots.metaworld import preset

warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")


def make(task: str, k: int, vectorization: str) -> Any:
    env_id = f"waypoint_rl/MetaWorld-{task}"
    if k == 0:
        return gym.make(env_id, **preset(task))
    return gym.make_vec(env_id, num_envs=k, vectorization_mode=vectorization, **preset(task))


_TICK = os.sysconf("SC_CLK_TCK")


def worker_cpu_s(env: Any) -> float:
    """CPU seconds (user + system) the sub-env processes of an async vector env have used so
    far, from ``/proc/PID/stat`` (0 for an env without worker processes)."""
    total = 0.0
    for proc in getattr(env, "processes", None) or []:
        with open(f"/proc/{proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime
    return total


def time_one(task: str, k: int, vectorization: str, episodes: int, seed: int) -> dict[str, Any]:
    """Seconds per training episode over the first ``episodes`` (K = 0: a single env), and
    the CPU seconds per episode of this process (the learner, every thread; with K = 0 the
    simulator too) and of the sub-env processes (the simulators) over the same episodes."""
    env = make(task, k, vectorization)
    try:
        agent = ThompsonEnsemble(env, seed=seed)
        cpu0, workers0 = time.process_time(), worker_cpu_s(env)
        start = time.perf_counter()
        agent.learn(total_episodes=episodes)
        wall = time.perf_counter() - start
        cpu, workers = time.process_time() - cpu0, worker_cpu_s(env) - workers0
        return {
            "k": k,
            "wall_s": wall,
            "s_per_episode": wall / episodes,
            "main_cpu_s_per_episode": cpu / episodes,
            "workers_cpu_s_per_episode": workers / episodes,
            "learner": agent.bandit.to_bytes(),
            "phases": sorted({r["phase"] for r in agent.episode_log}),
        }
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="push-v3")
    p.add_argument("--ks", default="1,2,4", help="sub-env counts to time (1: a single env)")
    p.add_argument("--vectorization", choices=("async", "sync"), default="async")
    p.add_argument("--episodes", type=int, default=60, help="training episodes per timing")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the results here")
    args = p.parse_args(argv)
    ks = [int(k) for k in args.ks.split(",")]
    if 1 not in ks or any(k < 1 for k in ks):
        raise SystemExit("--ks: expected positive counts including 1 (the baseline)")
    config = {k: v for k, v in vars(args).items() if k != "json"}
    print("# waypoint_rl: wall-clock per training episode on K sub-envs")
    print("command:", " ".join([interpreter(), *sys.argv]))
    print("config:", json.dumps(config))
    print("RAYON_NUM_THREADS:", os.environ.get("RAYON_NUM_THREADS"))
    # K = 1 on a vector env must be the single env's learner (not timed).
    one = time_one(args.task, 1, "sync", 8, args.seed)["learner"]
    single = time_one(args.task, 0, "sync", 8, args.seed)["learner"]
    if one != single:
        raise SystemExit("K = 1 on a vector env differs from the single env: a bug")
    times: dict[int, list[float]] = {k: [] for k in ks}
    main_cpu: dict[int, list[float]] = {k: [] for k in ks}
    workers_cpu: dict[int, list[float]] = {k: [] for k in ks}
    phases: dict[int, list[str]] = {}
    for rep in range(args.repeats):
        for k in ks if rep % 2 == 0 else ks[::-1]:
            r = time_one(
                args.task, 0 if k == 1 else k, args.vectorization, args.episodes, args.seed
            )
            times[k].append(r["s_per_episode"])
            main_cpu[k].append(r["main_cpu_s_per_episode"])
            workers_cpu[k].append(r["workers_cpu_s_per_episode"])
            phases[k] = r["phases"]
            print(
                f"repeat {rep}: K = {k}: {r['s_per_episode']:.3f} s per episode, CPU s per "
                f"episode {r['main_cpu_s_per_episode']:.3f} here + "
                f"{r['workers_cpu_s_per_episode']:.3f} in the sub-envs",
                flush=True,
            )
    base = statistics.median(times[1])
    cores = len(os.sched_getaffinity(0))
    rows = []
    print()
    print(
        "| K | s per training episode (median) | all repeats | ratio to K = 1 | CPU s per "
        "episode: learner process | sub-env processes | floor: CPU / cores, ratio to K = 1 |"
    )
    print("|---:|---:|---|---:|---:|---:|---:|")
    for k in ks:
        med = statistics.median(times[k])
        here, there = statistics.median(main_cpu[k]), statistics.median(workers_cpu[k])
        floor = (here + there) / cores
        rows.append(
            {
                "k": k,
                "median_s_per_episode": med,
                "s_per_episode": times[k],
                "ratio": med / base,
                "main_cpu_s_per_episode": main_cpu[k],
                "workers_cpu_s_per_episode": workers_cpu[k],
                "floor_ratio": floor / base,
            }
        )
        print(
            f"| {k} | {med:.3f} | {', '.join(f'{t:.3f}' for t in times[k])} | "
            f"{med / base:.2f} | {here:.3f} | {there:.3f} | {floor / base:.2f} |"
        )
    print(
        f"\nfloor: the CPU seconds an episode costs (learner and simulators, medians) spread "
        f"over the {cores} usable cores; no schedule of the same work runs faster"
    )
    out = {
        "benchmark": "vector_env",
        "config": config,
        "phases": {str(k): v for k, v in phases.items()},
        "rows": rows,
        "git": git_commit(),
        "machine": machine_info(),
        "versions": package_versions(),
        "command": " ".join([interpreter(), *sys.argv]),
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
