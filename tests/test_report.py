"""The benchmark report from a synthetic results file: files, leaderboard order, statistics,
self-containment, reproducibility, and the HTML as a real headless browser renders it.

The browser test needs Debian's ``chromium`` and ``chromium-driver`` and the ``selenium``
package; it fails when they are missing unless ``WAYPOINT_RL_SKIP_BROWSER=1`` is set.
"""

from __future__ import annotations

import json
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from waypoint_rl.bench import load_results, write_report
from waypoint_rl.bench.results import config_hash

TASKS = {"reach-v3": 1, "push-v3": 2}
#: Agent -> probability of success: the leaderboard must come out in this order.
SKILL = {"ours": 0.9, "sac": 0.55, "ppo": 0.25, "rsl-ppo": 0.0}
#: An agent run on reach-v3 only: best scores, but ranked after every complete agent.
PARTIAL = "sac-wp"
RANKING = [*SKILL, PARTIAL]
SEEDS = (0, 1, 2)
EPISODES, EVAL_EPISODES = 40, 20
FAST = {"reps": 300, "poi_reps": 60}


def synthetic_record(task: str, agent: str, seed: int, status: str = "ok") -> dict[str, Any]:
    """A record as the runner writes it, with made-up numbers."""
    rng = np.random.default_rng([seed, len(agent), TASKS[task]])
    t = TASKS[task]
    p = SKILL.get(agent, 1.0)
    train_p = p * np.linspace(0.0, 1.0, EPISODES)
    successes = [bool(x) for x in rng.random(EPISODES) < train_p]
    eval_successes = [bool(x) for x in rng.random(EVAL_EPISODES) < p]
    requested = {
        "task": {
            "suite_env": "metaworld",
            "task": task,
            "num_waypoints": t,
            "steps_per_waypoint": 50,
            "success_bonus": 500.0,
            "anchors": None,
            "env_kwargs": {},
        },
        "overrides": {},
        "episodes": EPISODES,
        "eval_episodes": EVAL_EPISODES,
        "eval_seed": 1_000_000,
    }
    ok = status == "ok"
    return {
        "schema": 1,
        "status": status,
        "suite": "synthetic",
        "task": task,
        "agent": agent,
        "seed": seed,
        "episodes": EPISODES,
        "eval_episodes": EVAL_EPISODES,
        "eval_seed": 1_000_000,
        "config_hash": config_hash(requested),
        "config": {"agent": {"lr": 0.001, "name": agent}, **requested},
        "command": "waypoint-rl bench --suite synthetic --seeds 3",
        "git": {"commit": "0123abcd" * 5, "dirty": False},
        "backend": "process",
        "versions": {"python": "3.11.7", "numpy": "1.26.4", "waypoint_rl": "0.1.0"},
        "machine": {"cpu_count": 2, "platform": "Linux-x86_64", "machine": "x86_64"},
        "started_at": "2026-01-01T00:00:00+00:00",
        "finished_at": f"2026-01-01T00:0{seed}:00+00:00",
        "train_s": 10.0 * (1 + len(agent)) if ok else None,
        "eval_s": 1.0 if ok else None,
        "wall_s": 12.0 * (1 + len(agent)),
        "train": {
            "returns": [float(10 * s + rng.normal()) for s in successes] if ok else [],
            "successes": successes if ok else [],
            "low_level_steps": [50 * t] * EPISODES if ok else [],
            "episodes": EPISODES if ok else 0,
            "total_low_level_steps": 50 * t * EPISODES if ok else 0,
        },
        "eval": {
            "episodes": EVAL_EPISODES,
            "success_rate": float(np.mean(eval_successes)),
            "mean_return": float(10 * np.mean(eval_successes)),
            "successes": eval_successes,
            "returns": [10.0 * s for s in eval_successes],
            "low_level_steps": 50.0 * t,
            "seeds": [1_000_000, 1_000_000 + EVAL_EPISODES - 1],
        }
        if ok
        else None,
        "error": None
        if ok
        else {"stage": "train", "type": "RuntimeError", "message": "diverged", "traceback": "…"},
    }


@pytest.fixture(scope="module")
def results_file(tmp_path_factory) -> Path:
    """Every agent on every task and seed; a failed run with no success, a failed run that
    a later retry fixed, and a torn last line."""
    path = tmp_path_factory.mktemp("results") / "results.jsonl"
    lines = [json.dumps(synthetic_record("push-v3", "sac", 2, "error"))]  # retried below
    for seed in SEEDS:
        for task in TASKS:
            for agent in SKILL:
                lines.append(json.dumps(synthetic_record(task, agent, seed)))
        lines.append(json.dumps(synthetic_record("reach-v3", PARTIAL, seed)))
    lines.append(json.dumps(synthetic_record("reach-v3", "ppo", 3, "error")))
    torn = json.dumps(synthetic_record("push-v3", "ours", 9))[:100]
    path.write_text("\n".join(lines) + "\n" + torn)
    return path


