"""robosuite 1.5 (Panda, OSC_POSE delta control): a Gymnasium adapter, the robot interface and
the env maker behind the ``waypoint_rl/Robosuite-<Task>`` ids.

Facts used (robosuite 1.5.2, checked in its source): ``env.step`` returns the 4-tuple
``(obs, reward, done, info)``, ``done`` only at the horizon (stepping past it raises); the
observation is an ``OrderedDict`` of arrays (``robot0_eef_pos``, ``robot0_eef_quat`` in
x y z w order, the objects' ``<name>_pos``, and the concatenated ``object-state`` /
``robot0_proprio-state``). ``load_composite_controller_config(controller="BASIC",
robot="Panda")`` gives the arm an ``OSC_POSE`` controller with delta input in the base frame
(the Panda's base is not rotated, so base = world axes): one unit of action is 5 cm and
0.5 rad, the 7th action entry is the gripper (-1 opens, +1 closes). All randomness (object
placement, the arm's initial noise) comes from ``env.rng``, a ``numpy.random.Generator`` made
once from the ``seed`` kwarg and shared by reference with the placement samplers; robosuite's
own ``GymWrapper.reset(seed)`` seeds numpy's *global* RNG, which robosuite 1.5 no longer
reads. :class:`RobosuiteGymEnv` therefore reseeds ``env.rng`` in place on ``reset(seed=…)``.

Example:
    >>> import gymnasium as gym, waypoint_rl
    >>> env = gym.make("waypoint_rl/Robosuite-Lift", seed=0)
    >>> obs, info = env.reset(seed=0)          # info["context"]: the cube's xyz
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from waypoint_rl.robots.base import ObsPart, RobotInterface

#: The registered tasks: id suffix -> (robosuite env name, its fixed kwargs).
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "Lift": ("Lift", {}),
    "Stack": ("Stack", {}),
    "NutAssemblyRound": ("NutAssemblyRound", {}),
    "PickPlaceCan": ("PickPlaceCan", {}),
    "PickPlaceBread": ("PickPlaceBread", {}),
    "PickPlaceMilk": ("PickPlaceMilk", {}),
    "PickPlaceCereal": ("PickPlaceCereal", {}),
    "Door": ("Door", {"use_latch": True}),
    "DoorSimple": ("Door", {"use_latch": False}),
}

#: The context of each robosuite env: (anchor name, observation key) of the objects' positions
#: read at reset, in order (the paper's model inputs: Lift the cube, Stack both cubes, Door
#: the door and its handle). The first one is also anchor ``"object"``.
CONTEXT_KEYS: dict[str, tuple[tuple[str, str], ...]] = {
    "Lift": (("cube", "cube_pos"),),
    "Stack": (("cubeA", "cubeA_pos"), ("cubeB", "cubeB_pos")),
    "NutAssemblyRound": (("nut", "RoundNut_pos"),),
    "PickPlaceCan": (("can", "Can_pos"),),
    "PickPlaceBread": (("bread", "Bread_pos"),),
    "PickPlaceMilk": (("milk", "Milk_pos"),),
    "PickPlaceCereal": (("cereal", "Cereal_pos"),),
    "Door": (("handle", "handle_pos"), ("door", "door_pos")),
}

#: Waypoint position box (metres, world frame): the table in front of the Panda (table top
#: z = 0.8 in every task here; the arm's base stands at x = -0.56).
WORKSPACE_LOW = (-0.35, -0.45, 0.8)
WORKSPACE_HIGH = (0.35, 0.45, 1.3)
#: PickPlace's bins reach y = ±0.53.
PICKPLACE_WORKSPACE_LOW = (-0.15, -0.55, 0.8)
PICKPLACE_WORKSPACE_HIGH = (0.35, 0.55, 1.3)
#: Known bounds of any object position in the context (beyond the table's extent).
CONTEXT_LOW = (-1.0, -1.0, 0.0)
CONTEXT_HIGH = (1.0, 1.0, 2.0)
#: The least change (metres) of a finger joint over a segment that counts as the gripper
#: acting: a Panda finger travels about 2 cm between open and closed, and drifts by up to
#: 1 mm while the arm moves with the gripper action unchanged (measured on Lift).
GRIPPER_QPOS_CHANGE = 2e-3
#: Half-width (radians) of the rotation box around the hand's orientation at reset.
ROTATION_HALF_WIDTH = 1.0

#: Bound of every float observation entry (robosuite declares none; joint accelerations can
#: reach thousands, so not much tighter than this; finite so that checkers accept it).
OBS_BOUND = 1e9

#: The paper's set-up: Panda, 10 Hz control, shaped rewards, no arm initialisation noise.
PAPER_DEFAULTS: dict[str, Any] = {
    "robots": "Panda",
    "control_freq": 10,
    "reward_shaping": True,
    "reward_scale": 1.0,
    "initialization_noise": None,
    "hard_reset": False,  # a hard reset reloads the model: ~0.75 s instead of ~2 ms
    "has_renderer": False,
    "has_offscreen_renderer": False,
    "use_camera_obs": False,
}


def _import_robosuite() -> Any:
    from waypoint_rl._extras import require

    robosuite = require("robosuite", "robosuite", "the waypoint_rl/Robosuite-* envs")
    from robosuite.utils.log_utils import ROBOSUITE_DEFAULT_LOGGER

    # robosuite logs every controller config it loads at INFO and warns about unused macro
    # files; keep warnings and errors only.
    ROBOSUITE_DEFAULT_LOGGER.setLevel(max(ROBOSUITE_DEFAULT_LOGGER.level, logging.WARNING))
    return robosuite


def osc_pose_config(robot: str = "Panda") -> dict[str, Any]:
    """The composite controller config that gives ``robot``'s arm OSC_POSE with delta input
    (robosuite's ``BASIC`` composite), pruned to the arm (the BASIC file also configures
    torso/head/base/legs, which a Panda lacks and robosuite warns about)."""
    _import_robosuite()
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot=robot)
    parts = cfg.get("body_parts", {})
    arm = parts.get("right")
    if arm is None or arm.get("type") != "OSC_POSE" or arm.get("input_type") != "delta":
        raise RuntimeError(
            f"robosuite's BASIC controller for {robot} is not an OSC_POSE delta arm: {arm}"
        )
    cfg["body_parts"] = {"right": arm}
    return cfg


def _robosuite_env(env: Any) -> Any:
    """The raw robosuite env under a GymWrapper (or the env itself)."""
    from robosuite.environments.base import MujocoEnv

    inner = env
    while not isinstance(inner, MujocoEnv):
        if not hasattr(inner, "env"):
            raise TypeError(
                f"env: expected a robosuite env or robosuite's GymWrapper, got {type(env).__name__}"
            )
        inner = inner.env
    return inner


def _reseed(rs_env: Any, seed: int) -> None:
    """Reseed robosuite's ``env.rng`` in place: the placement samplers and the robots hold
    references to that same Generator, so replacing it would not reach them."""
    fresh = np.random.default_rng(int(seed))
    rs_env.rng.bit_generator.state = fresh.bit_generator.state


class RobosuiteGymEnv(gym.Env):
    """A robosuite env (raw, or robosuite's ``GymWrapper``) as a Gymnasium 1.x env.

    - ``step`` returns five values; robosuite's horizon end is ``truncated=True``,
      ``terminated`` is always False (robosuite tasks have no terminal states; robosuite's
      own ``GymWrapper`` reports the horizon as ``terminated``).
    - ``reset(seed=s)`` reproduces an episode (reseeds ``env.rng``, see the module docstring).
    - Observations: a raw env gives a ``Dict`` of every array observation robosuite returns,
      as float64 (integers as they come); a ``GymWrapper`` gives what it is configured to
      give (flat float64 ``Box`` of its ``keys`` by default) — its declared float32 space
      is corrected to the float64 robosuite returns.
    - ``info["success"]``: robosuite's ``_check_success()`` after each step.

    Example:
        >>> import robosuite
        >>> rs = robosuite.make("Lift", robots="Panda", has_renderer=False,
        ...                     has_offscreen_renderer=False, use_camera_obs=False)
        >>> env = RobosuiteGymEnv(rs)
        >>> obs, info = env.reset(seed=0)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, env: Any, task: str | None = None) -> None:
        _import_robosuite()
        self.rs_env = _robosuite_env(env)
        self._gym_wrapper = env if env is not self.rs_env else None
        self.task = task or type(self.rs_env).__name__
        if self._gym_wrapper is not None:
            obs, _ = self._gym_wrapper.reset()
        else:
            obs = self._filter(self.rs_env.reset())
        self.initial_obs = obs
        self.observation_space = self._space_of(obs)
        low, high = self.rs_env.action_spec
        self.action_space = gym.spaces.Box(
            np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)
        )
        self._done = True

    @staticmethod
    def _filter(obs: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """The array observations of a robosuite obs dict (scalars as shape (1,), floats as
        float64)."""
        out: dict[str, np.ndarray] = {}
        for k, v in obs.items():
            arr = np.asarray(v)
            if arr.dtype.kind not in "fiu":
                continue
            if arr.dtype.kind == "f":
                # robosuite returns some observables as float32 at reset and float64 later
                # (or the reverse): one dtype per key
                arr = arr.astype(np.float64, copy=False)
            out[k] = arr.reshape(1) if arr.ndim == 0 else arr
        return out

    @staticmethod
    def _space_of(obs: Any) -> gym.Space:
        def box(a: np.ndarray) -> gym.spaces.Box:
            a = np.asarray(a)
            if a.dtype.kind == "f":
                return gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=a.shape, dtype=a.dtype)
            info = np.iinfo(a.dtype)
            return gym.spaces.Box(info.min, info.max, shape=a.shape, dtype=a.dtype)

        if isinstance(obs, Mapping):
            return gym.spaces.Dict({k: box(v) for k, v in obs.items()})
        return box(np.asarray(obs))

    #: robosuite's collision meshes (geom group 0; its visual meshes are group 1): hidden in
    #: the frames of :class:`waypoint_rl.video.SceneRenderer`, as robosuite's own renderer
    #: hides them.
    collision_geomgroups: ClassVar[tuple[int, ...]] = (0,)

    @property
    def model(self) -> Any:
        """robosuite's MuJoCo model (``mujoco.MjModel``), the current one: a ``hard_reset``
        reloads it. :func:`waypoint_rl.record_rollouts` renders it offscreen (no
        ``has_offscreen_renderer`` needed)."""
        return self.rs_env.sim.model._model

    @property
    def data(self) -> Any:
        """robosuite's MuJoCo data (``mujoco.MjData``) of :attr:`model`."""
        return self.rs_env.sim.data._data

    @property
    def flat(self) -> bool:
        """Whether observations are a flat array (a flattening GymWrapper)."""
        return not isinstance(self.observation_space, gym.spaces.Dict)

    @property
    def gym_wrapper(self) -> Any:
        """The robosuite ``GymWrapper`` this adapter drives, or None for a raw env."""
        return self._gym_wrapper

    def obs_part(self, name: str) -> ObsPart:
        """Where robosuite observation ``name`` (e.g. ``"robot0_eef_pos"``) is in this env's
        observations: a key of the Dict, or its slice of the flat array (also when it sits
        inside a concatenated ``<modality>-state`` key)."""
        if not self.flat:
            if name not in self.observation_space.spaces:
                raise ValueError(
                    f"{self.task}: the observation has no key {name!r} "
                    f"(it has {sorted(self.observation_space.spaces)})"
                )
            return ObsPart(0, int(np.prod(self.observation_space[name].shape)), key=name)
        rs = self.rs_env
        raw = rs._get_observations(force_update=False)
        offset = 0
        for key in self._gym_wrapper.keys:
            if key not in raw:
                continue
            size = int(np.asarray(raw[key]).size)
            if key == name:
                return ObsPart(offset, offset + size)
            if key.endswith("-state"):
                modality, inner = key[: -len("-state")], offset
                for obs_name, observable in rs._observables.items():
                    if not (observable.is_enabled() and observable.is_active()):
                        continue
                    if observable.modality != modality:
                        continue
                    n = int(np.asarray(raw[obs_name]).size)
                    if obs_name == name:
                        return ObsPart(inner, inner + n)
                    inner += n
            offset += size
        raise ValueError(
            f"{self.task}: observation {name!r} is not part of the GymWrapper's keys "
            f"{self._gym_wrapper.keys}; add it (or its '<modality>-state') to keys="
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            _reseed(self.rs_env, seed)
        if self._gym_wrapper is not None:
            obs, info = self._gym_wrapper.reset(seed=seed)
            info = dict(info)
        else:
            obs, info = self._filter(self.rs_env.reset()), {}
        self._done = False
        info["success"] = False
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got {a.shape}")
        if self._gym_wrapper is not None:
            obs, reward, done, _, info = self._gym_wrapper.step(a)
        else:
            raw, reward, done, info = self.rs_env.step(a)
            obs = self._filter(raw)
        info = dict(info)
        info["success"] = bool(self.rs_env._check_success())
        self._done = bool(done)
        # robosuite's done is the horizon (it has no terminal states): a truncation.
        return obs, float(reward), False, bool(done), info

    def close(self) -> None:
        self.rs_env.close()
        super().close()


def _quat_xyzw_to_rotvec(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    s = np.linalg.norm(q[:3])
    if s < 1e-12:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(s, q[3])
    return q[:3] / s * angle


def _task_of(env: RobosuiteGymEnv) -> str:
    name = type(env.rs_env).__name__
    return "Door" if name == "Door" else name


def robosuite_robot(env: gym.Env, orientation: bool | None = None) -> RobotInterface:
    """The interface of a :class:`RobosuiteGymEnv` with an OSC_POSE delta arm.

    Waypoints ``[x, y, z, gripper]`` in the world frame (``WORKSPACE_LOW/HIGH``), plus a
    rotation vector (axis × angle, world frame) within ``±ROTATION_HALF_WIDTH`` rad of the
    hand's orientation at reset when ``orientation`` (default: True for Door, as in the
    paper); gripper > 0 closes. Tracking as in the paper: ``action = 10 * (target - eef)``,
    i.e. ``kp = 0.5`` of the error per step at 5 cm per unit (OSC clips to ±1). Context: the
    task's object positions (``CONTEXT_KEYS``), named as anchors. ``gripper_obs``: the
    fingers' joint positions (``robot0_gripper_qpos``), so that ``WaypointEnv`` warns when
    gripper commands leave them unchanged (a wrong ``gripper_action`` or
    ``gripper_open``/``gripper_close``); a ``GymWrapper`` built with ``keys`` that leave them
    out has no such check.
    """
    u = env.unwrapped
    if not isinstance(u, RobosuiteGymEnv):
        raise TypeError(
            f"env: expected a RobosuiteGymEnv (wrap a robosuite env with "
            f"waypoint_rl.robots.robosuite.RobosuiteGymEnv first), got {type(u).__name__}"
        )
    controller = u.rs_env.robots[0].part_controllers.get("right")
    name = getattr(controller, "name", type(controller).__name__)
    if name != "OSC_POSE" or getattr(controller, "input_type", None) != "delta":
        raise TypeError(
            f"robot: the robosuite interface drives an OSC_POSE arm with delta input, got "
            f"{name} ({getattr(controller, 'input_type', '?')} input); build the "
            "env with controller_configs=waypoint_rl.robots.robosuite.osc_pose_config()"
        )
    task = _task_of(u)
    if task not in CONTEXT_KEYS:
        objects: tuple[tuple[str, str], ...] = ()
    else:
        objects = CONTEXT_KEYS[task]
    if orientation is None:
        orientation = task == "Door"
    pickplace = task.startswith("PickPlace")
    low = list(PICKPLACE_WORKSPACE_LOW if pickplace else WORKSPACE_LOW)
    high = list(PICKPLACE_WORKSPACE_HIGH if pickplace else WORKSPACE_HIGH)
    ee_quat = u.obs_part("robot0_eef_quat")
    if orientation:
        r0 = _quat_xyzw_to_rotvec(ee_quat.read(u.initial_obs))
        low += list(r0 - ROTATION_HALF_WIDTH)
        high += list(r0 + ROTATION_HALF_WIDTH)
    low.append(-1.0)
    high.append(1.0)
    context = tuple(u.obs_part(key) for _, key in objects)
    anchors = {name: 3 * i for i, (name, _) in enumerate(objects)}
    if objects:
        anchors["object"] = 0
    out_max = np.asarray(controller.output_max, dtype=np.float64).reshape(-1)
    try:  # the fingers' joint positions: what the wrapper's gripper check watches
        gripper_obs = u.obs_part("robot0_gripper_qpos")
    except ValueError:  # a GymWrapper given keys without them: no check
        gripper_obs = None
    return RobotInterface(
        name=f"robosuite:{u.task}",
        ee_pos=u.obs_part("robot0_eef_pos"),
        ee_quat=ee_quat,
        quat_order="xyzw",
        orientation=bool(orientation),
        waypoint_low=tuple(low),
        waypoint_high=tuple(high),
        context=context,
        context_low=CONTEXT_LOW * len(objects),
        context_high=CONTEXT_HIGH * len(objects),
        pos_action=0,
        pos_scale=float(out_max[0]),
        rot_action=3,
        rot_scale=float(out_max[3]),
        gripper_action=6,
        gripper_open=-1.0,
        gripper_close=1.0,
        kp=0.5,
        kp_rot=0.5,
        success_key="success",
        anchors=anchors,
        gripper_obs=gripper_obs,
        gripper_obs_change=GRIPPER_QPOS_CHANGE,
    )


# ---------------------------------------------------------------- object placement


def _paper_placement(rs_env: Any, task: str) -> None:
    """Object placement as the authors set it (in their code), by narrowing robosuite's own
    samplers in place (they persist across resets; with ``hard_reset=True`` PickPlace rebuilds
    its sampler at every reset and falls back to robosuite's ranges). Rotations fixed at 0,
    but Door keeps robosuite's sampler. Not reproduced: Lift's fixed cube size (robosuite
    draws it in [0.020, 0.022] once per env), NutAssembly's moved pegs and the gripper's
    initial finger noise (they need model edits)."""
    from robosuite.utils.placement_samplers import (
        SequentialCompositeSampler,
        UniformRandomSampler,
    )

    sampler = rs_env.placement_initializer
    if task == "Lift":
        sampler.x_range, sampler.y_range, sampler.rotation = [-0.03, 0.03], [-0.03, 0.03], 0.0
    elif task == "Stack":
        rs_env.placement_initializer = _StackSampler(
            SequentialCompositeSampler,
            UniformRandomSampler,
            rs_env,
        )
    elif task == "NutAssemblyRound":
        s = sampler.samplers["RoundNutSampler"]
        s.x_range, s.y_range, s.rotation = [-0.115, -0.11], [-0.11, 0.11], 0.0
        # the square nut is cleared away after placement (single-object mode): keep it clear of
        # the round nut's range, or the placement check fails
        sq = sampler.samplers["SquareNutSampler"]
        sq.y_range, sq.rotation = [0.35, 0.35], 0.0
    elif task.startswith("PickPlace"):
        s = sampler.samplers["CollisionObjectSampler"]
        s.x_range = [0.5 * v for v in s.x_range]
        s.y_range = [0.5 * v for v in s.y_range]
        # half the bin keeps the objects inside it; the boundary check would shrink the
        # halved range by the object's radius (to nothing for the cereal box)
        s.ensure_object_boundary_in_range = False
        s.rotation = 0.0


def _StackSampler(composite: type, uniform: type, rs_env: Any) -> Any:  # noqa: N802
    """Stack's cubes on separate x ranges (cube A x ∈ [-0.08, -0.04], cube B x ∈ [0.02,
    0.08], both y ∈ ±0.08, rotation 0): a composite sampler that routes ``add_objects`` (what
    Stack calls on a hard reset) to the cube's own sub-sampler."""

    class _Routed(composite):  # type: ignore[misc, valid-type]
        def add_objects(self, mujoco_objects: Any) -> None:
            objs = mujoco_objects if isinstance(mujoco_objects, list | tuple) else [mujoco_objects]
            for obj in objs:
                self.add_objects_to_sampler(f"{obj.name}Sampler", obj)

    s = _Routed(name="ObjectSampler")
    for cube, x_range in ((rs_env.cubeA, [-0.08, -0.04]), (rs_env.cubeB, [0.02, 0.08])):
        s.append_sampler(
            uniform(
                name=f"{cube.name}Sampler",
                x_range=x_range,
                y_range=[-0.08, 0.08],
                rotation=0.0,
                ensure_object_boundary_in_range=False,
                ensure_valid_placement=True,
                reference_pos=rs_env.table_offset,
                z_offset=0.01,
                rng=rs_env.rng,
            )
        )
        s.add_objects_to_sampler(f"{cube.name}Sampler", cube)
    return s


# ---------------------------------------------------------------- maker


def make_env(
    task: str,
    *,
    seed: int | None = None,
    horizon: int | None = None,
    paper_placement: bool = True,
    gym_wrapper: bool | Sequence[str] = False,
    **env_kwargs: Any,
) -> RobosuiteGymEnv:
    """A robosuite task with the paper's set-up (``PAPER_DEFAULTS``, the OSC_POSE delta
    controller), adapted to Gymnasium. Any robosuite kwarg overrides the defaults.

    Args:
        task: a key of ``TASKS`` (``"Lift"``, ``"DoorSimple"``, …).
        seed: robosuite's make-time seed (the cube size, the first episode); None: random.
        horizon: robosuite's horizon in control steps (required: the episode length).
        paper_placement: narrow object placement to the authors' ranges
            (:func:`_paper_placement`); ignored when ``placement_initializer`` is given.
        gym_wrapper: build robosuite's ``GymWrapper`` (True, or its ``keys``) instead of
            adapting the raw Dict-observation env.
    """
    if task not in TASKS:
        import difflib

        close = difflib.get_close_matches(task, list(TASKS), n=3)
        hint = f"; did you mean {close}?" if close else ""
        raise ValueError(f"task: {task!r} is not a registered robosuite task{hint} ({list(TASKS)})")
    if horizon is None or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ValueError(f"horizon: expected a positive number of control steps, got {horizon!r}")
    robosuite = _import_robosuite()
    env_name, fixed = TASKS[task]
    for k in fixed:
        if k in env_kwargs and env_kwargs[k] != fixed[k]:
            raise ValueError(f"env_kwargs[{k!r}]: {task} fixes it to {fixed[k]!r}")
    kwargs = {**PAPER_DEFAULTS, **fixed, **env_kwargs}
    robot = kwargs["robots"]
    if "controller_configs" not in kwargs:
        kwargs["controller_configs"] = osc_pose_config(robot if isinstance(robot, str) else "Panda")
    custom_placement = "placement_initializer" in env_kwargs
    rs = robosuite.make(env_name, horizon=int(horizon), seed=seed, **kwargs)
    if paper_placement and not custom_placement:
        _paper_placement(rs, task)
    if gym_wrapper is not False:
        from robosuite.wrappers import GymWrapper

        keys = None if gym_wrapper is True else list(gym_wrapper)
        return RobosuiteGymEnv(GymWrapper(rs, keys=keys), task=task)
    return RobosuiteGymEnv(rs, task=task)


# ---------------------------------------------------------------- waypoint_rl ids


def waypoint_parts(
    task: str,
    config: Any,
    *,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    render_mode: str | None = None,
    robot: RobotInterface | None = None,
    reward: str | None = None,
    gym_wrapper: bool | Sequence[str] = False,
    orientation: bool | None = None,
    paper_placement: bool = True,
) -> tuple[gym.Env, RobotInterface]:
    """The env and robot interface behind ``waypoint_rl/Robosuite-<task>``.

    ``env_kwargs`` go to ``robosuite.make`` (over ``PAPER_DEFAULTS``); robosuite's
    ``horizon`` defaults to the episode's ``num_waypoints * steps_per_waypoint`` control
    steps of ``config`` (the paper: 2 × 50 = 100). ``reward="authors"`` applies the authors'
    reward changes (:mod:`waypoint_rl.robots.robosuite_rewards`; Stack, NutAssemblyRound and
    PickPlace*). ``gym_wrapper`` (True or its ``keys``) builds robosuite's flat-observation
    ``GymWrapper`` instead of the Dict-observation adapter; ``orientation`` adds rotation
    waypoints (default True for Door, DoorSimple).
    """
    if render_mode is not None:
        raise ValueError(
            f"render_mode: the waypoint_rl robosuite envs take none; record a rollout "
            f"offscreen with waypoint_rl.record_rollouts or record_strip, or open robosuite's "
            f"viewer with env_kwargs={{'has_renderer': True}}; got {render_mode!r}"
        )
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError(f"env_kwargs: expected a dict of robosuite kwargs, got {env_kwargs!r}")
    inner_kwargs = dict(env_kwargs or {})
    horizon = inner_kwargs.pop("horizon", None)
    if horizon is None:
        horizon = config.episode_steps
    env: gym.Env = make_env(
        task,
        seed=seed,
        horizon=horizon,
        paper_placement=paper_placement,
        gym_wrapper=gym_wrapper,
        **inner_kwargs,
    )
    if reward is not None:
        from waypoint_rl.robots.robosuite_rewards import reward_wrapper

        env = reward_wrapper(env, reward)
    if robot is None:
        robot = robosuite_robot(env, orientation=orientation)
    elif orientation is not None:
        raise ValueError("orientation: give it or a robot=, not both")
    return env, robot
