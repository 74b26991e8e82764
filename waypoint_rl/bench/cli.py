"""``waypoint-rl bench`` and ``waypoint-rl report``: their arguments and handlers.

    waypoint-rl bench --suite metaworld-learning --agents ours,sac,ppo --seeds 3 \\
        --workers 2 --out results.jsonl [--episodes K | --episodes-per-waypoint K] \\
        [--eval-episodes E] [--tasks reach-v3,push-v3] [--set ours.n_members=5] \\
        [--success any|final] [--backend process|ray] [--address ADDR] [--no-strips]
    waypoint-rl bench --list
    waypoint-rl bench merge a.jsonl b.jsonl --out all.jsonl [--agents ours-paper,sac-wp]
    waypoint-rl report results.jsonl [more.jsonl ...] --out report/ [--one-leaderboard] \\
        [--pool-task-names]

``waypoint_rl.cli.main`` registers both with :func:`add_parsers` and hands them to
:func:`dispatch`. Imports stay inside the handlers so ``waypoint-rl --help`` is fast.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from typing import Any

#: The subcommands this module owns.
COMMANDS = ("bench", "report")


def add_parsers(sub: Any) -> None:
    """Add the ``bench`` and ``report`` subparsers to ``sub`` (an argparse subparsers
    action)."""
    p = sub.add_parser(
        "bench",
        help="run a benchmark suite: tasks x agents x seeds, resumable",
        description="Train and evaluate every (task, agent, seed) of a suite in parallel, "
        "appending one JSON line per finished run to --out; runs already there are skipped "
        "and failed ones retried, so rerunning the same command resumes a sweep.",
    )
    p.add_argument(
        "action",
        nargs="?",
        choices=("merge",),
        help="merge: copy the finished runs of the SOURCES files into --out, each record "
        "with its own provenance (plus where it was merged from)",
    )
    p.add_argument("sources", nargs="*", metavar="SOURCES", help="merge: results files")
    p.add_argument("--suite", help="a suite of the suites file (see --list)")
    p.add_argument("--list", action="store_true", help="list the suites and exit")
    p.add_argument("--suites-file", help="a suites TOML file instead of the packaged one")
    p.add_argument(
        "--agents", help="comma-separated agents (default: the suite's, else every agent)"
    )
    p.add_argument(
        "--seeds",
        help="a count N (seeds 0..N-1) or a comma list: 0,1,2 (a single seed: 5,); default: "
        "the suite's count",
    )
    p.add_argument("--tasks", help="comma-separated subset of the suite's tasks")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--episodes", type=int, help="training episodes of every run")
    budget.add_argument(
        "--episodes-per-waypoint",
        type=int,
        help="training episodes per waypoint (a task gets num_waypoints x this)",
    )
    p.add_argument("--eval-episodes", type=int, help="evaluation episodes per run")
    p.add_argument(
        "--success",
        choices=("any", "final"),
        help="when an episode counts as a success, for every task: any (at any low-level "
        "step, as Meta-World scores it) or final (at its last step); default: the suites "
        "file's success (a task or suite key), else any. Part of each run's config, so runs "
        "under the two rules are kept apart",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel runs (default: the CPU count; 0: one at a time in this process)",
    )
    p.add_argument("--out", help="the results file (JSONL), created or resumed")
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument(
        "--address",
        help="--backend ray: the cluster (default: start a local one; 'auto': a running one)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="AGENT.KEY=VALUE",
        help=(
            "an agent hyperparameter, e.g. --set ours.n_members=5 (repeatable; JSON values; "
            "a key the agent does not take is refused before any run starts)"
        ),
    )
    p.add_argument("--dry-run", action="store_true", help="show what would run, run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-strips",
        action="store_true",
        help="render no frame strips (by default every ours / ours-paper run leaves one of its "
        "greedy plan on its first evaluation episode in OUT-strips/, which the report shows)",
    )
    p.add_argument(
        "--allow-dirty",
        action="store_true",
        help="write into this checkout's benchmarks/results/ although the tree has "
        "uncommitted changes (refused otherwise; every record keeps the diff's hash)",
    )
    p.set_defaults(bench_parser=p)

    p = sub.add_parser(
        "report",
        help="leaderboard report (Markdown + self-contained HTML) of bench results",
        description="Aggregate bench results into DIR/report.md, DIR/report.html (no network "
        "needed to view it) and the PNGs: leaderboard (IQM with stratified bootstrap CIs), "
        "per-task tables, probability of improvement, sample-efficiency curves, wall-clock "
        "and the provenance of every number.",
    )
    p.add_argument("results", nargs="+", help="results files written by waypoint-rl bench")
    p.add_argument("--out", required=True, metavar="DIR", help="the report folder")
    p.add_argument("--reps", type=int, default=10_000, help="bootstrap replications (aggregates)")
    p.add_argument(
        "--poi-reps", type=int, default=2_000, help="bootstrap replications (improvement)"
    )
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument(
        "--reference", default="ours", help="agent compared with every other (default: ours)"
    )
    p.add_argument("--title")
    p.add_argument(
        "--suites-file",
        help="the suites file whose published reference numbers the report compares with "
        "(default: the packaged one)",
    )
    p.add_argument(
        "--one-leaderboard",
        action="store_true",
        help="one leaderboard over every training budget (default: one per budget where a "
        "task ran at several); each agent's label keeps its budget",
    )
    p.add_argument(
        "--pool-task-names",
        action="store_true",
        help="treat runs of one task name as one task: refused, listing the fields that "
        "differ, where a name ran in several set-ups (default: each set-up is a task)",
    )
    p.set_defaults(bench_parser=p)


def dispatch(
    args: argparse.Namespace, parser: argparse.ArgumentParser, argv: list[str] | None = None
) -> int:
    """Run the ``bench`` or ``report`` command of parsed ``args`` (``argv``: the command
    line, recorded in results and reports; default ``sys.argv``). Argument errors exit
    through ``parser.error`` (status 2) naming the argument."""
    command = shlex.join(["waypoint-rl", *(sys.argv[1:] if argv is None else argv)])
    parser = getattr(args, "bench_parser", parser)  # errors show the subcommand's usage
    try:
        if args.command == "bench":
            return cmd_bench(args, parser, command)
        return cmd_report(args, command)
    except (ValueError, FileNotFoundError, ImportError) as e:
        parser.error(str(e))
    except RuntimeError as e:  # e.g. the results file is locked by another sweep
        print(f"waypoint-rl {args.command}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.command == "bench":
            print(
                f"\ninterrupted: every finished run is in {args.out}; run the same command "
                "again to resume",
                file=sys.stderr,
            )
        return 130
    return 2  # pragma: no cover - parser.error exits


def _split(text: str | None) -> list[str] | None:
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    return items


def cmd_list(suites_file: str | None) -> int:
    """Print every suite: name, description, tasks (T, anchors) and default budgets."""
    from waypoint_rl.bench.suites import load_suites

    for name, s in sorted(load_suites(suites_file).items()):
        agents = ", ".join(s.agents) if s.agents else "all"
        print(f"{name}: {s.description}")
        print(
            f"  defaults: seeds {s.seeds}, eval episodes {s.eval_episodes}, agents {agents}, "
            f"suite_env {s.tasks[0]['suite_env']}"
        )
        for t in s.tasks:
            anchors = ",".join(str(a) for a in t["anchors"]) if t["anchors"] else "workspace"
            rule = f"  success {t['success']}" if "success" in t else ""
            print(
                f"  {t['task']:<28} T={t['num_waypoints']}  anchors {anchors:<22} "
                f"episodes {s.episodes_for(t)}{rule}"
            )
    return 0


def check_override_keys(
    suite: Any, overrides: dict[str, dict[str, Any]], tasks: list[str] | None
) -> None:
    """Refuse, before any run starts, a ``--set`` key that an agent does not take (each
    agent checked on the first task it would run, since the library baselines' keys are the
    same on every task): a typo in an hours-long sweep fails here, not in every run."""
    from waypoint_rl.baselines.registry import hyperparameter_names
    from waypoint_rl.bench.suites import task_spec

    if not overrides:
        return
    selected = [t for t in suite.tasks if tasks is None or t["task"] in tasks]
    if not selected:
        return  # plan_runs names the unknown --tasks
    spec = task_spec(dict(selected[0]))
    for agent, values in overrides.items():
        allowed = hyperparameter_names(agent, spec)
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise ValueError(
                f"--set: unknown key(s) {unknown} for agent {agent!r}; its hyperparameters "
                f"are {allowed}"
            )


def cmd_bench(args: argparse.Namespace, parser: argparse.ArgumentParser, command: str) -> int:
    """``waypoint-rl bench``."""
    from waypoint_rl.bench.runner import (
        known_agent_names,
        parse_overrides,
        parse_seeds,
        plan_runs,
        run_sweep,
    )
    from waypoint_rl.bench.suites import get_suite, list_suites

    if args.list:
        return cmd_list(args.suites_file)
    if args.action == "merge":
        return cmd_merge(args, parser, command)
    if args.sources:
        parser.error(f"unrecognized arguments: {' '.join(args.sources)}")
    if not args.suite:
        parser.error(f"--suite: required (one of {list_suites(args.suites_file)})")
    if not args.out:
        parser.error("--out: required (the results file, e.g. results.jsonl)")
    if args.address and args.backend != "ray":
        parser.error("--address: only with --backend ray")
    suite = get_suite(args.suite, args.suites_file)
    known = known_agent_names()
    agents = _split(args.agents)
    if agents is None:
        agents = list(suite.agents) if suite.agents else list(known)
    if not agents:
        parser.error(f"--agents: expected a comma list of agents among {list(known)}")
    unknown = [a for a in agents if a not in known]
    if unknown:
        parser.error(f"--agents: unknown agent(s) {unknown}; the agents are {list(known)}")
    overrides = parse_overrides(args.set, agents)
    seeds = parse_seeds(args.seeds if args.seeds is not None else suite.seeds)
    check_override_keys(suite, overrides, _split(args.tasks))
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    if args.dry_run:
        from waypoint_rl.bench.results import done_keys, read_records

        runs = plan_runs(
            suite,
            agents,
            seeds,
            episodes=args.episodes,
            episodes_per_waypoint=args.episodes_per_waypoint,
            eval_episodes=args.eval_episodes,
            tasks=_split(args.tasks),
            overrides=overrides,
            success=args.success,
        )
        done = done_keys(read_records(args.out))
        for r in runs:
            state = "done" if r.key in done else "to run"
            print(
                f"{state:<7} {r.describe():<48} episodes {r.episodes:<5} eval {r.eval_episodes}"
                f"  config {r.config_hash}"
            )
        todo = sum(r.key not in done for r in runs)
        print(f"{len(runs)} runs, {len(runs) - todo} done, {todo} to run")
        return 0
    summary = run_sweep(
        suite,
        args.out,
        agents=agents,
        seeds=seeds,
        episodes=args.episodes,
        episodes_per_waypoint=args.episodes_per_waypoint,
        eval_episodes=args.eval_episodes,
        tasks=_split(args.tasks),
        overrides=overrides,
        success=args.success,
        workers=workers,
        backend=args.backend,
        address=args.address,
        progress=not args.no_progress,
        command=command,
        allow_dirty=args.allow_dirty,
        strips=not args.no_strips,
    )
    print(
        f"{summary.planned} runs: {summary.skipped} already done, {summary.ran} ran now, "
        f"{summary.failed} failed -> {summary.out}"
    )
    if summary.failed:
        print(
            f"{summary.failed} runs failed (their error lines, with tracebacks, are in "
            f"{summary.out}); run the same command again to retry them",
            file=sys.stderr,
        )
        return 1
    print(f"report: waypoint-rl report {shlex.quote(str(summary.out))} --out report")
    return 0


def cmd_merge(args: argparse.Namespace, parser: argparse.ArgumentParser, command: str) -> int:
    """``waypoint-rl bench merge SOURCES... --out FILE``."""
    from waypoint_rl.bench.results import merge_results

    if not args.sources:
        parser.error("merge: expected one or more results files to merge")
    if not args.out:
        parser.error("--out: required (the results file to merge into)")
    ignored = [
        f"--{name.replace('_', '-')}"
        for name in (
            "suite",
            "seeds",
            "episodes",
            "episodes_per_waypoint",
            "eval_episodes",
            "success",
        )
        if getattr(args, name) is not None
    ]
    if ignored or args.set:
        parser.error(f"merge: {', '.join(ignored or ['--set'])} do not apply to a merge")
    copied, skipped = merge_results(
        args.sources,
        args.out,
        agents=_split(args.agents),
        tasks=_split(args.tasks),
        command=command,
    )
    print(f"merged {copied} runs into {args.out} ({skipped} already there)")
    return 0


def cmd_report(args: argparse.Namespace, command: str) -> int:
    """``waypoint-rl report``."""
    from waypoint_rl.bench.report import write_report

    paths = write_report(
        args.results,
        args.out,
        reps=args.reps,
        poi_reps=args.poi_reps,
        seed=args.seed,
        reference_agent=args.reference,
        title=args.title,
        command=command,
        suites_file=args.suites_file,
        one_leaderboard=args.one_leaderboard,
        pool_task_names=args.pool_task_names,
    )
    print(f"wrote {paths.markdown}, {paths.html} and {len(paths.images)} PNGs")
    return 0
