"""Wall time of one bandit interaction (plan + observe): torch+SLSQP reference vs. Rust.

The case timed is the authors' two-waypoint (T = 2) learner while it learns waypoint 2:

* ``plan(context)`` first re-maximises the frozen waypoint 1 on the MEAN of its saved
  ensemble, then maximises waypoint 2 on ONE randomly drawn member of the current
  ensemble (Thompson sampling) given the context and waypoint 1.  Each maximisation is
  scipy SLSQP on the negated prediction, box bounds, finite-difference gradients
  (scipy's default: no ``jac``), 5 starts (the waypoint of the highest-return sample in
  that waypoint's dataset plus 4 Gaussian perturbations of it, clipped into the box);
  the best result is kept.
* ``observe(context, trajectory, return)`` appends the sample and, once the dataset holds
  more than 30 samples, runs 100 Adam steps (lr 1e-3, MSE) per member of the N = 10
  ensemble (MLP 2x128, LeakyReLU 0.01, Xavier-uniform weights, zero biases), each step on
  its own minibatch of 30 drawn without replacement from the whole dataset.

Two implementations are timed side by side in the same process, alternating:

1. ``TorchSlsqpAgent`` (defined here), written the way the authors wrote it: ten separate
   ``nn.Sequential`` models, ten ``torch.optim.Adam``, a Python loop of single Adam steps,
   float32, SLSQP objective ``-model(torch.tensor(x)).item()`` (under ``torch.no_grad``,
   which only makes the reference faster).
2. ``waypoint_rl._core.SequentialBandit`` (the Rust engine).

Both see the same synthetic data (a smooth function of context and waypoints plus
noise) and the same inputs normalised to [-1, 1] by the known bounds.

The same run also reports, for the Rust side:

* the core's single-precision peak: the best GFLOP/s of a large square product (1024 x 1024)
  on one core through the engine's fused kernel (``_core.sgemm_gflops``), through
  ``matrixmultiply`` (the crate the engine used before it) and through torch at one
  thread; the highest of the three is the peak the training rate is compared with;
* one ``observe``'s training (N members x 100 Adam steps) through the fused kernel and
  through the reference path (``Ensemble.train(kernel=...)``), alternating, with their
  GFLOP/s and whether the two trained the same ensemble bit for bit;
* the GFLOP/s of ``observe`` at every size (the multiply-adds of the forward pass, the
  weight gradients and the back-propagated errors, 2 flops each) and its share of the peak
  (per core: at 2 threads, of twice the single-core peak);
* where the time per interaction goes as |D| grows: ``plan``, ``observe``, and, on an
  ensemble of the same shape and a dataset of the same size, ``Ensemble.train(x, y, 100)``
  (the training) and ``Ensemble.train(x, y, 0)`` (the argument conversion and the checks
  over the whole dataset that precede any step);
* memory at ``--memory-size`` samples (default 100,000): the learner's resident size (RSS
  growth) after the samples are added and after one ``observe``, bytes per stored sample
  (measured, and as the engine stores them: float32 inputs and target), and the size of
  ``to_bytes()``.

Reproduce (from the repository root)::

    make bench-speed
    # or
    .venv/bin/python benchmarks/agent_speed.py --sizes 30,300,1000,10000 --json bench.json
    .venv/bin/python benchmarks/agent_speed.py --quick --threads 1   # smoke test

``--threads`` is a comma-separated list of thread counts (default ``1,2``); each sets both
``torch.set_num_threads`` and ``RAYON_NUM_THREADS`` (the latter before ``waypoint_rl._core``
is imported), so with more than one the script runs itself once per count, one after the
other, and prints every count's rows together at the end (the peak and the memory are
measured in the first run only).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

TARGET_SPEEDUP = 30.0
TARGET_PEAK_FRACTION = 0.5  # observe's GFLOP/s against the measured single-core peak

CONTEXT_LOW = np.array([-0.1, -0.1, -0.1])
CONTEXT_HIGH = np.array([0.1, 0.1, 0.1])
WAYPOINT_LOW = np.array([-0.5, -0.5, -0.5, -1.0])
WAYPOINT_HIGH = np.array([0.5, 0.5, 0.5, 1.0])

# The authors' settings.
N_MEMBERS = 10
HIDDEN = [128, 128]
LR = 1e-3
BATCH_SIZE = 30
TRAIN_STEPS = 100
MIN_SAMPLES = 30
N_STARTS = 5
START_SIGMA = 0.2  # normalised [-1, 1] units: 0.1 m on a +-0.5 m box
NOISE_STD = 0.05  # observation noise of the synthetic return


# --------------------------------------------------------------------------- data


def true_return(contexts: np.ndarray, trajectories: np.ndarray) -> np.ndarray:
    """Smooth synthetic return of ``(n, c)`` contexts and ``(n, k, 4)`` trajectories."""
    contexts = np.atleast_2d(contexts)
    trajectories = np.asarray(trajectories)
    if trajectories.ndim == 2:
        trajectories = trajectories[None]
    w1 = trajectories[:, 0]
    target1 = contexts + np.array([0.0, 0.0, 0.05])
    d1 = np.sum((w1[:, :3] - target1) ** 2, axis=1)
    ret = 1.5 * np.exp(-d1 / (2 * 0.1**2)) + 0.25 * np.tanh(2.0 * w1[:, 3])
    if trajectories.shape[1] >= 2:
        w2 = trajectories[:, 1]
        target2 = w1[:, :3] + np.array([0.1, 0.0, 0.2])
        d2 = np.sum((w2[:, :3] - target2) ** 2, axis=1)
        grasp = 1.0 / (1.0 + np.exp(-4.0 * w1[:, 3]))
        ret = ret + 2.0 * grasp * np.exp(-d2 / (2 * 0.15**2)) - 0.25 * np.tanh(2.0 * w2[:, 3])
    return ret


def noisy_return(
    contexts: np.ndarray, trajectories: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    ret = true_return(contexts, trajectories)
    return ret + rng.normal(0.0, NOISE_STD, size=ret.shape)


def random_dataset(
    n: int, k: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` uniform-random contexts and ``k``-waypoint trajectories with noisy returns."""
    contexts = rng.uniform(CONTEXT_LOW, CONTEXT_HIGH, size=(n, CONTEXT_LOW.size))
    trajs = rng.uniform(WAYPOINT_LOW, WAYPOINT_HIGH, size=(n, k, WAYPOINT_LOW.size))
    return contexts, trajs, noisy_return(contexts, trajs, rng)


