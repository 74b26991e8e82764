"""The waypoint wrapper on real Meta-World envs and on a Dict-observation arm of our own."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from arm_env import ToyArmEnv
from gymnasium.utils.env_checker import check_env

import waypoint_rl
from waypoint_rl import BanditEnv, ObsPart, WaypointEnv, generic_robot
from waypoint_rl.robots.metaworld import TASKS, make_env
from waypoint_rl.robots.robosuite import TASKS as ROBOSUITE_TASKS

warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")


def strict_check_env(env: gym.Env) -> None:
    """check_env with every warning an error — but the one that says the env is a wrapper:
    a waypoint view is one by design."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version.*")
        check_env(env, skip_render_check=True)


def to_action(env: gym.Env, waypoint) -> np.ndarray:
    return env.get_wrapper_attr("to_action")(np.asarray(waypoint, dtype=np.float64))


# ---------------------------------------------------------------- registration


def test_every_metaworld_v3_task_is_registered_in_both_views():
    import metaworld

    assert sorted(TASKS) == sorted(metaworld.env_dict.ALL_V3_ENVIRONMENTS)
    ids = set(waypoint_rl.list_env_ids())
    for task in TASKS:
        assert f"waypoint_rl/MetaWorld-{task}" in ids
        assert f"waypoint_rl/MetaWorldBandit-{task}" in ids
    # Every suite's tasks are in the views: the 50 Meta-World tasks and the robosuite ones.
    every = [("MetaWorld", t) for t in TASKS] + [("Robosuite", t) for t in ROBOSUITE_TASKS]
    assert waypoint_rl.list_env_ids("waypoint") == sorted(f"waypoint_rl/{p}-{t}" for p, t in every)
    assert waypoint_rl.list_env_ids("bandit") == sorted(
        f"waypoint_rl/{p}Bandit-{t}" for p, t in every
    )
    assert len(waypoint_rl.list_env_ids("waypoint")) == 50 + len(ROBOSUITE_TASKS)
    assert waypoint_rl.list_env_ids("generic") == [
        "waypoint_rl/Waypoint-v0",
        "waypoint_rl/Bandit-v0",
    ]
    with pytest.raises(ValueError, match="view"):
        waypoint_rl.list_env_ids("nope")


@pytest.mark.parametrize("task", TASKS)
def test_every_registered_id_makes_resets_and_steps_inside_its_spaces(task):
    env = gym.make(f"waypoint_rl/MetaWorld-{task}", seed=1, steps_per_waypoint=5, grip_steps=1)
    obs, info = env.reset(seed=1)
    assert obs.shape == (39,) and info["context"].shape == (9,)
    assert env.observation_space.contains(obs), task
    obs, r, _, trunc, info = env.step(env.action_space.sample())
    assert np.isfinite(r) and info["low_level_steps"] == 5 and not trunc
    assert env.observation_space.contains(obs), task
    waypoint_env = env
    while not isinstance(waypoint_env, WaypointEnv):
        waypoint_env = waypoint_env.env
    bandit = BanditEnv(waypoint_env)  # the bandit view of the same env (its make is slow)
    context, _ = bandit.reset(seed=1)
    assert bandit.observation_space.contains(context), task


def test_kwargs_pass_through_make_and_the_spec_rebuilds_the_env():
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3",
        seed=3,
        num_waypoints=3,
        steps_per_waypoint=20,
        grip_steps=5,
        robot_overrides={"waypoint_low": (-0.2, 0.5, 0.1, -1.0)},
        env_kwargs={"max_episode_steps": 300},
    )
    inner = env.unwrapped  # the Meta-World env
    wp = env.get_wrapper_attr("num_waypoints")
    assert wp == 3 and env.get_wrapper_attr("waypoint_low")[0] == -0.2
    assert env.spec.kwargs["steps_per_waypoint"] == 20
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(4))
    assert info["low_level_steps"] == 20
    rebuilt = gym.make(env.spec)
    assert rebuilt.get_wrapper_attr("num_waypoints") == 3
    assert type(rebuilt.unwrapped) is type(inner)


def test_generic_id_wraps_any_registered_env():
    gym.register("ToyArm-v0", entry_point="arm_env:ToyArmEnv")
    env = gym.make(
        "waypoint_rl/Waypoint-v0", env_id="ToyArm-v0", robot=toy_robot(), steps_per_waypoint=25
    )
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(7))
    assert info["low_level_steps"] == 25
    bandit = gym.make("waypoint_rl/Bandit-v0", env_id="ToyArm-v0", robot=toy_robot())
    context, _ = bandit.reset(seed=0)
    assert context.shape == (4,)
    with pytest.raises(TypeError, match="env_id"):
        gym.make("waypoint_rl/Waypoint-v0")


