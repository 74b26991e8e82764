"""The Thompson-ensemble agent: learning for real, the SB3 surface, saving, resuming."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from cli_run import cli
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import waypoint_rl  # noqa: F401
from waypoint_rl import ThompsonEnsemble

warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")
warnings.filterwarnings("ignore", message=".*not wrapped with a ``Monitor`` wrapper.*")

#: A 100-episode schedule for one waypoint: 20 random, Thompson sampling for the rest.
REACH = dict(
    episodes_per_waypoint=100, random_episodes=20, thompson_episodes=100, noise_episodes=100
)


def small(**overrides):
    """A fast learner for the plumbing tests (not the authors' 10 x 2x128)."""
    kw = dict(episodes_per_waypoint=12, random_episodes=4, thompson_episodes=12, noise_episodes=12)
    kw.update(n_members=3, hidden=[32, 32], min_samples=3, train_steps=5)
    kw.update(overrides)
    return kw


def reach_env(**kw):
    return gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=1, **kw)


@pytest.fixture(scope="module")
def reach_agent():
    agent = ThompsonEnsemble(reach_env(), seed=0, **REACH)
    agent.learn(total_episodes=100)
    return agent


def test_reaches_90_percent_success_on_reach_within_100_episodes(reach_agent):
    assert reach_agent.num_episodes == 100 and reach_agent.bandit.done
    successes = sum(
        reach_agent.run_episode(explore=False, seed=10_000 + i)["success"] for i in range(50)
    )
    assert successes >= 45, f"{successes}/50"
    # The learning curve went up: late training episodes succeed more than random ones.
    rows = reach_agent.episode_log
    assert np.mean([r["success"] for r in rows[-20:]]) > np.mean([r["success"] for r in rows[:20]])


def test_evaluation_episodes_do_not_move_the_training_counters(reach_agent):
    from waypoint_rl.cli import evaluate

    # 100 training episodes of one 50-step waypoint: 100 env steps, 5,000 low-level steps.
    counters = (reach_agent.num_timesteps, reach_agent.num_low_level_steps)
    assert counters == (100, 5_000)
    row = reach_agent.run_episode(explore=False, seed=3)
    assert row["low_level_steps"] == 50 and row["total_low_level_steps"] == 5_000
    evaluate(reach_agent, 3, seed=7)
    assert (reach_agent.num_timesteps, reach_agent.num_low_level_steps) == counters
    assert reach_agent.num_episodes == 100


def test_an_observe_that_fails_moves_no_counter():
    """The counters moved before the learner had the episode: an interrupted (Ctrl-C) or
    failed observe left them one episode ahead of the learner, and a checkpoint with them."""
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3", num_waypoints=1, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(env, seed=0, **small(episodes_per_waypoint=10))
    agent.learn(total_episodes=2)
    before = (agent.num_timesteps, agent.num_low_level_steps, agent.num_episodes)
    assert before == (2, 20, 2)

    class Interrupted:
        def __init__(self, bandit):
            self._bandit = bandit

        def __getattr__(self, name):
            return getattr(self._bandit, name)

        def observe(self, *args):
            raise KeyboardInterrupt

    agent.bandit = Interrupted(agent.bandit)
    with pytest.raises(KeyboardInterrupt):
        agent.learn(total_episodes=1, reset_num_timesteps=False)
    assert (agent.num_timesteps, agent.num_low_level_steps, agent.num_episodes) == before
    # The episode log holds exactly the observed episodes (a checkpoint at an interrupt
    # writes the metrics rows from it).
    assert [r["episode"] for r in agent.episode_log] == [0, 1]


