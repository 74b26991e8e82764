"""Aggregation of benchmark results: leaderboard, per-task statistics, probability of
improvement, sample-efficiency curves, wall-clock and provenance. Pure computation; the
writers are in :mod:`waypoint_rl.bench.report`.

Interval estimates across tasks use rliable (stratified bootstrap over runs,
``rliable.library.get_interval_estimates``) with fixed seeds, so a report is reproducible;
per-task intervals are Student-t intervals over seeds; the statistics themselves (t
intervals, means, standard errors) are :mod:`waypoint_rl.stats`'s.

Example:
    >>> from waypoint_rl.bench.aggregate import load_results, leaderboard
    >>> results = load_results(["results.jsonl"])  # doctest: +SKIP
    >>> [row.label for row in leaderboard(results, reps=2000)]  # doctest: +SKIP
    ['ours', 'sac', 'ppo']
"""

from __future__ import annotations

import contextlib
import math
import warnings
import zlib
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_rl._extras import require
from waypoint_rl.bench.results import canonical_json, read_records, run_key
from waypoint_rl.stats import mean_of, mean_se, standard_error, t_interval


def _rliable(what: str) -> tuple[Any, Any]:
    """rliable's ``library`` and ``metrics`` modules (the ``bench`` extra)."""
    return require("rliable.library", "bench", what), require("rliable.metrics", "bench", what)


#: The agent the probability of improvement is computed for, against every other one.
REFERENCE_AGENT = "ours"


# ---------------------------------------------------------------------------- loading
class _Missing:
    """A key a config does not have (shown as ``—``)."""

    def __repr__(self) -> str:
        return "—"


#: A key absent from a config: differs from every value, shown as ``—``.
MISSING: Any = _Missing()

#: Agent-config keys that restate the run's training budget (total episodes, episodes per
#: waypoint). They are part of a run's identity through its budget (episodes per waypoint),
#: so agent configurations are never told apart by them. The schedule keys ``ours`` derives
#: from the budget (``random_episodes``, ``thompson_episodes``, ``noise_episodes``,
#: ``reset_until``: :func:`waypoint_rl.agent.scaled_schedule`) are kept: configurations are
#: compared within one budget, where they differ only if the schedule itself does.
BUDGET_KEYS = ("budget", "episodes_per_waypoint")


@dataclass
class AgentConfigs:
    """An agent that ran in several configurations at one budget: its labels and the
    settings that tell them apart."""

    agent: str
    budget: float | None  # episodes per waypoint; None when the report has one budget
    labels: list[str]
    keys: list[str]


@dataclass
class Results:
    """The runs of one or more results files.

    A run's task is its whole set-up (:func:`task_setup`: the task part of its config and
    its evaluation protocol), not its name; an agent is its name, overrides and resolved
    config at one budget (episodes per waypoint). Runs of different set-ups, configurations
    or budgets never share a row.

    Attributes:
        runs: the latest ``"ok"`` record of every run key and resolved agent config (one
            per task set-up, agent configuration and seed: a run repeated under another
            suite counts once, the later one), each a copy with ``"task_name"`` (the task's
            name), ``"task"`` (its label: the name, or where the name has several set-ups
            ``name [field=value; ...]`` with the fields that differ), ``"per_waypoint"``
            (training episodes per waypoint), ``"budget_group"`` (that, where some task ran
            at several budgets; else None) and ``"label"`` (the agent's name, plus
            ``(key=value, ...)`` where it ran in several configurations at one budget, plus
            ``[K/wp]`` where the runs have several budgets) and ``"_source"`` (the results
            file it was read from: a strip's path is relative to its folder) added.
        failures: the latest ``"error"`` record of every key that has no ``"ok"`` one (copies,
            labelled likewise).
        records: every record read, in order (``ok``, ``error``, any other).
        tasks: the task labels, grouped by name in first-seen order; ``labels``: the agent
            labels, in first-seen order.
        sources: the files read.
        task_names: task label -> task name.
        task_differences: for every name with several set-ups, field -> the value of each
            of its set-ups (as shown, in the order of ``tasks``).
        budgets: the training budgets (episodes per waypoint) of the runs, ascending.
        budget_groups: the budgets that get a leaderboard each (ascending), or ``[None]``
            when every task has a single budget (one leaderboard).
        agent_configs: the agents run in several configurations at one budget.
        duplicates: runs dropped as repeats of a later one (same set-up, configuration and
            seed under another suite).
    """

    runs: list[dict[str, Any]]
    failures: list[dict[str, Any]]
    records: list[dict[str, Any]]
    tasks: list[str]
    labels: list[str]
    sources: list[str] = field(default_factory=list)
    task_names: dict[str, str] = field(default_factory=dict)
    task_differences: dict[str, dict[str, list[str]]] = field(default_factory=dict)
    budgets: list[float] = field(default_factory=list)
    budget_groups: list[float | None] = field(default_factory=lambda: [None])
    agent_configs: list[AgentConfigs] = field(default_factory=list)
    duplicates: list[dict[str, Any]] = field(default_factory=list)

    def of(
        self, label: str | None = None, task: str | None = None, suite: str | None = None
    ) -> list[dict[str, Any]]:
        """The runs of one label, task (label) and/or suite, sorted by task and seed."""
        out = [
            r
            for r in self.runs
            if (label is None or r["label"] == label)
            and (task is None or r["task"] == task)
            and (suite is None or r["suite"] == suite)
        ]
        return sorted(out, key=lambda r: (r["task"], r["seed"]))

    def name_of(self, task: str) -> str:
        """The name of a task label (a label not in the results is its own name)."""
        return self.task_names.get(task, task)

    def tasks_named(self, name: str) -> list[str]:
        """The labels of the set-ups of task ``name`` (in ``tasks`` order)."""
        return [t for t in self.tasks if self.name_of(t) == name]

    def subset(self, budget: float | None) -> Results:
        """The runs (and failures) of one budget group: a :class:`Results` of their own,
        with the tasks and labels that have runs in it. ``None``: every run."""
        if budget is None:
            return self
        runs = [r for r in self.runs if r["budget_group"] == budget]
        have_tasks = {r["task"] for r in runs}
        have_labels = {r["label"] for r in runs}
        return replace(
            self,
            runs=runs,
            failures=[r for r in self.failures if r.get("budget_group") == budget],
            tasks=[t for t in self.tasks if t in have_tasks],
            labels=[lb for lb in self.labels if lb in have_labels],
            budget_groups=[budget],
        )


