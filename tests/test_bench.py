"""The benchmark runner: suites, sweeps on worker processes and Ray, resume, failures, CLI.

Most tests drive the runner with a tiny fake agent (this module's ``FakeAgent``, passed as
``agent_factory``), which counts its executions with marker files so that "nothing ran
twice" is checked across processes. One test runs the real ``metaworld-smoke`` suite with
the real ``ours`` agent through the CLI and reports on it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from result_checks import check_evaluation, check_training

from waypoint_rl.bench import get_suite, load_suites, read_records, run_sweep
from waypoint_rl.bench.results import ResultsWriter, done_keys, run_key
from waypoint_rl.bench.runner import parse_overrides, parse_seeds
from waypoint_rl.bench.suites import task_spec

MARKERS = "WAYPOINT_RL_TEST_BENCH_MARKERS"  # folder: one file per executed run
FAIL = "WAYPOINT_RL_TEST_BENCH_FAIL"  # "task/agent/seed": that run raises in train
CRASH = "WAYPOINT_RL_TEST_BENCH_CRASH"  # "task/agent/seed": that run kills its worker
SLOW = "WAYPOINT_RL_TEST_BENCH_SLOW"  # seconds every run sleeps in train
HOLD = "WAYPOINT_RL_TEST_BENCH_HOLD"  # a path: seed-1 runs wait (up to 10 s) until it exists
FAKE_AGENTS = ("good", "bad")
SKILL = {"good": 0.9, "bad": 0.2}

SUITE_TOML = """
[fake-suite]
description = "two tasks for the runner tests"
suite_env = "metaworld"
episodes = 6
eval_episodes = 4
seeds = 2
tasks = [
    { task = "reach-v3", num_waypoints = 1, anchors = ["goal"] },
    { task = "push-v3", num_waypoints = 2, anchors = ["object", "goal"] },
]
"""


class FakeAgent:
    """A BenchAgent stand-in: deterministic from its seed, instant."""

    def __init__(self, name: str, task: Any, seed: int, overrides: dict | None, budget: int):
        self.name, self.task, self.seed = name, task, seed
        self.config = {"skill": SKILL[name], "budget": budget, **(overrides or {})}
        self.closed = False

    def _run_id(self) -> str:
        return f"{self.task.task}/{self.name}/{self.seed}"

    def train(self, episodes: int, on_episode=None) -> None:
        marker_dir = os.environ.get(MARKERS)
        if marker_dir:
            name = self._run_id().replace("/", "__") + f"__{uuid.uuid4().hex}"
            Path(marker_dir, name).touch()
        if os.environ.get(CRASH) == self._run_id():
            os._exit(3)  # the worker process dies: no record comes back
        if os.environ.get(FAIL) == self._run_id():
            raise RuntimeError(f"boom in {self._run_id()}")
        time.sleep(float(os.environ.get(SLOW, "0")))
        hold, t0 = os.environ.get(HOLD), time.monotonic()
        while hold and self.seed == 1 and not Path(hold).exists() and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        rng = np.random.default_rng(self.seed)
        for i in range(episodes):
            p = self.config["skill"] * (i + 1) / episodes
            on_episode(
                {
                    "episode": i,
                    "ret": float(10 * p + rng.normal()),
                    "success": bool(rng.random() < p),
                    "low_level_steps": 50 * self.task.num_waypoints,
                }
            )

    def evaluate(self, episodes: int, seed: int) -> dict[str, Any]:
        rng = np.random.default_rng(seed + self.seed)
        successes = [bool(rng.random() < self.config["skill"]) for _ in range(episodes)]
        returns = [float(10 * s + rng.normal()) for s in successes]
        return {
            "episodes": episodes,
            "success_rate": float(np.mean(successes)),
            "mean_return": float(np.mean(returns)),
            "successes": successes,
            "returns": returns,
            "low_level_steps": 50.0 * self.task.num_waypoints,
        }

    def close(self) -> None:
        self.closed = True


def fake_factory(name: str, task: Any, seed: int, overrides=None, *, budget=None) -> FakeAgent:
    """``make_agent``'s signature, for the fake agents."""
    return FakeAgent(name, task, seed, overrides, budget)


