"""Why the learner fails: what it believed and did, episode by episode.

Re-runs the learning benchmark's ``preset`` runs (``benchmarks/learning.py``: the task's
object frames and success bonus, the authors' schedule scaled to ``--episodes`` per
waypoint; runs are deterministic per seed, so these are the same runs) and, after every
training episode, probes the learner without changing it:

- the greedy plan (every waypoint from its ensemble mean) on ``--probes`` fixed contexts, and
  each greedy waypoint's distance in metres to a *scripted* waypoint that solves the task
  (between the positions the hand is sent to, after the waypoint box clips them)
  (:data:`ORACLES`, offsets in the waypoint's own frame; its scripted success rate is
  measured and reported beside it, since a scripted solution is one of several);
- the ensemble's spread (standard deviation of the members' predicted returns) at the
  greedy plan and at the scripted prefix, and the gap between their mean predictions (does
  the learner believe the scripted waypoint is worse?);
- the phase of the schedule the episode ran in.

Writes ``OUT/diagnosis.json`` (every series), ``OUT/diagnosis.md`` (one row per run and
waypoint: when the greedy waypoint first came within ``--tolerance`` of the scripted one
and in which phase, whether it left again, its final distance, the spread and the belief
gap at the end) and ``OUT/<task>.png`` (distance of the waypoint being learned over training
episodes, per seed, the phases shaded).

Reproduce::

    .venv/bin/python benchmarks/diagnose.py --tasks reach-v3,button-press-topdown-v3,push-v3,\\
        drawer-open-v3,pick-place-v3 --seeds 0,1,2 --episodes 200 --workers 2 \\
        --out benchmarks/results/diagnosis

``--suite NAME`` diagnoses a packaged benchmark suite's runs instead (e.g. ``robosuite-paper``
``--tasks Lift``): the learner is the bench agent ``ours`` (``--method paper``:
``ours-paper``) built as ``waypoint-rl bench`` builds it, on the suite's env, with the
suite's budget and evaluation episodes, so a run is the bench's run of the same seed (the
evaluation is checked against a results file given by ``--expect``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

TASKS = ("reach-v3", "button-press-topdown-v3", "push-v3", "drawer-open-v3", "pick-place-v3")

#: Seed of the first probe context (probe j resets a separate env with PROBE_SEED + j).
PROBE_SEED = 2_000_000


def _push(context: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Behind the puck on the line to the goal (5 cm), then 2 cm short of the goal."""
    puck, goal = context[0:3], context[6:9]
    u = np.r_[(goal - puck)[:2], 0.0]
    u /= max(np.linalg.norm(u), 1e-9)
    return [(-0.05 * u, -1.0), (-0.02 * u, -1.0)]


#: Scripted waypoints per task, in the preset's frames: ``fn(context) -> [(offset, grip)]``
#: (offset in metres from the waypoint's anchor at reset; grip > 0 closes).
ORACLES: dict[str, Callable[[np.ndarray], list[tuple[np.ndarray, float]]]] = {
    "reach-v3": lambda c: [(np.zeros(3), -1.0)],  # at the goal
    # above the button, then 5 cm below its top (pressing)
    "button-press-topdown-v3": lambda c: [(np.r_[0, 0, 0.1], -1.0), (np.r_[0, 0, -0.05], -1.0)],
    "push-v3": _push,
    # above the handle, down to it, pull 15 cm towards -y (4 cm short of the goal)
    "drawer-open-v3": lambda c: [
        (np.r_[0, 0, 0.12], -1.0),
        (np.r_[0, 0, -0.02], -1.0),
        (np.r_[0, 0.04, -0.02], -1.0),
    ],
    # grasp at the puck (closing), carry it to the goal (closed)
    "pick-place-v3": lambda c: [(np.zeros(3), 1.0), (np.zeros(3), 1.0)],
    # 9 cm above the handle's lever (closing), then down behind it and round to the goal
    "door-open-v3": lambda c: [(np.r_[0, 0.02, 0.09], 1.0), (np.r_[0, 0.02, 0], 1.0)],
    # at the goal (the closed drawer's handle): the hand pushes the drawer shut on its way
    "drawer-close-v3": lambda c: [(np.zeros(3), -1.0)],
    # grasp the peg (closing), carry it to 5 cm +x and 3 cm above the goal (head in the hole)
    "peg-insert-side-v3": lambda c: [(np.zeros(3), 1.0), (np.r_[0.05, 0, 0.03], 1.0)],
    # 3 cm -x of the handle, then push it +x to the goal's x (the handle is 9.5 cm in front)
    "window-open-v3": lambda c: [(np.r_[-0.03, 0, 0], 1.0), (np.r_[0, -0.095, 0], 1.0)],
    # +x of the handle (at reset it reads 0.2 m -x of where it is), then push it back there
    "window-close-v3": lambda c: [(np.r_[0.19, 0, -0.04], 1.0), (np.r_[0, 0, -0.04], 1.0)],
}

