"""Myopia: does a waypoint's own return point to a waypoint the rest of the task can use?

Algorithm 1 learns waypoint 1 on the return of the trajectory executed so far (waypoint 1
alone), then freezes it. That is safe when the first waypoints that earn most on their own
are ones the later waypoints can finish from, and fails when they are not. This probe
measures which case a task is, without any learner: it sweeps the first waypoint over a grid
of its box (each point from the same seeded reset), and for each records

- its own return (what waypoint 1's learner is trained on), and
- whether the task succeeds when the scripted later waypoints (``diagnose.ORACLES``) follow it.

It reports, per task, the own return of the scripted first waypoint, the best own return on
the grid, how many grid points come within ``--near`` of that best (the plateau a learner of
the own return cannot tell apart), and how often the scripted rest succeeds after the top
own-return points versus after all points. Where the top points fail and other points
succeed, the first waypoint cannot be learned from its own return: the task needs the later
return (look-ahead).

    .venv/bin/python benchmarks/myopia.py --out benchmarks/results/diagnosis/myopia
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from diagnose import _env, oracle_actions, versions

from waypoint_rl.bench.runner import git_commit

TASKS = ("button-press-topdown-v3", "push-v3", "drawer-open-v3", "pick-place-v3")


def probe(task: str, grid: int, seeds: list[int], near: float) -> dict[str, Any]:
    env = _env(task)
    axis = np.linspace(-1.0, 1.0, grid)
    rows = []
    for seed in seeds:
        _, info = env.reset(seed=seed)
        scripted = oracle_actions(task, info["context"], env)
        grip = scripted[0, 3]
        for x, y, z in itertools.product(axis, axis, axis):
            first = np.array([x, y, z, grip], dtype=np.float32)
            _, info = env.reset(seed=seed)
            _, own, *_ = env.step(first)
            for a in scripted[1:]:
                _, _, _, _, info = env.step(a.astype(np.float32))
            rows.append((seed, float(own), bool(info["success"])))
        _, info = env.reset(seed=seed)
        _, own_scripted, *_ = env.step(scripted[0].astype(np.float32))
        rows.append((seed, float(own_scripted), None))
    env.close()
    out = {"task": task, "per_seed": []}
    for seed in seeds:
        grid_rows = [(o, s) for sd, o, s in rows if sd == seed and s is not None]
        scripted_own = next(o for sd, o, s in rows if sd == seed and s is None)
        own = np.array([o for o, _ in grid_rows])
        succ = np.array([s for _, s in grid_rows])
        best = float(own.max())
        top = own >= best - near * abs(best)
        out["per_seed"].append(
            {
                "seed": seed,
                "scripted_own_return": scripted_own,
                "best_own_return": best,
                "plateau_points": int(top.sum()),
                "grid_points": len(own),
                "success_after_plateau": float(succ[top].mean()),
                "success_after_any": float(succ.mean()),
                "success_after_best": bool(succ[int(own.argmax())]),
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default=",".join(TASKS))
    p.add_argument("--grid", type=int, default=9, help="grid points per coordinate")
    p.add_argument("--seeds", default="0,1,2", help="reset seeds")
    p.add_argument("--near", type=float, default=0.02, help="plateau: within this fraction")
    p.add_argument("--out", default="benchmarks/results/diagnosis/myopia")
    a = p.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    git = git_commit(Path(__file__).resolve().parent)  # the tree the probe starts from
    t0 = time.time()
    results = [probe(t, a.grid, seeds, a.near) for t in a.tasks.split(",")]
    meta = {
        "command": " ".join(["benchmarks/myopia.py", *(sys.argv[1:] if argv is None else argv)]),
        "grid": a.grid,
        "seeds": seeds,
        "near": a.near,
        "wall_seconds": time.time() - t0,
        "git": git,
        "versions": versions(),
    }
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({"meta": meta, "tasks": results}, indent=1))
    lines = [
        "# Myopia: what the first waypoint's own return says",
        "",
        f"Command: `.venv/bin/python {meta['command']}`  ",
        f"The first waypoint on a {a.grid}³ grid of its box (normalised [-1, 1], the scripted "
        "gripper command), from the same seeded reset, each followed by the scripted later "
        "waypoints. 'Own return': the return of the first waypoint alone (what Algorithm 1 "
        f"learns it on). 'Plateau': the grid points within {a.near:.0%} of the best own "
        "return. Git: "
        f"{json.dumps(meta['git'])}. Versions: {json.dumps(meta['versions'])}.",
        "",
        "| task | seed | own return, scripted | best own return | plateau points | "
        "success after the plateau | success after any point | success after the best |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        for s in r["per_seed"]:
            lines.append(
                f"| {r['task']} | {s['seed']} | {s['scripted_own_return']:.1f} | "
                f"{s['best_own_return']:.1f} | {s['plateau_points']} of {s['grid_points']} | "
                f"{s['success_after_plateau']:.0%} | {s['success_after_any']:.0%} | "
                f"{'yes' if s['success_after_best'] else 'no'} |"
            )
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