@pytest.fixture
def suite_path(tmp_path: Path) -> Path:
    path = tmp_path / "suites.toml"
    path.write_text(SUITE_TOML)
    return path


@pytest.fixture
def suite(suite_path: Path):
    return get_suite("fake-suite", suite_path)


@pytest.fixture
def markers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "markers"
    d.mkdir()
    monkeypatch.setenv(MARKERS, str(d))
    return d


def executed(markers: Path) -> Counter:
    """How many times each (task, agent, seed) ran."""
    return Counter(tuple(p.name.split("__")[:3]) for p in markers.iterdir())


def sweep(suite, out: Path, **kwargs):
    kwargs.setdefault("agents", list(FAKE_AGENTS))
    kwargs.setdefault("workers", 0)
    return run_sweep(
        suite,
        out,
        agent_factory=fake_factory,
        known_agents=FAKE_AGENTS,
        progress=False,
        log=lambda line: None,
        command="test",
        **kwargs,
    )


# ---------------------------------------------------------------------------- suites
def test_packaged_suites_build_valid_task_specs():
    suites = load_suites()
    assert {"metaworld-smoke", "metaworld-learning", "metaworld-mt10"} <= set(suites)
    for s in suites.values():
        assert s.eval_episodes >= 1 and s.seeds >= 1
        for fields in s.tasks:
            spec = task_spec(fields)  # the real TaskSpec validates task, T and anchors
            assert spec.task == fields["task"]
            assert s.episodes_for(fields) >= 1
    mt10 = [t["task"] for t in suites["metaworld-mt10"].tasks]
    names = "reach push pick-place door-open drawer-open drawer-close button-press-topdown"
    names += " peg-insert-side window-open window-close"
    assert sorted(mt10) == sorted(f"{n}-v3" for n in names.split(" "))


def assert_set_up_as_the_presets(tasks: list[dict]) -> None:
    """Each task of a suite has its Meta-World preset's waypoints, frames, box and bonus
    (and the presets' 50 steps per waypoint)."""
    from waypoint_rl.robots.metaworld import PRESETS, preset

    for t in tasks:
        assert t["task"] in PRESETS, t["task"]
        p = preset(t["task"])
        got = (t["num_waypoints"], t["anchors"], t["anchor_box"], t["success_bonus"])
        # the suites file reads "workspace" (the plain box) as no anchor
        anchors = [None if a == "workspace" else a for a in p["anchors"]]
        box = p.get("anchor_box", 0.2)
        want = (p["num_waypoints"], anchors, list(box) if isinstance(box, tuple) else box)
        assert got == (*want, p["success_bonus"]), t["task"]
        assert t["steps_per_waypoint"] == 50, t["task"]


def test_learning_suite_is_set_up_as_the_presets():
    learning = load_suites()["metaworld-learning"]
    names = ["reach", "button-press-topdown", "push", "drawer-open", "pick-place"]
    assert [t["task"] for t in learning.tasks] == [f"{n}-v3" for n in names]
    assert_set_up_as_the_presets(learning.tasks)


def test_mt10_suite_is_set_up_as_the_presets_so_they_cannot_drift():
    assert_set_up_as_the_presets(load_suites()["metaworld-mt10"].tasks)


def test_heldout_suite_is_every_fourth_task_outside_mt10_set_up_as_the_presets():
    from waypoint_rl.robots.metaworld import TASKS

    suites = load_suites()
    mt10 = {t["task"] for t in suites["metaworld-mt10"].tasks}
    heldout = suites["metaworld-heldout"].tasks
    outside = sorted(set(TASKS) - mt10)
    assert len(outside) == 40
    assert [t["task"] for t in heldout] == outside[::4]
    assert_set_up_as_the_presets(heldout)


