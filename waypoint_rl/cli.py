"""The ``waypoint-rl`` command line.

    waypoint-rl train [--env push-v3] [--episodes 200] [--num-waypoints 2] [--seed 0]
    waypoint-rl train --env MyArm-v0 --robot mypkg.robots:my_arm [--num-waypoints 3 ...]
    waypoint-rl train --resume runs/MetaWorld-push-v3-T2-seed0
    waypoint-rl eval RUN_OR_CHECKPOINT [--episodes 100]
    waypoint-rl eval RUN --video [--episodes 3]
    waypoint-rl bench --suite metaworld-learning --agents ours,sac,ppo --seeds 3 --out r.jsonl
    waypoint-rl report r.jsonl --out report/
    waypoint-rl demo

``train`` with no argument learns Meta-World ``push-v3`` with two waypoints (the puck's frame,
then the goal's; ``waypoint_rl.robots.metaworld.PRESETS``) and the authors' schedule (200
episodes per waypoint). The run folder gets ``config.json``,
``metrics.csv`` (one row per episode), TensorBoard events and SB3's ``progress.csv`` under
``tb/`` (with the ``sb3`` extra), checkpoints under ``checkpoints/``, the final ``agent.zip``
and ``learning_curve.png`` (with matplotlib: the ``bench`` extra) and ``frame_strip.png`` (the
greedy plan on the first evaluation episode: start, each waypoint reached, end; rendered
offscreen, skipped with a note where that fails). ``--env`` also takes any
registered Gymnasium id (``module:Id`` imports the module that registers it first) with
``--robot``, the import path of its :class:`~waypoint_rl.robots.RobotInterface` (or of a
factory returning one); ``config.json`` records both, so ``--resume`` and ``waypoint-rl eval``
rebuild the env. ``eval RUN --video`` writes ``rollouts.mp4`` and ``rollouts.gif`` of the
greedy plan on the first ``--episodes`` (default 3) evaluation episodes into the run folder
(:func:`waypoint_rl.record_rollouts`; the ``video`` extra). ``--resume`` continues an
interrupted run from its last checkpoint: training episodes are seeded by (seed, episode
index), so the episodes after the checkpoint are replayed exactly and nothing is lost.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import functools
import json
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_rl.config import WaypointConfig
from waypoint_rl.runs import METRIC_FIELDS, plot_learning_curve, read_metrics, write_metrics
from waypoint_rl.stats import mean_interval, wilson_interval

DEFAULT_TASK = "push-v3"


# ---------------------------------------------------------------------------- helpers
def _registered(name: str) -> bool:
    """Whether ``name`` is a registered Gymnasium id; ``module:Id`` imports ``module`` first
    (as ``gym.make`` does)."""
    import importlib

    import gymnasium as gym

    if ":" in name:
        module, _, name = name.partition(":")
        try:
            importlib.import_module(module)
        except ImportError as e:
            raise SystemExit(f"--env: cannot import {module!r}: {e}") from None
    return name in gym.registry


def env_id_of(name: str, make_kwargs: dict[str, Any] | None = None) -> tuple[str, dict[str, Any]]:
    """The id ``--env name`` makes and the kwargs of ``gym.make`` it needs beside the wrapper
    settings (``make_kwargs`` are ``--robot`` and ``--env-arg``'s): a Meta-World v3 task
    (``drawer-open-v3``) -> ``waypoint_rl/MetaWorld-drawer-open-v3``; a waypoint_rl id
    passes through; any other registered Gymnasium id -> ``waypoint_rl/Waypoint-v0`` with
    ``env_id=name``. An unknown name exits with the close names (Meta-World tasks, ids)."""
    import difflib

    import gymnasium as gym

    from waypoint_rl import METAWORLD_TASKS
    from waypoint_rl.registration import GENERIC_IDS, NAMESPACE
    from waypoint_rl.robots.metaworld import close_tasks

    kwargs = dict(make_kwargs or {})
    if name in METAWORLD_TASKS:
        return f"{NAMESPACE}/MetaWorld-{name}", kwargs
    if _registered(name):
        if name.startswith(f"{NAMESPACE}/"):
            if name in GENERIC_IDS and "env_id" not in kwargs:
                raise SystemExit(
                    f"--env: {name} wraps another env; name that env instead, e.g. --env "
                    "MyArm-v0 --robot mypkg.robots:my_arm (or add --env-arg env_id=MyArm-v0)"
                )
            return name, kwargs
        return GENERIC_IDS[0], {**kwargs, "env_id": name}
    close = close_tasks(name) + [
        c
        for c in difflib.get_close_matches(name, list(gym.registry), n=3)
        if c not in close_tasks(name)
    ]
    hint = f"; did you mean {close}?" if close else ""
    raise SystemExit(
        f"--env: {name!r} is neither a Meta-World v3 task (e.g. {DEFAULT_TASK}) nor a "
        f"registered Gymnasium id{hint} (an id registered by a module of yours: --env "
        "mypkg.envs:MyArm-v0 imports it first)"
    )


def preset_note(env_id: str, given: dict[str, Any]) -> str | None:
    """The note for a Meta-World task run with a weak preset
    (:data:`waypoint_rl.robots.metaworld.WEAK_PRESETS`: its scripted waypoints solve fewer
    than 8 of 10 resets), unless waypoints or frames were given; None otherwise."""
    from waypoint_rl.robots.metaworld import PRESETS, WEAK_PRESETS

    task = env_id.removeprefix("waypoint_rl/MetaWorld-")
    if task not in WEAK_PRESETS or {"num_waypoints", "anchors"} & set(given):
        return None
    p = PRESETS[task]
    frames = ", ".join(a or "workspace" for a in p["anchors"])
    return (
        f"note: the preset of {task} ({p['num_waypoints']} waypoints: {frames}) is weak: "
        f"{WEAK_PRESETS[task]} (benchmarks/presets.py cut Meta-World's scripted expert into "
        "straight segments), so learning may fail too; --num-waypoints and --anchors (frames: "
        "object, object2, goal, workspace) set others"
    )


def _floats(text: str) -> float | tuple[float, ...]:
    """``0.1`` or ``0.1,0.1,0.2`` (checked by WaypointConfig)."""
    values = tuple(float(v) for v in text.split(","))
    return values[0] if len(values) == 1 else values


#: How a WaypointConfig field's annotation is read from the command line.
_OPTION_TYPES: dict[str, Any] = {
    "int": int,
    "float": float,
    "str": str,
    "float | None": float,
    "tuple[str | None, ...] | None": str,
    "float | tuple[float, float, float]": _floats,
}


def add_wrapper_options(p: argparse.ArgumentParser) -> None:
    """One option per :class:`~waypoint_rl.config.WaypointConfig` field (``--num-waypoints``,
    ``--anchors``, …), generated from the fields so the two cannot drift; each defaults to
    "not given" (the task's preset, else the field's default)."""
    group = p.add_argument_group(
        "waypoint settings (waypoint_rl.config.WaypointConfig; default: the task's preset)"
    )
    for f in dataclasses.fields(WaypointConfig):
        flag = "--" + f.name.replace("_", "-")
        extra = {"metavar": f.metadata["metavar"]} if "metavar" in f.metadata else {}
        help_text = f"{f.metadata['help']} (default {f.default!r})"
        if f.type == "bool":
            group.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=None, help=help_text
            )
        else:
            group.add_argument(flag, type=_OPTION_TYPES[f.type], help=help_text, **extra)


def env_kwargs_of(env_id: str, args: argparse.Namespace) -> dict[str, Any]:
    """The wrapper kwargs of a training run: the Meta-World task's preset
    (:data:`waypoint_rl.robots.metaworld.PRESETS`), if it has one, then every option given
    (extra waypoints beyond a preset's keep its last frame). Checked by WaypointConfig."""
    from waypoint_rl.robots.metaworld import TASKS, preset

    task = env_id.removeprefix("waypoint_rl/MetaWorld-")
    kw: dict[str, Any] = preset(task) if task in TASKS else {}
    given = {k: getattr(args, k) for k in WaypointConfig.names() if getattr(args, k) is not None}
    t = given.get("num_waypoints")
    if t is not None and "anchors" not in given and kw.get("anchors") is not None:
        anchors = tuple(kw["anchors"])
        kw["anchors"] = (anchors + anchors[-1:] * t)[:t]
    kw.update(given)
    config = WaypointConfig(**kw)  # a bad value raises ValueError naming the setting
    return {k: v for k, v in config.to_kwargs().items() if k in kw or k == "num_waypoints"}


def parse_settings(pairs: list[str], option: str = "--set") -> dict[str, Any]:
    """``key=value`` pairs (values parsed as JSON when they can be)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise SystemExit(f"{option}: expected key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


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
        num_envs = config.get("num_envs", 1) if args.num_envs is None else args.num_envs
        vectorization = args.vectorization or config.get("vectorization", "async")
        agent = ThompsonEnsemble.load(ckpt) if ckpt.exists() else None
        if agent is not None:
            # a vector env no larger than the episodes left (a round runs one on each)
            left = agent.total_episodes_planned - agent.num_episodes
            num_envs = max(1, min(num_envs, left))
        env = make_train_env(
            config["env_id"], config["env_kwargs"], config["env_id"], num_envs, vectorization
        )
        if agent is not None:
            agent.set_env(env)
        else:  # killed before the first checkpoint: start over, same config
            agent = ThompsonEnsemble(
                env,
                seed=config["seed"],
                method=config.get("method", "paper"),  # runs from before methods: the paper's
                **config["settings"],
            )
        rows = [
            r for r in read_metrics(run / "metrics.csv") if int(r["episode"]) < agent.num_episodes
        ]
        write_metrics(run / "metrics.csv", rows)
        print(f"resuming {run} at episode {agent.num_episodes} of {agent.total_episodes_planned}")
    else:
        env_id, env_kwargs = args.env_id, args.env_kwargs
        # The method's schedule, scaled to --episodes; --set wins.
        from waypoint_rl.agent import scaled_schedule

        overrides = parse_settings(args.set)
        method = overrides.pop("method", "default")
        settings = {**scaled_schedule(args.episodes, method), **overrides}
        t = env_kwargs["num_waypoints"]
        label = str(env_kwargs.get("env_id", env_id)).split("/")[-1].split(":")[-1]
        name = args.run_name or f"{label}-T{t}-seed{args.seed}"
        run = Path(args.runs_dir) / name
        if (run / "config.json").exists() and not args.overwrite:
            raise SystemExit(f"{run} exists: use --resume {run} to continue it, or --overwrite")
        num_envs = 1 if args.num_envs is None else args.num_envs
        vectorization = args.vectorization or "async"
        per_waypoint = settings["episodes_per_waypoint"]
        if isinstance(num_envs, int) and isinstance(per_waypoint, int | list):
            # refused before a sub-env's process is spawned
            from waypoint_rl.agent import check_num_envs

            try:
                check_num_envs(
                    num_envs,
                    per_waypoint if isinstance(per_waypoint, list) else [per_waypoint],
                    name=f"--num-envs {num_envs}",
                )
            except ValueError as e:
                raise SystemExit(str(e)) from None
        env = make_train_env(env_id, env_kwargs, args.env, num_envs, vectorization)
        run.mkdir(parents=True, exist_ok=True)
        agent = ThompsonEnsemble(env, seed=args.seed, method=method, **settings)
        config = {
            "env_id": env_id,
            "env_kwargs": env_kwargs,
            "robot": args.robot,
            "seed": args.seed,
            "method": agent.method,
            "settings": agent.settings,
            "command": shlex.join(["waypoint-rl", *sys.argv[1:]]),
            "versions": waypoint_rl.agent._versions(),
            "num_envs": num_envs,
            "vectorization": vectorization,
        }
        (run / "config.json").write_text(json.dumps(config, indent=2))
        rows = []
        write_metrics(run / "metrics.csv", rows)
        for stale in (run / "checkpoints").glob("*.zip") if (run / "checkpoints").exists() else []:
            stale.unlink()
    from waypoint_rl._extras import available, install_hint

    if available("stable_baselines3") and available("tensorboard"):
        agent.tensorboard_log = str(run / "tb")
    else:
        print(
            f"note: no TensorBoard events in {run / 'tb'} (they need the sb3 extra: "
            f"{install_hint('sb3')}); metrics.csv has every episode",
            file=sys.stderr,
        )
    metrics_path = run / "metrics.csv"
    ckpt_dir = run / "checkpoints"
    t0 = time.perf_counter()
    f = metrics_path.open("a", newline="")
    writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")

    saved_at = [agent.num_episodes]

    def on_episode(row: dict[str, Any]) -> None:
        row["wall_time_s"] = round(time.perf_counter() - t0, 3)
        writer.writerow(row)
        f.flush()
        rows.append({k: str(v) for k, v in row.items()})
        n = agent.num_episodes
        if row["episode"] + 1 < n:
            return  # not the last episode of a vector env's round: the learner is past it
        every, before = args.checkpoint_every, saved_at[0]
        saved_at[0] = n
        switched = agent.bandit.episode_in_waypoint == 0
        if n // every > before // every or switched or n == agent.total_episodes_planned:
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
    except KeyboardInterrupt:
        # Ctrl-C: the learner holds every episode it observed (an interrupted observe
        # changes nothing), so checkpoint it where --resume looks and say how to go on. The
        # interrupt may have come between an episode and its metrics row (or in the middle of
        # writing it): the rows are rewritten whole, one per observed episode, the missing
        # ones from the agent's episode log.
        f.close()
        n = agent.num_episodes
        written = {
            int(r["episode"]): r
            for r in read_metrics(metrics_path)
            if (r.get("episode") or "").isdigit() and r.get("wall_time_s")  # a whole line
        }
        for r in agent.episode_log:
            if r["episode"] not in written:
                written[r["episode"]] = {"wall_time_s": round(time.perf_counter() - t0, 3), **r}
        write_metrics(metrics_path, [written[e] for e in sorted(written) if e < n])
        agent.save(ckpt_dir / "latest.zip")
        print(
            f"\ninterrupted at episode {agent.num_episodes} of {agent.total_episodes_planned}; "
            f"checkpoint: {ckpt_dir / 'latest.zip'}\n"
            f"continue with: waypoint-rl train --resume {shlex.quote(str(run))}",
            file=sys.stderr,
        )
        return 130
    finally:
        f.close()
        if isinstance(agent.env, gym.vector.VectorEnv):
            close_vector_env(agent.env)
    if isinstance(agent.env, gym.vector.VectorEnv):
        # evaluation, the frame strip and the saved agent: on one env of the same kind
        agent.set_env(make_env_or_exit(config["env_id"], config["env_kwargs"], config["env_id"]))
    agent.save(run / "agent.zip")
    agent.save(ckpt_dir / "latest.zip")
    if available("matplotlib"):
        plot_learning_curve(
            rows, run / "learning_curve.png", f"{config['env_id']} (seed {config['seed']})"
        )
    else:
        print(
            f"note: no learning_curve.png (matplotlib comes with the bench extra: "
            f"{install_hint('bench')})",
            file=sys.stderr,
        )
    result = (
        evaluate(agent, args.eval_episodes, seed=args.eval_seed) if args.eval_episodes else None
    )
    if result:
        (run / "eval.json").write_text(json.dumps(result, indent=2))
        print_eval(result)
    if not args.no_strip:
        write_strip(agent, run / "frame_strip.png", args.eval_seed)
    print(f"run folder: {run}")
    return 0


def write_strip(agent: Any, path: Path, seed: int) -> None:
    """The run's ``frame_strip.png`` (the greedy plan on the first evaluation episode: start,
    each waypoint reached, end); where it cannot be rendered (no OpenGL, no Pillow, not a
    MuJoCo env) a note on stderr says why: the run is saved by then, and a picture that
    fails does not fail it."""
    from waypoint_rl.video import record_strip

    try:
        record_strip(agent, agent.env, path, seed=seed)
    except Exception as e:
        print(f"note: no {path.name} ({type(e).__name__}: {e})", file=sys.stderr)


def make_train_env(
    env_id: str, kwargs: dict[str, Any], name: str, num_envs: int, vectorization: str
) -> Any:
    """The training env: ``make_env_or_exit``'s env, or with ``num_envs`` > 1 a Gymnasium
    vector env of them (``gym.make_vec``, ``vectorization`` "async": one process per
    sub-env, or "sync")."""
    import gymnasium as gym

    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise SystemExit(f"--num-envs: expected a positive integer, got {num_envs!r}")
    if vectorization not in ("async", "sync"):
        raise SystemExit(f"--vectorization: expected async or sync, got {vectorization!r}")
    if num_envs == 1:
        return make_env_or_exit(env_id, kwargs, name)
    make_env_or_exit(env_id, kwargs, name).close()  # its errors name the option, here too
    if vectorization == "sync":
        return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **kwargs)
    # Ctrl-C in a terminal reaches every process of the group: the sub-envs' processes ignore
    # it, so the run's own handler stops between rounds and closes them in order.
    fn = functools.partial(_sub_env_ignoring_ctrl_c, env_id, kwargs)
    return gym.vector.AsyncVectorEnv([fn] * num_envs)


def _sub_env_ignoring_ctrl_c(env_id: str, kwargs: dict[str, Any]) -> Any:
    """One async sub-env; in a sub-env's own process (not in the parent, where
    ``AsyncVectorEnv`` makes one too, to read its spaces) SIGINT is then ignored."""
    import multiprocessing
    import signal

    import gymnasium as gym

    import waypoint_rl  # noqa: F401  (registers the ids)

    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return gym.make(env_id, **kwargs)


def close_vector_env(env: Any) -> None:
    """Close a vector env; sub-env processes a Ctrl-C already ended (it reaches the whole
    process group) are terminated instead of asked, so closing never fails the run."""
    import gymnasium as gym

    try:
        # a bounded wait: a Ctrl-C that landed mid-step can leave a reply never read
        env.close(**({"timeout": 10} if isinstance(env, gym.vector.AsyncVectorEnv) else {}))
    except Exception:
        with contextlib.suppress(Exception):
            env.close_extras(terminate=True)


def make_env_or_exit(env_id: str, kwargs: dict[str, Any], name: str) -> Any:
    """``gym.make(env_id, **kwargs)``; a ValueError or TypeError of the env's construction
    (its checks: a time limit, a context box, a robot) exits naming the option to change."""
    import gymnasium as gym

    try:
        return gym.make(env_id, **kwargs)
    except (TypeError, ValueError) as e:
        # Gymnasium appends where a TypeError of an env creator came from: not news here.
        text = str(e).split(" was raised from the environment creator")[0]
        key, _, message = text.partition(": ")
        if key == "robot":
            message += " (here: --robot mypkg.robots:my_arm, its import path)"
        if key in WaypointConfig.names() or key == "robot":
            raise SystemExit(f"--{key.replace('_', '-')}: {message}") from None
        raise SystemExit(f"--env {name}: {text}") from None


# ---------------------------------------------------------------------------- eval
def evaluate(agent: Any, episodes: int, seed: int = 1_000_000) -> dict[str, Any]:
    """Success rate and return over ``episodes`` seeded episodes (seeds ``seed + i``), each
    executing every learned waypoint with the greedy plan (ensemble means), played by
    :func:`waypoint_rl.evaluation.evaluate`; with 95 % intervals (Wilson for the success
    rate, Student-t for the return). ``episodes`` must be positive, ``seed`` non-negative
    (else ``ValueError``)."""
    from waypoint_rl.evaluation import Episode
    from waypoint_rl.evaluation import evaluate as play_seeded

    def play(episode_seed: int) -> Episode:
        row = agent.run_episode(explore=False, seed=episode_seed)
        return Episode(row["return"], row["success"], row["low_level_steps"])

    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes!r}")
    result = play_seeded(play, episodes, seed)
    lo, hi = wilson_interval(sum(result.successes), result.episodes)
    m, mlo, mhi = mean_interval(result.returns)
    return {
        "episodes": result.episodes,
        "seeds": [result.seeds[0], result.seeds[-1]],
        "success_rate": result.success_rate,
        "success_ci95": [lo, hi],
        "mean_return": m,
        "return_ci95": [mlo, mhi],
        "mean_low_level_steps": result.mean_low_level_steps,
        "waypoints_learned": min(agent.bandit.current_waypoint, agent.spec["num_waypoints"]),
    }


def print_eval(r: dict[str, Any]) -> None:
    print(
        f"success rate {100 * r['success_rate']:.1f}% (95% CI {100 * r['success_ci95'][0]:.1f}-"
        f"{100 * r['success_ci95'][1]:.1f}%) over {r['episodes']} seeded episodes; "
        f"return {r['mean_return']:.1f} "
        f"(95% CI {r['return_ci95'][0]:.1f}-{r['return_ci95'][1]:.1f})"
    )


def agent_make_kwargs(agent: Any, target: Path) -> dict[str, Any]:
    """The kwargs of ``gym.make`` that rebuild an agent file's env: the ones it recorded
    (``make_kwargs``: e.g. the inner ``env_id`` and the ``robot`` import path of
    ``waypoint_rl/Waypoint-v0``), then its wrapper settings. Exits naming what is missing
    where the file cannot rebuild it (a robot passed as an object; a file written before
    ``make_kwargs`` were recorded, of a generic id)."""
    from waypoint_rl.registration import GENERIC_IDS

    spec = agent.spec
    unstored = spec.get("unstored_make_kwargs") or []
    if unstored:
        raise SystemExit(
            f"{target}: the agent's env was made with {unstored} given as Python objects, "
            "which an agent file cannot record; give the robot as an import path "
            "('mypkg.robots:my_arm') when training, evaluate the run folder, or load it in "
            "Python: ThompsonEnsemble.load(path, env=gym.make(...))"
        )
    kwargs = dict(spec.get("make_kwargs") or {})
    if spec.get("env_id") in GENERIC_IDS and "env_id" not in kwargs:
        raise SystemExit(
            f"{target}: the agent was trained on {spec['env_id']}, but the file does not "
            "record which env it wrapped (written before waypoint_rl recorded it); evaluate "
            "its run folder (its config.json records the env)"
        )
    kwargs.update(spec.get("wrapper_kwargs") or {"num_waypoints": spec["num_waypoints"]})
    return kwargs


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
        env = make_env_or_exit(env_id, agent_make_kwargs(agent, target), env_id)
        agent.set_env(env)
    if args.video:
        return write_video(agent, target, args)
    result = evaluate(agent, args.episodes or 100, seed=args.seed)
    print_eval(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def write_video(agent: Any, target: Path, args: argparse.Namespace) -> int:
    """``eval --video``: ``rollouts.mp4`` and ``rollouts.gif`` of ``--episodes`` (default 3)
    greedy episodes from ``--seed`` in the run folder (for an agent file: beside it, named
    after it); prints each episode's result."""
    from waypoint_rl._extras import MissingExtraError
    from waypoint_rl.video import record_rollouts

    folder, stem = (target, "rollouts") if target.is_dir() else (target.parent, target.stem)
    path = folder / f"{stem}.mp4"
    try:
        out = record_rollouts(
            agent, agent.env, path, episodes=args.episodes or 3, seed=args.seed, gif=True
        )
    except (MissingExtraError, RuntimeError, TypeError, ValueError) as e:
        raise SystemExit(f"--video: {e}") from None
    for ep in out["episodes"]:
        print(
            f"seed {ep['seed']}: {'success' if ep['success'] else 'failure'}, "
            f"return {ep['return']:.1f}, {ep['low_level_steps']} low-level steps"
        )
    print(f"video: {out['path']} ({out['frames']} frames); gif: {out['gif']}")
    return 0


