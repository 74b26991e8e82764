"""``ours`` and ``ours-paper``: the waypoint learner (:class:`waypoint_rl.ThompsonEnsemble`)
behind the benchmark interface — ``ours`` with this package's default method, ``ours-paper``
with ``method="paper"`` (the paper's Algorithm 1 and the authors' schedule).

Hyperparameters: the method's (``waypoint_rl.agent.default_settings(method)``: ensembles of
10 × 2×128, Adam 1e-3, 100 steps of minibatch 30 per episode, 5 maximiser starts, …), with
the schedule scaled to the budget (:func:`waypoint_rl.agent.scaled_schedule`). The authors
give each waypoint 200 episodes — uniform random below 75, Thompson sampling below 100, the
mean with exploration noise below 175, random member resets during the first 100 — so under
``"paper"`` a budget of K episodes gives each of the T waypoints ``E = K // T`` episodes with
``random_episodes = round(0.375 E)``, ``thompson_episodes = round(0.5 E)``,
``noise_episodes = round(0.875 E)`` and ``reset_until = round(0.5 E)``. The ``K mod T``
episodes left over run the finished plan (the learner only counts them).

Training follows Algorithm 1: while waypoint i is learned an episode executes the first i
waypoints (frozen, re-planned for its start state) and the one being learned, so its
``low_level_steps`` are ``i * steps_per_waypoint``. Evaluation runs full episodes of T
waypoints from the ensemble means; waypoints not learned yet (an evaluation mid-training)
hold the last planned one's workspace position and gripper (as near as a later waypoint's
anchor box allows), so every evaluation episode has the task's length.

The budget comes from ``make_agent(..., budget=K)`` (or ``overrides={"budget": K}``; an
``episodes_per_waypoint`` override sizes the schedule directly); without one, the first
``train(K)`` call sizes it. ``num_envs`` (default 1) trains on a Gymnasium vector env of
that many copies of the task (``vectorization``: "async", one process each, or "sync"),
planning and observing that many episodes a round (``ThompsonEnsemble`` on a vector env);
evaluation always runs on one env.

Example:
    >>> agent = make_agent("ours", task, seed=0, budget=400)   # 200 episodes per waypoint at T=2
    >>> agent.train(400)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from waypoint_rl.agent import default_settings, scaled_schedule
from waypoint_rl.baselines.base import BenchAgent, check_count, resolve_config, run_evaluation
from waypoint_rl.baselines.tasks import TaskSpec, make_waypoint_env
from waypoint_rl.baselines.types import EpisodeRecord

#: How ``ours`` steps its training env (overrides beside the learner's settings): one env,
#: or a vector env of ``num_envs`` sub-envs, each round planning that many episodes at once.
_VECTOR: dict[str, Any] = {"num_envs": 1, "vectorization": "async"}


def hyperparameter_names(method: str = "default") -> list[str]:
    """The keys the ``ours`` agent (``method="paper"``: ``ours-paper``) takes in
    ``overrides``, sorted: the learner's settings the agent does not set itself, the vector
    env's (``num_envs``, ``vectorization``) and ``budget``."""
    return sorted({**default_settings(method), **_VECTOR, "budget": None})


def greedy_plan(agent: Any, env: Any, context: Any, num_waypoints: int) -> list[np.ndarray]:
    """The ``num_waypoints`` normalised waypoints ``agent`` (a ThompsonEnsemble) executes
    greedily from ``context`` on ``env``: its ensemble means, then, for waypoints not
    learned yet, the last planned one held in workspace coordinates (see the module
    docstring); float32, clipped to [-1, 1]."""
    traj = list(agent.plan(np.asarray(context), explore=False))
    if len(traj) < num_waypoints:  # hold the last waypoint (in workspace coordinates)
        held = env.get_wrapper_attr("to_waypoint")(traj[-1], index=len(traj) - 1)
        to_action = env.get_wrapper_attr("to_action")
        traj += [to_action(held, index=j) for j in range(len(traj), num_waypoints)]
    return [np.clip(a, -1.0, 1.0).astype(np.float32) for a in traj]


