"""robosuite support: the Gymnasium adapter, the robot interface, the registered ids, the
authors' reward wrappers. robosuite envs take 1-2 s to build: envs are shared per module."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from result_checks import check_episodes, check_evaluation

pytest.importorskip("robosuite")

import waypoint_rl
from waypoint_rl.envs import BanditEnv, WaypointEnv
from waypoint_rl.robots.robosuite import TASKS, RobosuiteGymEnv, make_env
from waypoint_rl.robots.robosuite_rewards import (
    AuthorsNutAssemblyReward,
    AuthorsPickPlaceReward,
    AuthorsStackReward,
)

SMALL = {"steps_per_waypoint": 5, "grip_steps": 1, "open_steps": 1}


def strict_check_env(env: gym.Env) -> None:
    """check_env with every warning an error — but the one that says the env is a wrapper."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version.*")
        check_env(env, skip_render_check=True)


def waypoint_env(env: gym.Env) -> WaypointEnv:
    while not isinstance(env, WaypointEnv):
        env = env.env
    return env


# ---------------------------------------------------------------- registration


def test_every_robosuite_task_is_registered_in_both_views():
    ids = set(waypoint_rl.list_env_ids())
    for task in TASKS:
        assert f"waypoint_rl/Robosuite-{task}" in ids
        assert f"waypoint_rl/RobosuiteBandit-{task}" in ids
    assert set(waypoint_rl.ROBOSUITE_TASKS) == set(TASKS)


def test_importing_waypoint_rl_does_not_import_robosuite():
    code = "import sys, waypoint_rl; assert 'robosuite' not in sys.modules, 'imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_making_an_id_without_robosuite_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "robosuite", None)
    with pytest.raises(ImportError, match=r'pip install "waypoint_rl\[robosuite\]"'):
        gym.make("waypoint_rl/Robosuite-Lift")


@pytest.mark.parametrize("task", list(TASKS))
def test_every_waypoint_id_makes_resets_steps_and_passes_check_env(task):
    env = gym.make(f"waypoint_rl/Robosuite-{task}", seed=1, **SMALL)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    d = 7 if task.startswith("Door") else 4
    assert env.action_space.shape == (d,)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert np.isfinite(r) and info["low_level_steps"] == 5 and not term and not trunc
    strict_check_env(env)
    # the bandit view of the same env (a second build would double the time)
    bandit = BanditEnv(waypoint_env(env))
    context, _ = bandit.reset(seed=1)
    assert bandit.observation_space.contains(context)


@pytest.mark.parametrize("task", ["Lift", "DoorSimple", "PickPlaceCan"])
def test_bandit_ids_pass_check_env(task):
    env = gym.make(f"waypoint_rl/RobosuiteBandit-{task}", seed=0, **SMALL)
    strict_check_env(env)
    env.reset(seed=0)
    _, ret, terminated, _, info = env.step(env.action_space.sample())
    assert terminated and np.isfinite(ret) and info["low_level_steps"] == 10


def test_kwargs_pass_through_make_to_robosuite_and_the_wrapper():
    env = gym.make(
        "waypoint_rl/Robosuite-Lift",
        num_waypoints=3,
        steps_per_waypoint=4,
        grip_steps=1,
        open_steps=1,
        env_kwargs={"control_freq": 20, "reward_shaping": False},
        anchors="cube",
    )
    rs = env.unwrapped.rs_env
    assert rs.control_freq == 20 and not rs.reward_shaping and rs.horizon == 12
    assert waypoint_env(env).anchors == ("cube",)
    with pytest.raises(ValueError, match="use_latch"):
        gym.make("waypoint_rl/Robosuite-DoorSimple", env_kwargs={"use_latch": True})
    with pytest.raises(ValueError, match="task"):
        make_env("Lfit", horizon=10)


# ---------------------------------------------------------------- adapter semantics


@pytest.fixture(scope="module")
def lift() -> gym.Env:
    """Lift with the paper's set-up (2 waypoints of 50 steps)."""
    return gym.make("waypoint_rl/Robosuite-Lift", seed=0)