def normalise(v: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return 2.0 * (v - low) / (high - low) - 1.0


# --------------------------------------------------------------------- torch agent


class TorchSlsqpAgent:
    """The authors' agent in torch + scipy SLSQP (sequential waypoints, frozen earlier ones)."""

    def __init__(self, num_waypoints: int, seed: int) -> None:
        import torch

        self.torch = torch
        self.num_waypoints = num_waypoints
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        self.c = CONTEXT_LOW.size
        self.d = WAYPOINT_LOW.size
        self.current_waypoint = 0
        # Frozen waypoints: (models, best waypoint seen for that waypoint).
        self.frozen: list[tuple[list[Any], np.ndarray]] = []
        self.nfev_log: list[dict[str, int]] = []
        self._new_ensemble()

    # ---- model
    def _make_mlp(self, in_dim: int) -> Any:
        nn = self.torch.nn
        layers: list[Any] = []
        prev = in_dim
        for h in HIDDEN:
            layers += [nn.Linear(prev, h), nn.LeakyReLU(0.01)]
            prev = h
        layers.append(nn.Linear(prev, 1))
        for layer in layers:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight)
                nn.init.zeros_(layer.bias)
        return nn.Sequential(*layers)

    def _new_ensemble(self) -> None:
        in_dim = self.c + (self.current_waypoint + 1) * self.d
        self.models = [self._make_mlp(in_dim) for _ in range(N_MEMBERS)]
        self.optims = [self.torch.optim.Adam(m.parameters(), lr=LR) for m in self.models]
        self.contexts: list[np.ndarray] = []
        self.trajs: list[np.ndarray] = []
        self.returns: list[float] = []

    def freeze(self) -> None:
        """Save the current ensemble and best waypoint; move on to the next waypoint."""
        self.frozen.append((self.models, self._best_seen()))
        self.current_waypoint += 1
        self._new_ensemble()

    # ---- data
    def add_samples(self, contexts: np.ndarray, trajs: np.ndarray, returns: np.ndarray) -> None:
        for c, t, r in zip(contexts, trajs, returns, strict=True):
            self.contexts.append(np.asarray(c, dtype=np.float64))
            self.trajs.append(np.asarray(t, dtype=np.float64).reshape(-1, self.d))
            self.returns.append(float(r))

    def _inputs(self, contexts: np.ndarray, trajs: np.ndarray) -> np.ndarray:
        """Model input ``[context, waypoint_1..waypoint_k]`` normalised to [-1, 1]."""
        n = contexts.shape[0]
        c = normalise(contexts, CONTEXT_LOW, CONTEXT_HIGH)
        w = normalise(trajs, WAYPOINT_LOW, WAYPOINT_HIGH).reshape(n, -1)
        return np.concatenate([c, w], axis=1).astype(np.float32)

    def _best_seen(self) -> np.ndarray:
        if not self.returns:
            return 0.5 * (WAYPOINT_LOW + WAYPOINT_HIGH)
        best = int(np.argmax(self.returns))
        return self.trajs[best][self.current_waypoint].copy()

    # ---- planning
    def _maximise(self, objective: Any, best: np.ndarray) -> tuple[np.ndarray, int]:
        from scipy.optimize import minimize

        half = 0.5 * (WAYPOINT_HIGH - WAYPOINT_LOW)
        starts = [best] + [
            np.clip(
                best + self.rng.normal(0.0, START_SIGMA * half),
                WAYPOINT_LOW,
                WAYPOINT_HIGH,
            )
            for _ in range(N_STARTS - 1)
        ]
        bounds = list(zip(WAYPOINT_LOW, WAYPOINT_HIGH, strict=True))
        best_x, best_f, nfev = best, np.inf, 0
        for x0 in starts:
            res = minimize(objective, x0, method="SLSQP", bounds=bounds)
            nfev += int(res.nfev)
            if res.fun < best_f:
                best_x, best_f = res.x, float(res.fun)
        return np.clip(best_x, WAYPOINT_LOW, WAYPOINT_HIGH), nfev

    def plan(self, context: np.ndarray) -> np.ndarray:
        torch = self.torch
        context = np.asarray(context, dtype=np.float64)
        c_norm = normalise(context, CONTEXT_LOW, CONTEXT_HIGH)
        planned: list[np.ndarray] = []
        nfev = {"frozen": 0, "current": 0}

        def prefix() -> np.ndarray:
            parts = [c_norm] + [normalise(w, WAYPOINT_LOW, WAYPOINT_HIGH) for w in planned]
            return np.concatenate(parts)

        with torch.no_grad():
            for models, best in self.frozen:
                pre = prefix()

                def mean_objective(
                    x: np.ndarray, pre: np.ndarray = pre, models: Any = models
                ) -> float:
                    inp = np.concatenate([pre, normalise(x, WAYPOINT_LOW, WAYPOINT_HIGH)])
                    t = torch.tensor(inp, dtype=torch.float32)
                    return -torch.stack([m(t) for m in models]).mean().item()

                w, n = self._maximise(mean_objective, best)
                planned.append(w)
                nfev["frozen"] += n

            model = self.models[int(self.rng.integers(N_MEMBERS))]
            pre = prefix()

            def objective(x: np.ndarray) -> float:
                inp = np.concatenate([pre, normalise(x, WAYPOINT_LOW, WAYPOINT_HIGH)])
                return -model(torch.tensor(inp, dtype=torch.float32)).item()

            w, n = self._maximise(objective, self._best_seen())
            planned.append(w)
            nfev["current"] += n
        self.nfev_log.append(nfev)
        return np.stack(planned)

    # ---- learning
    def observe(self, context: np.ndarray, traj: np.ndarray, ret: float) -> None:
        torch = self.torch
        self.add_samples(np.asarray(context)[None], np.asarray(traj)[None], np.array([ret]))
        n = len(self.returns)
        if n <= MIN_SAMPLES:
            return
        x_all = torch.from_numpy(self._inputs(np.stack(self.contexts), np.stack(self.trajs)))
        y_all = torch.tensor(self.returns, dtype=torch.float32).unsqueeze(1)
        loss_fn = torch.nn.MSELoss()
        for model, opt in zip(self.models, self.optims, strict=True):
            for _ in range(TRAIN_STEPS):
                idx = torch.from_numpy(self.rng.choice(n, BATCH_SIZE, replace=False))
                opt.zero_grad()
                loss = loss_fn(model(x_all[idx]), y_all[idx])
                loss.backward()
                opt.step()