def test_malformed_suite_names_the_key(tmp_path: Path):
    path = tmp_path / "bad.toml"
    path.write_text(SUITE_TOML.replace('anchors = ["goal"]', 'anchors = ["goal"], colour = 1'))
    with pytest.raises(ValueError, match=r"reach-v3.*unknown key\(s\) \['colour'\]"):
        load_suites(path)
    path.write_text(SUITE_TOML.replace('"reach-v3"', '"reach-v9"'))
    with pytest.raises(ValueError, match=r"reach-v9.*not a metaworld task"):
        load_suites(path)


def test_seeds_and_overrides_parse_or_name_the_argument():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("0,2,5") == [0, 2, 5]
    assert parse_seeds("7,") == [7]
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds("a,b")
    sets = parse_overrides(
        ["ours.n_members=5", "ours.hidden=[64,64]", "sac.x=abc"], ["ours", "sac"]
    )
    assert sets == {"ours": {"n_members": 5, "hidden": [64, 64]}, "sac": {"x": "abc"}}
    with pytest.raises(ValueError, match=r"--set.*'ppo' is not among"):
        parse_overrides(["ppo.lr=1"], ["ours"])
    with pytest.raises(ValueError, match=r"--set: expected agent\.key=value"):
        parse_overrides(["n_members=5"], ["ours"])


def test_cli_names_the_suites_and_agents_on_a_bad_name(capsys, tmp_path: Path):
    from waypoint_rl.cli import main

    out = str(tmp_path / "r.jsonl")
    with pytest.raises(SystemExit) as e:
        main(["bench", "--suite", "nope", "--out", out])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--suite: unknown suite 'nope'" in err and "metaworld-learning" in err
    with pytest.raises(SystemExit):
        main(["bench", "--suite", "metaworld-smoke", "--agents", "ours,nope", "--out", out])
    err = capsys.readouterr().err
    assert "--agents: unknown agent(s) ['nope']" in err and "'rsl-ppo-wp'" in err
    assert not Path(out).exists()


@pytest.mark.parametrize(
    ("pair", "agent", "key"),
    [
        ("ours.thompson_gripper_flip_lst=true", "ours", "thompson_gripper_flip_lst"),
        ("ours-paper.n_member=3", "ours-paper", "n_member"),
        ("sac-wp.net_arc=[64]", "sac-wp", "net_arc"),
    ],
)
def test_cli_refuses_an_unknown_set_key_before_any_run(capsys, tmp_path: Path, pair, agent, key):
    from waypoint_rl.cli import main

    out = tmp_path / "r.jsonl"
    for dry in ([], ["--dry-run"]):
        with pytest.raises(SystemExit) as e:
            main(["bench", "--suite", "metaworld-smoke", "--agents", agent, "--set", pair,
                  "--out", str(out), "--no-progress", *dry])  # fmt: skip
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert f"--set: unknown key(s) ['{key}'] for agent '{agent}'" in err, err
        assert not out.exists()
    # A known key plans as before.
    args = ["bench", "--suite", "metaworld-smoke", "--agents", "ours", "--dry-run"]
    assert main([*args, "--set", "ours.n_members=3", "--out", str(out)]) == 0
    assert "2 runs, 0 done, 2 to run" in capsys.readouterr().out


def test_every_agents_set_keys_are_the_same_on_every_task_of_every_suite():
    # check_override_keys checks --set against a suite's first task only: that is sound
    # while no agent's keys depend on the task (the library baselines' defaults vary in value
    # by task, not in keys). This fails the day one does.
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("rsl_rl")
    from waypoint_rl.baselines import AGENTS
    from waypoint_rl.baselines.registry import hyperparameter_names
    from waypoint_rl.bench.suites import get_suite, list_suites, task_spec

    specs = [task_spec(dict(t)) for name in list_suites() for t in get_suite(name).tasks]
    assert {s.suite_env for s in specs} >= {"metaworld", "robosuite"}
    for agent in AGENTS:
        keys = {tuple(hyperparameter_names(agent, s)) for s in specs}
        assert len(keys) == 1, (agent, keys)


