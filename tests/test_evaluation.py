"""The one seeded-evaluation routine (``waypoint_rl.evaluation.evaluate``) and its users: the
benchmark agents' ``run_evaluation`` and ``waypoint-rl eval``'s ``cli.evaluate`` play
episode ``i`` from seed ``seed + i`` and report exactly what the episodes gave."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from waypoint_rl import ThompsonEnsemble, cli
from waypoint_rl.baselines import TaskSpec, make_lowlevel_env, make_waypoint_env, run_evaluation
from waypoint_rl.evaluation import Episode, Evaluation, check_count, evaluate
from waypoint_rl.stats import mean_interval, wilson_interval

warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")

REACH = TaskSpec("metaworld", "reach-v3", num_waypoints=1)


def reach_policy(obs, info, t):
    """Deterministic: the hand moves towards the goal, the gripper stays open."""
    return np.append(np.clip((obs[36:39] - obs[0:3]) * 10, -1, 1), -1.0).astype(np.float32)


def waypoint_policy(obs, info, t):
    """Deterministic: a waypoint that depends on the reset context."""
    return np.clip(np.asarray(info["context"][:4], np.float32) * 0.5, -1.0, 1.0)


def by_hand(env, act, seeds):
    """The same episodes stepped without the routine."""
    out = []
    for s in seeds:
        obs, info = env.reset(seed=s)
        ret, steps, t, done = 0.0, 0, 0, False
        while not done:
            obs, r, term, trunc, info = env.step(act(obs, info, t))
            ret += float(r)
            steps += int(info.get("low_level_steps", 1))
            t += 1
            done = term or trunc
        out.append((ret, bool(info["success"]), steps))
    return out


@pytest.mark.parametrize(
    ("make_env", "act"), [(make_lowlevel_env, reach_policy), (make_waypoint_env, waypoint_policy)]
)
def test_a_scripted_policy_gives_what_stepping_the_env_by_hand_gives(make_env, act):
    result = run_evaluation(make_env(REACH, seed=0), act, episodes=4, seed=20)
    hand = by_hand(make_env(REACH, seed=0), act, range(20, 24))  # a fresh env
    assert result["returns"] == [h[0] for h in hand]
    assert result["successes"] == [h[1] for h in hand]
    assert result["low_level_steps"] == np.mean([h[2] for h in hand]) == REACH.episode_steps
    assert result["success_rate"] == np.mean([h[1] for h in hand])
    assert result["mean_return"] == np.mean([h[0] for h in hand])
    assert result["episodes"] == 4
    assert len(set(result["returns"])) == 4  # different seeds, different start states
    if make_env is make_lowlevel_env:
        assert any(result["successes"])  # the scripted reach does reach


def test_episode_i_is_played_from_seed_plus_i_and_reported_in_order():
    seen = []

    def play(s):
        seen.append(s)
        return Episode(ret=s * 0.5, success=s % 3 == 0, low_level_steps=s)

    result = evaluate(play, 5, seed=7)
    assert seen == [7, 8, 9, 10, 11] == result.seeds
    assert result.episodes == 5 and result.seed == 7
    assert result.returns == [3.5, 4.0, 4.5, 5.0, 5.5]
    assert result.successes == [False, False, True, False, False]
    assert result.low_level_steps == [7, 8, 9, 10, 11]
    assert result.success_rate == 0.2 and result.mean_return == 4.5
    assert result.mean_low_level_steps == 9.0
    assert all(type(r) is float for r in result.returns)
    assert all(type(s) is bool for s in result.successes)


def test_the_same_seed_gives_the_same_evaluation_and_another_seed_another():
    env = make_waypoint_env(REACH, seed=0)
    a = run_evaluation(env, waypoint_policy, 3, seed=100)
    b = run_evaluation(env, waypoint_policy, 3, seed=100)
    c = run_evaluation(env, waypoint_policy, 3, seed=101)
    assert a == b
    assert c["returns"][:2] == a["returns"][1:]  # seeds 101, 102 again


def test_no_episodes_gives_nan_means_and_plays_nothing():
    def play(s):
        raise AssertionError("played")

    result = evaluate(play, 0, seed=3)
    assert result == Evaluation(seed=3, returns=[], successes=[], low_level_steps=[])
    assert result.seeds == [] and result.episodes == 0
    assert math.isnan(result.success_rate) and math.isnan(result.mean_return)
    assert math.isnan(result.mean_low_level_steps)
    bench = run_evaluation(make_waypoint_env(REACH, seed=0), waypoint_policy, 0, seed=0)
    assert bench["episodes"] == 0 and bench["returns"] == [] and math.isnan(bench["mean_return"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"episodes": -1}, r"episodes: expected a non-negative integer, got -1"),
        ({"episodes": 2.0}, r"episodes: expected a non-negative integer, got 2\.0"),
        ({"episodes": True}, r"episodes: expected a non-negative integer, got True"),
        ({"episodes": "3"}, r"episodes: expected a non-negative integer, got '3'"),
        ({"seed": -5}, r"seed: expected a non-negative integer, got -5"),
        ({"seed": None}, r"seed: expected a non-negative integer, got None"),
        ({"play": "policy"}, r"play: expected a callable"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(kwargs, match):
    args = {"play": lambda s: Episode(0.0, False, 1), "episodes": 2, "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=match):
        evaluate(**args)
    if "play" not in kwargs:
        with pytest.raises(ValueError, match=match):
            run_evaluation(
                make_waypoint_env(REACH, seed=0),
                waypoint_policy,
                **{k: v for k, v in args.items() if k != "play"},
            )


def test_numpy_counts_are_accepted():
    result = evaluate(lambda s: Episode(1.0, True, 2), np.int64(2), np.int32(4))
    assert result.seeds == [4, 5] and type(result.seed) is int
    assert check_count("budget", np.int64(3)) == 3


class _FakeAgent:
    """``run_episode`` as ThompsonEnsemble's, deterministic in the seed."""

    def __init__(self):
        self.calls = []
        self.bandit = type("B", (), {"current_waypoint": 2})()
        self.spec = {"num_waypoints": 2}

    def run_episode(self, explore=True, seed=None):
        self.calls.append((explore, seed))
        return {
            "return": float(seed % 7) * 1.25,
            "success": seed % 2 == 1,
            "low_level_steps": 100 if seed % 5 else 50,
            "_steps": [],
        }