@pytest.fixture(scope="module")
def report(results_file: Path, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    with pytest.warns(RuntimeWarning, match="torn last line"):
        paths = write_report([results_file], out, command="waypoint-rl report x", **FAST)
    return paths


def leaderboard_agents(md: str) -> list[str]:
    """Agent names of the Markdown leaderboard table, in row order."""
    section = md.split("## Leaderboard", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "Rank" not in line]
    return [row.split("|")[2].strip() for row in rows]


class _Collect(HTMLParser):
    """Tags, attributes and the leaderboard rows of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.table: str | None = None
        self.leaderboard_rows: list[str | None] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self.table = a.get("id")
        if tag == "tr" and self.table == "leaderboard" and "data-agent" in a:
            self.leaderboard_rows.append(a["data-agent"])

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self.table = None


def test_report_writes_markdown_html_and_pngs(report):
    assert report.markdown.is_file() and report.html.is_file()
    names = {p.name for p in report.images}
    assert {
        "leaderboard.png",
        "improvement.png",
        "curves_episodes.png",
        "curves_steps.png",
    } <= names
    for p in report.images:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = report.markdown.read_text()
    for name in names:
        assert f"]({name})" in md


def test_leaderboard_ranks_every_agent_by_iqm_losers_included(report):
    md = report.markdown.read_text()
    assert leaderboard_agents(md) == RANKING  # the skill order, rsl-ppo (0 %), then partial
    assert "| 4 | rsl-ppo | 0.00 [0.00, 0.00] |" in md
    assert "| 5 | sac-wp | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] | 1/2 |" in md
    assert "no runs on push-v3" in md
    assert "IQM" in md and "stratified bootstrap" in md and "300 replications" in md


def test_per_task_tables_and_improvement_and_provenance(report, results_file):
    md = report.markdown.read_text()
    for task in TASKS:
        assert f"### {task}" in md
    assert "Student-t" in md
    assert "| ours > rsl-ppo | 1.00 [1.00, 1.00] | 2 |" in md  # ours always wins
    assert "waypoint-rl bench --suite synthetic --seeds 3    # 27 runs" in md
    assert "waypoint-rl report x" in md
    assert "0123abcd" in md and "numpy" in md and "1.26.4" in md
    assert "Training episodes" in md and "20 (1_000_000..1_000_019)" in md
    # Failed runs: the one never fixed is listed, the retried one is not.
    failed = md.split("## Failed runs", 1)[1].split("\n## ", 1)[0]
    assert "| reach-v3 | ppo | 3 | train | RuntimeError: diverged |" in failed
    assert "| push-v3 | sac | 2 |" not in failed
    with pytest.warns(RuntimeWarning, match="torn last line"):
        results = load_results([results_file])
    assert len(results.runs) == (len(TASKS) * len(SKILL) + 1) * len(SEEDS)


def test_report_sections_come_in_order(report):
    md = report.markdown.read_text()
    assert md.startswith("# waypoint_rl benchmark: synthetic\n")
    assert [line[3:] for line in md.splitlines() if line.startswith("## ")] == [
        "Leaderboard",
        "Probability of improvement of ours",
        "Per task",
        "Frame strips",
        "Sample efficiency",
        "Wall-clock",
        "Failed runs",
        "How these results were made",
    ]
    images = [p.name for p in report.images]
    assert images == [
        "leaderboard.png",
        "improvement.png",
        "curves_episodes.png",
        "curves_steps.png",
        "wallclock.png",
    ]


def test_html_is_self_contained_with_a_real_leaderboard_table(report):
    page = report.html.read_text()
    parser = _Collect()
    parser.feed(page)
    assert parser.leaderboard_rows == RANKING
    tags = [t for t, _ in parser.tags]
    assert "script" not in tags and "link" not in tags and "iframe" not in tags
    for tag, attrs in parser.tags:
        for key in ("src", "href"):
            value = attrs.get(key)
            assert value is None or value.startswith(("data:", "#")), (tag, key, value)
    imgs = [a for t, a in parser.tags if t == "img"]
    assert len(imgs) == len(report.images)
    assert all(a["src"].startswith("data:image/png;base64,") for a in imgs)
    assert "http://" not in page and "https://" not in page and "@import" not in page


def test_report_is_reproducible_and_merges_files(results_file, report, tmp_path):
    lines = results_file.read_text().splitlines()[:-1]  # whole lines only
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    a.write_text("\n".join(lines[:10]) + "\n")
    b.write_text("\n".join(lines[10:]) + "\n")
    merged = write_report([a, b], tmp_path / "merged", command="waypoint-rl report x", **FAST)
    again = write_report([a, b], tmp_path / "again", command="waypoint-rl report x", **FAST)
    md = merged.markdown.read_text()
    assert md == again.markdown.read_text()
    assert merged.html.read_text() == again.html.read_text()
    assert leaderboard_agents(md) == RANKING
    # The same numbers as the single-file report (the bootstrap seed is fixed per estimate).
    single = report.markdown.read_text()
    board = single.split("## Leaderboard", 1)[1].split("\n## ", 1)[0]
    assert board == md.split("## Leaderboard", 1)[1].split("\n## ", 1)[0]


REFERENCE_SUITES = """
[synthetic]
suite_env = "metaworld"
episodes = 40
tasks = [
    { task = "reach-v3", num_waypoints = 1 },
    { task = "push-v3", num_waypoints = 2 },
]
[synthetic.reference]
source = "a made-up table"
metric = "return"
horizon = 100
[synthetic.reference.scores.reach-v3]
sac = [5.0, 0.5]
ours = [9.5, 0.1]
td3 = [1.0, 0.0]
"""


def reference_rows(md: str) -> dict[str, list[str]]:
    """Rows of the Markdown section beside the published numbers, by "task/agent"."""
    section = md.split("## Beside the published numbers", 1)[1].split("\n## ", 1)[0]
    rows = [line.split("|")[1:-1] for line in section.splitlines() if line.startswith("| ")]
    return {f"{r[0].strip()}/{r[1].strip()}": [c.strip() for c in r] for r in rows[1:]}


def test_report_puts_runs_beside_a_suites_published_numbers(results_file, tmp_path):
    suites = tmp_path / "suites.toml"
    suites.write_text(REFERENCE_SUITES)
    lines = results_file.read_text().splitlines()[:-1]
    clean = tmp_path / "r.jsonl"
    clean.write_text("\n".join(lines) + "\n")
    paths = write_report(
        [clean], tmp_path / "out", command="waypoint-rl report x", suites_file=suites, **FAST
    )
    rows = reference_rows(paths.markdown.read_text())
    # Every published agent (run or not) and every agent that ran on the task: a losing row
    # is never left out; push-v3 has no published numbers, so no rows.
    assert set(rows) == {f"reach-v3/{a}" for a in [*SKILL, PARTIAL, "td3"]}
    assert list(rows)[:3] == ["reach-v3/sac", "reach-v3/ours", "reach-v3/td3"]
    assert rows["reach-v3/td3"][2] == "not run" and rows["reach-v3/td3"][6] == "1.00 ± 0.00"
    # ours: every evaluation episode of the three seeds pooled, computed here independently
    results = load_results([clean])
    pooled = np.concatenate([r["eval"]["returns"] for r in results.of("ours", "reach-v3")])
    assert pooled.size == 3 * EVAL_EPISODES
    se = pooled.std(ddof=1) / np.sqrt(pooled.size)
    ours = rows["reach-v3/ours"]
    assert ours[2] == "3 (0-2)" and ours[3] == str(3 * EVAL_EPISODES)
    assert ours[4] == f"{pooled.mean():.2f} ± {se:.2f}"
    # each seed: its mean ± s.e. over its own episodes, and its success rate
    each = []
    for r in results.of("ours", "reach-v3"):
        x = np.asarray(r["eval"]["returns"])
        rate = 100 * np.mean(r["eval"]["successes"])
        each.append(f"{x.mean():.2f} ± {x.std(ddof=1) / np.sqrt(x.size):.2f} ({rate:.0f} %)")
    assert ours[5] == ", ".join(each)
    assert ours[6] == "9.50 ± 0.10" and ours[7] == f"{pooled.mean() - 9.5:.2f}"
    assert ours[-3:] == ["50", f"{pooled.mean() / 50:.3f}", "0.095"]  # per step: 50 vs 100
    assert rows["reach-v3/ppo"][6] == "—"  # ran, nothing published
    assert 'id="reference-synthetic"' in paths.html.read_text()
    # The packaged suites file has no "synthetic" suite: no such section.
    plain = write_report([clean], tmp_path / "plain", **FAST)
    assert "Beside the published numbers" not in plain.markdown.read_text()


def test_packaged_robosuite_suite_carries_the_papers_table_one():
    from waypoint_rl.bench import get_suite

    ref = get_suite("robosuite-paper").reference
    assert ref.metric == "return" and ref.horizon == 100
    assert ref.scores["Lift"]["ours"] == (68.83, 0.02)
    assert ref.scores["Lift"]["sac"] == (44.31, 2.06)
    assert ref.scores["DoorSimple"]["ours"] == (63.01, 2.19)
    assert ref.scores["DoorSimple"]["ppo"] == (4.58, 0.20)
    assert set(ref.scores["DoorSimple"]) == {"sac", "ppo", "sac-wp", "ppo-wp", "ours"}


@pytest.mark.parametrize(
    "change, message",
    [
        (("scores.reach-v3]", "scores.door-v3]"), r"task 'door-v3' is not one of the suite's"),
        (("[5.0, 0.5]", "[5.0]"), r"scores\.reach-v3\.sac: expected \[mean, standard error"),
        (("[5.0, 0.5]", "[5.0, -1.0]"), r"scores\.reach-v3\.sac: expected"),
        (
            ('metric = "return"', 'metric = "iqm"'),
            r"metric: expected one of \('return', 'success'\)",
        ),
        (("horizon = 100", "horizon = 0"), r"horizon: expected an integer >= 1"),
        (('source = "a made-up table"', 'source = ""'), r"source: expected where"),
        (("horizon = 100", "colour = 1"), r"reference: unknown key\(s\) \['colour'\]"),
    ],
)
def test_malformed_reference_names_the_key(tmp_path, change, message):
    from waypoint_rl.bench import load_suites

    path = tmp_path / "bad.toml"
    path.write_text(REFERENCE_SUITES.replace(*change))
    with pytest.raises(ValueError, match=message):
        load_suites(path)


LINKED_SUITE = """
[linked]
suite_env = "metaworld"
episodes = 40
reference = "synthetic"
tasks = [{ task = "reach-v3", num_waypoints = 1, anchors = ["object"] }]
"""


def test_a_suite_can_share_another_suites_published_numbers(tmp_path):
    from waypoint_rl.bench import load_suites

    path = tmp_path / "suites.toml"
    path.write_text(REFERENCE_SUITES + LINKED_SUITE)
    suites = load_suites(path)
    assert suites["linked"].reference == suites["synthetic"].reference
    assert suites["linked"].reference.scores["reach-v3"]["ours"] == (9.5, 0.1)
    # The shared table must still fit the linking suite's tasks.
    path.write_text(REFERENCE_SUITES + LINKED_SUITE.replace('"reach-v3"', '"pick-place-v3"'))
    with pytest.raises(ValueError, match=r"suite 'linked' reference: scores: task 'reach-v3'"):
        load_suites(path)
    for target in ("nowhere", "linked"):  # no such suite; a suite without its own table
        path.write_text(REFERENCE_SUITES + LINKED_SUITE.replace('"synthetic"', f'"{target}"'))
        with pytest.raises(
            ValueError, match=rf"suite 'linked' reference: .*\['synthetic'\].*'{target}'"
        ):
            load_suites(path)


def test_report_without_successful_runs_says_so(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_text(json.dumps(synthetic_record("reach-v3", "ours", 0, "error")) + "\n")
    with pytest.raises(ValueError, match="no successful runs"):
        write_report([path], tmp_path / "out", **FAST)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_report([tmp_path / "missing.jsonl"], tmp_path / "out", **FAST)


# ---------------------------------------------------------------------------- a real browser
def _browser() -> tuple[str, str]:
    """Paths of chromium and chromedriver, or a loud failure (skip with the env var)."""
    skip = os.environ.get("WAYPOINT_RL_SKIP_BROWSER") == "1"
    chromium = next(
        (p for n in ("chromium", "chromium-browser", "google-chrome") if (p := shutil.which(n))),
        None,
    )
    driver = shutil.which("chromedriver") or (
        "/usr/lib/chromium/chromedriver"
        if Path("/usr/lib/chromium/chromedriver").exists()
        else None
    )
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing = "the selenium package"
    else:
        missing = None if chromium and driver else "Debian's chromium and chromium-driver"
    if missing:
        if skip:
            pytest.skip(f"WAYPOINT_RL_SKIP_BROWSER=1 and {missing} missing")
        pytest.fail(
            f"the browser test needs {missing} (apt-get install -y chromium chromium-driver; "
            "pip install selenium), or WAYPOINT_RL_SKIP_BROWSER=1 to skip this test"
        )
    return chromium, driver


def test_report_html_in_a_headless_browser(report, tmp_path):
    chromium, driver_path = _browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.add_argument(f"--user-data-dir={tmp_path / 'profile'}")
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.set_page_load_timeout(60)
        driver.get(report.html.resolve().as_uri())
        assert driver.title.startswith("waypoint_rl benchmark")
        rows = driver.find_elements(By.CSS_SELECTOR, "table#leaderboard tbody tr")
        assert [r.get_attribute("data-agent") for r in rows] == RANKING
        assert rows[0].find_elements(By.TAG_NAME, "td")[1].text == "ours"
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.alt])"
        )
        assert len(images) == len(report.images)
        for complete, width, alt in images:
            assert complete and width > 0, f"image {alt!r} did not render"
    finally:
        driver.quit()