def test_the_horizon_end_is_truncated_not_terminated():
    raw = make_env("Lift", horizon=3, seed=0)
    raw.reset(seed=0)
    ends = [raw.step(np.zeros(7))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(np.zeros(7))
    # the waypoint view stops at the inner horizon: truncated
    env = WaypointEnv(make_env("Lift", horizon=7, seed=0), num_waypoints=3, **SMALL)
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(np.zeros(4))
    assert not term and not trunc
    _, _, term, trunc, info = env.step(np.zeros(4))
    assert trunc and not term and info["low_level_steps"] == 2


def test_gym_wrapper_horizon_is_truncated_and_its_flat_obs_plug_in():
    env = make_env("Lift", horizon=2, seed=0, gym_wrapper=True)
    assert isinstance(env.observation_space, gym.spaces.Box)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.step(np.zeros(7))[2:4] == (False, False)
    assert env.step(np.zeros(7))[2:4] == (False, True)
    strict_check_env(env)


def test_same_seed_same_episode_different_seed_different_episode(lift):
    def episode(seed: int) -> np.ndarray:
        obs, info = lift.reset(seed=seed)
        out = [info["context"]]
        rng = np.random.default_rng(0)
        for _ in range(2):
            obs, r, *_ = lift.step(rng.uniform(-1, 1, 4))
            out.append(np.r_[obs["robot0_eef_pos"], obs["cube_pos"], r])
        return np.concatenate(out)

    a, b, c = episode(3), episode(3), episode(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:3], c[:3])


def test_context_and_anchors_name_the_object_positions(lift):
    obs, info = lift.reset(seed=0)
    np.testing.assert_array_equal(info["context"], obs["cube_pos"])
    robot = waypoint_env(lift).robot
    assert robot.anchors == {"cube": 0, "object": 0}
    door = make_env("DoorSimple", horizon=10, seed=0)
    from waypoint_rl.robots.robosuite import robosuite_robot

    r = robosuite_robot(door)
    assert r.orientation and r.waypoint_dim == 7 and r.anchors["door"] == 3
    obs, _ = door.reset(seed=0)
    np.testing.assert_array_equal(r.read_context(obs), np.r_[obs["handle_pos"], obs["door_pos"]])


def test_a_gripper_action_without_effect_warns_on_robosuite_too():
    """The interface names the fingers' joints (``gripper_obs``), so a wrong gripper index
    (here the rotation about z, unused by Lift's position waypoints) is caught; the right
    one never warns."""

    def episodes(**overrides):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = gym.make("waypoint_rl/Robosuite-Lift", seed=0, **SMALL, **overrides)
            robot = waypoint_env(env).robot
            for seed in range(3):  # one switch to closed and one to open per episode
                _, info = env.reset(seed=seed)
                x, y, z = info["context"]
                for w in ([x, y, z + 0.05, 1.0], [x, y, z + 0.1, -1.0]):
                    env.step(env.get_wrapper_attr("to_action")(np.array(w)))
        env.close()
        return robot, [str(w.message) for w in caught if "gripper_action" in str(w.message)]

    robot, warned = episodes()
    assert robot.gripper_obs.key == "robot0_gripper_qpos" and robot.gripper_obs.size == 2
    assert robot.gripper_obs_change > 1e-4  # above the fingers' drift while the arm moves
    assert warned == []
    _, warned = episodes(robot_overrides={"gripper_action": 5})
    assert len(warned) == 1 and "action 5 seems to have no effect" in warned[0]
    # The flat observation of robosuite's GymWrapper (the benchmark's view): a slice of it.
    flat, warned = episodes(gym_wrapper=True)
    assert flat.gripper_obs.key is None and flat.gripper_obs.size == 2 and warned == []


# ---------------------------------------------------------------- scripted oracles


