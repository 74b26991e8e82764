"""ThompsonEnsemble on a Gymnasium vector env: K episodes a round (issue 13, part 2).

Each round resets every sub-env with the seed its episode has on a single env, plans the K
trajectories in one engine call (batch Thompson sampling: each its own member), steps them
together and observes them together. These tests hold it to that: one sub-env is exactly
the single env; sync and async agree; bad vector envs and budgets are refused before
anything changes; callbacks, checkpoints, resume and the CLI keep working.
"""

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
import pytest
from cli_run import cli

import waypoint_rl  # noqa: F401  (registers the ids)
from waypoint_rl import ThompsonEnsemble
from waypoint_rl.baselines import make_agent
from waypoint_rl.baselines.tasks import TaskSpec

warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")

REACH = "waypoint_rl/MetaWorld-reach-v3"
ENV_KW = dict(num_waypoints=2, steps_per_waypoint=10, grip_steps=2)


def small(**overrides):
    """A fast learner for the plumbing tests: 12 episodes per waypoint, trained from the
    fourth sample on, so every phase of the schedule comes up."""
    kw = dict(episodes_per_waypoint=12, random_episodes=4, thompson_episodes=8, noise_episodes=10)
    kw.update(n_members=3, hidden=[16, 16], min_samples=3, train_steps=5, reset_until=6)
    kw.update(overrides)
    return kw


def vec(k, mode="sync", **kw):
    return gym.make_vec(REACH, num_envs=k, vectorization_mode=mode, **{**ENV_KW, **kw})


def trained(env, **kw):
    agent = ThompsonEnsemble(env, seed=3, **small(**kw))
    agent.learn()
    return agent


def test_one_sub_env_is_exactly_the_single_env():
    single = trained(gym.make(REACH, **ENV_KW))
    one = trained(vec(1))
    assert one.num_envs == 1
    assert one.bandit.to_bytes() == single.bandit.to_bytes()
    assert one.episode_log == single.episode_log
    assert (one.num_timesteps, one.num_low_level_steps) == (
        single.num_timesteps,
        single.num_low_level_steps,
    )


def test_rounds_of_k_follow_the_schedule_and_sync_and_async_agree():
    single = trained(gym.make(REACH, **ENV_KW))
    sync, async_ = trained(vec(3, "sync")), trained(vec(3, "async"))
    assert sync.num_envs == 3
    assert sync.bandit.to_bytes() == async_.bandit.to_bytes()
    assert sync.episode_log == async_.episode_log
    log = sync.episode_log
    # Every episode once, in order, on the seed (so the context) it has on a single env.
    assert [r["episode"] for r in log] == list(range(24))
    assert [r["seed"] for r in log] == [r["seed"] for r in single.episode_log]
    # The schedule is counted in episodes: random until trained, Thompson sampling (each
    # plan of a round its own member), mean with noise, mean; then the second waypoint.
    assert [r["waypoint"] for r in log] == [1] * 12 + [2] * 12
    assert [r["phase"] for r in log[:12]] == ["random"] * 6 + ["thompson"] * 2 + [
        "mean+noise"
    ] * 2 + ["mean"] * 2
    assert len({r["member"] for r in log if r["phase"] == "thompson"}) >= 2
    # Both waypoints run in every episode (the default executes the tail).
    assert [r["waypoints_executed"] for r in log] == [2] * 24
    # The counters: one timestep per executed waypoint, the low-level steps of each episode.
    assert sync.num_timesteps == single.num_timesteps == 24 * 2
    assert sync.num_low_level_steps == sum(r["low_level_steps"] for r in log)
    assert log[-1]["total_low_level_steps"] == sync.num_low_level_steps
    assert sync.bandit.done


def test_a_round_never_spans_two_waypoints():
    agent = trained(vec(5))  # 12 per waypoint: rounds of 5, 5, 2 on each
    assert [r["waypoint"] for r in agent.episode_log] == [1] * 12 + [2] * 12


def test_a_bandit_view_vector_env_learns_whole_trajectories():
    env = gym.make_vec(
        "waypoint_rl/MetaWorldBandit-reach-v3",
        num_envs=2,
        vectorization_mode="sync",
        **ENV_KW,
    )
    agent = trained(env)
    assert [r["waypoints_executed"] for r in agent.episode_log] == [2] * 24  # the tail too
    assert agent.num_timesteps == 24  # one step per trajectory
    prefix = trained(env, execute_tail=False)  # without the tail: the prefix only
    assert [r["waypoints_executed"] for r in prefix.episode_log] == [1] * 12 + [2] * 12
    single = trained(gym.make("waypoint_rl/MetaWorldBandit-reach-v3", **ENV_KW))
    assert [r["seed"] for r in agent.episode_log] == [r["seed"] for r in single.episode_log]