# ---------------------------------------------------------------------- rust agent


def make_rust_agent(pretrain_episodes: int, seed: int) -> Any:
    from waypoint_rl._core import SequentialBandit

    return SequentialBandit(
        CONTEXT_LOW,
        CONTEXT_HIGH,
        WAYPOINT_LOW,
        WAYPOINT_HIGH,
        method="paper",  # the authors' agent, as the torch + SLSQP one implements it
        num_waypoints=2,
        episodes_per_waypoint=[pretrain_episodes, 100000],
        random_episodes=0,
        thompson_episodes=100000,
        noise_episodes=100000,
        n_members=N_MEMBERS,
        hidden=HIDDEN,
        lr=LR,
        batch_size=BATCH_SIZE,
        train_steps=TRAIN_STEPS,
        min_samples=MIN_SAMPLES,
        n_starts=N_STARTS,
        start_sigma=START_SIGMA,
        noise_prob=0.5,
        noise_sigma=0.1,
        gripper_index=None,
        gripper_flip_prob=0.5,
        reset_prob=0.0,
        reset_until=100,
        seed=seed,
    )


def input_dim_wp2() -> int:
    """Model inputs while learning waypoint 2: the context and two waypoints."""
    return CONTEXT_LOW.size + 2 * WAYPOINT_LOW.size


def observe_flops(input_dim: int) -> float:
    """Floating-point operations of one ``observe``'s training: per member and Adam step, a
    multiply-add (2 flops) per weight and minibatch row for the forward pass and for the
    weight gradient of every layer, and for the back-propagated error of every layer but the
    first. (Biases, activations, the loss and Adam are left out: they are elementwise.)"""
    dims = [input_dim, *HIDDEN, 1]
    macs = sum(
        BATCH_SIZE * dims[layer] * dims[layer + 1] * (2 if layer == 0 else 3)
        for layer in range(len(dims) - 1)
    )
    return 2.0 * macs * N_MEMBERS * TRAIN_STEPS


def ensemble_settings() -> dict[str, Any]:
    return {"n_members": N_MEMBERS, "hidden": HIDDEN, "lr": LR, "batch_size": BATCH_SIZE}


