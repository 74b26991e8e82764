"""The benchmark runner: tasks × agents × seeds, in parallel, resumable.

Every run builds an agent with ``make_agent(name, TaskSpec, seed, overrides)`` (from
:mod:`waypoint_rl.baselines`), trains it for the task's budget of episodes while recording
every training episode, evaluates it on fixed seeded episodes (seeds ``1_000_000 + i``) and
appends one record to the results file (:mod:`waypoint_rl.bench.results` describes the
file and the record). A waypoint agent's run (``ours``, ``ours-paper``) also leaves a frame
strip of its greedy plan on the first evaluation episode beside the results file
(:mod:`waypoint_rl.bench.strips`; ``strips=False`` renders none). Runs already in the file are
skipped, so an interrupted sweep resumes where it stopped; a run that raises records an
``"error"`` line (with its traceback) and is retried by the next sweep.

Backends: ``"process"`` (default) runs ``workers`` spawned worker processes
(``ProcessPoolExecutor``, spawn context), each with ``RAYON_NUM_THREADS=1`` and one torch
thread; ``"ray"`` runs each run as a Ray task (one CPU each) on a local or remote cluster;
``workers=0`` runs everything in this process, one run after another (for debugging).

Example:
    >>> from waypoint_rl.bench import run_sweep
    >>> summary = run_sweep("metaworld-smoke", "results.jsonl", agents=["ours"], seeds=2,
    ...                     episodes=20, eval_episodes=5, workers=2)  # doctest: +SKIP
    >>> summary.failed  # doctest: +SKIP
    0
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shlex
import subprocess
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Protocol

from waypoint_rl.bench.results import (
    EVAL_SEED,
    SCHEMA_VERSION,
    ResultsWriter,
    config_hash,
    done_keys,
    read_records,
    repair_torn_tail,
    to_jsonable,
)
from waypoint_rl.bench.suites import Suite, get_suite, task_spec
from waypoint_rl.config import SUCCESS_RULES

#: A callable with ``waypoint_rl.baselines.make_agent``'s signature,
#: ``factory(name, task, seed, overrides, budget=episodes) -> BenchAgent``. It must be
#: picklable (a module-level function) to reach worker processes.
AgentFactory = Callable[..., Any]

#: Packages whose versions each record carries (those installed).
VERSIONED_PACKAGES = (
    "waypoint_rl",
    "numpy",
    "scipy",
    "gymnasium",
    "metaworld",
    "mujoco",
    "robosuite",
    "torch",
    "stable-baselines3",
    "rsl-rl-lib",
    "ray",
)
#: Environment of every worker: one thread for the engine (rayon) and for BLAS / torch.
WORKER_ENV = {
    "RAYON_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}
BACKENDS = ("process", "ray")
#: What ``BenchAgent.evaluate`` must return (the report reads these).
EVAL_KEYS = ("success_rate", "mean_return", "successes", "returns")
#: The key under which a run's record carries its strip PNG (bytes) from the worker to the
#: sweep, which stores the file and removes the key before the record is written.
STRIP_PNG = "_strip_png"


# ---------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: what to train, how long, with which seed.

    ``requested`` is the config that identifies it (hashed into ``config_hash``): the task's
    TaskSpec fields, the agent's overrides, the training and evaluation budgets.
    """

    suite: str
    task: str
    agent: str
    seed: int
    episodes: int
    eval_episodes: int
    task_fields: dict[str, Any]
    overrides: dict[str, Any] = field(default_factory=dict)
    eval_seed: int = EVAL_SEED

    @property
    def requested(self) -> dict[str, Any]:
        """The config of the run as requested (before the agent fills in its defaults)."""
        return {
            "task": self.task_fields,
            "overrides": self.overrides,
            "episodes": self.episodes,
            "eval_episodes": self.eval_episodes,
            "eval_seed": self.eval_seed,
        }

    @property
    def config_hash(self) -> str:
        """The hash of :attr:`requested`: part of the run's key."""
        return config_hash(self.requested)

    @property
    def key(self) -> tuple[str, str, str, int, int, str]:
        """``(suite, task, agent, seed, episodes, config_hash)``."""
        return (self.suite, self.task, self.agent, self.seed, self.episodes, self.config_hash)

    def describe(self) -> str:
        """``reach-v3 / ours / seed 0`` for log lines."""
        return f"{self.task} / {self.agent} / seed {self.seed}"