def test_scripted_waypoints_lift_the_cube_in_most_seeded_episodes(lift):
    to_action = lift.get_wrapper_attr("to_action")
    solved, returns = 0, []
    for seed in range(5):
        _, info = lift.reset(seed=seed)
        x, y, z = info["context"]
        ret = 0.0
        for w in ([x, y, z - 0.005, 1.0], [x, y, z + 0.2, 1.0]):  # grasp the cube, lift it
            obs, r, term, trunc, info = lift.step(to_action(np.array(w)))
            ret += r
        assert term and not trunc
        solved += bool(info["success"]) and obs["cube_pos"][2] > z + 0.1
        returns.append(ret)
    assert solved >= 4, returns
    assert np.mean(returns) > 60  # the paper's Lift: 68.83 ± 0.02


def test_the_papers_lift_return_is_reachable_with_two_waypoints(lift):
    """The paper's Lift return (68.83 ± 0.02, Table I) is within reach of our set-up: a grasp
    aimed 1 cm below the cube's centre earns more in every seeded episode."""
    to_action = lift.get_wrapper_attr("to_action")
    for seed in range(3):
        _, info = lift.reset(seed=seed)
        x, y, z = info["context"]
        ret = sum(
            lift.step(to_action(np.array(w)))[1]
            for w in ([x, y, z - 0.01, 1.0], [x, y, z + 0.2, 1.0])
        )
        assert ret > 68.83, (seed, ret)


def test_scripted_waypoints_open_the_door_in_most_seeded_episodes():
    env = gym.make("waypoint_rl/Robosuite-DoorSimple", seed=0, num_waypoints=3)
    to_action = env.get_wrapper_attr("to_action")
    lo, hi = env.get_wrapper_attr("waypoint_low"), env.get_wrapper_attr("waypoint_high")
    down = (lo[3:6] + hi[3:6]) / 2  # the hand's orientation at reset (pointing down)
    solved = 0
    for seed in range(5):
        _, info = env.reset(seed=seed)
        hx, hy, hz = info["context"][:3]
        # above the handle, onto it and close, pull it towards the robot (+y)
        for w in (
            [hx, hy, hz + 0.1, *down, -1],
            [hx, hy, hz, *down, 1],
            [hx, hy + 0.15, hz, *down, 1],
        ):
            info = env.step(to_action(np.array(w)))[-1]
        solved += bool(info["success"])
    assert solved >= 4


def test_two_straight_segments_do_not_open_the_door():
    """Why DoorSimple runs with three waypoints: the same grasp and pull without the
    approach from above (onto the handle and close, then pull) open the door in none of
    the seeded episodes where three waypoints open it in most (the test above)."""
    env = gym.make("waypoint_rl/Robosuite-DoorSimple", seed=0, num_waypoints=2)
    to_action = env.get_wrapper_attr("to_action")
    lo, hi = env.get_wrapper_attr("waypoint_low"), env.get_wrapper_attr("waypoint_high")
    down = (lo[3:6] + hi[3:6]) / 2
    solved = 0
    for seed in range(5):
        _, info = env.reset(seed=seed)
        hx, hy, hz = info["context"][:3]
        for w in ([hx, hy, hz, *down, 1], [hx, hy + 0.15, hz, *down, 1]):
            info = env.step(to_action(np.array(w)))[-1]
        solved += bool(info["success"])
    assert solved <= 1, solved


def _execute(env: gym.Env, plan: list) -> tuple[float, dict]:
    """Steps ``env`` through scripted waypoints (workspace coordinates); returns the
    episode's return and the last info."""
    to_action = env.get_wrapper_attr("to_action")
    ret, info = 0.0, {}
    for w in plan:
        _, r, _, _, info = env.step(to_action(np.array(w)))
        ret += r
    return ret, info


def _table1_env(task: str, **changes):
    """The waypoint view of ``task`` exactly as the ``robosuite-table1`` suite sets it up."""
    from waypoint_rl.baselines.tasks import make_waypoint_env
    from waypoint_rl.bench.suites import get_suite, task_spec

    (raw,) = [t for t in get_suite("robosuite-table1").tasks if t["task"] == task]
    return make_waypoint_env(task_spec({**raw, **changes}), seed=0)


