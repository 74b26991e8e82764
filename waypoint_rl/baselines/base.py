"""The one interface every benchmark agent — ours and the baselines — is run through.

An agent is made for a :class:`~waypoint_rl.baselines.tasks.TaskSpec` and a seed, trains for
exactly a number of env episodes (calls add up: ``train(a); train(b)`` is ``train(a + b)``),
reports each training episode as an :class:`EpisodeRecord`, and evaluates its deterministic
policy on seeded episodes (:func:`run_evaluation`, by :func:`waypoint_rl.evaluation.evaluate`).

Example:
    >>> from waypoint_rl.baselines import AGENTS, TaskSpec, make_agent
    >>> task = TaskSpec("metaworld", "push-v3", num_waypoints=2, success_bonus=100.0)
    >>> with make_agent("sac", task, seed=0) as agent:
    ...     agent.train(20, on_episode=print)   # {'episode': 0, 'ret': ..., 'success': ...}
    ...     result = agent.evaluate(10, seed=1_000_000)
    >>> result["success_rate"], agent.config["learning_starts"]

Agents (:data:`~waypoint_rl.baselines.registry.AGENTS`, made by
:func:`~waypoint_rl.baselines.registry.make_agent`): ``ours`` (the Thompson-ensemble bandit
on the waypoint env); ``sac`` / ``ppo`` (Stable-Baselines3 on low-level actions); ``sac-wp``
/ ``ppo-wp`` (SB3 on the waypoint env); ``rsl-ppo`` / ``rsl-ppo-wp`` (rsl-rl-lib's PPO,
low-level / waypoints). This module imports none of them: the registry does, lazily.
Each module documents its hyperparameters and why; ``agent.config`` holds every value used,
and ``overrides`` changes any of them (unknown keys raise ``ValueError``).
"""

from __future__ import annotations

import abc
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from waypoint_rl.baselines.recording import EpisodeRecorder, GlobalRng, PausableTraining
from waypoint_rl.baselines.tasks import TaskSpec, make_lowlevel_env, make_waypoint_env
from waypoint_rl.baselines.types import EpisodeRecord
from waypoint_rl.evaluation import Episode, check_count, evaluate

__all__ = [
    "BenchAgent",
    "EpisodeRecord",
    "LibraryAgent",
    "TaskSpec",
    "check_count",
    "make_lowlevel_env",
    "make_waypoint_env",
    "run_evaluation",
]

#: ``act(obs, info, t)``: the deterministic action at step ``t`` of an episode (``info`` is
#: the reset info at ``t == 0``, the last step's info afterwards).
Policy = Callable[[Any, dict[str, Any], int], np.ndarray]


class BenchAgent(abc.ABC):
    """An agent as the benchmark runs it.

    Attributes:
        name: the agent's name in ``AGENTS`` (``"ours"``, ``"sac"``, …).
        config: JSON-able; every hyperparameter actually used.
        task: the :class:`TaskSpec` it trains on; ``seed``: its seed.
        history: the :class:`EpisodeRecord` of every training episode so far.

    Use it as a context manager (or call :meth:`close`): library baselines keep a paused
    training thread and envs open between ``train`` calls.
    """

    name: str
    config: dict[str, Any]
    #: Whether the agent plans waypoints that :meth:`save_model` can save, so that the
    #: benchmark runner can render its greedy plan as a frame strip (``ours``,
    #: ``ours-paper``; :mod:`waypoint_rl.bench.strips`).
    plans_waypoints: ClassVar[bool] = False

    def __init__(self, task: TaskSpec, seed: int) -> None:
        self.task = task
        self.seed = int(seed)
        self.history: list[EpisodeRecord] = []

    @property
    def episodes_trained(self) -> int:
        """Training episodes so far."""
        return len(self.history)

    @abc.abstractmethod
    def train(
        self, episodes: int, on_episode: Callable[[EpisodeRecord], None] | None = None
    ) -> None:
        """Train for exactly ``episodes`` more env episodes of the task (a trajectory of
        ``num_waypoints`` waypoints for waypoint agents; ``num_waypoints *
        steps_per_waypoint`` low-level steps for low-level agents); ``on_episode`` gets each
        episode's record as it ends."""

    @abc.abstractmethod
    def evaluate(self, episodes: int, seed: int) -> dict[str, Any]:
        """The deterministic policy on ``episodes`` episodes, episode ``i`` reset with seed
        ``seed + i`` (the same start states for every agent of a task and agent seed).
        Returns ``success_rate``, ``mean_return``, ``successes`` and ``returns`` (per
        episode), ``low_level_steps`` (mean per episode) and ``episodes``. Training is not
        affected."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release threads and envs (idempotent)."""

    def save_model(self, path: str | os.PathLike) -> Path:
        """Save the trained waypoint learner to ``path`` (a ``.zip`` that
        :meth:`waypoint_rl.ThompsonEnsemble.load` reads) and return the path written; only
        agents with :attr:`plans_waypoints` can."""
        raise NotImplementedError(f"{self.name}: plans no waypoints, so it saves no model")

    def __enter__(self) -> BenchAgent:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} on {self.task.name}, seed {self.seed}>"

    # ---------------------------------------------------------------- shared helpers
    def _record(
        self, on_episode: Callable[[EpisodeRecord], None] | None
    ) -> Callable[[EpisodeRecord], None]:
        """A hook that renumbers an env-level record by this agent's history, stores it and
        passes it on."""

        def hook(rec: EpisodeRecord) -> None:
            out = EpisodeRecord(
                episode=len(self.history),
                ret=float(rec["ret"]),
                success=bool(rec["success"]),
                low_level_steps=int(rec["low_level_steps"]),
            )
            self.history.append(out)
            if on_episode is not None:
                on_episode(out)

        return hook


