"""The core install without its extras: ThompsonEnsemble and ``waypoint-rl train`` with
Stable-Baselines3, torch, TensorBoard, matplotlib and rliable made unimportable (in a
subprocess), the same learner as with them, and a missing extra's error naming it.

The real thing (a wheel in a fresh venv holding only the core) is tests/test_packaging.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

import waypoint_rl  # noqa: F401
from waypoint_rl import ThompsonEnsemble
from waypoint_rl._extras import EXTRAS, MissingExtraError, install_hint, require

ROOT = Path(__file__).resolve().parents[1]

#: What the core install lacks: the extras' libraries, blocked as if not installed.
BLOCKED = (
    "stable_baselines3",
    "torch",
    "tensorboard",
    "rich",
    "matplotlib",
    "rliable",
    "pandas",
    "rsl_rl",
    "ray",
    "robosuite",
)

PRELUDE = f"""
import importlib.abc
import sys


class NotInstalled(importlib.abc.MetaPathFinder):
    # Finds the blocked packages nowhere: importing one fails as when it is not installed
    # (scipy, for one, reads sys.modules["torch"], so a None placeholder there would not do).
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, NotInstalled())
"""

SETTINGS = dict(
    episodes_per_waypoint=8,
    random_episodes=3,
    thompson_episodes=8,
    noise_episodes=8,
    n_members=3,
    hidden=[16, 16],
    min_samples=3,
    train_steps=5,
)
ENV_KWARGS = dict(num_waypoints=2, steps_per_waypoint=10, grip_steps=2)


def run_without_extras(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(PRELUDE + textwrap.dedent(code))
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "RAYON_NUM_THREADS": "1"},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def test_thompson_ensemble_learns_saves_and_loads_without_sb3(tmp_path):
    code = f"""
    import json
    import gymnasium as gym
    import numpy as np
    import waypoint_rl
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl._extras import MissingExtraError
    from waypoint_rl.agent import PlainLogger

    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **{ENV_KWARGS!r})
    agent = ThompsonEnsemble(env, seed=3, verbose=1, **{SETTINGS!r})
    steps, rows = [], []

    def count(local, glob):
        steps.append(local["infos"][0]["low_level_steps"])
        assert local["self"] is agent and local["episode_row"]["episode"] == len(rows)
        return True

    agent.learn(total_episodes=6, callback=[count], on_episode=rows.append, log_interval=3)
    # two steps an episode: the default executes the tail while waypoint 1 learns
    assert len(steps) == 12 and all(s == 10 for s in steps), steps
    assert isinstance(agent.logger, PlainLogger)
    # A falsy result stops training after that step, as SB3 reads a function callback.
    calls = []
    agent.learn(
        total_episodes=10,
        callback=lambda local, glob: calls.append(1) or len(calls) < 2,
        reset_num_timesteps=False,
    )
    assert len(calls) == 2 and agent.num_episodes == 7
    agent.learn(total_episodes=5, reset_num_timesteps=False)  # into the second waypoint
    assert agent.num_episodes == 12 and agent.bandit.current_waypoint == 1
    path = agent.save("agent.zip")
    again = ThompsonEnsemble.load(path, env=env)
    obs, _ = env.reset(seed=5)
    action, state = again.predict(obs, deterministic=True)
    assert action.shape == (4,) and np.all(np.abs(action) <= 1)
    same, _ = agent.predict(obs, deterministic=True)
    assert np.array_equal(action, same)

    errors = {{}}
    for name, call in (
        ("get_env", agent.get_env),
        ("tensorboard_log", lambda: ThompsonEnsemble(
            env, seed=0, tensorboard_log="tb", **{SETTINGS!r}).learn(total_episodes=1)),
    ):
        try:
            call()
        except MissingExtraError as e:
            errors[name] = [str(e), e.extra]
    try:
        agent.learn(total_episodes=1, callback=42)
    except TypeError as e:
        errors["callback"] = [str(e), None]
    print(json.dumps(errors))
    import sys
    assert "torch" not in sys.modules or sys.modules["torch"] is None
    """
    proc = run_without_extras(code, tmp_path)
    errors = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (
        errors["get_env"][1] == "sb3" and 'pip install "waypoint_rl[sb3]"' in errors["get_env"][0]
    )
    assert "ThompsonEnsemble.get_env" in errors["get_env"][0]
    assert errors["tensorboard_log"][1] == "sb3"
    assert "tensorboard_log" in errors["tensorboard_log"][0]
    assert (
        errors["callback"][0].startswith("callback: ")
        and "waypoint_rl[sb3]" in errors["callback"][0]
    )
    # verbose=1 printed the built-in logger's table every 3 episodes.
    assert proc.stdout.count("rollout/success_rate") == 2, proc.stdout

    # The same learner as with SB3 installed: the same seeded episodes, the same state.
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **ENV_KWARGS)
    agent = ThompsonEnsemble(env, seed=3, **SETTINGS)
    agent.learn(total_episodes=6, callback=[lambda local, glob: True])
    calls = []
    agent.learn(
        total_episodes=10,
        callback=lambda local, glob: calls.append(1) or len(calls) < 2,
        reset_num_timesteps=False,
    )
    agent.learn(total_episodes=5, reset_num_timesteps=False)
    with zipfile.ZipFile(tmp_path / "agent.zip") as zf:
        assert zf.read("bandit.bin") == agent.bandit.to_bytes()


def test_waypoint_rl_train_and_eval_run_without_the_extras(tmp_path):
    code = """
    import sys
    from waypoint_rl.cli import main

    try:
        import torch  # noqa: F401
    except ImportError:
        pass
    else:
        raise AssertionError("torch is importable: the blocker does not work")

    args = ["train", "--env", "reach-v3", "--num-waypoints", "1", "--episodes", "6",
            "--eval-episodes", "3", "--no-progress", "--runs-dir", "runs", "--run-name", "r",
            "--set", "n_members=3", "--set", "hidden=[16,16]", "--set", "min_samples=3"]
    assert main(args) == 0
    assert main(["eval", "runs/r", "--episodes", "2", "--json", "eval2.json"]) == 0
    for name in ("stable_baselines3", "torch", "matplotlib", "tensorboard", "rliable"):
        assert sys.modules.get(name) is None, name
    """
    proc = run_without_extras(code, tmp_path)
    run = tmp_path / "runs" / "r"
    for name in ("config.json", "metrics.csv", "agent.zip", "eval.json", "checkpoints/latest.zip"):
        assert (run / name).exists(), name
    assert not (run / "learning_curve.png").exists() and not (run / "tb").exists()
    hint = 'no learning_curve.png (matplotlib comes with the bench extra: pip install "waypoint_rl'
    assert hint + '[bench]")' in proc.stderr
    assert "no TensorBoard events" in proc.stderr and "waypoint_rl[sb3]" in proc.stderr
    assert (run / "metrics.csv").read_text().count("\n") == 1 + 6
    assert json.loads((tmp_path / "eval2.json").read_text())["episodes"] == 2
    assert ThompsonEnsemble.load(run / "agent.zip").num_episodes == 6


def test_each_missing_extra_is_named_where_it_is_needed(tmp_path):
    code = """
    import json
    import gymnasium as gym
    import waypoint_rl
    from waypoint_rl._extras import MissingExtraError
    from waypoint_rl.baselines import TaskSpec, make_agent
    from waypoint_rl.bench import write_report
    from waypoint_rl.runs import plot_learning_curve

    task = TaskSpec("metaworld", "reach-v3", num_waypoints=1)
    calls = {
        "sac": lambda: make_agent("sac", task, seed=0),
        "rsl-ppo": lambda: make_agent("rsl-ppo", task, seed=0),
        "report": lambda: write_report(["results.jsonl"], "report"),
        "curve": lambda: plot_learning_curve([], "curve.png", "t"),
        "robosuite": lambda: gym.make("waypoint_rl/Robosuite-Lift"),
    }
    out = {}
    for name, call in calls.items():
        try:
            call()
        except MissingExtraError as e:
            out[name] = [e.extra, str(e)]
    with make_agent("ours", task, seed=0, budget=2) as agent:  # the core's own agent
        agent.train(2)
    print(json.dumps(out))
    """
    (tmp_path / "results.jsonl").write_text("")
    proc = run_without_extras(code, tmp_path)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    want = {"sac": "baselines", "rsl-ppo": "baselines", "report": "bench", "curve": "bench"}
    want["robosuite"] = "robosuite"
    assert {k: v[0] for k, v in out.items()} == want
    for name, (extra, message) in out.items():
        assert f'pip install "waypoint_rl[{extra}]"' in message, (name, message)
    assert "the 'sac' agent needs torch" in out["sac"][1]
    assert "waypoint-rl report" in out["report"][1]


def test_require_names_the_extra_and_keeps_a_broken_install_as_the_cause(monkeypatch):
    monkeypatch.setitem(sys.modules, "rliable", None)
    with pytest.raises(MissingExtraError, match=r'the report needs rliable.*"bench" extra') as e:
        require("rliable", "bench", "the report")
    assert e.value.extra == "bench" and isinstance(e.value, ImportError)
    # A package that is there but fails to import (here: one of its own imports) says so.
    monkeypatch.delitem(sys.modules, "rliable")
    monkeypatch.delitem(sys.modules, "rliable.library", raising=False)
    monkeypatch.setitem(sys.modules, "arch", None)
    with pytest.raises(MissingExtraError, match=r"\(importing it failed: .*arch") as e:
        require("rliable.library", "bench", "the report")
    assert e.value.extra == "bench"
    with pytest.raises(ValueError, match="extra: expected one of"):
        install_hint("videos")
    assert set(EXTRAS) == {"sb3", "baselines", "bench", "robosuite", "ray", "video"}


def test_pyproject_extras_are_the_ones_the_errors_name():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    assert set(EXTRAS) | {"all", "dev"} == set(extras)
    core = " ".join(project["dependencies"])
    for heavy in ("torch", "stable-baselines3", "rsl-rl", "rliable", "matplotlib", "tensorboard"):
        assert heavy not in core, heavy
    assert "waypoint_rl[sb3]" in extras["baselines"]
    assert extras["all"] == [f"waypoint_rl[{','.join(EXTRAS)}]"]


def test_a_vec_env_is_refused_without_importing_sb3_for_every_agent():
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=1)])
    with pytest.raises(TypeError, match="not a VecEnv"):
        ThompsonEnsemble(vec, seed=0)
    code = (
        "import sys, gymnasium as gym, waypoint_rl\n"
        "from waypoint_rl import ThompsonEnsemble\n"
        "env = gym.make('waypoint_rl/MetaWorld-reach-v3', num_waypoints=1)\n"
        "ThompsonEnsemble(env, seed=0)\n"
        "assert 'stable_baselines3' not in sys.modules and 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
