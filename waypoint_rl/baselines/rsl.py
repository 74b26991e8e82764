"""rsl-rl-lib baselines: its PPO through ``OnPolicyRunner`` on low-level actions
(``rsl-ppo``) and on waypoints (``rsl-ppo-wp``), plus :class:`GymnasiumVecEnv`, the rsl-rl
``VecEnv`` over Gymnasium envs that rsl-rl does not ship.

The adapter follows rsl-rl 5.5's contract (``rsl_rl.env.VecEnv``): observations as a
``TensorDict`` with one group, ``"policy"`` (float32, batch ``[num_envs]``); ``step`` returns
``(obs, rewards, dones, extras)`` with the reset observation already in ``obs`` for envs
whose episode ended (same-step autoreset, Gymnasium's ``AutoresetMode.SAME_STEP``),
``dones = terminated | truncated`` and ``extras["time_outs"] = truncated & ~terminated``
(PPO bootstraps the value on those); actions are clipped to the action space (rsl-rl's
Gaussian policy is unbounded).

Hyperparameters and why (L: low-level steps per episode, T: waypoints per episode, S: steps
per waypoint) — rsl-rl's own defaults (``PPO``: ``learning_rate=1e-3`` with the ``adaptive``
KL schedule, ``desired_kl=0.01``, ``num_learning_epochs=5``, ``num_mini_batches=4``,
``clip_param=0.2``, ``gamma=0.99``, ``lam=0.95``, ``value_loss_coef=1``,
``entropy_coef=0.01``, ``max_grad_norm=1``, clipped value loss, Adam, advantages
normalised over the whole rollout; ``MLPModel`` actor and critic
of ``[256, 256, 256]`` ELU, Gaussian actions with a learned state-independent std from
``init_std=1``, no observation normalisation), as robotics users know them, except what one
CPU env needs: ``num_envs=1`` (the envs step one after another on a CPU anyway; a budget
must be a multiple of ``num_envs``, whose episodes end together) and
``num_steps_per_env=16 L`` — 16 episodes per update, the rollout of the SB3 ``ppo``
(rsl-rl's usual 24 steps assume thousands of GPU envs).

``rsl-ppo-wp``: ``num_steps_per_env=16 T``, ``gamma=1`` (the return over a fixed handful of
waypoints is the objective) and ``reward_scale=1/S`` (one waypoint's reward sums S low-level
rewards; the learner sees the mean, records keep the env's reward), the rest as ``rsl-ppo``.

Example:
    >>> import gymnasium as gym
    >>> vec = GymnasiumVecEnv([lambda: gym.make("Pendulum-v1")] * 2, max_episode_length=200)
    >>> obs = vec.get_observations()             # TensorDict {"policy": (2, 3)}
    >>> obs, rew, dones, extras = vec.step(torch.zeros(2, 1))
"""

from __future__ import annotations

import contextlib
import copy
import io
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from waypoint_rl.baselines.base import LibraryAgent, check_count, resolve_config
from waypoint_rl.baselines.tasks import TaskSpec

#: rsl-rl's ``learn`` runs until the agent closes; ``train`` pauses it episode-exactly.
_FOREVER = 2**62


