"""The benchmark's agent interface: every agent trains exactly the episodes asked, records
them alike, evaluates on seeded episodes; the low-level task matches the waypoint task; the
rsl-rl adapter keeps rsl-rl's VecEnv contract. Tiny networks and budgets throughout."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

from waypoint_rl.baselines import (
    AGENTS,
    SuccessBonus,
    TaskSpec,
    make_agent,
    make_lowlevel_env,
    make_waypoint_env,
)

torch.set_num_threads(1)
warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")

REACH = TaskSpec("metaworld", "reach-v3", num_waypoints=1)

#: Small networks and short rollouts, so every agent updates within a few episodes.
SMALL: dict[str, dict] = {
    "ours": {"n_members": 3, "hidden": [16, 16], "train_steps": 5, "min_samples": 2},
    "ours-paper": {"n_members": 3, "hidden": [16, 16], "train_steps": 5, "min_samples": 2},
    "sac": {"net_arch": [16, 16], "learning_starts": 200, "batch_size": 32},
    "ppo": {"net_arch": [16, 16], "n_steps": 100, "batch_size": 50, "n_epochs": 2},
    "sac-wp": {"net_arch": [16, 16], "learning_starts": 2, "batch_size": 4},
    "ppo-wp": {"net_arch": [16, 16], "n_steps": 2, "batch_size": 2, "n_epochs": 2},
    "rsl-ppo": {
        "actor_hidden_dims": [16],
        "critic_hidden_dims": [16],
        "num_steps_per_env": 100,
        "num_learning_epochs": 2,
    },
    "rsl-ppo-wp": {
        "actor_hidden_dims": [16],
        "critic_hidden_dims": [16],
        "num_steps_per_env": 2,
        "num_mini_batches": 1,
    },
}
LOW_LEVEL = ("sac", "ppo", "rsl-ppo")


@pytest.mark.parametrize("name", AGENTS)
def test_every_agent_trains_exactly_the_episodes_asked_and_evaluates(name):
    seen = []
    with make_agent(name, REACH, seed=0, overrides=SMALL[name], budget=5) as agent:
        agent.train(3, on_episode=seen.append)
        agent.train(2, on_episode=seen.append)
        result = agent.evaluate(2, seed=100)
        assert agent.name == name
        json.dumps(agent.config)  # JSON-able
    assert [r["episode"] for r in seen] == [0, 1, 2, 3, 4]
    assert seen == agent.history
    for r in seen:
        assert set(r) == {"episode", "ret", "success", "low_level_steps"}
        assert isinstance(r["ret"], float) and np.isfinite(r["ret"])
        assert isinstance(r["success"], bool)
        assert r["low_level_steps"] == REACH.episode_steps  # T = 1: every agent runs 50
    assert set(result) >= {"success_rate", "mean_return", "successes", "returns"}
    assert len(result["successes"]) == len(result["returns"]) == 2
    assert result["success_rate"] == np.mean(result["successes"])
    assert result["mean_return"] == pytest.approx(np.mean(result["returns"]))
    assert result["low_level_steps"] == REACH.episode_steps


@pytest.mark.parametrize("name", LOW_LEVEL)
def test_low_level_agents_run_num_waypoints_times_steps_per_waypoint(name):
    task = TaskSpec("metaworld", "reach-v3", num_waypoints=2, steps_per_waypoint=10)
    with make_agent(name, task, seed=1, overrides=SMALL[name]) as agent:
        agent.train(2)
        assert agent.evaluate(1, seed=0)["low_level_steps"] == 20
    assert [r["low_level_steps"] for r in agent.history] == [20, 20]


@pytest.mark.parametrize("name", ["sac", "ppo-wp", "rsl-ppo"])
def test_training_in_chunks_equals_training_at_once_and_leaves_global_rngs_alone(name):
    def run(chunks):
        with make_agent(name, REACH, seed=3, overrides=SMALL[name]) as agent:
            for c in chunks:
                agent.train(c)
            return agent.history, agent.evaluate(2, seed=7)["returns"]

    before = (np.random.get_state()[1].copy(), torch.get_rng_state().clone())
    at_once = run([3])
    in_chunks = run([1, 2])
    assert in_chunks == at_once
    assert np.array_equal(np.random.get_state()[1], before[0])
    assert torch.equal(torch.get_rng_state(), before[1])


@pytest.mark.parametrize("name", ["ppo", "rsl-ppo-wp"])
def test_train_returns_after_the_update_its_last_episode_completes(name):
    # One rollout = two episodes here: train(2) must include the update they trigger.
    with make_agent(name, REACH, seed=0, overrides=SMALL[name]) as agent:
        params = agent.model.policy if name == "ppo" else agent.runner.alg.get_policy()
        before = [p.detach().clone() for p in params.parameters()]
        agent.train(2)
        after = list(params.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))


def test_an_error_in_on_episode_reaches_the_caller_and_ends_training():
    def boom(record):
        raise KeyError("from on_episode")

    with make_agent("ppo-wp", REACH, seed=0, overrides=SMALL["ppo-wp"]) as agent:
        with pytest.raises(KeyError, match="from on_episode"):
            agent.train(2, on_episode=boom)
        with pytest.raises(RuntimeError, match="ended"):
            agent.train(1)


def test_rsl_budgets_are_multiples_of_its_lock_stepped_envs():
    over = {**SMALL["rsl-ppo-wp"], "num_envs": 2}
    with make_agent("rsl-ppo-wp", REACH, seed=0, overrides=over) as agent:
        with pytest.raises(ValueError, match="multiple of 2"):
            agent.train(3)
        agent.train(4)
        assert [r["episode"] for r in agent.history] == [0, 1, 2, 3]


class _Waypoints(gym.Wrapper):
    """Keeps the workspace waypoint of every step."""

    def step(self, action):
        out = super().step(action)
        self.waypoints.append(out[-1]["waypoint"])
        return out

    def reset(self, **kw):
        self.waypoints = []
        return super().reset(**kw)


def test_ours_sizes_its_schedule_by_the_budget_and_executes_learned_waypoints_only():
    task = TaskSpec(
        "metaworld", "reach-v3", num_waypoints=2, steps_per_waypoint=20, anchors=("goal", None)
    )
    # The default method's schedule (30 random / Thompson to 180 of 200), scaled to 4.
    with make_agent("ours", task, seed=0, overrides=SMALL["ours"], budget=8) as ours:
        c = ours.config
        assert (c["episodes_per_waypoint"], c["random_episodes"], c["thompson_episodes"]) == (
            4,
            1,
            4,
        )
        assert (c["noise_episodes"], c["reset_until"], c["prior_scale"]) == (4, 2, 3.0)
        assert c["method"] == "default"
    # The paper's (75 random / Thompson to 100 / noise to 175 of 200), scaled to 4.
    with make_agent("ours-paper", task, seed=0, overrides=SMALL["ours"], budget=8) as agent:
        c = agent.config
        assert (c["episodes_per_waypoint"], c["random_episodes"], c["thompson_episodes"]) == (
            4,
            2,
            2,
        )
        assert (c["noise_episodes"], c["reset_until"], c["n_members"]) == (4, 2, 3)
        assert c["method"] == "paper" and c["prior_scale"] == 0.0 and agent.name == "ours-paper"
        agent.train(2)
        agent._eval_env = log = _Waypoints(make_waypoint_env(task, seed=0))
        mid = agent.evaluate(1, seed=0)  # waypoint 2 not learned: it holds waypoint 1
        assert np.allclose(log.waypoints[1], log.waypoints[0])  # from the goal's frame to 2's
        agent.train(6)
    assert mid["low_level_steps"] == 40
    assert [r["low_level_steps"] for r in agent.history] == [20] * 4 + [40] * 4
    with make_agent("ours", task, seed=0, overrides=SMALL["ours"]) as lazy:
        lazy.train(6)  # sized by the first train call
        assert lazy.config["budget"] == 6 and lazy.config["episodes_per_waypoint"] == 3


class _Scripted(gym.Env):
    """Reports success at the steps in ``success_at``; obs = [t], reward 1 per step."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def __init__(self, success_at=(), terminate_at=None, truncate_at=None):
        self.success_at, self.terminate_at, self.truncate_at = success_at, terminate_at, truncate_at
        self.actions = []

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        info = {"success": self.t in self.success_at}
        return (
            np.array([self.t], np.float32),
            1.0,
            self.t == self.terminate_at,
            self.t == self.truncate_at,
            info,
        )


