"""Any Gymnasium arm, end to end (issue 14): a registered Dict-observation arm from "another
suite" (``tests/arm_env.py``: ``info["is_success"]``, a short ``TimeLimit``, observation
bounds of ±inf) through the wrapper's checks, the success rules, the command line (``train``,
``bench`` with ``ours`` and ``sac-wp``, ``report``) and the benchmark's generic tasks."""

from __future__ import annotations

import csv
import json
import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from arm_env import TIME_LIMIT, TOY_ARM_ID, ToyArmEnv, toy_arm_robot, yaw_of
from cli_run import cli as run_cli

import waypoint_rl  # noqa: F401  (registers the ids)
from waypoint_rl import WaypointEnv
from waypoint_rl.robots import load_robot

ROBOT_PATH = "tests.arm_env:toy_arm_robot"


def robot(**overrides):
    return toy_arm_robot().replace(**overrides)


def plan(context, lift=True):
    """Scripted waypoints that grasp and lift the cube (success), or grasp and stay."""
    x, y, z, yaw = context
    return [
        [x, y, z + 0.1, 0, 0, yaw, -1.0],
        [x, y, z, 0, 0, yaw, 1.0],
        [x, y, z + (0.2 if lift else 0.0), 0, 0, yaw, 1.0],
    ]


def episode(env, seed, waypoints=None):
    _, info = env.reset(seed=seed)
    infos = []
    for w in waypoints or plan(info["context"]):
        _, _, term, trunc, info = env.step(env.get_wrapper_attr("to_action")(np.array(w)))
        infos.append(info)
        if term or trunc:
            break
    return infos


def arm(**settings):
    settings.setdefault("num_waypoints", 3)
    settings.setdefault("steps_per_waypoint", 25)
    settings.setdefault("grip_steps", 5)
    return gym.make("waypoint_rl/Waypoint-v0", env_id=TOY_ARM_ID, robot=ROBOT_PATH, **settings)


# ---------------------------------------------------------------- the registered arm
def test_the_registered_arm_learns_its_robot_by_import_path_and_succeeds():
    env = arm()
    assert env.get_wrapper_attr("robot") == toy_arm_robot()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # none of the checks fires on a correct set-up
        infos = episode(env, 0)
    assert infos[-1]["success"] and infos[-1]["is_success"]
    assert infos[-1]["total_low_level_steps"] == 75


# ---------------------------------------------------------------- construction checks
def test_a_success_key_missing_from_the_info_warns_once_naming_the_keys_there():
    env = arm(robot_overrides={"success_key": "success"})
    with pytest.warns(UserWarning, match=r"success_key: .*no key 'success'.*\['is_success'"):
        infos = episode(env, 0)
    assert "success_key='is_success'" in str(_last_warning(env, 0))
    assert not infos[-1]["success"]  # what the warning is about
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        episode(env, 1)  # once


def _last_warning(env, seed):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fresh = arm(robot_overrides={"success_key": "success"})
        episode(fresh, seed)
    return next(w.message for w in caught if "success_key" in str(w.message))


def test_the_low_level_success_bonus_warns_too():
    from waypoint_rl.envs import SuccessBonus

    env = SuccessBonus(gym.make(TOY_ARM_ID), bonus=1.0)  # success_key "success" by default
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r"no key 'success'.*did you mean success_key='is_"):
        env.step(np.zeros(7))


def test_an_episode_longer_than_the_time_limit_is_refused_with_what_would_fit():
    with pytest.raises(ValueError, match="steps_per_waypoint") as e:
        arm(num_waypoints=2, steps_per_waypoint=50)  # 100 steps, the arm's limit is 80
    message = str(e.value)
    assert f"max_episode_steps={TIME_LIMIT}" in message
    assert "max_episode_steps >= 100" in message
    assert "steps_per_waypoint <= 40" in message
    assert "open and grip steps count inside" in message
    arm(num_waypoints=2, steps_per_waypoint=40)  # fits exactly
    # Meta-World's own 500-step TimeLimit is found through its wrappers.
    with pytest.raises(ValueError, match=r"max_episode_steps=500.*num_waypoints <= 10"):
        gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=12)


