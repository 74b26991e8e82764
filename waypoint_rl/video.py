"""Rollouts you can watch: MP4 (and GIF) videos of a plan, with its waypoints in the scene.

:func:`record_rollouts` plays the greedy plan of an agent (``agent.plan(context,
explore=False)``, as ``waypoint-rl eval`` does) on seeded episodes of a
:class:`~waypoint_rl.WaypointEnv` over a MuJoCo env (Meta-World, Gymnasium's MuJoCo envs) and
renders a frame at reset and after every low-level step (every ``every``-th), offscreen. A
robosuite env (``waypoint_rl/Robosuite-<Task>``) renders the same way: its MuJoCo model is
drawn directly, so it needs no ``has_offscreen_renderer`` of its own. Each
waypoint target is a sphere in the scene (the one the arm is heading for in yellow, the others
in cyan); the episode, the waypoint, the return so far and whether the task has succeeded are
written on the frame. The last frame of each episode is held ``hold`` frames with the
episode's final return and success.

Headless rendering goes through MuJoCo's EGL or OSMesa back end: with ``MUJOCO_GL`` unset,
the first of the two whose library loads is chosen (Debian: ``libegl1`` or ``libosmesa6``).
Writing the MP4 needs imageio with its FFmpeg plugin (imageio-ffmpeg) and Pillow: the
``video`` extra (``pip install "waypoint_rl[video]"``).

Example:
    >>> import gymnasium as gym, waypoint_rl
    >>> from waypoint_rl import ThompsonEnsemble, record_rollouts, record_strip
    >>> agent = ThompsonEnsemble.load("runs/MetaWorld-push-v3-T2-seed0/agent.zip")
    >>> env = gym.make("waypoint_rl/MetaWorld-push-v3")
    >>> record_rollouts(agent, env, "push.mp4", episodes=3, gif=True)  # doctest: +SKIP
    >>> record_strip(agent, env, "push-strip.png")  # start, each waypoint reached  # doctest: +SKIP

:func:`record_strip` writes one episode as a frame strip PNG instead (start, each waypoint
reached, the end): ``waypoint-rl train`` leaves one in the run folder.
"""

from __future__ import annotations

import ctypes.util
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_rl._extras import require
from waypoint_rl.evaluation import check_count

#: The camera a Meta-World rollout is filmed from (it sees the table, the arm and the goal).
DEFAULT_CAMERA = "corner3"
#: The camera a robosuite rollout is filmed from (the table, the arm and the objects, from
#: in front).
ROBOSUITE_CAMERA = "frontview"
#: The default camera of a model: the first of these it has (else MuJoCo's free camera).
DEFAULT_CAMERAS = (DEFAULT_CAMERA, ROBOSUITE_CAMERA)
#: Colours (RGBA) of the waypoint markers: the current target, the others.
CURRENT_RGBA = (1.0, 0.85, 0.0, 1.0)
OTHER_RGBA = (0.0, 0.8, 1.0, 0.6)
#: Marker radii in metres.
CURRENT_RADIUS = 0.025
OTHER_RADIUS = 0.018


def ensure_gl_backend() -> str:
    """The MuJoCo OpenGL back end offscreen frames are rendered with: ``MUJOCO_GL`` if it is
    set, else the first of ``egl`` and ``osmesa`` whose library is installed (``MUJOCO_GL``
    is then set to it), else ``glfw`` where a display is set. ``RuntimeError`` when there is
    none."""
    backend = os.environ.get("MUJOCO_GL")
    if backend:
        return backend
    for name, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = name
            return name
    if os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "glfw"
        return "glfw"
    raise RuntimeError(
        "rendering needs an OpenGL back end for MuJoCo and none was found: install EGL "
        "(Debian: libegl1) or OSMesa (Debian: libosmesa6), or set MUJOCO_GL"
    )


