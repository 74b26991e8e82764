"""The waypoint wrapper's settings: one frozen dataclass, each field's default and check
written once.

:class:`WaypointConfig` is what every way of building a waypoint env builds first:
``gym.make("waypoint_rl/…", **kwargs)`` (the kwargs that are settings),
``WaypointEnv(env, num_waypoints=…)``, the ``waypoint-rl train`` options (generated from the
fields below), a benchmark suite's task table and ``TaskSpec``. The learner's settings live
in the Rust engine (``waypoint_rl.SequentialBandit.default_settings()``).

Frames: ``anchors`` names, per waypoint, the frame its position is learned in — a name of the
robot interface's ``anchors`` (Meta-World: ``"object"``, ``"object2"``, ``"goal"``) or
:data:`WORKSPACE` (``"workspace"``; ``None`` in Python) for the plain workspace box. That one
spelling is used by the command line, the suites file and Python alike.

Example:
    >>> from waypoint_rl.config import WaypointConfig
    >>> cfg = WaypointConfig(num_waypoints=2, anchors=("object", "goal"), success_bonus=500)
    >>> cfg.episodes(200)                      # a budget of 200 episodes per waypoint
    400
    >>> WaypointConfig.split({"num_waypoints": 3, "seed": 0})
    (WaypointConfig(num_waypoints=3, ...), {'seed': 0})
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The spelling of "no frame: the workspace box" in text (command line, suites file); in
#: Python ``None`` means the same.
WORKSPACE = "workspace"

#: When an episode counts as a success (``WaypointConfig.success``): ``"any"``, the task
#: succeeded at some low-level step (Meta-World's scoring); ``"final"``, at its last step.
SUCCESS_RULES = ("any", "final")


def _fail(name: str, expected: str, value: Any) -> ValueError:
    return ValueError(f"{name}: expected {expected}, got {value!r}")


def _is_int(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | np.integer)


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float | np.integer | np.floating)


def check_int(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int if it is an integer >= ``minimum``; else a ValueError naming it."""
    if not _is_int(value) or value < minimum:
        raise _fail(name, f"an integer >= {minimum}", value)
    return int(value)


def check_bonus(name: str, value: Any) -> float:
    """A success bonus: a finite number >= 0."""
    if not _is_number(value) or not math.isfinite(value) or value < 0:
        raise _fail(name, "a finite number >= 0", value)
    return float(value)


def _positive(name: str, value: Any, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise _fail(name, "a positive finite number" + (" or None" if optional else ""), value)
    return float(value)


def _at_least_zero(name: str, value: Any, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if not _is_number(value) or not math.isfinite(value) or value < 0:
        raise _fail(name, "a finite number >= 0" + (" or None" if optional else ""), value)
    return float(value)


def parse_anchors(value: Any) -> tuple[str | None, ...] | None:
    """The frames of ``value`` in their one normal form: None (every waypoint in the
    workspace box) or a tuple with one name per waypoint (None for the workspace box).
    Accepts None, a name, a comma-separated text (``"object,goal"``) or a sequence of names;
    ``"workspace"`` is the workspace box wherever a name may stand."""
    if value is None:
        return None
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",")]
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, Sequence) or not value:
        raise _fail("anchors", "None, a name, or a sequence of names (or None)", value)
    names: list[str | None] = []
    for a in value:
        if a is not None and not isinstance(a, str):
            raise _fail("anchors", "None, a name, or a sequence of names (or None)", value)
        if a in ("none", "world"):
            raise ValueError(
                f"anchors: {a!r} is not a frame name; the workspace box is spelled "
                f"{WORKSPACE!r} (None in Python)"
            )
        names.append(None if a in (None, WORKSPACE) else a)
    return tuple(names)


def _anchor_box(value: Any) -> float | tuple[float, float, float]:
    arr = None
    if _is_number(value) or _seq(value):
        with contextlib.suppress(TypeError, ValueError):
            arr = np.asarray(value, dtype=np.float64)
    if (
        arr is None
        or arr.shape not in ((), (3,))
        or not np.all(np.isfinite(arr))
        or np.any(arr <= 0)
    ):
        raise _fail("anchor_box", "a positive half-extent in metres (a number or 3 of them)", value)
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


def is_count(value: Any) -> bool:
    """Whether ``value`` is an integer >= 0 (Python's or numpy's; a bool is not one)."""
    return (
        isinstance(value, int | np.integer)
        and not isinstance(value, bool | np.bool_)
        and value >= 0
    )


def real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array, refusing what a cast would silently change: complex
    numbers (their imaginary part), strings and objects. ``TypeError`` names ``name``."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name}: expected an array of real numbers ({e})") from None
    if arr.dtype.kind not in "biuf":
        raise TypeError(
            f"{name}: expected real numbers (bool, int or float), got an array of dtype {arr.dtype}"
        )
    return arr.astype(np.float64, copy=False)


def _seq(value: Any) -> bool:
    return isinstance(value, Sequence | np.ndarray) and not isinstance(value, str)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise _fail(name, "True or False", value)
    return bool(value)


def _choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _fail(name, f"one of {list(choices)}", value)
    return value


def _help(text: str, metavar: str | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"help": text}
    if metavar is not None:
        out["metavar"] = metavar
    return out