def load_results(paths: Iterable[str | Path]) -> Results:
    """Read results files (later lines and later files win for the same run key and
    resolved agent config), keep every run's latest successful record, tell its task
    set-up, budget and agent configuration apart (see :class:`Results`) and label the runs.
    Raises ``FileNotFoundError`` naming a missing file."""
    records: list[dict[str, Any]] = []
    sources = []
    source_of: dict[int, str] = {}
    for p in paths:
        path = Path(p)
        if not path.exists():
            raise FileNotFoundError(f"results file {path} does not exist")
        sources.append(str(path))
        read = read_records(path)
        source_of.update((id(r), str(path)) for r in read)
        records.extend(read)
    # A run key names the requested config, not the resolved one: the same key run at two
    # commits whose agent configs differ is two runs (two configurations), not a retry.
    ok: dict[tuple, dict[str, Any]] = {}
    errors: dict[tuple, dict[str, Any]] = {}
    position = {id(r): i for i, r in enumerate(records)}
    for r in records:
        try:
            key = run_key(r)
        except (KeyError, TypeError, ValueError):
            continue
        if r.get("status") == "ok" and isinstance(r.get("eval"), dict):
            ok[(key, canonical_json((r.get("config") or {}).get("agent")))] = r
        elif r.get("status") == "error":
            errors[key] = r
    done = {key for key, _ in ok}
    runs = [dict(r, _position=position[id(r)], _source=source_of[id(r)]) for r in ok.values()]
    failures = [dict(r) for k, r in errors.items() if k not in done]
    task_differences = _label_tasks(runs, failures)
    budget_groups = _budget_groups(runs, failures)
    agent_configs = _label_agents(runs, failures)
    runs, duplicates = _drop_repeats(runs)
    names = list(dict.fromkeys(r["task_name"] for r in runs))
    labels_of: dict[str, list[str]] = defaultdict(list)
    for r in runs:
        if r["task"] not in labels_of[r["task_name"]]:
            labels_of[r["task_name"]].append(r["task"])
    tasks = [t for name in names for t in labels_of[name]]
    labels = list(dict.fromkeys(r["label"] for r in runs))
    return Results(
        runs,
        failures,
        records,
        tasks,
        labels,
        sources,
        task_names={r["task"]: r["task_name"] for r in runs + failures},
        task_differences=task_differences,
        budgets=sorted({r["per_waypoint"] for r in runs}),
        budget_groups=budget_groups,
        agent_configs=agent_configs,
        duplicates=duplicates,
    )


def check_task_names_poolable(results: Results, option: str = "--pool-task-names") -> None:
    """Raise ``ValueError`` where a task name has several set-ups: runs of one name can only
    share a leaderboard row when their set-ups are the same. The message lists, per name,
    the fields that differ and each set-up's value."""
    if not results.task_differences:
        return
    parts = []
    for name, fields in results.task_differences.items():
        diffs = ", ".join(f"{f} ({' | '.join(values)})" for f, values in fields.items())
        parts.append(f"{name} has {len(next(iter(fields.values())))} set-ups differing in {diffs}")
    raise ValueError(
        f"{option}: cannot pool runs by task name: " + "; ".join(parts) + f". Leave {option} "
        "out to report each set-up as a task of its own."
    )


