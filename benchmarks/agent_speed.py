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

Reproduce (from the repository root)::

    make bench-speed
    # or
    .venv/bin/python benchmarks/agent_speed.py --sizes 30,300,1000 --json bench.json
    .venv/bin/python benchmarks/agent_speed.py --quick          # smoke test

``--threads N`` sets both ``torch.set_num_threads`` and ``RAYON_NUM_THREADS`` (the
latter before ``waypoint_rl._core`` is imported); the default is ``os.cpu_count()``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

TARGET_SPEEDUP = 20.0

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="30,300,1000", help="waypoint-2 dataset sizes")
    parser.add_argument("--reps", type=int, default=5, help="timed interactions, Rust")
    parser.add_argument("--torch-reps", type=int, default=3, help="timed interactions, torch")
    parser.add_argument("--warmup", type=int, default=1, help="untimed interactions per side")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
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
    parser.add_argument("--json", type=str, default=None, help="write results as JSON here")
    parser.add_argument("--quick", action="store_true", help="size 30, 1 rep: smoke test")
    parser.add_argument("--skip-rust", action="store_true", help="time the torch side only")
    parser.add_argument("--skip-torch", action="store_true", help="time the Rust side only")
    args = parser.parse_args(argv)

    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if args.quick:
        sizes, args.reps, args.torch_reps = [30], 1, 1
    if args.pretrain_episodes < 1:
        parser.error("--pretrain-episodes must be >= 1 (the Rust side freezes on an observe)")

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

    print(f"command: {' '.join([interpreter(), *sys.argv])}")
    print("config: " + json.dumps(config))
    print("versions: " + json.dumps(vers))
    sys.stdout.flush()

    wall0 = time.perf_counter()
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
        row["meets_20x"] = None if speedup is None else bool(speedup >= TARGET_SPEEDUP)
        results[size] = row
        print(
            f"size {size}: torch {fmt(t_torch)} s, rust {fmt(t_rust)} s, speed-up {fmt(speedup, 3)}"
        )
        sys.stdout.flush()
    wall = time.perf_counter() - wall0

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
    print()
    for size, row in results.items():
        verdict = {True: "meets", False: "MISSES", None: "cannot check"}[row["meets_20x"]]
        print(
            f"size {size}: {verdict} the {TARGET_SPEEDUP:.0f}x target "
            f"(speed-up {fmt_x(row['speedup'])})"
        )
    print(f"medians over the timed reps; warm-up excluded; benchmark wall time {wall:.1f} s")

    if args.json:
        payload = {
            "config": config,
            "versions": vers,
            "target_speedup": TARGET_SPEEDUP,
            "wall_s": wall,
            "results": {str(k): v for k, v in results.items()},
        }
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
