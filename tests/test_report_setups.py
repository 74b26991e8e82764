"""A report never merges runs of different set-ups: task set-ups, agent configurations and
budgets are kept apart (rows, labels, one leaderboard per budget), and pooling by task name
over several set-ups is refused.

The records are fakes in a real record's shape (the first line of a committed results file
with its task, agent, scores and curves replaced): no training runs here.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from waypoint_rl.bench import load_results, write_report
from waypoint_rl.bench.results import EVAL_SEED, config_hash

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
TEMPLATE = json.loads((RESULTS / "metaworld-learning-200-joint.jsonl").read_text().splitlines()[0])
WAYPOINTS = {"reach-v3": 1, "push-v3": 2}
OBJECT_ANCHORS = {"reach-v3": ["goal"], "push-v3": ["object", "goal"]}
EVAL = 20
FAST = {"reps": 300, "poi_reps": 60}


def ours_config(per_wp: int, t: int, **changes: Any) -> dict[str, Any]:
    """``ours``'s resolved config as a run records it (the template's, sized to the budget);
    ``changes``: keys to set, or to drop where the value is ``None``."""
    cfg = {
        **TEMPLATE["config"]["agent"],
        "budget": per_wp * t,
        "episodes_per_waypoint": per_wp,
        "random_episodes": round(0.375 * per_wp),
        "thompson_episodes": round(0.5 * per_wp),
        "noise_episodes": round(0.875 * per_wp),
        "reset_until": round(0.5 * per_wp),
        "prior_scale": 3.0,
        "method": "default",
    }
    for k, v in changes.items():
        if v is None:
            cfg.pop(k, None)
        else:
            cfg[k] = v
    return cfg


def record(
    task: str,
    agent: str,
    seed: int,
    rate: float,
    *,
    suite: str = "mw-objects",
    anchors: Any = "object frames",
    per_wp: int = 20,
    overrides: dict[str, Any] | None = None,
    agent_config: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One successful run: evaluation success ``rate`` (a multiple of 1/EVAL)."""
    r = copy.deepcopy(TEMPLATE)
    r.pop("merged", None)
    t = WAYPOINTS[task]
    episodes = per_wp * t
    spec = {
        **r["config"]["task"],
        "task": task,
        "num_waypoints": t,
        "anchors": OBJECT_ANCHORS[task] if anchors == "object frames" else anchors,
    }
    requested = {
        "task": spec,
        "overrides": overrides or {},
        "episodes": episodes,
        "eval_episodes": EVAL,
        "eval_seed": EVAL_SEED,
    }
    if agent_config is None:
        agent_config = (
            ours_config(per_wp, t)
            if agent.startswith("ours")
            else {"gamma": 1.0, "batch_size": 64, "learning_starts": 10 * t}  # by task
        )
    k = round(rate * EVAL)
    assert abs(k / EVAL - rate) < 1e-9, rate
    successes = [True] * k + [False] * (EVAL - k)
    train = [i % 3 == 0 for i in range(episodes)]
    r.update(
        suite=suite,
        task=task,
        agent=agent,
        seed=seed,
        episodes=episodes,
        eval_episodes=EVAL,
        eval_seed=EVAL_SEED,
        config_hash=config_hash(requested),
        config={**requested, "agent": agent_config},
        train={
            "episodes": episodes,
            "successes": train,
            "returns": [100.0 * s for s in train],
            "low_level_steps": [50 * t] * episodes,
            "total_low_level_steps": 50 * t * episodes,
        },
        eval={
            "episodes": EVAL,
            "success_rate": k / EVAL,
            "mean_return": 100.0 * k / EVAL,
            "successes": successes,
            "returns": [100.0 * s for s in successes],
            "low_level_steps": 50.0 * t,
            "seeds": [EVAL_SEED, EVAL_SEED + EVAL - 1],
        },
    )
    return r


def write_jsonl(path: Path, records: list[dict[str, Any]]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def section(md: str, heading: str) -> str:
    """The text under a heading (``## X`` or ``### X``) up to the next heading of any
    level."""
    level = heading.split(" ", 1)[0]
    part = md.split(heading + "\n", 1)[1]
    return re.split(rf"\n#{{2,{len(level)}}} ", part, maxsplit=1)[0]


def table_rows(text: str) -> list[list[str]]:
    """The body rows of the first Markdown table in ``text``, as stripped cells."""
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in row.split("|")[1:-1]] for row in rows[1:]]