# ---------------------------------------------------------------- Gymnasium conformance


@pytest.mark.parametrize("task", ["reach-v3", "pick-place-v3"])
def test_check_env_passes_on_the_waypoint_view(task):
    env = WaypointEnv(make_env(task, seed=0), steps_per_waypoint=10, grip_steps=2)
    strict_check_env(env)


def test_check_env_passes_on_the_bandit_view():
    env = BanditEnv(WaypointEnv(make_env("reach-v3", seed=0), steps_per_waypoint=10, grip_steps=2))
    strict_check_env(env)


def test_check_env_passes_on_a_dict_observation_env():
    env = WaypointEnv(ToyArmEnv(), toy_robot(), steps_per_waypoint=10, grip_steps=2)
    strict_check_env(env)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_works(mode):
    envs = gym.make_vec(
        "waypoint_rl/MetaWorld-reach-v3",
        num_envs=2,
        vectorization_mode=mode,
        steps_per_waypoint=10,
        grip_steps=2,
    )
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 39)
        assert not np.allclose(info["context"][0], info["context"][1])
        for _ in range(3):  # crosses an episode end (2 waypoints): autoreset
            obs, r, _, _, info = envs.step(envs.action_space.sample())
            assert r.shape == (2,)
    finally:
        envs.close()


def test_same_seed_same_episode_different_seed_different_episode():
    def episode(seed: int):
        env = gym.make("waypoint_rl/MetaWorld-pick-place-v3")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(2):
            obs, r, *_ = env.step(rng.uniform(-1, 1, 4))
            out.append(np.r_[obs, r])
        return np.concatenate(out)

    a, b, c = episode(7), episode(7), episode(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_reset_without_seed_after_a_seeded_reset_moves_on():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3")
    _, i1 = env.reset(seed=0)
    _, i2 = env.reset()
    _, i3 = env.reset(seed=0)
    np.testing.assert_array_equal(i1["context"], i3["context"])
    assert not np.allclose(i1["context"], i2["context"])


# ---------------------------------------------------------------- controller accuracy


def test_arm_ends_within_a_centimetre_of_each_reachable_target():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=6)
    rng = np.random.default_rng(0)
    errors = []
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(6):
            target = rng.uniform([-0.2, 0.5, 0.1], [0.2, 0.75, 0.3])
            _, _, _, _, info = env.step(to_action(env, np.r_[target, -1.0]))
            errors.append(info["tracking_error"])
            np.testing.assert_allclose(info["waypoint"][:3], target, atol=1e-9)
    assert max(errors) < 0.01, errors


def oracle(task: str, obs: np.ndarray) -> list[np.ndarray]:
    """Waypoints computed from the reset observation by hand."""
    hand, obj, goal = obs[0:3], obs[4:7], obs[36:39]
    del hand
    if task == "reach-v3":
        return [np.r_[goal, -1.0]]
    if task == "drawer-open-v3":  # obj is the handle: above it, down, pull towards -y
        return [
            np.r_[obj + np.array([0, 0, 0.12]), -1.0],
            np.r_[obj + np.array([0, 0, -0.02]), -1.0],
            np.r_[obj + np.array([0, -0.15, -0.02]), -1.0],
        ]
    if task == "pick-place-v3":  # above the puck, down and close, carry to the goal
        return [np.r_[obj + np.array([0, 0, 0.1]), -1.0], np.r_[obj, 1.0], np.r_[goal, 1.0]]
    if task == "door-open-v3":  # obj is the handle: above its lever, closing; down and round
        return [
            np.r_[obj + np.array([0, 0.02, 0.09]), 1.0],
            np.r_[goal + np.array([0, 0.02, 0]), 1.0],
        ]
    if task == "drawer-close-v3":  # goal is the closed drawer's handle: push the drawer there
        return [np.r_[goal, -1.0]]
    if task == "peg-insert-side-v3":  # grasp the peg, carry its head into the hole at the goal
        return [np.r_[obj, 1.0], np.r_[goal + np.array([0.05, 0, 0.03]), 1.0]]
    if task == "window-open-v3":  # -x of the handle, push it +x to the goal (9.5 cm behind it)
        return [
            np.r_[obj + np.array([-0.03, 0, 0]), 1.0],
            np.r_[goal + np.array([0, -0.095, 0]), 1.0],
        ]
    if task == "window-close-v3":  # obj reads the closed handle (it is 0.2 m further +x): +x, push
        return [
            np.r_[obj + np.array([0.19, 0, -0.04]), 1.0],
            np.r_[obj + np.array([0, 0, -0.04]), 1.0],
        ]
    raise KeyError(task)