def _mujoco_env(env: Any) -> Any:
    """The MuJoCo env at the bottom of ``env``'s wrapper chain (it has ``model`` and
    ``data``: Meta-World, Gymnasium's MuJoCo envs, the robosuite adapter
    :class:`~waypoint_rl.robots.robosuite.RobosuiteGymEnv`), or ``TypeError`` naming
    ``env``."""
    import mujoco

    base = getattr(env, "unwrapped", env)
    if isinstance(getattr(base, "model", None), mujoco.MjModel) and isinstance(
        getattr(base, "data", None), mujoco.MjData
    ):
        return base
    raise TypeError(
        "env: record_rollouts renders MuJoCo envs whose unwrapped env has `model` and `data` "
        f"(Meta-World, robosuite, Gymnasium's MuJoCo envs); {type(base).__name__} has none"
    )


class SceneRenderer:
    """Offscreen frames of a MuJoCo env from one of its cameras, with markers.

    ``SceneRenderer(env, camera=None, width=320, height=320, shadows=False)``: ``env`` is any
    env (or wrapper) whose unwrapped env has MuJoCo ``model`` and ``data``; ``camera`` a
    camera of its model (None: the first of :data:`DEFAULT_CAMERAS` the model has —
    Meta-World's ``corner3``, robosuite's ``frontview`` — else the free camera). A camera
    whose up axis points below the horizon (Meta-World's corner cameras) films upside down:
    its frames are turned 180 degrees. Shadows, reflections and the skybox are off unless
    ``shadows=True`` (a software renderer draws a frame several times faster without them).
    Geom groups the env lists in ``collision_geomgroups`` (robosuite: group 0, its collision
    meshes) are hidden. An env that reloads its model (robosuite's ``hard_reset=True``) is
    followed: the next frame renders the new model.

    Example:
        >>> renderer = SceneRenderer(env)
        >>> frame = renderer.render([(0.0, 0.7, 0.2)], current=0)   # (320, 320, 3) uint8
        >>> renderer.close()
    """

    def __init__(
        self,
        env: Any,
        camera: str | None = None,
        width: int = 320,
        height: int = 320,
        shadows: bool = False,
    ) -> None:
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 16 <= v <= 4096:
                raise ValueError(f"{name}: expected an integer in [16, 4096], got {v!r}")
            if v % 2:
                raise ValueError(f"{name}: expected an even number of pixels (MP4), got {v!r}")
        base = _mujoco_env(env)
        ensure_gl_backend()
        model = base.model
        names = [model.camera(i).name for i in range(model.ncam)]
        if camera is None:
            camera = next((c for c in DEFAULT_CAMERAS if c in names), None)
        elif camera not in names:
            raise ValueError(f"camera: expected one of the model's cameras {names}, got {camera!r}")
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self.shadows = bool(shadows)
        self._base = base
        self._renderer: Any = None
        self._viewer: Any = None
        self._open()

    def _open(self) -> None:
        """A renderer of the env's current model and data (the camera found by name)."""
        import mujoco
        from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

        model, data = self._base.model, self._base.data
        self.model, self.data = model, data
        self.camera_id = (
            -1
            if self.camera is None
            else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
        )
        # The offscreen buffer must hold the frame (models set a size of their own).
        vis = model.vis.global_
        vis.offwidth = max(vis.offwidth, self.width)
        vis.offheight = max(vis.offheight, self.height)
        self._renderer = MujocoRenderer(
            model, data, width=self.width, height=self.height, camera_id=self.camera_id
        )
        try:
            self._viewer = self._renderer._get_viewer("rgb_array")
        except Exception as e:
            self._renderer = None
            raise RuntimeError(
                f"rendering: MuJoCo could not open an offscreen OpenGL context with "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({e}); install EGL (Debian: "
                "libegl1) or OSMesa (Debian: libosmesa6), or set MUJOCO_GL"
            ) from e
        if not self.shadows:
            flags = self._viewer.scn.flags
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX"):
                flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        for group in getattr(self._base, "collision_geomgroups", ()):
            self._viewer.vopt.geomgroup[int(group)] = 0

    @property
    def upside_down(self) -> bool:
        """Whether the camera's up axis points below the horizon (frames are turned)."""
        if self.camera_id < 0:
            return False
        return bool(self.data.cam_xmat[self.camera_id].reshape(3, 3)[2, 1] < 0)

    def render(
        self, waypoints: Sequence[Sequence[float]] = (), current: int | None = None
    ) -> np.ndarray:
        """The frame of the current state, ``(height, width, 3)`` uint8, with a sphere at each
        of ``waypoints`` (world positions, metres) and ``waypoints[current]`` highlighted."""
        import mujoco

        if self._renderer is None:
            raise RuntimeError("render: the renderer is closed")
        if self._base.model is not self.model or self._base.data is not self.data:
            self.close()  # the env reloaded its model (robosuite's hard reset)
            self._open()
        # Another OpenGL context (a renderer freed since, robosuite's own) may be current.
        self._viewer.make_context_current()
        for i, p in enumerate(waypoints):
            now = i == current
            self._viewer.add_marker(
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                pos=np.asarray(p, dtype=np.float64)[:3],
                size=np.full(3, CURRENT_RADIUS if now else OTHER_RADIUS),
                rgba=np.array(CURRENT_RGBA if now else OTHER_RGBA, dtype=np.float32),
            )
        frame = self._renderer.render("rgb_array")
        if self.upside_down:
            frame = frame[::-1, ::-1]
        return np.ascontiguousarray(frame)

    def close(self) -> None:
        """Frees the OpenGL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = self._viewer = None


def annotate(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``frame`` with ``lines`` of text in its top-left corner, on a dark band."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    size = max(10, frame.shape[0] // 24)
    try:
        font: Any = ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(image, "RGBA")
    line_h = size + 3
    width = max(draw.textlength(t, font=font) for t in lines) if lines else 0
    draw.rectangle((0, 0, width + 8, line_h * len(lines) + 6), fill=(0, 0, 0, 150))
    for i, text in enumerate(lines):
        draw.text((4, 3 + i * line_h), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


def _planner(agent: Any) -> Callable[[np.ndarray], np.ndarray]:
    if hasattr(agent, "plan"):
        return lambda context: agent.plan(context, explore=False)
    if callable(agent):
        return agent
    raise TypeError(
        "agent: expected a ThompsonEnsemble (or anything with plan(context, explore=False)) or "
        f"a function context -> trajectory, got {type(agent).__name__}"
    )


def _waypoint_env(agent: Any, env: Any) -> Any:
    from waypoint_rl.envs import _find_views

    if env is None:
        env = getattr(agent, "env", None)
        if env is None:
            raise ValueError("env: the agent has no env; pass the env to record_rollouts")
    wenv, _ = _find_views(env)
    if wenv is None:
        raise TypeError(
            "env: expected a WaypointEnv or BanditEnv (e.g. gym.make('waypoint_rl/MetaWorld-"
            f"reach-v3')), possibly wrapped, got {env!r}"
        )
    return wenv


def _suffix_path(name: str, path: Any, suffix: str) -> Path:
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"{name}: expected a path ending in {suffix}, got {path!r}")
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise ValueError(f"{name}: expected a path ending in {suffix}, got {str(p)!r}")
    return p


def record_rollouts(
    agent: Any,
    env: Any,
    path: str | os.PathLike,
    *,
    episodes: int = 1,
    seed: int = 1_000_000,
    every: int = 1,
    fps: int = 30,
    hold: int = 15,
    camera: str | None = None,
    width: int = 320,
    height: int = 320,
    shadows: bool = False,
    gif: bool | str | os.PathLike = False,
    gif_width: int = 240,
    gif_every: int = 3,
    title: str | None = None,
) -> dict[str, Any]:
    """Writes an MP4 of ``agent``'s greedy plan on ``episodes`` seeded episodes of ``env``.

    ``agent``: a :class:`~waypoint_rl.ThompsonEnsemble` (its ``plan(context,
    explore=False)``, as ``waypoint-rl eval`` plays it), or a function ``context ->
    trajectory`` of normalised waypoints (a scripted plan). ``env``: a WaypointEnv or
    BanditEnv (possibly wrapped) over a MuJoCo env; None: the agent's env. Episode ``i`` is
    reset with seed ``seed + i`` (``waypoint-rl eval``'s seeds: the video shows its first
    episodes).

    Each episode gives a frame at reset, one after every ``every``-th low-level step and its
    last state held ``hold`` frames (at least one), so ``1 + low_level_steps // every + max(hold,
    1)`` frames; the MP4 plays at ``fps``. ``gif`` (True: ``path`` with ``.gif``; or a path)
    also writes a small GIF of every ``gif_every``-th frame, ``gif_width`` pixels wide.
    ``camera``, ``width``, ``height`` and ``shadows`` are :class:`SceneRenderer`'s.

    Returns ``{"path", "gif", "frames", "episodes": [{"seed", "return", "success",
    "low_level_steps", "waypoints"}, ...]}`` (``waypoints``: the targets in world
    coordinates). Needs the ``video`` extra (imageio, imageio-ffmpeg, Pillow).
    """
    path = _suffix_path("path", path, ".mp4")
    gif_path = None
    if gif is True:
        gif_path = path.with_suffix(".gif")
    elif gif is not False and gif is not None:
        gif_path = _suffix_path("gif", gif, ".gif")
    if check_count("episodes", episodes) < 1:
        raise ValueError(f"episodes: expected an integer >= 1, got {episodes!r}")
    seed = check_count("seed", seed)
    for name, v in (("every", every), ("fps", fps), ("gif_every", gif_every)):
        if check_count(name, v) < 1:
            raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")
    hold = check_count("hold", hold)
    if check_count("gif_width", gif_width) < 16:
        raise ValueError(f"gif_width: expected an integer >= 16, got {gif_width!r}")
    plan = _planner(agent)
    wenv = _waypoint_env(agent, env)
    imageio = require("imageio.v2", "video", "record_rollouts (writing the MP4)")
    require("imageio_ffmpeg", "video", "record_rollouts (writing the MP4)")
    require("PIL", "video", "record_rollouts (the text on its frames)")

    renderer = SceneRenderer(wenv, camera=camera, width=width, height=height, shadows=shadows)
    label = title or (wenv.spec.id if wenv.spec is not None else type(wenv.unwrapped).__name__)
    label = label.split("/")[-1]
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio.get_writer(
        str(path),
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=2,
        quality=7,
    )
    gif_frames: list[Any] = []
    frames = 0
    results: list[dict[str, Any]] = []
    key = wenv.robot.success_key
    state: dict[str, Any] = {}

    def emit(frame: np.ndarray) -> None:
        nonlocal frames
        writer.append_data(frame)
        if gif_path is not None and frames % gif_every == 0:
            gif_frames.append(_small(frame, gif_width))
        frames += 1

    def shoot(lines: list[str]) -> np.ndarray:
        return annotate(renderer.render(state["targets"], state["current"]), lines)

    def live_lines() -> list[str]:
        n = len(state["targets"])
        return [
            f"{label}  episode {state['episode'] + 1}/{episodes}  seed {state['seed']}",
            f"waypoint {min(state['current'] + 1, n)}/{n}  step {state['steps']}",
            f"return {state['ret'] + state['segment']:.1f}  "
            f"success {'yes' if state['success'] else 'no'}",
        ]

    def on_step(obs: Any, reward: Any, terminated: Any, truncated: Any, info: Any) -> None:
        state["steps"] += 1
        state["segment"] += float(reward)
        if key is not None and isinstance(info, dict) and info.get(key):
            state["success"] = True
        if state["steps"] % every == 0:
            emit(shoot(live_lines()))

    try:
        wenv.step_hook = on_step
        for i in range(episodes):
            s = seed + i
            obs, info = wenv.reset(seed=s)
            context = np.asarray(info["context"], dtype=np.float64)
            trajectory = np.asarray(plan(context), dtype=np.float64)
            if trajectory.ndim == 1:
                trajectory = trajectory[None]
            targets = [
                _target(wenv, obs, trajectory[j], j)
                for j in range(min(len(trajectory), wenv.num_waypoints))
            ]
            state.update(
                episode=i, seed=s, targets=targets, current=0, steps=0, ret=0.0, segment=0.0,
                success=False,
            )  # fmt: skip
            emit(shoot(live_lines()))
            ret, success = 0.0, False
            for j in range(len(targets)):
                state["current"], state["segment"] = j, 0.0
                _, r, term, trunc, info = wenv.step(trajectory[j].astype(np.float32))
                ret += r
                state["ret"], state["segment"] = ret, 0.0
                success = bool(info["success"])
                if term or trunc:
                    break
            state["current"] = None
            end = shoot(
                [
                    f"{label}  episode {i + 1}/{episodes}  seed {s}",
                    f"done: {wenv.low_level_steps} steps, {len(targets)} waypoints",
                    f"return {ret:.1f}  success {'YES' if success else 'no'}",
                ]
            )
            for _ in range(max(hold, 1)):
                emit(end)
            results.append(
                {
                    "seed": s,
                    "return": float(ret),
                    "success": success,
                    "low_level_steps": int(wenv.low_level_steps),
                    "waypoints": [t.tolist() for t in targets],
                }
            )
    finally:
        wenv.step_hook = None
        writer.close()
        renderer.close()
    if gif_path is not None:
        gif_path.parent.mkdir(parents=True, exist_ok=True)
        first, *rest = gif_frames
        first.save(
            gif_path,
            save_all=True,
            append_images=rest,
            duration=round(1000 * gif_every / fps),
            loop=0,
            optimize=True,
        )
    return {
        "path": str(path),
        "gif": None if gif_path is None else str(gif_path),
        "frames": frames,
        "episodes": results,
    }


def record_strip(
    agent: Any,
    env: Any,
    path: str | os.PathLike,
    *,
    seed: int = 1_000_000,
    camera: str | None = None,
    width: int = 240,
    height: int = 240,
    shadows: bool = False,
) -> dict[str, Any]:
    """Writes a frame strip PNG of ``agent``'s greedy plan on the episode seeded ``seed``:
    the state at reset, then the state as each waypoint's segment ends (the last one is the
    episode's end), side by side, each with the waypoint markers and a caption; the last
    says the episode's return and success. ``agent`` and ``env`` as for
    :func:`record_rollouts`; needs Pillow (the ``video`` extra). Returns ``{"path",
    "panels", "seed", "return", "success"}``."""
    path = _suffix_path("path", path, ".png")
    seed = check_count("seed", seed)
    plan = _planner(agent)
    wenv = _waypoint_env(agent, env)
    pil = require("PIL.Image", "video", "record_strip (the frame strip PNG)")
    renderer = SceneRenderer(wenv, camera=camera, width=width, height=height, shadows=shadows)
    try:
        obs, info = wenv.reset(seed=seed)
        context = np.asarray(info["context"], dtype=np.float64)
        trajectory = np.asarray(plan(context), dtype=np.float64)
        if trajectory.ndim == 1:
            trajectory = trajectory[None]
        n = min(len(trajectory), wenv.num_waypoints)
        targets = [_target(wenv, obs, trajectory[j], j) for j in range(n)]
        panels = [annotate(renderer.render(targets, 0), [f"start (seed {seed})"])]
        ret, success = 0.0, False
        for j in range(n):
            _, r, term, trunc, info = wenv.step(trajectory[j].astype(np.float32))
            ret += r
            success = bool(info["success"])
            last = j == n - 1 or term or trunc
            lines = [f"waypoint {j + 1}/{n} reached" if not last else f"end: waypoint {j + 1}/{n}"]
            if last:
                lines.append(f"return {ret:.1f}  success {'YES' if success else 'no'}")
            panels.append(annotate(renderer.render(targets, None if last else j + 1), lines))
            if term or trunc:
                break
    finally:
        renderer.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    strip = np.concatenate(panels, axis=1)
    tmp = path.with_name(path.name + ".tmp.png")
    pil.fromarray(strip).save(tmp)
    tmp.replace(path)
    return {
        "path": str(path),
        "panels": len(panels),
        "seed": seed,
        "return": float(ret),
        "success": success,
    }


def _target(wenv: Any, reset_obs: Any, action: np.ndarray, index: int) -> np.ndarray:
    """World position of waypoint ``index`` of a normalised ``action`` (a waypoint relative
    to the start is offset from the end effector at reset)."""
    p = np.asarray(wenv.to_waypoint(action, index=index), dtype=np.float64)[:3]
    if wenv.robot.relative_to_start:
        p = p + wenv.robot.ee_pos.read(reset_obs)
    return p


def _small(frame: np.ndarray, width: int) -> Any:
    from PIL import Image

    image = Image.fromarray(frame)
    if image.width > width:
        image = image.resize((width, round(image.height * width / image.width)), Image.LANCZOS)
    # A small palette without dithering keeps the GIF small (the scene has few colours).
    return image.quantize(colors=64, dither=Image.Dither.NONE)