def iqm(scores: list[float]) -> float:
    """The interquartile mean: the mean of the middle half of the sorted scores."""
    x = np.sort(np.asarray(scores, dtype=float))
    q = len(x) // 4
    return float(x[q : len(x) - q].mean())


# ---------------------------------------------------------------------------- (a) set-ups
TWO_SUITES = """
[mw-objects]
description = "object frames"
suite_env = "metaworld"
episodes_per_waypoint = 20
eval_episodes = 20
seeds = 3
tasks = [
    { task = "reach-v3", num_waypoints = 1, anchors = ["goal"] },
    { task = "push-v3", num_waypoints = 2, anchors = ["object", "goal"] },
]
[mw-objects.reference]
source = "a made-up table"
metric = "success"
[mw-objects.reference.scores.push-v3]
ours = [0.5, 0.1]
td3 = [0.2, 0.05]

[mw-workspace]
description = "workspace waypoints"
suite_env = "metaworld"
episodes_per_waypoint = 20
eval_episodes = 20
seeds = 3
reference = "mw-objects"
tasks = [
    { task = "reach-v3", num_waypoints = 1 },
    { task = "push-v3", num_waypoints = 2 },
]
"""

LABELS = {
    ("reach-v3", "objects"): "reach-v3 [anchors=goal]",
    ("reach-v3", "workspace"): "reach-v3 [anchors=workspace]",
    ("push-v3", "objects"): "push-v3 [anchors=object,goal]",
    ("push-v3", "workspace"): "push-v3 [anchors=workspace]",
}


@pytest.fixture(scope="module")
def two_suites(tmp_path_factory) -> tuple[Path, Path, Path]:
    """The issue's case: one sweep per suite (object frames, workspace waypoints) of the
    same task names, ours and sac-wp, seeds 0-2, in two files, and their suites file."""
    d = tmp_path_factory.mktemp("two-suites")
    suites = d / "suites.toml"
    suites.write_text(TWO_SUITES)
    files = []
    for frames, suite in (("objects", "mw-objects"), ("workspace", "mw-workspace")):
        recs = [
            record(
                task,
                agent,
                seed,
                (0.9 if frames == "objects" else 0.3)
                - 0.05 * seed
                - (0.2 if agent != "ours" else 0),
                suite=suite,
                anchors="object frames" if frames == "objects" else None,
            )
            for seed in range(3)
            for task in WAYPOINTS
            for agent in ("ours", "sac-wp")
        ]
        files.append(write_jsonl(d / f"{frames}.jsonl", recs))
    return files[0], files[1], suites


def test_two_suites_of_one_task_name_are_four_tasks_labelled_by_their_anchors(two_suites, tmp_path):
    a, b, suites = two_suites
    results = load_results([a, b])
    assert results.tasks == [
        LABELS[("reach-v3", "objects")],
        LABELS[("reach-v3", "workspace")],
        LABELS[("push-v3", "objects")],
        LABELS[("push-v3", "workspace")],
    ]
    assert results.task_names == {label: task for (task, _), label in LABELS.items()}
    assert results.task_differences == {
        "reach-v3": {"anchors": ["goal", "workspace"]},
        "push-v3": {"anchors": ["object,goal", "workspace"]},
    }
    assert results.labels == ["ours", "sac-wp"] and results.budget_groups == [None]

    paths = write_report([a, b], tmp_path / "out", suites_file=suites, **FAST)
    md = paths.markdown.read_text()
    # Every per-task section is one set-up, labelled, with its own anchors and 3 seeds.
    for (task, frames), label in LABELS.items():
        text = section(md, f"### {label}")
        anchors = ", ".join(OBJECT_ANCHORS[task]) if frames == "objects" else "workspace"
        assert f"(anchors: {anchors})" in text
        rows = table_rows(text)
        assert [r[0] for r in rows] == ["ours", "sac-wp"]
        assert all(r[1] == "3 (0-2)" for r in rows)
    # The leaderboard uses every run: 4 tasks x 3 seeds per agent, nothing dropped.
    board = table_rows(section(md, "## Leaderboard"))
    assert [(r[1], r[4], r[5], r[7]) for r in board] == [
        ("ours", "4/4", "12", ""),
        ("sac-wp", "4/4", "12", ""),
    ]
    assert "uneven seeds" not in md and "left out" not in md
    assert (
        "Kept apart: 2 set-ups each of reach-v3, push-v3 (differing in anchors), each a task "
        "of its own." in md
    )
    # Published numbers (keyed by name) beside each suite's own set-up, labelled.
    for suite, frames in (("mw-objects", "objects"), ("mw-workspace", "workspace")):
        rows = table_rows(section(md, f"## Beside the published numbers ({suite})"))
        assert [(r[0], r[1]) for r in rows] == [
            (LABELS[("push-v3", frames)], "ours"),
            (LABELS[("push-v3", frames)], "td3"),
            (LABELS[("push-v3", frames)], "sac-wp"),
        ]
        assert rows[0][2] == "3 (0-2)" and rows[0][6] == "0.500 ± 0.100"
    assert 'id="task-push-v3-anchors-object-goal"' in paths.html.read_text()


