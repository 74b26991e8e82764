"""A robot interface for an env we have never seen: fill in where things are.

Example — a Dict-observation arm whose action is ``[dx, dy, dz, gripper]`` with 5 cm per
unit, the hand at ``obs["eef_pos"]``, a cube at ``obs["cube_pos"]``::

    from waypoint_rl.robots import ObsPart, generic_robot
    from waypoint_rl.envs import WaypointEnv

    robot = generic_robot(
        ee_pos=ObsPart(0, 3, key="eef_pos"),
        workspace_low=[-0.3, -0.3, 0.8], workspace_high=[0.3, 0.3, 1.2],
        pos_scale=0.05, gripper_action=3,
        context=[ObsPart(0, 3, key="cube_pos")],
        context_low=[-0.1, -0.1, 0.8], context_high=[0.1, 0.1, 0.9],
    )
    env = WaypointEnv(my_env, robot, num_waypoints=2, steps_per_waypoint=50)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from waypoint_rl.robots.base import ObsPart, RobotInterface


def generic_robot(
    *,
    ee_pos: ObsPart,
    workspace_low: Sequence[float],
    workspace_high: Sequence[float],
    context: Sequence[ObsPart] = (),
    context_low: Sequence[float] | None = None,
    context_high: Sequence[float] | None = None,
    pos_action: int = 0,
    pos_scale: float = 1.0,
    gripper_action: int | None = None,
    rotation_low: Sequence[float] | None = None,
    rotation_high: Sequence[float] | None = None,
    rot_action: int | None = None,
    ee_quat: ObsPart | None = None,
    name: str = "generic",
    **fields: Any,
) -> RobotInterface:
    """A :class:`RobotInterface` from the facts about an arm, with the box assembled for you.

    ``workspace_low/high`` bound the position (3); ``context_low/high`` bound the context
    (None: the observation space's bounds of the context parts, which must be finite);
    ``rotation_low/high`` (3, radians, given
    together with ``rot_action`` and ``ee_quat``) turn on orientation waypoints; a
    ``gripper_action`` adds the gripper command, bounded by [-1, 1]. Any other
    :class:`RobotInterface` field can be passed by name.
    """
    low = list(np.asarray(workspace_low, dtype=np.float64).reshape(-1))
    high = list(np.asarray(workspace_high, dtype=np.float64).reshape(-1))
    if len(low) != 3 or len(high) != 3:
        raise ValueError(
            f"workspace_low/workspace_high: expected 3 bounds each, got {len(low)} and {len(high)}"
        )
    orientation = rotation_low is not None or rotation_high is not None
    if orientation:
        if rotation_low is None or rotation_high is None:
            raise ValueError("rotation_low/rotation_high: give both or neither")
        low += list(np.asarray(rotation_low, dtype=np.float64).reshape(-1))
        high += list(np.asarray(rotation_high, dtype=np.float64).reshape(-1))
    if gripper_action is not None:
        low.append(-1.0)
        high.append(1.0)
    return RobotInterface(
        name=name,
        ee_pos=ee_pos,
        waypoint_low=tuple(low),
        waypoint_high=tuple(high),
        context=tuple(context),
        context_low=None if context_low is None else tuple(context_low),
        context_high=None if context_high is None else tuple(context_high),
        pos_action=pos_action,
        pos_scale=pos_scale,
        gripper_action=gripper_action,
        rot_action=rot_action,
        ee_quat=ee_quat,
        orientation=orientation,
        **fields,
    )
