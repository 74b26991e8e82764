"""Rollouts you can watch: record_rollouts and `waypoint-rl eval RUN --video`, on real
Meta-World scenes rendered offscreen (EGL or OSMesa; skipped only where neither loads)."""

import math
import sys

import gymnasium as gym
import numpy as np
import pytest

import waypoint_rl
from waypoint_rl import record_rollouts, record_strip
from waypoint_rl._extras import MissingExtraError
from waypoint_rl.cli import main
from waypoint_rl.robots.metaworld import make_env
from waypoint_rl.video import SceneRenderer

#: Short reach-v3 episodes: two waypoints of 10 low-level steps each.
SHORT = {"num_waypoints": 2, "steps_per_waypoint": 10, "open_steps": 2, "grip_steps": 2}
#: A scripted plan in normalised waypoints: up above the centre, then down to one side.
PLAN = np.array([[0.0, 0.0, 0.6, -1.0], [0.5, -0.4, -0.5, 1.0]])


def scripted(context):
    return PLAN


@pytest.fixture(scope="module")
def gl():
    """Skips the module's rendering tests where no OpenGL back end can be loaded."""
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    env.reset(seed=0)
    try:
        SceneRenderer(env, width=32, height=32).close()
    except RuntimeError as e:
        pytest.skip(f"no OpenGL back end for MuJoCo loads here: {e}")
    finally:
        env.close()


def waypoint_of(env):
    while not isinstance(env, waypoint_rl.WaypointEnv):
        env = env.env
    return env


def replay(env, seeds):
    """The returns and successes of the scripted plan without any recording."""
    wenv = waypoint_of(env)
    out = []
    for s in seeds:
        wenv.reset(seed=s)
        ret = 0.0
        for a in PLAN:
            _, r, term, trunc, info = wenv.step(a.astype(np.float32))
            ret += r
            if term or trunc:
                break
        out.append((ret, bool(info["success"]), wenv.low_level_steps))
    return out


