"""Run folders of ``waypoint-rl train``: the per-episode metrics CSV and the learning curve.

A run folder holds ``config.json``, ``metrics.csv`` (:data:`METRIC_FIELDS`, one row per
episode, rewritten atomically on resume), TensorBoard events under ``tb/`` (with the ``sb3``
extra), checkpoints under ``checkpoints/``, the final ``agent.zip``, ``eval.json``,
``learning_curve.png`` (with matplotlib, the ``bench`` extra), ``frame_strip.png``
(:func:`waypoint_rl.video.record_strip`) and, after ``waypoint-rl eval RUN --video``,
``rollouts.mp4`` and ``rollouts.gif``.

Example:
    >>> from pathlib import Path
    >>> from waypoint_rl.runs import read_metrics, plot_learning_curve
    >>> rows = read_metrics(Path("runs/MetaWorld-push-v3-T2-seed0/metrics.csv"))
    >>> plot_learning_curve(rows, Path("curve.png"), "push-v3")
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

#: The columns of ``metrics.csv``.
METRIC_FIELDS = [
    "episode",
    "waypoint",
    "phase",
    "member",
    "return",
    "success",
    "low_level_steps",
    "total_low_level_steps",
    "waypoints_executed",
    "seed",
    "wall_time_s",
]


def plot_learning_curve(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Return and success rate per episode (rolling means), a line where each waypoint began.
    Needs matplotlib (the ``bench`` extra)."""
    from waypoint_rl._extras import require

    matplotlib = require("matplotlib", "bench", "the learning curve (learning_curve.png)")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = np.array([int(r["episode"]) for r in rows])
    returns = np.array([float(r["return"]) for r in rows])
    success = np.array([str(r["success"]) in ("True", "1", "true") for r in rows], dtype=float)
    waypoint = np.array([int(r["waypoint"]) for r in rows])
    w = max(1, min(20, len(rows) // 10))
    kernel = np.ones(w) / w
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(episodes, returns, color="0.8", lw=0.8, label="return")
    if len(rows) >= w:
        ax.plot(
            episodes[w - 1 :],
            np.convolve(returns, kernel, "valid"),
            lw=2,
            label=f"return ({w}-ep mean)",
        )
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax2 = ax.twinx()
    if len(rows) >= w:
        ax2.plot(
            episodes[w - 1 :],
            np.convolve(success, kernel, "valid"),
            color="tab:green",
            lw=1.5,
            label="success rate",
        )
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_ylabel("success rate", color="tab:green")
    for i in np.flatnonzero(np.diff(waypoint)) + 1:
        ax.axvline(episodes[i], color="tab:red", ls="--", lw=1)
        ax.text(
            episodes[i],
            ax.get_ylim()[1],
            f" waypoint {waypoint[i]}",
            color="tab:red",
            va="top",
            fontsize=8,
        )
    ax.set_title(title)
    lines = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax.legend(lines, [line.get_label() for line in lines], loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def read_metrics(path: Path) -> list[dict[str, Any]]:
    """The rows of a metrics CSV (none if it does not exist yet)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write_metrics(path: Path, rows: list[dict[str, Any]]) -> None:
    """Writes ``rows`` as the whole metrics CSV, atomically (a temporary file renamed)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