def task_setup(r: dict[str, Any]) -> dict[str, Any]:
    """The set-up that identifies a run's task: the task part of its config (suite_env,
    task, num_waypoints, anchors, anchor_box, steps_per_waypoint, success_bonus, success,
    and each ``env_kwargs`` entry as ``env_kwargs.<key>``) and its evaluation protocol
    (``eval_episodes``, ``eval_seed``)."""
    spec = (r.get("config") or {}).get("task") or {}
    out: dict[str, Any] = {"task": r["task"]}
    for k, v in spec.items():
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    # TaskSpec leaves the default success rule out of its config: spell it out, so that a
    # suite run under both rules labels its set-ups "success=any" and "success=final".
    out.setdefault("success", "any")
    out["eval_episodes"] = r.get("eval_episodes")
    out["eval_seed"] = r.get("eval_seed")
    return out


def per_waypoint(r: dict[str, Any]) -> float:
    """A run's training budget in episodes per waypoint: its episodes / num_waypoints."""
    t = ((r.get("config") or {}).get("task") or {}).get("num_waypoints") or 1
    return int(r["episodes"]) / int(t)


def budget_text(budget: float) -> str:
    """``100.0`` -> ``"100"``; ``100.5`` -> ``"100.5"``."""
    return str(int(budget)) if float(budget).is_integer() else f"{budget:g}"


def show_value(value: Any, key: str = "") -> str:
    """A config value as a label shows it: lists joined by ``,``, an anchor None as
    ``workspace``, a missing key as ``—``."""
    if value is MISSING:
        return "—"
    if key == "anchors" and value is None:
        return "workspace"
    if isinstance(value, list | tuple):  # a None anchor among others is the workspace too
        return ",".join(show_value(v, key) for v in value)
    if isinstance(value, dict):
        return canonical_json(value)
    return str(value)


def _canon(value: Any) -> str:
    return "\x00missing" if value is MISSING else canonical_json(value)


def _differing(dicts: Sequence[dict[str, Any]]) -> list[str]:
    """The keys (first-seen order) whose values are not the same in all of ``dicts``."""
    keys = list(dict.fromkeys(k for d in dicts for k in d))
    return [k for k in keys if len({_canon(d.get(k, MISSING)) for d in dicts}) > 1]


def _label_tasks(
    runs: list[dict[str, Any]], failures: list[dict[str, Any]]
) -> dict[str, dict[str, list[str]]]:
    """Set every run's ``task_name`` (its name) and ``task`` (its set-up's label); returns,
    for every name with several set-ups, the differing fields and each set-up's value."""
    setups: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in runs + failures:
        s = task_setup(r)
        r["task_name"] = r["task"]
        r["_setup"] = canonical_json(s)
        setups[r["task"]].setdefault(r["_setup"], s)
    label: dict[tuple[str, str], str] = {}
    differences: dict[str, dict[str, list[str]]] = {}
    for name, by_key in setups.items():
        if len(by_key) == 1:
            label[(name, next(iter(by_key)))] = name
            continue
        fields = _differing(list(by_key.values()))
        shown = {
            key: [(f, show_value(s.get(f, MISSING), f)) for f in fields]
            for key, s in by_key.items()
        }
        if len({tuple(v) for v in shown.values()}) < len(shown):  # e.g. None vs ["workspace"]
            shown = {
                key: [(f, _canon(s.get(f, MISSING)).replace("\x00missing", "—")) for f in fields]
                for key, s in by_key.items()
            }
        for key, parts in shown.items():
            label[(name, key)] = f"{name} [" + "; ".join(f"{f}={v}" for f, v in parts) + "]"
        differences[name] = {f: [dict(shown[key])[f] for key in by_key] for f in fields}
    for r in runs + failures:
        r["task"] = label[(r["task_name"], r.pop("_setup"))]
    return differences


def _budget_groups(runs: list[dict[str, Any]], failures: list[dict[str, Any]]) -> list:
    """Set every run's ``per_waypoint`` and ``budget_group``: its budget where some task
    set-up ran at several budgets (one leaderboard per budget), else None (one leaderboard:
    a suite may give each task a budget of its own). Returns the groups."""
    for r in runs + failures:
        r["per_waypoint"] = per_waypoint(r)
    per_task: dict[str, set[float]] = defaultdict(set)
    for r in runs:
        per_task[r["task"]].add(r["per_waypoint"])
    split = any(len(b) > 1 for b in per_task.values())
    for r in runs + failures:
        r["budget_group"] = r["per_waypoint"] if split else None
    return sorted({r["per_waypoint"] for r in runs}) if split else [None]