def normalised_dataset(size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Waypoint-2 model inputs (normalised) and standardised returns of ``size`` samples."""
    contexts, trajs, returns = random_dataset(size, 2, rng)
    x = np.concatenate(
        [
            normalise(contexts, CONTEXT_LOW, CONTEXT_HIGH),
            normalise(trajs, WAYPOINT_LOW, WAYPOINT_HIGH).reshape(size, -1),
        ],
        axis=1,
    )
    return x, (returns - returns.mean()) / max(float(returns.std()), 1e-12)


def measure_peak(n: int, seconds: float) -> dict[str, Any]:
    """Single-core GFLOP/s of an n x n float32 product through each implementation."""
    import torch

    from waypoint_rl import _core

    out: dict[str, Any] = {"n": n, "kernel_variant": _core.kernel_variant()}
    out["fused_gflops"] = _core.sgemm_gflops(n, seconds, "fused")
    out["matrixmultiply_gflops"] = _core.sgemm_gflops(n, seconds, "reference")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a = torch.rand(n, n, dtype=torch.float32)
        b = torch.rand(n, n, dtype=torch.float32)
        torch.mm(a, b)
        best, t_end = float("inf"), time.perf_counter() + seconds
        while time.perf_counter() < t_end or best == float("inf"):
            t0 = time.perf_counter()
            torch.mm(a, b)
            best = min(best, time.perf_counter() - t0)
        out["torch_gflops"] = 2.0 * n**3 / best / 1e9
    finally:
        torch.set_num_threads(threads)
    out["peak_gflops"] = max(out["fused_gflops"], out["matrixmultiply_gflops"], out["torch_gflops"])
    return out


def time_ensemble_train(
    size: int, steps: int, reps: int, seed: int, kernels: tuple[str, ...] = ("fused",)
) -> dict[str, Any]:
    """Median seconds of ``Ensemble.train(x, y, steps)`` at the authors' settings on a
    dataset of ``size`` samples, for each kernel (alternating), and whether the kernels
    trained the same ensemble."""
    from waypoint_rl._core import Ensemble

    x, y = normalised_dataset(size, np.random.default_rng(seed))
    ens = {k: Ensemble(x.shape[1], seed=seed, **ensemble_settings()) for k in kernels}
    times: dict[str, list[float]] = {k: [] for k in kernels}
    for rep in range(reps + 1):  # the first round warms up
        for k in kernels:
            t0 = time.perf_counter()
            ens[k].train(x, y, steps, kernel=k)
            if rep:
                times[k].append(time.perf_counter() - t0)
    out: dict[str, Any] = {k: float(statistics.median(v)) for k, v in times.items()}
    if len(kernels) > 1:
        preds = [ens[k].predict_members(x) for k in kernels]
        out["identical"] = all(np.array_equal(preds[0], p) for p in preds[1:])
    return out


def rss_bytes() -> int:
    """This process's resident set size now."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:  # not Linux: the peak is the best there is
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def measure_memory(size: int, seed: int, pretrain_episodes: int, wp1_prefill: int) -> dict:
    """The Rust learner's memory while learning waypoint 2 with ``size`` samples."""
    data_rng = np.random.default_rng(seed + 11)
    wp1 = random_dataset(wp1_prefill, 1, data_rng)
    wp2 = random_dataset(size, 2, data_rng)  # allocated before the baseline
    context = np.zeros(CONTEXT_LOW.size)
    base = rss_bytes()
    agent = make_rust_agent(pretrain_episodes, seed)
    agent.add_samples(*wp1)
    for _ in range(pretrain_episodes):
        agent.observe(context, agent.plan(context), 0.0)
    empty = rss_bytes()
    agent.add_samples(*wp2)
    filled = rss_bytes()
    t0 = time.perf_counter()
    agent.observe(context, agent.plan(context), 0.0)
    interaction_s = time.perf_counter() - t0
    after = rss_bytes()
    n_bytes = len(agent.to_bytes())
    stored = 4 * (input_dim_wp2() + 1)
    return {
        "samples": size,
        "rss_learner_before_samples_bytes": empty - base,
        "rss_learner_bytes": filled - base,
        "rss_learner_after_observe_bytes": after - base,
        "bytes_per_sample_measured": (filled - empty) / size,
        "bytes_per_sample_stored": stored,
        "to_bytes_len": n_bytes,
        "interaction_s": interaction_s,
    }


# ------------------------------------------------------------------------ harness


@dataclass
class SideResult:
    plan_s: list[float] = field(default_factory=list)
    observe_s: list[float] = field(default_factory=list)
    nfev_frozen: list[int] = field(default_factory=list)
    nfev_current: list[int] = field(default_factory=list)
    setup_s: float = 0.0

    @property
    def total_s(self) -> list[float]:
        return [p + o for p, o in zip(self.plan_s, self.observe_s, strict=True)]

    def summary(self) -> dict[str, Any]:
        def med(v: list[float] | list[int]) -> float | None:
            return float(statistics.median(v)) if v else None

        out: dict[str, Any] = {
            "median_interaction_s": med(self.total_s),
            "median_plan_s": med(self.plan_s),
            "median_observe_s": med(self.observe_s),
            "reps": len(self.plan_s),
            "setup_s": self.setup_s,
        }
        out.update(asdict(self))
        if self.nfev_current:
            out["median_nfev_frozen"] = med(self.nfev_frozen)
            out["median_nfev_current"] = med(self.nfev_current)
        return out


class Side:
    """One implementation, prepared to the state 'learning waypoint 2 with n samples'."""

    def __init__(
        self, name: str, size: int, seed: int, pretrain_episodes: int, wp1_prefill: int
    ) -> None:
        self.name = name
        self.result = SideResult()
        t0 = time.perf_counter()
        data_rng = np.random.default_rng(seed + 1)  # identical data on both sides
        self.env_rng = np.random.default_rng(seed + 2)  # contexts + return noise
        if name == "torch":
            self.agent: Any = TorchSlsqpAgent(num_waypoints=2, seed=seed)
        else:
            self.agent = make_rust_agent(pretrain_episodes, seed)
        # Waypoint 1: prefill, then a few trained episodes, then freeze.
        self.agent.add_samples(*random_dataset(wp1_prefill, 1, data_rng))
        for _ in range(pretrain_episodes):
            self.interact(record=False)
        if name == "torch":
            self.agent.freeze()
        if self.agent.current_waypoint != 1:
            raise RuntimeError(
                f"{name}: expected to be on waypoint 2, got {self.agent.current_waypoint}"
            )
        # Waypoint 2: prefill the dataset to the benchmarked size.
        self.agent.add_samples(*random_dataset(size, 2, data_rng))
        self.result.setup_s = time.perf_counter() - t0

    def interact(self, record: bool) -> None:
        context = self.env_rng.uniform(CONTEXT_LOW, CONTEXT_HIGH)
        t0 = time.perf_counter()
        traj = self.agent.plan(context)
        t1 = time.perf_counter()
        ret = float(noisy_return(context[None], np.asarray(traj)[None], self.env_rng)[0])
        t2 = time.perf_counter()
        self.agent.observe(context, traj, ret)
        t3 = time.perf_counter()
        if record:
            self.result.plan_s.append(t1 - t0)
            self.result.observe_s.append(t3 - t2)
            if self.name == "torch":
                nfev = self.agent.nfev_log[-1]
                self.result.nfev_frozen.append(nfev["frozen"])
                self.result.nfev_current.append(nfev["current"])


def versions() -> dict[str, Any]:
    import scipy
    import torch

    from waypoint_rl.bench.runner import cpu_model

    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "torch": torch.__version__,
        # The torch agent runs on the CPU whatever the wheel was built for: say both.
        "torch_device": "cpu",
        "torch_cuda_build": torch.version.cuda,
        "torch_threads": torch.get_num_threads(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": cpu_model(),
    }
    try:
        from importlib.metadata import version

        out["waypoint_rl"] = version("waypoint_rl")
    except Exception:  # not installed yet is a valid state to report
        out["waypoint_rl"] = "not installed"
    return out


def fmt(x: float | None, digits: int = 4) -> str:
    return "n/a" if x is None else f"{x:.{digits}g}"


def fmt_x(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3g}x"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="30,300,1000,10000", help="waypoint-2 dataset sizes")
    parser.add_argument("--reps", type=int, default=5, help="timed interactions, Rust")
    parser.add_argument("--torch-reps", type=int, default=3, help="timed interactions, torch")
    parser.add_argument("--warmup", type=int, default=1, help="untimed interactions per side")
    parser.add_argument(
        "--threads",
        default="1,2",
        help="thread counts, comma-separated (each: torch and RAYON_NUM_THREADS)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--pretrain-episodes",
        type=int,
        default=5,
        help="trained episodes on waypoint 1",
    )
    parser.add_argument(
        "--wp1-prefill",
        type=int,
        default=40,
        help="waypoint-1 samples before its episodes",
    )
    parser.add_argument(
        "--memory-size",
        type=int,
        default=100000,
        help="waypoint-2 samples for the memory measurement (0: skip it)",
    )
    parser.add_argument("--peak-n", type=int, default=1024, help="side of the peak's product")
    parser.add_argument("--skip-peak", action="store_true", help="do not measure the peak")
    parser.add_argument(
        "--kernel-reps", type=int, default=5, help="timed training calls per kernel"
    )
    parser.add_argument("--json", type=str, default=None, help="write results as JSON here")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--memory-probe", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true", help="size 30, 1 rep: smoke test")
    parser.add_argument("--skip-rust", action="store_true", help="time the torch side only")
    parser.add_argument("--skip-torch", action="store_true", help="time the Rust side only")
    args = parser.parse_args(argv)
    try:
        args.thread_counts = [int(t) for t in args.threads.split(",") if t.strip()]
    except ValueError:
        parser.error(f"--threads: expected integers separated by commas, got {args.threads!r}")
    if not args.thread_counts or min(args.thread_counts) < 1:
        parser.error(f"--threads: expected positive thread counts, got {args.threads!r}")
    if args.pretrain_episodes < 1:
        parser.error("--pretrain-episodes must be >= 1 (the Rust side freezes on an observe)")
    if args.memory_size < 0 or (args.memory_probe is not None and args.memory_probe < 1):
        parser.error("--memory-size must be >= 0")
    if args.peak_n < 1 or args.kernel_reps < 1:
        parser.error("--peak-n and --kernel-reps must be >= 1")
    if args.quick:
        args.sizes, args.reps, args.torch_reps = "30", 1, 1
        args.memory_size = min(args.memory_size, 1000)
        args.peak_n, args.kernel_reps = min(args.peak_n, 256), 1
    return args


