"""The Thompson-ensemble agent with the Stable-Baselines3 surface: the method of Mehta,
Habibian and Losey, "Waypoint-Based Reinforcement Learning for Robot Manipulation Tasks"
(2024), Algorithm 1 (``docs/method.md``).

``ThompsonEnsemble`` wraps the Rust learner (:class:`waypoint_rl.SequentialBandit`) and
drives a :class:`~waypoint_rl.envs.WaypointEnv` or :class:`~waypoint_rl.envs.BanditEnv`:
every episode it reads the context at reset, plans a trajectory (frozen waypoints from their
ensemble means, the waypoint being learned by the schedule: random, Thompson sampling, mean
with noise, mean), executes it, and observes the return.

Example:
    >>> import gymnasium as gym, waypoint_rl
    >>> from waypoint_rl import ThompsonEnsemble
    >>> env = gym.make("waypoint_rl/MetaWorld-reach-v3", num_waypoints=1)
    >>> agent = ThompsonEnsemble(env, episodes_per_waypoint=100, random_episodes=20, seed=0)
    >>> agent.learn(total_episodes=100, callback=lambda local, glob: True)
    >>> agent.save("reach_agent.zip")
    >>> agent = ThompsonEnsemble.load("reach_agent.zip", env=env)
    >>> # with the "sb3" extra (pip install "waypoint_rl[sb3]"): SB3's tools take it too
    >>> from stable_baselines3.common.evaluation import evaluate_policy
    >>> mean_return, std_return = evaluate_policy(agent, env, n_eval_episodes=10)

Stable-Baselines3 is optional. Without it, ``learn``, ``predict``, ``save``, ``load`` and
plain-function callbacks work as with it, and the logger is a small built-in one (``record``,
``dump``; printed with ``verbose``); SB3 callback objects, ``get_env`` (a ``DummyVecEnv``)
and ``tensorboard_log`` need the ``sb3`` extra and say so when it is missing. With SB3
installed, callbacks, the logger and ``evaluate_policy`` are SB3's own.

Saved file format (``save``/``load``): a zip archive (each member CRC-checked) holding
``agent.json`` — format name and version, settings, the env's shape (waypoints, context
parts and bounds), counters and package versions, plain JSON — and ``bandit.bin``, the
learner in the engine's versioned, checksummed byte format. Loading executes nothing (no
pickle); a truncated, corrupted or foreign file raises ``ValueError``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import sys
import tempfile
import threading
import time
import zipfile
import zlib
from collections import deque
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from waypoint_rl._core import SequentialBandit
from waypoint_rl._extras import available, install_hint, require
from waypoint_rl.config import is_count, real_array
from waypoint_rl.envs import learner_spec_of
from waypoint_rl.robots import ObsPart

FORMAT = "waypoint_rl.ThompsonEnsemble"
#: Version of the agent file format (``agent.json`` in the zip); the learner inside has its
#: own, ``waypoint_rl.STATE_FORMAT_VERSION``.
AGENT_FORMAT_VERSION = 1

#: The learner's settings the agent sets itself, from its env and its seed.
_OWN_SETTINGS = ("num_waypoints", "gripper_index", "seed")


#: The learners ``method`` may name: ``"default"`` (this package's) and ``"paper"``
#: (Algorithm 1 with the authors' schedule, as their code runs it).
METHODS: tuple[str, ...] = tuple(SequentialBandit.methods())


def default_settings(method: str = "default") -> dict[str, Any]:
    """The agent's settings and their defaults under ``method`` (a fresh dict): the
    learner's (:meth:`SequentialBandit.default_settings`) less those the agent sets itself
    from its env and seed (``num_waypoints``, ``gripper_index``, ``seed``)."""
    return {
        k: v for k, v in SequentialBandit.default_settings(method).items() if k not in _OWN_SETTINGS
    }


#: The schedule settings that scale with the episodes per waypoint.
_SCHEDULE_KEYS = ("random_episodes", "thompson_episodes", "noise_episodes", "reset_until")


def scaled_schedule(episodes_per_waypoint: int, method: str = "default") -> dict[str, int]:
    """The schedule of ``method`` (its phase boundaries and reset window, given for 200
    episodes per waypoint; the paper's: 75 random / Thompson to 100 / noise to 175, resets
    until 100) scaled to ``episodes_per_waypoint`` episodes per waypoint."""
    e = int(episodes_per_waypoint)
    defaults = default_settings(method)
    base = defaults["episodes_per_waypoint"]
    return {
        "episodes_per_waypoint": e,
        **{k: round(defaults[k] / base * e) for k in _SCHEDULE_KEYS},
    }


def _versions() -> dict[str, str]:
    out = {}
    for name in ("waypoint_rl", "numpy", "gymnasium", "metaworld", "mujoco", "stable-baselines3"):
        with contextlib.suppress(PackageNotFoundError):
            out[name] = version(name)
    return out


#: The entries of an env's spec that fix the learner's shape: a vector env's sub-envs must
#: agree on them, and an env given to a trained agent must match them.
_SHAPE_KEYS = (
    "mode",
    "num_waypoints",
    "waypoint_dim",
    "gripper_index",
    "context",
    "context_low",
    "context_high",
    "anchors",
    "anchor_box",
)


def _is_vector(env: Any) -> bool:
    return isinstance(env, gym.vector.VectorEnv)


def _vector_spec(env: gym.vector.VectorEnv) -> dict[str, Any]:
    """The spec of a vector env's sub-envs (asked through ``call``, so an async env's work
    too), checked to be one shape."""
    from gymnasium.vector import AutoresetMode

    mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode == AutoresetMode.DISABLED:
        raise TypeError(
            "env: a vector env with autoreset_mode DISABLED cannot be driven by episodes of "
            "unequal length; build it with the default NEXT_STEP (or SAME_STEP) mode"
        )
    try:
        specs = env.call("learner_spec")
    except Exception as e:  # an AttributeError here, or raised in an async env's worker
        raise TypeError(
            "env: expected a vector env of WaypointEnv or BanditEnv sub-envs (e.g. "
            "gym.make_vec('waypoint_rl/MetaWorld-reach-v3', num_envs=4)), but its sub-envs "
            f"have no waypoint interface ({type(e).__name__}: {e})"
        ) from None
    first = specs[0]
    for i, spec in enumerate(specs[1:], 1):
        for key in _SHAPE_KEYS:
            if spec.get(key) != first.get(key):
                raise ValueError(
                    f"env: the sub-envs of a vector env must share one shape, but sub-env {i} "
                    f"has {key} {spec.get(key)!r} and sub-env 0 {first.get(key)!r}"
                )
    return dict(first)


def _env_spec(env: Any) -> dict[str, Any]:
    if _is_vector(env):
        return _vector_spec(env)
    return learner_spec_of(env)


def check_num_envs(k: int, episodes_per_waypoint: Sequence[int], name: str = "env") -> None:
    """A vector env plans one episode per sub-env a round, and a round never spans two
    waypoints: ``k`` sub-envs more than a waypoint's episodes raise ``ValueError`` (naming
    ``name``)."""
    episodes = list(episodes_per_waypoint)
    fewest = min(episodes)
    if k > fewest:
        raise ValueError(
            f"{name}: a vector env of {k} sub-envs plans {k} episodes a round, but waypoint "
            f"{episodes.index(fewest) + 1} has only {fewest} episodes (a round never spans "
            f"two waypoints); use num_envs <= {fewest}"
        )


def _episode_row(
    episode: int,
    waypoint: int,
    plan: tuple[str, int | None],
    outcome: tuple[Any, Any, Any],
    total_low_level_steps: int,
    executed: Any,
    seed: Any,
) -> dict[str, Any]:
    """One row of ``episode_log`` (as ``run_episode`` and a vector env's round write it):
    ``plan`` is the (phase, member) the plan came from, ``outcome`` the episode's (return,
    success, low-level steps)."""
    (phase, member), (ret, success, steps) = plan, outcome
    return {
        "episode": int(episode),
        "waypoint": int(waypoint),
        "phase": phase,
        "member": -1 if member is None else int(member),
        "return": float(ret),
        "success": bool(success),
        "low_level_steps": int(steps),
        "total_low_level_steps": int(total_low_level_steps),
        "waypoints_executed": int(executed),
        "seed": int(seed),
    }


@contextlib.contextmanager
def _ctrl_c_after_the_call() -> Any:
    """Hold a Ctrl-C (SIGINT) that lands inside the block until the block is done, then raise
    it. Around one call of an async vector env: interrupted between sending its command and
    reading the sub-envs' replies, the env would be left with replies it never reads, and
    closing it would then race its sub-envs' last replies (a broken pipe in their processes).
    A second Ctrl-C inside the block raises at once. Only in the main thread, and only where
    SIGINT still has Python's default handler (a user's own handler is left alone)."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        if held:
            raise KeyboardInterrupt
        held.append(signum)

    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if held:
        raise KeyboardInterrupt