def _overrides(r: dict[str, Any]) -> dict[str, Any]:
    return (r.get("config") or {}).get("overrides") or {}


def _agent_config(r: dict[str, Any]) -> dict[str, Any]:
    """The resolved agent config less :data:`BUDGET_KEYS`, with the keys filled in by
    :func:`_fill_missing_keys` where it ran."""
    if "_agent_config" in r:
        return r["_agent_config"]
    cfg = (r.get("config") or {}).get("agent") or {}
    return {k: v for k, v in cfg.items() if k not in BUDGET_KEYS}


def _fill_missing_keys(rs: list[dict[str, Any]]) -> None:
    """A record written before a setting existed lacks its key. Where every record of the
    same task set-up that has the key agrees on its value, the record missing it gets that
    value: a setting is added with a default that keeps what ran before (the agent's
    earlier behaviour), so it is the same configuration. Where those records disagree, the
    missing key stays missing (``—``) and tells a configuration of its own."""
    per_task: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rs:
        r.pop("_agent_config", None)
        per_task[r["task"]].append(r)
    for task_runs in per_task.values():
        cfgs = [_agent_config(r) for r in task_runs]
        values: dict[str, dict[str, Any]] = defaultdict(dict)
        for cfg in cfgs:
            for k, v in cfg.items():
                values[k][canonical_json(v)] = v
        for r, cfg in zip(task_runs, cfgs, strict=True):
            filled = dict(cfg)
            for k, seen in values.items():
                if k not in filled and len(seen) == 1:
                    filled[k] = next(iter(seen.values()))
            r["_agent_config"] = filled


def _label_agents(runs: list[dict[str, Any]], failures: list[dict[str, Any]]) -> list[AgentConfigs]:
    """Set every run's ``label``: its agent's configuration at its budget.

    Within one agent and budget group, a configuration is the run's overrides and the
    values of the resolved-config keys (less :data:`BUDGET_KEYS`) that differ between runs
    of one task set-up: keys that differ only between tasks (``learning_starts`` from the
    episode length, ``ours``'s total ``budget``) are the same configuration sized to its
    task. Several configurations get ``agent (key=value, ...)`` with the keys that tell
    them apart; several budget groups add ``[K/wp]``. Returns the agents with several."""
    found = []
    groups: dict[tuple[str, Any], list[dict[str, Any]]] = defaultdict(list)
    for r in runs:
        groups[(r["agent"], r["budget_group"])].append(r)
    by_overrides: dict[tuple[str, Any, str], set[str]] = defaultdict(set)
    for (agent, budget), rs in groups.items():
        suffix = "" if budget is None else f" [{budget_text(budget)}/wp]"
        _fill_missing_keys(rs)
        per_task: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in rs:
            per_task[r["task"]].append(_agent_config(r))
        varying = sorted({k for cfgs in per_task.values() for k in _differing(cfgs)})

        def signature(r: dict[str, Any], varying: list[str] = varying) -> tuple:
            cfg = _agent_config(r)
            return (canonical_json(_overrides(r)), *(_canon(cfg.get(k, MISSING)) for k in varying))

        idents: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
        for r in rs:
            idents[signature(r)].append(r)
        if len(idents) == 1:
            texts = {sig: "" for sig in idents}
        else:
            keys = sorted(set(varying) | {k for r in rs for k in _overrides(r)})
            shown = {
                sig: {k: _config_value(members, k) for k in keys} for sig, members in idents.items()
            }
            diff = [k for k in keys if len({shown[sig][k] for sig in idents}) > 1]
            texts = {sig: ", ".join(f"{k}={shown[sig][k]}" for k in diff) for sig in idents}
            if len(set(texts.values())) < len(idents):  # overrides that resolve alike
                texts = {
                    sig: ", ".join(t for t in (texts[sig], f"overrides={sig[0]}") if t)
                    for sig in idents
                }
            found.append(
                AgentConfigs(
                    agent, budget, [f"{agent} ({texts[sig]}){suffix}" for sig in idents], diff
                )
            )
        for sig, members in idents.items():
            lbl = agent + (f" ({texts[sig]})" if texts[sig] else "") + suffix
            for r in members:
                r["label"] = lbl
            by_overrides[(agent, budget, sig[0])].add(lbl)
    for f in failures:
        budget = f["budget_group"]
        same = by_overrides.get((f["agent"], budget, canonical_json(_overrides(f))), set())
        suffix = "" if budget is None else f" [{budget_text(budget)}/wp]"
        f["label"] = next(iter(same)) if len(same) == 1 else f["agent"] + suffix
    return found


