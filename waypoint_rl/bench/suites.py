"""Benchmark suites: named lists of tasks with default budgets, read from ``suites.toml``.

A suite's tasks are :class:`waypoint_rl.baselines.tasks.TaskSpec` fields, kept here as plain
JSON-able dicts (:attr:`Suite.tasks`) so they hash into a run's config and travel to worker
processes unchanged; :func:`task_spec` turns one into a ``TaskSpec``.

Example:
    >>> from waypoint_rl.bench import get_suite, list_suites
    >>> list_suites()[3:]
    ['robosuite-objects', 'robosuite-paper']
    >>> suite = get_suite("metaworld-learning")
    >>> [t["task"] for t in suite.tasks][:2], suite.episodes_for(suite.tasks[1])
    (['reach-v3', 'button-press-topdown-v3'], 400)
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from waypoint_rl.baselines.tasks import TaskSpec

#: A task's keys in a suites file: the fields of ``TaskSpec`` (with its defaults; the wrapper
#: settings among them are ``WaypointConfig``'s), plus a per-task budget.
TASK_FIELDS: dict[str, Any] = {
    f.name: (
        None
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        else f.default
        if f.default is not dataclasses.MISSING
        else f.default_factory()
    )
    for f in dataclasses.fields(TaskSpec)
}
_TASK_KEYS = set(TASK_FIELDS) | {"episodes"}
#: A suite's own keys; any TaskSpec field but ``task`` may also stand at suite level, as the
#: default of its tasks.
_SUITE_OWN_KEYS = {
    "description",
    "episodes_per_waypoint",
    "episodes",
    "eval_episodes",
    "seeds",
    "agents",
    "tasks",
    "reference",
}
_SUITE_KEYS = _SUITE_OWN_KEYS | (set(TASK_FIELDS) - {"task"})
_REFERENCE_KEYS = {"source", "metric", "scores", "horizon"}
#: What a suite's published reference numbers measure: the evaluation return (the summed
#: reward of an episode) or the evaluation success rate.
REFERENCE_METRICS = ("return", "success")


@dataclass(frozen=True)
class Reference:
    """Published numbers a suite's results are reported beside (e.g. a paper's table).

    Attributes:
        source: where the numbers come from, shown in the report (e.g. "paper, Table I").
        metric: ``"return"`` or ``"success"`` (:data:`REFERENCE_METRICS`).
        scores: task -> agent -> (mean, standard error), as published.
        horizon: the episode length (low-level steps) the published returns sum over, or
            None when not stated; the report then also compares the return per step.
    """

    source: str
    metric: str
    scores: dict[str, dict[str, tuple[float, float]]]
    horizon: int | None = None


@dataclass(frozen=True)
class Suite:
    """One benchmark suite.

    Attributes:
        name: the table name in the suites file.
        description: one line for ``--list``.
        tasks: TaskSpec fields per task (JSON-able dicts; anchors as lists, None for the
            workspace frame).
        episodes: training episodes per task (the argument of ``BenchAgent.train``).
        eval_episodes: seeded evaluation episodes per run.
        seeds: default number of seeds (0 .. seeds-1).
        agents: the agents run by default, or None for every agent.
        reference: published numbers to report the results beside, or None.
    """

    name: str
    description: str
    tasks: tuple[dict[str, Any], ...]
    episodes: dict[str, int]
    eval_episodes: int
    seeds: int = 3
    agents: tuple[str, ...] | None = None
    source: str = field(default="", compare=False)
    reference: Reference | None = field(default=None, compare=False)

    @property
    def task_names(self) -> list[str]:
        """The task names, in suite order."""
        return [t["task"] for t in self.tasks]

    def episodes_for(self, task: dict[str, Any] | str, per_waypoint: int | None = None) -> int:
        """The training budget (episodes) of one task: the suite's, or ``per_waypoint``
        episodes for each of its waypoints."""
        name = task if isinstance(task, str) else task["task"]
        if per_waypoint is not None:
            fields = next(t for t in self.tasks if t["task"] == name)
            return budget_of(fields, per_waypoint)
        return self.episodes[name]


def budget_of(task: dict[str, Any], per_waypoint: int) -> int:
    """The episodes that give each waypoint of a task (its TaskSpec fields) ``per_waypoint``
    episodes."""
    return TaskSpec(**task_values(task)).waypoint_config.episodes(per_waypoint)


def _fail(where: str, message: str) -> ValueError:
    return ValueError(f"{where}: {message}")


def _positive_int(where: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _fail(where, f"{key}: expected an integer >= 1, got {value!r}")
    return value


def _parse_task(where: str, raw: Any, defaults: dict[str, Any]) -> dict[str, Any]:
    """A task table's TaskSpec fields, checked by TaskSpec itself and returned in its JSON
    form (``TaskSpec.to_dict``; anchors as a list, None for the workspace frame)."""
    if not isinstance(raw, dict):
        raise _fail(where, f"expected a table of TaskSpec fields, got {raw!r}")
    if isinstance(raw.get("task"), str):
        where = f"{where} ({raw['task']})"
    unknown = sorted(set(raw) - _TASK_KEYS)
    if unknown:
        raise _fail(where, f"unknown key(s) {unknown}; a task takes {sorted(_TASK_KEYS)}")
    values = {k: copy.deepcopy(v) for k, v in defaults.items() if k in TASK_FIELDS}
    values.update({k: copy.deepcopy(v) for k, v in raw.items() if k in TASK_FIELDS})
    if values.get("suite_env") == "generic" and "task" not in raw:
        values["task"] = values.get("env_id")  # a generic task is named by its env by default
    for key in ("suite_env", "task", "num_waypoints"):
        if key not in values:
            raise _fail(
                where,
                f"{key}: missing (a task needs suite_env, task and num_waypoints; a generic "
                "one env_id and robot, its task defaulting to env_id)",
            )
    try:
        return TaskSpec(**values).to_dict()
    except (TypeError, ValueError) as e:
        raise _fail(where, str(e)) from None


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and value == value


def _parse_reference(where: str, raw: Any, task_names: list[str]) -> Reference:
    where = f"{where} reference"
    if not isinstance(raw, dict):
        raise _fail(where, f"expected a table with {sorted(_REFERENCE_KEYS)}, got {raw!r}")
    unknown = sorted(set(raw) - _REFERENCE_KEYS)
    if unknown:
        raise _fail(where, f"unknown key(s) {unknown}; a reference takes {sorted(_REFERENCE_KEYS)}")
    src = raw.get("source")
    if not isinstance(src, str) or not src.strip():
        raise _fail(where, f"source: expected where the numbers come from, got {src!r}")
    metric = raw.get("metric")
    if metric not in REFERENCE_METRICS:
        raise _fail(where, f"metric: expected one of {REFERENCE_METRICS}, got {metric!r}")
    scores_raw = raw.get("scores")
    if not isinstance(scores_raw, dict) or not scores_raw:
        raise _fail(where, "scores: expected a table of task -> agent -> [mean, standard error]")
    scores: dict[str, dict[str, tuple[float, float]]] = {}
    for task, agents in scores_raw.items():
        if task not in task_names:
            raise _fail(where, f"scores: task {task!r} is not one of the suite's {task_names}")
        if not isinstance(agents, dict) or not agents:
            raise _fail(where, f"scores.{task}: expected a table of agent -> [mean, s.e.]")
        scores[task] = {}
        for agent, v in agents.items():
            if not (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)) or (
                v[1] < 0
            ):
                raise _fail(
                    where,
                    f"scores.{task}.{agent}: expected [mean, standard error >= 0], got {v!r}",
                )
            scores[task][agent] = (float(v[0]), float(v[1]))
    horizon = raw.get("horizon")
    if horizon is not None:
        _positive_int(where, "horizon", horizon)
    return Reference(source=src.strip(), metric=metric, scores=scores, horizon=horizon)


def _parse_suite(name: str, raw: Any, source: str) -> Suite:
    where = f"{source}: suite {name!r}"
    if not isinstance(raw, dict):
        raise _fail(where, "expected a table")
    unknown = sorted(set(raw) - _SUITE_KEYS)
    if unknown:
        raise _fail(where, f"unknown key(s) {unknown}; a suite takes {sorted(_SUITE_KEYS)}")
    tasks_raw = raw.get("tasks")
    if not isinstance(tasks_raw, list) or not tasks_raw:
        raise _fail(where, "tasks: expected a non-empty list of tasks")
    tasks = tuple(
        _parse_task(f"{where} task {i}", t, raw) for i, t in enumerate(tasks_raw, start=0)
    )
    names = [t["task"] for t in tasks]
    if len(set(names)) != len(names):
        raise _fail(where, f"tasks: a task is listed twice in {names}")
    per_waypoint = raw.get("episodes_per_waypoint")
    if per_waypoint is not None:
        _positive_int(where, "episodes_per_waypoint", per_waypoint)
    episodes: dict[str, int] = {}
    for raw_task, spec in zip(tasks_raw, tasks, strict=True):
        e = raw_task.get("episodes", raw.get("episodes"))
        if e is None:
            if per_waypoint is None:
                raise _fail(
                    where, f"{spec['task']}: no budget (give episodes or episodes_per_waypoint)"
                )
            e = budget_of(spec, per_waypoint)
        episodes[spec["task"]] = _positive_int(where, "episodes", e)
    agents = raw.get("agents")
    if agents is not None and (
        not isinstance(agents, list) or not agents or not all(isinstance(a, str) for a in agents)
    ):
        raise _fail(where, f"agents: expected a non-empty list of agent names, got {agents!r}")
    return Suite(
        name=name,
        description=str(raw.get("description", "")),
        tasks=tasks,
        episodes=episodes,
        eval_episodes=_positive_int(where, "eval_episodes", raw.get("eval_episodes", 50)),
        seeds=_positive_int(where, "seeds", raw.get("seeds", 3)),
        agents=None if agents is None else tuple(agents),
        source=source,
        reference=(
            None
            if raw.get("reference") is None
            else _parse_reference(where, raw["reference"], names)
        ),
    )


def default_suites_file() -> Path:
    """The suites file that ships with the package."""
    return Path(str(resources.files("waypoint_rl.bench").joinpath("suites.toml")))


def load_suites(path: str | Path | None = None) -> dict[str, Suite]:
    """All suites of a suites file (default: the packaged ``suites.toml``), by name.

    Raises ``ValueError`` naming the suite, task and key of anything malformed.
    """
    p = default_suites_file() if path is None else Path(path)
    try:
        with p.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{p}: not valid TOML: {e}") from None
    return {
        name: _parse_suite(name, _linked_reference(name, data, str(p)), str(p)) for name in data
    }


def _linked_reference(name: str, data: dict[str, Any], source: str) -> Any:
    """Suite ``name``'s raw table with ``reference = "<suite>"`` replaced by that suite's own
    reference table (so two suites can be reported beside the same published numbers)."""
    raw = data[name]
    ref = raw.get("reference") if isinstance(raw, dict) else None
    if not isinstance(ref, str):
        return raw
    target = data.get(ref)
    table = target.get("reference") if isinstance(target, dict) else None
    if not isinstance(table, dict):
        with_table = sorted(
            n
            for n, r in data.items()
            if isinstance(r, dict) and isinstance(r.get("reference"), dict)
        )
        raise _fail(
            f"{source}: suite {name!r} reference",
            f"expected a table or the name of a suite with its own reference table "
            f"({with_table}), got {ref!r}",
        )
    return {**raw, "reference": table}


def list_suites(path: str | Path | None = None) -> list[str]:
    """The suite names of a suites file, sorted."""
    return sorted(load_suites(path))


def get_suite(name: str, path: str | Path | None = None) -> Suite:
    """One suite by name; an unknown name raises ``ValueError`` listing the suites."""
    suites = load_suites(path)
    if name not in suites:
        raise ValueError(f"--suite: unknown suite {name!r}; the suites are {sorted(suites)}")
    return suites[name]


def task_values(fields: dict[str, Any]) -> dict[str, Any]:
    """A suite task's fields as ``TaskSpec`` kwargs (lists as tuples)."""
    values = dict(fields)
    for key in ("anchors", "anchor_box"):
        if isinstance(values.get(key), list):
            values[key] = tuple(values[key])
    values["env_kwargs"] = dict(values.get("env_kwargs") or {})
    return values


def task_spec(fields: dict[str, Any]) -> TaskSpec:
    """The ``TaskSpec`` of a suite task's fields."""
    return TaskSpec(**task_values(fields))
