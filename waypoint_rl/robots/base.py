"""The robot interface: how to read and drive an arm, the only thing the wrapper knows of it.

A :class:`RobotInterface` says where the end effector is in the observation, how the action
vector moves the arm, which box the waypoints live in, which observation parts form the
bandit context, and which ``info`` key reports success. The controller and the rollout loop
(Rust) read nothing else. One module per suite in ``waypoint_rl/robots/`` builds one; for an
env we have never seen, fill one in with :func:`waypoint_rl.robots.generic_robot`.

Waypoint vector, in workspace units: ``[x, y, z]``, then a rotation vector ``[rx, ry, rz]``
(axis × angle, radians) when ``orientation=True``, then a gripper command (> 0 closes,
≤ 0 opens) when the arm has a gripper action. With ``relative_to_start=True`` position and
rotation are offsets from the end-effector pose at reset.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class ObsPart:
    """A slice of an observation: ``obs[start:stop]``, or ``obs[key][start:stop]`` for a
    Dict observation.

    Example:
        >>> ObsPart(0, 3)                     # flat Box observation, entries 0, 1, 2
        >>> ObsPart(0, 3, key="robot0_eef_pos")
    """

    start: int
    stop: int
    key: str | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.start, int) and isinstance(self.stop, int)):
            raise TypeError(
                f"ObsPart: start and stop must be ints, got {self.start!r}, {self.stop!r}"
            )
        if self.start < 0 or self.stop <= self.start:
            raise ValueError(f"ObsPart: expected 0 <= start < stop, got {self.start}:{self.stop}")

    @property
    def size(self) -> int:
        return self.stop - self.start

    def read(self, obs: Any, name: str = "observation") -> np.ndarray:
        """This part of ``obs`` as a float64 array: ``np.asarray(obs[key],
        dtype=np.float64).reshape(-1)[start:stop]`` (``obs`` itself when ``key`` is None),
        copied. A missing key and a slice past the end raise ValueError naming ``name``. It is
        the engine's reader, the one the controller reads the end-effector pose with."""
        from waypoint_rl._core import read_obs_part

        return read_obs_part(obs, self.start, self.stop, self.key, name)

    def space_bounds(self, space: gym.Space) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of this part in an observation space."""
        if self.key is not None:
            if not isinstance(space, gym.spaces.Dict) or self.key not in space.spaces:
                raise ValueError(f"the observation space has no key {self.key!r}")
            space = space.spaces[self.key]
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"expected a Box space for {self}, got {space}")
        low, high = space.low.reshape(-1), space.high.reshape(-1)
        if self.stop > low.size:
            raise ValueError(f"slice {self.start}:{self.stop} is out of range for {space}")
        return (
            low[self.start : self.stop].astype(np.float64),
            high[self.start : self.stop].astype(np.float64),
        )


def _tuple(name: str, values: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class RobotInterface:
    """How to read and drive one arm (see the module docstring for the waypoint vector).

    Attributes:
        name: a label for messages and reports.
        ee_pos: where the end-effector position (3) is in the observation.
        waypoint_low, waypoint_high: the waypoint box, one bound per waypoint entry.
        context: the observation parts, read at reset, that form the bandit context.
        context_low, context_high: known bounds of the context (the learner normalises it
            by them); None (both): the observation space's bounds of the context parts, which
            must then be finite (``WaypointEnv`` reads them and says so otherwise).
        pos_action: first of the three action dimensions that move the hand.
        pos_scale: metres of hand motion per unit of a delta position action.
        rot_action: first of the three rotation action dimensions (axis-angle), if any.
        rot_scale: radians per unit of a delta rotation action.
        gripper_action: the gripper's action dimension, if any.
        gripper_open, gripper_close: the gripper action values that open and close it.
        absolute: the position/rotation actions are absolute targets, not deltas.
        ee_quat: where the end-effector quaternion (4) is, needed for orientation waypoints.
        quat_order: ``"wxyz"`` or ``"xyzw"`` (robosuite).
        orientation: waypoints carry a rotation vector.
        relative_to_start: waypoints are offsets from the end-effector pose at reset.
        kp, kp_rot: the proportional gains this arm tracks best with (fraction of the error
            commanded per step); ``WaypointEnv(kp=…)`` overrides them.
        track_while_gripping: keep tracking the waypoint while the gripper acts, instead of
            a zero-motion action (needed by mocap-driven arms, whose mocap runs ahead).
        success_key: the ``info`` key whose truthy value means success (None: never).
        seed_fn: how to seed the inner env (``fn(env, seed)``) when it ignores
            ``reset(seed=…)``; None means ``env.reset(seed=…)`` is enough.
        observation_space_fn: a corrected observation space (``fn(env) -> Space``) when the
            inner env declares a wrong one.
        anchors: named positions in the context (name -> index of the first of its three
            entries), the frames a waypoint's position may be given in
            (``WaypointEnv(anchors=…)``), e.g. ``{"object": 0, "goal": 6}``.
        gripper_obs: where the gripper's state (its opening, its fingers) is in the
            observation, if anywhere; with it ``WaypointEnv`` warns once when gripper
            commands that switch between open and closed leave it unchanged (a wrong
            ``gripper_action`` or a blocked gripper). None: not checked.
        gripper_obs_change: the least change of ``gripper_obs`` (its largest entry, over
            the segment of a switching command) that counts as the gripper acting; above
            the drift of a still gripper (robosuite's fingers drift by up to a millimetre
            while the arm moves).
    """

    name: str
    ee_pos: ObsPart
    waypoint_low: tuple[float, ...]
    waypoint_high: tuple[float, ...]
    context: tuple[ObsPart, ...]
    context_low: tuple[float, ...] | None = None
    context_high: tuple[float, ...] | None = None
    pos_action: int = 0
    pos_scale: float = 1.0
    rot_action: int | None = None
    rot_scale: float = 1.0
    gripper_action: int | None = None
    gripper_open: float = -1.0
    gripper_close: float = 1.0
    absolute: bool = False
    ee_quat: ObsPart | None = None
    quat_order: str = "wxyz"
    orientation: bool = False
    relative_to_start: bool = False
    kp: float = 1.0
    kp_rot: float = 1.0
    track_while_gripping: bool = False
    success_key: str | None = "success"
    seed_fn: Callable[[gym.Env, int], None] | None = field(default=None, compare=False)
    observation_space_fn: Callable[[gym.Env], gym.Space] | None = field(default=None, compare=False)
    anchors: dict[str, int] = field(default_factory=dict)
    gripper_obs: ObsPart | None = None
    gripper_obs_change: float = 1e-6

    def __post_init__(self) -> None:
        object.__setattr__(self, "context", tuple(self.context))
        if not self.context:
            for name in ("context_low", "context_high"):
                if getattr(self, name) is None:
                    object.__setattr__(self, name, ())
        if (self.context_low is None) != (self.context_high is None):
            raise ValueError(
                "context_low/context_high: give both (the context box) or neither (the "
                "observation space's bounds)"
            )
        names = ["waypoint_low", "waypoint_high"]
        if self.context_low is not None:
            names += ["context_low", "context_high"]
        for name in names:
            object.__setattr__(self, name, _tuple(name, getattr(self, name)))
        if self.gripper_obs is not None and not isinstance(self.gripper_obs, ObsPart):
            raise ValueError(f"gripper_obs: expected an ObsPart or None, got {self.gripper_obs!r}")
        if not isinstance(self.ee_pos, ObsPart) or self.ee_pos.size != 3:
            raise ValueError(f"ee_pos: expected an ObsPart of 3 entries, got {self.ee_pos!r}")
        if self.ee_quat is not None and (
            not isinstance(self.ee_quat, ObsPart) or self.ee_quat.size != 4
        ):
            raise ValueError(f"ee_quat: expected an ObsPart of 4 entries, got {self.ee_quat!r}")
        if self.orientation and self.ee_quat is None:
            raise ValueError("ee_quat: orientation waypoints need the end-effector quaternion")
        if self.orientation and self.rot_action is None:
            raise ValueError("rot_action: orientation waypoints need rotation action dimensions")
        if self.quat_order not in ("wxyz", "xyzw"):
            raise ValueError(f"quat_order: expected 'wxyz' or 'xyzw', got {self.quat_order!r}")
        d = self.waypoint_dim
        for name in ("waypoint_low", "waypoint_high"):
            if len(getattr(self, name)) != d:
                raise ValueError(
                    f"{name}: expected {d} bounds (position 3"
                    f"{', rotation 3' if self.orientation else ''}"
                    f"{', gripper 1' if self.gripper_action is not None else ''}), "
                    f"got {len(getattr(self, name))}"
                )
        lo, hi = np.array(self.waypoint_low), np.array(self.waypoint_high)
        if np.any(lo >= hi):
            i = int(np.argmax(lo >= hi))
            raise ValueError(
                f"waypoint_high: expected waypoint_low < waypoint_high, got {lo[i]} >= {hi[i]} "
                f"at index {i}"
            )
        for part in self.context:
            if not isinstance(part, ObsPart):
                raise TypeError(f"context: expected ObsPart entries, got {part!r}")
        c = self.context_dim
        if self.context_low is not None:
            for name in ("context_low", "context_high"):
                if len(getattr(self, name)) != c:
                    raise ValueError(
                        f"{name}: expected {c} bounds (one per context entry), "
                        f"got {len(getattr(self, name))}"
                    )
            if np.any(np.array(self.context_low) > np.array(self.context_high)):
                raise ValueError("context_high: expected context_low <= context_high")
        for name in ("pos_scale", "rot_scale", "kp", "kp_rot", "gripper_obs_change"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                what = "change" if name == "gripper_obs_change" else "scale"
                raise ValueError(f"{name}: expected a positive finite {what}, got {v}")
        if not isinstance(self.anchors, dict):
            raise TypeError(f"anchors: expected a dict name -> context index, got {self.anchors!r}")
        object.__setattr__(self, "anchors", dict(self.anchors))
        for key, i in self.anchors.items():
            if not isinstance(key, str) or not isinstance(i, int) or not 0 <= i <= c - 3:
                raise ValueError(
                    f"anchors: expected name -> index of a 3-vector in the context (0..{c - 3}), "
                    f"got {key!r}: {i!r}"
                )

    @property
    def waypoint_dim(self) -> int:
        return 3 + (3 if self.orientation else 0) + (1 if self.gripper_action is not None else 0)

    @property
    def context_dim(self) -> int:
        return sum(p.size for p in self.context)

    def replace(self, **overrides: Any) -> RobotInterface:
        """A copy with some fields replaced (unknown names raise TypeError naming them)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise TypeError(
                f"robot overrides: unknown field(s) {unknown}; the fields are {sorted(names)}"
            )
        return dataclasses.replace(self, **overrides)

    def with_context_box(self, observation_space: gym.Space) -> RobotInterface:
        """This interface with its context box filled in from ``observation_space`` when it
        gives none (itself otherwise). Infinite (or missing) bounds of a context part raise
        ``ValueError`` naming the part and how to give the box."""
        if self.context_low is not None:
            return self
        lows, highs = [], []
        how = (
            "give the box the contexts at reset lie in (e.g. where the env places its "
            "objects): generic_robot(..., context_low=[...], context_high=[...]), or "
            "WaypointEnv(..., robot_overrides={'context_low': [...], 'context_high': [...]})"
        )
        for part in self.context:
            try:
                lo, hi = part.space_bounds(observation_space)
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"context_low: no bounds for context part {part} in the observation "
                    f"space ({e}); {how}"
                ) from None
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                raise ValueError(
                    f"context_low: context part {part} has infinite observation bounds "
                    f"(low {lo.tolist()}, high {hi.tolist()}), so it has no box to be "
                    f"normalised by; {how}"
                )
            lows.append(lo)
            highs.append(hi)
        return self.replace(
            context_low=tuple(np.concatenate(lows)), context_high=tuple(np.concatenate(highs))
        )

    def read_context(self, obs: Any) -> np.ndarray:
        """The bandit context in ``obs`` (float64, ``context_dim``)."""
        if not self.context:
            return np.zeros(0)
        return np.concatenate([p.read(obs, "context") for p in self.context])

    def check_action_space(self, space: gym.Space) -> None:
        """Raises if ``space`` is not an action space this interface describes."""
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError(
                f"{self.name}: the robot interface drives a flat Box action space, got {space}"
            )
        n = space.shape[0]
        used = {"pos_action": self.pos_action + 2}
        if self.rot_action is not None:
            used["rot_action"] = self.rot_action + 2
        if self.gripper_action is not None:
            used["gripper_action"] = self.gripper_action
        for name, last in used.items():
            if last >= n:
                raise ValueError(
                    f"{name}: the interface uses action dimension {last}, but the env's action "
                    f"space {space} has only {n}"
                )


def reset_env(
    env: gym.Env,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    seed_fn: Callable[[gym.Env, int], None] | None = None,
) -> tuple[Any, dict[str, Any]]:
    """``env.reset(seed=seed, options=options)``, or — for an env that ignores
    ``reset(seed=…)`` (Meta-World) — ``seed_fn(env, seed)`` then ``env.reset(options=…)``:
    how every waypoint_rl view of a suite env (waypoints and low-level) seeds an episode."""
    if seed is not None and seed_fn is not None:
        seed_fn(env, int(seed))
        return env.reset(options=options)
    return env.reset(seed=seed, options=options)