def test_an_episode_interrupted_before_observe_leaves_the_learner_as_it_was():
    """Ctrl-C while the env runs an episode: the plan had drawn from the learner's random
    stream, so without a restore the episode replayed after a checkpoint differed from the
    uninterrupted run's (a resumed `waypoint-rl train` diverged)."""

    class InterruptOnce(gym.Wrapper):
        def __init__(self, env, at):
            super().__init__(env)
            self.calls, self.at = 0, at

        def step(self, action):
            self.calls += 1
            if self.calls == self.at:
                raise KeyboardInterrupt
            return self.env.step(action)

    def make(at):
        env = gym.make(
            "waypoint_rl/MetaWorld-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
        )
        return ThompsonEnsemble(
            InterruptOnce(env, at), seed=4, **small(episodes_per_waypoint=[6, 6])
        )

    # Step 14: inside episode 7 (waypoint 2; each episode runs both waypoints, the tail too)
    straight, interrupted = make(at=-1), make(at=14)
    straight.learn(total_episodes=10)
    with pytest.raises(KeyboardInterrupt):
        interrupted.learn(total_episodes=10)
    assert interrupted.num_episodes == 6
    interrupted.learn(total_episodes=4, reset_num_timesteps=False)
    key = ("episode", "return", "phase", "seed")
    assert [[r[k] for k in key] for r in interrupted.episode_log] == [
        [r[k] for k in key] for r in straight.episode_log
    ]
    assert interrupted.bandit.to_bytes() == straight.bandit.to_bytes()


def test_evaluate_policy_runs_the_agent_unchanged(reach_agent):
    before = reach_agent.bandit.to_bytes()
    mean, std = evaluate_policy(reach_agent, reach_env(), n_eval_episodes=10, deterministic=True)
    assert mean > 250 and np.isfinite(std)
    assert reach_agent.bandit.to_bytes() == before  # predict never changes the learner


def test_save_load_predict_gives_the_same_actions(reach_agent, tmp_path):
    path = reach_agent.save(tmp_path / "reach")
    assert path.name == "reach.zip"
    loaded = ThompsonEnsemble.load(path, env=reach_env())
    env = reach_env()
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        a1, s1 = reach_agent.predict(obs, deterministic=True)
        a2, s2 = loaded.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(s1, s2)
    # Stochastic predictions match too: the sampling stream is saved.
    reach_agent.save(tmp_path / "again.zip")
    again = ThompsonEnsemble.load(tmp_path / "again.zip")
    b1, _ = reach_agent.predict(obs)
    b2, _ = again.predict(obs)
    np.testing.assert_array_equal(b1, b2)
    assert again.env is None and again.num_timesteps == reach_agent.num_timesteps


def test_saved_file_is_a_documented_zip_with_json_and_engine_bytes(reach_agent, tmp_path):
    path = reach_agent.save(tmp_path / "a.zip")
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == ["agent.json", "bandit.bin"]
        meta = json.loads(zf.read("agent.json"))
        assert meta["format"] == "waypoint_rl.ThompsonEnsemble" and meta["format_version"] == 1
        assert zf.read("bandit.bin")[:8] == b"WPRLBNDT"