@dataclass(frozen=True)
class WaypointConfig:
    """How a manipulation env is cut into waypoints (see :class:`waypoint_rl.WaypointEnv`).

    Every field is checked when the config is built; a bad value raises ``ValueError`` naming
    the field. Fields that hold a sequence are normalised to tuples (``anchors`` to
    :func:`parse_anchors`'s form).
    """

    num_waypoints: int = field(default=2, metadata=_help("waypoints per episode (T)"))
    steps_per_waypoint: int = field(
        default=50,
        metadata=_help(
            "low-level steps of each waypoint's segment, grip_steps (and, for the first, "
            "open_steps) included"
        ),
    )
    grip_steps: int = field(
        default=10,
        metadata=_help("last steps of a segment in which the arm holds and the gripper acts"),
    )
    open_steps: int = field(
        default=10, metadata=_help("first steps of an episode with the gripper held open")
    )
    tolerance: float | None = field(
        default=None,
        metadata=_help("end a segment's movement early within this many metres (None: never)"),
    )
    rot_tolerance: float = field(
        default=0.05, metadata=_help("the same for orientation waypoints, in radians")
    )
    kp: float | None = field(
        default=None, metadata=_help("position gain (None: the robot interface's)")
    )
    kp_rot: float | None = field(
        default=None, metadata=_help("rotation gain (None: the robot interface's)")
    )
    terminate_on_success: bool = field(
        default=False, metadata=_help("end the episode at the first success")
    )
    success_bonus: float = field(
        default=0.0,
        metadata=_help(
            "reward added once, in the segment of the first success (success=final: in the "
            "last segment, if the episode ends in success)"
        ),
    )
    success: str = field(
        default="any",
        metadata=_help(
            "when an episode succeeds: any (at any low-level step, as Meta-World scores it) or "
            "final (at its last step)",
            "{any,final}",
        ),
    )
    anchors: tuple[str | None, ...] | None = field(
        default=None,
        metadata=_help(
            f"frame of each waypoint, comma-separated (e.g. object,goal; {WORKSPACE} is the "
            "workspace box); one name applies to every waypoint",
            "FRAMES",
        ),
    )
    anchor_box: float | tuple[float, float, float] = field(
        default=0.2, metadata=_help("half-extent in metres of an anchored waypoint's offset box")
    )

    def __post_init__(self) -> None:
        t = check_int("num_waypoints", self.num_waypoints, 1)
        steps = check_int("steps_per_waypoint", self.steps_per_waypoint, 1)
        # grip_steps < steps_per_waypoint matters only for an arm with a gripper: the
        # controller checks it once it knows the arm.
        values = {
            "num_waypoints": t,
            "steps_per_waypoint": steps,
            "grip_steps": check_int("grip_steps", self.grip_steps, 0),
            "open_steps": check_int("open_steps", self.open_steps, 0),
            "tolerance": _at_least_zero("tolerance", self.tolerance, optional=True),
            "rot_tolerance": _at_least_zero("rot_tolerance", self.rot_tolerance),
            "kp": _positive("kp", self.kp, optional=True),
            "kp_rot": _positive("kp_rot", self.kp_rot, optional=True),
            "terminate_on_success": _flag("terminate_on_success", self.terminate_on_success),
            "success_bonus": check_bonus("success_bonus", self.success_bonus),
            "success": _choice("success", self.success, SUCCESS_RULES),
            "anchors": parse_anchors(self.anchors),
            "anchor_box": _anchor_box(self.anchor_box),
        }
        anchors = values["anchors"]
        if anchors is not None and len(anchors) not in (1, t):
            raise ValueError(
                f"anchors: expected one name (or None) per waypoint ({t}) or a single one, got "
                f"{len(anchors)}"
            )
        for name, v in values.items():
            object.__setattr__(self, name, v)

    # -------------------------------------------------------------- building
    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The field names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def split(cls, kwargs: Mapping[str, Any]) -> tuple[WaypointConfig, dict[str, Any]]:
        """The config of the settings among ``kwargs``, and the other kwargs."""
        names = set(cls.names())
        return (
            cls(**{k: v for k, v in kwargs.items() if k in names}),
            {k: v for k, v in kwargs.items() if k not in names},
        )

    @classmethod
    def unknown_error(cls, unknown: Sequence[str], where: str) -> TypeError:
        """A TypeError for kwargs that are not settings, with close names suggested."""
        hints = []
        for k in sorted(unknown):
            close = difflib.get_close_matches(k, cls.names(), n=1)
            hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        return TypeError(
            f"unexpected keyword argument(s) {', '.join(hints)} for {where}; the wrapper "
            f"settings are {list(cls.names())}"
        )

    def replace(self, **changes: Any) -> WaypointConfig:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)

    def to_kwargs(self) -> dict[str, Any]:
        """The fields as JSON-able kwargs (tuples as lists)."""
        return {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in ((f, getattr(self, f)) for f in self.names())
        }

    # -------------------------------------------------------------- derived
    @property
    def episode_steps(self) -> int:
        """Low-level steps of a whole episode: ``num_waypoints * steps_per_waypoint``."""
        return self.num_waypoints * self.steps_per_waypoint

    def episodes(self, per_waypoint: int) -> int:
        """The training budget (episodes) that gives each waypoint ``per_waypoint``."""
        return check_int("episodes_per_waypoint", per_waypoint, 1) * self.num_waypoints

    def per_waypoint(self, episodes: int) -> int:
        """Episodes each waypoint gets of a budget of ``episodes`` (the rest run the
        finished plan)."""
        return check_int("budget", episodes, 0) // self.num_waypoints

    def anchor_of(self, k: int) -> str | None:
        """The frame of waypoint ``k`` (None: the workspace box)."""
        if self.anchors is None:
            return None
        return self.anchors[min(k, len(self.anchors) - 1)]


__all__ = [
    "SUCCESS_RULES",
    "WORKSPACE",
    "WaypointConfig",
    "check_bonus",
    "check_int",
    "parse_anchors",
]