def _stack_returns(env: gym.Env, seeds: range) -> list[float]:
    returns = []
    for seed in seeds:
        _, info = env.reset(seed=seed)
        a, b = info["context"][:3], info["context"][3:6]
        # grasp cube A, carry it 8 cm above cube B's centre and let go
        ret, _ = _execute(env, [[*a[:2], a[2] - 0.005, 1.0], [*b[:2], b[2] + 0.08, -1.0]])
        returns.append(ret)
    return returns


def test_scripted_waypoints_earn_the_papers_stack_return_with_the_suites_set_up():
    """The paper's Stack return (70.37 ± 3.56, Table I, T = 2) is within reach of the
    suite's set-up in every seeded episode — and only with its 15 gripper steps: with
    WaypointEnv's default 10 the cube is let go too late to earn it."""
    env = _table1_env("Stack")
    returns = _stack_returns(env, range(4))
    assert min(returns) > 70.37, returns
    short = _stack_returns(_table1_env("Stack", grip_steps=10), range(2))
    assert max(short) < 70.37, short


def test_scripted_waypoints_earn_the_papers_nut_assembly_return_with_the_suites_set_up():
    """The paper's NutAssembly return (190.14 ± 11.7, Table I, T = 2) is within reach of the
    suite's set-up: grasp the round nut by its handle, carry it above the round peg, let
    go — the nut drops onto the peg in every seeded episode."""
    env = _table1_env("NutAssemblyRound")
    rs = env.unwrapped.rs_env
    for seed in range(3):
        _, info = env.reset(seed=seed)
        centre = info["context"][:3]  # read at reset, before the nut settles 6 cm lower
        handle = rs.sim.data.site_xpos[rs.sim.model.site_name2id("RoundNut_handle_site")]
        peg = rs.sim.data.body_xpos[rs.sim.model.body_name2id("peg2")]  # the round peg
        offset = handle - centre
        ret, info = _execute(
            env,
            [
                [handle[0], handle[1], handle[2] - 0.06, 1.0],
                [peg[0] + offset[0], peg[1] + offset[1], 1.0, -1.0],
            ],
        )
        assert info["success"] and ret > 190.14, (seed, ret)


def _pickplace_returns(env: gym.Env, seeds: range) -> tuple[list[float], int]:
    """Scripted pick-and-place of the can: (above it,) grasp it 2 cm below the centre read at
    reset, carry it 25 cm above its target in the other bin and let go."""
    rs = env.unwrapped.rs_env
    returns, solved = [], 0
    for seed in seeds:
        _, info = env.reset(seed=seed)
        c = info["context"][:3]
        t = rs.target_bin_placements[rs.object_to_id["can"]]
        plan = [[*c[:2], c[2] - 0.02, 1.0], [*t[:2], t[2] + 0.25, -1.0]]
        if env.get_wrapper_attr("num_waypoints") == 3:
            plan.insert(0, [*c[:2], c[2] + 0.1, -1.0])
        ret, info = _execute(env, plan)
        returns.append(ret)
        solved += bool(info["success"])
    return returns, solved


def test_scripted_waypoints_earn_the_papers_pickplace_return_with_three_waypoints():
    """The paper's Pick-and-Place return (89.24 ± 2.87, Table I) is within reach of the
    suite's three waypoints (approach the can from above, grasp it, carry it to its bin)
    in 150 steps; the same grasp and carry without the approach from above knocks the can
    over on some seeded start states and earns less."""
    env = _table1_env("PickPlaceCan")
    returns, solved = _pickplace_returns(env, range(6))
    assert solved == 6 and np.mean(returns) > 89.24, returns
    two = _table1_env("PickPlaceCan", num_waypoints=2)
    returns, solved = _pickplace_returns(two, range(6))
    assert solved <= 4 and np.mean(returns) < 89.24, returns