def test_load_rejects_truncated_corrupted_and_foreign_files(reach_agent, tmp_path):
    path = reach_agent.save(tmp_path / "good.zip")
    data = path.read_bytes()
    (tmp_path / "trunc.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"truncated|not a waypoint_rl"):
        ThompsonEnsemble.load(tmp_path / "trunc.zip")
    with zipfile.ZipFile(tmp_path / "foreign.zip", "w") as zf:
        zf.writestr("data", "{}")
    with pytest.raises(ValueError, match="not a waypoint_rl agent"):
        ThompsonEnsemble.load(tmp_path / "foreign.zip")
    with zipfile.ZipFile(tmp_path / "bad_blob.zip", "w") as zf:
        zf.writestr(
            "agent.json",
            json.dumps({"format": "waypoint_rl.ThompsonEnsemble", "format_version": 1}),
        )
        zf.writestr("bandit.bin", b"WPRLBNDT" + b"\x00" * 40)
    with pytest.raises(ValueError, match="bad_blob"):
        ThompsonEnsemble.load(tmp_path / "bad_blob.zip")
    (tmp_path / "pickle.zip").write_bytes(b"\x80\x04\x95not a zip")
    with pytest.raises(ValueError):
        ThompsonEnsemble.load(tmp_path / "pickle.zip")
    with pytest.raises(FileNotFoundError):
        ThompsonEnsemble.load(tmp_path / "missing.zip")


def test_a_crash_mid_save_leaves_the_existing_file_intact(reach_agent, tmp_path, monkeypatch):
    path = reach_agent.save(tmp_path / "agent.zip")
    before = path.read_bytes()

    def crash(*args, **kwargs):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk gone"):
        reach_agent.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.zip"]  # no temp left behind
    ThompsonEnsemble.load(path)


# ---------------------------------------------------------------- SB3 callbacks


class CountingCallback(BaseCallback):
    def __init__(self, stop_after: int | None = None):
        super().__init__()
        self.steps = 0
        self.starts = 0
        self.ends = 0
        self.stop_after = stop_after

    def _on_training_start(self) -> None:
        self.starts += 1

    def _on_training_end(self) -> None:
        self.ends += 1

    def _on_step(self) -> bool:
        self.steps += 1
        assert self.locals["infos"][0]["low_level_steps"] > 0
        return self.stop_after is None or self.steps < self.stop_after


def test_sb3_callbacks_run_and_can_stop_training(tmp_path):
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(env, seed=1, **small())
    counter = CountingCallback()
    eval_cb = EvalCallback(
        DummyVecEnv(
            [
                lambda: gym.make(
                    "waypoint_rl/MetaWorld-reach-v3",
                    num_waypoints=2,
                    steps_per_waypoint=10,
                    grip_steps=2,
                )
            ]
        ),
        n_eval_episodes=2,
        eval_freq=5,
        best_model_save_path=str(tmp_path / "best"),
        verbose=0,
    )
    agent.learn(total_episodes=8, callback=CallbackList([counter, eval_cb]))
    assert counter.starts == 1 and counter.ends == 1
    # both waypoints every episode: the default executes the tail while waypoint 1 learns
    assert counter.steps == agent.num_timesteps == 16
    assert np.isfinite(eval_cb.last_mean_reward)  # it evaluated (at step 5)
    assert (tmp_path / "best" / "best_model.zip").exists()
    ThompsonEnsemble.load(tmp_path / "best" / "best_model.zip")
    stopper = CountingCallback(stop_after=3)
    agent.learn(total_episodes=10, callback=[stopper])
    # stopped at the third step, in the second episode (two steps each), once it is observed
    assert stopper.steps == 3 and agent.num_episodes == 10


def test_learn_by_timesteps_and_by_the_whole_schedule():
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(env, seed=2, **small(episodes_per_waypoint=[5, 5]), execute_tail=False)
    agent.learn(total_timesteps=7)  # 5 one-waypoint episodes, then two-waypoint ones
    assert agent.num_timesteps >= 7 and agent.num_episodes == 6
    agent.learn(reset_num_timesteps=False)  # the rest of the schedule
    assert agent.bandit.done and agent.num_episodes == 10
    assert agent.num_timesteps == 5 + 5 * 2
    tail = ThompsonEnsemble(env, seed=2, **small(episodes_per_waypoint=[5, 5]))  # the default
    tail.learn(total_timesteps=7)  # two-waypoint episodes: the first and the tail
    assert tail.num_timesteps == 8 and tail.num_episodes == 4
    tail.learn(reset_num_timesteps=False)
    assert tail.num_timesteps == 10 * 2
    assert [r["waypoint"] for r in agent.episode_log] == [1] * 5 + [2] * 5


def test_predict_follows_the_planned_trajectory_and_batches():
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(env, seed=3, **small(episodes_per_waypoint=[4, 4]))
    agent.learn()
    obs, info = env.reset(seed=0)
    plan = agent.bandit.plan(info["context"], explore=False).astype(np.float32)
    a0, state = agent.predict(obs, deterministic=True)
    a1, state = agent.predict(obs, state=state, episode_start=np.array([False]), deterministic=True)
    np.testing.assert_array_equal(np.stack([a0, a1]), plan)
    vec = DummyVecEnv(
        [
            lambda: gym.make(
                "waypoint_rl/MetaWorld-reach-v3",
                num_waypoints=2,
                steps_per_waypoint=10,
                grip_steps=2,
            )
            for _ in range(3)
        ]
    )
    batch = vec.reset()
    actions, states = agent.predict(batch, deterministic=True)
    assert actions.shape == (3, 4) and states.shape == (3, 9)


def test_bandit_view_env_learns_and_predicts_trajectories():
    env = gym.make(
        "waypoint_rl/MetaWorldBandit-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(env, seed=4, **small(episodes_per_waypoint=[4, 4]))
    agent.learn()
    assert agent.bandit.done and agent.num_timesteps == 8  # one step per trajectory
    context, _ = env.reset(seed=0)
    action, _ = agent.predict(context, deterministic=True)
    assert action.shape == (2, 4)
    _, _, term, _, info = env.step(action)
    assert term and info["num_executed"] == 2


def test_bad_construction_and_use_are_clear_errors():
    env = reach_env()
    with pytest.raises(TypeError, match="unknown setting"):
        ThompsonEnsemble(env, n_member=3)
    with pytest.raises(TypeError, match="VecEnv"):
        ThompsonEnsemble(DummyVecEnv([reach_env]))
    with pytest.raises(TypeError, match="WaypointEnv or BanditEnv"):
        ThompsonEnsemble(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="n_members"):
        ThompsonEnsemble(env, n_members=0)
    with pytest.raises(ValueError, match="seed"):
        ThompsonEnsemble(env, seed=-1)
    agent = ThompsonEnsemble(env, seed=0, **small())
    with pytest.raises(ValueError, match="total_episodes"):
        agent.learn(total_episodes=-1)
    with pytest.raises(ValueError, match="num_waypoints"):
        agent.set_env(gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=2))
    with pytest.raises(TypeError, match="callback"):
        agent.learn(total_episodes=1, callback=42)


def test_agent_settings_are_the_learners_less_those_the_agent_sets():
    from waypoint_rl import SequentialBandit
    from waypoint_rl.agent import AGENT_FORMAT_VERSION, default_settings, scaled_schedule

    # Exactly the keys, order and values saved in agent.json and the CLI's config.json: the
    # learner's (whose values test_core_bindings pins) less the three the agent sets.
    learner = SequentialBandit.default_settings("paper")
    agent_set = ("num_waypoints", "gripper_index", "seed")
    expected = {k: v for k, v in learner.items() if k not in agent_set}
    assert json.dumps(default_settings("paper")) == json.dumps(expected)
    assert list(expected)[:3] == ["episodes_per_waypoint", "random_episodes", "thompson_episodes"]
    agent = ThompsonEnsemble(reach_env(), seed=0, method="paper")
    assert json.dumps(agent.settings) == json.dumps(expected)
    assert AGENT_FORMAT_VERSION == 1
    ours = {
        **expected,
        "random_episodes": 30,
        "thompson_episodes": 180,
        "noise_episodes": 180,
        "prior_scale": 3.0,
        "joint_plan": True,
        "execute_tail": True,
        "carry_tail_episodes": True,
        "learn_on_prefix": True,
        "whole_return_after": 0.5,
        "carried_skips_random": True,
        "thompson_gripper_flip_prob": 0.2,
        "thompson_gripper_flip_myopic": True,
        "thompson_gripper_flip_until_worse": True,
    }
    assert json.dumps(default_settings()) == json.dumps(ours)
    assert json.dumps(ThompsonEnsemble(reach_env(), seed=0).settings) == json.dumps(ours)
    assert scaled_schedule(100) == {
        "episodes_per_waypoint": 100,
        "random_episodes": 15,
        "thompson_episodes": 90,
        "noise_episodes": 90,
        "reset_until": 50,
    }
    with pytest.raises(ValueError, match="method"):
        ThompsonEnsemble(reach_env(), seed=0, method="papr")
    assert scaled_schedule(200, "paper") == {k: expected[k] for k in scaled_schedule(200)}
    assert scaled_schedule(37, "paper") == {
        "episodes_per_waypoint": 37,
        "random_episodes": 14,
        "thompson_episodes": 18,
        "noise_episodes": 32,
        "reset_until": 18,
    }


def test_same_seed_same_learning_run():
    def run():
        env = gym.make(
            "waypoint_rl/MetaWorld-pick-place-v3",
            num_waypoints=2,
            steps_per_waypoint=10,
            grip_steps=2,
        )
        agent = ThompsonEnsemble(env, seed=9, **small(episodes_per_waypoint=[5, 5]))
        agent.learn()
        return [r["return"] for r in agent.episode_log], agent.bandit.to_bytes()

    (r1, b1), (r2, b2) = run(), run()
    assert r1 == r2 and b1 == b2


# ---------------------------------------------------------------- the CLI


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill", "ctrl-c"])
def test_resume_after_a_kill_or_ctrl_c_loses_no_episode(tmp_path, sig):
    """SIGKILL: the last periodic checkpoint. Ctrl-C: a checkpoint at the interrupt, a
    message saying how to continue (no traceback), exit status 130."""
    common = [
        "--env",
        "reach-v3",
        "--num-waypoints",
        "2",
        # 40 per waypoint: the signal lands at episode 18 or later, and the 62 episodes
        # left keep the run alive well past it on a loaded machine (with 15, a poll that
        # came late could find the run finished).
        "--episodes",
        "40",
        "--steps-per-waypoint",
        "20",
        "--set",
        "n_members=4",
        "--set",
        "hidden=[32,32]",
        "--eval-episodes",
        "5",
        "--no-progress",
        "--checkpoint-every",
        "4",
    ]
    straight = cli("train", *common, "--runs-dir", str(tmp_path / "a"), "--run-name", "r")
    assert straight.returncode == 0, straight.stderr
    run = tmp_path / "b" / "r"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "waypoint_rl.cli",
            "train",
            *common,
            "--runs-dir",
            str(tmp_path / "b"),
            "--run-name",
            "r",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        rows = (
            (run / "metrics.csv").read_text().count("\n") - 1
            if (run / "metrics.csv").exists()
            else 0
        )
        if rows >= 18:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert not (run / "agent.zip").exists(), "the run finished before it was killed"
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "Traceback" not in err and f"waypoint-rl train --resume {run}" in err, err
        done = int(err.split("interrupted at episode ")[1].split()[0])
        assert ThompsonEnsemble.load(run / "checkpoints" / "latest.zip").num_episodes == done
        rows = (run / "metrics.csv").read_text().count("\n") - 1
        assert rows == done >= 18, (rows, done)  # the checkpoint is at the interrupt
    resumed = cli("train", "--resume", str(run), "--no-progress", "--eval-episodes", "5")
    assert resumed.returncode == 0, resumed.stderr

    def load(path):
        with open(path / "metrics.csv", newline="") as f:
            # every column but the wall time
            return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]

    straight_run = tmp_path / "a" / "r"
    a, b = load(straight_run), load(run)
    assert [int(r["episode"]) for r in b] == list(range(80))  # every episode exactly once
    assert a == b  # and the same episodes as the uninterrupted run
    ea = json.loads((straight_run / "eval.json").read_text())
    eb = json.loads((run / "eval.json").read_text())
    assert ea == eb
    for name in ("config.json", "learning_curve.png", "agent.zip", "checkpoints/latest.zip"):
        assert (run / name).exists(), name
    assert list((run / "tb").glob("run_*/events.out.tfevents.*"))

    def saved(path):
        """An agent file's metadata (but when it was saved) and its learner's bytes."""
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("agent.json"))
            del meta["saved_at"]
            return meta, zf.read("bandit.bin")

    # the resumed agent is the uninterrupted one: the same learner, byte for byte, the same
    # counters and prediction generator; and so is every checkpoint
    files = sorted(p.relative_to(straight_run) for p in straight_run.rglob("*.zip"))
    assert [str(f) for f in files] == [
        "agent.zip",
        "checkpoints/latest.zip",
        "checkpoints/waypoint1.zip",  # the agent as each waypoint was learned
        "checkpoints/waypoint2.zip",
    ]
    assert sorted(p.relative_to(run) for p in run.rglob("*.zip")) == files
    for name in files:
        meta, learner = saved(run / name)
        assert (meta, learner) == saved(straight_run / name), name
    meta, learner = saved(run / "agent.zip")
    assert meta["num_episodes"] == 80 and learner == saved(run / "checkpoints/latest.zip")[1]