# ---------------------------------------------------------------------------- sweeps
def test_sweep_runs_every_task_agent_seed_once_on_two_workers(suite, markers, tmp_path):
    out = tmp_path / "results.jsonl"
    summary = sweep(suite, out, seeds=2, workers=2)
    assert (summary.planned, summary.skipped, summary.ran, summary.failed) == (8, 0, 8, 0)
    records = read_records(out)
    assert len(records) == 8 and all(r["status"] == "ok" for r in records)
    assert len({run_key(r) for r in records}) == 8
    assert executed(markers) == Counter(
        {(t, a, str(s)): 1 for t in ("reach-v3", "push-v3") for a in FAKE_AGENTS for s in (0, 1)}
    )
    r = next(r for r in records if (r["task"], r["agent"], r["seed"]) == ("push-v3", "good", 1))
    assert r["config"]["agent"] == {"skill": 0.9, "budget": 6}
    assert r["config"]["task"]["anchors"] == ["object", "goal"]
    assert r["config"]["episodes"] == 6 and r["eval_episodes"] == 4
    assert len(r["train"]["returns"]) == len(r["train"]["successes"]) == 6
    assert r["train"]["low_level_steps"] == [100] * 6 and r["train"]["total_low_level_steps"] == 600
    assert len(r["eval"]["successes"]) == 4 and r["eval"]["seeds"] == [1_000_000, 1_000_003]
    assert set(r["versions"]) >= {"python", "numpy", "waypoint_rl"}
    assert set(r["machine"]) >= {"cpu_count", "platform"}
    assert os.uname().nodename not in json.dumps(r["machine"])
    assert "commit" in r["git"] and r["backend"] == "process" and r["command"] == "test"
    # durations: no absolute value (a fast machine may take any time), but training and
    # evaluation are disjoint parts of the run's wall time
    assert r["train_s"] >= 0 and r["eval_s"] >= 0
    assert r["train_s"] + r["eval_s"] <= r["wall_s"]
    assert out.read_bytes().endswith(b"\n") and out.read_bytes().count(b"\n") == 8


def test_a_committed_results_file_needs_a_clean_tree_or_allow_dirty(suite, markers, tmp_path):
    from waypoint_rl.bench import runner

    dirty = {"commit": "abc", "dirty": True, "diff_sha256": "d" * 64}
    results = runner.repository_root() / "benchmarks" / "results"
    out = results / f"refused-{os.getpid()}.jsonl"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "git_commit", lambda *a, **k: dict(dirty))
        with pytest.raises(ValueError, match=r"--out: .*uncommitted changes.*--allow-dirty"):
            sweep(suite, out, seeds=1)
        assert not out.exists() and not executed(markers)
        # Outside benchmarks/results nothing is refused, and the records keep the diff's hash.
        elsewhere = tmp_path / "r.jsonl"
        assert sweep(suite, elsewhere, seeds=1, tasks=["reach-v3"]).ran == 2
        assert all(r["git"] == dirty for r in read_records(elsewhere))
        # Told, the committed file is written, with the hash.
        try:
            assert sweep(suite, out, seeds=1, tasks=["reach-v3"], allow_dirty=True).ran == 2
            assert all(r["git"]["diff_sha256"] == "d" * 64 for r in read_records(out))
        finally:
            out.unlink(missing_ok=True)
    with pytest.MonkeyPatch.context() as mp:  # a clean tree writes there without being told
        mp.setattr(runner, "git_commit", lambda *a, **k: {"commit": "abc", "dirty": False})
        try:
            assert sweep(suite, out, seeds=1, tasks=["reach-v3"]).ran == 2
        finally:
            out.unlink(missing_ok=True)