def test_a_context_without_a_box_where_the_bounds_are_infinite_is_refused():
    no_box = robot(context_low=None, context_high=None)
    with pytest.raises(
        ValueError,
        match=r"context_low: context part ObsPart\(start=0, stop=4, "
        r"key='cube'\) has infinite observation bounds.*context_low=\[",
    ) as e:
        WaypointEnv(gym.make(TOY_ARM_ID), no_box)
    assert "robot_overrides" in str(e.value)
    # Finite observation bounds are the box when none is given.
    env = WaypointEnv(ToyArmEnv(), no_box, steps_per_waypoint=25)
    assert env.context_low.tolist() == [-2.0] * 4 and env.context_high.tolist() == [2.0] * 4


def test_one_of_the_two_context_bounds_alone_is_refused():
    with pytest.raises(ValueError, match="context_low/context_high: give both"):
        robot(context_low=None)


def test_a_context_outside_its_box_at_reset_warns_once_with_the_value():
    narrow = robot(context_low=[-0.01, -0.01, 0.82, -0.8], context_high=[0.01, 0.01, 0.82, 0.8])
    env = arm(
        robot_overrides={"context_low": narrow.context_low, "context_high": narrow.context_high}
    )
    with pytest.warns(
        UserWarning,
        match=r"context: the context at reset, \[.*\], lies outside "
        r"the context box.*key='cube'.*widen context_low/context_high",
    ) as caught:
        _, info = env.reset(seed=0)
    assert repr(info["context"][0]).removeprefix("np.float64(").rstrip(")") in str(
        caught[0].message
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=1)  # once


