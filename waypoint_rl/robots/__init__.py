"""Robot interfaces: one module per suite, plus a generic one for any arm.

``robot_for(env)`` picks the interface of a known suite; each suite's module is imported
only when its env is seen, so nothing here needs Meta-World or robosuite installed.
``load_robot("mypkg.robots:my_arm")`` finds an interface that lives in a module of the
user's own, by the import path the command line and a suites file name it with.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from typing import Any

import gymnasium as gym

from waypoint_rl.robots.base import ObsPart, RobotInterface, reset_env
from waypoint_rl.robots.generic import generic_robot


def robot_for(env: gym.Env) -> RobotInterface:
    """The robot interface of a known suite's env, or a TypeError that says what to do."""
    module = type(env.unwrapped).__module__
    if module.startswith("metaworld."):
        from waypoint_rl.robots.metaworld import metaworld_robot

        return metaworld_robot(env)
    if module == "waypoint_rl.robots.robosuite":
        from waypoint_rl.robots.robosuite import robosuite_robot

        return robosuite_robot(env)
    if module.startswith("robosuite."):
        raise TypeError(
            f"robot: wrap the robosuite env first: "
            f"waypoint_rl.robots.robosuite.RobosuiteGymEnv({type(env.unwrapped).__name__}(...)) "
            "(a Gymnasium adapter that reports robosuite's horizon as truncated)"
        )
    raise TypeError(
        f"robot: no built-in robot interface for {type(env.unwrapped).__name__} (from "
        f"{module}); describe the arm with waypoint_rl.robots.generic_robot(...) and pass "
        "it as robot="
    )


def load_robot(path: Any) -> RobotInterface:
    """The robot interface an import path names: ``"module:attr"`` (``attr`` may be dotted)
    to a :class:`RobotInterface`, or to a factory that returns one when called with no
    arguments. A malformed path, a module that does not import and a missing attribute raise
    ``ValueError``, an object of another type ``TypeError``; each starts with ``robot``.

    Example:
        >>> load_robot("tests.arm_env:toy_arm_robot")   # a factory in tests/arm_env.py
    """
    if not isinstance(path, str) or path.count(":") != 1 or not all(path.split(":")):
        raise ValueError(
            "robot: expected an import path 'module:attr' to a RobotInterface or a factory "
            f"returning one (e.g. 'mypkg.robots:my_arm'), got {path!r}"
        )
    module_name, attr = path.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ValueError(
            f"robot: cannot import {module_name!r} (of {path!r}): {e}; the module must be "
            "importable (installed, or on PYTHONPATH)"
        ) from None
    obj: Any = module
    for name in attr.split("."):
        if not hasattr(obj, name):
            public = [
                n
                for n in dir(obj)
                if not n.startswith("_") and not inspect.ismodule(getattr(obj, n, None))
            ]
            close = difflib.get_close_matches(name, public, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"robot: {module_name!r} has no attribute {attr!r}{hint}")
        obj = getattr(obj, name)
    if isinstance(obj, RobotInterface):
        return obj
    if not callable(obj):
        raise TypeError(
            f"robot: {path!r} is a {type(obj).__name__}; expected a RobotInterface or a "
            "factory (called with no arguments) returning one"
        )
    try:
        inspect.signature(obj).bind()
    except TypeError:
        raise TypeError(
            f"robot: the factory {path!r} must be callable with no arguments, its signature is "
            f"{inspect.signature(obj)}"
        ) from None
    except ValueError:  # no signature (a builtin): just call it
        pass
    out = obj()
    if not isinstance(out, RobotInterface):
        raise TypeError(
            f"robot: the factory {path!r} returned a {type(out).__name__}; expected a "
            "RobotInterface (see waypoint_rl.robots.generic_robot)"
        )
    return out


__all__ = ["ObsPart", "RobotInterface", "generic_robot", "load_robot", "reset_env", "robot_for"]
