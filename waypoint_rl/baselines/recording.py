"""Per-episode records taken at the env, and exact episode budgets for library training loops.

Every baseline is recorded the same way: an :class:`EpisodeRecorder` wraps the env the
library trains on and turns each finished episode into an ``EpisodeRecord`` (return with the
success bonus, success at any step, low-level steps executed).

SB3's ``learn`` and rsl-rl's ``OnPolicyRunner.learn`` count env steps or iterations, not
episodes, and stopping them from a callback loses work (SB3 drops the transition of the step
that stopped it; a PPO rollout cut short is discarded at the next ``learn``).
:class:`PausableTraining` runs the library's loop once, in a worker thread, and pauses it
inside the env's ``step`` at the first step of the episode beyond the budget: every update
the last budgeted episode triggers has run, nothing is lost, and ``train(a)`` then
``train(b)`` is exactly ``train(a + b)``. Only one thread runs at a time (the caller waits
while the worker trains), so results stay deterministic. No library offers this; it is
written here because it is small.

:class:`GlobalRng` gives each agent its own stream of Python's, NumPy's and torch's global
random generators (SB3 and rsl-rl draw from them), so agents trained in one process, even
interleaved, do not perturb each other.
"""

from __future__ import annotations

import random
import threading
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from waypoint_rl.baselines.types import EpisodeRecord


class EpisodeRecorder(gym.Wrapper):
    """Records every finished episode (terminated or truncated) of the env it wraps.

    A record holds the episode index (0-based, counted by this recorder), the return (the
    sum of this env's rewards, so the success bonus is included), ``success`` (``info
    ["success"]`` at the last step: in our envs the task's rule, sticky under ``"any"``, the
    last step's under ``"final"``) and the low-level steps executed
    (``info["low_level_steps"]`` summed over steps, 1 per step when absent). Put it outside
    any reward scaling meant for the learner only.

    ``on_episode(record)`` is called for each; ``before_episode()`` (if set) is called just
    before the first step of every episode: :class:`PausableTraining` blocks there.

    Example:
        >>> rec = EpisodeRecorder(make_lowlevel_env(task, seed=0), on_episode=print)
        >>> obs, info = rec.reset(seed=0)
        >>> for _ in range(task.episode_steps):  # prints {'episode': 0, 'ret': …} at the end
        ...     obs, reward, terminated, truncated, info = rec.step(rec.action_space.sample())
    """

    def __init__(
        self,
        env: gym.Env,
        on_episode: Callable[[EpisodeRecord], None] | None = None,
        before_episode: Callable[[], None] | None = None,
    ) -> None:
        super().__init__(env)
        self.on_episode = on_episode
        self.before_episode = before_episode
        self.records: list[EpisodeRecord] = []
        self._ret = 0.0
        self._steps = 0
        self._t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._ret, self._steps, self._t = 0.0, 0, 0
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._t == 0 and self.before_episode is not None:
            self.before_episode()
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        self._ret += float(reward)
        self._steps += int(info.get("low_level_steps", 1))
        if terminated or truncated:
            rec = EpisodeRecord(
                episode=len(self.records),
                ret=self._ret,
                success=bool(info.get("success", False)),
                low_level_steps=self._steps,
            )
            self.records.append(rec)
            if self.on_episode is not None:
                self.on_episode(rec)
        return obs, reward, terminated, truncated, info


class _Stop(BaseException):
    """Raised inside the worker's env step to unwind a closed training loop (a
    BaseException, so library code catching ``Exception`` cannot swallow it)."""