def package_versions() -> dict[str, str]:
    """Versions of the installed packages in :data:`VERSIONED_PACKAGES`, and Python's."""
    out = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        with contextlib.suppress(PackageNotFoundError):
            out[name] = version(name)
    return out


def cpu_model() -> str | None:
    """The CPU's model name (``/proc/cpuinfo``'s first ``model name``), None where unknown."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and value.strip():
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info() -> dict[str, Any]:
    """What the run ran on, without the host's name: CPU model and count, platform,
    architecture."""
    affinity = getattr(os, "sched_getaffinity", None)
    return {
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(affinity(0)) if affinity else os.cpu_count(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "python": platform.python_version(),
    }


def _git(where: str | Path | None, *args: str) -> subprocess.CompletedProcess[str]:
    """``git ARGS`` in the checkout holding ``where`` (default: this package's source);
    raises ``OSError`` / ``SubprocessError`` where git cannot run."""
    cwd = Path(where) if where is not None else Path(__file__).resolve().parent
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=30)


def interpreter() -> str:
    """The Python that runs this, as the command line records it: relative to the working
    directory when it lives under it (``.venv/bin/python`` from the repository, as ``make``
    runs it), else its name (no machine's absolute paths in committed results)."""
    exe = Path(sys.executable)
    try:
        return str(exe.relative_to(Path.cwd()))
    except ValueError:
        return exe.name


def git_commit(where: str | Path | None = None) -> dict[str, Any]:
    """``{"commit": HEAD or None, "dirty": bool or None}`` of the git checkout holding
    ``where`` (default: this package's source), None where there is no git or no checkout.
    A dirty tree also gets ``"diff_sha256"``: the SHA-256 of ``git diff HEAD`` (tracked
    files), so a record says which uncommitted changes it ran with."""
    try:
        head = _git(where, "rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        status = _git(where, "status", "--porcelain", "--untracked-files=no")
        dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
        out: dict[str, Any] = {"commit": head.stdout.strip() or None, "dirty": dirty}
        if dirty:
            diff = _git(where, "diff", "HEAD", "--binary")
            if diff.returncode == 0:
                out["diff_sha256"] = hashlib.sha256(diff.stdout.encode()).hexdigest()
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return out


def repository_root(where: str | Path | None = None) -> Path | None:
    """The top of the git checkout holding ``where`` (default: this package's source)."""
    try:
        top = _git(where, "rev-parse", "--show-toplevel")
    except (OSError, subprocess.SubprocessError):
        return None
    path = top.stdout.strip()
    return Path(path).resolve() if top.returncode == 0 and path else None


def check_committed_results(out: str | Path, git: Mapping[str, Any], allow_dirty: bool) -> None:
    """Refuse to write a committed results file (under this checkout's
    ``benchmarks/results/``) from a tree with uncommitted changes, unless ``allow_dirty``:
    a committed result must come from a recorded commit. Files elsewhere are never refused."""
    if allow_dirty or not git.get("dirty"):
        return
    root = repository_root()
    if root is None:
        return
    results = root / "benchmarks" / "results"
    target = Path(out).resolve()
    if target.is_relative_to(results):
        raise ValueError(
            f"--out: {out} is a committed results file (under {results}), but the tree at "
            f"{git.get('commit')} has uncommitted changes; commit them, or pass "
            "--allow-dirty (allow_dirty=True) to record the diff's hash with every run"
        )


def _limit_threads(parent: int | None = None) -> None:
    """A worker's set-up: one thread for the engine and BLAS (before they start their
    pools), and, on Linux, an exit when the sweep's process dies. A parent killed with
    SIGKILL cannot stop its workers, so each asks the kernel for SIGTERM when its parent
    goes (``prctl(PR_SET_PDEATHSIG)``), and exits at once when the parent ``parent`` is
    already gone."""
    os.environ.update(WORKER_ENV)
    if sys.platform.startswith("linux") and parent is not None:
        import ctypes
        import signal

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        if os.getppid() != parent:
            os._exit(1)


def default_agent_factory(*args: Any, **kwargs: Any) -> Any:
    """``waypoint_rl.baselines.make_agent`` (same arguments), imported in the worker when
    the first agent is made; the runner passes ``budget``, the run's training episodes
    (``ours`` sizes its per-waypoint schedule by it)."""
    return _baselines().make_agent(*args, **kwargs)


def _baselines() -> Any:
    """The agent registry, :mod:`waypoint_rl.baselines.registry` (``make_agent`` and
    ``AGENTS``), imported on first use."""
    try:
        from waypoint_rl.baselines import registry
    except ImportError as e:
        raise ImportError(
            f"the benchmark agents come from waypoint_rl.baselines, which failed to import: {e}"
        ) from e
    return registry


def known_agent_names() -> tuple[str, ...]:
    """The agents ``make_agent`` knows (``waypoint_rl.baselines.AGENTS``)."""
    return tuple(_baselines().AGENTS)


def execute_run(
    spec: RunSpec, context: Mapping[str, Any], agent_factory: AgentFactory | None = None
) -> dict[str, Any]:
    """Run one benchmark run and return its record; never raises (a failure becomes an
    ``"error"`` record with the traceback). Runs in a worker process or Ray task (whose
    environment already holds :data:`WORKER_ENV`), or in the caller's process for
    ``workers=0``, whose threads it leaves alone."""
    isolated = context.get("backend") != "inline"
    factory = agent_factory or default_agent_factory
    started = datetime.now(UTC)
    t0 = time.perf_counter()
    train: dict[str, list[Any]] = {"returns": [], "successes": [], "low_level_steps": []}
    record: dict[str, Any] = _base_record(spec, context)
    record["started_at"] = started.isoformat(timespec="seconds")
    stage = "make_agent"
    agent = None
    strip_png: bytes | None = None
    try:
        task = task_spec(spec.task_fields)
        agent = factory(spec.agent, task, spec.seed, dict(spec.overrides), budget=spec.episodes)
        record["config"]["agent"] = to_jsonable(getattr(agent, "config", {}))
        if isolated and "torch" in sys.modules:  # one thread, without importing torch for all
            sys.modules["torch"].set_num_threads(1)

        def on_episode(ep: Mapping[str, Any]) -> None:
            train["returns"].append(float(ep["ret"]))
            train["successes"].append(bool(ep["success"]))
            train["low_level_steps"].append(int(ep["low_level_steps"]))

        stage = "train"
        t_train = time.perf_counter()
        agent.train(spec.episodes, on_episode=on_episode)
        record["train_s"] = time.perf_counter() - t_train
        stage = "evaluate"
        t_eval = time.perf_counter()
        result = agent.evaluate(spec.eval_episodes, seed=spec.eval_seed)
        record["eval_s"] = time.perf_counter() - t_eval
        missing = [k for k in EVAL_KEYS if k not in (result or {})]
        if missing:
            raise ValueError(f"{spec.agent}.evaluate() returned no {missing} (got {result!r})")
        record["eval"] = {
            **to_jsonable(result),
            "success_rule": task.success,  # what the successes above counted
            "episodes": spec.eval_episodes,
            "seeds": [spec.eval_seed, spec.eval_seed + spec.eval_episodes - 1],
        }
        record["status"] = "ok"
        if context.get("strips") and getattr(agent, "plans_waypoints", False):
            try:  # a strip that fails records why, and the run stays "ok"
                from waypoint_rl.bench.strips import render_run_strip

                record["strip"], strip_png = render_run_strip(
                    agent, spec.task_fields, spec.seed, spec.eval_seed
                )
            except Exception as e:
                record["strip"] = {"error": {"type": type(e).__name__, "message": str(e)}}
    except (Exception, SystemExit) as e:  # a failing run must never take the sweep down
        record["status"] = "error"
        record["error"] = {
            "stage": stage,
            "type": type(e).__name__,
            "message": str(e),
            "traceback": traceback.format_exc(),
        }
    finally:
        close = getattr(agent, "close", None)
        if callable(close):
            with contextlib.suppress(Exception):
                close()
    record["train"] = {
        **train,
        "episodes": len(train["returns"]),
        "total_low_level_steps": int(sum(train["low_level_steps"])),
    }
    record["wall_s"] = time.perf_counter() - t0
    record["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    out = to_jsonable(record)
    if strip_png is not None:  # the PNG travels with the record; the sweep stores it
        out[STRIP_PNG] = strip_png
    return out


def save_strip(record: dict[str, Any], results: str | Path) -> None:
    """Store the strip PNG a run's record carries (:data:`STRIP_PNG`, removed from it) in
    the strips folder of the results file ``results`` and put its path, relative to the
    results file's folder, into ``record["strip"]["path"]``; a file that cannot be written
    becomes the strip's error instead. Never raises."""
    png = record.pop(STRIP_PNG, None)
    if png is None or not isinstance(record.get("strip"), dict):
        return
    from waypoint_rl.bench.strips import strip_name, strips_dir

    folder = strips_dir(results)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / strip_name(record)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(png)
        os.replace(tmp, path)
    except (OSError, KeyError, TypeError, ValueError) as e:
        record["strip"] = {
            **{k: v for k, v in record["strip"].items() if k != "path"},
            "error": {"type": type(e).__name__, "message": f"storing the strip: {e}"},
        }
        return
    record["strip"]["path"] = f"{folder.name}/{path.name}"


def _base_record(spec: RunSpec, context: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "schema": SCHEMA_VERSION,
        "status": "running",
        "suite": spec.suite,
        "task": spec.task,
        "agent": spec.agent,
        "seed": spec.seed,
        "episodes": spec.episodes,
        "eval_episodes": spec.eval_episodes,
        "eval_seed": spec.eval_seed,
        "config_hash": spec.config_hash,
        "config": {"agent": None, **spec.requested},
        "command": context.get("command"),
        "git": context.get("git"),
        "backend": context.get("backend"),
        "versions": package_versions(),
        "machine": machine_info(),
        "train_s": None,
        "eval_s": None,
        "eval": None,
        "strip": None,
        "error": None,
    }


def _error_record(spec: RunSpec, context: Mapping[str, Any], e: BaseException) -> dict:
    """The record of a run whose worker died (no record came back from it)."""
    record = _base_record(spec, context)
    record["status"] = "error"
    record["error"] = {
        "stage": "worker",
        "type": type(e).__name__,
        "message": f"the worker running it died or could not run it: {e}",
        "traceback": "".join(traceback.format_exception(e)),
    }
    record["train"] = {
        "returns": [],
        "successes": [],
        "low_level_steps": [],
        "episodes": 0,
        "total_low_level_steps": 0,
    }
    record["wall_s"] = None
    record["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    return to_jsonable(record)


# ---------------------------------------------------------------------------- planning
def parse_seeds(text: str | int | Sequence[int]) -> list[int]:
    """``"3"`` or 3 → ``[0, 1, 2]``; ``"0,2,5"`` → ``[0, 2, 5]``; ``"7,"`` → ``[7]``;
    a sequence passes through. Raises ``ValueError`` naming ``--seeds``."""
    if isinstance(text, int) and not isinstance(text, bool):
        values: list[int] = list(range(text)) if text >= 1 else []
        if not values:
            raise ValueError(f"--seeds: expected a count >= 1 or a list, got {text!r}")
        return values
    if not isinstance(text, str):
        seeds = [int(s) for s in text]
    else:
        parts = [p.strip() for p in text.split(",")]
        try:
            if len(parts) == 1:
                n = int(parts[0])
                if n < 1:
                    raise ValueError
                return list(range(n))
            seeds = [int(p) for p in parts if p]
        except ValueError:
            raise ValueError(
                f"--seeds: expected a count N (seeds 0..N-1) or a comma list like 0,1,2, got "
                f"{text!r}"
            ) from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: expected distinct non-negative seeds, got {text!r}")
    return seeds


def parse_overrides(pairs: Sequence[str], agents: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``["ours.n_members=5", "sac.learning_rate=3e-4"]`` → ``{"ours": {"n_members": 5},
    "sac": {"learning_rate": 0.0003}}`` (values parsed as JSON when they can be). Raises
    ``ValueError`` naming ``--set`` for a malformed pair or an agent not in ``agents``."""
    import json

    out: dict[str, dict[str, Any]] = {}
    for pair in pairs:
        head, sep, value = pair.partition("=")
        agent, dot, key = head.partition(".")
        if not sep or not dot or not agent or not key:
            raise ValueError(
                f"--set: expected agent.key=value (e.g. ours.n_members=5), got {pair!r}"
            )
        if agent not in agents:
            raise ValueError(
                f"--set {pair}: agent {agent!r} is not among the agents {list(agents)}"
            )
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        out.setdefault(agent, {})[key] = parsed
    return out


def plan_runs(
    suite: Suite,
    agents: Sequence[str],
    seeds: Sequence[int],
    *,
    episodes: int | None = None,
    episodes_per_waypoint: int | None = None,
    eval_episodes: int | None = None,
    tasks: Sequence[str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    success: str | None = None,
) -> list[RunSpec]:
    """Every run of a sweep, seed-major (all tasks and agents of seed 0 first, so a partial
    sweep already compares every agent). Budgets default to the suite's; ``success``
    (``"any"`` or ``"final"``) replaces every task's success rule (a task setting, so it is
    part of the run's config and its hash)."""
    if success is not None and (not isinstance(success, str) or success not in SUCCESS_RULES):
        raise ValueError(f"--success: expected one of {list(SUCCESS_RULES)}, got {success!r}")
    if episodes is not None and episodes_per_waypoint is not None:
        raise ValueError("--episodes and --episodes-per-waypoint: give one or the other")
    for name, v in (
        ("--episodes", episodes),
        ("--episodes-per-waypoint", episodes_per_waypoint),
        ("--eval-episodes", eval_episodes),
    ):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")
    selected = list(suite.tasks)
    if tasks is not None:
        unknown = sorted(set(tasks) - set(suite.task_names))
        if unknown:
            raise ValueError(
                f"--tasks: {unknown} not in suite {suite.name!r}; its tasks are {suite.task_names}"
            )
        selected = [t for t in suite.tasks if t["task"] in set(tasks)]
    overrides = overrides or {}
    if success is not None:
        selected = [task_spec({**t, "success": success}).to_dict() for t in selected]
    runs = []
    for seed in seeds:
        for t in selected:
            e = episodes if episodes is not None else suite.episodes_for(t, episodes_per_waypoint)
            for agent in agents:
                runs.append(
                    RunSpec(
                        suite=suite.name,
                        task=t["task"],
                        agent=agent,
                        seed=int(seed),
                        episodes=e,
                        eval_episodes=eval_episodes or suite.eval_episodes,
                        task_fields=dict(t),
                        overrides=dict(overrides.get(agent, {})),
                    )
                )
    return runs


# ---------------------------------------------------------------------------- backends
class _Backend(Protocol):
    slots: int

    def submit(self, spec: RunSpec) -> Any: ...

    def wait(self, handles: Sequence[Any]) -> list[Any]: ...

    def result(self, handle: Any) -> dict[str, Any]: ...

    def close(self, cancel: bool = False) -> None: ...


class _InlineBackend:
    """Runs in this process, one at a time (``workers=0``)."""

    slots = 1

    def __init__(self, context: Mapping[str, Any], factory: AgentFactory | None) -> None:
        self._context, self._factory = context, factory

    class _Done:
        """A finished run's record, as a hashable handle."""

        __slots__ = ("record",)

        def __init__(self, record: dict[str, Any]) -> None:
            self.record = record

    def submit(self, spec: RunSpec) -> Any:
        return self._Done(execute_run(spec, self._context, self._factory))

    def wait(self, handles: Sequence[Any]) -> list[Any]:
        return list(handles)

    def result(self, handle: Any) -> dict[str, Any]:
        return handle.record

    def close(self, cancel: bool = False) -> None:
        pass


class _ProcessBackend:
    """A pool of spawned worker processes; a pool whose worker died is replaced."""

    def __init__(
        self, workers: int, context: Mapping[str, Any], factory: AgentFactory | None
    ) -> None:
        self.slots = workers
        self._context, self._factory = context, factory
        self._current: set[Any] = set()  # futures of the current pool
        self._pool = self._new_pool()

    def _new_pool(self) -> Any:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._current = set()
        return ProcessPoolExecutor(
            max_workers=self.slots,
            mp_context=mp.get_context("spawn"),
            initializer=_limit_threads,
            initargs=(os.getpid(),),
        )

    def submit(self, spec: RunSpec) -> Any:
        future = self._pool.submit(execute_run, spec, self._context, self._factory)
        self._current.add(future)
        return future

    def wait(self, handles: Sequence[Any]) -> list[Any]:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> dict[str, Any]:
        from concurrent.futures.process import BrokenProcessPool

        try:
            return handle.result()
        except BrokenProcessPool:
            # Every run in flight on a broken pool is lost (each gets an error record); the
            # first of them to come back replaces the pool for the runs still to start.
            if handle in self._current:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
            raise
        finally:
            self._current.discard(handle)

    def close(self, cancel: bool = False) -> None:
        if cancel:
            # Interrupted: runs in flight are not recorded (the next sweep reruns them), so
            # stop their workers now rather than wait for them. ProcessPoolExecutor has no
            # public way to do that before Python 3.14 (terminate_workers).
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    proc.terminate()
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _RayBackend:
    """Each run a Ray task with one CPU, on the cluster at ``address`` (or a local one)."""

    def __init__(
        self,
        workers: int,
        address: str | None,
        context: Mapping[str, Any],
        factory: AgentFactory | None,
    ) -> None:
        from waypoint_rl._extras import require

        ray = require("ray", "ray", "--backend ray (or use --backend process)")
        self._ray = ray
        self._owner = not ray.is_initialized()
        if self._owner:
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address in (None, "local"):
                kwargs["num_cpus"] = workers
            ray.init(address=address, **kwargs)
        self.slots = workers
        self._context, self._factory = context, factory
        self._task = ray.remote(num_cpus=1, max_retries=0)(execute_run).options(
            runtime_env={"env_vars": dict(WORKER_ENV)}
        )

        self._inflight: set[Any] = set()

    def submit(self, spec: RunSpec) -> Any:
        ref = self._task.remote(spec, self._context, self._factory)
        self._inflight.add(ref)
        return ref

    def wait(self, handles: Sequence[Any]) -> list[Any]:
        ready, _ = self._ray.wait(list(handles), num_returns=1)
        return ready

    def result(self, handle: Any) -> dict[str, Any]:
        self._inflight.discard(handle)
        return self._ray.get(handle)

    def close(self, cancel: bool = False) -> None:
        if cancel:  # interrupted: stop the runs in flight on the cluster too
            for ref in self._inflight:
                with contextlib.suppress(Exception):
                    self._ray.cancel(ref, force=True)
        if self._owner:
            self._ray.shutdown()


# ---------------------------------------------------------------------------- the sweep
@dataclass
class SweepSummary:
    """What a sweep did: ``planned`` runs, of which ``skipped`` were already done, ``ran``
    were run now, ``failed`` of those raised (their error records are in the file)."""

    out: Path
    planned: int
    skipped: int
    ran: int = 0
    failed: int = 0
    torn_bytes: int = 0
    failures: list[str] = field(default_factory=list)


def run_sweep(
    suite: Suite | str,
    out: str | Path,
    *,
    agents: Sequence[str] | None = None,
    seeds: int | str | Sequence[int] | None = None,
    episodes: int | None = None,
    episodes_per_waypoint: int | None = None,
    eval_episodes: int | None = None,
    tasks: Sequence[str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    success: str | None = None,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    agent_factory: AgentFactory | None = None,
    known_agents: Sequence[str] | None = None,
    progress: bool = True,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
    allow_dirty: bool = False,
    strips: bool = True,
) -> SweepSummary:
    """Run every (task, agent, seed) of a suite not yet in ``out``, appending one record per
    finished run.

    Args:
        suite: a :class:`Suite` or the name of a packaged one.
        out: the results file (JSONL); created, or resumed when it exists.
        agents: agent names (default: the suite's, else every known agent).
        seeds: a count N (seeds 0..N-1), a ``"0,1,2"`` list or a sequence (default: the
            suite's count).
        episodes: training episodes of every run (default: the suite's per-task budget);
            ``episodes_per_waypoint`` instead gives ``num_waypoints ×`` it per task.
        eval_episodes: evaluation episodes per run (default: the suite's).
        tasks: a subset of the suite's tasks.
        overrides: per-agent settings, ``{"ours": {"n_members": 5}}``.
        success: ``"any"`` or ``"final"``: when an episode counts as a success, for every
            task (default: each task's own ``success``, ``"any"`` unless its suite says).
        workers: parallel runs; 0 runs them in this process one after another.
        backend: ``"process"`` or ``"ray"``; ``address`` is the Ray cluster (None or
            ``"local"`` starts a local one with ``workers`` CPUs, ``"auto"`` joins a running one).
        agent_factory: replaces ``make_agent`` (same signature, picklable), e.g. in tests;
            ``known_agents`` then lists the names it accepts (None: any).
        progress: show a tqdm bar (runs done, running, failed).
        command: the command line recorded in every record (default: ``sys.argv``).
        log: where one line per finished run goes (default: above the progress bar).
        allow_dirty: write into this checkout's ``benchmarks/results/`` although the tree
            has uncommitted changes (refused otherwise; the records carry the diff's hash).
        strips: render the frame strip of every waypoint agent's run (``ours``,
            ``ours-paper``) into ``<out>-strips/`` (:mod:`waypoint_rl.bench.strips`); a
            strip that fails records its error and never fails the run.
    """
    if isinstance(suite, str):
        suite = get_suite(suite)
    if backend not in BACKENDS:
        raise ValueError(f"--backend: expected one of {BACKENDS}, got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"--workers: expected an integer >= 0, got {workers!r}")
    if backend == "ray" and workers < 1:
        raise ValueError("--workers: the ray backend needs at least 1")
    if known_agents is None and agent_factory is None:
        known_agents = known_agent_names()
    if agents is None:
        agents = list(suite.agents) if suite.agents else list(known_agents or ())
    agents = list(agents)
    if not agents:
        raise ValueError("--agents: no agents given")
    if len(set(agents)) != len(agents):
        raise ValueError(f"--agents: an agent is listed twice in {agents}")
    if known_agents is not None:
        unknown = [a for a in agents if a not in known_agents]
        if unknown:
            raise ValueError(
                f"--agents: unknown agent(s) {unknown}; the agents are {list(known_agents)}"
            )
    seed_list = parse_seeds(suite.seeds if seeds is None else seeds)
    for agent in overrides or {}:
        if agent not in agents:
            raise ValueError(f"--set: agent {agent!r} is not among the agents {agents}")
    runs = plan_runs(
        suite,
        agents,
        seed_list,
        episodes=episodes,
        episodes_per_waypoint=episodes_per_waypoint,
        eval_episodes=eval_episodes,
        tasks=tasks,
        overrides=overrides,
        success=success,
    )
    out = Path(out)
    git = git_commit()
    check_committed_results(out, git, allow_dirty)
    emit = log or _tqdm_write
    with ResultsWriter(out) as writer:  # the lock first: nobody else appends while we read
        torn = repair_torn_tail(out)
        if torn:
            emit(f"{out}: dropped a torn last line ({torn} bytes) left by an interrupted write")
        done = done_keys(read_records(out))
        todo = [r for r in runs if r.key not in done]
        summary = SweepSummary(
            out=out, planned=len(runs), skipped=len(runs) - len(todo), torn_bytes=torn
        )
        n_tasks = len({r.task for r in runs})
        emit(
            f"{suite.name}: {len(runs)} runs ({n_tasks} tasks x {len(agents)} agents x "
            f"{len(seed_list)} seeds), {summary.skipped} already in {out}, {len(todo)} to run "
            + ("in this process" if workers == 0 else f"on {workers} {backend} workers")
        )
        if todo:
            context = {
                "command": command or shlex.join(["waypoint-rl", *sys.argv[1:]]),
                "git": git,
                "backend": "inline" if workers == 0 else backend,
                "strips": bool(strips),
            }
            _drive(
                todo,
                context,
                writer,
                summary,
                workers,
                backend,
                address,
                agent_factory,
                progress,
                emit,
            )
    return summary


def _tqdm_write(line: str) -> None:
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)


def _drive(
    todo: list[RunSpec],
    context: dict[str, Any],
    writer: ResultsWriter,
    summary: SweepSummary,
    workers: int,
    backend: str,
    address: str | None,
    factory: AgentFactory | None,
    progress: bool,
    emit: Callable[[str], None],
) -> None:
    """Keep ``slots`` runs in flight, write each record as it comes back."""
    from tqdm import tqdm

    if workers == 0:
        runner: _Backend = _InlineBackend(context, factory)
    elif backend == "ray":
        runner = _RayBackend(workers, address, context, factory)
    else:
        runner = _ProcessBackend(workers, context, factory)
    pending = deque(todo)
    inflight: dict[Any, RunSpec] = {}
    bar = tqdm(total=len(todo), unit="run", disable=not progress, file=sys.stderr, desc="runs")
    cancel = True
    try:
        while pending or inflight:
            while pending and len(inflight) < runner.slots:
                spec = pending.popleft()
                inflight[runner.submit(spec)] = spec
                bar.set_postfix(running=len(inflight), failed=summary.failed, refresh=True)
            for handle in runner.wait(list(inflight)):
                spec = inflight.pop(handle)
                try:
                    record = runner.result(handle)
                except Exception as e:  # the worker died: nothing came back
                    record = _error_record(spec, context, e)
                save_strip(record, summary.out)
                writer.append(record)
                summary.ran += 1
                if record["status"] == "ok":
                    emit(
                        f"done   {spec.describe()}: eval success "
                        f"{record['eval'].get('success_rate', float('nan')):.2f}, "
                        f"{record['wall_s']:.1f} s"
                    )
                else:
                    summary.failed += 1
                    err = record["error"]
                    line = f"{spec.describe()}: {err['type']}: {err['message']}".splitlines()[0]
                    summary.failures.append(line)
                    emit(f"FAILED {line} (error line written; a rerun retries it)")
                bar.update(1)
                bar.set_postfix(running=len(inflight), failed=summary.failed, refresh=True)
        cancel = False
    finally:
        bar.close()
        runner.close(cancel=cancel)