def test_pooling_two_set_ups_by_task_name_is_refused_naming_the_fields(
    two_suites, tmp_path, capsys
):
    from waypoint_rl.cli import main

    a, b, suites = two_suites
    message = (
        r"--pool-task-names: cannot pool runs by task name: reach-v3 has 2 set-ups differing "
        r"in anchors \(goal \| workspace\); push-v3 has 2 set-ups differing in anchors "
        r"\(object,goal \| workspace\)"
    )
    with pytest.raises(ValueError, match=message):
        write_report([a, b], tmp_path / "out", pool_task_names=True, **FAST)
    assert not (tmp_path / "out").exists()
    args = ["report", str(a), str(b), "--suites-file", str(suites), "--out", str(tmp_path / "cli")]
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--pool-task-names"])
    assert exit_.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    # One set-up per name: nothing to refuse, the same report as without the option.
    one = write_report([a], tmp_path / "one", pool_task_names=True, **FAST)
    plain = write_report([a], tmp_path / "plain", **FAST)
    assert one.markdown.read_text() == plain.markdown.read_text()
    assert "### push-v3\n" in plain.markdown.read_text()  # a single set-up keeps its name


# ---------------------------------------------------------------------------- (b) budgets
#: (agent, episodes per waypoint) -> task -> evaluation success of seeds 0-3.
BUDGET_SCORES = {
    ("ours", 100): {"reach-v3": [0.9, 1.0, 0.8, 0.95], "push-v3": [0.5, 0.6, 0.4, 0.7]},
    ("ours", 200): {"reach-v3": [1.0, 1.0, 1.0, 1.0], "push-v3": [0.9, 0.85, 1.0, 0.95]},
    ("sac-wp", 100): {"reach-v3": [0.5, 0.4, 0.6, 0.3], "push-v3": [0.1, 0.0, 0.2, 0.05]},
    ("sac-wp", 200): {"reach-v3": [0.8, 0.7, 0.9, 0.75], "push-v3": [0.3, 0.35, 0.25, 0.4]},
}


def budget_scores(agent: str, per_wp: int) -> list[float]:
    """Every run's score of ``agent`` at ``per_wp``, over tasks and seeds."""
    return [s for rates in BUDGET_SCORES[(agent, per_wp)].values() for s in rates]


@pytest.fixture(scope="module")
def two_budgets(tmp_path_factory) -> Path:
    """One file: ours and sac-wp at 100 and 200 episodes per waypoint, seeds 0-3."""
    recs = [
        record(task, agent, seed, rate, per_wp=per_wp)
        for (agent, per_wp), by_task in BUDGET_SCORES.items()
        for task, rates in by_task.items()
        for seed, rate in enumerate(rates)
    ]
    return write_jsonl(tmp_path_factory.mktemp("budgets") / "budgets.jsonl", recs)


