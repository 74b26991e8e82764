"""What each training phase of a bench run earned: success rate and mean return by block.

Reads finished records of bench results files (``waypoint-rl bench``), selects runs by
``--agents``, ``--tasks`` and ``--seeds``, and prints one markdown row per run and block of
``--block`` training episodes (default: the run's episodes per waypoint, i.e. one row per
waypoint's phase): the training episodes' success rate and mean return. These are the
records' own ``train.successes`` and ``train.returns``; nothing is re-run.

Reproduce (the numbers the README quotes)::

    .venv/bin/python benchmarks/train_phases.py \\
        benchmarks/results/metaworld-push-success-prefix.jsonl \\
        benchmarks/results/metaworld-push-object-goal-prefix.jsonl --agents ours
    .venv/bin/python benchmarks/train_phases.py benchmarks/results/robosuite-paper-prefix.jsonl \\
        --tasks Lift --block 25
    .venv/bin/python benchmarks/train_phases.py benchmarks/results/robosuite-paper-prefix.jsonl \\
        benchmarks/results/robosuite-paper.jsonl --tasks DoorSimple --seeds 0 --block 50
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np


def _names(text: str | None) -> set[str] | None:
    return None if text is None else {x for x in text.split(",") if x}


def blocks(record: dict[str, Any], block: int | None) -> list[dict[str, Any]]:
    """The run's training episodes in blocks of ``block`` (default: its episodes per
    waypoint): first and last episode, success rate, mean return."""
    successes = np.asarray(record["train"]["successes"], dtype=bool)
    returns = np.asarray(record["train"]["returns"], dtype=np.float64)
    size = block or int(record["config"]["agent"].get("episodes_per_waypoint") or len(returns))
    return [
        {
            "first": a,
            "last": min(a + size, len(returns)) - 1,
            "success": float(successes[a : a + size].mean()),
            "mean_return": float(returns[a : a + size].mean()),
        }
        for a in range(0, len(returns), size)
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="+", help="bench results files (JSONL)")
    p.add_argument("--agents", default=None, help="comma-separated agents (default: all)")
    p.add_argument("--tasks", default=None, help="comma-separated tasks (default: all)")
    p.add_argument("--seeds", default=None, help="comma-separated seeds (default: all)")
    p.add_argument(
        "--block",
        type=int,
        default=None,
        help="episodes per row (default: each run's episodes per waypoint)",
    )
    args = p.parse_args(argv)
    if args.block is not None and args.block < 1:
        raise SystemExit(f"--block: expected a positive integer, got {args.block}")
    from waypoint_rl.bench.results import read_records

    agents, tasks, seeds = _names(args.agents), _names(args.tasks), _names(args.seeds)
    print("| file | task | agent | seed | episodes | training success | mean return |")
    print("|---|---|---|---:|---|---:|---:|")
    for path in args.results:
        for r in read_records(path):
            if r.get("status") != "ok" or (agents is not None and r["agent"] not in agents):
                continue
            if (tasks is not None and r["task"] not in tasks) or (
                seeds is not None and str(r["seed"]) not in seeds
            ):
                continue
            for b in blocks(r, args.block):
                print(
                    f"| {path} | {r['task']} | {r['agent']} | {r['seed']} | "
                    f"{b['first']}-{b['last']} | {100 * b['success']:.1f} % | "
                    f"{b['mean_return']:.1f} |"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