class OursAgent(BenchAgent):
    """The Thompson-ensemble agent on :func:`make_waypoint_env` (see the module docstring)."""

    name = "ours"
    plans_waypoints = True

    def __init__(
        self,
        task: TaskSpec,
        seed: int,
        overrides: dict[str, Any] | None = None,
        budget: int | None = None,
        method: str = "default",
    ) -> None:
        super().__init__(task, seed)
        self.method = method
        self.name = "ours" if method == "default" else f"ours-{method}"
        # Check the keys now; the values are resolved once the budget is known.
        resolve_config(self.name, dict.fromkeys(hyperparameter_names(method)), overrides)
        self._overrides = dict(overrides or {})
        if budget is not None and "budget" not in self._overrides:
            self._overrides["budget"] = budget
        self.agent: Any = None
        self.env: Any = None
        self._eval_env: Any = None
        self.config: dict[str, Any] = {"budget": self._overrides.get("budget")}
        if self._overrides.get("budget") is not None or "episodes_per_waypoint" in self._overrides:
            self._build(self._overrides.get("budget"))

    def _build(self, budget: int | None) -> None:
        from waypoint_rl import ThompsonEnsemble

        t = self.task.num_waypoints
        if "episodes_per_waypoint" in self._overrides:
            e = check_count("episodes_per_waypoint", self._overrides["episodes_per_waypoint"])
        else:
            budget = check_count("budget", budget)
            e = self.task.waypoint_config.per_waypoint(budget)
        if e < 1:
            raise ValueError(
                f"budget: {budget} episodes cannot give each of the {t} waypoints one episode"
            )
        defaults = {
            **default_settings(self.method),
            **scaled_schedule(e, self.method),
            **_VECTOR,
            "budget": budget,
        }
        cfg = resolve_config(self.name, defaults, self._overrides)
        cfg["hidden"] = [int(h) for h in cfg["hidden"]]
        settings = {k: v for k, v in cfg.items() if k != "budget" and k not in _VECTOR}
        self.env = self._train_env(cfg["num_envs"], cfg["vectorization"])
        try:
            self.agent = ThompsonEnsemble(self.env, seed=self.seed, method=self.method, **settings)
        except (TypeError, ValueError) as err:
            self.env.close()
            self.env = None
            raise ValueError(f"overrides: {err}") from None
        self.config = {**cfg, "method": self.method}

    def _train_env(self, num_envs: Any, vectorization: Any) -> Any:
        """The training env: the task's waypoint env, or with ``num_envs`` K > 1 a Gymnasium
        vector env of K of them ("async": one process each, or "sync")."""
        k = check_count("num_envs", num_envs)
        if k < 1:
            raise ValueError(f"overrides: num_envs: expected a positive integer, got {k}")
        if vectorization not in ("async", "sync"):
            raise ValueError(
                f"overrides: vectorization: expected 'async' or 'sync', got {vectorization!r}"
            )
        if k == 1:
            return make_waypoint_env(self.task, self.seed)
        import gymnasium as gym

        task, seed = self.task, self.seed
        fns = [lambda: make_waypoint_env(task, seed) for _ in range(k)]
        if vectorization == "sync":
            return gym.vector.SyncVectorEnv(fns)
        return gym.vector.AsyncVectorEnv(fns, context="spawn")

    def train(
        self, episodes: int, on_episode: Callable[[EpisodeRecord], None] | None = None
    ) -> None:
        episodes = check_count("episodes", episodes)
        if self.agent is None:
            self._build(episodes)
        if episodes == 0:
            return
        hook = self._record(on_episode)

        def row_hook(row: dict[str, Any]) -> None:
            hook(
                EpisodeRecord(
                    episode=int(row["episode"]),
                    ret=float(row["return"]),
                    success=bool(row["success"]),
                    low_level_steps=int(row["low_level_steps"]),
                )
            )

        self.agent.learn(total_episodes=episodes, on_episode=row_hook, reset_num_timesteps=False)

    def evaluate(self, episodes: int, seed: int) -> dict[str, Any]:
        if self.agent is None:
            raise RuntimeError("evaluate: call train() first (the schedule is sized by it)")
        if self._eval_env is None:
            self._eval_env = make_waypoint_env(self.task, self.seed)
        env = self._eval_env
        plan: list[np.ndarray] = []

        def act(obs: Any, info: dict[str, Any], t: int) -> np.ndarray:
            if t == 0:
                plan[:] = greedy_plan(self.agent, env, info["context"], self.task.num_waypoints)
            return plan[t]

        return run_evaluation(self._eval_env, act, episodes, seed)

    def save_model(self, path: Any) -> Any:
        """The trained :class:`~waypoint_rl.ThompsonEnsemble`, saved to ``path`` (``.zip``)."""
        if self.agent is None:
            raise RuntimeError("save_model: call train() first (the schedule is sized by it)")
        return self.agent.save(path)

    def close(self) -> None:
        for env in (self.env, self._eval_env):
            if env is not None:
                env.close()
        self.env = self._eval_env = None