def run_thread_counts(args: argparse.Namespace) -> int:
    """This script once per thread count (each process sets its own thread pools), then
    every count's rows together."""
    from waypoint_rl.bench.runner import interpreter

    print(f"command: {' '.join([interpreter(), *sys.argv])}")
    payloads: dict[int, dict[str, Any]] = {}
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i, threads in enumerate(args.thread_counts):
            out = os.path.join(tmp, f"threads-{threads}.json")
            child = [
                *("--sizes", args.sizes, "--reps", str(args.reps)),
                *("--torch-reps", str(args.torch_reps), "--warmup", str(args.warmup)),
                *("--threads", str(threads), "--seed", str(args.seed)),
                *("--pretrain-episodes", str(args.pretrain_episodes)),
                *("--wp1-prefill", str(args.wp1_prefill)),
                *("--memory-size", str(args.memory_size if i == 0 else 0)),
                *("--peak-n", str(args.peak_n), "--kernel-reps", str(args.kernel_reps)),
                *("--json", out, "--child"),
            ]
            child += [f for f, on in (("--skip-rust", args.skip_rust),) if on]
            child += [f for f, on in (("--skip-torch", args.skip_torch),) if on]
            if args.skip_peak or i > 0:
                child.append("--skip-peak")
            sys.stdout.flush()
            script = os.path.relpath(os.path.abspath(__file__))
            subprocess.run([sys.executable, script, *child], check=True)
            with open(out) as fh:
                payloads[threads] = json.load(fh)
            print()
    wall = time.perf_counter() - wall0
    first = payloads[args.thread_counts[0]]
    peak = first.get("peak") or {}
    print("# every thread count together")
    print(
        "| dataset size | threads | torch+SLSQP s/interaction | rust s/interaction "
        "| speed-up | rust observe GFLOP/s | per core, of the single-core peak |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for threads, payload in payloads.items():
        for size, row in payload["results"].items():
            gf = row.get("rust_observe_gflops")
            # Per core: the rate over `threads` cores against the single-core peak.
            share = gf / threads / peak["peak_gflops"] if gf and peak.get("peak_gflops") else None
            print(
                f"| {size} | {threads} "
                f"| {fmt(row.get('torch', {}).get('median_interaction_s'))} "
                f"| {fmt(row.get('rust', {}).get('median_interaction_s'))} "
                f"| {fmt_x(row['speedup'])} | {fmt(gf, 3)} "
                f"| {'n/a' if share is None else f'{100 * share:.0f} %'} |"
            )
    misses = [
        (t, size)
        for t, payload in payloads.items()
        for size, row in payload["results"].items()
        if row["meets_target"] is False
    ]
    checked = any(
        row["meets_target"] is not None for p in payloads.values() for row in p["results"].values()
    )
    if checked:
        verdict = "met at every size and thread count" if not misses else f"MISSED at {misses}"
        print(f"target >= {TARGET_SPEEDUP:.0f}x over torch + SLSQP: {verdict}")
    print(f"benchmark wall time {wall:.1f} s (every thread count)")
    from waypoint_rl.bench.runner import git_commit

    git = git_commit()
    print(f"git: {git['commit']}{' (dirty)' if git['dirty'] else ''}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "git": git,
                    "thread_counts": args.thread_counts,
                    "target_speedup": TARGET_SPEEDUP,
                    "target_peak_fraction": TARGET_PEAK_FRACTION,
                    "wall_s": wall,
                    "by_threads": {str(t): p for t, p in payloads.items()},
                },
                fh,
                indent=2,
            )
        print(f"wrote {args.json}")
    return 0