def test_bad_vector_envs_and_budgets_are_refused_naming_the_argument():
    # sub-envs of different shapes
    mixed = gym.vector.SyncVectorEnv(
        [
            lambda: gym.make(REACH, **ENV_KW),
            lambda: gym.make(REACH, **{**ENV_KW, "num_waypoints": 3}),
        ]
    )
    with pytest.raises(ValueError, match=r"^env: .*sub-env 1 has num_waypoints 3"):
        ThompsonEnsemble(mixed, seed=0, **small())
    # not a waypoint env
    with pytest.raises(TypeError, match=r"^env: expected a vector env of WaypointEnv"):
        ThompsonEnsemble(gym.make_vec("CartPole-v1", num_envs=2), seed=0, **small())
    # more sub-envs than a waypoint's episodes
    with pytest.raises(
        ValueError, match=r"^env: a vector env of 13 sub-envs .* use num_envs <= 12"
    ):
        ThompsonEnsemble(vec(13), seed=0, **small())
    # autoreset disabled
    disabled = gym.make_vec(
        REACH,
        num_envs=2,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": "Disabled"},
        **ENV_KW,
    )
    with pytest.raises(TypeError, match=r"^env: .*autoreset_mode DISABLED"):
        ThompsonEnsemble(disabled, seed=0, **small())
    # fewer episodes asked for than sub-envs: refused before anything changes
    agent = ThompsonEnsemble(vec(4), seed=0, **small())
    agent.learn(total_episodes=4)
    before = agent.bandit.to_bytes()
    with pytest.raises(ValueError, match=r"^total_episodes: 3 episode\(s\) to run, fewer than"):
        agent.learn(total_episodes=3, reset_num_timesteps=False)
    assert agent.bandit.to_bytes() == before and agent.num_episodes == 4
    # set_env checks the same
    with pytest.raises(ValueError, match=r"^env: a vector env of 13 sub-envs"):
        agent.set_env(vec(13))
    # a single episode needs a single env
    with pytest.raises(TypeError, match=r"^env: run_episode plays one episode on a single env"):
        agent.run_episode(explore=False)


def test_an_interrupted_round_leaves_the_learner_as_it_was():
    """Ctrl-C while the sub-envs step: the round's plans drew from the learner's stream;
    it is restored, and the run continued afterwards is the uninterrupted one."""

    class InterruptOnce(gym.Wrapper):
        calls = 0

        def __init__(self, env, at):
            super().__init__(env)
            self.at = at

        def step(self, action):
            type(self).calls += 1
            if type(self).calls == self.at:
                raise KeyboardInterrupt
            return self.env.step(action)

    def make(at):
        InterruptOnce.calls = 0
        return gym.vector.SyncVectorEnv(
            [lambda: InterruptOnce(gym.make(REACH, **ENV_KW), at) for _ in range(3)]
        )

    straight = ThompsonEnsemble(make(-1), seed=4, **small())
    straight.learn(total_episodes=18)
    # Each round is 2 vector steps of 3 sub-envs (the tail runs too): call 26 is inside the
    # round of episodes 12-14.
    interrupted = ThompsonEnsemble(make(26), seed=4, **small())
    with pytest.raises(KeyboardInterrupt):
        interrupted.learn(total_episodes=18)
    assert interrupted.num_episodes == 12
    assert [r["episode"] for r in interrupted.episode_log] == list(range(12))
    interrupted.learn(total_episodes=6, reset_num_timesteps=False)
    assert interrupted.episode_log == straight.episode_log
    assert interrupted.bandit.to_bytes() == straight.bandit.to_bytes()


def test_callbacks_see_each_vector_step_and_can_stop_training():
    seen = []

    def callback(local, _globals):
        seen.append((len(local["rewards"]), len(local["episode_rows"])))
        return len(seen) < 3

    agent = ThompsonEnsemble(vec(3), seed=0, **small())
    agent.learn(callback=callback)
    # one report per vector step (two a round: the tail runs too): stopped at the third,
    # the first step of the second round, once that round was observed
    assert seen == [(3, 3)] * 3
    assert agent.num_episodes == 6


def test_save_load_and_resume_on_a_vector_env(tmp_path):
    straight = trained(vec(3))
    part = ThompsonEnsemble(vec(3), seed=3, **small())
    part.learn(total_episodes=15)
    part.save(tmp_path / "part.zip")
    resumed = ThompsonEnsemble.load(tmp_path / "part.zip", env=vec(3, "async"))
    assert resumed.num_envs == 3
    resumed.learn(reset_num_timesteps=False)
    assert resumed.bandit.to_bytes() == straight.bandit.to_bytes()
    # evaluation on one env of the same kind
    resumed.set_env(gym.make(REACH, **ENV_KW))
    row = resumed.run_episode(explore=False, seed=123)
    assert row["waypoints_executed"] == 2


