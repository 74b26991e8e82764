"""A small pure-numpy arm with a Dict observation, for testing the generic robot interface.

The hand moves 5 cm per unit of action and turns 0.5 rad per unit about the world axes; the
gripper closes over 4 steps. A cube with a random position and yaw sits on a table at
z = 0.82; closing the gripper within 2 cm of it grasps it. Success: the cube is lifted above
z = 0.9 while the hand's yaw is within 0.15 rad of the cube's, reported as
``info["is_success"]``. The quaternion is reported x, y, z, w (as robosuite does).

Importing this module registers it as a Gymnasium arm from another suite would be:
``WaypointToyArm-v0`` (observation bounds of ±inf, a :data:`TIME_LIMIT`-step ``TimeLimit``,
the dense reward) and ``WaypointToyArmSparse-v0`` (the same, reward 1 at success, else 0).
:func:`toy_arm_robot` is its robot interface, named by import path on the command line and
in a suites file (``--robot tests.arm_env:toy_arm_robot``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """w, x, y, z."""
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = r / angle
    return np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def yaw_of(q: np.ndarray) -> float:
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class ToyArmEnv(gym.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        max_steps: int = 200,
        bound: float = 2.0,
        reward: str = "dense",
        gripper_blocked: bool = False,
    ) -> None:
        """``bound``: the position bounds of the observation space (``np.inf`` as many
        suites declare them); ``reward``: ``"dense"`` (minus the hand's distance to the
        cube, +1 at success) or ``"sparse"`` (1 at success, else 0); ``gripper_blocked``:
        the gripper ignores its action (stays open)."""
        self.max_steps = max_steps
        self.reward_type = reward
        self.gripper_blocked = gripper_blocked
        self.observation_space = gym.spaces.Dict(
            {
                "eef_pos": gym.spaces.Box(-bound, bound, (3,), np.float64),
                "eef_quat": gym.spaces.Box(-1.0, 1.0, (4,), np.float64),
                "gripper": gym.spaces.Box(0.0, 1.0, (1,), np.float64),
                "cube": gym.spaces.Box(-bound, bound, (4,), np.float64),  # x, y, z, yaw
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        w, x, y, z = self.quat
        return {
            "eef_pos": self.pos.copy(),
            "eef_quat": np.array([x, y, z, w]),
            "gripper": np.array([self.grip]),
            "cube": np.r_[self.cube, self.cube_yaw],
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.pos = np.array([0.0, 0.0, 1.0])
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.grip = 0.0
        self.cube = np.r_[self.np_random.uniform(-0.1, 0.1, 2), 0.82]
        self.cube_yaw = float(self.np_random.uniform(-0.8, 0.8))
        self.held = False
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), -1, 1)
        self.pos = self.pos + 0.05 * a[:3]
        self.pos[2] = max(self.pos[2], 0.82)
        self.quat = qmul(quat_from_rotvec(0.5 * a[3:6]), self.quat)
        self.quat /= np.linalg.norm(self.quat)
        if not self.gripper_blocked:
            self.grip = float(np.clip(self.grip + (0.25 if a[6] > 0 else -0.25), 0.0, 1.0))
        if self.grip >= 1.0 and np.linalg.norm(self.pos - self.cube) < 0.02:
            self.held = True
        if self.grip < 0.5:
            self.held = False
        if self.held:
            self.cube = self.pos.copy()
        self.t += 1
        yaw_err = abs((yaw_of(self.quat) - self.cube_yaw + np.pi) % (2 * np.pi) - np.pi)
        success = bool(self.cube[2] > 0.9 and yaw_err < 0.15)
        if self.reward_type == "sparse":
            reward = 1.0 if success else 0.0
        else:
            reward = -float(np.linalg.norm(self.pos - self.cube)) + (1.0 if success else 0.0)
        return self._obs(), reward, False, self.t >= self.max_steps, {"is_success": success}


#: The registered arm's ``TimeLimit``: 3 waypoints of 25 steps fit, 2 of 50 do not.
TIME_LIMIT = 80
TOY_ARM_ID = "WaypointToyArm-v0"
TOY_ARM_SPARSE_ID = "WaypointToyArmSparse-v0"


def register_toy_arm() -> None:
    """Registers :data:`TOY_ARM_ID` and :data:`TOY_ARM_SPARSE_ID` (idempotent)."""
    for env_id, reward in ((TOY_ARM_ID, "dense"), (TOY_ARM_SPARSE_ID, "sparse")):
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point=f"{__name__}:ToyArmEnv",
                max_episode_steps=TIME_LIMIT,
                kwargs={"max_steps": 1000, "bound": np.inf, "reward": reward},
            )


def toy_arm_robot() -> Any:
    """The robot interface of the registered arm: waypoints ``[x, y, z, rx, ry, rz,
    gripper]``, context the cube's position and yaw (its box given: the observation
    bounds are infinite), success ``info["is_success"]``."""
    from waypoint_rl.robots import ObsPart, generic_robot

    return generic_robot(
        ee_pos=ObsPart(0, 3, key="eef_pos"),
        ee_quat=ObsPart(0, 4, key="eef_quat"),
        quat_order="xyzw",
        workspace_low=[-0.3, -0.3, 0.8],
        workspace_high=[0.3, 0.3, 1.2],
        rotation_low=[-1.0, -1.0, -1.0],
        rotation_high=[1.0, 1.0, 1.0],
        rot_action=3,
        rot_scale=0.5,
        pos_scale=0.05,
        gripper_action=6,
        gripper_obs=ObsPart(0, 1, key="gripper"),
        context=[ObsPart(0, 4, key="cube")],
        context_low=[-0.1, -0.1, 0.82, -0.8],
        context_high=[0.1, 0.1, 0.82, 0.8],
        success_key="is_success",
        name="toy-arm",
    )


register_toy_arm()


def plan_with_args(env: Any) -> Any:
    """Not a robot factory (it needs an argument): for the tests of ``load_robot``."""
    return toy_arm_robot()