def test_success_bonus_is_added_once_at_the_first_success_and_success_stays_true():
    env = SuccessBonus(_Scripted(success_at=(2, 3, 5)), bonus=10.0)
    for _ in range(2):  # and again after a reset
        _, info = env.reset()
        assert info["success"] is False
        out = [env.step(np.zeros(1)) for _ in range(6)]
        assert [r for _, r, *_ in out] == [1.0, 11.0, 1.0, 1.0, 1.0, 1.0]
        assert [i["success"] for *_, i in out] == [False, True, True, True, True, True]
        assert [i["step_success"] for *_, i in out] == [False, True, True, False, True, False]


def test_low_level_reach_gets_the_bonus_once_when_it_reaches_the_goal():
    def episode(bonus):
        env = make_lowlevel_env(
            TaskSpec("metaworld", "reach-v3", num_waypoints=1, success_bonus=bonus), seed=0
        )
        obs, _ = env.reset(seed=5)
        total, done, successes = 0.0, False, []
        while not done:
            a = np.append(np.clip((obs[36:39] - obs[0:3]) * 100, -1, 1), -1.0)
            obs, r, term, trunc, info = env.step(a.astype(np.float32))
            assert obs.dtype == np.float32 and env.observation_space.contains(obs)
            total += r
            successes.append(info["success"])
            done = term or trunc
        assert trunc and not term and len(successes) == 50
        return total, successes

    plain, s0 = episode(0.0)
    bonus, s1 = episode(100.0)
    assert s0 == s1 and s1[-1] and not s1[0]
    assert bonus - plain == pytest.approx(100.0)