SCRIPTED = ["reach-v3", "drawer-open-v3", "pick-place-v3", "door-open-v3", "drawer-close-v3"]
SCRIPTED += ["peg-insert-side-v3", "window-open-v3", "window-close-v3"]


@pytest.mark.parametrize("task", SCRIPTED)
def test_scripted_waypoints_solve_metaworld_tasks_in_most_seeded_episodes(task):
    """With the task's preset where the script has its number of waypoints (each scripted
    waypoint then lies in its anchor's box), else in the workspace frame."""
    from waypoint_rl.robots.metaworld import preset

    n = len(oracle(task, np.zeros(39)))
    anchored = preset(task)["num_waypoints"] == n
    env = gym.make(
        f"waypoint_rl/MetaWorld-{task}", **(preset(task) if anchored else {"num_waypoints": n})
    )
    successes = 0
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        for w in oracle(task, obs):
            a = to_action(env, w)
            assert not anchored or np.all(np.abs(a) <= 1.0 + 1e-9), f"{task}: {w} outside the box"
            obs, _, term, trunc, info = env.step(a)
        assert term and not trunc
        successes += info["success"]
    assert successes >= 8, f"{task}: {successes}/10"


# ---------------------------------------------------------------- episode ends


def test_an_env_that_truncates_ends_the_episode_and_is_never_stepped_past_its_end():
    # The arm truncates by itself after 230 steps (no TimeLimit the wrapper could check).
    env = WaypointEnv(
        ToyArmEnv(max_steps=230), toy_robot(), num_waypoints=12, steps_per_waypoint=25
    )
    env.reset(seed=0)
    for k in range(12):  # noqa: B007 (k is read after the loop)
        _, _, term, trunc, info = env.step(np.zeros(7))
        if trunc:
            break
    assert trunc and not term and k == 9
    assert info["total_low_level_steps"] == 230
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))
    env.reset(seed=1)
    env.step(np.zeros(7))  # a fresh episode works


def test_episode_ends_after_num_waypoints_with_terminated():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=2)
    env.reset(seed=0)
    _, _, term1, _, info1 = env.step(np.zeros(4))
    _, r2, term2, trunc2, info2 = env.step(np.zeros(4))
    assert not term1 and term2 and not trunc2
    assert info2["waypoint_index"] == 1
    assert info2["trajectory_return"] == pytest.approx(info1["segment_return"] + r2)
    assert info2["total_low_level_steps"] == 100


def test_terminate_on_success_ends_the_episode_early():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=3, terminate_on_success=True)
    obs, _ = env.reset(seed=2)
    _, _, term, _, info = env.step(to_action(env, np.r_[obs[36:39], -1.0]))
    assert info["success"] and term


def test_success_bonus_is_added_once_at_the_first_success():
    plain = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=3)
    bonus = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=3, success_bonus=500.0)
    rewards = {}
    for name, env in (("plain", plain), ("bonus", bonus)):
        obs, _ = env.reset(seed=2)
        out = [env.step(to_action(env, np.r_[obs[36:39], -1.0]))[1:] for _ in range(3)]
        assert all(info["success"] for *_, info in out)
        rewards[name] = [r for r, *_ in out]
    assert rewards["bonus"][0] == pytest.approx(rewards["plain"][0] + 500.0)
    assert rewards["bonus"][1:] == pytest.approx(rewards["plain"][1:])


