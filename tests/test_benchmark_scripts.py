"""The benchmark scripts themselves, each run as a user runs it (a subprocess, tiny budgets):
they finish, write what they say they write, and the numbers in it are the ones the run
made (e.g. the learning table's training steps count training episodes only)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "RAYON_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def run(script: str, *args: str, timeout: float = 300) -> str:
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout


def test_learning_table_counts_training_steps_only(tmp_path):
    """reach-v3 (1 waypoint) and push-v3 (2) at 4 episodes per waypoint: training executes
    4 x 50 and 4 x 50 + 4 x 100 low-level steps; the 3 evaluation episodes add nothing."""
    out = tmp_path / "learning"
    run(
        "learning.py",
        *("--tasks", "reach-v3,push-v3", "--variants", "preset", "--seeds", "0"),
        *("--episodes", "4", "--eval-episodes", "3", "--workers", "1", "--out", str(out)),
    )
    data = json.loads(out.with_suffix(".json").read_text())
    runs = {r["task"]: r for r in data["runs"]}
    assert runs["reach-v3"]["train_episodes"] == 4 and runs["push-v3"]["train_episodes"] == 8
    assert runs["reach-v3"]["train_low_level_steps"] == 200
    assert runs["push-v3"]["train_low_level_steps"] == 600
    assert all(r["eval"]["episodes"] == 3 for r in runs.values())
    assert set(data["git"]) >= {"commit", "dirty"} and data["machine"]["cpu_model"]
    md = out.with_suffix(".md").read_text()
    assert "| reach-v3 | preset | 1 (goal) | 4 |" in md
    assert "| 200 |" in md and "| 600 |" in md


def test_diagnose_and_ablation_write_their_tables(tmp_path):
    diag = tmp_path / "diag"
    run(
        "diagnose.py",
        *("--tasks", "reach-v3", "--seeds", "0", "--episodes", "6", "--probes", "2"),
        *("--eval-episodes", "2", "--scripted-episodes", "2", "--workers", "1"),
        *("--out", str(diag)),
    )
    data = json.loads((diag / "diagnosis.json").read_text())
    (r,) = data["runs"]
    assert (r["task"], r["seed"], r["episodes_per_waypoint"]) == ("reach-v3", 0, 6)
    assert len(r["series"]) == 6 and {e["waypoint"] for e in r["series"]} == {1}
    assert "| reach-v3 | 0 |" in (diag / "diagnosis.md").read_text()
    assert (diag / "reach-v3.png").stat().st_size > 1000
    # The same folder twice as two ablation rows: P(improvement) of a row over itself is 0.5.
    abl = tmp_path / "abl"
    text = run("ablation.py", f"a={diag}", f"b={diag}", "--out", str(abl))
    assert "| b |" in text and "0.50 [" in text
    assert (abl / "ablation.md").read_text() == text.rstrip("\n") + "\n"


def test_diagnose_records_the_executed_waypoints_under_a_flat_reward(tmp_path):
    diag = tmp_path / "diag"
    run(
        "diagnose.py",
        *("--tasks", "push-v3", "--seeds", "0", "--episodes", "8", "--probes", "1"),
        *("--eval-episodes", "1", "--scripted-episodes", "1", "--workers", "1"),
        *("--method", "default", "--reward", "success", "--out", str(diag)),
    )
    data = json.loads((diag / "diagnosis.json").read_text())
    assert data["meta"]["reward"] == "success"
    (r,) = data["runs"]
    assert r["reward"] == "success" and len(r["series"]) == 16
    for e in r["series"]:
        # The whole trajectory runs (the default executes the tail while waypoint 1 is
        # learned); each waypoint within its anchor's box.
        o = np.asarray(e["executed_offsets"])
        assert o.shape == (2, 3)
        assert np.all(np.abs(o) <= np.asarray(r["box"]) + 1e-6)
    md = (diag / "diagnosis.md").read_text()
    assert "reward 'success'" in md and "Thompson's choices spread" in md


def test_diagnose_a_suite_run_is_the_benchmarks_run(tmp_path):
    """``--suite``: the bench's agent on the suite's env (robosuite Lift, workspace-frame
    waypoints); the diagnosed run evaluates exactly as the bench's record of the same seed
    and budget, and the workspace-frame scripted waypoints lift the cube."""
    results = tmp_path / "bench.jsonl"
    bench = subprocess.run(
        [
            *(str(Path(sys.executable).parent / "waypoint-rl"), "bench"),
            *("--suite", "robosuite-paper", "--tasks", "Lift", "--agents", "ours"),
            *("--seeds", "1", "--workers", "0", "--episodes-per-waypoint", "3"),
            *("--eval-episodes", "2", "--out", str(results), "--no-progress", "--no-strips"),
        ],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bench.returncode == 0, bench.stdout[-2000:] + bench.stderr[-4000:]
    (record,) = [json.loads(x) for x in results.read_text().splitlines()]
    diag = tmp_path / "diag"
    run(
        "diagnose.py",
        *("--suite", "robosuite-paper", "--tasks", "Lift", "--seeds", "0", "--method"),
        *("default", "--episodes", "3", "--eval-episodes", "2", "--probes", "1"),
        *("--scripted-episodes", "2", "--workers", "1", "--expect", str(results)),
        *("--out", str(diag)),
    )
    data = json.loads((diag / "diagnosis.json").read_text())
    (r,) = data["runs"]
    assert (r["suite"], r["agent"], r["train_episodes"]) == ("robosuite-paper", "ours", 6)
    assert r["eval_return"] == record["eval"]["mean_return"]
    assert data["meta"]["scripted_success"]["Lift"] == 1.0
    md = (diag / "diagnosis.md").read_text()
    assert f"| Lift | 0 | {r['eval_return']:.2f} | {record['eval']['mean_return']:.2f} |" in md
    # Not a run of the file: the comparison says so instead of matching another budget.
    other = tmp_path / "other"
    run(
        "diagnose.py",
        *("--suite", "robosuite-paper", "--tasks", "Lift", "--seeds", "0", "--method"),
        *("default", "--episodes", "2", "--eval-episodes", "2", "--probes", "1"),
        *("--scripted-episodes", "1", "--workers", "1", "--expect", str(results)),
        *("--out", str(other)),
    )
    assert "| Lift | 0 |" in (other / "diagnosis.md").read_text()
    assert "| — | " in (other / "diagnosis.md").read_text()


def test_train_phases_prints_each_runs_blocks_from_its_record(tmp_path):
    """Blocks of a run's own training episodes: a record written here with known successes
    and returns, split by --block and by its episodes per waypoint (the default)."""
    record = {
        "status": "ok",
        "suite": "s",
        "task": "t",
        "agent": "ours",
        "seed": 3,
        "config": {"agent": {"episodes_per_waypoint": 4}},
        "train": {"successes": [0, 0, 1, 1, 1, 1, 1, 0], "returns": [0, 2, 4, 6, 8, 8, 8, 0]},
    }
    other = {**record, "agent": "sac", "seed": 4}
    path = tmp_path / "r.jsonl"
    path.write_text(json.dumps(record) + "\n" + json.dumps(other) + "\n")
    text = run("train_phases.py", str(path), "--agents", "ours")
    assert f"| {path} | t | ours | 3 | 0-3 | 50.0 % | 3.0 |" in text
    assert f"| {path} | t | ours | 3 | 4-7 | 75.0 % | 6.0 |" in text
    assert "| sac |" not in text
    text = run("train_phases.py", str(path), "--seeds", "4", "--block", "8")
    assert f"| {path} | t | sac | 4 | 0-7 | 62.5 % | 4.5 |" in text and "| ours |" not in text


def test_myopia_probe_writes_its_table(tmp_path):
    out = tmp_path / "myopia"
    run("myopia.py", "--tasks", "drawer-open-v3", "--grid", "2", "--seeds", "0", "--out", str(out))
    data = json.loads(out.with_suffix(".json").read_text())
    (task,) = data["tasks"]
    assert task["task"] == "drawer-open-v3" and [s["seed"] for s in task["per_seed"]] == [0]
    assert task["per_seed"][0]["grid_points"] == 8
    assert "| drawer-open-v3 | 0 |" in out.with_suffix(".md").read_text()


def test_gripper_myopia_probe_tells_the_gripper_apart_only_in_the_whole_return(tmp_path):
    """pick-place-v3, one reset: the scripted grasp closed and flipped open earn the same in
    their own segment, and only the closed one picks the puck up and places it."""
    out = tmp_path / "gm"
    run("gripper_myopia.py", "--tasks", "pick-place-v3", "--seeds", "0", "--out", str(out))
    rows = json.loads((out / "gripper_myopia.json").read_text())["rows"]
    assert [(r["tail"], r["first_gripper"]) for r in rows] == [
        ("centre", "scripted"),
        ("centre", "flipped"),
        ("scripted", "scripted"),
        ("scripted", "flipped"),
    ]
    for closed, opened in (rows[0:2], rows[2:4]):
        assert closed["first_gripper_command"] == 1.0 and opened["first_gripper_command"] == -1.0
        assert abs(closed["own_return"] - opened["own_return"]) < 1.0
        assert closed["whole_return"] > 10 * opened["whole_return"]
        assert (closed["success"], opened["success"]) == (1.0, 0.0)
    assert "| pick-place-v3 | centre | flipped (open) |" in (out / "gripper_myopia.md").read_text()
    with pytest.raises(AssertionError, match="--tasks"):
        run("gripper_myopia.py", "--tasks", "nope", "--out", str(out))


def test_wrapper_overhead_keeps_every_episode(tmp_path):
    out = tmp_path / "wo.json"
    text = run(
        "wrapper_overhead.py",
        *("--tasks", "reach-v3", "--episodes", "2", "--rounds", "1", "--waypoints", "2"),
        *("--json", str(out)),
    )
    (row,) = json.loads(out.read_text())["results"]
    assert len(row["episodes_s"]) == 2 and all(
        e["wrapper"] > 0 and e["python"] > 0 and e["replay"] > 0 for e in row["episodes_s"]
    )
    total = sum(e["wrapper"] for e in row["episodes_s"]) / sum(
        e["python"] for e in row["episodes_s"]
    )
    assert row["total_ratio"]["wrapper/python"] == pytest.approx(total, rel=1e-12)
    assert "in total time" in text and "observations identical: True" in text
    # The recorded command names no machine's absolute paths (committed results carry it).
    command = next(line for line in text.splitlines() if line.startswith("command:"))
    assert not command.split()[1].startswith("/"), command


def test_vector_env_timing_records_every_repeat_and_the_ratio(tmp_path):
    out = tmp_path / "vec.json"
    text = run(
        "vector_env.py",
        *("--task", "reach-v3", "--ks", "1,2", "--episodes", "4", "--repeats", "1"),
        *("--vectorization", "sync", "--json", str(out)),
    )
    data = json.loads(out.read_text())
    rows = {r["k"]: r for r in data["rows"]}
    assert set(rows) == {1, 2} and rows[1]["ratio"] == 1.0
    assert rows[2]["ratio"] == pytest.approx(
        rows[2]["median_s_per_episode"] / rows[1]["median_s_per_episode"]
    )
    assert all(len(r["s_per_episode"]) == 1 and r["s_per_episode"][0] > 0 for r in rows.values())
    assert data["config"]["vectorization"] == "sync" and "commit" in data["git"]
    assert "| 2 |" in text
    # A sync vector env steps its sub-envs in this process: all the CPU time is counted here,
    # and the floor is that time over the usable cores, against K = 1's wall-clock.
    cores = len(os.sched_getaffinity(0))
    for r in rows.values():
        assert r["workers_cpu_s_per_episode"] == [0.0] and r["main_cpu_s_per_episode"][0] > 0
        assert r["floor_ratio"] == pytest.approx(
            r["main_cpu_s_per_episode"][0] / cores / rows[1]["median_s_per_episode"]
        )


def test_vector_env_timing_counts_the_async_sub_envs_cpu_time(tmp_path):
    out = tmp_path / "vec.json"
    run(
        "vector_env.py",
        *("--task", "reach-v3", "--ks", "1,2", "--episodes", "10", "--repeats", "1"),
        *("--vectorization", "async", "--json", str(out)),
    )
    rows = {r["k"]: r for r in json.loads(out.read_text())["rows"]}
    # K = 1 is a single env in this process; K = 2 simulates in two worker processes, whose
    # CPU time (read from /proc) is what the learner's process no longer spends.
    assert rows[1]["workers_cpu_s_per_episode"] == [0.0]
    assert rows[2]["workers_cpu_s_per_episode"][0] > 0


def test_agent_speed_quick_records_what_ran(tmp_path):
    out = tmp_path / "speed.json"
    run("agent_speed.py", "--quick", "--threads", "1", "--json", str(out))
    data = json.loads(out.read_text())
    v = data["versions"]
    assert v["torch_device"] == "cpu" and v["torch_threads"] == 1 and "cpu_model" in v


def test_kernel_widths_times_every_kernel_and_says_which_one_auto_takes(tmp_path):
    out = tmp_path / "widths.json"
    text = run("kernel_widths.py", "--widths", "16,600", "--reps", "1", "--json", str(out))
    data = json.loads(out.read_text())
    rows = {r["width"]: r for r in data["rows"]}
    assert rows[16]["auto_path"] == "fused" and rows[600]["auto_path"] == "reference"
    for r in rows.values():
        assert r["identical"] is True and min(r["seconds"].values()) > 0
    assert data["config"]["threads"] == 1 and data["git"]["commit"]
    assert "| 600 |" in text and text.startswith("Command: .venv/bin/python benchmarks/")


def test_agent_speed_runs_each_thread_count_and_reports_the_kernel_and_memory(tmp_path):
    out = tmp_path / "speed.json"
    text = run("agent_speed.py", "--quick", "--threads", "1,2", "--skip-torch", "--json", str(out))
    data = json.loads(out.read_text())
    assert data["thread_counts"] == [1, 2] and set(data["by_threads"]) == {"1", "2"}
    one, two = data["by_threads"]["1"], data["by_threads"]["2"]
    assert one["config"]["threads"] == 1 and two["config"]["threads"] == 2
    # The peak and the memory once (first run), the two training kernels in each.
    assert one["peak"]["peak_gflops"] > 0 and two["peak"] is None
    assert one["memory"]["bytes_per_sample_stored"] == 4 * (3 + 2 * 4 + 1)
    assert two["memory"] is None
    for payload in (one, two):
        kernels = payload["training_kernels_s"]
        assert kernels["identical"] is True and kernels["fused"] > 0
        (row,) = payload["results"].values()
        assert row["rust_observe_gflops"] > 0 and row["rust_breakdown_s"]["ensemble_train_0"] > 0
    assert "every thread count together" in text
    command = next(line for line in text.splitlines() if line.startswith("command:"))
    assert not command.split()[1].startswith("/"), command


def test_presets_writes_its_table_with_the_command_and_each_tasks_check(tmp_path):
    out = tmp_path / "presets"
    run(
        "presets.py",
        *("--tasks", "reach-v3,coffee-button-v3", "--expert-seeds", "0..2"),
        *("--eval-seeds", "100..101", "--max-waypoints", "2", "--out", str(out)),
    )
    md = out.with_suffix(".md").read_text()
    assert "Made by `benchmarks/presets.py --tasks reach-v3,coffee-button-v3" in md
    rows = {line.split(" | ")[0].lstrip("| "): line for line in md.splitlines() if " | " in line}
    assert "(by hand: " in rows["reach-v3 (existing)"]  # the hand-made ten keep theirs
    data = json.loads(out.with_suffix(".json").read_text())
    coffee = next(t for t in data["tasks"] if t["task"] == "coffee-button-v3")
    chosen = coffee["candidates"][coffee["chosen"]]
    assert len(chosen["scripted"]["successes"]) == 2 and coffee["derive_used"] == 3
    assert chosen["preset"]["num_waypoints"] <= 2 and set(data["git"]) >= {"commit", "dirty"}


def test_tail_stages_writes_one_row_per_seed_with_every_stage(tmp_path):
    out = tmp_path / "stages"
    text = run(
        "tail_stages.py",
        "--suite",
        "metaworld-push-success",
        "--seeds",
        "0",
        "--episodes",
        "4",
        "--eval",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    data = json.loads((out / "stages.json").read_text())
    (row,) = data["runs"]
    for k in ("waypoint1_engine", "waypoint1_search", "after_freeze", "final"):
        assert row[k] in (0.0, 0.5, 1.0)
    assert data["meta"]["settings"]["execute_tail"] is True and data["meta"]["git"]
    assert "| 0 |" in text and "tail_stages.py" in (out / "stages.md").read_text()


def test_tail_guess_writes_a_row_per_first_and_second_waypoint(tmp_path):
    out = tmp_path / "guess"
    text = run("tail_guess.py", "--episodes", "2", "--rewards", "success", "--out", str(out))
    data = json.loads((out / "tail_guess.json").read_text())
    pairs = {(r["first"], r["second"]) for r in data["rows"]}
    assert len(data["rows"]) == 6 and len(pairs) == 6
    assert all(r["success"] in (0.0, 0.5, 1.0) for r in data["rows"])
    # a success-only return is never negative and carries the bonus of each success
    assert all(r["mean_return"] >= 500 * r["success"] for r in data["rows"])
    assert data["meta"]["git"] and "| success | uniform | tail |" in text


def test_ablation_of_bench_rows_names_their_cpus(tmp_path):
    """Bench rows (``FILE.jsonl:AGENT``): the settings name each row's commits and CPU
    models, and rows from two CPU models get the note that they differ by more than their
    settings; rows from one CPU model do not."""

    def write(name, cpu, successes):
        path = tmp_path / f"{name}.jsonl"
        records = [
            {
                "status": "ok",
                "suite": "s",
                "task": "push-v3",
                "agent": "ours",
                "seed": seed,
                "config": {"overrides": {"prior_scale": 1.0}},
                "git": {"commit": "0123456789abcdef", "dirty": False},
                "machine": {"cpu_model": cpu},
                "eval": {"success_rate": rate},
            }
            for seed, rate in enumerate(successes)
        ]
        path.write_text("".join(json.dumps(r) + "\n" for r in records))
        return f"{name}={path}:ours"

    a = write("a", "CPU one", [0.5, 0.5])
    b = write("b", "CPU two", [1.0, 1.0])
    c = write("c", "CPU one", [1.0, 1.0])
    text = run("ablation.py", a, b, "--out", str(tmp_path / "two"))
    assert '"cpus": ["CPU one"]' in text and '"cpus": ["CPU two"]' in text
    assert '"commits": ["0123456"]' in text and "| 100 % (100, 100) |" in text
    assert "The rows ran on 2 CPU models (CPU one, CPU two)" in text
    text = run("ablation.py", a, c, "--out", str(tmp_path / "one"))
    assert "CPU models" not in text and "1.00 [" in text