#: Scripted waypoints of suite tasks whose waypoints are in the workspace frame (positions in
#: metres, not offsets): robosuite Lift, the grasp 1 cm below the cube's centre and the lift
#: 20 cm above it (tests/test_robosuite.py shows it earns more than the paper's 68.83).
ORACLES["Lift"] = lambda c: [(c[0:3] + np.r_[0, 0, -0.01], 1.0), (c[0:3] + np.r_[0, 0, 0.2], 1.0)]


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def versions() -> dict[str, str]:
    """The versions a probe's result depends on."""
    return {
        "waypoint_rl": version("waypoint_rl"),
        "metaworld": version("metaworld"),
        "robosuite": _version("robosuite"),
        "mujoco": version("mujoco"),
        "python": platform.python_version(),
    }


def suite_task(suite: str, task: str) -> dict[str, Any]:
    """A packaged suite's task: its TaskSpec fields, training budget and evaluation
    episodes."""
    from waypoint_rl.bench.suites import get_suite

    s = get_suite(suite)
    fields = next((t for t in s.tasks if t["task"] == task), None)
    if fields is None:
        raise SystemExit(f"--tasks: {task!r} is not a task of suite {suite!r} ({s.task_names})")
    return {"fields": fields, "episodes": s.episodes_for(fields), "eval": s.eval_episodes}


def _env(task: str, reward: str = "dense", suite: str | None = None, seed: int = 0) -> Any:
    if suite is not None:
        from waypoint_rl.baselines.tasks import make_waypoint_env
        from waypoint_rl.bench.suites import task_spec

        return make_waypoint_env(task_spec(suite_task(suite, task)["fields"]), seed)
    import gymnasium as gym

    import waypoint_rl  # noqa: F401  (registers the ids)
    from waypoint_rl.robots.metaworld import preset

    kwargs = {} if reward == "dense" else {"env_kwargs": {"reward": reward}}
    return gym.make(f"waypoint_rl/MetaWorld-{task}", **preset(task), **kwargs)


def anchor_positions(env: Any, context: np.ndarray, k: int) -> list[np.ndarray | None]:
    """The anchor position at reset (metres) of each of ``k`` waypoints, read from
    ``context``; None for a workspace-frame waypoint. Waypoints past the last named anchor
    keep the last one, as the wrapper does."""
    robot = env.get_wrapper_attr("robot")
    names = env.get_wrapper_attr("config").anchors
    out: list[np.ndarray | None] = []
    for j in range(k):
        name = None if names is None else names[min(j, len(names) - 1)]
        if name is None:
            out.append(None)
        else:
            i = robot.anchors[name]
            out.append(np.asarray(context[i : i + 3], dtype=np.float64))
    return out


def offsets(env: Any, context: np.ndarray, waypoints: list[np.ndarray]) -> np.ndarray:
    """The executed waypoints' positions relative to their anchors at reset (metres; the
    workspace position itself for a workspace-frame waypoint)."""
    out = []
    for w, anchor in zip(waypoints, anchor_positions(env, context, len(waypoints)), strict=True):
        w = np.asarray(w[:3], dtype=np.float64)
        out.append(w if anchor is None else w - anchor)
    return np.array(out)