class LibraryAgent(BenchAgent):
    """A library's training loop (SB3's ``learn``, rsl-rl's ``OnPolicyRunner.learn``) behind
    the interface: the loop runs in a :class:`PausableTraining` worker on envs made by
    :meth:`training_env` (recorded, with the learner's reward scale), paused episode-exactly;
    the global random generators it draws from are this agent's own (:class:`GlobalRng`).
    Subclasses build the library objects and implement :meth:`_learn`, :meth:`_act` and
    :meth:`_close_training`.

    ``on_episode`` callbacks run in the training thread while ``train`` waits for it; an
    exception there (or in the library) is raised from ``train`` and ends training.
    """

    def __init__(
        self,
        name: str,
        task: TaskSpec,
        seed: int,
        config: dict[str, Any],
        view: str,
        num_envs: int = 1,
    ) -> None:
        super().__init__(task, seed)
        self.name = name
        self.config = config
        self.view = view
        self._make_env = make_lowlevel_env if view == "lowlevel" else make_waypoint_env
        self._training = PausableTraining(self._learn, name=f"{name}-training", multiple=num_envs)
        self._hook: Callable[[EpisodeRecord], None] | None = None
        self._eval_env: gym.Env | None = None
        self._rng = GlobalRng(self.seed)
        self._closed = False

    def training_env(self) -> gym.Env:
        """A training env of the agent's view: recorded, paused by the budget, rewards
        multiplied by ``config["reward_scale"]`` after recording."""
        rec = EpisodeRecorder(
            self._make_env(self.task, self.seed),
            on_episode=self._episode_finished,
            before_episode=self._training.before_episode,
        )
        return scale_reward(rec, float(self.config["reward_scale"]))

    def _episode_finished(self, rec: EpisodeRecord) -> None:
        self._training.episode_finished()
        if self._hook is not None:
            self._hook(rec)

    @abc.abstractmethod
    def _learn(self) -> None:
        """The library's training call; it runs until the agent is closed."""

    @abc.abstractmethod
    def _act(self, obs: Any) -> np.ndarray:
        """The deterministic action for one observation of the evaluation env."""

    @abc.abstractmethod
    def _close_training(self) -> None:
        """Close the library's training envs."""

    def train(
        self, episodes: int, on_episode: Callable[[EpisodeRecord], None] | None = None
    ) -> None:
        episodes = check_count("episodes", episodes)
        self._hook = self._record(on_episode)
        try:
            with self._rng:
                self._training.run(episodes)
        finally:
            self._hook = None

    def evaluate(self, episodes: int, seed: int) -> dict[str, Any]:
        if self._eval_env is None:
            self._eval_env = self._make_env(self.task, self.seed)
        with self._rng:
            return run_evaluation(
                self._eval_env, lambda obs, info, t: self._act(obs), episodes, seed
            )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._training.close()
        self._close_training()
        if self._eval_env is not None:
            self._eval_env.close()
            self._eval_env = None


def scale_reward(env: gym.Env, scale: float) -> gym.Env:
    """``env`` with rewards multiplied by ``scale`` (itself when ``scale == 1``)."""
    if scale == 1.0:
        return env
    return gym.wrappers.TransformReward(env, lambda r: float(r) * scale)


def resolve_config(
    agent: str, defaults: Mapping[str, Any], overrides: Mapping[str, Any] | None
) -> dict[str, Any]:
    """``defaults`` updated by ``overrides``; unknown keys raise ``ValueError`` listing the
    agent's hyperparameters."""
    if overrides is None:
        overrides = {}
    if not isinstance(overrides, Mapping):
        raise ValueError(f"overrides: expected a dict or None, got {type(overrides).__name__}")
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise ValueError(
            f"overrides: unknown key(s) {unknown} for agent {agent!r}; its hyperparameters are "
            f"{sorted(defaults)}"
        )
    out = dict(defaults)
    out.update(overrides)
    return out


def run_evaluation(env: Any, act: Policy, episodes: int, seed: int) -> dict[str, Any]:
    """:func:`waypoint_rl.evaluation.evaluate` of the policy ``act`` on ``env``: episode ``i``
    reset with seed ``seed + i`` and stepped until it terminates or truncates, recorded by
    an :class:`EpisodeRecorder` like training episodes are. Returns the dict
    :meth:`BenchAgent.evaluate` documents."""
    rec = EpisodeRecorder(env)

    def play(episode_seed: int) -> Episode:
        obs, info = rec.reset(seed=episode_seed)
        t, done = 0, False
        while not done:
            obs, _, terminated, truncated, info = rec.step(act(obs, info, t))
            t += 1
            done = terminated or truncated
        last = rec.records[-1]
        return Episode(last["ret"], last["success"], last["low_level_steps"])

    result = evaluate(play, episodes, seed)
    return {
        "episodes": result.episodes,
        "success_rate": result.success_rate,
        "mean_return": result.mean_return,
        "successes": result.successes,
        "returns": result.returns,
        "low_level_steps": result.mean_low_level_steps,
    }