def test_git_provenance_hashes_the_uncommitted_diff(tmp_path):
    import subprocess

    from waypoint_rl.bench.runner import git_commit

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "f.txt").write_text("one\n")
    git("add", "f.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    clean = git_commit(tmp_path)
    assert clean["dirty"] is False and "diff_sha256" not in clean and len(clean["commit"]) == 40
    (tmp_path / "f.txt").write_text("two\n")
    a = git_commit(tmp_path)
    (tmp_path / "f.txt").write_text("three\n")
    b = git_commit(tmp_path)
    assert a["dirty"] is True and len(a["diff_sha256"]) == 64
    assert a["diff_sha256"] != b["diff_sha256"] and a["commit"] == b["commit"] == clean["commit"]


def test_interrupted_sweep_resumes_without_rerunning_or_losing_runs(suite, markers, tmp_path):
    out = tmp_path / "results.jsonl"
    sweep(suite, out, seeds=[0])  # the part of the sweep that finished before the "crash"
    first = read_records(out)
    assert len(first) == 4
    torn = json.dumps({**first[0], "seed": 1})
    with out.open("a") as f:  # the crash: a record half written
        f.write(torn[: len(torn) // 2])
    for p in markers.iterdir():
        p.unlink()

    summary = sweep(suite, out, seeds=2)
    assert (summary.planned, summary.skipped, summary.ran) == (8, 4, 4)
    assert summary.torn_bytes == len(torn) // 2
    assert executed(markers) == Counter(
        {(t, a, "1"): 1 for t in ("reach-v3", "push-v3") for a in FAKE_AGENTS}
    )
    records = read_records(out)  # no torn line left, nothing twice, nothing lost
    assert len(records) == 8 and len(done_keys(records)) == 8
    assert records[:4] == first

    again = sweep(suite, out, seeds=2)
    assert (again.skipped, again.ran) == (8, 0)

    # The crash came after the record and before its newline: the record is whole and kept.
    whole = out.read_bytes()
    out.write_bytes(whole[:-1])
    for p in markers.iterdir():
        p.unlink()
    kept = sweep(suite, out, seeds=2)
    assert (kept.skipped, kept.ran, kept.torn_bytes) == (8, 0, 0) and not executed(markers)
    assert out.read_bytes() == whole

    changed = sweep(suite, out, seeds=2, eval_episodes=3, agents=["good"])  # a new config
    assert (changed.skipped, changed.ran) == (0, 4)


def test_a_sweep_killed_mid_way_loses_nothing_and_resumes_each_run_once(
    suite, suite_path, markers, tmp_path
):
    out = tmp_path / "results.jsonl"
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_bench as t; "
        f"t.sweep(t.get_suite('fake-suite', {str(suite_path)!r}), {str(out)!r}, seeds=2, "
        "workers=2)"
    )
    # Seed-1 runs hold (10 s) for a file that never appears: only seed-0 runs can finish
    # before the interrupt, which comes within ~50 ms of the second record.
    env = {**os.environ, SLOW: "0.2", HOLD: str(tmp_path / "never")}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.monotonic() + 60
        while not (out.exists() and out.read_bytes().count(b"\n") >= 2):
            assert proc.poll() is None and time.monotonic() < deadline, "sweep did not start"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)  # Ctrl-C: stop now, runs in flight are abandoned
        proc.wait(timeout=30)
    finally:
        proc.kill()
    before = read_records(out)
    assert 2 <= len(before) <= 4 and out.read_bytes().endswith(b"\n")
    assert {r["seed"] for r in before} == {0}
    for p in markers.iterdir():
        p.unlink()

    summary = sweep(suite, out, seeds=2)
    assert (summary.skipped, summary.ran, summary.failed) == (len(before), 8 - len(before), 0)
    records = read_records(out)
    assert len(records) == 8 and len(done_keys(records)) == 8  # nothing lost, nothing twice
    finished = {(r["task"], r["agent"], str(r["seed"])) for r in before}
    assert not finished & set(executed(markers))  # finished runs did not run again
    assert sum(executed(markers).values()) == 8 - len(before)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_workers_exit_when_the_sweep_is_killed(suite_path, markers, tmp_path):
    """SIGKILL of the sweep's process (no handler runs) must not leave its workers running:
    each exits when its parent dies."""
    out = tmp_path / "results.jsonl"
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_bench as t; "
        f"t.sweep(t.get_suite('fake-suite', {str(suite_path)!r}), {str(out)!r}, seeds=2, "
        "workers=2)"
    )
    env = {**os.environ, SLOW: "0.2", HOLD: str(tmp_path / "never")}  # seed-1 runs hold 10 s
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.monotonic() + 60
        while not (out.exists() and out.read_bytes().count(b"\n") >= 1):
            assert proc.poll() is None and time.monotonic() < deadline, "sweep did not start"
            time.sleep(0.05)
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        workers = [int(c) for c in children]
        assert workers, "no worker processes"
        proc.kill()
        proc.wait(timeout=10)
    finally:
        proc.kill()

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return False
        return state != "Z"

    deadline = time.monotonic() + 10
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [w for w in workers if alive(w)], "workers outlived the killed sweep"