def test_a_scripted_reach_video_has_every_frame_and_the_arm_moves(gl, tmp_path):
    import imageio.v2 as imageio
    from PIL import Image

    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    path = tmp_path / "reach.mp4"
    out = record_rollouts(
        scripted, env, path, episodes=2, seed=7, hold=3, width=96, height=96, gif=True
    )
    assert [e["seed"] for e in out["episodes"]] == [7, 8]
    assert [e["low_level_steps"] for e in out["episodes"]] == [20, 20]
    # A frame at reset, one per low-level step, the last state held 3 frames.
    assert out["frames"] == 2 * (1 + 20 + 3)
    reader = imageio.get_reader(path)
    frames = [np.asarray(f) for f in reader]
    reader.close()
    assert len(frames) == out["frames"]
    assert frames[0].shape == (96, 96, 3)
    assert min(float(f.std()) for f in frames) > 10  # a scene, not a blank frame
    # The arm moves: the frame after the first waypoint differs from the one at reset
    # (beyond the text band at the top).
    moved = np.abs(frames[11][30:].astype(int) - frames[0][30:].astype(int)).sum(axis=2)
    assert (moved > 60).mean() > 0.002
    # Recording does not change the rollout: the same returns as a plain replay.
    plain = replay(env, [7, 8])
    assert [(e["return"], e["success"], e["low_level_steps"]) for e in out["episodes"]] == [
        pytest.approx(p) for p in plain
    ]
    gif = Image.open(out["gif"])
    assert out["gif"] == str(tmp_path / "reach.gif") and gif.n_frames == -(-out["frames"] // 3)
    # Both waypoints are reported in world coordinates, inside the waypoint box.
    wenv = waypoint_of(env)
    for w in out["episodes"][0]["waypoints"]:
        assert np.all(np.asarray(w) >= wenv.waypoint_low[:3] - 1e-9)
        assert np.all(np.asarray(w) <= wenv.waypoint_high[:3] + 1e-9)
    env.close()


def test_a_frame_strip_shows_the_start_and_each_waypoint_reached(gl, tmp_path):
    from PIL import Image

    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    out = record_strip(scripted, env, tmp_path / "strip.png", seed=7, width=96, height=96)
    assert out["panels"] == 3 and out["seed"] == 7
    strip = np.asarray(Image.open(tmp_path / "strip.png").convert("RGB")).astype(int)
    assert strip.shape == (96, 3 * 96, 3)
    panels = [strip[30:, i * 96 : (i + 1) * 96] for i in range(3)]  # below the captions
    for a, b in ((0, 1), (1, 2)):
        assert (np.abs(panels[a] - panels[b]).sum(axis=2) > 60).mean() > 0.002, (a, b)
    assert (out["return"], out["success"]) == pytest.approx(replay(env, [7])[0][:2])
    with pytest.raises(ValueError, match=r"path: expected a path ending in \.png"):
        record_strip(scripted, env, tmp_path / "strip.jpg")
    env.close()


def projected_pixel(env, camera, point, width, height):
    """Where ``point`` (world) lands in a ``width`` x ``height`` frame of ``camera``: the
    pinhole model of the camera's pose and vertical field of view (MuJoCo cameras look along
    their -z axis, y up); a camera whose up axis points down films turned by 180 degrees."""
    import mujoco

    model, data = env.unwrapped.model, env.unwrapped.data
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    rot = data.cam_xmat[cid].reshape(3, 3)
    x, y, z = rot.T @ (np.asarray(point) - data.cam_xpos[cid])
    f = (height / 2) / math.tan(math.radians(model.cam_fovy[cid]) / 2)
    col, row = width / 2 + f * x / -z, height / 2 - f * y / -z
    if rot[2, 1] < 0:
        col, row = width - col, height - row
    return col, row


def test_the_marker_appears_where_the_waypoint_projects(gl):
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    env.reset(seed=3)
    wenv = waypoint_of(env)
    point = wenv.to_waypoint(np.array([0.4, -0.3, 0.2, 0.0]))[:3]
    w = h = 160
    renderer = SceneRenderer(env, camera="corner3", width=w, height=h)
    plain = renderer.render().astype(int)
    current = renderer.render([point], current=0).astype(int)
    other = renderer.render([point], current=None).astype(int)
    renderer.close()
    col, row = projected_pixel(env, "corner3", point, w, h)
    assert 10 < col < w - 10 and 10 < row < h - 10, (col, row)  # in view
    changed = np.abs(current - plain).sum(axis=2) > 60
    rows, cols = np.nonzero(changed)
    assert 0 < len(rows) < 0.05 * w * h  # a small sphere, nothing else changed
    assert abs(cols.mean() + 0.5 - col) < 2.5 and abs(rows.mean() + 0.5 - row) < 2.5
    r, c = int(row), int(col)
    assert changed[r - 1 : r + 2, c - 1 : c + 2].all()
    # The current waypoint is yellow, the others cyan.
    y, cy = current[r, c], other[r, c]
    assert y[0] > y[2] + 60 and y[1] > y[2] + 40, y
    assert cy[2] > cy[0] + 40, cy
    env.close()


def test_bad_arguments_are_refused_naming_them(tmp_path):
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    mp4 = tmp_path / "v.mp4"
    with pytest.raises(ValueError, match="episodes: expected an integer >= 1"):
        record_rollouts(scripted, env, mp4, episodes=0)
    with pytest.raises(ValueError, match="episodes: expected a non-negative integer"):
        record_rollouts(scripted, env, mp4, episodes=1.5)
    with pytest.raises(ValueError, match=r"path: expected a path ending in \.mp4"):
        record_rollouts(scripted, env, tmp_path / "v.avi")
    with pytest.raises(ValueError, match=r"gif: expected a path ending in \.gif"):
        record_rollouts(scripted, env, mp4, gif=tmp_path / "v.png")
    with pytest.raises(ValueError, match="seed: expected a non-negative integer"):
        record_rollouts(scripted, env, mp4, seed=-1)
    with pytest.raises(ValueError, match="every: expected an integer >= 1"):
        record_rollouts(scripted, env, mp4, every=0)
    with pytest.raises(TypeError, match="agent: expected a ThompsonEnsemble"):
        record_rollouts(42, env, mp4)
    raw = make_env("reach-v3", seed=0)
    with pytest.raises(TypeError, match="env: expected a WaypointEnv or BanditEnv"):
        record_rollouts(scripted, raw, mp4)
    with pytest.raises(ValueError, match=r"camera: expected one of the model's cameras \["):
        SceneRenderer(env, camera="nope")
    with pytest.raises(ValueError, match="width: expected an even number"):
        SceneRenderer(env, width=97)
    assert not mp4.exists()
    env.close()


def test_a_missing_video_extra_names_it(tmp_path, monkeypatch):
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(MissingExtraError, match=r"waypoint_rl\[video\]") as e:
        record_rollouts(scripted, env, tmp_path / "v.mp4")
    assert e.value.extra == "video" and isinstance(e.value, ImportError)
    env.close()


def test_the_step_hook_sees_every_low_level_step():
    env = gym.make("waypoint_rl/MetaWorld-reach-v3", **SHORT)
    wenv = waypoint_of(env)
    assert isinstance(wenv, waypoint_rl.WaypointEnv) and wenv.step_hook is None
    seen = []
    wenv.step_hook = lambda obs, reward, term, trunc, info: seen.append((float(reward), info))
    env.reset(seed=0)
    _, r, *_ = env.step(PLAN[0].astype(np.float32))
    assert len(seen) == 10 and all("success" in info for _, info in seen)
    assert sum(x for x, _ in seen) == pytest.approx(r)  # the segment's low-level rewards
    wenv.step_hook = None
    env.step(PLAN[1].astype(np.float32))
    assert len(seen) == 10
    env.close()


def test_eval_video_writes_the_rollouts_into_the_run_folder(gl, tmp_path, capsys):
    import imageio.v2 as imageio

    train = ["train", "--env", "reach-v3", "--episodes", "3", "--eval-episodes", "0"]
    train += ["--no-progress", "--runs-dir", str(tmp_path), "--run-name", "r"]
    train += ["--set", "n_members=2", "--steps-per-waypoint", "10"]
    train += ["--open-steps", "2", "--grip-steps", "2"]
    assert main(train) == 0
    run = tmp_path / "r"
    capsys.readouterr()
    assert main(["eval", str(run), "--video", "--episodes", "2", "--seed", "5"]) == 0
    printed = capsys.readouterr().out
    assert "seed 5:" in printed and "seed 6:" in printed and "rollouts.mp4" in printed
    reader = imageio.get_reader(run / "rollouts.mp4")
    n = sum(1 for _ in reader)
    reader.close()
    # reach-v3's preset: one waypoint of 10 steps; a frame at reset, the end held 15 frames.
    assert n == 2 * (1 + 10 + 15)
    assert (run / "rollouts.gif").stat().st_size > 0
    # train left the frame strip: start and reach-v3's one waypoint, 240 x 240 each.
    from PIL import Image

    assert Image.open(run / "frame_strip.png").size == (2 * 240, 240)
    with pytest.raises(SystemExit) as exc:
        main(["eval", str(run), "--video", "--episodes", "0"])
    assert exc.value.code == 2 and "--episodes" in capsys.readouterr().err


def test_an_agents_video_plays_the_episodes_eval_plays(gl, tmp_path):
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.cli import evaluate

    env = gym.make("waypoint_rl/MetaWorldBandit-reach-v3", **{**SHORT, "num_waypoints": 1})
    agent = ThompsonEnsemble(env, seed=0, n_members=2)
    agent.learn(total_episodes=3)
    out = record_rollouts(agent, None, tmp_path / "a.mp4", episodes=2, seed=11, width=64, height=64)
    assert out["frames"] == 2 * (1 + 10 + 15)
    result = evaluate(agent, 2, seed=11)
    returns = [e["return"] for e in out["episodes"]]
    assert np.mean(returns) == pytest.approx(result["mean_return"])
    assert [e["success"] for e in out["episodes"]].count(True) / 2 == result["success_rate"]
    env.close()


# ---------------------------------------------------------------------------- robosuite
#: Short Lift episodes: two waypoints of 10 control steps each.
LIFT = {"num_waypoints": 2, "steps_per_waypoint": 10, "open_steps": 2, "grip_steps": 2}
#: A scripted Lift plan: above the table's centre, then down to one side, gripper closing.
LIFT_PLAN = np.array([[0.0, 0.0, 0.2, -1.0], [0.3, 0.4, -0.6, 1.0]])


def lift(**env_kwargs):
    pytest.importorskip("robosuite")
    return gym.make("waypoint_rl/Robosuite-Lift", seed=0, env_kwargs=env_kwargs, **LIFT)


def test_a_scripted_robosuite_lift_video_and_strip_render_headless(gl, tmp_path):
    import imageio.v2 as imageio
    from PIL import Image

    env = lift()  # the benchmark's set-up: robosuite builds no renderer of its own
    assert env.unwrapped.rs_env.has_offscreen_renderer is False
    out = record_rollouts(
        lambda context: LIFT_PLAN, env, tmp_path / "lift.mp4", seed=3, hold=2, width=64, height=64
    )
    (episode,) = out["episodes"]
    assert episode["low_level_steps"] == 20 and out["frames"] == 1 + 20 + 2
    reader = imageio.get_reader(tmp_path / "lift.mp4")
    frames = [np.asarray(f) for f in reader]
    reader.close()
    assert len(frames) == out["frames"] and frames[0].shape == (64, 64, 3)
    assert min(float(f.std()) for f in frames) > 10  # a scene, not a blank frame
    moved = np.abs(frames[-1][20:].astype(int) - frames[0][20:].astype(int)).sum(axis=2)
    assert (moved > 60).mean() > 0.002  # the arm moved between the start and the end
    # The same episode as a strip: start, waypoint 1, the end; its return is the video's.
    strip = record_strip(
        lambda c: LIFT_PLAN, env, tmp_path / "lift.png", seed=3, width=64, height=64
    )
    assert strip["panels"] == 3 and strip["return"] == pytest.approx(episode["return"])
    assert Image.open(tmp_path / "lift.png").size == (3 * 64, 64)
    env.close()


def test_robosuite_markers_appear_where_robosuites_camera_projects_them(gl):
    from robosuite.utils.camera_utils import (
        get_camera_transform_matrix,
        project_points_from_world_to_camera,
    )

    # With robosuite's own offscreen renderer too (its OpenGL context beside ours).
    env = lift(has_offscreen_renderer=True, use_camera_obs=False)
    env.reset(seed=3)
    wenv = waypoint_of(env)
    point = wenv.to_waypoint(np.array([0.3, -0.4, -0.3, 0.0]))[:3]
    w = h = 160
    renderer = SceneRenderer(env, width=w, height=h)
    assert renderer.camera == "frontview"  # robosuite's default
    plain = renderer.render().astype(int)
    current = renderer.render([point], current=0).astype(int)
    renderer.close()
    sim = env.unwrapped.rs_env.sim
    matrix = get_camera_transform_matrix(sim, "frontview", h, w)
    ((row, col),) = project_points_from_world_to_camera(point[None], matrix, h, w)
    assert 10 < col < w - 10 and 10 < row < h - 10, (row, col)  # in view
    changed = np.abs(current - plain).sum(axis=2) > 60
    rows, cols = np.nonzero(changed)
    assert 0 < len(rows) < 0.05 * w * h  # a small sphere, nothing else changed
    assert abs(rows.mean() - row) < 2.5 and abs(cols.mean() - col) < 2.5
    y = current[int(row), int(col)]
    assert y[0] > y[2] + 60 and y[1] > y[2] + 40, y  # the current waypoint: yellow
    env.close()


def test_a_robosuite_hard_reset_is_followed_by_the_renderer(gl):
    env = lift(hard_reset=True)  # every reset loads a new MuJoCo model
    env.reset(seed=1)
    renderer = SceneRenderer(env, width=32, height=32)
    first = renderer.model
    env.reset(seed=2)
    assert env.unwrapped.model is not first
    frame = renderer.render()
    assert renderer.model is env.unwrapped.model and float(frame.std()) > 10
    renderer.close()
    env.close()