def test_two_budgets_in_one_file_get_a_leaderboard_each(two_budgets, tmp_path):
    results = load_results([two_budgets])
    assert results.budgets == [100, 200] and results.budget_groups == [100, 200]
    assert results.labels == [
        "ours [100/wp]",
        "ours [200/wp]",
        "sac-wp [100/wp]",
        "sac-wp [200/wp]",
    ]
    paths = write_report([two_budgets], tmp_path / "out", **FAST)
    md = paths.markdown.read_text()
    assert "32 runs: 2 agents (4 leaderboard entries) x 2 tasks x seeds 0-3." in md
    assert "Kept apart: budgets: 100, 200 episodes per waypoint (one leaderboard each)." in md
    for per_wp in (100, 200):
        rows = table_rows(section(md, f"### Leaderboard: {per_wp} episodes per waypoint"))
        scores = {a: budget_scores(a, per_wp) for a in ("ours", "sac-wp")}
        expected = sorted(((iqm(scores[a]), a) for a in scores), reverse=True)
        assert [(r[0], r[1], r[4], r[5]) for r in rows] == [
            (str(rank), f"{agent} [{per_wp}/wp]", "2/2", "8")
            for rank, (_, agent) in enumerate(expected, start=1)
        ]
        for (value, _), row in zip(expected, rows, strict=True):
            assert row[2].startswith(f"{value:.2f} [")
        assert rows[0][3].startswith(f"{np.mean(scores['ours']):.2f} [")
        improvement = table_rows(section(md, f"### Improvement: {per_wp} episodes per waypoint"))
        assert [r[0] for r in improvement] == [f"ours [{per_wp}/wp] > sac-wp [{per_wp}/wp]"]
    # The values above, spelled out: they are not the pooled ones.
    assert "| 1 | ours [100/wp] | 0.75 [" in md and "| 2 | sac-wp [100/wp] | 0.25 [" in md
    assert "| 1 | ours [200/wp] | 0.99 [" in md and "| 2 | sac-wp [200/wp] | 0.55 [" in md
    assert "ours [100/wp] > sac-wp [200/wp]" not in md
    push = table_rows(section(md, "### push-v3"))
    assert sorted(r[0] for r in push) == sorted(results.labels)
    assert "training episodes 200/400" in section(md, "### push-v3")
    page = paths.html.read_text()
    for per_wp in (100, 200):
        assert f'id="leaderboard-{per_wp}"' in page and f'id="improvement-{per_wp}"' in page
    assert {p.name for p in paths.images} >= {
        "leaderboard-100.png",
        "leaderboard-200.png",
        "improvement-100.png",
        "improvement-200.png",
    }


def test_one_leaderboard_pools_budgets_but_labels_keep_them(two_budgets, tmp_path):
    md = write_report(
        [two_budgets], tmp_path / "out", one_leaderboard=True, **FAST
    ).markdown.read_text()
    assert "### Leaderboard:" not in md
    rows = table_rows(section(md, "## Leaderboard"))
    assert [(r[1], r[2][:4], r[5]) for r in rows] == [
        ("ours [200/wp]", "0.99", "8"),
        ("ours [100/wp]", "0.75", "8"),
        ("sac-wp [200/wp]", "0.55", "8"),
        ("sac-wp [100/wp]", "0.25", "8"),
    ]
    assert "pooled into one leaderboard (`--one-leaderboard`)" in md


def test_tasks_with_a_budget_each_share_one_leaderboard(tmp_path):
    """A suite may give each task its own budget (robosuite-paper: Lift 200, Door 300 per
    waypoint): no task ran at two budgets, so one leaderboard and plain labels."""
    recs = [
        record(task, agent, seed, 0.5, per_wp=100 * WAYPOINTS[task])
        for task in WAYPOINTS
        for agent in ("ours", "sac-wp")
        for seed in range(2)
    ]
    results = load_results([write_jsonl(tmp_path / "r.jsonl", recs)])
    assert results.budgets == [100, 200] and results.budget_groups == [None]
    assert results.labels == ["ours", "sac-wp"]