def test_a_failing_run_is_recorded_and_retried_on_resume(suite, markers, tmp_path, monkeypatch):
    out = tmp_path / "results.jsonl"
    monkeypatch.setenv(FAIL, "push-v3/bad/1")
    summary = sweep(suite, out, seeds=2)
    assert (summary.ran, summary.failed) == (8, 1)
    assert summary.failures == ["push-v3 / bad / seed 1: RuntimeError: boom in push-v3/bad/1"]
    errors = [r for r in read_records(out) if r["status"] == "error"]
    assert len(errors) == 1
    err = errors[0]["error"]
    assert err["stage"] == "train" and err["type"] == "RuntimeError"
    assert "boom in push-v3/bad/1" in err["traceback"] and "Traceback" in err["traceback"]
    assert errors[0]["eval"] is None

    monkeypatch.delenv(FAIL)
    for p in markers.iterdir():
        p.unlink()
    retry = sweep(suite, out, seeds=2)
    assert (retry.skipped, retry.ran, retry.failed) == (7, 1, 0)
    assert executed(markers) == Counter({("push-v3", "bad", "1"): 1})
    assert len(done_keys(read_records(out))) == 8


def test_a_dead_worker_becomes_an_error_record_and_the_sweep_goes_on(
    suite, markers, tmp_path, monkeypatch
):
    out = tmp_path / "results.jsonl"
    monkeypatch.setenv(CRASH, "reach-v3/good/0")
    summary = sweep(suite, out, seeds=[0], workers=1, tasks=["reach-v3"])
    assert (summary.ran, summary.failed) == (2, 1)
    by_agent = {r["agent"]: r for r in read_records(out)}
    assert by_agent["good"]["status"] == "error"
    assert by_agent["good"]["error"]["stage"] == "worker"
    assert by_agent["bad"]["status"] == "ok"  # ran on the replacement pool


def test_merge_copies_finished_runs_with_their_own_provenance_once(suite, markers, tmp_path):
    from waypoint_rl.cli import main

    a, b, out = tmp_path / "a.jsonl", tmp_path / "b.jsonl", tmp_path / "all.jsonl"
    sweep(suite, a, seeds=[0])
    sweep(suite, b, seeds=[1])
    with b.open("a") as f:  # a failed run is not a result: never merged
        f.write(json.dumps({**read_records(b)[0], "status": "error", "seed": 7}) + "\n")
    good = ",".join(sorted(FAKE_AGENTS)[:1])
    argv = ["bench", "merge", str(a), str(b), "--out", str(out), "--agents", good]
    assert main(argv) == 0
    merged = read_records(out)
    assert len(merged) == 4 and {r["agent"] for r in merged} == {good}
    originals = {run_key(r): r for r in read_records(a) + read_records(b)}
    for r in merged:
        mine = {k: v for k, v in r.items() if k != "merged"}
        assert mine == originals[run_key(r)]  # the run's own command, git, versions, times
        assert r["merged"]["from"] in (str(a), str(b)) and "bench merge" in r["merged"]["command"]
    assert main(["bench", "merge", str(a), str(b), "--out", str(out)]) == 0  # the rest
    assert len(read_records(out)) == 8 == len({run_key(r) for r in read_records(out)})
    with pytest.raises(SystemExit):
        main(["bench", "merge", "--out", str(out)])  # nothing to merge
    with pytest.raises(SystemExit):
        main(["bench", "merge", str(a), "--out", str(out), "--seeds", "3"])
    with pytest.raises(SystemExit):
        main(["bench", "merge", str(tmp_path / "missing.jsonl"), "--out", str(out)])