def test_anchored_waypoints_are_offsets_from_the_named_context_position():
    env = gym.make(
        "waypoint_rl/MetaWorld-push-v3", num_waypoints=2, anchors=("object", "goal"), anchor_box=0.1
    )
    obs, info = env.reset(seed=4)
    obj, goal = info["context"][0:3], info["context"][6:9]
    assert np.allclose(obj, obs[4:7]) and np.allclose(goal, obs[36:39])
    a = np.array([0.5, -0.5, 1.0, -1.0], dtype=np.float32)
    w0 = env.get_wrapper_attr("to_waypoint")(a, 0)
    w1 = env.get_wrapper_attr("to_waypoint")(a, 1)
    lo, hi = env.get_wrapper_attr("waypoint_low")[:3], env.get_wrapper_attr("waypoint_high")[:3]
    assert np.allclose(w0[:3], np.clip(obj + np.array([0.05, -0.05, 0.1]), lo, hi))
    assert np.allclose(w1[:3], np.clip(goal + np.array([0.05, -0.05, 0.1]), lo, hi))
    assert w0[3] == -1.0  # the gripper keeps the workspace mapping
    assert np.allclose(env.get_wrapper_attr("to_action")(w0, 0)[:3], a[:3], atol=1e-6)
    # The executed waypoint is the anchored one, and the arm gets there.
    _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.8, -1.0], dtype=np.float32))
    assert np.allclose(info["waypoint"][:3], obj + np.array([0, 0, 0.08]))
    assert info["tracking_error"] < 0.01
    strict_check_env(
        gym.make("waypoint_rl/MetaWorld-push-v3", num_waypoints=2, anchors=("object", "goal"))
    )


def test_a_preset_is_its_waypoints_frames_and_the_success_bonus():
    """(Every task's preset builds its env: tests/test_presets.py.)"""
    from waypoint_rl.robots.metaworld import preset

    assert preset("hammer-v3") == {
        "num_waypoints": 2,
        "anchors": ("object", "workspace"),
        "success_bonus": 500.0,
    }
    with pytest.raises(ValueError, match="task"):
        preset("door-open-v9")


# ---------------------------------------------------------------- bandit view


def test_bandit_step_executes_the_requested_waypoints_and_ends():
    env = gym.make("waypoint_rl/MetaWorldBandit-pick-place-v3", num_waypoints=3)
    context, info = env.reset(seed=4, options={"num_waypoints": 2})
    assert context.shape == (9,) and info["num_waypoints"] == 2
    traj = np.zeros((3, 4), dtype=np.float32)
    ctx2, ret, term, trunc, info = env.step(traj)
    assert term and not trunc and info["num_executed"] == 2
    assert info["low_level_steps"] == 100 and len(info["segment_returns"]) == 2
    assert ret == pytest.approx(sum(info["segment_returns"]))
    np.testing.assert_array_equal(context, ctx2)
    # The same trajectory through the waypoint view gives the same return.
    wenv = gym.make("waypoint_rl/MetaWorld-pick-place-v3", num_waypoints=3)
    wenv.reset(seed=4)
    total = sum(wenv.step(traj[i])[1] for i in range(2))
    assert total == pytest.approx(ret)


def test_bandit_solves_reach_with_the_oracle_trajectory():
    env = gym.make("waypoint_rl/MetaWorldBandit-reach-v3", num_waypoints=1)
    context, _ = env.reset(seed=0)
    goal = context[6:9]
    waypoint = env.get_wrapper_attr("waypoint_low"), env.get_wrapper_attr("waypoint_high")
    action = 2 * (np.r_[goal, -1.0] - waypoint[0]) / (waypoint[1] - waypoint[0]) - 1
    _, ret, _, _, info = env.step(action[None, :])
    assert info["success"] and ret > 100


# ---------------------------------------------------------------- the generic interface


def toy_robot(**overrides):
    kwargs = dict(
        ee_pos=ObsPart(0, 3, key="eef_pos"),
        ee_quat=ObsPart(0, 4, key="eef_quat"),
        quat_order="xyzw",
        workspace_low=[-0.3, -0.3, 0.8],
        workspace_high=[0.3, 0.3, 1.2],
        rotation_low=[-1.0, -1.0, -1.0],
        rotation_high=[1.0, 1.0, 1.0],
        rot_action=3,
        rot_scale=0.5,
        pos_scale=0.05,
        gripper_action=6,
        context=[ObsPart(0, 4, key="cube")],
        context_low=[-0.1, -0.1, 0.82, -0.8],
        context_high=[0.1, 0.1, 0.82, 0.8],
        success_key="is_success",
        name="toy-arm",
    )
    kwargs.update(overrides)
    return generic_robot(**kwargs)