def _split_vector_info(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """A vector env's info (a dict of per-env arrays, each with its ``_key`` mask; nested
    dicts alike) as one dict per sub-env. Under SAME_STEP autoreset a sub-env that ended
    has its last step's info in ``final_info``: that one is returned for it."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in info.items():
        if key.startswith("_") or key in ("final_info", "final_obs"):
            continue
        mask = info.get("_" + key)
        parts = _split_vector_info(value, n) if isinstance(value, dict) else value
        for i in range(n):
            if mask is None or mask[i]:
                out[i][key] = parts[i]
    if "final_info" in info:
        mask = info.get("_final_info", np.zeros(n, dtype=bool))
        finals = _split_vector_info(info["final_info"], n)
        for i in range(n):
            if mask[i]:
                out[i] = finals[i]
    return out


class ThompsonEnsemble:
    """The waypoint learner: one waypoint at a time, Thompson sampling over reward-model
    ensembles, earlier waypoints frozen. ``method="paper"`` is the paper's Algorithm 1 with
    the authors' schedule; ``"default"`` is this package's learner. Settings default to the
    method's (see :func:`default_settings`); the schedule counts episodes within each
    waypoint. ``seed=None`` draws one.

    Actions it produces are the env's normalised waypoints ([-1, 1] per entry).
    """

    def __init__(
        self,
        env: gym.Env | str,
        *,
        seed: int | None = None,
        verbose: int = 0,
        tensorboard_log: str | os.PathLike | None = None,
        env_kwargs: dict[str, Any] | None = None,
        method: str = "default",
        **settings: Any,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method: expected one of {list(METHODS)}, got {method!r}")
        self.method = method
        defaults = default_settings(method)
        unknown = sorted(set(settings) - set(defaults))
        if unknown:
            raise TypeError(
                f"ThompsonEnsemble: unknown setting(s) {unknown}; the settings are "
                f"{sorted(defaults)}"
            )
        if isinstance(env, str):
            env = gym.make(env, **(env_kwargs or {}))
        elif env_kwargs:
            raise TypeError("env_kwargs: only used when env is an id string")
        self._check_env_type(env)
        self.env: gym.Env | None = env
        self.spec = _env_spec(env)
        self.settings = {**defaults, **settings}
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0]) & 0x7FFFFFFF
        if not is_count(seed):
            raise ValueError(f"seed: expected a non-negative integer or None, got {seed!r}")
        self.seed = int(seed)
        self.verbose = verbose
        self.tensorboard_log = None if tensorboard_log is None else str(tensorboard_log)
        self.bandit = self._make_bandit()
        self._check_num_envs(env)
        self.num_timesteps = 0
        self.num_low_level_steps = 0
        self.episode_log: list[dict[str, Any]] = []
        self._logger: Any = None
        self._vec_env: Any = None
        self._predict_rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _check_env_type(env: Any) -> None:
        # A VecEnv exists only once SB3 is imported: checked without importing SB3 (and
        # torch) for every agent.
        vec_env = sys.modules.get("stable_baselines3.common.vec_env")
        if vec_env is not None and isinstance(env, vec_env.VecEnv):
            raise TypeError(
                "env: ThompsonEnsemble drives one Gymnasium env (a WaypointEnv or BanditEnv), "
                "not a VecEnv; pass the env itself"
            )
        if not isinstance(env, gym.Env | gym.vector.VectorEnv):
            raise TypeError(
                f"env: expected a Gymnasium env, a Gymnasium vector env or an env id, got "
                f"{type(env).__name__}"
            )

    def _check_num_envs(self, env: Any) -> None:
        if _is_vector(env):
            check_num_envs(int(env.num_envs), self.bandit.config()["episodes_per_waypoint"])

    @property
    def num_envs(self) -> int:
        """Episodes run at once: the sub-envs of a vector env, else 1."""
        return int(self.env.num_envs) if _is_vector(self.env) else 1

    def _make_bandit(self) -> SequentialBandit:
        s, sp = self.settings, self.spec
        d = sp["waypoint_dim"]
        try:
            return SequentialBandit(
                sp["context_low"],
                sp["context_high"],
                [-1.0] * d,
                [1.0] * d,
                num_waypoints=sp["num_waypoints"],
                gripper_index=sp["gripper_index"],
                seed=self.seed,
                method=self.method,
                **{k: (list(v) if k == "hidden" else v) for k, v in s.items()},
            )
        except (TypeError, ValueError) as e:
            raise type(e)(f"ThompsonEnsemble: {e}") from None

    # ------------------------------------------------------------------ SB3 surface
    def get_env(self) -> Any:
        """The training env as an SB3 ``VecEnv`` (a ``DummyVecEnv`` over the env given; the
        agent itself steps the env directly), or None."""
        if self.env is None:
            return None
        if _is_vector(self.env):
            return self.env
        if self._vec_env is None:
            vec_env = require(
                "stable_baselines3.common.vec_env", "sb3", "ThompsonEnsemble.get_env (a VecEnv)"
            )
            env = self.env
            self._vec_env = vec_env.DummyVecEnv([lambda: env])
        return self._vec_env

    def set_env(self, env: gym.Env | str) -> None:
        """Use ``env`` from now on; it must have the same shape (waypoints, context)."""
        if isinstance(env, str):
            env = gym.make(env)
        self._check_env_type(env)
        spec = _env_spec(env)
        for key in ("num_waypoints", "waypoint_dim", "gripper_index", "context", "anchors"):
            if spec.get(key) != self.spec.get(key):
                raise ValueError(
                    f"env: its {key} is {spec[key]!r}, but the agent was built for "
                    f"{self.spec[key]!r}"
                )
        if self.spec.get("anchors") is not None and spec["anchor_box"] != self.spec["anchor_box"]:
            raise ValueError(
                f"env: its anchor_box is {spec['anchor_box']}, but the agent was built for "
                f"{self.spec['anchor_box']}"
            )
        self._check_num_envs(env)
        self.env = env
        self.spec = {
            **self.spec,
            "mode": spec["mode"],
            "env_id": spec["env_id"],
            "make_kwargs": spec["make_kwargs"],
            "unstored_make_kwargs": spec["unstored_make_kwargs"],
        }
        self._vec_env = None

    def get_vec_normalize_env(self) -> None:
        """No observation normalisation wrapper (an SB3 callback asks)."""
        return None

    def set_random_seed(self, seed: int) -> None:
        """Reseed the learner, the per-episode env seeds and stochastic ``predict``."""
        if not is_count(seed):
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.bandit.reseed(self.seed)
        self._predict_rng = np.random.default_rng(self.seed)

    @property
    def logger(self) -> Any:
        """An SB3 ``Logger`` (stdout with ``verbose``; CSV + TensorBoard under
        ``tensorboard_log``), configured at the first ``learn`` unless ``set_logger`` was
        called; without SB3 installed, a :class:`PlainLogger` (stdout with ``verbose``)."""
        if self._logger is None:
            self._logger = _make_logger(None, self.verbose)
        return self._logger

    def set_logger(self, logger: Any) -> None:
        self._logger = logger

    def dump_logs(self) -> None:
        self.logger.dump(step=self.num_timesteps)

    @property
    def num_episodes(self) -> int:
        """Episodes the learner has observed."""
        return int(self.bandit.total_episodes)

    @property
    def total_episodes_planned(self) -> int:
        """Episodes of the whole schedule (all waypoints)."""
        return int(sum(self.bandit.config()["episodes_per_waypoint"]))

    # ------------------------------------------------------------------ the bandit level
    def plan(self, context: np.ndarray, explore: bool = True) -> np.ndarray:
        """The trajectory (normalised waypoints) the learner would execute from ``context``."""
        return self.bandit.plan(real_array("context", context), explore=explore)

    def observe(self, context: np.ndarray, trajectory: np.ndarray, ret: float) -> None:
        """Record an executed trajectory and its return (for users who drive it by hand)."""
        self.bandit.observe(real_array("context", context), trajectory, ret)

    def _episode_seed(self, episode: int) -> int:
        """The env seed of training episode ``episode``: a pure function of (seed, episode),
        so a resumed run replays exactly what an uninterrupted one does."""
        return int(np.random.SeedSequence([self.seed, episode]).generate_state(1)[0])

    def run_episode(self, explore: bool = True, seed: int | None = None) -> dict[str, Any]:
        """Plan from the reset context, execute, and (if ``explore``) observe the return.
        Returns the episode's metrics. Only exploring (training) episodes move the training
        counters (``num_timesteps``, ``num_low_level_steps``): an evaluation episode
        (``explore=False``) is not training, as with SB3's ``evaluate_policy``.

        An exploring episode that does not reach ``observe`` (Ctrl-C or an env error while it
        runs) leaves the learner as it was before it, its random stream included: the plan
        drew from that stream, and a checkpoint written then must replay the episode exactly
        as an uninterrupted run plays it."""
        if not explore:
            return self._run_episode(explore, seed)
        before, observed = self.bandit.to_bytes(), self.bandit.total_episodes
        try:
            return self._run_episode(explore, seed)
        except BaseException:
            if self.bandit.total_episodes == observed:
                self.bandit = SequentialBandit.from_bytes(before)
            raise

    def _run_episode(self, explore: bool, seed: int | None) -> dict[str, Any]:
        env = self.env
        if env is None:
            raise RuntimeError("env: the agent has no env; call set_env(env) first")
        if _is_vector(env):
            raise TypeError(
                "env: run_episode plays one episode on a single env, but the agent's env is a "
                "vector env (learn runs its rounds); set_env(a single env) to play one"
            )
        episode = self.num_episodes
        if seed is None:
            seed = self._episode_seed(episode)
        k = self._executed_waypoints()
        if self.spec["mode"] == "bandit":
            _, info = env.reset(seed=seed, options={"num_waypoints": k})
        else:
            _, info = env.reset(seed=seed)
        context = np.asarray(info["context"], dtype=np.float64)
        phase_index = self.bandit.current_waypoint
        trajectory = self.bandit.plan(context, explore=explore)
        phase, member = self.bandit.last_phase, self.bandit.last_member
        ret, steps, success, executed = 0.0, 0, False, 0
        segments: list[float] = []  # each executed waypoint's return, in order
        if self.spec["mode"] == "bandit":
            full = np.zeros((self.spec["num_waypoints"], self.spec["waypoint_dim"]), np.float32)
            full[: len(trajectory)] = trajectory
            _, ret, _, _, info = env.step(full)
            steps, success, executed = (
                info["low_level_steps"],
                info["success"],
                info["num_executed"],
            )
            segments = [float(r) for r in info.get("segment_returns", [ret])]
            timesteps = 1
            yield_info = [(ret, True, info)]
        else:
            yield_info, timesteps = [], 0
            for j in range(len(trajectory)):
                _, r, term, trunc, info = env.step(trajectory[j].astype(np.float32))
                segments.append(float(r))
                executed += 1
                timesteps += 1
                done = term or trunc or j == len(trajectory) - 1
                yield_info.append((r, done, info))
                if term or trunc:
                    break
            ret = sum(segments)
            steps, success = info["total_low_level_steps"], bool(info["success"])
        row = _episode_row(
            episode,
            phase_index + 1 if explore else self.spec["num_waypoints"],
            (phase, member),
            (ret, success, steps),
            self.num_low_level_steps + (int(steps) if explore else 0),
            executed,
            seed,
        )
        if explore:
            # The episode is logged before the learner gets it and unlogged if that fails, so
            # whenever an interrupt (Ctrl-C) lands, every observed episode is in
            # `episode_log` (a caller that checkpoints at the interrupt writes its row from
            # there). The counters move once the learner has it: an observe that fails or
            # is interrupted leaves the learner as it was, and them too.
            self.episode_log.append(row)
            try:
                # The segments sum to `ret`; `learn_on_prefix` needs them one by one.
                self.bandit.observe(context, trajectory, segments or [float(ret)])
            except BaseException:
                self.episode_log.pop()
                raise
            self.num_timesteps += timesteps
            self.num_low_level_steps += int(steps)
        row["_steps"] = yield_info
        return row

    def _executed_waypoints(self) -> int:
        """Waypoints an exploring episode executes now: while waypoint i is learned the first
        i + 1 (all of them with `execute_tail`: the rest at the centre of their box); once
        all are learned, all."""
        k = self.spec["num_waypoints"]
        if not self.bandit.config()["execute_tail"]:
            k = min(self.bandit.current_waypoint + 1, k)
        return k

    def _run_round(self, n: int) -> tuple[list[dict[str, Any]], list[tuple[Any, Any, Any]]]:
        """A vector env's round: episodes ``num_episodes .. + n - 1`` at once, each on its own
        sub-env (reset with the seed that episode has on a single env, so the contexts are
        the same), planned together (one call into the engine), stepped together, observed
        together. Sub-envs past ``n`` (the waypoint's last round) are stepped with the box's
        centre and ignored. Returns the episodes' rows and, per vector step, the ``(rewards,
        dones, infos)`` of the ``n`` episodes for the callbacks. As with ``run_episode``, a
        round that does not reach ``observe_batch`` leaves the learner as it was."""
        before, observed = self.bandit.to_bytes(), self.bandit.total_episodes
        try:
            return self._run_round_unguarded(n)
        except BaseException:
            if self.bandit.total_episodes == observed:
                self.bandit = SequentialBandit.from_bytes(before)
            raise

    def _run_round_unguarded(
        self, n: int
    ) -> tuple[list[dict[str, Any]], list[tuple[Any, Any, Any]]]:
        env: Any = self.env
        big_k, first = int(env.num_envs), self.num_episodes
        seeds = [self._episode_seed(first + j) for j in range(big_k)]
        horizon, d = self.spec["num_waypoints"], self.spec["waypoint_dim"]
        bandit_mode = self.spec["mode"] == "bandit"
        with _ctrl_c_after_the_call():
            if bandit_mode:
                options = {"num_waypoints": self._executed_waypoints()}
                _, info = env.reset(seed=seeds, options=options)
            else:
                _, info = env.reset(seed=seeds)
        contexts = np.asarray(info["context"], dtype=np.float64).reshape(big_k, -1)[:n]
        phase_index = self.bandit.current_waypoint
        plans = self.bandit.plan_batch(contexts, explore=True)
        trajs = np.stack([p[0] for p in plans])  # (n, rows, d)
        rows_n = trajs.shape[1]
        ret = np.zeros(n)
        segments = np.zeros((n, max(rows_n, 1)))  # each episode's return per waypoint
        executed = np.zeros(n, dtype=np.int64)
        last: list[dict[str, Any]] = [{} for _ in range(n)]
        reports = []
        if bandit_mode:
            full = np.zeros((big_k, horizon, d), np.float32)
            full[:n, :rows_n] = trajs
            with _ctrl_c_after_the_call():
                _, r, _, _, vinfo = env.step(full)
            infos = _split_vector_info(vinfo, big_k)[:n]
            ret[:] = np.asarray(r, dtype=np.float64)[:n]
            for e, i in enumerate(infos):
                seg = i.get("segment_returns", [ret[e]])[:rows_n]
                segments[e, : len(seg)] = seg
            last = infos
            executed[:] = [int(i["num_executed"]) for i in infos]
            steps = np.array([int(i["low_level_steps"]) for i in infos])
            timesteps = np.ones(n, dtype=np.int64)
            reports.append((ret.copy(), np.ones(n, dtype=bool), infos))
        else:
            live = np.ones(n, dtype=bool)
            timesteps = np.zeros(n, dtype=np.int64)
            for j in range(rows_n):
                actions = np.zeros((big_k, d), np.float32)
                actions[:n] = trajs[:, j]
                with _ctrl_c_after_the_call():
                    _, r, term, trunc, vinfo = env.step(actions)
                infos = _split_vector_info(vinfo, big_k)[:n]
                r = np.where(live, np.asarray(r, dtype=np.float64)[:n], 0.0)
                ended = live & (np.asarray(term)[:n] | np.asarray(trunc)[:n] | (j == rows_n - 1))
                ret += r
                segments[:, j] = r
                executed += live
                timesteps += live
                for e in np.flatnonzero(live):
                    last[e] = infos[e]
                reports.append((r, ended, [infos[e] if live[e] else {} for e in range(n)]))
                live &= ~ended
                if not live.any():
                    break
            steps = np.array([int(i["total_low_level_steps"]) for i in last])
        rows = []
        total = self.num_low_level_steps
        for e in range(n):
            total += int(steps[e])
            _, phase, member = plans[e]
            rows.append(
                _episode_row(
                    first + e,
                    phase_index + 1,
                    (phase, member),
                    (ret[e], last[e].get("success", False), steps[e]),
                    total,
                    executed[e],
                    seeds[e],
                )
            )
        # Logged before the learner gets them and unlogged if that fails (as run_episode).
        self.episode_log.extend(rows)
        try:
            self.bandit.observe_batch(contexts, trajs, segments)
        except BaseException:
            del self.episode_log[-n:]
            raise
        self.num_timesteps += int(timesteps.sum())
        self.num_low_level_steps = total
        return rows, reports

    def _round_size(self, target_episodes: int | None) -> int:
        """Episodes of the next round: the sub-envs, no more than the current waypoint's
        episodes left (a round never spans two waypoints) and the episodes asked for."""
        n = self.num_envs
        if not self.bandit.done:
            left = (
                self.bandit.config()["episodes_per_waypoint"][self.bandit.current_waypoint]
                - self.bandit.episode_in_waypoint
            )
            n = min(n, left)
        if target_episodes is not None:
            n = min(n, target_episodes - self.num_episodes)
        return n

    # ------------------------------------------------------------------ learning
    def learn(
        self,
        total_episodes: int | None = None,
        total_timesteps: int | None = None,
        callback: Any = None,
        log_interval: int = 10,
        tb_log_name: str = "ThompsonEnsemble",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        on_episode: Any = None,
    ) -> ThompsonEnsemble:
        """Learn for ``total_episodes`` episodes, or ``total_timesteps`` env steps (one per
        waypoint on a WaypointEnv, one per trajectory on a BanditEnv), or — with neither —
        until every waypoint is learned. ``callback``: an SB3 callback, a list of them, or a
        function ``f(locals, globals) -> bool``; it is called after every env step and can
        stop training by returning False (or anything falsy: SB3 reads a function's result
        so). Without SB3 installed, ``callback`` is a function, a list of functions or None.
        ``on_episode(row)`` sees each episode's metrics.
        """
        if self.env is None:
            raise RuntimeError("env: the agent has no env; call set_env(env) first")
        for name, v in (("total_episodes", total_episodes), ("total_timesteps", total_timesteps)):
            if v is not None and (not isinstance(v, int | np.integer) or v < 0):
                raise ValueError(f"{name}: expected a non-negative integer or None, got {v!r}")
        if reset_num_timesteps:
            self.num_timesteps = 0
        self._setup_logger(tb_log_name, reset_num_timesteps)
        cb = self._init_callback(callback)
        start_steps, start_episodes = self.num_timesteps, self.num_episodes
        remaining_schedule = max(self.total_episodes_planned - self.num_episodes, 0)
        if total_episodes is None and total_timesteps is None:
            total_episodes = remaining_schedule
        target_episodes = None if total_episodes is None else start_episodes + total_episodes
        vector = _is_vector(self.env)
        if vector and total_episodes is not None and 0 < total_episodes < self.num_envs:
            raise ValueError(
                f"total_episodes: {total_episodes} episode(s) to run, fewer than the vector "
                f"env's {self.num_envs} sub-envs (a round runs one episode on each); ask for "
                f"at least {self.num_envs}, or learn on a smaller vector env or a single env"
            )
        pbar = None
        if progress_bar:
            from tqdm.auto import tqdm

            pbar = tqdm(total=total_episodes, unit="episode", dynamic_ncols=True)
        recent_success: deque[bool] = deque(maxlen=20)
        recent_return: deque[float] = deque(maxlen=20)
        t0 = time.perf_counter()
        cb.on_training_start(locals(), globals())
        keep_going = True
        try:
            while keep_going:
                if target_episodes is not None and self.num_episodes >= target_episodes:
                    break
                if (
                    total_timesteps is not None
                    and self.num_timesteps - start_steps >= total_timesteps
                ):
                    break
                cb.on_rollout_start()
                logged_before = self.num_episodes - start_episodes
                if vector:
                    rows, reports = self._run_round(self._round_size(target_episodes))
                else:
                    row = self.run_episode(explore=True)
                    rows = [row]
                    reports = [
                        (np.array([r]), np.array([done]), [info])
                        for r, done, info in row.pop("_steps")
                    ]
                for rewards, dones, infos in reports:
                    cb.update_locals(
                        {
                            "rewards": rewards,
                            "dones": dones,
                            "infos": infos,
                            "episode_row": rows[-1],
                            "episode_rows": rows,
                        }
                    )
                    if not cb.on_step():
                        keep_going = False  # as in SB3: no further step is reported
                        break
                cb.on_rollout_end()
                for row in rows:
                    recent_success.append(row["success"])
                    recent_return.append(row["return"])
                    if on_episode is not None:
                        on_episode(row)
                    if pbar is not None:
                        pbar.update(1)
                        pbar.set_postfix(
                            waypoint=f"{row['waypoint']}/{self.spec['num_waypoints']}",
                            phase=row["phase"],
                            success=f"{np.mean(recent_success):.0%}",
                        )
                done_eps = self.num_episodes - start_episodes
                # Every `log_interval` episodes (a round of several may pass one).
                if log_interval and done_eps // log_interval > logged_before // log_interval:
                    log = self.logger
                    log.record("rollout/ep_rew_mean", float(np.mean(recent_return)))
                    log.record("rollout/success_rate", float(np.mean(recent_success)))
                    log.record("bandit/waypoint", row["waypoint"])
                    log.record("bandit/episode_in_waypoint", self.bandit.episode_in_waypoint)
                    log.record("time/episodes", self.num_episodes)
                    log.record("time/total_timesteps", self.num_timesteps)
                    log.record("time/low_level_steps", self.num_low_level_steps)
                    elapsed = max(time.perf_counter() - t0, 1e-9)
                    log.record("time/episodes_per_s", done_eps / elapsed)
                    log.dump(step=self.num_timesteps)
        finally:
            if pbar is not None:
                pbar.close()
        cb.on_training_end()
        return self

    def _setup_logger(self, tb_log_name: str, reset_num_timesteps: bool) -> None:
        if self._logger is not None and not (self.tensorboard_log and reset_num_timesteps):
            return
        folder = None
        if self.tensorboard_log:
            require("stable_baselines3", "sb3", "ThompsonEnsemble(tensorboard_log=...)")
            require("tensorboard", "sb3", "ThompsonEnsemble(tensorboard_log=...)")
            base = Path(self.tensorboard_log)
            base.mkdir(parents=True, exist_ok=True)
            n = 1 + sum(1 for p in base.glob(f"{tb_log_name}_*") if p.is_dir())
            folder = str(base / f"{tb_log_name}_{n}")
        self._logger = _make_logger(folder, self.verbose)

    def _init_callback(self, callback: Any) -> Any:
        if not available("stable_baselines3"):
            return _FunctionCallbacks.of(callback, self)
        from stable_baselines3.common.callbacks import (
            BaseCallback,
            CallbackList,
            ConvertCallback,
        )

        if callback is None:
            callback = CallbackList([])
        elif isinstance(callback, list):
            _FunctionCallbacks.check([c for c in callback if not isinstance(c, BaseCallback)])
            callback = CallbackList(
                [c if isinstance(c, BaseCallback) else ConvertCallback(c) for c in callback]
            )
        elif not isinstance(callback, BaseCallback):
            if not callable(callback):
                raise TypeError(
                    f"callback: expected an SB3 callback, a list of them, a function or None, "
                    f"got {type(callback).__name__}"
                )
            callback = ConvertCallback(callback)
        callback.init_callback(self)
        return callback

    # ------------------------------------------------------------------ acting
    def _context_of(self, obs: Any) -> np.ndarray:
        if self.spec["mode"] == "bandit":
            return real_array("observation", obs).reshape(-1)
        parts = [ObsPart(a, b, key) for a, b, key in self.spec["context"]]
        if not parts:
            return np.zeros(0)
        return np.concatenate([p.read(obs, "observation") for p in parts])

    def _is_batch(self, observation: Any) -> bool:
        if isinstance(observation, dict):
            first = np.asarray(next(iter(observation.values())))
            return first.ndim >= 2
        return np.asarray(observation).ndim >= 2

    def predict(
        self,
        observation: Any,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The action for ``observation`` and the recurrent state, as SB3's ``predict``.

        On a WaypointEnv the trajectory is planned from the context at episode start (the
        first call, ``state=None``, or ``episode_start`` True) and returned waypoint by
        waypoint; ``state`` carries it (an array per env: the trajectory, then the index).
        On a BanditEnv the action is the whole trajectory. ``deterministic=True`` plans every
        waypoint from its ensemble mean; otherwise the current waypoint is a sample of the
        exploring policy (the learner is never changed by ``predict``). Batched observations
        (from a VecEnv) give batched actions.
        """
        batch = self._is_batch(observation)
        if isinstance(observation, dict):
            n = len(np.asarray(next(iter(observation.values())))) if batch else 1
            obs_list = (
                [{k: np.asarray(v)[i] for k, v in observation.items()} for i in range(n)]
                if batch
                else [observation]
            )
        else:
            arr = np.asarray(observation)
            obs_list = list(arr) if batch else [arr]
        n = len(obs_list)
        horizon, d = self.spec["num_waypoints"], self.spec["waypoint_dim"]
        if episode_start is None:
            starts = np.ones(n, dtype=bool) if state is None else np.zeros(n, dtype=bool)
        else:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.size == 1 and n > 1:
                starts = np.repeat(starts, n)
        if state is None:
            state = np.zeros((n, horizon * d + 1))
            starts = np.ones(n, dtype=bool)
        state = np.array(state, dtype=np.float64, copy=True).reshape(n, horizon * d + 1)
        actions = []
        for i, obs in enumerate(obs_list):
            if starts[i] or state[i, -1] >= horizon:
                context = self._context_of(obs)
                if deterministic:
                    traj = self.bandit.plan(context, explore=False)
                else:
                    traj = self.bandit.plan(
                        context, explore=True, seed=int(self._predict_rng.integers(2**62))
                    )
                full = np.zeros((horizon, d))
                full[: len(traj)] = traj
                state[i, :-1] = full.reshape(-1)
                state[i, -1] = 0
            full = state[i, :-1].reshape(horizon, d)
            if self.spec["mode"] == "bandit":
                actions.append(full.astype(np.float32))
            else:
                idx = int(state[i, -1])
                actions.append(full[min(idx, horizon - 1)].astype(np.float32))
                state[i, -1] = idx + 1
        out = np.stack(actions)
        if not batch:
            return out[0], state
        return out, state

    # ------------------------------------------------------------------ persistence
    def _metadata(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": AGENT_FORMAT_VERSION,
            "saved_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "versions": _versions(),
            "method": self.method,
            "settings": self.settings,
            "spec": self.spec,
            "seed": self.seed,
            "num_timesteps": self.num_timesteps,
            "num_low_level_steps": self.num_low_level_steps,
            "num_episodes": self.num_episodes,
            "predict_rng": self._predict_rng.bit_generator.state,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the agent to ``path`` (``.zip`` is appended if missing), atomically: the file
        is written beside the target, synced, then renamed over it, so a crash mid-save
        leaves any existing file intact. Returns the path written."""
        path = Path(path)
        if path.suffix != ".zip":
            path = path.with_name(path.name + ".zip")
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("agent.json", json.dumps(self._metadata(), indent=2, default=_json_default))
            zf.writestr("bandit.bin", self.bandit.to_bytes())
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(buf.getvalue())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        try:
            dir_fd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError:  # pragma: no cover - directories cannot be fsynced everywhere
            pass
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, env: gym.Env | str | None = None) -> ThompsonEnsemble:
        """An agent saved by :meth:`save`; ``env`` (optional) is checked against the agent's
        shape. Raises ``ValueError`` for a truncated, corrupted or foreign file and
        ``FileNotFoundError`` for a missing one."""
        path = Path(path)
        if (
            not path.exists()
            and path.suffix != ".zip"
            and path.with_name(path.name + ".zip").exists()
        ):
            path = path.with_name(path.name + ".zip")
        if not path.exists():
            raise FileNotFoundError(f"path: no agent file at {path}")
        try:
            return cls._load_checked(path, env)
        except _LoadError as e:
            raise ValueError(f"{path}: {e}") from e.__cause__
        except (
            zipfile.BadZipFile,
            zlib.error,
            OSError,
            EOFError,
            KeyError,
            TypeError,
            AttributeError,
            IndexError,
            RecursionError,
            MemoryError,
            OverflowError,
            NotImplementedError,
            UnicodeDecodeError,
            ValueError,
        ) as e:
            raise ValueError(
                f"{path}: not a readable waypoint_rl agent file ({type(e).__name__}: {e})"
            ) from e

    @classmethod
    def _load_checked(cls, path: Path, env: gym.Env | str | None) -> ThompsonEnsemble:
        """:meth:`load` once the file exists; raises :class:`_LoadError` (or any of the
        exceptions ``load`` turns into ``ValueError``)."""
        try:
            with zipfile.ZipFile(path) as zf:
                names = set(zf.namelist())
                if not {"agent.json", "bandit.bin"} <= names:
                    raise _LoadError(f"not a waypoint_rl agent file (it holds {sorted(names)})")
                raw_meta = _read_member(zf, "agent.json", MAX_AGENT_JSON_BYTES)
                blob = _read_member(zf, "bandit.bin", MAX_BANDIT_BIN_BYTES)
        except zipfile.BadZipFile as e:
            raise _LoadError(f"not a waypoint_rl agent file, or truncated ({e})") from e
        except (zlib.error, EOFError) as e:
            raise _LoadError(f"a member is corrupted ({type(e).__name__}: {e})") from e
        try:
            meta = json.loads(raw_meta)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
            raise _LoadError(f"agent.json is not valid JSON ({type(e).__name__}: {e})") from e
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
            raise _LoadError(f"not a waypoint_rl agent file (format {got!r})")
        version = meta.get("format_version")
        if _strict_int(version) is None or version != AGENT_FORMAT_VERSION:
            raise _LoadError(
                f"agent format version {version!r} is not supported "
                f"(this version reads {AGENT_FORMAT_VERSION})"
            )
        try:
            bandit = SequentialBandit.from_bytes(blob)
        except ValueError as e:
            raise _LoadError(str(e)) from e
        meta = _check_metadata(meta, bandit)
        agent = cls.__new__(cls)
        agent.env = None
        agent.spec = meta["spec"]
        agent.method = meta["method"]
        agent.settings = {**default_settings(agent.method), **meta["settings"]}
        agent.seed = meta["seed"]
        agent.verbose = 0
        agent.tensorboard_log = None
        agent.bandit = bandit
        agent.num_timesteps = meta["num_timesteps"]
        agent.num_low_level_steps = meta["num_low_level_steps"]
        agent.episode_log = []
        agent._logger = None
        agent._vec_env = None
        agent._predict_rng = np.random.default_rng()
        try:
            agent._predict_rng.bit_generator.state = meta["predict_rng"]
        except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as e:
            raise _LoadError(f"agent.json: predict_rng is not a PCG64 state ({e})") from e
        if env is not None:
            agent.set_env(env)
        return agent


#: The largest ``agent.json`` :meth:`ThompsonEnsemble.load` inflates (16 MiB; a real one is
#: a few KiB): read with a bounded read, so a zip bomb costs at most this.
MAX_AGENT_JSON_BYTES = 16 << 20
#: The largest ``bandit.bin`` it inflates (1 GiB; the paper's learner is ~1 MiB, and the
#: engine refuses configurations above 4 GiB of memory). A larger state loads through
#: ``SequentialBandit.from_bytes`` directly.
MAX_BANDIT_BIN_BYTES = 1 << 30


def _make_logger(folder: str | None, verbose: int) -> Any:
    """SB3's logger where SB3 is installed (stdout with ``verbose``; CSV and TensorBoard in
    ``folder``), else a :class:`PlainLogger` (``folder`` needs SB3: refused before here)."""
    formats = ["stdout"] if verbose else []
    if not available("stable_baselines3"):
        return PlainLogger(verbose)
    from stable_baselines3.common.logger import configure

    if folder is not None:
        formats += ["csv", "tensorboard"]
    return configure(folder, formats)


class PlainLogger:
    """The agent's logger without Stable-Baselines3: ``record(key, value)`` keeps the last
    value of each key, ``dump(step)`` prints them (with ``verbose``) and clears them, as
    SB3's ``Logger`` does for its stdout format.

    Example:
        >>> log = PlainLogger(verbose=1)
        >>> log.record("rollout/success_rate", 0.5)
        >>> log.dump(step=10)   # prints "rollout/success_rate  0.5  (step 10)"
    """

    def __init__(self, verbose: int = 0) -> None:
        self.verbose = verbose
        self.name_to_value: dict[str, Any] = {}

    def record(self, key: str, value: Any, exclude: Any = None) -> None:
        self.name_to_value[key] = value

    def get_log_dict(self) -> dict[str, Any]:
        return dict(self.name_to_value)

    def dump(self, step: int = 0) -> None:
        if self.verbose and self.name_to_value:
            width = max(len(k) for k in self.name_to_value)
            lines = [f"{k:<{width}}  {_format_value(v)}" for k, v in self.name_to_value.items()]
            print("\n".join([*lines, f"{'(step)':<{width}}  {step}"]), flush=True)
        self.name_to_value.clear()

    def close(self) -> None:
        pass


def _format_value(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


class _FunctionCallbacks:
    """Plain-function callbacks run as SB3 runs them (``f(locals, globals)`` after every env
    step, with ``rewards``, ``dones``, ``infos`` and ``episode_row`` in ``locals``; a falsy
    result stops training, every function still called for that step), without SB3."""

    def __init__(self, functions: list[Any], model: Any) -> None:
        self.functions = functions
        self.model = model
        self.locals: dict[str, Any] = {}
        self.globals: dict[str, Any] = {}
        self.n_calls = 0

    @classmethod
    def of(cls, callback: Any, model: Any) -> _FunctionCallbacks:
        functions = [] if callback is None else callback
        if not isinstance(functions, list):
            functions = [functions]
        cls.check(functions)
        return cls(functions, model)

    @staticmethod
    def check(functions: list[Any]) -> None:
        """A TypeError naming ``callback`` for anything in ``functions`` not callable."""
        for f in functions:
            if not callable(f):
                sb3 = available("stable_baselines3")
                raise TypeError(
                    f"callback: expected a function f(locals, globals) -> bool, "
                    f"{'an SB3 callback, ' if sb3 else ''}a list of them or None, got "
                    f"{type(f).__name__}"
                    + ("" if sb3 else f" (SB3 callbacks need the sb3 extra: {install_hint('sb3')})")
                )

    def on_training_start(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        self.locals, self.globals = locals_, globals_

    def on_rollout_start(self) -> None:
        pass

    def update_locals(self, locals_: dict[str, Any]) -> None:
        self.locals.update(locals_)

    def on_step(self) -> bool:
        self.n_calls += 1
        keep = True
        for f in self.functions:
            keep = bool(f(self.locals, self.globals)) and keep
        return keep

    def on_rollout_end(self) -> None:
        pass

    def on_training_end(self) -> None:
        pass


class _LoadError(Exception):
    """Why an agent file cannot be loaded; :meth:`ThompsonEnsemble.load` raises it as a
    ``ValueError`` naming the file."""


def _read_member(zf: zipfile.ZipFile, name: str, cap: int) -> bytes:
    """The inflated bytes of member ``name``, at most ``cap`` of them (the declared size is
    not trusted: the read itself is bounded). The member's CRC is checked by the read."""
    info = zf.getinfo(name)
    if info.flag_bits & 0x1:
        # zipfile would ask for a password (a RuntimeError); this package never encrypts.
        raise _LoadError(f"{name} is marked encrypted, which no waypoint_rl agent file is")
    if info.file_size > cap:
        raise _LoadError(f"{name} declares {info.file_size} bytes, above the limit of {cap}")
    with zf.open(info) as f:
        data = f.read(cap + 1)
    if len(data) > cap:
        raise _LoadError(f"{name} inflates to more than the limit of {cap} bytes")
    return data


def _strict_int(v: Any) -> int | None:
    """``v`` if it is an int (not a bool), else None."""
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _count(meta: dict[str, Any], key: str) -> int:
    v = meta.get(key)
    if _strict_int(v) is None or v < 0:
        raise _LoadError(f"agent.json: {key} must be an integer >= 0, got {v!r}")
    return v


def _number_list(where: str, v: Any, n: int) -> None:
    if not (isinstance(v, list) and len(v) == n):
        raise _LoadError(f"agent.json: {where} must be a list of {n} numbers, got {v!r:.80}")
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float) or not np.isfinite(x):
            raise _LoadError(f"agent.json: {where} must hold finite numbers, got {x!r}")


