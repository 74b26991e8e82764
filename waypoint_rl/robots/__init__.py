"""Robot interfaces: one module per suite, plus a generic one for any arm.

``robot_for(env)`` picks the interface of a known suite; each suite's module is imported
only when its env is seen, so nothing here needs Meta-World or robosuite installed.
"""

from __future__ import annotations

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


__all__ = ["ObsPart", "RobotInterface", "generic_robot", "reset_env", "robot_for"]