def test_dict_observation_arm_is_driven_through_the_generic_interface():
    env = WaypointEnv(
        ToyArmEnv(), toy_robot(), num_waypoints=3, steps_per_waypoint=25, grip_steps=5
    )
    successes = 0
    for seed in range(5):
        _, info = env.reset(seed=seed)
        x, y, z, yaw = info["context"]
        plan = [
            [x, y, z + 0.1, 0, 0, yaw, -1.0],  # above the cube, turned to its yaw
            [x, y, z, 0, 0, yaw, 1.0],  # down, close
            [x, y, z + 0.2, 0, 0, yaw, 1.0],  # lift
        ]
        for w in plan:
            _, _, term, _, info = env.step(env.to_action(np.array(w)))
            assert info["tracking_error"] < 1e-6
        successes += info["success"]
        assert term
    assert successes == 5
    assert env.observation_space is env.env.observation_space


def test_orientation_error_is_taken_the_short_way_round():
    robot = toy_robot(rotation_low=[-4.0, -4.0, -4.0], rotation_high=[4.0, 4.0, 4.0])
    env = WaypointEnv(ToyArmEnv(), robot, num_waypoints=2, steps_per_waypoint=25, grip_steps=5)
    obs, _ = env.reset(seed=0)
    # Turn to yaw 3.0, then to yaw -3.0: 0.28 rad through ±π, not 6 rad back the long way.
    obs, _, _, _, info = env.step(env.to_action(np.r_[obs["eef_pos"], 0, 0, 3.0, -1.0]))
    assert info["tracking_error"] < 1e-9
    x, y, z, w = obs["eef_quat"]
    assert np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(3.0, abs=1e-6)
    env.env.turned = []
    original = env.env.step

    def logging_step(action):
        env.env.turned.append(float(np.abs(action[5])))
        return original(action)

    env.env.step = logging_step
    obs, _, _, _, info = env.step(env.to_action(np.r_[obs["eef_pos"], 0, 0, -3.0, -1.0]))
    x, y, z, w = obs["eef_quat"]
    assert np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(-3.0, abs=1e-6)
    # 0.283 rad at 0.5 rad per unit: one step of about 0.57, not 12 steps at the clip.
    assert sum(env.env.turned) == pytest.approx((2 * np.pi - 6.0) / 0.5, abs=1e-6)


# ---------------------------------------------------------------- bad input


@pytest.fixture
def reach():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3")
    env.reset(seed=0)
    return env


def test_wrong_action_shape_is_a_value_error(reach):
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        reach.step(np.zeros(3))
    with pytest.raises(ValueError, match="action"):
        reach.step(np.zeros((1, 4)))


def test_non_finite_waypoint_is_a_value_error(reach):
    with pytest.raises(ValueError, match="finite"):
        reach.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        reach.step(np.array([np.inf, 0.0, 0.0, 0.0]))


def test_out_of_range_actions_are_clipped_into_the_box(reach):
    _, _, _, _, info = reach.step(np.array([5.0, -5.0, 5.0, 5.0]))
    np.testing.assert_allclose(
        info["waypoint"],
        [
            reach.get_wrapper_attr("waypoint_high")[0],
            reach.get_wrapper_attr("waypoint_low")[1],
            reach.get_wrapper_attr("waypoint_high")[2],
            1.0,
        ],
    )


def test_env_without_the_named_observation_key_is_a_clear_error():
    env = WaypointEnv(ToyArmEnv(), toy_robot(ee_pos=ObsPart(0, 3, key="robot0_eef_pos")))
    with pytest.raises(ValueError, match=r"no key 'robot0_eef_pos'.*eef_pos"):
        env.reset(seed=0)
    env = WaypointEnv(ToyArmEnv(), toy_robot(context=[ObsPart(0, 4, key="object")]))
    with pytest.raises(ValueError, match=r"context.*no key 'object'"):
        env.reset(seed=0)


def test_out_of_range_observation_slice_is_a_clear_error():
    env = WaypointEnv(ToyArmEnv(), toy_robot(ee_pos=ObsPart(2, 5, key="eef_pos")))
    with pytest.raises(ValueError, match="out of range"):
        env.reset(seed=0)


def test_action_space_the_interface_does_not_describe_is_rejected():
    class DiscreteArm(ToyArmEnv):
        def __init__(self):
            super().__init__()
            self.action_space = gym.spaces.Discrete(5)

    with pytest.raises(TypeError, match="flat Box action space"):
        WaypointEnv(DiscreteArm(), toy_robot())

    class SmallArm(ToyArmEnv):
        def __init__(self):
            super().__init__()
            self.action_space = gym.spaces.Box(-1, 1, (4,), np.float32)

    with pytest.raises(ValueError, match="rot_action"):
        WaypointEnv(SmallArm(), toy_robot())