def memory_in_fresh_process(args: argparse.Namespace) -> dict[str, Any]:
    """[`measure_memory`] in a process of its own (numpy and the engine only, no torch, none
    of this run's freed memory to reuse), so that its RSS growth is the learner's."""
    script = os.path.relpath(os.path.abspath(__file__))
    out = subprocess.run(
        [
            *(sys.executable, script, "--memory-probe", str(args.memory_size)),
            *("--seed", str(args.seed), "--pretrain-episodes", str(args.pretrain_episodes)),
            *("--wp1-prefill", str(args.wp1_prefill)),
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.memory_probe is not None:
        print(
            json.dumps(
                measure_memory(
                    args.memory_probe, args.seed, args.pretrain_episodes, args.wp1_prefill
                )
            )
        )
        return 0
    if len(args.thread_counts) > 1:
        return run_thread_counts(args)
    args.threads = args.thread_counts[0]
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    # Thread counts: RAYON_NUM_THREADS must be in the environment before _core is imported.
    os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    import torch

    torch.set_num_threads(args.threads)
    if not args.skip_rust:
        from waypoint_rl._core import SequentialBandit  # noqa: F401 - fail early if missing

    sides = [s for s, skip in (("torch", args.skip_torch), ("rust", args.skip_rust)) if not skip]
    config = {
        "sizes": sizes,
        "rust_reps": args.reps,
        "torch_reps": args.torch_reps,
        "warmup": args.warmup,
        "threads": args.threads,
        "torch_num_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "RAYON_NUM_THREADS": os.environ["RAYON_NUM_THREADS"],
        "cpu_count": os.cpu_count(),
        "seed": args.seed,
        "seeds": {
            "agents (torch.manual_seed, numpy rng, Rust seed)": args.seed,
            "synthetic data": args.seed + 1,
            "contexts + return noise": args.seed + 2,
        },
        "pretrain_episodes_wp1": args.pretrain_episodes,
        "wp1_prefill": args.wp1_prefill,
        "num_waypoints": 2,
        "timed_waypoint": 2,
        "n_members": N_MEMBERS,
        "hidden": HIDDEN,
        "lr": LR,
        "batch_size": BATCH_SIZE,
        "train_steps": TRAIN_STEPS,
        "min_samples": MIN_SAMPLES,
        "n_starts": N_STARTS,
        "start_sigma_normalised": START_SIGMA,
        "context_box": [CONTEXT_LOW.tolist(), CONTEXT_HIGH.tolist()],
        "waypoint_box": [WAYPOINT_LOW.tolist(), WAYPOINT_HIGH.tolist()],
        "sides": sides,
    }
    vers = versions()
    print("# waypoint_rl agent speed: one interaction (plan + observe), learning waypoint 2 of 2")
    from waypoint_rl.bench.runner import interpreter

    if args.child:
        print(f"threads: {args.threads} (one of the thread counts of the command above)")
    else:
        print(f"command: {' '.join([interpreter(), *sys.argv])}")
    print("config: " + json.dumps(config))
    print("versions: " + json.dumps(vers))
    sys.stdout.flush()

    wall0 = time.perf_counter()
    flops = observe_flops(input_dim_wp2())
    peak: dict[str, Any] | None = None
    kernels: dict[str, Any] | None = None
    if not args.skip_rust:
        if not args.skip_peak:
            peak = measure_peak(args.peak_n, 1.0)
            print(
                f"single-core SGEMM {args.peak_n}x{args.peak_n}: fused kernel "
                f"({peak['kernel_variant']}) {peak['fused_gflops']:.1f} GFLOP/s, matrixmultiply "
                f"{peak['matrixmultiply_gflops']:.1f}, torch {peak['torch_gflops']:.1f}: "
                f"peak {peak['peak_gflops']:.1f} GFLOP/s"
            )
        kernels = time_ensemble_train(
            1000, TRAIN_STEPS, args.kernel_reps, args.seed, ("reference", "fused")
        )
        print(
            f"one observe's training ({N_MEMBERS} members x {TRAIN_STEPS} steps, "
            f"{flops / 1e9:.3f} GFLOP) at {args.threads} thread(s): reference "
            f"{kernels['reference'] * 1e3:.1f} ms ({flops / kernels['reference'] / 1e9:.1f} "
            f"GFLOP/s), fused {kernels['fused'] * 1e3:.1f} ms "
            f"({flops / kernels['fused'] / 1e9:.1f} GFLOP/s): "
            f"{kernels['reference'] / kernels['fused']:.2f}x; the same ensemble bit for bit: "
            f"{kernels['identical']}"
        )
        sys.stdout.flush()
    results: dict[int, dict[str, Any]] = {}
    for size in sizes:
        prepared = {
            s: Side(s, size, args.seed, args.pretrain_episodes, args.wp1_prefill) for s in sides
        }
        reps = {"torch": args.torch_reps, "rust": args.reps}
        for s in sides:
            for _ in range(args.warmup):
                prepared[s].interact(record=False)
        for r in range(max(reps[s] for s in sides)):  # alternate the two sides
            for s in sides:
                if r < reps[s]:
                    prepared[s].interact(record=True)
        row = {s: prepared[s].result.summary() for s in sides}
        t_torch = row.get("torch", {}).get("median_interaction_s")
        t_rust = row.get("rust", {}).get("median_interaction_s")
        speedup = t_torch / t_rust if t_torch and t_rust else None
        row["speedup"] = speedup
        row["meets_target"] = None if speedup is None else bool(speedup >= TARGET_SPEEDUP)
        t_observe = row.get("rust", {}).get("median_observe_s")
        row["rust_observe_gflops"] = flops / t_observe / 1e9 if t_observe else None
        if not args.skip_rust:
            # Where the Rust side's time goes at this size (see the module's notes).
            train = time_ensemble_train(size, TRAIN_STEPS, args.kernel_reps, args.seed)
            checks = time_ensemble_train(size, 0, args.kernel_reps, args.seed)
            row["rust_breakdown_s"] = {
                "ensemble_train_100": train["fused"],
                "ensemble_train_0": checks["fused"],
            }
        results[size] = row
        print(
            f"size {size}: torch {fmt(t_torch)} s, rust {fmt(t_rust)} s, speed-up {fmt(speedup, 3)}"
        )
        sys.stdout.flush()

    def get(row: dict[str, Any], side: str, key: str) -> float | None:
        return row.get(side, {}).get(key)

    print()
    print("| dataset size | torch+SLSQP s/interaction | rust s/interaction | speed-up |")
    print("|---:|---:|---:|---:|")
    for size, row in results.items():
        print(
            f"| {size} | {fmt(get(row, 'torch', 'median_interaction_s'))} "
            f"| {fmt(get(row, 'rust', 'median_interaction_s'))} "
            f"| {fmt_x(row['speedup'])} |"
        )
    print()
    print(
        "| dataset size | torch plan s | torch observe s | rust plan s | rust observe s "
        "| torch SLSQP nfev/plan (frozen wp1 + current wp2) |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for size, row in results.items():
        nf = get(row, "torch", "median_nfev_frozen")
        nc = get(row, "torch", "median_nfev_current")
        nfev_str = "n/a" if nf is None or nc is None else f"{nf:.0f} + {nc:.0f}"
        print(
            f"| {size} | {fmt(get(row, 'torch', 'median_plan_s'))} "
            f"| {fmt(get(row, 'torch', 'median_observe_s'))} "
            f"| {fmt(get(row, 'rust', 'median_plan_s'))} "
            f"| {fmt(get(row, 'rust', 'median_observe_s'))} | {nfev_str} |"
        )
    if not args.skip_rust:
        print()
        print(
            "| dataset size | rust plan s | rust observe s | Ensemble.train(x, y, 100) s "
            "| Ensemble.train(x, y, 0) s (conversion + checks) | observe GFLOP/s | of the peak |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|")
        for size, row in results.items():
            b = row["rust_breakdown_s"]
            gf = row["rust_observe_gflops"]
            share = (
                "n/a" if peak is None or gf is None else f"{100 * gf / peak['peak_gflops']:.0f} %"
            )
            print(
                f"| {size} | {fmt(get(row, 'rust', 'median_plan_s'))} "
                f"| {fmt(get(row, 'rust', 'median_observe_s'))} "
                f"| {fmt(b['ensemble_train_100'])} | {fmt(b['ensemble_train_0'])} "
                f"| {fmt(gf, 3)} | {share} |"
            )
    memory = None
    if args.memory_size and not args.skip_rust:
        memory = memory_in_fresh_process(args)
        mib = 1 << 20
        print()
        print(
            f"memory at |D| = {memory['samples']}: learner resident "
            f"{memory['rss_learner_bytes'] / mib:.1f} MiB "
            f"({memory['rss_learner_before_samples_bytes'] / mib:.1f} MiB before the samples, "
            f"{memory['rss_learner_after_observe_bytes'] / mib:.1f} MiB after one observe); "
            f"{memory['bytes_per_sample_measured']:.1f} bytes per stored sample measured, "
            f"{memory['bytes_per_sample_stored']} as stored (float32 inputs + target); "
            f"to_bytes() {memory['to_bytes_len'] / mib:.1f} MiB; one interaction "
            f"{memory['interaction_s']:.3f} s"
        )
    print()
    for size, row in results.items():
        verdict = {True: "meets", False: "MISSES", None: "cannot check"}[row["meets_target"]]
        print(
            f"size {size}: {verdict} the {TARGET_SPEEDUP:.0f}x target "
            f"(speed-up {fmt_x(row['speedup'])})"
        )
    if peak is not None:
        for size, row in results.items():
            gf = row["rust_observe_gflops"]
            if gf is not None:
                ok = gf >= TARGET_PEAK_FRACTION * peak["peak_gflops"]
                print(
                    f"size {size}: observe at {100 * gf / peak['peak_gflops']:.0f} % of the "
                    f"single-core peak ({'meets' if ok else 'MISSES'} the "
                    f"{100 * TARGET_PEAK_FRACTION:.0f} % target; {args.threads} thread(s))"
                )
    wall = time.perf_counter() - wall0
    print(f"medians over the timed reps; warm-up excluded; benchmark wall time {wall:.1f} s")

    if args.json:
        payload = {
            "config": config,
            "versions": vers,
            "target_speedup": TARGET_SPEEDUP,
            "target_peak_fraction": TARGET_PEAK_FRACTION,
            "observe_flops": flops,
            "peak": peak,
            "training_kernels_s": kernels,
            "memory": memory,
            "wall_s": wall,
            "results": {str(k): v for k, v in results.items()},
        }
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
