"""The ``waypoint-rl`` command line.

    waypoint-rl train [--env push-v3] [--episodes 200] [--num-waypoints 2] [--seed 0]
    waypoint-rl train --resume runs/MetaWorld-push-v3-T2-seed0
    waypoint-rl eval RUN_OR_CHECKPOINT [--episodes 100]
    waypoint-rl bench --suite metaworld-learning --agents ours,sac,ppo --seeds 3 --out r.jsonl
    waypoint-rl report r.jsonl --out report/
    waypoint-rl demo

``train`` with no argument learns Meta-World ``push-v3`` with two waypoints (the puck's frame,
then the goal's; ``waypoint_rl.robots.metaworld.PRESETS``) and the authors' schedule (200
episodes per waypoint). The run folder gets ``config.json``,
``metrics.csv`` (one row per episode), TensorBoard events and SB3's ``progress.csv`` under
``tb/``, checkpoints under ``checkpoints/``, the final ``agent.zip`` and
``learning_curve.png``. ``--resume`` continues an interrupted run from its last checkpoint:
training episodes are seeded by (seed, episode index), so the episodes after the checkpoint
are replayed exactly and nothing is lost.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_TASK = "push-v3"
METRIC_FIELDS = [
    "episode",
    "waypoint",
    "phase",
    "member",
    "return",
    "success",
    "low_level_steps",
    "total_low_level_steps",
    "waypoints_executed",
    "seed",
    "wall_time_s",
]


# ---------------------------------------------------------------------------- the demo
def _targets(context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    first = np.array([0.5 * context[0], 0.3, -0.2 * context[1]])
    second = np.array([-0.4, 0.5 * context[1], 0.2 + 0.3 * context[0]])
    return first, second


def demo_return(context: np.ndarray, trajectory: np.ndarray) -> float:
    """Return of a trajectory on the demo task (higher is better, at most 3)."""
    first, second = _targets(context)
    d1 = float(np.linalg.norm(trajectory[0] - first))
    ret = 1.0 - d1**2
    if len(trajectory) > 1 and d1 < 0.25:
        ret += 2.0 * (1.0 - float(np.sum((trajectory[1] - second) ** 2)))
    return ret


def run_demo(episodes: int, seed: int, out=sys.stdout) -> dict[str, float]:
    """The engine alone on a synthetic two-waypoint task with a known optimum: waypoint 1
    must land on a point that depends on the context, waypoint 2 pays only once waypoint 1
    is within 0.25 of it."""
    from waypoint_rl import SequentialBandit

    bandit = SequentialBandit(
        [-1.0, -1.0],
        [1.0, 1.0],
        [-1.0] * 3,
        [1.0] * 3,
        num_waypoints=2,
        episodes_per_waypoint=episodes,
        random_episodes=episodes // 5,
        thompson_episodes=episodes,
        noise_episodes=episodes,
        seed=seed,
    )
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    returns: list[float] = []
    print(f"waypoint_rl demo: 2 waypoints x {episodes} episodes, seed {seed}", file=out)
    while not bandit.done:
        context = rng.uniform(-1, 1, size=2)
        trajectory = bandit.plan(context)
        ret = demo_return(context, trajectory)
        bandit.observe(context, trajectory, ret)
        returns.append(ret)
    elapsed = time.perf_counter() - start
    contexts = np.random.default_rng(seed + 1).uniform(-1, 1, size=(50, 2))
    greedy = [demo_return(c, bandit.plan(c, explore=False)) for c in contexts]
    result = {
        "episodes": float(len(returns)),
        "seconds": elapsed,
        "eval_mean_return": float(np.mean(greedy)),
        "eval_success_rate": float(np.mean(np.array(greedy) > 2.5)),
    }
    print(
        f"done in {elapsed:.1f} s; greedy plan on 50 new contexts: mean return "
        f"{result['eval_mean_return']:.3f} of 3.0",
        file=out,
    )
    return result


# ---------------------------------------------------------------------------- helpers
def env_id_of(name: str) -> str:
    """``drawer-open-v3`` -> ``waypoint_rl/MetaWorld-drawer-open-v3``; ids pass through."""
    from waypoint_rl import METAWORLD_TASKS

    if "/" in name:
        return name
    if name in METAWORLD_TASKS:
        return f"waypoint_rl/MetaWorld-{name}"
    raise SystemExit(
        f"--env: {name!r} is neither a Meta-World v3 task (e.g. {DEFAULT_TASK}) nor an env id"
    )


def env_kwargs_of(env_id: str, args: argparse.Namespace) -> dict[str, Any]:
    """The wrapper kwargs of a training run: the Meta-World task's preset
    (:data:`waypoint_rl.robots.metaworld.PRESETS`) or, for other ids, 2 workspace-frame
    waypoints without bonus; each given option wins."""
    from waypoint_rl.robots.metaworld import TASKS, preset

    task = env_id.removeprefix("waypoint_rl/MetaWorld-")
    kw: dict[str, Any] = (
        preset(task) if task in TASKS else {"num_waypoints": 2, "anchors": None, "success_bonus": 0}
    )
    kw["steps_per_waypoint"] = args.steps_per_waypoint
    if args.num_waypoints is not None:
        if args.anchors is None and kw.get("anchors") is not None:
            anchors = tuple(kw["anchors"])
            # keep the preset's frames where they exist; extra waypoints take the last frame
            kw["anchors"] = (anchors + anchors[-1:] * args.num_waypoints)[: args.num_waypoints]
        kw["num_waypoints"] = args.num_waypoints
    if args.anchors is not None:
        names = [a.strip() for a in args.anchors.split(",")]
        kw["anchors"] = (
            None
            if names == ["none"]
            else tuple(None if a in ("none", "world") else a for a in names)
        )
    if args.success_bonus is not None:
        kw["success_bonus"] = args.success_bonus
    if kw.get("anchors") is not None:
        kw["anchors"] = list(kw["anchors"])  # JSON-able for config.json
    return kw


def parse_settings(pairs: list[str]) -> dict[str, Any]:
    """``key=value`` pairs (values parsed as JSON when they can be)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise SystemExit(f"--set: expected key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score 95 % interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and its 95 % t-interval."""
    from scipy import stats

    arr = np.asarray(values, dtype=np.float64)
    m = float(arr.mean())
    if arr.size < 2:
        return m, m, m
    half = float(stats.t.ppf(0.975, arr.size - 1) * arr.std(ddof=1) / math.sqrt(arr.size))
    return m, m - half, m + half


def plot_learning_curve(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Return and success rate per episode (rolling means), a line where each waypoint began."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = np.array([int(r["episode"]) for r in rows])
    returns = np.array([float(r["return"]) for r in rows])
    success = np.array([str(r["success"]) in ("True", "1", "true") for r in rows], dtype=float)
    waypoint = np.array([int(r["waypoint"]) for r in rows])
    w = max(1, min(20, len(rows) // 10))
    kernel = np.ones(w) / w
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(episodes, returns, color="0.8", lw=0.8, label="return")
    if len(rows) >= w:
        ax.plot(
            episodes[w - 1 :],
            np.convolve(returns, kernel, "valid"),
            lw=2,
            label=f"return ({w}-ep mean)",
        )
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax2 = ax.twinx()
    if len(rows) >= w:
        ax2.plot(
            episodes[w - 1 :],
            np.convolve(success, kernel, "valid"),
            color="tab:green",
            lw=1.5,
            label="success rate",
        )
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_ylabel("success rate", color="tab:green")
    for i in np.flatnonzero(np.diff(waypoint)) + 1:
        ax.axvline(episodes[i], color="tab:red", ls="--", lw=1)
        ax.text(
            episodes[i],
            ax.get_ylim()[1],
            f" waypoint {waypoint[i]}",
            color="tab:red",
            va="top",
            fontsize=8,
        )
    ax.set_title(title)
    lines = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax.legend(lines, [line.get_label() for line in lines], loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def read_metrics(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write_metrics(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


# ---------------------------------------------------------------------------- train
def cmd_train(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import waypoint_rl  # registers the ids
    from waypoint_rl import ThompsonEnsemble

    warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")
    if args.resume:
        run = Path(args.resume)
        config = json.loads((run / "config.json").read_text())
        ckpt = run / "checkpoints" / "latest.zip"
        env = gym.make(config["env_id"], **config["env_kwargs"])
        if ckpt.exists():
            agent = ThompsonEnsemble.load(ckpt, env=env)
        else:  # killed before the first checkpoint: start over, same config
            agent = ThompsonEnsemble(env, seed=config["seed"], **config["settings"])
        rows = [
            r for r in read_metrics(run / "metrics.csv") if int(r["episode"]) < agent.num_episodes
        ]
        write_metrics(run / "metrics.csv", rows)
        print(f"resuming {run} at episode {agent.num_episodes} of {agent.total_episodes_planned}")
    else:
        env_id = env_id_of(args.env)
        env_kwargs = env_kwargs_of(env_id, args)
        # The authors' schedule (75 / 100 / 175 of 200), scaled to --episodes; --set wins.
        from waypoint_rl.agent import scaled_schedule

        settings = {**scaled_schedule(args.episodes), **parse_settings(args.set)}
        t = env_kwargs["num_waypoints"]
        name = args.run_name or f"{env_id.split('/')[-1]}-T{t}-seed{args.seed}"
        run = Path(args.runs_dir) / name
        if (run / "config.json").exists() and not args.overwrite:
            raise SystemExit(f"{run} exists: use --resume {run} to continue it, or --overwrite")
        run.mkdir(parents=True, exist_ok=True)
        env = gym.make(env_id, **env_kwargs)
        agent = ThompsonEnsemble(env, seed=args.seed, **settings)
        config = {
            "env_id": env_id,
            "env_kwargs": env_kwargs,
            "seed": args.seed,
            "settings": agent.settings,
            "command": shlex.join(["waypoint-rl", *sys.argv[1:]]),
            "versions": waypoint_rl.agent._versions(),
        }
        (run / "config.json").write_text(json.dumps(config, indent=2))
        rows = []
        write_metrics(run / "metrics.csv", rows)
        for stale in (run / "checkpoints").glob("*.zip") if (run / "checkpoints").exists() else []:
            stale.unlink()
    agent.tensorboard_log = str(run / "tb")
    metrics_path = run / "metrics.csv"
    ckpt_dir = run / "checkpoints"
    t0 = time.perf_counter()
    f = metrics_path.open("a", newline="")
    writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")

    def on_episode(row: dict[str, Any]) -> None:
        row["wall_time_s"] = round(time.perf_counter() - t0, 3)
        writer.writerow(row)
        f.flush()
        rows.append({k: str(v) for k, v in row.items()})
        n = agent.num_episodes
        switched = agent.bandit.episode_in_waypoint == 0
        if n % args.checkpoint_every == 0 or switched or n == agent.total_episodes_planned:
            agent.save(ckpt_dir / "latest.zip")
            if switched:
                agent.save(ckpt_dir / f"waypoint{row['waypoint']}.zip")

    remaining = agent.total_episodes_planned - agent.num_episodes
    try:
        agent.learn(
            total_episodes=max(remaining, 0),
            progress_bar=not args.no_progress,
            reset_num_timesteps=not args.resume,
            tb_log_name="run",
            log_interval=args.log_interval,
            on_episode=on_episode,
        )
    finally:
        f.close()
    agent.save(run / "agent.zip")
    agent.save(ckpt_dir / "latest.zip")
    plot_learning_curve(
        rows, run / "learning_curve.png", f"{config['env_id']} (seed {config['seed']})"
    )
    result = (
        evaluate(agent, args.eval_episodes, seed=args.eval_seed) if args.eval_episodes else None
    )
    if result:
        (run / "eval.json").write_text(json.dumps(result, indent=2))
        print_eval(result)
    print(f"run folder: {run}")
    return 0


# ---------------------------------------------------------------------------- eval
def evaluate(agent: Any, episodes: int, seed: int = 1_000_000) -> dict[str, Any]:
    """Success rate and return over ``episodes`` seeded episodes (seeds ``seed + i``), each
    executing every learned waypoint with the greedy plan (ensemble means)."""
    successes, returns, steps = 0, [], []
    for i in range(episodes):
        row = agent.run_episode(explore=False, seed=seed + i)
        row.pop("_steps", None)
        successes += int(row["success"])
        returns.append(row["return"])
        steps.append(row["low_level_steps"])
    lo, hi = wilson_interval(successes, episodes)
    m, mlo, mhi = mean_interval(returns)
    return {
        "episodes": episodes,
        "seeds": [seed, seed + episodes - 1],
        "success_rate": successes / episodes,
        "success_ci95": [lo, hi],
        "mean_return": m,
        "return_ci95": [mlo, mhi],
        "mean_low_level_steps": float(np.mean(steps)),
        "waypoints_learned": min(agent.bandit.current_waypoint, agent.spec["num_waypoints"]),
    }


def print_eval(r: dict[str, Any]) -> None:
    print(
        f"success rate {100 * r['success_rate']:.1f}% (95% CI {100 * r['success_ci95'][0]:.1f}-"
        f"{100 * r['success_ci95'][1]:.1f}%) over {r['episodes']} seeded episodes; "
        f"return {r['mean_return']:.1f} "
        f"(95% CI {r['return_ci95'][0]:.1f}-{r['return_ci95'][1]:.1f})"
    )


def cmd_eval(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import waypoint_rl  # noqa: F401
    from waypoint_rl import ThompsonEnsemble

    warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum.*")
    target = Path(args.target)
    if target.is_dir():
        config = json.loads((target / "config.json").read_text())
        ckpt = target / "agent.zip"
        if not ckpt.exists():
            ckpt = target / "checkpoints" / "latest.zip"
        env = gym.make(config["env_id"], **config["env_kwargs"])
        agent = ThompsonEnsemble.load(ckpt, env=env)
    else:
        agent = ThompsonEnsemble.load(target)
        env_id = agent.spec.get("env_id")
        if not env_id:
            raise SystemExit(
                f"{target}: the agent does not record its env id; evaluate its run folder"
            )
        kwargs = agent.spec.get("wrapper_kwargs") or {"num_waypoints": agent.spec["num_waypoints"]}
        env = gym.make(env_id, **kwargs)
        agent.set_env(env)
    result = evaluate(agent, args.episodes, seed=args.seed)
    print_eval(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


# ---------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="waypoint-rl", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="learn a task one waypoint at a time")
    p.add_argument("--env", default=DEFAULT_TASK, help="a Meta-World v3 task or an env id")
    p.add_argument("--episodes", type=int, default=200, help="episodes per waypoint")
    p.add_argument("--num-waypoints", type=int, help="default: the task's preset (push-v3: 2)")
    p.add_argument(
        "--anchors",
        help="frame of each waypoint, comma-separated: object, object2, goal or none "
        "(workspace); 'none' alone puts every waypoint in the workspace frame (the paper's "
        "set-up); default: the task's preset",
    )
    p.add_argument(
        "--success-bonus",
        type=float,
        help="reward added once at the first success (default: 500 for Meta-World tasks)",
    )
    p.add_argument("--steps-per-waypoint", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an agent setting, e.g. --set n_members=5",
    )
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--run-name")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue an interrupted run")
    p.add_argument("--overwrite", action="store_true", help="start the run folder afresh")
    p.add_argument("--checkpoint-every", type=int, default=10, help="episodes between checkpoints")
    p.add_argument("--log-interval", type=int, default=10)
    p.add_argument(
        "--eval-episodes", type=int, default=50, help="greedy evaluation at the end (0: none)"
    )
    p.add_argument("--eval-seed", type=int, default=1_000_000)
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("eval", help="evaluate a run folder or an agent file")
    p.add_argument("target", metavar="RUN_OR_CHECKPOINT")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1_000_000, help="seed of the first episode")
    p.add_argument("--json", help="also write the result here")

    p = sub.add_parser("demo", help="the engine alone on a synthetic two-waypoint task")
    p.add_argument("--episodes", type=int, default=150, help="interactions per waypoint")
    p.add_argument("--seed", type=int, default=0)

    from waypoint_rl.bench import cli as bench_cli

    bench_cli.add_parsers(sub)

    args = parser.parse_args(argv)
    if args.command in bench_cli.COMMANDS:
        return bench_cli.dispatch(args, parser, argv)
    if args.command == "train":
        for name in ("episodes", "num_waypoints", "steps_per_waypoint", "checkpoint_every"):
            v = getattr(args, name)
            if v is not None and v < 1:
                parser.error(f"--{name.replace('_', '-')}: expected an integer >= 1")
        if args.success_bonus is not None and not (
            math.isfinite(args.success_bonus) and args.success_bonus >= 0
        ):
            parser.error("--success-bonus: expected a finite number >= 0")
        return cmd_train(args)
    if args.command == "eval":
        if args.episodes < 1:
            parser.error("--episodes: expected an integer >= 1")
        return cmd_eval(args)
    if args.episodes < 2:
        parser.error("--episodes: expected an integer >= 2")
    run_demo(args.episodes, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