def _config_value(runs: list[dict[str, Any]], key: str) -> str:
    """How a configuration's label shows ``key``: its override, else its resolved value
    (``by task`` where that differs between its tasks)."""
    over = _overrides(runs[0])
    if key in over:
        return show_value(over[key])
    values = {
        _canon(_agent_config(r).get(key, MISSING)): _agent_config(r).get(key, MISSING) for r in runs
    }
    return show_value(next(iter(values.values()))) if len(values) == 1 else "by task"


def _drop_repeats(runs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Keep one run per (task set-up, agent label, seed), the latest record: two suites
    with the same task set-up run the same runs under two keys."""
    latest: dict[tuple, dict[str, Any]] = {}
    for r in runs:
        key = (r["task"], r["label"], r["seed"])
        if key not in latest or r["_position"] > latest[key]["_position"]:
            latest[key] = r
    keep = {id(r) for r in latest.values()}
    kept = [r for r in runs if id(r) in keep]
    dropped = [r for r in runs if id(r) not in keep]
    for r in runs:
        r.pop("_position", None)
    return kept, dropped


# ---------------------------------------------------------------------------- statistics
def _stable_seed(seed: int, *names: str) -> int:
    """A bootstrap seed per estimate: the same whatever else the report contains."""
    return (seed + zlib.crc32("\x1f".join(names).encode())) % (2**32)


@contextlib.contextmanager
def _seeded(seed: int):
    """rliable 1.2 resamples with ``np.random.choice`` (numpy's global RNG) whatever
    ``random_state`` says, so seed both, and restore the global state afterwards."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # arch: random_state deprecated
            warnings.simplefilter("ignore", RuntimeWarning)  # degenerate resamples
            yield np.random.RandomState(seed)
    finally:
        np.random.set_state(state)


def _eval_success(r: dict[str, Any]) -> float:
    return float(r["eval"]["success_rate"])


def score_matrix(
    results: Results, label: str, tasks: Sequence[str] | None = None
) -> tuple[np.ndarray, list[str], list[int], bool]:
    """Evaluation success of ``label`` as a (seeds × tasks) matrix for rliable, over the
    tasks it has (of ``tasks``, default all) and the seeds common to all of them (the
    lowest seeds where none is common to all). Returns the matrix, its tasks, its seeds and
    whether it is complete (every task, no run dropped)."""
    tasks = list(results.tasks if tasks is None else tasks)
    by_task = {t: {r["seed"]: _eval_success(r) for r in results.of(label, t)} for t in tasks}
    have = [t for t in tasks if by_task[t]]
    if not have:
        return np.zeros((0, 0)), [], [], False
    common = sorted(set.intersection(*(set(by_task[t]) for t in have)))
    if common:
        seeds = common
        cols = [[by_task[t][s] for s in seeds] for t in have]
    else:
        n = min(len(by_task[t]) for t in have)
        seeds = []
        cols = [[by_task[t][s] for s in sorted(by_task[t])[:n]] for t in have]
    matrix = np.asarray(cols, dtype=np.float64).T
    runs = sum(len(by_task[t]) for t in have)
    complete = len(have) == len(tasks) and matrix.size == runs
    return matrix, have, seeds, complete


@dataclass
class LeaderRow:
    """One agent (label) on the leaderboard."""

    rank: int
    label: str
    iqm: float
    iqm_ci: tuple[float, float]
    mean: float
    mean_ci: tuple[float, float]
    tasks: int
    runs: int
    runs_used: int
    complete: bool
    mean_return: float
    note: str = ""


def leaderboard(results: Results, *, reps: int = 10_000, seed: int = 0) -> list[LeaderRow]:
    """Every label ranked by the IQM of evaluation success over tasks × seeds (then by the
    mean, then by name), with 95 % stratified-bootstrap CIs of both; labels without runs on
    every task come after those with, ranked the same way among themselves."""
    rly, metrics = _rliable("the leaderboard (rliable's IQM and bootstrap CIs)")

    def both(scores: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores)])

    rows = []
    for label in results.labels:
        matrix, have, _, complete = score_matrix(results, label)
        runs = results.of(label)
        if matrix.size == 0:
            continue
        with _seeded(_stable_seed(seed, "aggregate", label)) as rs:
            point, ci = rly.get_interval_estimates(
                {label: matrix}, both, reps=reps, random_state=rs
            )
        notes = []
        if len(have) < len(results.tasks):
            missing = [t for t in results.tasks if t not in have]
            notes.append(f"no runs on {', '.join(missing)}")
        if matrix.size < len(runs):
            notes.append(f"{len(runs) - matrix.size} runs left out (uneven seeds across tasks)")
        rows.append(
            LeaderRow(
                rank=0,
                label=label,
                iqm=float(point[label][0]),
                iqm_ci=(float(ci[label][0, 0]), float(ci[label][1, 0])),
                mean=float(point[label][1]),
                mean_ci=(float(ci[label][0, 1]), float(ci[label][1, 1])),
                tasks=len(have),
                runs=len(runs),
                runs_used=int(matrix.size),
                complete=complete,
                mean_return=float(np.mean([r["eval"]["mean_return"] for r in runs])),
                note="; ".join(notes),
            )
        )
    # Agents without runs on every task are scored on other tasks: ranked after the rest.
    rows.sort(key=lambda r: (r.tasks < len(results.tasks), -r.iqm, -r.mean, r.label))
    for i, r in enumerate(rows, start=1):
        r.rank = i
    return rows


