"""Benchmarks: suites, a resumable parallel runner, aggregation and leaderboard reports.

From the command line::

    waypoint-rl bench --suite metaworld-learning --agents ours,sac,ppo --seeds 3 \\
        --workers 2 --out results.jsonl
    waypoint-rl report results.jsonl --out report/

From Python:
    >>> from waypoint_rl.bench import run_sweep, write_report
    >>> run_sweep("metaworld-smoke", "results.jsonl", agents=["ours"], seeds=2,
    ...           workers=2)  # doctest: +SKIP
    >>> write_report(["results.jsonl"], "report")  # doctest: +SKIP

Pieces: :mod:`~waypoint_rl.bench.suites` (``suites.toml``: tasks as TaskSpec fields and
default budgets), :mod:`~waypoint_rl.bench.runner` (tasks x agents x seeds on worker
processes or Ray), :mod:`~waypoint_rl.bench.results` (the JSONL file: atomic appends,
resume keys), :mod:`~waypoint_rl.bench.aggregate` (rliable interval estimates, per-task
statistics, curves) and :mod:`~waypoint_rl.bench.report` (Markdown, self-contained HTML,
PNGs).
"""

from waypoint_rl.bench.aggregate import Results, leaderboard, load_results
from waypoint_rl.bench.report import ReportPaths, write_report
from waypoint_rl.bench.results import EVAL_SEED, ResultsWriter, read_records, run_key
from waypoint_rl.bench.runner import RunSpec, SweepSummary, execute_run, plan_runs, run_sweep
from waypoint_rl.bench.suites import Suite, get_suite, list_suites, load_suites

__all__ = [
    "EVAL_SEED",
    "ReportPaths",
    "Results",
    "ResultsWriter",
    "RunSpec",
    "Suite",
    "SweepSummary",
    "execute_run",
    "get_suite",
    "leaderboard",
    "list_suites",
    "load_results",
    "load_suites",
    "plan_runs",
    "read_records",
    "run_key",
    "run_sweep",
    "write_report",
]
