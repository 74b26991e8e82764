"""Where a whole-trajectory learner loses a two-waypoint task: at which stage its greedy
plan stops succeeding.

Runs ``ours`` (``ThompsonEnsemble``, the default learner plus any ``--set``; by default
``execute_tail`` + ``carry_tail_episodes``, the variant that learns the flat-reward pushes)
on the first task of a suite (for ``metaworld-learning``: ``push-v3``), exactly as the bench
builds it, and evaluates the greedy plan on ``--eval`` fixed start states (reset seeds
10,000…) at three points:

- **waypoint 1, end of its phase** (after its 199th episode, the learner still on waypoint
  1): the engine's greedy first waypoint, the rest of the trajectory the tail (the box's
  centre, the gripper held) — what waypoint 1 has learned;
- the same, but the first waypoint chosen by **search**: the best of 3,000 uniform
  candidates under waypoint 1's ensemble mean (is the engine's maximiser the limit, or the
  model?);
- **after the freeze** (200 episodes): the greedy plan as the learner makes it then;
- **the end** (400 episodes): the learner's final greedy plan.

Writes ``OUT/stages.json`` and ``OUT/stages.md`` (one row per seed, with the command, the git
state and the versions).

Reproduce::

    .venv/bin/python benchmarks/tail_stages.py --suite metaworld-push-success --seeds 0,1,2,3,4 \\
        --workers 2 --out benchmarks/results/diagnosis/tail-stages-success
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

EVAL_SEED = 10_000
CANDIDATES = 3_000
TAIL = {"execute_tail": True, "carry_tail_episodes": True}


def _task(suite: str) -> dict[str, Any]:
    from waypoint_rl.bench.suites import get_suite

    tasks = get_suite(suite).tasks
    push = [t for t in tasks if t["task"] == "push-v3"]
    return (push or tasks)[0]


def run_one(suite: str, seed: int, episodes: int, n_eval: int, settings: dict[str, Any]) -> dict:
    import warnings

    warnings.filterwarnings("ignore")
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.agent import scaled_schedule
    from waypoint_rl.baselines.tasks import make_waypoint_env
    from waypoint_rl.bench.suites import task_spec

    raw = _task(suite)
    spec = task_spec(raw)
    if spec.num_waypoints != 2:
        raise SystemExit(f"--suite: {raw['task']} has {spec.num_waypoints} waypoints, not 2")
    env = make_waypoint_env(spec, seed=seed)
    # the bench's `ours`: the default's schedule scaled to the budget, then the settings
    agent = ThompsonEnsemble(env, seed=seed, **{**scaled_schedule(episodes), **settings})
    bandit = agent.bandit
    d, g = agent.spec["waypoint_dim"], agent.spec["gripper_index"]
    candidates = np.random.default_rng(0).uniform(-1.0, 1.0, (CANDIDATES, d))

    def execute(i: int, trajectory: np.ndarray) -> bool:
        env.reset(seed=EVAL_SEED + i)
        info: dict[str, Any] = {}
        for row in trajectory:
            *_, info = env.step(np.asarray(row, np.float32))
        return bool(info["success"])

    def with_tail(w1: np.ndarray) -> np.ndarray:
        trajectory = np.zeros((2, d))
        trajectory[0] = w1
        if g is not None:
            trajectory[1][g] = w1[g]
        return trajectory

    def rate(choose: Any) -> float:
        wins = 0
        for i in range(n_eval):
            _, info = env.reset(seed=EVAL_SEED + i)
            context = np.asarray(info["context"], float)
            wins += execute(i, choose(context))
        return wins / n_eval

    def searched(context: np.ndarray) -> np.ndarray:
        means = [bandit.predict_return(context, w[None], waypoint=0).mean() for w in candidates]
        return with_tail(candidates[int(np.argmax(means))])

    def greedy(context: np.ndarray) -> np.ndarray:
        return np.asarray(bandit.plan(context, explore=False))

    t0 = time.perf_counter()
    agent.learn(total_episodes=episodes - 1)
    assert bandit.current_waypoint == 0
    out = {
        "task": raw["task"],
        "seed": seed,
        "waypoint1_engine": rate(lambda c: with_tail(greedy(c)[0])),
        "waypoint1_search": rate(searched),
    }
    agent.learn(total_episodes=1, reset_num_timesteps=False)
    out["after_freeze"] = rate(greedy)
    agent.learn(total_episodes=episodes, reset_num_timesteps=False)
    assert bandit.done
    out["final"] = rate(greedy)
    out["wall_seconds"] = time.perf_counter() - t0
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--suite", default="metaworld-push-success")
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--episodes", type=int, default=200, help="episodes per waypoint")
    p.add_argument("--eval", type=int, default=50, help="evaluation start states per stage")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a learner setting over the default + execute_tail + carry_tail_episodes",
    )
    p.add_argument("--out", default="benchmarks/results/diagnosis/tail-stages")
    args = p.parse_args(argv)
    from waypoint_rl.bench.runner import git_commit
    from waypoint_rl.cli import parse_settings

    if args.episodes < 2 or args.eval < 1:
        raise SystemExit("--episodes: expected at least 2; --eval: at least 1")
    settings = {**TAIL, **parse_settings(args.set)}
    seeds = [int(s) for s in args.seeds.split(",") if s]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    git = git_commit(Path(__file__).resolve().parent)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(run_one, args.suite, s, args.episodes, args.eval, settings) for s in seeds
        ]
        runs = [f.result() for f in futures]
    from diagnose import versions

    command = " ".join([".venv/bin/python", "benchmarks/tail_stages.py", *sys.argv[1:]])
    meta = {
        "command": command,
        "git": git,
        "suite": args.suite,
        "episodes_per_waypoint": args.episodes,
        "eval": args.eval,
        "eval_seed": EVAL_SEED,
        "candidates": CANDIDATES,
        "settings": settings,
        "wall_seconds": time.perf_counter() - t0,
        "versions": versions(),
    }
    (out / "stages.json").write_text(json.dumps({"meta": meta, "runs": runs}, indent=1))
    lines = [
        f"# Where the greedy plan stops succeeding: {runs[0]['task']} ({args.suite})",
        "",
        f"Command: `{command}`  ",
        f"Learner: the default with {json.dumps(settings)}, {args.episodes} episodes per "
        f"waypoint. Success of the greedy plan on {args.eval} start states (reset seeds "
        f"{EVAL_SEED}…). Waypoint 1 columns: after its {args.episodes - 1}th episode, the "
        "second waypoint the tail (the box's centre, the gripper held); 'search': the first "
        f"waypoint that maximises waypoint 1's ensemble mean over {CANDIDATES} uniform "
        "candidates instead of the engine's maximiser.  ",
        f"Git: {json.dumps(git)}. Versions: {json.dumps(meta['versions'])}.",
        "",
        "| seed | waypoint 1 (engine) | waypoint 1 (search) | after the freeze | final |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in runs:
        lines.append(
            f"| {r['seed']} | {r['waypoint1_engine']:.0%} | {r['waypoint1_search']:.0%} | "
            f"{r['after_freeze']:.0%} | {r['final']:.0%} |"
        )
    mean = {k: float(np.mean([r[k] for r in runs])) for k in runs[0] if k not in ("task", "seed")}
    lines.append(
        f"| mean | {mean['waypoint1_engine']:.0%} | {mean['waypoint1_search']:.0%} | "
        f"{mean['after_freeze']:.0%} | {mean['final']:.0%} |"
    )
    (out / "stages.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