def test_cli_evaluate_plays_the_greedy_plan_on_seeded_episodes_with_intervals():
    agent = _FakeAgent()
    r = cli.evaluate(agent, 6, seed=40)
    assert agent.calls == [(False, s) for s in range(40, 46)]
    returns = [float(s % 7) * 1.25 for s in range(40, 46)]
    successes = sum(s % 2 for s in range(40, 46))
    m, lo, hi = mean_interval(returns)
    assert r == {
        "episodes": 6,
        "seeds": [40, 45],
        "success_rate": successes / 6,
        "success_ci95": list(wilson_interval(successes, 6)),
        "mean_return": m,
        "return_ci95": [lo, hi],
        "mean_low_level_steps": float(np.mean([50, 100, 100, 100, 100, 50])),
        "waypoints_learned": 2,
    }
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="episodes: expected a positive integer"):
            cli.evaluate(agent, bad)
    with pytest.raises(ValueError, match="seed"):
        cli.evaluate(agent, 2, seed=-1)


def test_cli_evaluate_of_a_real_agent_reports_its_greedy_episodes():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=1)
    agent = ThompsonEnsemble(
        env,
        seed=0,
        n_members=3,
        hidden=[16, 16],
        train_steps=5,
        min_samples=2,
        episodes_per_waypoint=4,
        random_episodes=2,
        thompson_episodes=3,
        noise_episodes=4,
        reset_until=2,
    )
    agent.learn(total_episodes=4)
    r = cli.evaluate(agent, 3, seed=9)
    rows = [agent.run_episode(explore=False, seed=s) for s in (9, 10, 11)]
    assert r["seeds"] == [9, 11] and r["episodes"] == 3 and r["waypoints_learned"] == 1
    assert r["mean_return"] == np.mean([row["return"] for row in rows])
    assert r["success_rate"] == np.mean([row["success"] for row in rows])
    assert r["mean_low_level_steps"] == 50.0
