"""Which training path is faster at which hidden width: the fused kernel or matrixmultiply.

``Ensemble.train(kernel="auto")`` (the default) trains through the engine's fused
micro-kernel unless a weight matrix holds more than ``FUSED_MAX_WEIGHTS`` (512 x 512)
entries, and through ``matrixmultiply``'s packed products above that. This script is the
measurement behind that rule: at each hidden width it times ``Ensemble.train`` through
``kernel="fused"``, ``"reference"`` and ``"auto"`` on the same data and the same ensemble
shape, one call of each in turn, and prints each kernel's median time, the reference's
time over the fused kernel's (above 1: the fused kernel is faster) and which path
``"auto"`` takes. The three train bit-for-bit the same ensemble; the script checks that
too.

Set-up: N = 10 members of two hidden layers of the width, input 11 (the timed learner of
``benchmarks/agent_speed.py``), minibatches of 30, the dataset 300 samples; the Adam steps
per call shrink with the width so that each call does about the same work (100 steps at
width 128). One thread (``RAYON_NUM_THREADS=1``, set before the engine loads) unless
``--threads`` says otherwise.

Reproduce (from the repository root)::

    .venv/bin/python benchmarks/kernel_widths.py --json benchmarks/results/kernel_widths.json
    .venv/bin/python benchmarks/kernel_widths.py --widths 64,128 --reps 1   # smoke test
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from typing import Any

KERNELS = ("fused", "reference", "auto")
N_MEMBERS, INPUT_DIM, BATCH, DATASET, STEPS_AT_128 = 10, 11, 30, 300, 100


def steps_for(width: int) -> int:
    """Adam steps per call at ``width``: about the multiply-adds of 100 steps at 128."""
    return max(5, round(STEPS_AT_128 * (128 / width) ** 2))


def auto_path(width: int) -> str:
    """The path ``kernel="auto"`` takes at ``width``, by the engine's own threshold."""
    widest = max(INPUT_DIM * width, width * width)
    return "reference" if widest > fused_max_weights() else "fused"


def fused_max_weights() -> int:
    """The engine's threshold (``rust/ensemble.rs``), read from the engine itself."""
    from waypoint_rl._core import FUSED_MAX_WEIGHTS

    return int(FUSED_MAX_WEIGHTS)


def measure(width: int, reps: int, seed: int) -> dict[str, Any]:
    import numpy as np

    from waypoint_rl._core import Ensemble

    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (DATASET, INPUT_DIM)).astype(np.float32)
    y = rng.normal(size=DATASET).astype(np.float32)
    steps = steps_for(width)
    ens = {
        k: Ensemble(
            INPUT_DIM, seed=seed, n_members=N_MEMBERS, hidden=[width, width], batch_size=BATCH
        )
        for k in KERNELS
    }
    times: dict[str, list[float]] = {k: [] for k in KERNELS}
    for rep in range(reps + 1):  # the first round warms up
        for k in KERNELS:
            t0 = time.perf_counter()
            ens[k].train(x, y, steps, kernel=k)
            if rep:
                times[k].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    preds = [ens[k].predict_members(x[:50]) for k in KERNELS]
    return {
        "width": width,
        "steps": steps,
        "seconds": med,
        "reference_over_fused": med["reference"] / med["fused"],
        "auto_path": auto_path(width),
        "identical": all(np.array_equal(preds[0], p) for p in preds[1:]),
    }


def versions() -> dict[str, Any]:
    import numpy as np

    from waypoint_rl import _core
    from waypoint_rl.bench.runner import git_commit, machine_info

    out: dict[str, Any] = {"numpy": np.__version__, "kernel_variant": _core.kernel_variant()}
    try:
        from importlib.metadata import version

        out["waypoint_rl"] = version("waypoint_rl")
    except Exception:  # not installed yet is a valid state to report
        out["waypoint_rl"] = "not installed"
    return {"versions": out, "machine": machine_info(), "git": git_commit()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--widths", default="64,128,256,512,768,1024", help="hidden widths")
    parser.add_argument("--reps", type=int, default=5, help="timed calls per kernel and width")
    parser.add_argument("--threads", type=int, default=1, help="RAYON_NUM_THREADS")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="write the results here as JSON")
    args = parser.parse_args(argv)
    try:
        widths = [int(w) for w in args.widths.split(",")]
    except ValueError:
        parser.error(f"--widths: expected comma-separated integers, got {args.widths!r}")
    if not widths or min(widths) < 1:
        parser.error(f"--widths: expected positive widths, got {args.widths!r}")
    if args.reps < 1:
        parser.error(f"--reps: expected at least 1, got {args.reps}")
    if args.threads < 1:
        parser.error(f"--threads: expected at least 1, got {args.threads}")
    if "waypoint_rl._core" in sys.modules:  # pragma: no cover (imported as a module)
        raise RuntimeError("set RAYON_NUM_THREADS before waypoint_rl._core is imported")
    os.environ["RAYON_NUM_THREADS"] = str(args.threads)

    config = {
        "widths": widths,
        "reps": args.reps,
        "threads": args.threads,
        "seed": args.seed,
        "n_members": N_MEMBERS,
        "input_dim": INPUT_DIM,
        "batch_size": BATCH,
        "dataset": DATASET,
        "steps": {str(w): steps_for(w) for w in widths},
        "fused_max_weights": fused_max_weights(),
    }
    command = " ".join([".venv/bin/python", "benchmarks/kernel_widths.py", *sys.argv[1:]])
    print(f"Command: {command}")
    print(f"config: {json.dumps(config)}")
    meta = versions()
    print(f"versions: {json.dumps(meta['versions'])}; python {platform.python_version()}")
    print(f"machine: {json.dumps(meta['machine'])}; git: {json.dumps(meta['git'])}")
    rows = [measure(w, args.reps, args.seed) for w in widths]
    print()
    print(
        "| hidden width | Adam steps | fused s | reference s | auto s | reference / fused "
        "| auto takes | same ensemble |"
    )
    print("|---:|---:|---:|---:|---:|---:|---|---|")
    for r in rows:
        s = r["seconds"]
        print(
            f"| {r['width']} | {r['steps']} | {s['fused']:.4f} | {s['reference']:.4f} | "
            f"{s['auto']:.4f} | {r['reference_over_fused']:.2f} | {r['auto_path']} | "
            f"{r['identical']} |"
        )
    print(f"\nmedians of {args.reps} timed calls per kernel, one call of each in turn")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"command": command, "config": config, **meta, "rows": rows}, fh, indent=1)
        print(f"wrote {args.json}")
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
