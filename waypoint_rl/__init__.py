"""waypoint_rl: robot manipulation learned as a few waypoints, one at a time.

Each waypoint is a continuous contextual bandit (context: the start state; arm: where the
waypoint goes; reward: the return of the executed trajectory), solved by Thompson sampling
over an ensemble of reward models (Algorithm 1 of the paper). The numerics live in the Rust
extension ``waypoint_rl._core``.

Example:
    >>> import numpy as np
    >>> from waypoint_rl import SequentialBandit
    >>> bandit = SequentialBandit([-1.0], [1.0], [-1.0, -1.0], [1.0, 1.0], num_waypoints=1,
    ...                           n_members=4, hidden=[32, 32], seed=0)
    >>> trajectory = bandit.plan(np.array([0.3]))      # (1, 2): one waypoint
    >>> bandit.observe([0.3], trajectory, ret=-float(np.sum(trajectory**2)))
"""

from waypoint_rl._core import FORMAT_VERSION, Ensemble, SequentialBandit

__version__ = "0.1.0"

__all__ = ["FORMAT_VERSION", "Ensemble", "SequentialBandit", "__version__"]