def _check_setting(key: str, v: Any, default: Any) -> None:
    bad = _LoadError(f"agent.json: settings.{key} has the wrong type ({v!r:.80})")
    if isinstance(default, bool):
        if not isinstance(v, bool):
            raise bad
    elif key == "episodes_per_waypoint":
        ints = isinstance(v, list) and all(_strict_int(x) is not None for x in v)
        if v is not None and _strict_int(v) is None and not ints:
            raise bad
    elif isinstance(default, int):
        if _strict_int(v) is None:
            raise bad
    elif isinstance(default, float):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise bad
    elif isinstance(default, list):
        if not (isinstance(v, list) and all(_strict_int(x) is not None for x in v)):
            raise bad
    elif default is None and v is not None and _strict_int(v) is None:
        raise bad


def _check_metadata(meta: dict[str, Any], bandit: SequentialBandit) -> dict[str, Any]:
    """The fields of ``agent.json`` :meth:`ThompsonEnsemble.load` uses, checked: their
    types and ranges, and the spec's shape against the learner in ``bandit.bin``. Returns
    them (``method`` defaulted as older files need)."""
    out: dict[str, Any] = {}
    # Files written before there was a choice of method hold the paper's learner.
    method = meta.get("method", "paper")
    if not isinstance(method, str) or method not in METHODS:
        raise _LoadError(f"unknown method {method!r} (known: {list(METHODS)})")
    out["method"] = method
    for key in ("seed", "num_timesteps", "num_low_level_steps"):
        out[key] = _count(meta, key)
    settings = meta.get("settings")
    if not isinstance(settings, dict):
        raise _LoadError(f"agent.json: settings must be a dict, got {type(settings).__name__}")
    defaults = default_settings(method)
    unknown = sorted(str(k) for k in set(settings) - set(defaults))
    if unknown:
        raise _LoadError(f"agent.json: unknown settings {unknown}")
    for k, v in settings.items():
        _check_setting(k, v, defaults[k])
    out["settings"] = settings
    spec = meta.get("spec")
    if not isinstance(spec, dict):
        raise _LoadError(f"agent.json: spec must be a dict, got {type(spec).__name__}")
    for key, want in (
        ("num_waypoints", bandit.num_waypoints),
        ("waypoint_dim", bandit.waypoint_dim),
    ):
        if _strict_int(spec.get(key)) is None or spec[key] != want:
            raise _LoadError(
                f"agent.json: spec.{key} is {spec.get(key)!r}, but bandit.bin's learner has {want}"
            )
    if spec.get("mode") not in ("bandit", "waypoint"):
        raise _LoadError(
            f"agent.json: spec.mode must be 'bandit' or 'waypoint', got {spec.get('mode')!r}"
        )
    c = bandit.context_dim
    _number_list("spec.context_low", spec.get("context_low"), c)
    _number_list("spec.context_high", spec.get("context_high"), c)
    g = spec.get("gripper_index")
    if g is not None and (_strict_int(g) is None or not 0 <= g < bandit.waypoint_dim):
        raise _LoadError(f"agent.json: spec.gripper_index must be None or a coordinate, got {g!r}")
    context = spec.get("context")
    if spec["mode"] == "waypoint":
        ok = isinstance(context, list) and all(
            isinstance(p, list)
            and len(p) == 3
            and _strict_int(p[0]) is not None
            and _strict_int(p[1]) is not None
            and 0 <= p[0] <= p[1]
            and (p[2] is None or isinstance(p[2], str))
            for p in context
        )
        if not ok or sum(p[1] - p[0] for p in context) != c:
            raise _LoadError(
                f"agent.json: spec.context must list [start, stop, key] parts of {c} entries"
            )
    for key in ("anchors", "anchor_box", "wrapper_kwargs", "env_id"):
        if key not in spec:
            raise _LoadError(f"agent.json: spec.{key} is missing")
    if not (spec["env_id"] is None or isinstance(spec["env_id"], str)):
        raise _LoadError("agent.json: spec.env_id must be a string or None")
    if not (spec["wrapper_kwargs"] is None or isinstance(spec["wrapper_kwargs"], dict)):
        raise _LoadError("agent.json: spec.wrapper_kwargs must be a dict or None")
    # Files written before these were recorded lack them.
    if not isinstance(spec.get("make_kwargs", {}), dict):
        raise _LoadError("agent.json: spec.make_kwargs must be a dict")
    unstored = spec.get("unstored_make_kwargs", [])
    if not (isinstance(unstored, list) and all(isinstance(k, str) for k in unstored)):
        raise _LoadError("agent.json: spec.unstored_make_kwargs must be a list of names")
    out["spec"] = spec
    if not isinstance(meta.get("predict_rng"), dict):
        raise _LoadError("agent.json: predict_rng must be a dict (a PCG64 state)")
    out["predict_rng"] = meta["predict_rng"]
    return out


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Sequence):
        return list(o)
    raise TypeError(f"cannot store {type(o).__name__} in agent.json")