def _latched_door_opened(env: gym.Env, seeds: range) -> tuple[list[float], int]:
    """Scripted: (above the handle,) onto it and close, turn it down 1.4 rad's worth of its
    arc, pull along the door's opening arc. The directions come from the context: the
    door's yaw is the angle of its handle-to-door vector."""
    lo, hi = env.get_wrapper_attr("waypoint_low"), env.get_wrapper_attr("waypoint_high")
    down = (lo[3:6] + hi[3:6]) / 2
    returns, opened = [], 0
    for seed in seeds:
        _, info = env.reset(seed=seed)
        handle, door = info["context"][:3], info["context"][3:6]
        yaw = np.arctan2(*(door - handle)[1::-1]) - np.arctan2(-0.099, -0.052)
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        turned = handle + 1.4 * rot @ [0.057, 0.0, -0.105]  # a 1-rad turn moves it this much
        pulled = turned + 2.0 * rot @ [-0.042, 0.086, 0.0]  # a 0.3-rad opening, this much
        plan = [[*handle, *down, 1], [*turned, *down, 1], [*pulled, *down, 1]]
        if env.get_wrapper_attr("num_waypoints") == 4:
            above = handle + np.array([0.0, 0.0, 0.1])
            plan.insert(0, [*above, *down, -1])
        ret, info = _execute(env, plan)
        returns.append(ret)
        opened += bool(info["success"])
    return returns, opened


def test_scripted_waypoints_open_the_latched_door_with_four_waypoints():
    """The paper's Door-latch return (48.70 ± 2.58, Table I) is within reach of the suite's
    four waypoints (200 steps): the door opens in every seeded episode. Without the
    approach from above the grasp slips in most of them."""
    returns, opened = _latched_door_opened(_table1_env("Door"), range(4))
    assert opened == 4 and min(returns) > 48.70, returns
    returns, opened = _latched_door_opened(_table1_env("Door", num_waypoints=3), range(4))
    assert opened <= 1, returns


def test_the_table1_suite_gives_both_views_the_authors_reward():
    from waypoint_rl.baselines.tasks import make_lowlevel_env
    from waypoint_rl.bench.suites import get_suite, task_spec

    for raw in get_suite("robosuite-table1").tasks:
        spec = task_spec(raw)
        if raw["task"] == "Door":  # the authors kept robosuite's reward
            assert spec.env_kwargs == {}
            continue
        assert spec.env_kwargs == {"reward": "authors"} and spec.grip_steps == 15
        assert spec.waypoint_config.grip_steps == 15
        low = make_lowlevel_env(spec, seed=0)
        wrapper = low.get_wrapper_attr("compute").__self__
        assert type(wrapper).__name__.startswith("Authors")
        low.reset(seed=0)
        _, r, *_ = low.step(np.zeros(low.action_space.shape, np.float32))
        assert r == pytest.approx(wrapper.compute())
        low.close()


# ---------------------------------------------------------------- the authors' rewards


def test_authors_stack_reward_changes_alignment_as_documented():
    env = gym.make("waypoint_rl/Robosuite-Stack", reward="authors", seed=0, **SMALL)
    env.reset(seed=0)
    wrapper = env.get_wrapper_attr("compute").__self__
    assert isinstance(wrapper, AuthorsStackReward)
    rs = wrapper.rs
    b = rs.sim.data.body_xpos[rs.cubeB_body_id].copy()
    qpos = np.r_[b[0] + 0.1, b[1], rs.table_offset[2] + 0.2, 1.0, 0.0, 0.0, 0.0]
    rs.sim.data.set_joint_qpos(rs.cubeA.joints[0], qpos)
    rs.sim.forward()
    scale = rs.reward_scale / 2.0
    assert rs.reward(None) == pytest.approx((1.0 + 0.5 * (1 - np.tanh(0.1))) * scale, abs=1e-3)
    assert wrapper.compute() == pytest.approx((1.0 + 0.5 * (1 - np.tanh(1.0))) * scale, abs=1e-3)
    # a step returns the authors' reward and keeps robosuite's in the info
    _, r, *_, info = wrapper.step(np.zeros(7))
    assert r == pytest.approx(wrapper.compute()) and "robosuite_reward" in info