class PausableTraining:
    """Runs ``loop`` (a library's blocking training call) in a worker thread, ``episodes``
    at a time.

    The envs ``loop`` trains on must call :meth:`episode_finished` at each episode end and
    :meth:`before_episode` before each episode's first step (an :class:`EpisodeRecorder`
    with those hooks). :meth:`run` raises the budget by ``episodes``, lets the worker go
    and returns once it waits at the first step beyond the budget; an exception in the
    worker is re-raised in the caller. :meth:`close` ends the worker.

    ``multiple`` is the number of episodes that always end together (lock-stepped vector
    envs with fixed-length episodes): budgets must be multiples of it.
    """

    def __init__(self, loop: Callable[[], None], name: str = "training", multiple: int = 1):
        self._loop = loop
        self._name = name
        self.multiple = int(multiple)
        self._cond = threading.Condition()
        self._limit = 0
        self._completed = 0
        self._waiting = False
        self._finished = False
        self._closing = False
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    # ---------------------------------------------------------------- worker side
    def episode_finished(self, _record: Any = None) -> None:
        with self._cond:
            self._completed += 1

    def before_episode(self) -> None:
        with self._cond:
            while self._completed >= self._limit and not self._closing:
                self._waiting = True
                self._cond.notify_all()
                self._cond.wait()
            self._waiting = False
            if self._closing:
                raise _Stop

    def _main(self) -> None:
        try:
            self._loop()
        except _Stop:
            pass
        except BaseException as e:  # handed to the caller of run()
            self._error = e
        finally:
            with self._cond:
                self._finished = True
                self._cond.notify_all()

    # ---------------------------------------------------------------- caller side
    @property
    def episodes(self) -> int:
        """Episodes finished so far."""
        return self._completed

    def run(self, episodes: int) -> None:
        """Train for exactly ``episodes`` more episodes; returns when they are done and every
        update they trigger has run."""
        if self._closing:
            raise RuntimeError(f"{self._name}: closed")
        if self._finished:
            raise RuntimeError(f"{self._name}: the training loop has ended") from self._error
        if (self._limit + episodes) % self.multiple:
            raise ValueError(
                f"episodes: with {self.multiple} lock-stepped envs the total trained must be a "
                f"multiple of {self.multiple}; {self._limit} + {episodes} is not"
            )
        if episodes == 0:
            return
        with self._cond:
            self._limit += episodes
            if self._thread is None:
                import torch

                n_threads = torch.get_num_threads()

                def target() -> None:
                    torch.set_num_threads(n_threads)  # the caller's setting, in this thread
                    self._main()

                self._thread = threading.Thread(target=target, name=self._name, daemon=True)
                self._thread.start()
            else:
                self._cond.notify_all()
            while not self._finished and not (self._waiting and self._completed >= self._limit):
                self._cond.wait(timeout=1.0)
        if self._error is not None:
            raise self._error
        if self._finished:
            raise RuntimeError(
                f"{self._name}: the training loop ended after {self._completed} of "
                f"{self._limit} episodes"
            )
        if self._completed != self._limit:  # pragma: no cover - guarded by `multiple`
            raise RuntimeError(
                f"{self._name}: {self._completed} episodes ran for a budget of {self._limit}"
            )

    def close(self, timeout: float = 30.0) -> None:
        """Unwind the worker (it raises inside its env step) and wait for it."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)


class GlobalRng:
    """Own states of the process-global generators (Python ``random``, NumPy's legacy
    global, torch's CPU generator), swapped in by ``with rng:`` and saved back on exit.

    Example:
        >>> rng = GlobalRng(seed=0)
        >>> with rng:
        ...     model = SAC(...)  # seeds and draws only from this agent's streams
    """

    def __init__(self, seed: int) -> None:
        import torch

        outer = self._get()
        random.seed(seed)
        np.random.seed(seed % 2**32)
        torch.manual_seed(seed)
        self._state = self._get()
        self._set(outer)
        self._outer: list[tuple[Any, Any, Any]] = []

    @staticmethod
    def _get() -> tuple[Any, Any, Any]:
        import torch

        return random.getstate(), np.random.get_state(), torch.get_rng_state()

    @staticmethod
    def _set(state: tuple[Any, Any, Any]) -> None:
        import torch

        random.setstate(state[0])
        np.random.set_state(state[1])
        torch.set_rng_state(state[2])

    def __enter__(self) -> GlobalRng:
        self._outer.append(self._get())
        self._set(self._state)
        return self

    def __exit__(self, *exc: object) -> None:
        self._state = self._get()
        self._set(self._outer.pop())
