"""An ablation table from ``benchmarks/diagnose.py`` runs or bench sweeps: one row per
set-up, one change at a time, each with its evaluation success per task (mean over seeds,
and per seed) and rliable's probability of improvement over the row before (stratified
bootstrap 95 % CI over the common tasks and seeds). A bench row's settings name its commits
and CPU models, and the table says so when its rows ran on more than one CPU model.

Reproduce (each row is ``NAME=DIR``, a diagnose ``--out`` folder, or
``NAME=FILE.jsonl:AGENT``, that agent's finished runs in a bench results file; in ablation
order; every row uses the first row's tasks and seeds)::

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


def load(source: str) -> dict[str, Any]:
    """A row: a diagnose folder, or ``FILE.jsonl:AGENT`` of a bench results file."""
    path, sep, agent = source.rpartition(":")
    if sep and path.endswith(".jsonl"):
        from waypoint_rl.bench.results import read_records

        records = [r for r in read_records(path) if r["agent"] == agent and r["status"] == "ok"]
        if not records:
            raise SystemExit(f"{source}: no finished runs of agent {agent!r} in {path}")
        overrides = {json.dumps(r["config"].get("overrides") or {}) for r in records}
        commits = sorted({(r.get("git") or {}).get("commit") or "?" for r in records})
        runs = [
            {"task": r["task"], "seed": r["seed"], "eval_success": r["eval"]["success_rate"]}
            for r in records
        ]
        meta = {"settings": {"bench": f"{path}:{agent}", "overrides": sorted(overrides)}}
        meta["settings"]["commits"] = [c[:7] for c in commits]
        meta["settings"]["cpus"] = sorted(
            {(r.get("machine") or {}).get("cpu_model") or "?" for r in records}
        )
        return {"meta": meta, "runs": runs}
    data = json.loads((Path(source) / "diagnosis.json").read_text())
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
    p.add_argument(
        "--tasks",
        help="comma-separated: only these tasks (e.g. those whose set-up every row shares)",
    )
    p.add_argument("--out", default="benchmarks/results/ablation")
    args = p.parse_args(argv)
    rows = []
    for spec in args.rows:
        name, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"rows: expected NAME=DIR or NAME=FILE.jsonl:AGENT, got {spec!r}")
        rows.append((name, load(folder)))
    tasks = list(dict.fromkeys(r["task"] for r in rows[0][1]["runs"]))
    if args.tasks:
        wanted = [t for t in args.tasks.split(",") if t]
        unknown = [t for t in wanted if t not in tasks]
        if unknown:
            raise SystemExit(f"--tasks: {unknown} not among the first row's tasks {tasks}")
        tasks = wanted
    seeds = sorted({r["seed"] for r in rows[0][1]["runs"]})
    for name, row in rows:
        have = {(r["task"], r["seed"]) for r in row["runs"]}
        row["runs"] = [r for r in row["runs"] if r["seed"] in seeds and r["task"] in tasks]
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
    cpus = sorted(
        {c for _, row in rows for c in (row["meta"].get("settings") or {}).get("cpus", [])}
    )
    if len(cpus) > 1:
        lines += [
            "",
            f"The rows ran on {len(cpus)} CPU models ({', '.join(cpus)}). A simulation's "
            "floating point can depend on the CPU (robosuite's does: the same learner and seed "
            "return differently from the first episode), so a difference between rows on "
            "different CPUs is not only a difference between their settings.",
        ]
    text = "\n".join(lines) + "\n"
    (out / "ablation.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
