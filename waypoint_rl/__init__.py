"""waypoint_rl: robot manipulation learned as a few waypoints, one at a time.

Each waypoint is a continuous contextual bandit (context: the start state; arm: where the
waypoint goes; reward: the return of the executed trajectory), solved by Thompson sampling
over an ensemble of reward models (Algorithm 1 of the paper). The numerics and the
low-level control loop live in the Rust extension ``waypoint_rl._core``.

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

from gymnasium.envs.registration import register, registry

from waypoint_rl._core import FORMAT_VERSION, Ensemble, SequentialBandit, WaypointController
from waypoint_rl.agent import ThompsonEnsemble
from waypoint_rl.envs import BanditEnv, WaypointEnv
from waypoint_rl.robots import ObsPart, RobotInterface, generic_robot
from waypoint_rl.robots.metaworld import TASKS as METAWORLD_TASKS
from waypoint_rl.robots.robosuite import TASKS as _ROBOSUITE_TASKS

#: The robosuite tasks registered as ``waypoint_rl/Robosuite-<task>`` (robosuite itself is
#: imported only when one is made).
ROBOSUITE_TASKS: tuple[str, ...] = tuple(_ROBOSUITE_TASKS)

__version__ = "0.1.0"

NAMESPACE = "waypoint_rl"


def _register_all() -> None:
    for task in METAWORLD_TASKS:
        for view, entry in (
            ("MetaWorld", "make_metaworld"),
            ("MetaWorldBandit", "make_metaworld_bandit"),
        ):
            env_id = f"{NAMESPACE}/{view}-{task}"
            if env_id not in registry:
                register(id=env_id, entry_point=f"waypoint_rl.envs:{entry}", kwargs={"task": task})
    for task in ROBOSUITE_TASKS:
        for view, entry in (("Robosuite", "make_waypoint"), ("RobosuiteBandit", "make_bandit")):
            env_id = f"{NAMESPACE}/{view}-{task}"
            if env_id not in registry:
                register(
                    id=env_id,
                    entry_point=f"waypoint_rl.robots.robosuite:{entry}",
                    kwargs={"task": task},
                )
    for name, entry in (("Waypoint-v0", "make_waypoint_env"), ("Bandit-v0", "make_bandit_env")):
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in registry:
            register(id=env_id, entry_point=f"waypoint_rl.envs:{entry}")


def list_env_ids(view: str | None = None) -> list[str]:
    """The registered waypoint_rl ids, optionally of one view (``"waypoint"``, ``"bandit"``
    or ``"generic"``)."""
    ids = sorted(k for k in registry if k.startswith(f"{NAMESPACE}/"))
    if view is None:
        return ids
    if view == "waypoint":
        return [i for i in ids if i.split("/", 1)[1].startswith("MetaWorld-")]
    if view == "bandit":
        return [i for i in ids if "Bandit-" in i and "MetaWorld" in i]
    if view == "generic":
        return [f"{NAMESPACE}/Waypoint-v0", f"{NAMESPACE}/Bandit-v0"]
    raise ValueError(f"view: expected None, 'waypoint', 'bandit' or 'generic', got {view!r}")


_register_all()

__all__ = [
    "FORMAT_VERSION",
    "METAWORLD_TASKS",
    "ROBOSUITE_TASKS",
    "BanditEnv",
    "Ensemble",
    "ObsPart",
    "RobotInterface",
    "SequentialBandit",
    "ThompsonEnsemble",
    "WaypointController",
    "WaypointEnv",
    "__version__",
    "generic_robot",
    "list_env_ids",
]
