"""Stable-Baselines3 baselines: SAC and PPO on low-level actions (``sac``, ``ppo``) and on
waypoints (``sac-wp``, ``ppo-wp``), as the paper's SAC / PPO / SAC-wp / PPO-wp columns.

``sac`` / ``ppo`` train on :func:`~waypoint_rl.baselines.tasks.make_lowlevel_env` (one step =
one low-level action; L = ``num_waypoints * steps_per_waypoint`` steps per episode, ended by a
time limit reported as ``truncated``, which SB3 bootstraps through); ``sac-wp`` / ``ppo-wp``
on :func:`~waypoint_rl.baselines.tasks.make_waypoint_env` (one step = one normalised
waypoint; T steps per episode, ``terminated`` at the end). One env, CPU, seeded by the agent
seed; every value below is in ``agent.config`` and can be overridden.

Hyperparameters and why (L: low-level steps per episode, T: waypoints per episode, S: steps
per waypoint):

``sac`` — SAC (Haarnoja et al., 2018) with SB3's defaults, as used on Meta-World:
``learning_rate=3e-4``, ``batch_size=256``, ``tau=0.005``, ``gamma=0.99``,
``train_freq=1``, ``gradient_steps=1``, ``target_update_interval=1``, automatic entropy
tuning (``ent_coef="auto"``, target −dim(A)), ``net_arch=[256, 256]`` ReLU; sized for budgets
of hundreds of episodes: ``learning_starts=5 L`` (five episodes of uniform random actions:
SB3's 100 steps is under one episode, the 10⁴ of Meta-World papers most of a small budget)
and ``buffer_size=300_000`` (more than any budget benchmarked here: nothing is ever dropped).

``ppo`` — PPO with SB3's defaults (``learning_rate=3e-4``, ``n_epochs=10``,
``gae_lambda=0.95``, ``clip_range=0.2``, ``ent_coef=0``, ``vf_coef=0.5``,
``max_grad_norm=0.5``, advantages normalised, no value clipping or KL stop,
``net_arch=[64, 64]`` tanh, ``log_std_init=0``, ``gamma=0.99``) with a rollout of whole
episodes: ``n_steps=16 L`` (1,600-2,400 steps at T=2-3, near SB3's 2,048) and
``batch_size=L`` (16 minibatches, near SB3's 32 of 64 steps).

``sac-wp`` — the same SAC on waypoints, adjusted for T-step episodes: ``gamma=1`` (the
return over a fixed handful of waypoints is the objective, as for the bandit),
``learning_starts=10 T`` (ten random trajectories), ``batch_size=64`` (a few hundred episodes
give only ~10³ transitions), ``gradient_steps=4`` (update-to-data ratio 4: one waypoint step
carries S simulator steps, and UTD 1 would leave SAC ~10³ updates over a whole benchmark;
4 stays well inside the range where SAC without critic ensembles is stable),
``buffer_size=100_000``.

``ppo-wp`` — the same PPO on waypoints: ``gamma=1``, ``n_steps=16 T`` (16 trajectories per
update, as ``ppo``), ``batch_size=4 T`` (4 minibatches of 4 trajectories), the rest as ``ppo``.

``reward_scale`` multiplies the reward the learner sees (records keep the env's reward):
1 for low-level agents, ``1/S`` for waypoint agents, whose step reward sums S low-level
rewards — so every learner sees step rewards of the same size (Meta-World's are ≤ 10), and
the success bonus keeps its weight relative to the return (the scale is uniform).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from waypoint_rl.baselines.base import LibraryAgent, resolve_config
from waypoint_rl.baselines.tasks import TaskSpec

#: SB3's ``learn`` runs until the agent closes; ``train`` pauses it episode-exactly.
_FOREVER = 2**62

#: name -> (algorithm, view)
SB3_AGENTS: dict[str, tuple[str, str]] = {
    "sac": ("sac", "lowlevel"),
    "ppo": ("ppo", "lowlevel"),
    "sac-wp": ("sac", "waypoint"),
    "ppo-wp": ("ppo", "waypoint"),
}


def default_config(name: str, task: TaskSpec) -> dict[str, Any]:
    """The hyperparameters of SB3 agent ``name`` on ``task`` (see the module docstring)."""
    algo, view = SB3_AGENTS[name]
    t, s = task.num_waypoints, task.steps_per_waypoint
    ep = task.episode_steps if view == "lowlevel" else t  # env steps per episode
    if algo == "sac":
        cfg: dict[str, Any] = {
            "learning_rate": 3e-4,
            "buffer_size": 300_000,
            "learning_starts": 5 * ep,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.99,
            "train_freq": 1,
            "gradient_steps": 1,
            "ent_coef": "auto",
            "target_entropy": "auto",
            "target_update_interval": 1,
            "net_arch": [256, 256],
            "activation_fn": "relu",
        }
        if view == "waypoint":
            cfg.update(
                learning_starts=10 * ep,
                buffer_size=100_000,
                batch_size=64,
                gamma=1.0,
                gradient_steps=4,
            )
    else:
        cfg = {
            "learning_rate": 3e-4,
            "n_steps": 16 * ep,
            "batch_size": ep if view == "lowlevel" else 4 * ep,
            "n_epochs": 10,
            "gamma": 0.99 if view == "lowlevel" else 1.0,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "vf_coef": 0.5,
            "max_grad_norm": 0.5,
            "normalize_advantage": True,
            "clip_range_vf": None,
            "target_kl": None,
            "net_arch": [64, 64],
            "activation_fn": "tanh",
            "log_std_init": 0.0,
        }
    cfg["reward_scale"] = 1.0 if view == "lowlevel" else 1.0 / s
    return cfg


def _activation(name: str) -> type:
    import torch.nn as nn

    table = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
    if name not in table:
        raise ValueError(f"overrides: activation_fn: expected one of {list(table)}, got {name!r}")
    return table[name]


class SB3Agent(LibraryAgent):
    """An SB3 SAC or PPO agent on the low-level or the waypoint view (see the module
    docstring). ``model`` is the SB3 algorithm (``model.predict`` etc. work as usual).
    """

    def __init__(
        self, name: str, task: TaskSpec, seed: int, overrides: dict[str, Any] | None = None
    ) -> None:
        from stable_baselines3 import PPO, SAC
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        algorithm, view = SB3_AGENTS[name]
        cfg = resolve_config(name, default_config(name, task), overrides)
        super().__init__(name, task, seed, cfg, view)
        self.algorithm = algorithm
        self._venv = DummyVecEnv([lambda: Monitor(self.training_env())])
        common = {"policy": "MlpPolicy", "env": self._venv, "seed": self.seed, "device": "cpu"}
        try:
            with self._rng:
                if algorithm == "sac":
                    self.model: Any = SAC(
                        learning_rate=cfg["learning_rate"],
                        buffer_size=int(cfg["buffer_size"]),
                        learning_starts=int(cfg["learning_starts"]),
                        batch_size=int(cfg["batch_size"]),
                        tau=cfg["tau"],
                        gamma=cfg["gamma"],
                        train_freq=int(cfg["train_freq"]),
                        gradient_steps=int(cfg["gradient_steps"]),
                        ent_coef=cfg["ent_coef"],
                        target_entropy=cfg["target_entropy"],
                        target_update_interval=int(cfg["target_update_interval"]),
                        policy_kwargs={
                            "net_arch": list(cfg["net_arch"]),
                            "activation_fn": _activation(cfg["activation_fn"]),
                        },
                        **common,
                    )
                else:
                    self.model = PPO(
                        learning_rate=cfg["learning_rate"],
                        n_steps=int(cfg["n_steps"]),
                        batch_size=int(cfg["batch_size"]),
                        n_epochs=int(cfg["n_epochs"]),
                        gamma=cfg["gamma"],
                        gae_lambda=cfg["gae_lambda"],
                        clip_range=cfg["clip_range"],
                        ent_coef=cfg["ent_coef"],
                        vf_coef=cfg["vf_coef"],
                        max_grad_norm=cfg["max_grad_norm"],
                        normalize_advantage=bool(cfg["normalize_advantage"]),
                        clip_range_vf=cfg["clip_range_vf"],
                        target_kl=cfg["target_kl"],
                        policy_kwargs={
                            "net_arch": list(cfg["net_arch"]),
                            "activation_fn": _activation(cfg["activation_fn"]),
                            "log_std_init": float(cfg["log_std_init"]),
                        },
                        **common,
                    )
        except (AssertionError, TypeError, ValueError) as err:
            self._venv.close()
            raise ValueError(f"overrides: {name}: {err}") from None

    def _learn(self) -> None:
        self.model.learn(total_timesteps=_FOREVER, log_interval=None, progress_bar=False)

    def _act(self, obs: Any) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return action

    def _close_training(self) -> None:
        self._venv.close()