def test_a_second_sweep_on_the_same_file_is_refused(tmp_path):
    out = tmp_path / "results.jsonl"
    with ResultsWriter(out), pytest.raises(RuntimeError, match="another sweep"):
        ResultsWriter(out)


def test_ray_backend_runs_the_sweep(suite, markers, tmp_path):
    ray = pytest.importorskip("ray")  # ray is a test dependency; skip only where it is absent
    from ray import cloudpickle

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    # Ray workers cannot import this test module: send the fake agent by value.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        out = tmp_path / "results.jsonl"
        summary = sweep(suite, out, seeds=[0], tasks=["reach-v3"], workers=1, backend="ray")
        assert (summary.ran, summary.failed) == (2, 0)
        records = read_records(out)
        assert {r["agent"] for r in records} == set(FAKE_AGENTS)
        assert all(r["status"] == "ok" and r["backend"] == "ray" for r in records)
        assert executed(markers) == Counter(
            {("reach-v3", "good", "0"): 1, ("reach-v3", "bad", "0"): 1}
        )
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
        ray.shutdown()


def test_cli_bench_smoke_suite_with_every_real_agent_then_report(tmp_path, capsys):
    from waypoint_rl.baselines import AGENTS
    from waypoint_rl.cli import main  # the real make_agent of waypoint_rl.baselines

    out = tmp_path / "smoke.jsonl"
    args = ["bench", "--suite", "metaworld-smoke", "--seeds", "1"]  # the suite's agents: all
    args += ["--episodes", "4", "--eval-episodes", "2", "--workers", "2", "--out", str(out)]
    assert main([*args, "--no-progress"]) == 0
    records = read_records(out)
    assert [(r["task"], r["status"]) for r in records] and all(
        r["status"] == "ok" for r in records
    ), [r.get("error") for r in records]
    assert {(r["task"], r["agent"]) for r in records} == {
        (t, a) for t in ("reach-v3", "button-press-topdown-v3") for a in AGENTS
    }
    for r in records:
        episode_steps = task_spec(r["config"]["task"]).episode_steps
        check_training(r["train"], 4, episode_steps)
        check_evaluation(r["eval"], 2)
        assert r["eval"]["low_level_steps"] <= episode_steps
        assert r["config"]["agent"]  # the agent's resolved hyperparameters
        assert r["command"].startswith("waypoint-rl bench --suite metaworld-smoke")
        if r["agent"] in ("ours", "ours-paper"):  # the waypoint agents leave a frame strip
            assert (out.parent / r["strip"]["path"]).is_file(), r["strip"]
        else:
            assert r["strip"] is None
    capsys.readouterr()
    assert main([*args, "--dry-run"]) == 0
    n = 2 * len(AGENTS)
    assert f"{n} runs, {n} done, 0 to run" in capsys.readouterr().out

    report = tmp_path / "report"
    assert (
        main(["report", str(out), "--out", str(report), "--reps", "200", "--poi-reps", "50"]) == 0
    )
    md = (report / "report.md").read_text()
    assert all(f"| {a} |" in md for a in AGENTS) and "button-press-topdown-v3" in md
    assert (report / "report.html").exists() and (report / "curves_steps.png").exists()
    assert all(f"### {t}: ours, seed 0" in md for t in ("reach-v3", "button-press-topdown-v3"))