@dataclass
class ImprovementRow:
    """P(reference > other) averaged over their common tasks, with its 95 % CI."""

    reference: str
    other: str
    probability: float
    ci: tuple[float, float]
    tasks: int


def probability_of_improvement(
    results: Results,
    *,
    reference_agent: str = REFERENCE_AGENT,
    reps: int = 2_000,
    seed: int = 0,
) -> list[ImprovementRow]:
    """rliable's probability of improvement of every label of ``reference_agent`` over
    every label of another agent, on their common tasks (stratified independent bootstrap
    CIs). Empty when the reference agent has no runs."""
    rly, metrics = _rliable("the probability of improvement (rliable)")

    refs = [lb for lb in results.labels if results.of(lb)[0]["agent"] == reference_agent]
    others = [lb for lb in results.labels if lb not in refs]
    rows = []
    for ref in refs:
        for other in others:
            common = [t for t in results.tasks if results.of(ref, t) and results.of(other, t)]
            if not common:
                continue
            x, _, _, _ = score_matrix(results, ref, common)
            y, _, _, _ = score_matrix(results, other, common)
            with _seeded(_stable_seed(seed, "poi", ref, other)) as rs:
                point, ci = rly.get_interval_estimates(
                    {"pair": (x, y)}, metrics.probability_of_improvement, reps=reps, random_state=rs
                )
            rows.append(
                ImprovementRow(
                    reference=ref,
                    other=other,
                    probability=float(np.squeeze(point["pair"])),
                    ci=(float(np.squeeze(ci["pair"][0])), float(np.squeeze(ci["pair"][1]))),
                    tasks=len(common),
                )
            )
    return rows


@dataclass
class TaskRow:
    """One label on one task: statistics over its seeds."""

    label: str
    seeds: list[int]
    success: tuple[float, float, float]  # mean, lo, hi (t-interval, clipped to [0, 1])
    ret: tuple[float, float, float]
    train_success_end: float  # mean over seeds of the last 10 % of training episodes
    low_level_steps: float  # mean training low-level steps per run
    episodes: int
    train_s: float


