"""Gripper myopia: can a first waypoint's own return tell a closed gripper from an open one?

A waypoint's gripper command is a sign (open or closed) at the end of its segment. With the
default learner each waypoint before the last is fitted to the return of its own prefix
(``learn_on_prefix``), while the waypoints after it run at the centre of their box with its
gripper held (``execute_tail``). Where grasping earns almost nothing within the grasp's own
segment, the prefix return cannot tell the two signs apart, and a run whose first waypoint
settles open never lifts: the whole return, which the tail earns only with the object held,
can. This probe runs, from seeded resets, the scripted first waypoint (``diagnose.ORACLES``)
with its gripper as scripted and flipped, followed by (a) the tail the learner runs in the
first waypoint's phase (the centre of the box, the gripper held) and (b) the scripted later
waypoints with the first one's gripper; it reports the first segment's return (what the
first waypoint is learned on), the whole return and the success rate of each.

    .venv/bin/python benchmarks/gripper_myopia.py --out benchmarks/results/diagnosis/gripper-myopia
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from diagnose import _env, oracle_actions, versions

from waypoint_rl.bench.runner import git_commit

#: (task, the suite whose set-up it runs, None: the Meta-World preset).
TASKS = (("Lift", "robosuite-paper"), ("pick-place-v3", None))


def episode(env: Any, seed: int, actions: list[np.ndarray]) -> tuple[float, float, bool]:
    """(first segment's return, whole return, success) of ``actions`` from ``reset(seed)``."""
    env.reset(seed=seed)
    rewards, info = [], {}
    for a in actions:
        _, r, _, _, info = env.step(np.asarray(a, dtype=np.float32))
        rewards.append(float(r))
    return rewards[0], float(sum(rewards)), bool(info["success"])


def probe(task: str, suite: str | None, seeds: list[int]) -> list[dict[str, Any]]:
    env = _env(task, suite=suite)
    rows = []
    for tail in ("centre", "scripted"):
        for grip in ("scripted", "flipped"):
            runs = []
            for seed in seeds:
                _, info = env.reset(seed=seed)
                script = oracle_actions(task, info["context"], env)
                g = script[0, -1] if grip == "scripted" else -script[0, -1]
                first = np.r_[script[0, :-1], g]
                if tail == "centre":
                    later = [np.r_[np.zeros(script.shape[1] - 1), g] for _ in script[1:]]
                else:
                    later = [np.r_[a[:-1], g] for a in script[1:]]
                runs.append(episode(env, seed, [first, *later]))
            own, whole, success = (np.array(v, dtype=float) for v in zip(*runs, strict=True))
            rows.append(
                {
                    "task": task,
                    "suite": suite,
                    "tail": tail,
                    "first_gripper": grip,
                    "first_gripper_command": float(np.sign(g)),
                    "own_return": float(own.mean()),
                    "whole_return": float(whole.mean()),
                    "success": float(success.mean()),
                    "seeds": seeds,
                }
            )
    env.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default=",".join(t for t, _ in TASKS))
    p.add_argument("--seeds", default="0,1,2", help="comma list of reset seeds")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/diagnosis/gripper-myopia"))
    a = p.parse_args(argv)
    known = dict(TASKS)
    tasks = [t for t in a.tasks.split(",") if t]
    for t in tasks:
        if t not in known:
            p.error(f"--tasks: {t!r} is not one of {sorted(known)}")
    try:
        seeds = [int(s) for s in a.seeds.split(",") if s]
    except ValueError:
        p.error(f"--seeds: expected a comma list of integers, got {a.seeds!r}")
    warnings.filterwarnings("ignore")
    t0 = time.time()
    rows = [r for t in tasks for r in probe(t, known[t], seeds)]
    command = " ".join([".venv/bin/python benchmarks/gripper_myopia.py", *(argv or sys.argv[1:])])
    lines = [
        "# Gripper myopia: the first waypoint's own return against the whole return",
        "",
        f"Command: `{command}`  ",
        "The scripted first waypoint with its gripper as scripted and flipped, then the tail "
        "the learner runs in that waypoint's phase (`centre`: the later waypoints at the centre "
        "of their box, the first one's gripper held) or the scripted later waypoints with the "
        f"first one's gripper (`scripted`); means over reset seeds {seeds}.  ",
        f"Wall time {time.time() - t0:.0f} s. Git: {json.dumps(git_commit())}. "
        f"Versions: {json.dumps(versions())}.",
        "",
        "| task | tail | first gripper | own return (first segment) | whole return | success |",
        "|---|---|---|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['tail']} | {r['first_gripper']} "
            f"({'closed' if r['first_gripper_command'] > 0 else 'open'}) | "
            f"{r['own_return']:.2f} | {r['whole_return']:.2f} | {r['success']:.0%} |"
        )
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "gripper_myopia.md").write_text("\n".join(lines) + "\n")
    (a.out / "gripper_myopia.json").write_text(
        json.dumps({"command": command, "rows": rows}, indent=1)
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