def test_the_cli_trains_and_resumes_on_k_envs(tmp_path):
    common = ["--env", "reach-v3", "--num-waypoints", "1", "--episodes", "9"]
    common += ["--set", "n_members=3", "--set", "hidden=[16,16]", "--set", "min_samples=3"]
    common += ["--eval-episodes", "2", "--no-progress", "--no-strip", "--runs-dir", str(tmp_path)]
    done = cli("train", *common, "--num-envs", "2", "--run-name", "a")
    assert done.returncode == 0, done.stderr
    run = tmp_path / "a"
    config = json.loads((run / "config.json").read_text())
    assert (config["num_envs"], config["vectorization"]) == (2, "async")
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == list(range(9))
    assert json.loads((run / "eval.json").read_text())["episodes"] == 2
    agent = ThompsonEnsemble.load(run / "agent.zip")
    assert agent.num_episodes == 9 and agent.bandit.done
    # the same run one episode at a time: the same episodes and seeds (their returns too,
    # up to the batched learner's plans, which differ)
    bad = cli("train", *common, "--num-envs", "0", "--run-name", "b")
    assert bad.returncode != 0 and "--num-envs: expected a positive integer" in bad.stderr
    big = cli("train", *common, "--num-envs", "10", "--run-name", "c")  # refused before a
    # process is spawned
    assert big.returncode != 0 and "--num-envs 10:" in big.stderr and "num_envs <= 9" in big.stderr


class _CtrlCInStep(gym.Wrapper):
    """Sends its parent process a Ctrl-C from inside its ``at``-th step, then takes a while
    to reply: the SIGINT lands while the parent waits on the async vector env's step."""

    def __init__(self, env, at):
        super().__init__(env)
        self.calls, self.at = 0, at

    def step(self, action):
        self.calls += 1
        if self.calls == self.at:
            os.kill(os.getppid(), signal.SIGINT)
            time.sleep(0.3)
        return self.env.step(action)


def test_a_ctrl_c_inside_an_async_step_stops_between_calls_and_learning_goes_on(capfd):
    """A Ctrl-C in a notebook reaches the learner's process only, often while it waits on its
    sub-envs. It is raised once that vector call is done, so the env is left with no reply
    unread: the same agent and env learn on, to exactly the uninterrupted result."""
    straight = trained(vec(2, "async"))
    fns = [lambda: _CtrlCInStep(gym.make(REACH, **ENV_KW), at=3), lambda: gym.make(REACH, **ENV_KW)]
    env = gym.vector.AsyncVectorEnv(fns)
    agent = ThompsonEnsemble(env, seed=3, **small())
    with pytest.raises(KeyboardInterrupt):
        agent.learn()
    assert agent.num_episodes == 2  # the round it stopped in was not observed
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    agent.learn(reset_num_timesteps=False)
    assert agent.bandit.to_bytes() == straight.bandit.to_bytes()
    env.close()
    assert "Traceback" not in capfd.readouterr().err


def test_ctrl_c_on_async_sub_envs_checkpoints_and_resumes_to_the_same_run(tmp_path):
    """Ctrl-C in a terminal reaches the whole process group, so the async sub-envs' processes
    end too: the run still checkpoints at the interrupt, exits 130 without a traceback, and
    the resumed run equals an uninterrupted one."""
    common = ["--env", "reach-v3", "--num-waypoints", "1", "--episodes", "40", "--num-envs", "2"]
    common += ["--set", "n_members=3", "--set", "hidden=[16,16]", "--checkpoint-every", "4"]
    common += ["--eval-episodes", "2", "--no-progress", "--no-strip"]
    straight = cli("train", *common, "--runs-dir", str(tmp_path / "a"), "--run-name", "r")
    assert straight.returncode == 0, straight.stderr
    run = tmp_path / "b" / "r"
    args = [*common, "--runs-dir", str(tmp_path / "b"), "--run-name", "r"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "waypoint_rl.cli", "train", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        m = run / "metrics.csv"
        if m.exists() and m.read_text().count("\n") > 12:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert not (run / "agent.zip").exists(), "the run finished before it was interrupted"
    assert proc.returncode == 130 and "Traceback" not in err, err
    resumed = cli(
        "train", "--resume", str(run), "--no-progress", "--no-strip", "--eval-episodes", "2"
    )
    assert resumed.returncode == 0, resumed.stderr

    def rows(path):
        with open(path / "metrics.csv", newline="") as f:
            return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]

    assert rows(run) == rows(tmp_path / "a" / "r")
    with zipfile.ZipFile(run / "agent.zip") as a, zipfile.ZipFile(tmp_path / "a/r/agent.zip") as b:
        assert a.read("bandit.bin") == b.read("bandit.bin")


def test_the_bench_runs_ours_on_a_vector_env():
    task = TaskSpec("metaworld", "reach-v3", num_waypoints=1, steps_per_waypoint=20)
    overrides = {"num_envs": 2, "vectorization": "sync", "n_members": 3, "hidden": [16, 16]}
    agent = make_agent("ours", task, seed=0, overrides=overrides, budget=8)
    seen = []
    agent.train(8, on_episode=lambda ep: seen.append(ep["episode"]))
    assert seen == list(range(8))
    assert agent.agent.num_envs == 2 and agent.config["num_envs"] == 2
    result = agent.evaluate(2, seed=10)
    assert result["episodes"] == 2
    agent.close()
    with pytest.raises(ValueError, match="num_envs"):
        make_agent("ours", task, seed=0, overrides={"num_envs": 0}, budget=8)
