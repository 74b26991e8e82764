"""waypoint_rl: robot manipulation learned as a few waypoints, one at a time.

Each waypoint is a continuous contextual bandit (context: the start state; arm: where the
waypoint goes; reward: the return of the executed trajectory), solved by Thompson sampling
over an ensemble of reward models: Algorithm 1 of S. A. Mehta, S. Habibian and D. P. Losey,
"Waypoint-Based Reinforcement Learning for Robot Manipulation Tasks", 2024 ("the paper" in
these docstrings; the repository's ``docs/`` restates it, with the authors' settings and
where this package departs from them). The numerics and the low-level control loop live in
the Rust extension ``waypoint_rl._core``.

Importing the package registers its Gymnasium ids (Gymnasium 1.x loads no plugins)::

    import gymnasium as gym
    import waypoint_rl

    env = gym.make("waypoint_rl/MetaWorld-drawer-open-v3", seed=0)        # one step = one waypoint
    bandit = gym.make("waypoint_rl/MetaWorldBandit-drawer-open-v3")       # one step = a trajectory
    waypoint_rl.list_env_ids()

The engine on its own:
    >>> import numpy as np
    >>> from waypoint_rl import SequentialBandit
    >>> bandit = SequentialBandit([-1.0], [1.0], [-1.0, -1.0], [1.0, 1.0], num_waypoints=1,
    ...                           n_members=4, hidden=[32, 32], seed=0)
    >>> trajectory = bandit.plan(np.array([0.3]))      # (1, 2): one waypoint
    >>> bandit.observe([0.3], trajectory, ret=-float(np.sum(trajectory**2)))
"""

from waypoint_rl._core import (
    STATE_FORMAT_VERSION,
    Ensemble,
    SequentialBandit,
    WaypointController,
)
from waypoint_rl.agent import ThompsonEnsemble
from waypoint_rl.config import WaypointConfig
from waypoint_rl.envs import BanditEnv, WaypointEnv
from waypoint_rl.registration import NAMESPACE, list_env_ids, register_all
from waypoint_rl.robots import ObsPart, RobotInterface, generic_robot
from waypoint_rl.robots.metaworld import TASKS as METAWORLD_TASKS
from waypoint_rl.robots.robosuite import TASKS as _ROBOSUITE_TASKS
from waypoint_rl.video import record_rollouts, record_strip

#: The robosuite tasks registered as ``waypoint_rl/Robosuite-<task>`` (robosuite itself is
#: imported only when one is made).
ROBOSUITE_TASKS: tuple[str, ...] = tuple(_ROBOSUITE_TASKS)

__version__ = "0.1.0"

register_all()

__all__ = [
    "METAWORLD_TASKS",
    "NAMESPACE",
    "ROBOSUITE_TASKS",
    "STATE_FORMAT_VERSION",
    "BanditEnv",
    "Ensemble",
    "ObsPart",
    "RobotInterface",
    "SequentialBandit",
    "ThompsonEnsemble",
    "WaypointConfig",
    "WaypointController",
    "WaypointEnv",
    "__version__",
    "generic_robot",
    "list_env_ids",
    "record_rollouts",
    "record_strip",
]