def test_unknown_env_without_a_robot_says_what_to_do():
    with pytest.raises(TypeError, match="generic_robot"):
        WaypointEnv(ToyArmEnv())


@pytest.mark.parametrize(
    ("kwargs", "exc", "name"),
    [
        ({"num_waypoints": 0}, ValueError, "num_waypoints"),
        ({"steps_per_waypoint": 0}, ValueError, "steps_per_waypoint"),
        ({"grip_steps": 50}, ValueError, "grip_steps"),
        ({"kp": -1.0}, ValueError, "kp"),
        ({"tolerance": -0.1}, ValueError, "tolerance"),
        ({"robot_overrides": {"waypoint_lo": (0, 0, 0, 0)}}, TypeError, "waypoint_lo"),
        ({"robot_overrides": {"waypoint_low": (0, 0, 0)}}, ValueError, "waypoint_low"),
        ({"robot": "sawyer"}, ValueError, "robot: expected an import path"),
        ({"robot": 3}, TypeError, "robot"),
        ({"success_bonus": -1.0}, ValueError, "success_bonus"),
        ({"success_bonus": float("nan")}, ValueError, "success_bonus"),
        ({"anchors": ("handle",)}, ValueError, "anchors"),
        ({"num_waypoints": 3, "anchors": ("goal", "goal")}, ValueError, "anchors"),
        ({"anchors": "goal", "anchor_box": 0.0}, ValueError, "anchor_box"),
        ({"anchors": "goal", "anchor_box": (0.1, 0.1)}, ValueError, "anchor_box"),
    ],
)
def test_bad_wrapper_settings_name_the_setting(kwargs, exc, name):
    with pytest.raises(exc, match=name):
        gym.make("waypoint_rl/MetaWorld-reach-v3", **kwargs)


def test_unknown_task_and_kwarg_are_clear_errors():
    with pytest.raises(ValueError, match="did you mean"):
        waypoint_rl.registration.make_waypoint_env("metaworld", "reach-v2")
    with pytest.raises(TypeError, match="stepz_per_waypoint"):
        gym.make("waypoint_rl/MetaWorld-reach-v3", stepz_per_waypoint=3)


def test_bandit_rejects_bad_options_and_trajectories():
    # Gymnasium 1.4's passive checker fails on the step after a first step that raised, so
    # it is off here; the errors below are ours.
    env = gym.make(
        "waypoint_rl/MetaWorldBandit-reach-v3", num_waypoints=2, disable_env_checker=True
    )
    with pytest.raises(ValueError, match="num_waypoints"):
        env.reset(options={"num_waypoints": 3})
    env.reset(seed=0, options={"num_waypoints": 2})
    with pytest.raises(ValueError, match="trajectory of shape"):
        env.step(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, 4), np.nan))
    env.step(np.zeros((2, 4)))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 4)))
    with pytest.raises(TypeError, match="WaypointEnv"):
        BanditEnv(ToyArmEnv())


def test_flat_rewards_pay_nothing_for_the_approach_and_name_a_bad_choice():
    def first_return(reward, waypoint, task="push-v3"):
        env = gym.make(
            f"waypoint_rl/MetaWorld-{task}", num_waypoints=2, env_kwargs={"reward": reward}
        )
        env.reset(seed=0)
        _, r, _, _, info = env.step(np.asarray(waypoint, dtype=np.float32))
        return r, info

    away = [[0.9, -0.9, 0.9, -1.0], [-0.9, -0.9, 0.5, -1.0]]  # two poses far from the puck
    (r1, info), (r2, _) = (first_return("object-goal", w) for w in away)
    assert r1 == pytest.approx(r2, rel=1e-12) and r1 < 0  # the approach earns nothing
    assert "dense_reward" in info
    dense = [first_return("dense", w)[0] for w in away]
    assert dense[0] != dense[1]
    # success only: reach-v3 pays 1 per step at the goal, 0 elsewhere
    env = gym.make(
        "waypoint_rl/MetaWorld-reach-v3", num_waypoints=1, env_kwargs={"reward": "success"}
    )
    obs, _ = env.reset(seed=0)
    _, r, *_ = env.step(to_action(env, oracle("reach-v3", obs)[0]))
    assert 0 < r <= 50 and float(r).is_integer()
    assert first_return("success", away[0], "reach-v3")[0] == 0.0
    with pytest.raises(ValueError, match="reward: expected one of"):
        gym.make("waypoint_rl/MetaWorld-push-v3", env_kwargs={"reward": "flat"})