# ---------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The ``waypoint-rl`` parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="waypoint-rl", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="learn a task one waypoint at a time")
    p.add_argument(
        "--env",
        default=DEFAULT_TASK,
        help="a Meta-World v3 task, a waypoint_rl id, or any registered Gymnasium id (with "
        "--robot; module:Id imports the module that registers it)",
    )
    p.add_argument(
        "--robot",
        metavar="MODULE:ATTR",
        help="import path of the arm's RobotInterface, or of a factory returning one (e.g. "
        "mypkg.robots:my_arm); needed for an env without a built-in interface",
    )
    p.add_argument(
        "--env-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a keyword argument of gym.make beside the waypoint settings, e.g. --env-arg "
        '\'env_kwargs={"reward": "sparse"}\' (the inner env\'s kwargs) or env_id=MyArm-v0 for '
        "--env waypoint_rl/Waypoint-v0",
    )
    p.add_argument("--episodes", type=int, default=200, help="episodes per waypoint")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--num-envs",
        type=int,
        metavar="K",
        help="episodes at once on a Gymnasium vector env of K sub-envs (default 1; a resumed "
        "run keeps its own)",
    )
    p.add_argument(
        "--vectorization",
        choices=("async", "sync"),
        help="with --num-envs: one process per sub-env (async, the default) or one process",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a learner setting (waypoint_rl.agent.default_settings()), e.g. --set "
        "n_members=5; --set method=paper: the paper's Algorithm 1 and schedule",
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
    p.add_argument(
        "--no-strip",
        action="store_true",
        help="no frame_strip.png (the greedy plan rendered at the start and each waypoint)",
    )
    add_wrapper_options(p)

    p = sub.add_parser("eval", help="evaluate a run folder or an agent file")
    p.add_argument("target", metavar="RUN_OR_CHECKPOINT")
    p.add_argument(
        "--episodes", type=int, help="episodes to evaluate (default 100; with --video: 3)"
    )
    p.add_argument("--seed", type=int, default=1_000_000, help="seed of the first episode")
    p.add_argument("--json", help="also write the result here")
    p.add_argument(
        "--video",
        action="store_true",
        help="write rollouts.mp4 and rollouts.gif of the greedy plan (waypoints drawn) into "
        "the run folder instead of evaluating (needs the video extra)",
    )

    p = sub.add_parser("demo", help="the engine alone on a synthetic two-waypoint task")
    p.add_argument("--episodes", type=int, default=150, help="interactions per waypoint")
    p.add_argument("--seed", type=int, default=0)

    from waypoint_rl.bench import cli as bench_cli

    bench_cli.add_parsers(sub)
    return parser


def _check_train(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Checks a new training run's options (the env's settings by WaypointConfig, the
    learner's keys against its settings) before anything is built."""
    for name in ("episodes", "checkpoint_every"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')}: expected an integer >= 1")
    if args.resume:
        return
    make_kwargs = parse_settings(args.env_arg, "--env-arg")
    if args.robot is not None:
        from waypoint_rl.robots import load_robot

        try:
            load_robot(args.robot)  # checked now; imported again when the env is made
        except (TypeError, ValueError) as e:
            parser.error(f"--robot: {str(e).removeprefix('robot: ')}")
        make_kwargs["robot"] = args.robot
    clash = sorted(set(make_kwargs) & set(WaypointConfig.names()))
    if clash:
        parser.error(f"--env-arg: {clash} are waypoint settings: give them as their options")
    args.env_id, make_kwargs = env_id_of(args.env, make_kwargs)
    try:
        args.env_kwargs = {**make_kwargs, **env_kwargs_of(args.env_id, args)}
    except ValueError as e:
        name, _, message = str(e).partition(": ")
        parser.error(f"--{name.replace('_', '-')}: {message}")
    given = {k: getattr(args, k) for k in WaypointConfig.names() if getattr(args, k) is not None}
    note = preset_note(args.env_id, given)
    if note:
        print(note, file=sys.stderr)
    from waypoint_rl.agent import METHODS, default_settings

    given = parse_settings(args.set)
    if given.get("method", "default") not in METHODS:
        parser.error(f"--set method: expected one of {list(METHODS)}, got {given['method']!r}")
    known = {**default_settings(), "method": None}
    unknown = sorted(set(given) - set(known))
    if unknown:
        parser.error(
            f"--set: unknown learner setting(s) {unknown}; the settings are {sorted(known)}"
        )


def main(argv: list[str] | None = None) -> int:
    from waypoint_rl.bench import cli as bench_cli

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in bench_cli.COMMANDS:
        return bench_cli.dispatch(args, parser, argv)
    if args.command == "train":
        _check_train(args, parser)
        return cmd_train(args)
    if args.command == "eval":
        if args.episodes is not None and args.episodes < 1:
            parser.error("--episodes: expected an integer >= 1")
        if args.video and args.json:
            parser.error("--json: not with --video (the video's episodes are printed)")
        return cmd_eval(args)
    if args.episodes < 2:
        parser.error("--episodes: expected an integer >= 2")
    from waypoint_rl.demo import run_demo

    run_demo(args.episodes, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