def test_an_ours_run_leaves_its_frame_strip_and_the_report_shows_it(tmp_path, monkeypatch):
    """A real ``ours`` run renders its greedy plan's strip beside the results file; a strip
    that cannot be rendered (no valid OpenGL back end) records its error and the run is
    kept; the report embeds the strip, says why a task has none, and a merge copies it."""
    from PIL import Image

    from waypoint_rl.bench import write_report
    from waypoint_rl.bench.results import merge_results

    out = tmp_path / "runs" / "smoke.jsonl"
    kwargs = dict(agents=["ours"], tasks=["reach-v3"], episodes=4, eval_episodes=2)
    kwargs.update(workers=0, progress=False, log=lambda line: None, command="test")
    summary = run_sweep("metaworld-smoke", out, seeds=[0], **kwargs)
    assert summary.failed == 0
    (rec,) = read_records(out)
    strip = rec["strip"]
    assert "_strip_png" not in rec and "error" not in strip, strip
    # The strip: start and reach-v3's one waypoint, 240 x 240 each, beside the results.
    png = out.parent / strip["path"]
    assert strip["path"] == f"smoke-strips/{png.name}"
    assert png.name == f"metaworld-smoke_reach-v3_ours_seed0_{rec['config_hash']}.png"
    assert Image.open(png).size == (2 * 240, 240) and strip["panels"] == 2
    # The strip replays the first evaluation episode.
    assert strip["seed"] == rec["eval_seed"]
    assert strip["return"] == pytest.approx(rec["eval"]["returns"][0])
    assert strip["success"] == rec["eval"]["successes"][0]

    # A back end MuJoCo refuses: the strip fails in its own process, the run is kept.
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    assert run_sweep("metaworld-smoke", out, seeds=[1], **kwargs).failed == 0
    monkeypatch.delenv("MUJOCO_GL")
    failed = read_records(out)[1]
    assert failed["status"] == "ok" and failed["seed"] == 1 and "path" not in failed["strip"]
    assert "MUJOCO_GL" in failed["strip"]["error"]["message"], failed["strip"]
    # --no-strips: none rendered.
    bare = tmp_path / "bare.jsonl"
    run_sweep("metaworld-smoke", bare, seeds=[0], strips=False, **kwargs)
    assert read_records(bare)[0]["strip"] is None and not (tmp_path / "bare-strips").exists()

    report = write_report([out], tmp_path / "report", reps=50, poi_reps=20)
    md = report.markdown.read_text()
    assert "## Frame strips" in md and "### reach-v3: ours, seed 0" in md
    assert "![Frame strip of ours on reach-v3, seed 0](strip-reach-v3.png)" in md
    assert (tmp_path / "report" / "strip-reach-v3.png").read_bytes() == png.read_bytes()
    assert 'data-file="strip-reach-v3.png"' in report.html.read_text()
    # Results without strips (recorded before them, or --no-strips): the report says so.
    md = write_report([bare], tmp_path / "bare-report", reps=50, poi_reps=20).markdown.read_text()
    assert "No task has a frame strip: the runs were recorded without one" in md
    # Nor where rendering failed: the report gives the error.
    only_failed = tmp_path / "failed.jsonl"
    only_failed.write_text(out.read_text().splitlines()[1] + "\n")
    md = write_report([only_failed], tmp_path / "r2", reps=50, poi_reps=20).markdown.read_text()
    assert (
        "No task has a frame strip: rendering the strip of ours (seed 1) failed: RuntimeError" in md
    )

    # A merge copies the strip beside the merged file.
    merged = tmp_path / "elsewhere" / "all.jsonl"
    merged.parent.mkdir()
    assert merge_results([out], merged) == (2, 0)
    copy = read_records(merged)[0]["strip"]
    assert copy["path"] == f"all-strips/{png.name}"
    assert (merged.parent / copy["path"]).read_bytes() == png.read_bytes()