def test_authors_pickplace_reward_reaches_above_the_object():
    raw = make_env("PickPlaceCan", horizon=10, seed=0)
    env = AuthorsPickPlaceReward(raw)
    env.reset(seed=0)
    rs = env.rs
    _, r, *_, info = env.step(np.zeros(7))
    pos = rs.sim.data.body_xpos[rs.obj_body_id["Can"]]
    eef = rs.sim.data.site_xpos[rs.robots[0].eef_site_id["right"]]
    d = np.linalg.norm(eef - pos - [0, 0, 0.0275])
    assert r == pytest.approx(0.2 * (1 - np.tanh(10 * d)))
    assert r != pytest.approx(info["robosuite_reward"])


def test_authors_nut_assembly_reward_follows_its_documented_stages(monkeypatch):
    env = AuthorsNutAssemblyReward(make_env("NutAssemblyRound", horizon=20, seed=0))
    env.reset(seed=0)
    rs = env.rs
    nut, square = rs.nuts[rs.nut_to_id["round"]], rs.nuts[rs.nut_to_id["square"]]
    body = rs.obj_body_id[nut.name]

    def hand_to_nut() -> np.ndarray:
        return (
            rs.sim.data.body_xpos[body] - rs.sim.data.site_xpos[rs.robots[0].eef_site_id["right"]]
        )

    def reach() -> float:  # 0.2 * (1 - tanh(10 d)), d: the hand's distance to the nut
        return 0.2 * (1 - np.tanh(10 * np.linalg.norm(hand_to_nut())))

    assert 0 < env.compute() == pytest.approx(reach())
    # the hand moves to the (flat) nut: each step's reward is the reach term, growing
    rewards = []
    for _ in range(7):
        action = np.zeros(7)
        action[:3] = np.clip(hand_to_nut() / 0.05, -1, 1)
        _, r, *_, info = env.step(action)
        assert r == pytest.approx(reach()) and r != pytest.approx(info["robosuite_reward"])
        rewards.append(r)
    assert np.all(np.diff(rewards) > 0) and rewards[-1] > 0.1, rewards

    # states set by hand (the hand back where reset put it, far from the nut and the pegs)
    env.reset(seed=0)
    xy, table = rs.sim.data.body_xpos[body][:2].copy(), rs.table_offset[2]
    peg1 = rs.sim.data.body_xpos[rs.peg1_body_id][:2].copy()  # the square nut's peg
    peg2 = rs.sim.data.body_xpos[rs.peg2_body_id][:2].copy()  # the round nut's

    def place(xy, z, angle=0.0, axis=(0.0, 0.0, 1.0), obj=nut) -> float:
        quat = np.r_[np.cos(angle / 2), np.sin(angle / 2) * np.asarray(axis)]
        rs.sim.data.set_joint_qpos(obj.joints[0], np.r_[xy, z, quat])
        rs.sim.forward()
        return env.compute()

    low, lifted = table + 0.01, table + 0.15
    assert 0 < place(xy, low) == pytest.approx(reach())
    assert place(xy, low, 1.0) == pytest.approx(reach())  # a turn about z is no tilt
    assert place(xy, low, 0.005, (1, 0, 0)) == pytest.approx(reach())  # within 0.01 rad
    assert place(xy, low, 0.02, (1, 0, 0)) == -0.1  # rolled
    assert place(xy, low, 0.02, (0, 1, 0)) == -0.1  # pitched
    assert place(peg2, low) == 20.0  # on its peg
    assert rs.objects_on_pegs[rs.nut_to_id["round"]]
    assert place(peg1, low) == pytest.approx(reach())  # on the other nut's peg: nothing
    place(peg1, low, obj=square)  # 20 per nut on its peg
    assert place(xy, low) == pytest.approx(20.0 + reach())
    place(xy + 1.0, low, obj=square)

    # grasped (as robosuite would report a grasp of the round nut)
    def grasp(gripper, object_geoms) -> bool:
        return object_geoms == nut.contact_geoms

    monkeypatch.setattr(rs, "_check_grasp", grasp)
    assert place(xy, low) == 0.35  # the grasp term beats reaching
    assert place(xy, low, 0.02, (1, 0, 0)) == -0.1  # tilted: no grasp reward
    beside = peg2 + np.array([0.02, 0.0])  # 2 cm from its peg
    assert place(beside, table + 0.09) == 0.35  # not lifted: z <= table + 0.1
    assert place(xy, lifted) == 0.5  # lifted, far from its peg: lift beats hover
    hover = (1 - np.tanh(5 * 0.02)) * 0.7 * 2.5  # lifted, 2 cm beside its peg
    assert place(beside, lifted) == pytest.approx(hover)
    assert place(peg2 + np.array([0.0, -0.02]), lifted) == pytest.approx(hover)