class _Record(gym.Wrapper):
    """The training env, keeping the last episode's context and executed waypoints."""

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self.context, self.waypoints = np.asarray(info["context"]), []
        return obs, info

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.waypoints.append(np.asarray(out[4]["waypoint"]))
        return out


def choice_spread(run: dict[str, Any], waypoint: int, half: int) -> float:
    """How spread the executed positions of ``waypoint`` (1-based) were over the first
    (``half`` 0) or second (1) half of its Thompson-sampling episodes: the mean over x, y,
    z of their standard deviation, as a fraction of a uniform draw's over the waypoint's box
    (``box / sqrt(3)``). About 1: the exploring plans are as spread as uniform random ones;
    near 0: the learner has settled."""
    eps = [s for s in run["series"] if s["waypoint"] == waypoint and s["phase"] == "thompson"]
    eps = eps[: len(eps) // 2] if half == 0 else eps[len(eps) // 2 :]
    if len(eps) < 2:
        return float("nan")
    o = np.array([s["executed_offsets"][waypoint - 1] for s in eps])
    return float(np.mean(o.std(axis=0) / (np.asarray(run["box"]) / np.sqrt(3.0))))


def _workspace(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """The position part (metres) of the waypoint box: its low and high corners."""
    robot = env.get_wrapper_attr("robot")
    return np.asarray(robot.waypoint_low[:3]), np.asarray(robot.waypoint_high[:3])


def _box(env: Any) -> np.ndarray:
    """The half-width (metres) of the box a waypoint's position is drawn from: the anchor
    box, or half the workspace box where the waypoints are in the workspace frame."""
    if env.get_wrapper_attr("config").anchors is None:
        lo, hi = _workspace(env)
        return (hi - lo) / 2.0
    return np.asarray(env.get_wrapper_attr("anchor_box"), dtype=np.float64)


def positions(env: Any, context: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Where the hand is sent: the workspace positions of normalised waypoints for
    ``context`` (the anchor at reset plus the offset, clipped to the waypoint box, as the
    wrapper executes them). Offsets alone would mislead where the box clips them."""
    box = _box(env)
    lo, hi = _workspace(env)
    out = []
    for a, anchor in zip(actions, anchor_positions(env, context, len(actions)), strict=True):
        a = np.clip(a[:3], -1.0, 1.0)
        if anchor is None:
            out.append(lo + (a + 1.0) * 0.5 * (hi - lo))
        else:
            out.append(np.clip(anchor + a * box, lo, hi))
    return np.array(out)


def oracle_actions(task: str, context: np.ndarray, env: Any) -> np.ndarray:
    """The scripted waypoints as the agent's normalised actions: an offset over the anchor
    box where the waypoint has an anchor, a position over the workspace box where not."""
    lo, hi = _workspace(env)
    box = _box(env)
    script = ORACLES[task](context)
    out = []
    for (p, grip), anchor in zip(script, anchor_positions(env, context, len(script)), strict=True):
        a = 2.0 * (p - lo) / (hi - lo) - 1.0 if anchor is None else p / box
        out.append(np.r_[np.clip(a, -1, 1), grip])
    return np.array(out)


def scripted_success(task: str, episodes: int, suite: str | None = None) -> float:
    """Success rate of the scripted waypoints on seeded episodes (seeds PROBE_SEED + i)."""
    warnings.filterwarnings("ignore")
    env = _env(task, suite=suite)
    wins = 0
    for i in range(episodes):
        _, info = env.reset(seed=PROBE_SEED + 10_000 + i)
        for a in oracle_actions(task, info["context"], env):
            _, _, _, _, info = env.step(a.astype(np.float32))
        wins += bool(info["success"])
    env.close()
    return wins / episodes


def run_one(
    task: str,
    seed: int,
    episodes: int | None,
    probes: int,
    eval_episodes: int | None,
    settings: dict[str, Any] | None = None,
    method: str = "paper",
    reward: str = "dense",
    suite: str | None = None,
) -> dict:
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    warnings.filterwarnings("ignore")
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.agent import scaled_schedule
    from waypoint_rl.cli import evaluate

    t0 = time.perf_counter()
    bench = None
    if suite is None:
        env = _Record(_env(task, reward))
        agent = ThompsonEnsemble(
            env,
            seed=seed,
            method=method,
            **{**scaled_schedule(episodes, method), **(settings or {})},
        )
        total = None
    else:
        # The bench's agent, as `waypoint-rl bench` makes it (its settings resolved from the
        # suite's budget and the overrides), rebuilt on its env wrapped to record episodes.
        from waypoint_rl.baselines.ours import _VECTOR
        from waypoint_rl.baselines.registry import make_agent
        from waypoint_rl.bench.suites import budget_of, task_spec

        st = suite_task(suite, task)
        total = st["episodes"] if episodes is None else budget_of(st["fields"], episodes)
        eval_episodes = st["eval"] if eval_episodes is None else eval_episodes
        reward = st["fields"].get("env_kwargs", {}).get("reward", "the task's own")
        name = "ours" if method == "default" else f"ours-{method}"
        bench = make_agent(name, task_spec(st["fields"]), seed, settings, budget=total)
        used = {k: v for k, v in bench.config.items() if k not in ("budget", "method", *_VECTOR)}
        episodes = int(used["episodes_per_waypoint"])
        env = _Record(bench.env)
        agent = ThompsonEnsemble(env, seed=seed, method=method, **used)
        bench.env, bench.agent = env, agent
    box = _box(env)
    probe_env = _env(task, reward, suite, seed)
    contexts = [probe_env.reset(seed=PROBE_SEED + j)[1]["context"] for j in range(probes)]
    oracles = [oracle_actions(task, c, probe_env) for c in contexts]
    probe_env.close()
    t_max = len(oracles[0])
    series: list[dict[str, Any]] = []

    def probe(row: dict[str, Any]) -> None:
        bandit = agent.bandit
        i = row["waypoint"] - 1  # the waypoint this episode learned (0-based)
        dists = np.full((probes, t_max), np.nan)
        spread, spread_oracle, gap = [], [], []
        for j, (c, o) in enumerate(zip(contexts, oracles, strict=True)):
            plan = bandit.plan(c, explore=False)
            k = min(len(plan), i + 1)
            where = positions(env, c, plan[:k]) - positions(env, c, o[:k])
            dists[j, :k] = np.linalg.norm(where, axis=1)
            p_plan = bandit.predict_return(c, plan[: i + 1], waypoint=i)
            p_oracle = bandit.predict_return(c, np.vstack([plan[:i], o[i : i + 1]]), waypoint=i)
            spread.append(float(np.std(p_plan)))
            spread_oracle.append(float(np.std(p_oracle)))
            gap.append(float(np.mean(p_plan) - np.mean(p_oracle)))
        executed = offsets(env, env.context, env.waypoints)
        series.append(
            {
                "episode": row["episode"],
                "waypoint": row["waypoint"],
                "phase": row["phase"],
                "return": row["return"],
                "success": row["success"],
                "distance": np.nanmean(dists, axis=0).tolist(),
                "spread": float(np.mean(spread)),
                "spread_at_oracle": float(np.mean(spread_oracle)),
                "belief_gap": float(np.mean(gap)),
                "executed_offsets": executed.tolist(),
            }
        )

    if bench is None:
        agent.learn(on_episode=probe)
        train_s = time.perf_counter() - t0
        result = evaluate(agent, eval_episodes, seed=1_000_000)
    else:  # as the bench trains and evaluates it
        from waypoint_rl.bench.results import EVAL_SEED

        agent.learn(total_episodes=total, on_episode=probe, reset_num_timesteps=False)
        train_s = time.perf_counter() - t0
        result = bench.evaluate(eval_episodes, seed=EVAL_SEED)
        bench.env = None  # closed below
        bench.close()
    env.close()
    return {
        "task": task,
        "suite": suite,
        "agent": None if bench is None else bench.name,
        "eval_episodes": eval_episodes,
        "train_episodes": len(series),
        "seed": seed,
        "num_waypoints": t_max,
        "reward": reward,
        "box": np.broadcast_to(box, (3,)).tolist(),
        "episodes_per_waypoint": episodes,
        "train_seconds": train_s,
        "eval_success": result["success_rate"],
        "eval_return": result["mean_return"],
        "series": series,
    }


def summarise(run: dict[str, Any], tolerance: float) -> list[dict[str, Any]]:
    """Per waypoint: when the greedy waypoint first came within ``tolerance`` of the scripted
    one (episode and phase), whether it left again, and the state at the waypoint's end."""
    rows = []
    for w in range(1, run["num_waypoints"] + 1):
        eps = [s for s in run["series"] if s["waypoint"] == w]
        d = np.array([s["distance"][w - 1] for s in eps])
        near = d <= tolerance
        found = int(np.argmax(near)) if near.any() else None
        lost = None
        if found is not None and not near[found:].all():
            lost = found + int(np.argmax(~near[found:]))
        rows.append(
            {
                "task": run["task"],
                "seed": run["seed"],
                "waypoint": w,
                "eval_success": run["eval_success"],
                "found_at": None if found is None else found,
                "found_phase": None if found is None else eps[found]["phase"],
                "lost_at": lost,
                "lost_phase": None if lost is None else eps[lost]["phase"],
                "near_at_end": bool(near[-1]),
                "final_distance": float(d[-1]),
                "min_distance": float(d.min()),
                "final_spread": eps[-1]["spread"],
                "final_belief_gap": eps[-1]["belief_gap"],
                "thompson_spread": [choice_spread(run, w, 0), choice_spread(run, w, 1)],
            }
        )
    return rows


def plot(task: str, runs: list[dict[str, Any]], tolerance: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_max = runs[0]["num_waypoints"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True)
    colors = {"random": "0.92", "thompson": "#dbe9f6", "mean+noise": "#fdebd3", "mean": "white"}
    first = runs[0]["series"]
    start = 0
    for k in range(1, len(first) + 1):
        if k == len(first) or first[k]["phase"] != first[start]["phase"]:
            for ax in axes:
                ax.axvspan(start, k, color=colors.get(first[start]["phase"], "white"), lw=0)
            start = k
    for run in runs:
        s = run["series"]
        x = [r["episode"] for r in s]
        d = [r["distance"][r["waypoint"] - 1] for r in s]
        line = axes[0].plot(x, d, lw=1.2, label=f"seed {run['seed']} ({run['eval_success']:.0%})")
        axes[1].plot(x, [r["spread"] for r in s], lw=1, color=line[0].get_color())
        o = np.array([r["executed_offsets"][r["waypoint"] - 1] for r in s])
        uniform = np.asarray(run["box"]) / np.sqrt(3.0)
        w = 25
        roll = [np.mean(o[k - w : k].std(axis=0) / uniform) for k in range(w, len(o) + 1)]
        axes[2].plot(x[w - 1 :], roll, lw=1, color=line[0].get_color())
    axes[0].axhline(tolerance, color="k", ls=":", lw=1)
    axes[0].set_ylabel("greedy waypoint to scripted (m)")
    axes[0].set_title(
        f"{task} ({runs[0].get('reward', 'dense')} reward), T = {t_max}: the waypoint being "
        "learned\n(shading: random, Thompson, "
        "mean+noise, mean)",
        fontsize=10,
    )
    axes[0].legend(fontsize=8, title="seed (eval success)", title_fontsize=8)
    axes[1].set_ylabel("ensemble spread at greedy plan")
    axes[2].axhline(1.0, color="k", ls=":", lw=1)
    axes[2].set_ylabel("spread of executed\nwaypoint (of uniform, 25 ep.)")
    axes[2].set_xlabel("training episode")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _records(path: str, runs: list[dict[str, Any]]) -> dict[tuple[str, int], dict[str, Any]]:
    """The evaluations of the finished bench records in ``path`` of the diagnosed runs (the
    same suite, agent, task, seed, training and evaluation episodes), by (task, seed)."""
    want = {
        (r["suite"], r["agent"], r["task"], r["seed"], r["train_episodes"], r["eval_episodes"])
        for r in runs
    }
    from waypoint_rl.bench.results import read_records

    out = {}
    for r in read_records(path):
        key = (r.get("suite"), r.get("agent"), r.get("task"), r.get("seed"))
        if r.get("status") == "ok" and (*key, r.get("episodes"), r.get("eval_episodes")) in want:
            out[(r["task"], int(r["seed"]))] = r["eval"]
    return out


def _cell(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default=",".join(TASKS))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="episodes per waypoint (default 200; with --suite, the suite's budget)",
    )
    p.add_argument("--probes", type=int, default=10, help="fixed probe contexts")
    p.add_argument("--tolerance", type=float, default=0.03, help="metres: 'found'")
    p.add_argument(
        "--eval-episodes", type=int, default=None, help="default 50; with --suite, the suite's"
    )
    p.add_argument("--scripted-episodes", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--method",
        default="paper",
        help="the learner: paper (Algorithm 1, the authors' schedule: the runs diagnosed) or "
        "default",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a learner setting over the scaled schedule (an ablation), e.g. random_starts=10",
    )
    p.add_argument(
        "--reward",
        default="dense",
        choices=("dense", "object-goal", "success"),
        help="the tasks' reward (waypoint_rl.robots.metaworld.REWARDS; dense: Meta-World's)",
    )
    p.add_argument(
        "--suite",
        default=None,
        help="diagnose a packaged bench suite's runs (e.g. robosuite-paper): the bench's agent, "
        "env, budget and evaluation (--episodes and --eval-episodes change the last two; "
        "--reward does not apply)",
    )
    p.add_argument(
        "--expect",
        default=None,
        metavar="RESULTS.jsonl",
        help="with --suite: the bench results holding the same runs; each run's evaluation "
        "is shown beside the record's (equal: the diagnosed run is the benchmark's)",
    )
    p.add_argument("--out", default="benchmarks/results/diagnosis")
    args = p.parse_args(argv)
    from waypoint_rl.cli import parse_settings

    settings = parse_settings(args.set)
    if args.suite is None:
        args.episodes = 200 if args.episodes is None else args.episodes
        args.eval_episodes = 50 if args.eval_episodes is None else args.eval_episodes
    tasks = [t for t in args.tasks.split(",") if t]
    if args.suite is None and args.expect is not None:
        raise SystemExit("--expect: only with --suite (the bench records of the same runs)")
    for t in tasks:
        if t not in ORACLES:
            raise SystemExit(f"--tasks: {t!r} has no scripted waypoints (one of {list(ORACLES)})")
        if args.suite is not None:
            suite_task(args.suite, t)  # refuses a task the suite lacks
    seeds = [int(s) for s in args.seeds.split(",") if s]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from waypoint_rl.bench.runner import git_commit

    git = git_commit(Path(__file__).resolve().parent)  # the tree the runs start from
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        scripted = {
            t: pool.submit(scripted_success, t, args.scripted_episodes, args.suite) for t in tasks
        }
        futures = [
            pool.submit(
                run_one,
                t,
                s,
                args.episodes,
                args.probes,
                args.eval_episodes,
                settings,
                args.method,
                args.reward,
                args.suite,
            )
            for t in tasks
            for s in seeds
        ]
        runs = [f.result() for f in futures]
        scripted_rate = {t: f.result() for t, f in scripted.items()}
    wall = time.perf_counter() - t0
    expected = _records(args.expect, runs) if args.expect else {}
    command = " ".join([".venv/bin/python", "benchmarks/diagnose.py", *sys.argv[1:]])
    meta = {
        "command": command,
        "git": git,
        "episodes_per_waypoint": args.episodes,
        "method": args.method,
        "reward": args.reward,
        "suite": args.suite,
        "expect": args.expect,
        "settings": settings,
        "probes": args.probes,
        "probe_seed": PROBE_SEED,
        "tolerance_m": args.tolerance,
        "seeds": seeds,
        "scripted_success": scripted_rate,
        "wall_seconds": wall,
        "versions": versions(),
    }
    (out / "diagnosis.json").write_text(json.dumps({"meta": meta, "runs": runs}))
    if args.suite is None:
        setup = (
            f"Budget: {args.episodes} episodes per waypoint, method {args.method!r} with its "
            "schedule scaled" + (f", with {json.dumps(settings)}" if settings else "") + "; "
            f"the tasks' presets (object frames, success bonus 500), reward {args.reward!r}. "
        )
    else:
        setup = (
            f"The bench suite {args.suite!r}: its agent {runs[0]['agent']!r}"
            + (f" with {json.dumps(settings)}" if settings else "")
            + ", env, budget ("
            + ", ".join(sorted({f"{r['task']} {r['episodes_per_waypoint']}" for r in runs}))
            + " episodes per waypoint) and evaluation "
            f"({runs[0]['eval_episodes']} episodes from the bench's evaluation seed), as "
            "`waypoint-rl bench` runs them. "
        )
    lines = [
        "# Diagnosis: what the learner believed and did",
        "",
        f"Command: `{command}`  ",
        setup + "Probes: the greedy plan on "
        f"{args.probes} fixed contexts (reset seeds {PROBE_SEED}…) after every training "
        f"episode. 'Found': the greedy waypoint within {args.tolerance * 100:.0f} cm of the "
        "scripted one (mean over probes). Spread: standard deviation of the members' "
        "predicted returns at the greedy plan (return units); belief gap: mean prediction at "
        "the greedy plan minus at the scripted waypoint (> 0: the learner prefers its own). "
        "Thompson's choices spread: the standard deviation of the executed positions of the "
        "waypoint being learned (relative to its anchor), over the first and the second half "
        "of its Thompson-sampling episodes, as a fraction of a uniform draw's over its box "
        "(1: as spread as random plans).  ",
        f"Wall time {wall / 60:.1f} min, {args.workers} workers. Git: "
        f"{json.dumps(meta['git'])}. Versions: {json.dumps(meta['versions'])}.",
        "",
        "Scripted waypoints' own success rate ("
        f"{args.scripted_episodes} seeded episodes): "
        + ", ".join(f"{t} {100 * r:.0f} %" for t, r in scripted_rate.items())
        + ".",
        "",
    ]
    if expected:
        lines += [
            f"The same runs in `{args.expect}` (the benchmark's records): evaluation here "
            "against there.",
            "",
            "| task | seed | eval return here | in the record | eval success here | "
            "in the record |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for run in runs:
            rec = expected.get((run["task"], run["seed"]))
            there = (
                ("—", "—")
                if rec is None
                else (
                    f"{rec['mean_return']:.2f}",
                    f"{100 * rec['success_rate']:.0f} %",
                )
            )
            lines.append(
                f"| {run['task']} | {run['seed']} | {run['eval_return']:.2f} | {there[0]} | "
                f"{100 * run['eval_success']:.0f} % | {there[1]} |"
            )
        lines.append("")
    lines += [
        "| task | seed | eval success | waypoint | found at (phase) | lost at (phase) | "
        "near at end | final dist (m) | min dist (m) | final spread | belief gap | "
        "Thompson's choices spread (1st / 2nd half, of uniform) |",
        "|---|---:|---:|---:|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for run in runs:
        for r in summarise(run, args.tolerance):
            found = "never" if r["found_at"] is None else f"{r['found_at']} ({r['found_phase']})"
            lost = "—" if r["lost_at"] is None else f"{r['lost_at']} ({r['lost_phase']})"
            lines.append(
                f"| {r['task']} | {r['seed']} | {100 * r['eval_success']:.0f} % | "
                f"{r['waypoint']} | {found} | {lost} | {'yes' if r['near_at_end'] else 'no'} | "
                f"{_cell(r['final_distance'])} | {_cell(r['min_distance'])} | "
                f"{r['final_spread']:.2f} | {r['final_belief_gap']:.2f} | "
                f"{_cell(r['thompson_spread'][0])} / {_cell(r['thompson_spread'][1])} |"
            )
    lines.append("")
    for t in tasks:
        plot(t, [r for r in runs if r["task"] == t], args.tolerance, out / f"{t}.png")
        lines.append(f"![{t}]({t}.png)")
    (out / "diagnosis.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
