"""The authors' reward changes for robosuite Stack, NutAssemblyRound and PickPlace, as opt-in
Gymnasium reward wrappers (robosuite itself is unmodified).

The paper's authors vendored robosuite 1.4 and edited these rewards; Lift and Door
are unchanged. Each wrapper recomputes the reward of every low-level
step from the simulator state after it, with robosuite's own helpers (``_check_grasp``,
``check_contact``, ``_gripper_to_target``), and returns it instead of robosuite's:

- **Stack** (:class:`AuthorsStackReward`): ``max(r_reach, r_lift, r_stack)`` as robosuite,
  but the lift threshold is table + 0.05 m (was 0.04), the alignment term
  ``0.5 * (1 - tanh(10 * horiz_dist))`` (was ``tanh(horiz_dist)``) and stacking earns 10
  (was 2); scaled by ``reward_scale / 2`` as robosuite scales Stack.
- **PickPlace** (:class:`AuthorsPickPlaceReward`): 5 per object in its bin, plus the staged
  term of largest magnitude among reach ``0.2 * (1 - tanh(10 d))`` (``d`` to a point 2.75 cm
  above the object; -0.1 instead when the object's Euler-angle norm exceeds 0.5 rad), grasp
  0.35, lift 0.5 (grasped and z > bin z + 0.1) and, once lifted, hover
  ``1.7 * (1 - tanh(1.0 d))`` above the target bin or ``1.7 * (1 - tanh(10 d))`` elsewhere.
- **NutAssemblyRound** (:class:`AuthorsNutAssemblyReward`): 20 per nut on its peg, plus the
  staged term of largest magnitude among reach ``0.2 * (1 - tanh(10 d))`` (-0.1, and no grasp
  reward, when the nut's roll or pitch deviates by more than 0.01 rad), grasp 0.35, lift 0.5
  (grasped and z > table + 0.1) and, once lifted, hover ``(1 - tanh(5 d)) * 0.7 * 2.5``
  (``d``: the nut's horizontal distance to its peg).

The descriptions are the authors' (their code is not copied here); where they leave a detail
open (e.g. the grasp reward's size), robosuite's value is kept.

Example:
    >>> import gymnasium as gym, waypoint_rl
    >>> env = gym.make("waypoint_rl/Robosuite-Stack", reward="authors")
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

#: The reward names ``make(..., reward=…)`` accepts (None: robosuite's own).
REWARDS = ("authors",)


def _rs(env: gym.Env) -> Any:
    """The robosuite env inside a ``RobosuiteGymEnv`` (the adapter in
    :mod:`waypoint_rl.robots.robosuite`, which imports this module: read by attribute)."""
    u = env.unwrapped
    rs = getattr(u, "rs_env", None)
    if rs is None:
        raise TypeError(f"env: expected a RobosuiteGymEnv, got {type(u).__name__}")
    return rs


def _euler_xyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (x-y-z convention) of a w x y z quaternion."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64) / np.linalg.norm(quat_wxyz)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def _largest(*terms: float) -> float:
    """The staged term with the largest magnitude (the authors' rule)."""
    return float(max(terms, key=abs))


class _AuthorsReward(gym.RewardWrapper, RecordConstructorArgs):
    """Base: replaces each step's reward with :meth:`compute` (robosuite's in
    ``info["robosuite_reward"]``)."""

    def __init__(self, env: gym.Env) -> None:
        RecordConstructorArgs.__init__(self)
        gym.RewardWrapper.__init__(self, env)
        self.rs = _rs(env)

    def compute(self) -> float:
        raise NotImplementedError

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["robosuite_reward"] = float(reward)
        return obs, self.compute(), terminated, truncated, info

    def reward(self, reward: float) -> float:  # pragma: no cover - step() overrides
        return self.compute()


class AuthorsStackReward(_AuthorsReward):
    """Stack with the authors' reward (module docstring).

    Example:
        >>> env = AuthorsStackReward(make_env("Stack", horizon=100))
    """

    def compute(self) -> float:
        rs = self.rs
        a = rs.sim.data.body_xpos[rs.cubeA_body_id]
        b = rs.sim.data.body_xpos[rs.cubeB_body_id]
        eef = rs.sim.data.site_xpos[rs.robots[0].eef_site_id["right"]]
        r_reach = (1 - np.tanh(10.0 * np.linalg.norm(eef - a))) * 0.25
        grasping = rs._check_grasp(gripper=rs.robots[0].gripper, object_geoms=rs.cubeA)
        if grasping:
            r_reach += 0.25
        lifted = a[2] > rs.table_offset[2] + 0.05
        r_lift = 0.0
        if lifted:
            r_lift = 1.0 + 0.5 * (1 - np.tanh(10.0 * np.linalg.norm(a[:2] - b[:2])))
        r_stack = (
            10.0 if (not grasping and lifted and rs.check_contact(rs.cubeA, rs.cubeB)) else 0.0
        )
        scale = 1.0 if rs.reward_scale is None else rs.reward_scale / 2.0
        return float(max(r_reach, r_lift, r_stack)) * scale


class AuthorsPickPlaceReward(_AuthorsReward):
    """PickPlace (one object) with the authors' reward (module docstring)."""

    def compute(self) -> float:
        rs = self.rs
        rs._check_success()  # updates objects_in_bins
        reward = 5.0 * float(np.sum(rs.objects_in_bins))
        active = [
            o
            for i, o in enumerate(rs.objects)
            if not rs.objects_in_bins[i] and (rs.single_object_mode == 0 or o.name == rs.obj_to_use)
        ]
        if not active:
            return reward
        obj = active[0]
        bid = rs.obj_body_id[obj.name]
        pos = rs.sim.data.body_xpos[bid]
        eef = rs.sim.data.site_xpos[rs.robots[0].eef_site_id["right"]]
        if np.linalg.norm(_euler_xyz(rs.sim.data.body_xquat[bid])[:2]) > 0.5:
            r_reach = -0.1
        else:
            d = np.linalg.norm(eef - (pos + np.array([0.0, 0.0, 0.0275])))
            r_reach = (1 - np.tanh(10.0 * d)) * 0.2
        grasping = rs._check_grasp(gripper=rs.robots[0].gripper, object_geoms=obj.contact_geoms)
        r_grasp = 0.35 if grasping else 0.0
        lifted = grasping and pos[2] > rs.bin2_pos[2] + 0.1
        r_lift = 0.5 if lifted else 0.0
        r_hover = 0.0
        if lifted:
            target = rs.target_bin_placements[rs.object_to_id[obj.name.lower()]]
            d = float(np.linalg.norm(target[:2] - pos[:2]))
            above = (
                abs(pos[0] - target[0]) < rs.bin_size[0] / 4.0
                and abs(pos[1] - target[1]) < rs.bin_size[1] / 4.0
            )
            r_hover = 1.7 * (1 - np.tanh((1.0 if above else 10.0) * d))
        return reward + _largest(r_reach, r_grasp, r_lift, r_hover)


class AuthorsNutAssemblyReward(_AuthorsReward):
    """NutAssemblyRound with the authors' reward (module docstring)."""

    def compute(self) -> float:
        rs = self.rs
        rs._check_success()  # updates objects_on_pegs
        reward = 20.0 * float(np.sum(rs.objects_on_pegs))
        nut_id = rs.nut_to_id["round"]
        if rs.objects_on_pegs[nut_id]:
            return reward
        nut = rs.nuts[nut_id]
        bid = rs.obj_body_id[nut.name]
        pos = rs.sim.data.body_xpos[bid]
        eef = rs.sim.data.site_xpos[rs.robots[0].eef_site_id["right"]]
        tilted = bool(np.any(np.abs(_euler_xyz(rs.sim.data.body_xquat[bid])[:2]) > 0.01))
        grasping = rs._check_grasp(gripper=rs.robots[0].gripper, object_geoms=nut.contact_geoms)
        if tilted:
            r_reach, r_grasp = -0.1, 0.0
        else:
            r_reach = (1 - np.tanh(10.0 * np.linalg.norm(eef - pos))) * 0.2
            r_grasp = 0.35 if grasping else 0.0
        lifted = grasping and pos[2] > rs.table_offset[2] + 0.1
        r_lift = 0.5 if lifted else 0.0
        r_hover = 0.0
        if lifted:
            peg = rs.sim.data.body_xpos[rs.peg2_body_id]  # the round nut's peg
            r_hover = (1 - np.tanh(5.0 * np.linalg.norm(peg[:2] - pos[:2]))) * 0.7 * 2.5
        return reward + _largest(r_reach, r_grasp, r_lift, r_hover)


_WRAPPERS: dict[str, type[_AuthorsReward]] = {
    "Stack": AuthorsStackReward,
    "NutAssemblyRound": AuthorsNutAssemblyReward,
    "PickPlaceCan": AuthorsPickPlaceReward,
    "PickPlaceBread": AuthorsPickPlaceReward,
    "PickPlaceMilk": AuthorsPickPlaceReward,
    "PickPlaceCereal": AuthorsPickPlaceReward,
}


def reward_wrapper(env: gym.Env, reward: str) -> gym.Env:
    """``env`` with reward ``reward`` (``"authors"``); Lift and Door keep robosuite's reward
    (the authors did not change it); a clear error for other names."""
    if reward not in REWARDS:
        raise ValueError(f"reward: expected None or one of {REWARDS}, got {reward!r}")
    name = type(_rs(env)).__name__
    if name in ("Lift", "Door"):
        return env
    cls = _WRAPPERS.get(name)
    if cls is None:
        raise ValueError(f"reward: no {reward!r} reward for robosuite {name}")
    return cls(env)
