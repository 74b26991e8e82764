"""An ablation table from ``benchmarks/diagnose.py`` runs: one row per set-up, one change at
a time, each with its evaluation success per task (mean over seeds, and per seed) and
rliable's probability of improvement over the row before (stratified bootstrap 95 % CI over
the common tasks and seeds).

Reproduce (each ``ROW=DIR`` is a diagnose ``--out`` folder, in ablation order)::

    .venv/bin/python benchmarks/ablation.py paper=benchmarks/results/diagnosis \\
        random-starts=benchmarks/results/ablation/random-starts --out benchmarks/results/ablation
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def load(folder: Path) -> dict[str, Any]:
    data = json.loads((folder / "diagnosis.json").read_text())
    return {"meta": data["meta"], "runs": data["runs"]}


def scores(row: dict[str, Any], tasks: list[str], seeds: list[int]) -> np.ndarray:
    """(seeds, tasks) evaluation success."""
    by = {(r["task"], r["seed"]): r["eval_success"] for r in row["runs"]}
    return np.array([[by[(t, s)] for t in tasks] for s in seeds], dtype=float)


def improvement(x: np.ndarray, y: np.ndarray, reps: int = 2000) -> tuple[float, float, float]:
    """P(x > y) (ties count half) with rliable's stratified bootstrap interval."""
    from rliable import library as rly
    from rliable import metrics

    point, ci = rly.get_interval_estimates(
        {"pair": (x, y)},
        metrics.probability_of_improvement,
        reps=reps,
        random_state=np.random.RandomState(0),
    )
    return (
        float(np.squeeze(point["pair"])),
        float(np.squeeze(ci["pair"][0])),
        float(np.squeeze(ci["pair"][1])),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rows", nargs="+", metavar="NAME=DIR")
    p.add_argument("--out", default="benchmarks/results/ablation")
    args = p.parse_args(argv)
    rows = []
    for spec in args.rows:
        name, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"rows: expected NAME=DIR, got {spec!r}")
        rows.append((name, load(Path(folder))))
    tasks = list(dict.fromkeys(r["task"] for r in rows[0][1]["runs"]))
    seeds = sorted({r["seed"] for r in rows[0][1]["runs"]})
    for name, row in rows:
        have = {(r["task"], r["seed"]) for r in row["runs"]}
        missing = [(t, s) for t in tasks for s in seeds if (t, s) not in have]
        if missing:
            raise SystemExit(f"{name}: no runs for {missing} (every row needs the same runs)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = " ".join([".venv/bin/python", "benchmarks/ablation.py", *sys.argv[1:]])
    lines = [
        "# Ablation: one change at a time",
        "",
        f"Command: `{command}`  ",
        f"Seeds {seeds}; evaluation success of the greedy plan on 50 seeded episodes per run. "
        "P(improvement): rliable's probability that a run of the row beats a run of the row "
        "before (and of the first row) on a random task (ties count half), 95 % "
        "stratified-bootstrap interval.",
        "",
        "| row | settings | "
        + " | ".join(tasks)
        + " | mean | P(improvement) over the row before | over the first row |",
        "|---|---|" + "---:|" * len(tasks) + "---:|---:|---:|",
    ]
    previous = first = None
    for name, row in rows:
        x = scores(row, tasks, seeds)
        cells = []
        for j in range(len(tasks)):
            per_seed = ", ".join(f"{100 * v:.0f}" for v in x[:, j])
            cells.append(f"{100 * x[:, j].mean():.0f} % ({per_seed})")
        poi = base = "—"
        if previous is not None:
            pt, lo, hi = improvement(x, previous)
            poi = f"{pt:.2f} [{lo:.2f}, {hi:.2f}]"
            pt, lo, hi = improvement(x, first)
            base = f"{pt:.2f} [{lo:.2f}, {hi:.2f}]"
        else:
            first = x
        settings = json.dumps(row["meta"].get("settings") or {})
        lines.append(
            f"| {name} | `{settings}` | "
            + " | ".join(cells)
            + f" | {100 * x.mean():.0f} % | {poi} | {base} |"
        )
        previous = x
    text = "\n".join(lines) + "\n"
    (out / "ablation.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