def test_low_level_and_waypoint_envs_start_in_the_same_state():
    spec = TaskSpec("metaworld", "push-v3", num_waypoints=2)
    ll, wp = make_lowlevel_env(spec, seed=4), make_waypoint_env(spec, seed=4)
    for s in (0, 1, 2):
        obs, _ = ll.reset(seed=s)
        _, info = wp.reset(seed=s)
        assert np.allclose(obs[4:7], info["context"][0:3], atol=1e-6)  # the puck
        assert np.allclose(obs[36:39], info["context"][6:9], atol=1e-6)  # the goal


def test_rsl_vec_env_steps_autoresets_and_reports_time_outs():
    from waypoint_rl.baselines.rsl import GymnasiumVecEnv

    envs = [_Scripted(terminate_at=3), _Scripted(truncate_at=3)]
    vec = GymnasiumVecEnv([lambda e=e: e for e in envs], max_episode_length=3, seed=0)
    obs = vec.get_observations()
    assert list(obs.keys()) == ["policy"] and obs["policy"].shape == (2, 1)
    assert obs["policy"].dtype == torch.float32 and vec.num_actions == 1 and vec.num_envs == 2
    for t in (1, 2, 3):
        obs, rew, dones, extras = vec.step(torch.tensor([[5.0], [-0.5]]))
        assert rew.shape == (2,) and dones.shape == (2,)
        if t < 3:
            assert obs["policy"][:, 0].tolist() == [t, t] and dones.tolist() == [0, 0]
            assert vec.episode_length_buf.tolist() == [t, t]
    # Same-step autoreset: the reset observation comes back with the last step's done.
    assert obs["policy"][:, 0].tolist() == [0, 0] and dones.tolist() == [1, 1]
    assert extras["time_outs"].tolist() == [0.0, 1.0]  # terminated vs truncated
    assert vec.episode_length_buf.tolist() == [0, 0]
    assert envs[0].actions[0].tolist() == [1.0] and envs[1].actions[0].tolist() == [-0.5]
    vec.close()