# ---------------------------------------------------------------------------- (c) agents
def test_two_override_sets_of_one_agent_are_two_entries_with_their_settings(tmp_path):
    recs = []
    for seed in range(2):
        for task, t in WAYPOINTS.items():
            recs.append(record(task, "ours", seed, 0.9))
            recs.append(
                record(
                    task,
                    "ours",
                    seed,
                    0.5,
                    overrides={"prior_scale": 1.0},
                    agent_config=ours_config(20, t, prior_scale=1.0),
                )
            )
            recs.append(record(task, "sac-wp", seed, 0.3))
    path = write_jsonl(tmp_path / "r.jsonl", recs)
    results = load_results([path])
    assert results.labels == ["ours (prior_scale=3.0)", "ours (prior_scale=1.0)", "sac-wp"]
    md = write_report([path], tmp_path / "out", **FAST).markdown.read_text()
    board = table_rows(section(md, "## Leaderboard"))
    assert [(r[1], r[2][:4], r[5]) for r in board] == [
        ("ours (prior_scale=3.0)", "0.90", "4"),
        ("ours (prior_scale=1.0)", "0.50", "4"),
        ("sac-wp", "0.30", "4"),
    ]
    assert "Kept apart: ours ran in 2 configurations (prior_scale)." in md
    improvement = table_rows(section(md, "## Probability of improvement of ours"))
    assert [r[0] for r in improvement] == [
        "ours (prior_scale=3.0) > sac-wp",
        "ours (prior_scale=1.0) > sac-wp",
    ]
    configs = section(md, "### Agent configurations")
    assert "`ours (prior_scale=1.0)`:" in configs and "prior_scale = 1.0" in configs


def test_one_agent_with_two_resolved_configs_is_two_entries(tmp_path):
    """The same agent name and overrides at two commits whose configs differ (a default
    changed: prior_scale): two entries; a key only the newer commit records (joint_plan,
    added with the older behaviour as its value) does not split them; keys that differ
    only between tasks (sac-wp's learning_starts, ours's total budget) are one
    configuration sized to its task."""
    recs = []
    for task, t in WAYPOINTS.items():
        for seed in range(3):  # the older commit: no joint_plan key, prior_scale 1
            cfg = ours_config(20, t, prior_scale=1.0)
            recs.append(record(task, "ours", seed, 0.8, agent_config=cfg))
        for seed in range(3, 5):  # the newer one: joint_plan=False, prior_scale 3
            cfg = ours_config(20, t, joint_plan=False)
            recs.append(record(task, "ours", seed, 0.4, agent_config=cfg))
        for seed in range(5):
            recs.append(record(task, "sac-wp", seed, 0.6))
    path = write_jsonl(tmp_path / "r.jsonl", recs)
    results = load_results([path])
    assert results.labels == ["ours (prior_scale=1.0)", "ours (prior_scale=3.0)", "sac-wp"]
    assert [(c.agent, c.keys) for c in results.agent_configs] == [("ours", ["prior_scale"])]
    md = write_report([path], tmp_path / "out", **FAST).markdown.read_text()
    board = table_rows(section(md, "## Leaderboard"))
    assert [(r[1], r[5], r[7]) for r in board] == [
        ("ours (prior_scale=1.0)", "6", ""),
        ("sac-wp", "10", ""),
        ("ours (prior_scale=3.0)", "4", ""),
    ]
    assert "Kept apart: ours ran in 2 configurations (prior_scale)." in md
    reach = table_rows(section(md, "### reach-v3"))
    assert {(r[0], r[1]) for r in reach} == {
        ("ours (prior_scale=1.0)", "3 (0-2)"),
        ("ours (prior_scale=3.0)", "2 (3-4)"),
        ("sac-wp", "5 (0-4)"),
    }


def test_a_key_recorded_by_newer_runs_only_pools_where_they_agree(tmp_path):
    """Records written before a setting existed lack its key: with every newer record of
    the task agreeing on its value (joint_plan=False) they are one configuration; where the
    newer records disagree (True and False), the key tells three apart, '—' among them."""
    recs = []
    for task, t in WAYPOINTS.items():
        recs += [record(task, "ours", s, 0.8, agent_config=ours_config(20, t)) for s in (0, 1)]
        cfg = ours_config(20, t, joint_plan=False)
        recs += [record(task, "ours", s, 0.4, agent_config=cfg) for s in (2, 3)]
    results = load_results([write_jsonl(tmp_path / "a.jsonl", recs)])
    assert results.labels == ["ours"] and len(results.of("ours")) == 4 * len(WAYPOINTS)
    for task, t in WAYPOINTS.items():
        cfg = ours_config(20, t, joint_plan=True)
        recs.append(record(task, "ours", 4, 0.9, agent_config=cfg))
    results = load_results([write_jsonl(tmp_path / "b.jsonl", recs)])
    assert results.labels == [
        "ours (joint_plan=—)",
        "ours (joint_plan=False)",
        "ours (joint_plan=True)",
    ]