class GymnasiumVecEnv(VecEnv):
    """rsl-rl's ``VecEnv`` over Gymnasium envs with flat ``Box`` spaces, stepped by a
    ``gymnasium.vector.SyncVectorEnv`` in same-step autoreset mode (see the module
    docstring).

    Args:
        env_fns: one callable per env.
        max_episode_length: the envs' episode length (rsl-rl reads it only for
            ``learn(init_at_random_ep_len=True)``).
        seed: the envs are reset with ``seed + i`` on the first ``get_observations``/
            ``reset``; None leaves them unseeded.
        device: the torch device of the returned tensors.
        cfg: stored as ``self.cfg`` (rsl-rl's logger records it).
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        max_episode_length: int,
        seed: int | None = None,
        device: str = "cpu",
        cfg: dict[str, Any] | None = None,
    ) -> None:
        self.envs = gym.vector.SyncVectorEnv(
            list(env_fns), autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
        )
        obs_space, act_space = self.envs.single_observation_space, self.envs.single_action_space
        for what, space in (("observation", obs_space), ("action", act_space)):
            if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
                self.envs.close()
                raise TypeError(f"env_fns: expected flat Box {what} spaces, got {space}")
        self.num_envs = self.envs.num_envs
        self.num_actions = int(act_space.shape[0])
        self.max_episode_length = int(max_episode_length)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self.device = device
        self.cfg = dict(cfg or {})
        self._low = act_space.low.astype(np.float32)
        self._high = act_space.high.astype(np.float32)
        self._action_dtype = act_space.dtype
        self._seed = seed
        self._obs: TensorDict | None = None

    def _wrap(self, obs: np.ndarray) -> TensorDict:
        policy = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        return TensorDict({"policy": policy}, batch_size=[self.num_envs], device=self.device)

    def reset(self, seed: int | None = None) -> TensorDict:
        """Reset every env (with ``seed + i`` when given) and return the observations."""
        obs, _ = self.envs.reset(seed=seed)
        self.episode_length_buf.zero_()
        self._obs = self._wrap(obs)
        return self._obs

    def get_observations(self) -> TensorDict:
        if self._obs is None:
            return self.reset(seed=self._seed)
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if self._obs is None:
            self.get_observations()
        a = np.clip(actions.detach().cpu().numpy().astype(np.float32), self._low, self._high)
        obs, rewards, terminated, truncated, _ = self.envs.step(a.astype(self._action_dtype))
        dones = np.logical_or(terminated, truncated)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(dones, device=self.device)] = 0
        self._obs = self._wrap(obs)
        extras = {
            "time_outs": torch.as_tensor(
                np.logical_and(truncated, ~np.asarray(terminated)),
                dtype=torch.float32,
                device=self.device,
            )
        }
        return (
            self._obs,
            torch.as_tensor(np.asarray(rewards, dtype=np.float32), device=self.device),
            torch.as_tensor(dones, dtype=torch.long, device=self.device),
            extras,
        )

    def close(self) -> None:
        self.envs.close()


#: name -> view
RSL_AGENTS: dict[str, str] = {"rsl-ppo": "lowlevel", "rsl-ppo-wp": "waypoint"}


def default_config(name: str, task: TaskSpec) -> dict[str, Any]:
    """The hyperparameters of rsl-rl agent ``name`` on ``task`` (see the module docstring)."""
    view = RSL_AGENTS[name]
    ep = task.episode_steps if view == "lowlevel" else task.num_waypoints
    return {
        "num_envs": 1,
        "num_steps_per_env": 16 * ep,
        "learning_rate": 1e-3,
        "schedule": "adaptive",
        "desired_kl": 0.01,
        "num_learning_epochs": 5,
        "num_mini_batches": 4,
        "clip_param": 0.2,
        "gamma": 0.99 if view == "lowlevel" else 1.0,
        "lam": 0.95,
        "value_loss_coef": 1.0,
        "entropy_coef": 0.01,
        "max_grad_norm": 1.0,
        "use_clipped_value_loss": True,
        "normalize_advantage_per_mini_batch": False,
        "optimizer": "adam",
        "actor_hidden_dims": [256, 256, 256],
        "critic_hidden_dims": [256, 256, 256],
        "activation": "elu",
        "init_std": 1.0,
        "obs_normalization": False,
        "reward_scale": 1.0 if view == "lowlevel" else 1.0 / task.steps_per_waypoint,
    }


def train_cfg(cfg: dict[str, Any]) -> dict[str, Any]:
    """The ``OnPolicyRunner`` configuration for the flat hyperparameters ``cfg``."""
    model = {
        "class_name": "rsl_rl.models:MLPModel",
        "activation": cfg["activation"],
        "obs_normalization": bool(cfg["obs_normalization"]),
    }
    return {
        "num_steps_per_env": int(cfg["num_steps_per_env"]),
        "save_interval": _FOREVER,
        "check_for_nan": True,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": "rsl_rl.algorithms:PPO",
            **{
                k: cfg[k]
                for k in (
                    "learning_rate",
                    "schedule",
                    "desired_kl",
                    "num_learning_epochs",
                    "num_mini_batches",
                    "clip_param",
                    "gamma",
                    "lam",
                    "value_loss_coef",
                    "entropy_coef",
                    "max_grad_norm",
                    "use_clipped_value_loss",
                    "normalize_advantage_per_mini_batch",
                    "optimizer",
                )
            },
            "rnd_cfg": None,
            "symmetry_cfg": None,
        },
        "actor": {
            **model,
            "hidden_dims": list(cfg["actor_hidden_dims"]),
            "distribution_cfg": {
                "class_name": "rsl_rl.modules:GaussianDistribution",
                "init_std": float(cfg["init_std"]),
                "std_type": "scalar",
            },
        },
        "critic": {**model, "hidden_dims": list(cfg["critic_hidden_dims"])},
    }


class RslPPOAgent(LibraryAgent):
    """rsl-rl PPO (``OnPolicyRunner``) on the low-level or the waypoint view (see the module
    docstring). ``runner`` is the rsl-rl runner, ``vec_env`` its :class:`GymnasiumVecEnv`,
    ``train_cfg`` the runner's configuration.
    """

    def __init__(
        self, name: str, task: TaskSpec, seed: int, overrides: dict[str, Any] | None = None
    ) -> None:
        from rsl_rl.runners import OnPolicyRunner

        cfg = resolve_config(name, default_config(name, task), overrides)
        n = check_count("num_envs", cfg["num_envs"])
        if n < 1:
            raise ValueError("overrides: num_envs must be >= 1")
        per_batch = int(cfg["num_steps_per_env"]) * n // max(int(cfg["num_mini_batches"]), 1)
        if per_batch < 2:
            raise ValueError(
                f"overrides: num_steps_per_env x num_envs / num_mini_batches = {per_batch}: PPO "
                f"needs minibatches of at least 2 transitions (advantages are normalised)"
            )
        super().__init__(name, task, seed, cfg, RSL_AGENTS[name], num_envs=n)
        length = task.episode_steps if self.view == "lowlevel" else task.num_waypoints
        self.vec_env = GymnasiumVecEnv(
            [self.training_env] * n,
            max_episode_length=length,
            seed=self.seed,
            cfg={"task": task.to_dict()},
        )
        self.train_cfg = train_cfg(cfg)
        try:
            with self._rng, contextlib.redirect_stdout(io.StringIO()):
                # rsl-rl prints the models and observation groups while it builds them.
                self.runner = OnPolicyRunner(
                    self.vec_env, copy.deepcopy(self.train_cfg), log_dir=None, device="cpu"
                )
        except (TypeError, ValueError, KeyError) as err:
            self.vec_env.close()
            raise ValueError(f"overrides: {name}: {err}") from None
        # Not get_inference_policy(): its eval_mode() would outlast an evaluation and stop
        # the training normalisers from updating.
        self._policy = self.runner.alg.get_policy()

    def _learn(self) -> None:
        self.runner.learn(num_learning_iterations=_FOREVER)

    def _act(self, obs: Any) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
        with torch.inference_mode():
            a = self._policy(TensorDict({"policy": x}, batch_size=[1]))  # the mean action
        space = self._eval_env.action_space  # type: ignore[union-attr]
        return np.clip(a[0].numpy(), space.low, space.high).astype(space.dtype)

    def _close_training(self) -> None:
        self.vec_env.close()