def task_table(results: Results, task: str) -> list[TaskRow]:
    """Every label's runs on ``task``: eval success and return (mean and 95 % t-interval
    over seeds), late training success, steps and time; best mean success first."""
    rows = []
    for label in results.labels:
        runs = results.of(label, task)
        if not runs:
            continue
        m, lo, hi = t_interval([_eval_success(r) for r in runs])
        if not math.isnan(lo):
            lo, hi = max(0.0, lo), min(1.0, hi)
        late = []
        for r in runs:
            s = r["train"]["successes"]
            if s:
                k = max(1, len(s) // 10)
                late.append(float(np.mean(s[-k:])))
        rows.append(
            TaskRow(
                label=label,
                seeds=[r["seed"] for r in runs],
                success=(m, lo, hi),
                ret=t_interval([r["eval"]["mean_return"] for r in runs]),
                train_success_end=float(np.mean(late)) if late else math.nan,
                low_level_steps=float(np.mean([r["train"]["total_low_level_steps"] for r in runs])),
                episodes=int(runs[0]["episodes"]),
                train_s=mean_of([r.get("train_s") for r in runs]),
            )
        )
    rows.sort(key=lambda r: (-_nan_low(r.success[0]), -_nan_low(r.ret[0]), r.label))
    return rows


def _nan_low(v: float) -> float:
    return -math.inf if v is None or math.isnan(v) else v


@dataclass
class ReferenceRow:
    """One agent on one task beside a published number (:class:`~waypoint_rl.bench.suites.
    Reference`): this project's runs pooled over every evaluation episode of every seed.

    ``mean``/``se`` are the metric's mean and standard error over all ``n_episodes``
    evaluation episodes pooled (the published numbers are one run's 100 episodes);
    ``seed_means``, ``seed_ses`` and ``seed_successes`` each seed's mean, standard error
    (NaN for one episode) and evaluation success rate; ``steps`` the mean evaluation
    episode length.
    An agent without runs has ``label`` None and NaN statistics; one without a published
    number has ``published`` None."""

    task: str
    agent: str
    label: str | None
    seeds: list[int]
    n_episodes: int
    mean: float
    se: float
    seed_means: list[float]
    seed_ses: list[float]
    seed_successes: list[float]
    success: float
    steps: float
    published: tuple[float, float] | None

    @property
    def difference(self) -> float:
        """Here minus the published mean (NaN without either)."""
        return math.nan if self.published is None else self.mean - self.published[0]


def reference_table(
    results: Results, reference: Any, suite: str | None = None
) -> list[ReferenceRow]:
    """Every (task, agent) of ``reference.scores`` and every agent with runs on those tasks
    (of ``suite`` only, when given): the runs here beside the published number. Rows of a
    task: published agents in their order, then the others; an agent run in several
    configurations gets a row per label. The published numbers are keyed by task name: a
    name run in several set-ups gets the rows of each (``task`` is the set-up's label)."""
    key = "returns" if reference.metric == "return" else "successes"
    rows = []
    names = [results.name_of(t) for t in results.tasks]
    names = list(dict.fromkeys(n for n in names if n in reference.scores))
    names += [n for n in reference.scores if n not in names]
    tasks = []
    for name in names:
        ran_here = [t for t in results.tasks_named(name) if results.of(task=t, suite=suite)]
        tasks += [(name, t) for t in ran_here or [name]]
    for name, task in tasks:
        published = reference.scores[name]
        ran = list(dict.fromkeys(r["agent"] for r in results.of(task=task, suite=suite)))
        for agent in list(published) + [a for a in ran if a not in published]:
            labels = [
                lbl
                for lbl in results.labels
                if any(r["agent"] == agent for r in results.of(lbl, task, suite))
            ]
            pub = published.get(agent)
            if not labels:
                rows.append(
                    ReferenceRow(
                        task,
                        agent,
                        None,
                        [],
                        0,
                        math.nan,
                        math.nan,
                        [],
                        [],
                        [],
                        math.nan,
                        math.nan,
                        pub,
                    )
                )
                continue
            for label in labels:
                runs = results.of(label, task, suite)
                per_seed = [np.asarray(r["eval"][key], dtype=np.float64) for r in runs]
                pooled = np.concatenate(per_seed)
                se = float(standard_error(pooled)) if pooled.size > 1 else math.nan
                rows.append(
                    ReferenceRow(
                        task=task,
                        agent=agent,
                        label=label,
                        seeds=[r["seed"] for r in runs],
                        n_episodes=int(pooled.size),
                        mean=float(pooled.mean()),
                        se=se,
                        seed_means=[float(x.mean()) for x in per_seed],
                        seed_ses=[
                            float(standard_error(x)) if x.size > 1 else math.nan for x in per_seed
                        ],
                        seed_successes=[_eval_success(r) for r in runs],
                        success=float(np.mean([_eval_success(r) for r in runs])),
                        steps=float(np.mean([r["eval"]["low_level_steps"] for r in runs])),
                        published=pub,
                    )
                )
    return rows


# ---------------------------------------------------------------------------- curves
def smoothing_window(episodes: int) -> int:
    """The trailing-mean window of the training curves: 10 % of the episodes, 1..50."""
    return int(min(50, max(1, round(episodes / 10))))


def trailing_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at every index (fewer at the start)."""
    x = np.asarray(x, dtype=np.float64)
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


@dataclass
class Curve:
    """A label's smoothed training success on one task: mean over seeds and ± one standard
    error, against episodes (``x_episodes``) and against low-level steps (``x_steps``)."""

    label: str
    seeds: int
    window: int
    x_episodes: np.ndarray
    mean_episodes: np.ndarray
    se_episodes: np.ndarray
    x_steps: np.ndarray
    mean_steps: np.ndarray
    se_steps: np.ndarray


def training_curve(results: Results, label: str, task: str, points: int = 200) -> Curve | None:
    """The :class:`Curve` of ``label`` on ``task`` (None without training episodes)."""
    runs = [r for r in results.of(label, task) if r["train"]["successes"]]
    if not runs:
        return None
    n = min(len(r["train"]["successes"]) for r in runs)
    w = smoothing_window(n)
    smooth = np.stack(
        [trailing_mean(np.asarray(r["train"]["successes"][:n], dtype=float), w) for r in runs]
    )
    mean_e, se_e = mean_se(smooth)
    cum = np.stack([np.cumsum(np.asarray(r["train"]["low_level_steps"][:n])) for r in runs])
    grid = np.linspace(cum[:, 0].max(), max(cum[:, -1].min(), cum[:, 0].max()), points)
    at = np.stack(
        [
            s[np.clip(np.searchsorted(c, grid, side="right") - 1, 0, n - 1)]
            for s, c in zip(smooth, cum, strict=True)
        ]
    )
    mean_s, se_s = mean_se(at)
    return Curve(label, len(runs), w, np.arange(1, n + 1), mean_e, se_e, grid, mean_s, se_s)


# ---------------------------------------------------------------------------- wall-clock
@dataclass
class ClockRow:
    """Time per run of one label, over all its runs."""

    label: str
    runs: int
    train_s: float
    eval_s: float
    wall_s: float
    total_h: float
    steps_per_s: float  # training low-level steps per second of training


def wallclock(results: Results) -> list[ClockRow]:
    """Mean train / eval / wall seconds per run of every label, fastest training first."""
    rows = []
    for label in results.labels:
        runs = results.of(label)
        train = [r.get("train_s") for r in runs]
        steps = sum(r["train"]["total_low_level_steps"] for r in runs)
        t_sum = sum(float(t) for t in train if t is not None)
        rows.append(
            ClockRow(
                label=label,
                runs=len(runs),
                train_s=mean_of(train),
                eval_s=mean_of(r.get("eval_s") for r in runs),
                wall_s=mean_of(r.get("wall_s") for r in runs),
                total_h=sum(float(r.get("wall_s") or 0.0) for r in runs) / 3600,
                steps_per_s=steps / t_sum if t_sum > 0 else math.nan,
            )
        )
    rows.sort(key=lambda r: (math.inf if math.isnan(r.train_s) else r.train_s, r.label))
    return rows


# ---------------------------------------------------------------------------- provenance
@dataclass
class Provenance:
    """What produced the results: commands, code, versions, machines, seeds and budgets."""

    commands: list[tuple[str, int]]
    commits: list[tuple[str, int]]
    versions: dict[str, list[str]]
    machines: list[tuple[str, int]]
    backends: list[tuple[str, int]]
    suites: list[str]
    seeds: dict[str, dict[str, list[int]]]  # task -> label -> seeds
    budgets: list[dict[str, Any]]  # one per task
    finished: tuple[str | None, str | None]
    error_lines: int


def provenance(results: Results) -> Provenance:
    """Everything the runs record about how they were made, deduplicated with counts."""
    runs = results.runs

    def counted(values: Iterable[str]) -> list[tuple[str, int]]:
        return Counter(values).most_common()

    def commit(r: dict[str, Any]) -> str:
        g = r.get("git") or {}
        if not g.get("commit"):
            return "unknown (not a git checkout)"
        return g["commit"] + (" (with uncommitted changes)" if g.get("dirty") else "")

    def machine(r: dict[str, Any]) -> str:
        m = r.get("machine") or {}
        return f"{m.get('platform')}, {m.get('machine')}, {m.get('cpu_count')} CPUs"

    versions: dict[str, set[str]] = defaultdict(set)
    for r in runs:
        for k, v in (r.get("versions") or {}).items():
            versions[k].add(str(v))
    seeds: dict[str, dict[str, list[int]]] = {}
    budgets = []
    for task in results.tasks:
        task_runs = results.of(task=task)
        seeds[task] = {
            label: sorted(r["seed"] for r in results.of(label, task))
            for label in results.labels
            if results.of(label, task)
        }
        spec = task_runs[0]["config"]["task"]
        budgets.append(
            {
                "task": task,
                "suite": ", ".join(sorted({r["suite"] for r in task_runs})),
                "num_waypoints": spec.get("num_waypoints"),
                "anchors": spec.get("anchors"),
                "steps_per_waypoint": spec.get("steps_per_waypoint"),
                "success_bonus": spec.get("success_bonus"),
                # the rule the evaluation counted (TaskSpec leaves the default "any" out)
                "success": spec.get("success", "any"),
                "episodes": sorted({int(r["episodes"]) for r in task_runs}),
                "eval_episodes": sorted({int(r["eval_episodes"]) for r in task_runs}),
                "eval_seed": sorted({int(r.get("eval_seed", 0)) for r in task_runs}),
            }
        )
    done = sorted(r["finished_at"] for r in runs if r.get("finished_at"))
    return Provenance(
        commands=counted(str(r.get("command")) for r in runs),
        commits=counted(commit(r) for r in runs),
        versions={k: sorted(v) for k, v in sorted(versions.items())},
        machines=counted(machine(r) for r in runs),
        backends=counted(str(r.get("backend")) for r in runs),
        suites=sorted({r["suite"] for r in runs}),
        seeds=seeds,
        budgets=budgets,
        finished=(done[0] if done else None, done[-1] if done else None),
        error_lines=sum(1 for r in results.records if r.get("status") == "error"),
    )