def test_bad_names_specs_and_overrides_raise_value_errors_naming_them():
    with pytest.raises(ValueError, match=r"name: expected one of \['ours', 'ours-paper', 'sac'"):
        make_agent("dqn", REACH, seed=0)
    with pytest.raises(ValueError, match="task: expected a TaskSpec"):
        make_agent("sac", "reach-v3", seed=0)
    with pytest.raises(ValueError, match="seed"):
        make_agent("sac", REACH, seed=-1)
    with pytest.raises(ValueError, match=r"overrides: unknown key\(s\) \['lr'\].*learning_rate"):
        make_agent("sac", REACH, seed=0, overrides={"lr": 1e-3})
    with pytest.raises(ValueError, match=r"overrides: unknown key\(s\) \['n_steps'\]"):
        make_agent("ours", REACH, seed=0, overrides={"n_steps": 3})
    with pytest.raises(ValueError, match=r"suite_env: expected one of \['metaworld', 'robosuite'"):
        TaskSpec("isaac", "Lift", num_waypoints=2)
    with pytest.raises(ValueError, match="anchor_box"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=1, anchor_box=0.0)
    with pytest.raises(ValueError, match="task: 'reach-v2' is not a metaworld task"):
        TaskSpec("metaworld", "reach-v2", num_waypoints=2)
    with pytest.raises(ValueError, match="num_waypoints"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=0)
    with pytest.raises(ValueError, match="success_bonus"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=1, success_bonus=float("nan"))
    with pytest.raises(ValueError, match="anchors"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=2, anchors=("goal", "goal", "goal"))
    with pytest.raises(ValueError, match=r"grip_steps: expected an integer >= 0, got 2\.5"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=1, grip_steps=2.5)
    with pytest.raises(ValueError, match="exceed the env's limit of 500"):
        make_lowlevel_env(TaskSpec("metaworld", "reach-v3", num_waypoints=11), seed=0)
    with pytest.raises(ValueError, match="budget"):
        make_agent("ours", TaskSpec("metaworld", "reach-v3", num_waypoints=2), 0, budget=1)
    agent = make_agent("ppo-wp", REACH, seed=0, overrides=SMALL["ppo-wp"])
    with agent, pytest.raises(ValueError, match="episodes"):
        agent.train(-1)
    spec = TaskSpec("metaworld", "push-v3", num_waypoints=2, anchors="object")
    assert TaskSpec(**spec.to_dict()) == spec and spec.anchors == ("object",)
    assert hash(TaskSpec(**spec.to_dict())) == hash(spec)


def test_the_registry_imports_agent_modules_only_when_an_agent_is_made():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from waypoint_rl.bench.runner import known_agent_names\n"
        "import waypoint_rl.baselines as b, waypoint_rl.baselines.base\n"
        "from waypoint_rl.baselines import registry\n"
        "assert known_agent_names() == registry.AGENTS == b.AGENTS, known_agent_names()\n"
        "assert b.make_agent is registry.make_agent\n"
        "assert not hasattr(waypoint_rl.baselines.base, 'make_agent')\n"
        "mods = ['torch', 'stable_baselines3', 'rsl_rl'] + [\n"
        "    f'waypoint_rl.baselines.{m}' for m in ('ours', 'sb3', 'rsl')]\n"
        "loaded = [m for m in mods if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "from waypoint_rl.bench.runner import default_agent_factory\n"
        "task = b.TaskSpec('metaworld', 'reach-v3', num_waypoints=1)\n"
        "default_agent_factory('ours', task, 0, {'n_members': 2}, budget=2).close()\n"
        "assert 'waypoint_rl.baselines.ours' in sys.modules\n"
        "assert 'waypoint_rl.baselines.sb3' not in sys.modules\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize(("name", "budget"), [("sac-wp", 150), ("ppo", 100)])
def test_baselines_learn_to_reach_with_a_small_budget(name, budget):
    """A broken baseline cannot pass as a weak one: with its own hyperparameters and a fixed
    seed, training doubles the deterministic policy's return on reach-v3 (the same seeded
    evaluation episodes before and after). Seeds 0-3 give 1.8x-2.1x (sac-wp, 150 episodes)
    and 2.5x-2.9x (ppo, 100 episodes)."""
    with make_agent(name, REACH, seed=0, budget=budget) as agent:
        before = agent.evaluate(20, seed=1_000_000)
        agent.train(budget)
        after = agent.evaluate(20, seed=1_000_000)
    assert after["mean_return"] > 1.5 * before["mean_return"] > 0, (before, after)


def test_grip_steps_reach_the_waypoint_view_and_leave_old_specs_as_they_were():
    spec = TaskSpec("metaworld", "reach-v3", num_waypoints=1, grip_steps=15)
    assert spec.waypoint_config.grip_steps == 15 and spec.to_dict()["grip_steps"] == 15
    assert TaskSpec(**spec.to_dict()) == spec
    env = make_waypoint_env(spec, seed=0)
    assert env.get_wrapper_attr("config").grip_steps == 15
    env.close()
    # at WaypointEnv's default the field is left out, so committed results hash as before
    assert "grip_steps" not in TaskSpec("metaworld", "reach-v3", num_waypoints=1).to_dict()