def test_reward_names_are_checked_and_lift_keeps_its_reward():
    with pytest.raises(ValueError, match="reward"):
        gym.make("waypoint_rl/Robosuite-Stack", reward="nope")
    env = gym.make("waypoint_rl/Robosuite-Lift", reward="authors", **SMALL)
    assert isinstance(waypoint_env(env).env, RobosuiteGymEnv)


@pytest.mark.parametrize("name", ["ours", "sac", "ppo-wp"])
def test_benchmark_agents_train_and_evaluate_on_a_robosuite_task(name):
    from waypoint_rl.baselines import TaskSpec, make_agent

    spec = TaskSpec("robosuite", "Lift", num_waypoints=2, steps_per_waypoint=15)
    overrides = {"sac": {"learning_starts": 5, "batch_size": 8}}.get(name)
    with make_agent(name, spec, seed=0, overrides=overrides, budget=4) as agent:
        records = []
        agent.train(4, records.append)
        assert [r["episode"] for r in records] == [0, 1, 2, 3]
        result = agent.evaluate(2, seed=1_000_000)
    check_episodes([r["success"] for r in records], [r["ret"] for r in records], 4)
    check_evaluation(result, 2)
    # an episode runs at most T x steps_per_waypoint low-level steps (robosuite's horizon)
    assert all(0 < r["low_level_steps"] <= 30 for r in records)
    assert 0 < result["low_level_steps"] <= 30
    if name == "sac":  # low-level episodes: robosuite's horizon, T x steps_per_waypoint
        assert all(r["low_level_steps"] == 30 for r in records)
        assert result["low_level_steps"] == 30


def test_the_object_frame_suite_differs_from_the_paper_suite_only_in_its_anchors():
    from waypoint_rl.baselines.tasks import make_waypoint_env
    from waypoint_rl.bench.suites import get_suite, task_spec

    paper, objects = get_suite("robosuite-paper"), get_suite("robosuite-objects")
    assert objects.reference == paper.reference
    assert objects.episodes == paper.episodes and objects.eval_episodes == paper.eval_episodes
    for p, o in zip(paper.tasks, objects.tasks, strict=True):
        assert {**o, "anchors": None, "anchor_box": p["anchor_box"]} == p
        spec = task_spec(o)
        assert len(spec.anchors) == spec.num_waypoints
        env = make_waypoint_env(spec, seed=0)  # the anchors exist in the task's context
        env.reset(seed=0)
        env.close()


def test_the_robosuite_paper_suite_builds_valid_specs():
    from waypoint_rl.bench.suites import get_suite, task_spec

    suite = get_suite("robosuite-paper")
    specs = [task_spec(t) for t in suite.tasks]
    assert [(s.suite_env, s.task) for s in specs] == [
        ("robosuite", "Lift"),
        ("robosuite", "DoorSimple"),
    ]
    assert suite.eval_episodes == 100 and all(s.success_bonus == 0 for s in specs)