def test_a_gripper_action_without_effect_warns_once():
    env = WaypointEnv(
        ToyArmEnv(gripper_blocked=True),
        robot(),
        num_waypoints=3,
        steps_per_waypoint=25,
        grip_steps=5,
    )
    with pytest.warns(
        UserWarning,
        match=r"gripper_action: 3 gripper commands .* action 6 seems "
        "to have no effect",
    ) as caught:
        for seed in range(3):  # one switch to closed per episode
            episode(env, seed)
    assert sum("gripper_action" in str(w.message) for w in caught) == 1
    # A working gripper: never.
    env = WaypointEnv(ToyArmEnv(), robot(), num_waypoints=3, steps_per_waypoint=25, grip_steps=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for seed in range(4):
            episode(env, seed)
    # A change must exceed the interface's gripper_obs_change to count: the toy gripper
    # travels 1 per close, so a threshold above that takes every close for no effect.
    insensitive = WaypointEnv(
        ToyArmEnv(), robot(gripper_obs_change=1.5), num_waypoints=3, steps_per_waypoint=25,
        grip_steps=5,
    )  # fmt: skip
    with pytest.warns(UserWarning, match="gripper_action: 3 gripper commands"):
        for seed in range(3):
            episode(insensitive, seed)
    with pytest.raises(ValueError, match="gripper_obs_change: expected a positive finite change"):
        robot(gripper_obs_change=0.0)


def test_the_gripper_steps_count_inside_steps_per_waypoint():
    env = arm(open_steps=10, grip_steps=5)
    infos = episode(env, 0)
    assert [i["low_level_steps"] for i in infos] == [25, 25, 25]


# ---------------------------------------------------------------- success rules
def test_success_any_and_final_are_both_in_info_and_success_follows_the_rule():
    # Lift the cube, then put it back down and let go: succeeded at some step, not at the end.
    def down_again(context):
        x, y, z, yaw = context
        return [*plan(context)[:3], [x, y, z, 0, 0, yaw, -1.0]]

    for rule in ("any", "final"):
        env = arm(num_waypoints=4, steps_per_waypoint=20, success=rule)
        _, info = env.reset(seed=0)
        assert info["success_any"] is False and info["success_final"] is False
        infos = episode(env, 0, down_again(info["context"]))
        last = infos[-1]
        assert last["success_any"] is True and last["success_final"] is False
        assert last["success"] is (rule == "any")
        lifted = infos[2]
        assert lifted["success_any"] and lifted["success_final"] and lifted["success"]
        # The bonus follows the rule: the first success under "any", none under "final"
        # (the episode does not end in success).
        with_bonus = arm(num_waypoints=4, steps_per_waypoint=20, success=rule, success_bonus=10.0)
        gained = [
            b["segment_return"] - i["segment_return"]
            for b, i in zip(episode(with_bonus, 0, down_again(info["context"])), infos, strict=True)
        ]
        assert gained == pytest.approx([0, 0, 10, 0] if rule == "any" else [0, 0, 0, 0])
    # The bonus: at the first success under "any", at a successful end under "final".
    for rule in ("any", "final"):
        with_bonus = [
            i["segment_return"] for i in episode(arm(success=rule, success_bonus=10.0), 0)
        ]
        plain = [i["segment_return"] for i in episode(arm(success=rule), 0)]
        assert np.subtract(with_bonus, plain).tolist() == pytest.approx([0.0, 0.0, 10.0])


def test_success_final_with_terminate_on_success_ends_at_a_successful_segment():
    env = arm(num_waypoints=4, steps_per_waypoint=20, success="final", terminate_on_success=True)
    infos = episode(env, 0)
    assert len(infos) == 3 and infos[-1]["success_final"]


def lowlevel_episode(env, down_again):
    """The low-level view of the arm driven by a proportional script: to the cube turned to
    its yaw, close, lift it (success from about step 30 on); with ``down_again`` it is put
    back down while held and let go (no success at the end). Returns each step's
    (reward, info)."""
    env.reset(seed=0)
    arm = env.unwrapped
    cube, yaw = arm.cube.copy(), arm.cube_yaw
    out = []
    for t in range(75):
        if t < 30:
            target, grip = cube, 1.0 if t >= 20 else -1.0
        elif t < 50 or not down_again:
            target, grip = cube + np.array([0, 0, 0.2]), 1.0
        else:
            target, grip = cube, 1.0 if t < 60 else -1.0
        turn = np.clip((yaw - yaw_of(arm.quat)) / 0.5, -1, 1)
        move = np.clip((target - arm.pos) / 0.05, -1, 1)
        _, r, _, _, info = env.step(np.r_[move, 0, 0, turn, grip].astype(np.float32))
        out.append((r, info))
    return out


def test_the_low_level_view_counts_success_by_the_tasks_rule_and_pays_the_bonus_by_it():
    from waypoint_rl.baselines import TaskSpec, make_lowlevel_env

    def view(rule, bonus=0.0):
        spec = TaskSpec(
            "generic",
            "toy",
            num_waypoints=3,
            steps_per_waypoint=25,
            env_id=TOY_ARM_ID,
            robot=ROBOT_PATH,
            success=rule,
            success_bonus=bonus,
        )
        return make_lowlevel_env(spec, seed=0)

    for down_again in (False, True):
        steps = {rule: lowlevel_episode(view(rule), down_again) for rule in ("any", "final")}
        flags = [i["step_success"] for _, i in steps["any"]]
        first = flags.index(True)
        assert flags[-1] is not down_again and any(flags)  # lifted; put down again or not
        assert [i["success"] for _, i in steps["any"]] == [t >= first for t in range(75)]
        assert [i["success"] for _, i in steps["final"]] == flags  # the step's own flag
        for rule in ("any", "final"):
            gained = np.subtract(
                [r for r, _ in lowlevel_episode(view(rule, bonus=10.0), down_again)],
                [r for r, _ in steps[rule]],
            )
            at = {"any": first, "final": None if down_again else 74}[rule]
            assert gained.tolist() == pytest.approx([10.0 * (t == at) for t in range(75)])
    with pytest.raises(ValueError, match=r"success: expected one of \['any', 'final'\]"):
        view("last")


def test_a_bad_success_rule_is_a_clear_error():
    with pytest.raises(ValueError, match=r"success: expected one of \['any', 'final'\]"):
        arm(success="last")


# ---------------------------------------------------------------- robots by import path
def test_load_robot_takes_an_instance_or_a_factory_and_names_a_bad_path():
    assert load_robot(ROBOT_PATH) == toy_arm_robot()
    assert load_robot("tests.test_generic_arm:INSTANCE") == toy_arm_robot()
    for path, exc, match in [
        ("tests.arm_env", ValueError, "robot: expected an import path 'module:attr'"),
        ("no_such_module_xyz:arm", ValueError, "robot: cannot import 'no_such_module_xyz'"),
        ("tests.arm_env:toy_arm_robt", ValueError, "did you mean 'toy_arm_robot'"),
        ("tests.arm_env:TIME_LIMIT", TypeError, "robot: 'tests.arm_env:TIME_LIMIT' is a int"),
        ("tests.arm_env:ToyArmEnv", TypeError, "returned a ToyArmEnv"),
        ("tests.arm_env:register_toy_arm", TypeError, "returned a NoneType"),
        ("tests.arm_env:plan_with_args", TypeError, "no arguments"),
    ]:
        with pytest.raises(exc, match=match):
            load_robot(path)


INSTANCE = toy_arm_robot()


# ---------------------------------------------------------------- the command line
ROOT = Path(__file__).resolve().parents[1]


def cli(*args, cwd):
    """``waypoint-rl ARGS`` in a fresh process, with the repository on PYTHONPATH so that
    ``tests.arm_env`` (the arm's module) imports, as a user's own package would."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return run_cli(*args, cwd=cwd, env={**os.environ, "PYTHONPATH": path}, timeout=300)


TINY = ["--set", "n_members=2", "--set", "hidden=[16]", "--set", "train_steps=5"]
ARM = ["--env", TOY_ARM_ID, "--robot", ROBOT_PATH]
CUT = ["--num-waypoints", "3", "--steps-per-waypoint", "25", "--grip-steps", "5"]


def test_cli_train_resume_and_eval_on_the_registered_arm(tmp_path):
    train = [*ARM, *CUT, "--episodes", "2", *TINY, "--eval-episodes", "2", "--no-progress"]
    done = cli("train", *train, "--runs-dir", "runs", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    run = tmp_path / "runs" / f"{TOY_ARM_ID}-T3-seed0"
    config = json.loads((run / "config.json").read_text())
    assert config["env_id"] == "waypoint_rl/Waypoint-v0" and config["robot"] == ROBOT_PATH
    assert config["env_kwargs"]["env_id"] == TOY_ARM_ID
    assert config["env_kwargs"]["robot"] == ROBOT_PATH
    with (run / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["waypoint"]) for r in rows] == [1, 1, 2, 2, 3, 3]
    # the whole trajectory runs in every episode (the default executes the tail)
    assert [int(r["low_level_steps"]) for r in rows] == [75] * 6
    assert (run / "agent.zip").exists() and json.loads((run / "eval.json").read_text())[
        "episodes"
    ] == 2
    # Both rebuild the env from config.json alone, in a fresh process.
    resumed = cli(
        "train", "--resume", str(run), "--no-progress", "--eval-episodes", "0", cwd=tmp_path
    )
    assert resumed.returncode == 0, resumed.stderr
    assert "at episode 6 of 6" in resumed.stdout
    evaluated = cli("eval", str(run), "--episodes", "2", cwd=tmp_path)
    assert evaluated.returncode == 0, evaluated.stderr
    assert "over 2 seeded episodes" in evaluated.stdout
    # The agent file alone (no config.json beside it) records the inner env and the robot.
    alone = tmp_path / "elsewhere" / "agent.zip"
    alone.parent.mkdir()
    alone.write_bytes((run / "agent.zip").read_bytes())
    from_file = cli("eval", str(alone), "--episodes", "2", cwd=tmp_path)
    assert from_file.returncode == 0, from_file.stderr
    assert from_file.stdout == evaluated.stdout  # the same env, the same seeded episodes
    # waypoint_rl/Waypoint-v0 itself, the inner id as an --env-arg.
    generic = cli(
        "train",
        "--env",
        "waypoint_rl/Waypoint-v0",
        "--env-arg",
        f"env_id={TOY_ARM_ID}",
        "--robot",
        ROBOT_PATH,
        *CUT,
        "--episodes",
        "1",
        *TINY,
        "--eval-episodes",
        "0",
        "--no-progress",
        "--run-name",
        "g",
        cwd=tmp_path,
    )
    assert generic.returncode == 0, generic.stderr
    assert (tmp_path / "runs" / "g" / "agent.zip").exists()


def test_cli_eval_of_an_agent_file_names_what_it_cannot_rebuild(tmp_path, capsys):
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.cli import main

    # A robot given as an object (not an import path) cannot be stored in the file.
    env = gym.make(
        "waypoint_rl/Waypoint-v0", env_id=TOY_ARM_ID, robot=toy_arm_robot(), num_waypoints=3,
        steps_per_waypoint=25,
    )  # fmt: skip
    path = ThompsonEnsemble(env, seed=0, n_members=2, hidden=[16]).save(tmp_path / "a.zip")
    with pytest.raises(SystemExit, match=r"made with \['robot'\] given as Python objects"):
        main(["eval", str(path), "--episodes", "1"])
    # By import path it is recorded (the CLI test above evaluates such a file).
    env = arm()
    path = ThompsonEnsemble(env, seed=0, n_members=2, hidden=[16]).save(tmp_path / "b.zip")
    assert ThompsonEnsemble.load(path).spec["make_kwargs"] == {
        "env_id": TOY_ARM_ID,
        "robot": ROBOT_PATH,
    }


def test_cli_train_names_what_is_wrong_with_a_new_arm(tmp_path):
    bad_path = cli("train", "--env", TOY_ARM_ID, "--robot", "tests.arm_env:toy_arm", cwd=tmp_path)
    assert bad_path.returncode == 2
    assert "--robot: 'tests.arm_env' has no attribute 'toy_arm'" in bad_path.stderr
    wrong_type = cli(
        "train", "--env", TOY_ARM_ID, "--robot", "tests.arm_env:TIME_LIMIT", cwd=tmp_path
    )
    assert wrong_type.returncode == 2 and "expected a RobotInterface" in wrong_type.stderr
    too_long = cli("train", *ARM, "--steps-per-waypoint", "50", cwd=tmp_path)
    assert too_long.returncode == 1
    assert "--steps-per-waypoint:" in too_long.stderr
    assert f"max_episode_steps={TIME_LIMIT}" in too_long.stderr
    assert "Traceback" not in too_long.stderr and not (tmp_path / "runs").exists()
    no_robot = cli("train", "--env", f"tests.arm_env:{TOY_ARM_ID}", *CUT, cwd=tmp_path)
    assert no_robot.returncode == 1 and "--robot: no built-in robot interface" in no_robot.stderr
    inner_missing = cli("train", "--env", "waypoint_rl/Waypoint-v0", cwd=tmp_path)
    assert inner_missing.returncode == 1 and "--env MyArm-v0 --robot" in inner_missing.stderr
    close = cli("train", "--env", "faucet-open", cwd=tmp_path)
    assert close.returncode == 1 and "did you mean ['faucet-open-v3'" in close.stderr


def test_cli_train_uses_every_tasks_preset_and_notes_a_weak_one(tmp_path):
    from waypoint_rl.robots.metaworld import PRESETS, WEAK_PRESETS

    args = ["--episodes", "1", "--steps-per-waypoint", "10", "--grip-steps", "2", *TINY]
    args += ["--eval-episodes", "0", "--no-progress"]
    # A preset from the scripted experts (no -v3 suggestion needed: the id is exact).
    faucet = cli("train", "--env", "faucet-open-v3", *args, cwd=tmp_path)
    assert faucet.returncode == 0 and "note:" not in faucet.stderr, faucet.stderr
    config = json.loads(
        (tmp_path / "runs" / "MetaWorld-faucet-open-v3-T3-seed0/config.json").read_text()
    )
    assert config["env_kwargs"]["num_waypoints"] == PRESETS["faucet-open-v3"]["num_waypoints"]
    assert config["env_kwargs"]["anchors"] == list(PRESETS["faucet-open-v3"]["anchors"])
    # A weak one says so, and how to set others; given frames, it does not.
    assert "soccer-v3" in WEAK_PRESETS
    weak = cli("train", "--env", "soccer-v3", *args, cwd=tmp_path)
    assert weak.returncode == 0, weak.stderr
    assert "note: the preset of soccer-v3 (3 waypoints: object, goal, goal) is weak" in weak.stderr
    assert "--num-waypoints and --anchors" in weak.stderr
    framed = cli(
        "train", "--env", "soccer-v3", "--anchors", "object", *args, "--run-name", "framed",
        cwd=tmp_path,
    )  # fmt: skip
    assert framed.returncode == 0 and "note:" not in framed.stderr


SUITES = f"""
[toy-generic]
description = "the registered toy arm, dense and sparse"
suite_env = "generic"
robot = "{ROBOT_PATH}"
num_waypoints = 3
steps_per_waypoint = 25
episodes = 3
eval_episodes = 2
seeds = 1
agents = ["ours", "sac-wp"]

[[toy-generic.tasks]]
env_id = "{TOY_ARM_ID}"

[[toy-generic.tasks]]
task = "toy-arm-sparse"
env_id = "WaypointToyArmSparse-v0"
success_bonus = 1.0
"""


def test_cli_bench_and_report_on_a_generic_suite(tmp_path):
    suites = tmp_path / "suites.toml"
    suites.write_text(SUITES)
    out = tmp_path / "toy.jsonl"
    bench = cli(
        "bench",
        "--suites-file",
        str(suites),
        "--suite",
        "toy-generic",
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
        "--set",
        "ours.n_members=2",
        "--set",
        "ours.hidden=[16]",
        "--set",
        "sac-wp.learning_starts=2",
        cwd=tmp_path,
    )
    assert bench.returncode == 0, bench.stderr + bench.stdout
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert {(r["task"], r["agent"], r["status"]) for r in records} == {
        (t, a, "ok") for t in (TOY_ARM_ID, "toy-arm-sparse") for a in ("ours", "sac-wp")
    }, [r.get("error") for r in records]
    for r in records:
        task = r["config"]["task"]
        assert task["suite_env"] == "generic" and task["robot"] == ROBOT_PATH
        assert r["train"]["episodes"] == 3 and r["eval"]["episodes"] == 2
        assert r["eval"]["low_level_steps"] == 75
    report = tmp_path / "report"
    made = cli(
        "report", str(out), "--out", str(report), "--reps", "50", "--poi-reps", "20", cwd=tmp_path
    )
    assert made.returncode == 0, made.stderr
    md = (report / "report.md").read_text()
    assert TOY_ARM_ID in md and "toy-arm-sparse" in md and "toy-generic" in md
    assert "| ours |" in md and "| sac-wp |" in md
    assert (report / "report.html").exists()


FINAL_SUITE = f"""
[toy-final]
description = "the registered toy arm, success counted at the last step"
suite_env = "generic"
robot = "{ROBOT_PATH}"
env_id = "{TOY_ARM_ID}"
num_waypoints = 3
steps_per_waypoint = 25
success = "final"
episodes = 3
eval_episodes = 2
seeds = 1
agents = ["ours", "sac"]

[[toy-final.tasks]]
task = "toy"
"""


def test_cli_bench_evaluates_by_the_suites_success_rule_and_the_report_shows_it(tmp_path, capsys):
    from waypoint_rl.cli import main

    suites = tmp_path / "suites.toml"
    suites.write_text(FINAL_SUITE)
    out = tmp_path / "toy.jsonl"
    common = ["--suites-file", str(suites), "--suite", "toy-final", "--out", str(out)]
    common += ["--workers", "0", "--no-progress", "--set", "ours.n_members=2"]
    common += ["--set", "ours.hidden=[16]", "--set", "sac.learning_starts=150"]
    assert main(["bench", "--suites-file", str(suites), "--list"]) == 0
    assert "success final" in capsys.readouterr().out
    with pytest.raises(SystemExit) as bad:
        main(["bench", *common, "--success", "last"])
    assert bad.value.code == 2 and "--success: invalid choice: 'last'" in capsys.readouterr().err
    final = cli("bench", *common, cwd=tmp_path)
    assert final.returncode == 0, final.stderr + final.stdout
    # The same suite under the other rule: a set-up of its own (another config hash).
    again = cli("bench", *common, "--success", "any", cwd=tmp_path)
    assert again.returncode == 0, again.stderr + again.stdout
    assert "2 runs: 0 already done, 2 ran now" in again.stdout
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(records) == 4 and all(r["status"] == "ok" for r in records), records
    by_rule = {}
    for r in records:
        rule = r["eval"]["success_rule"]
        assert r["config"]["task"].get("success", "any") == rule
        by_rule.setdefault(rule, set()).add((r["agent"], r["config_hash"]))
    assert {a for a, _ in by_rule["final"]} == {a for a, _ in by_rule["any"]} == {"ours", "sac"}
    assert not {h for _, h in by_rule["final"]} & {h for _, h in by_rule["any"]}
    report = tmp_path / "report"
    made = cli(
        "report", str(out), "--out", str(report), "--reps", "50", "--poi-reps", "20", cwd=tmp_path
    )
    assert made.returncode == 0, made.stderr
    md = (report / "report.md").read_text()
    assert "toy [success=final]" in md and "toy [success=any]" in md
    assert "success counted at the last step" in md and "success counted at any step" in md


# ---------------------------------------------------------------- generic tasks in Python
def test_a_generic_task_spec_checks_its_fields_and_keeps_other_specs_unchanged():
    from waypoint_rl.baselines import TaskSpec
    from waypoint_rl.bench.suites import task_spec

    spec = TaskSpec(
        "generic",
        "toy",
        num_waypoints=3,
        steps_per_waypoint=25,
        env_id=TOY_ARM_ID,
        robot=ROBOT_PATH,
    )
    assert task_spec(spec.to_dict()) == spec and spec.name == "generic/toy/T3"
    assert "env_id" not in TaskSpec("metaworld", "reach-v3", num_waypoints=1).to_dict()
    for kwargs, match in [
        ({"env_id": None}, "env_id: a generic task needs"),
        ({"env_id": "waypoint_rl/Waypoint-v0"}, "env_id: expected the arm's own id"),
        ({"robot": "tests.arm_env"}, "robot: expected the import path"),
    ]:
        with pytest.raises(ValueError, match=match):
            TaskSpec(
                "generic",
                "toy",
                num_waypoints=3,
                **{"env_id": TOY_ARM_ID, "robot": ROBOT_PATH, **kwargs},
            )
    with pytest.raises(ValueError, match="env_id: only a 'generic' task"):
        TaskSpec("metaworld", "reach-v3", num_waypoints=1, env_id=TOY_ARM_ID)
    with pytest.raises(ValueError, match=r"suite_env: expected one of \[.*'generic'\]"):
        TaskSpec("gym", "toy", num_waypoints=1)


@pytest.mark.parametrize("agent", ["ours", "sac-wp", "sac"])
def test_make_agent_trains_and_evaluates_on_a_generic_task(agent):
    from waypoint_rl.baselines import TaskSpec, make_agent

    spec = TaskSpec(
        "generic",
        "toy",
        num_waypoints=3,
        steps_per_waypoint=25,
        env_id=TOY_ARM_ID,
        robot=ROBOT_PATH,
        success_bonus=1.0,
    )
    overrides = {"n_members": 2, "hidden": [16]} if agent == "ours" else {}
    with make_agent(agent, spec, seed=0, overrides=overrides, budget=3) as a:
        a.train(3)
        result = a.evaluate(2, seed=1_000)
    # every agent runs whole episodes (ours executes the tail while a waypoint learns)
    assert [h["low_level_steps"] for h in a.history] == [75] * 3
    assert len(result["returns"]) == 2 and result["low_level_steps"] == 75


def test_the_low_level_view_of_a_generic_task_is_cut_to_the_episode_and_checks_the_limit():
    from waypoint_rl.baselines import TaskSpec, make_lowlevel_env

    spec = TaskSpec(
        "generic",
        "toy",
        num_waypoints=3,
        steps_per_waypoint=25,
        env_id=TOY_ARM_ID,
        robot=ROBOT_PATH,
    )
    env = make_lowlevel_env(spec, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,) and obs.dtype == np.float32  # the Dict, flattened
    for t in range(75):
        _, _, term, trunc, info = env.step(np.zeros(7))
        assert not term and trunc == (t == 74)
    assert info["success"] is False and "step_success" in info
    too_long = TaskSpec(
        "generic",
        "toy",
        num_waypoints=2,
        steps_per_waypoint=50,
        env_id=TOY_ARM_ID,
        robot=ROBOT_PATH,
    )
    with pytest.raises(ValueError, match="max_episode_steps=80"):
        make_lowlevel_env(too_long, seed=0)