def test_eval_prints_success_and_return_with_confidence_intervals(tmp_path):
    out = cli(
        "train",
        "--env",
        "reach-v3",
        "--num-waypoints",
        "1",
        "--episodes",
        "10",
        "--set",
        "n_members=3",
        "--set",
        "hidden=[16]",
        "--eval-episodes",
        "0",
        "--no-progress",
        "--runs-dir",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    run = next(tmp_path.iterdir())
    ev = cli("eval", str(run), "--episodes", "6", "--json", str(tmp_path / "e.json"))
    assert ev.returncode == 0, ev.stderr
    assert (
        "success rate" in ev.stdout
        and "95% CI" in ev.stdout
        and "over 6 seeded episodes" in ev.stdout
    )
    result = json.loads((tmp_path / "e.json").read_text())
    assert (
        0 <= result["success_ci95"][0] <= result["success_rate"] <= result["success_ci95"][1] <= 1
    )
    ev2 = cli("eval", str(run / "agent.zip"), "--episodes", "6")
    assert ev2.returncode == 0, ev2.stderr
    assert ev2.stdout.splitlines()[-1] == ev.stdout.splitlines()[-1]


def test_train_refuses_to_clobber_a_run_and_rejects_bad_flags(tmp_path):
    args = [
        "train",
        "--env",
        "reach-v3",
        "--num-waypoints",
        "1",
        "--episodes",
        "3",
        "--set",
        "n_members=2",
        "--eval-episodes",
        "0",
        "--no-progress",
        "--runs-dir",
        str(tmp_path),
        "--run-name",
        "x",
    ]
    assert cli(*args).returncode == 0
    again = cli(*args)
    assert again.returncode != 0 and "--resume" in again.stderr
    bad = cli("train", "--episodes", "0")
    assert bad.returncode == 2 and "--episodes" in bad.stderr
    unknown = cli("train", "--env", "reach-v9", "--runs-dir", str(tmp_path))
    assert unknown.returncode != 0 and "--env" in unknown.stderr


@pytest.mark.parametrize(("task", "seed"), [("reach-v3", 0), ("push-v3", 0)])
def test_the_default_learner_solves_reach_and_push_within_its_budget(task, seed):
    """A fixed seed, the default method and schedule (200 episodes per waypoint), the task's
    preset; 20 seeded evaluation episodes of the greedy plan must almost all succeed."""
    from waypoint_rl.agent import scaled_schedule
    from waypoint_rl.cli import evaluate
    from waypoint_rl.robots.metaworld import preset

    env = gym.make(f"waypoint_rl/MetaWorld-{task}", **preset(task))
    agent = ThompsonEnsemble(env, seed=seed, **scaled_schedule(200))
    agent.learn()
    assert agent.bandit.done
    result = evaluate(agent, 20)
    assert result["success_rate"] >= 0.9, result
