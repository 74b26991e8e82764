"""Learning benchmark: the Thompson-ensemble agent on five Meta-World tasks.

Each (task, seed) run trains ``ThompsonEnsemble`` with the authors' settings (N = 10 members
of 2×128, 100 Adam steps per episode, 5 starts) and schedule scaled to the stated budget of
episodes per waypoint, then evaluates the greedy plan (ensemble means) on seeded evaluation
episodes. Runs go to worker processes. The table gives, per task, the evaluation success
rate (mean over seeds with a 95 % t-interval across seeds, and the per-seed values), the
evaluation return, and the low-level env steps training used.

Reproduce::

    make bench-learning
    # or
    .venv/bin/python benchmarks/learning.py --variants preset,paper --seeds 0,1,2 \\
        --episodes 200 --workers 2 --out benchmarks/results/learning
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from importlib.metadata import version
from typing import Any

import numpy as np

TASKS = ("reach-v3", "button-press-topdown-v3", "push-v3", "drawer-open-v3", "pick-place-v3")

#: The set-ups compared: ``preset`` is the package's (object-frame waypoints and a success
#: bonus, ``waypoint_rl.robots.metaworld.PRESETS``); ``paper`` the authors' (every waypoint in
#: the workspace box, the env's own summed reward), same number of waypoints.
VARIANTS = ("preset", "paper")


def env_kwargs(task: str, variant: str) -> dict[str, Any]:
    from waypoint_rl.robots.metaworld import preset

    kw = preset(task)
    if variant == "paper":
        kw.update(anchors=None, success_bonus=0.0)
        kw.pop("anchor_box", None)
    return kw


def schedule(episodes: int) -> dict[str, int]:
    """The authors' schedule (75 random / Thompson to 100 / noise to 175 of 200), scaled."""
    from waypoint_rl.agent import scaled_schedule

    return scaled_schedule(episodes, "paper")


def run_one(
    task: str, variant: str, seed: int, episodes: int, eval_episodes: int
) -> dict[str, Any]:
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    warnings.filterwarnings("ignore")
    import gymnasium as gym

    import waypoint_rl  # noqa: F401
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.cli import evaluate

    t0 = time.perf_counter()
    kw = env_kwargs(task, variant)
    env = gym.make(f"waypoint_rl/MetaWorld-{task}", **kw)
    agent = ThompsonEnsemble(env, seed=seed, method="paper", **schedule(episodes))
    agent.learn()
    train_s = time.perf_counter() - t0
    result = evaluate(agent, eval_episodes, seed=1_000_000)
    rows = agent.episode_log
    return {
        "task": task,
        "variant": variant,
        "env_kwargs": kw,
        "seed": seed,
        "num_waypoints": kw["num_waypoints"],
        "train_episodes": agent.num_episodes,
        "train_low_level_steps": agent.num_low_level_steps,
        "train_seconds": train_s,
        "train_success_last50": float(np.mean([r["success"] for r in rows[-50:]])),
        "eval": result,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default=",".join(TASKS))
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--episodes", type=int, default=200, help="episodes per waypoint")
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--out", default="benchmarks/results/learning", help="writes OUT.md and OUT.json"
    )
    args = p.parse_args(argv)
    from waypoint_rl.stats import mean_interval

    tasks = [t for t in args.tasks.split(",") if t]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    variants = [v for v in args.variants.split(",") if v]
    for t in tasks:
        if t not in TASKS:
            raise SystemExit(f"--tasks: {t!r} is not one of {list(TASKS)}")
    for v in variants:
        if v not in VARIANTS:
            raise SystemExit(f"--variants: {v!r} is not one of {list(VARIANTS)}")
    t0 = time.perf_counter()
    jobs = [(t, v, s) for v in variants for t in tasks for s in seeds]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(run_one, t, v, s, args.episodes, args.eval_episodes) for t, v, s in jobs
        ]
        results = []
        for (t, v, s), f in zip(jobs, futures, strict=True):
            r = f.result()
            results.append(r)
            print(
                f"{t} [{v}] seed {s}: eval success {r['eval']['success_rate']:.2f}, "
                f"{r['train_episodes']} episodes, {r['train_seconds']:.0f} s",
                flush=True,
            )
    wall = time.perf_counter() - t0
    versions = {n: version(n) for n in ("waypoint_rl", "numpy", "gymnasium", "metaworld", "mujoco")}
    versions["python"] = platform.python_version()
    from waypoint_rl.bench.runner import git_commit, machine_info

    git, machine = git_commit(), machine_info()
    command = " ".join([os.path.relpath(sys.executable), "benchmarks/learning.py", *sys.argv[1:]])
    lines = [
        "# Learning benchmark: ThompsonEnsemble on Meta-World",
        "",
        f"Command: `{command}`  ",
        f"Budget: {args.episodes} episodes per waypoint (waypoints per task below; the "
        f"authors' schedule scaled: {schedule(args.episodes)}); agent settings otherwise the "
        f"authors' (N = 10 members of 2x128, 100 Adam steps/episode, 5 starts); 50 low-level steps "
        f"per waypoint.  ",
        "Set-ups: `preset` = waypoints in object frames (±0.2 m around the named context "
        "position, ±0.1 m for pick-place) and a success bonus of 500 added once to the return "
        "(`waypoint_rl.robots.metaworld.PRESETS`); `paper` = the authors' set-up (every "
        "waypoint in the workspace box, the env's own summed reward).  ",
        f"Evaluation: greedy plan, {args.eval_episodes} seeded episodes per run (seeds "
        f"1000000…), MT1 task variations of make-seed 0.  ",
        f"Seeds: {seeds}. Versions: {json.dumps(versions)}. Git: {json.dumps(git)}. "
        f"Wall time {wall / 60:.1f} min with {args.workers} workers on "
        f"{machine['cpu_model'] or platform.machine()} ({machine['cpu_count']} CPUs).",
        "",
        "| task | set-up | waypoints (frames) | train episodes | eval success, mean (95% CI "
        "over seeds) | per seed | eval return, mean | train low-level steps (mean) |",
        "|---|---|---|---:|---:|---|---:|---:|",
    ]
    summary = []
    for t, v in [(t, v) for t in tasks for v in variants]:
        rs = [r for r in results if r["task"] == t and r["variant"] == v]
        kw = rs[0]["env_kwargs"]
        anchors = kw["anchors"] or [None]
        frames = ", ".join(a or "workspace" for a in anchors)
        succ = [r["eval"]["success_rate"] for r in rs]
        m, lo, hi = mean_interval(succ)
        ret = float(np.mean([r["eval"]["mean_return"] for r in rs]))
        steps = float(np.mean([r["train_low_level_steps"] for r in rs]))
        eps = int(np.mean([r["train_episodes"] for r in rs]))
        summary.append(
            {
                "task": t,
                "variant": v,
                "success_mean": m,
                "success_ci95": [lo, hi],
                "per_seed": succ,
            }
        )
        lines.append(
            f"| {t} | {v} | {kw['num_waypoints']} ({frames}) | {eps} | {100 * m:.0f}% "
            f"({100 * max(lo, 0):.0f} to {100 * min(hi, 1):.0f}%) | "
            f"{', '.join(f'{100 * x:.0f}%' for x in succ)} | "
            f"{ret:.0f} | {steps:,.0f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out + ".md", "w") as f:
        f.write(text)
    with open(args.out + ".json", "w") as f:
        json.dump(
            {
                "config": vars(args),
                "versions": versions,
                "git": git,
                "machine": machine,
                "summary": summary,
                "runs": results,
            },
            f,
            indent=2,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