def test_the_same_run_key_at_two_commits_is_two_configurations(tmp_path):
    """Two files with the same runs (same key: suite, task, agent, seed, requested config)
    whose resolved configs differ: both kept, as two configurations; with the same resolved
    config the later file's record wins, as for a rerun."""
    old = [
        record(t, "ours", seed, 0.8, agent_config=ours_config(20, n, prior_scale=1.0))
        for t, n in WAYPOINTS.items()
        for seed in range(2)
    ]
    new = [
        record(t, "ours", seed, 0.4, agent_config=ours_config(20, n, joint_plan=False))
        for t, n in WAYPOINTS.items()
        for seed in range(2)
    ]
    a, b = write_jsonl(tmp_path / "a.jsonl", old), write_jsonl(tmp_path / "b.jsonl", new)
    results = load_results([a, b])
    assert results.labels == ["ours (prior_scale=1.0)", "ours (prior_scale=3.0)"]
    for label, rate in (("ours (prior_scale=1.0)", 0.8), ("ours (prior_scale=3.0)", 0.4)):
        runs = results.of(label)
        assert [(r["task"], r["seed"]) for r in runs] == [
            (t, s) for t in sorted(WAYPOINTS) for s in range(2)
        ]
        assert {r["eval"]["success_rate"] for r in runs} == {rate}
    rerun = [
        record(t, "ours", seed, 0.6, agent_config=ours_config(20, n, prior_scale=1.0))
        for t, n in WAYPOINTS.items()
        for seed in range(2)
    ]
    results = load_results([a, write_jsonl(tmp_path / "c.jsonl", rerun)])
    assert results.labels == ["ours"] and len(results.runs) == 4
    assert {r["eval"]["success_rate"] for r in results.runs} == {0.6}


def test_overrides_that_resolve_alike_are_still_told_apart(tmp_path):
    recs = []
    for task in WAYPOINTS:
        recs.append(record(task, "ours", 0, 0.5))
        recs.append(record(task, "ours", 0, 0.5, overrides={"prior_scale": 3.0}))
    results = load_results([write_jsonl(tmp_path / "r.jsonl", recs)])
    # Both resolve prior_scale to 3.0: only the overrides tell them apart, so they show.
    assert results.labels == ["ours (overrides={})", 'ours (overrides={"prior_scale":3.0})']


# ---------------------------------------------------------------------------- (e) regression
COMMITTED_REPORTS = sorted(p.name for p in RESULTS.glob("*-report") if (p / "report.md").exists())


@pytest.mark.parametrize("report", COMMITTED_REPORTS)
def test_every_committed_report_is_what_its_results_file_gives(report, tmp_path, monkeypatch):
    """Each committed report.md is regenerated byte for byte from its results file by the
    command it names (robosuite-objects: one set-up per task, a budget of its own per task,
    a published table; the metaworld ones: several agents, budgets and merged records), so
    no committed table can drift from the data or from the code that renders it."""
    monkeypatch.chdir(REPO)
    source = f"benchmarks/results/{report.removesuffix('-report')}.jsonl"
    committed = RESULTS / report / "report.md"
    command = f"waypoint-rl report {source} --out benchmarks/results/{report}"
    assert command in committed.read_text(), "the report names another command"
    paths = write_report([source], tmp_path / "out", command=command)
    assert paths.markdown.read_text() == committed.read_text()


def test_markdown_shows_names_holding_tags_as_text(tmp_path):
    """A task or agent name with a tag in it is escaped in report.md as in report.html:
    shown, never interpreted."""
    recs = [
        r
        for seed in range(2)
        for r in (
            {**record("reach-v3", "ours", seed, 0.5), "agent": "<script>alert(1)</script>"},
            record("reach-v3", "sac-wp", seed, 0.5),
        )
    ]
    for r in recs:
        r["task"] = "reach<img src=x onerror=alert(1)>"
    path = write_jsonl(tmp_path / "r.jsonl", recs)
    report = write_report([path], tmp_path / "out", **FAST)
    md, page = report.markdown.read_text(), report.html.read_text()
    # Outside code (where Markdown shows text literally) no tag survives.
    prose = re.sub(r"`[^`]*`", "", re.sub(r"```.*?```", "", md, flags=re.S))
    assert "<script>" not in prose and "<img" not in prose
    assert "&lt;script>alert(1)&lt;/script>" in md and "reach&lt;img src=x" in md
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)" in page
