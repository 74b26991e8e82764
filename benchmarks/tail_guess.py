"""Is the tail's guess what limits a whole-trajectory learner on push-v3?

While waypoint 1 is learned with ``execute_tail``, waypoint 2 is executed at the centre of
its box: in the goal's frame, the goal itself, the gripper held. One hypothesis for why the
tail learner falls short on push was that this guess is poor: the hand, not the puck, ends
at the goal. This script measures it without any learner: it executes fixed first waypoints
followed either by the scripted second waypoint (2 cm short of the goal on the puck→goal
line, ``benchmarks/diagnose.py``) or by the tail, on ``--episodes`` seeded start states
(reset seeds 2,010,000…, the scripted success check's), under each reward (``--rewards``:
Meta-World's dense one, ``object-goal``, ``success``; the success bonus of the preset counts
in the return). The first waypoints are:

- **scripted**: 5 cm behind the puck on the puck→goal line (``diagnose.py``'s);
- **8 cm behind**: the same line, 8 cm behind;
- **uniform**: uniform in the box, the gripper command too (one draw per start state,
  ``numpy`` seed 0) — what the random phase of waypoint 1 executes.

Writes ``OUT/tail_guess.json`` and ``OUT/tail_guess.md`` (with the command, git state and
versions).

Reproduce::

    .venv/bin/python benchmarks/tail_guess.py --episodes 40 \\
        --out benchmarks/results/diagnosis/tail-guess
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

TASK = "push-v3"
FIRST = ("scripted", "8 cm behind", "uniform")
SECOND = ("scripted", "tail")


def _first(rule: str, context: np.ndarray, env: Any, rng: np.random.Generator) -> Any:
    from diagnose import _box, oracle_actions

    if rule == "uniform":
        return rng.uniform(-1.0, 1.0, 4)  # the gripper command too, as the random phase
    scripted = oracle_actions(TASK, context, env)[0]
    box = _box(env)
    if rule == "scripted":
        return scripted
    puck, goal = context[0:3], context[6:9]
    u = np.r_[(goal - puck)[:2], 0.0]
    u /= max(float(np.linalg.norm(u)), 1e-9)
    return np.r_[np.clip(-0.08 * u / box, -1.0, 1.0), scripted[3]]


def measure(reward: str, episodes: int) -> list[dict[str, Any]]:
    from diagnose import PROBE_SEED, _env, oracle_actions

    env = _env(TASK, reward)
    rows = []
    for first in FIRST:
        for second in SECOND:
            rng = np.random.default_rng(0)
            wins, returns = 0, []
            for i in range(episodes):
                _, info = env.reset(seed=PROBE_SEED + 10_000 + i)
                context = np.asarray(info["context"], float)
                plan = oracle_actions(TASK, context, env)
                plan[0] = _first(first, context, env, rng)
                if second == "tail":  # the box's centre (the goal), the gripper held
                    plan[1] = np.r_[0.0, 0.0, 0.0, plan[0][3]]
                total = 0.0
                for a in plan:
                    _, r, term, trunc, info = env.step(a.astype(np.float32))
                    total += float(r)
                    if term or trunc:
                        break
                wins += bool(info["success"])
                returns.append(total)
            rows.append(
                {
                    "reward": reward,
                    "first": first,
                    "second": second,
                    "success": wins / episodes,
                    "mean_return": float(np.mean(returns)),
                }
            )
    env.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=40, help="seeded start states per row")
    p.add_argument("--rewards", default="dense,object-goal,success")
    p.add_argument("--out", default="benchmarks/results/diagnosis/tail-guess")
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes: expected at least 1, got {args.episodes}")
    rewards = [r for r in args.rewards.split(",") if r]
    bad = [r for r in rewards if r not in ("dense", "object-goal", "success")]
    if bad or not rewards:
        raise SystemExit(f"--rewards: expected dense, object-goal or success, got {bad}")
    warnings.filterwarnings("ignore")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from diagnose import versions

    from waypoint_rl.bench.runner import git_commit

    git = git_commit(Path(__file__).resolve().parent)
    t0 = time.perf_counter()
    rows = [row for r in rewards for row in measure(r, args.episodes)]
    command = " ".join([".venv/bin/python", "benchmarks/tail_guess.py", *sys.argv[1:]])
    meta = {
        "command": command,
        "git": git,
        "task": TASK,
        "episodes": args.episodes,
        "wall_seconds": time.perf_counter() - t0,
        "versions": versions(),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tail_guess.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    lines = [
        f"# Fixed first waypoints with the scripted second waypoint or the tail: {TASK}",
        "",
        f"Command: `{command}`  ",
        f"{args.episodes} seeded start states per row; the preset's frames (object, goal), "
        "success bonus 500. 'tail': the second waypoint at the goal, the gripper held, as "
        "`execute_tail` executes it while waypoint 1 is learned.  ",
        f"Git: {json.dumps(git)}. Versions: {json.dumps(meta['versions'])}.",
        "",
        "| reward | first waypoint | second waypoint | success | mean return |",
        "|---|---|---|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['reward']} | {r['first']} | {r['second']} | {r['success']:.0%} | "
            f"{r['mean_return']:.1f} |"
        )
    (out / "tail_guess.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
