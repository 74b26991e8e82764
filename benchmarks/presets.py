"""Where the Meta-World presets come from: Meta-World's own scripted experts, cut into waypoints.

For every task, Meta-World's expert policy (``metaworld.policies``, e.g.
``SawyerFaucetOpenV3Policy``) runs on ``--expert-seeds`` seeded resets of the env our
``waypoint_rl/MetaWorld-<task>`` id wraps (MT1 variations of make-seed 0, episodes seeded as
``WaypointEnv.reset(seed=…)`` seeds them) until its first success. Its gripper commands are
cleaned of flicker (runs under :data:`DEBOUNCE` steps) and each close is moved to where the
hand was slowest while the fingers closed (our arm closes standing still at the end of a
segment; the expert closes on the move). Each hand path is then cut into ``k`` straight
segments: key points at every change of the gripper command and at the first success, the
others where the polyline's summed squared distance from the path is smallest (a dynamic
programme), with the same number of key points between the same gripper changes in every
episode, so that key point ``j`` is the same moment in each (episodes whose gripper changes
a different number of times than most are left out).

Each key point is expressed in every candidate frame at reset — ``object`` (``obs[4:7]``),
``object2`` (``obs[11:14]``, where the task has a second object), ``goal`` (``obs[36:39]``)
and ``workspace`` (the position itself) — and takes the frame it varies least in across the
episodes (:func:`pick_frame`); its scripted offset is the median there, its gripper command
the expert's as the hand leaves it (the majority). The box (``anchor_box``) is, per axis, the
smallest of :data:`BOXES` that holds every offset with :data:`MARGIN` to spare (±0.1 m only
for a grasp, as pick-place has it).

Each candidate is checked on ``--eval-seeds`` fresh resets: the expert's own key points of
those episodes must lie in its boxes (``contained``), and its scripted waypoints (the
offsets, in their frames at reset) are executed through ``WaypointEnv`` with its settings
(``scripted``: the success rate). A task's preset is the candidate of fewest waypoints whose
scripted success reaches ``--threshold``, else (**weak**) the best one, or where none
succeeds at all the fewest waypoints that follow the expert's paths within
:data:`FIT_RMS`. The ten presets worked out by hand before (the MT10 tasks,
``waypoint_rl.robots.metaworld.PRESETS``; committed benchmarks use them) are kept: for them
the table shows the same check with their number of waypoints and frames, beside their
hand-made scripted waypoints (``benchmarks/diagnose.py``'s ``ORACLES``).

Writes ``OUT.md`` (one row per task) and ``OUT.json`` (every candidate, with its scripted
offsets). Reproduce::

    .venv/bin/python benchmarks/presets.py --workers 2 --out benchmarks/results/presets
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
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

#: Candidate frames, and where each reads its position in the 39-entry observation.
FRAMES: dict[str, slice | None] = {
    "object": slice(4, 7),
    "object2": slice(11, 14),
    "goal": slice(36, 39),
    "workspace": None,
}
#: Candidate half-extents of the waypoint boxes (metres), smallest first.
BOXES = (0.1, 0.2, 0.3, 0.4)
#: Room left between a scripted offset and its box's edge (metres).
MARGIN = 0.02
#: The most waypoints tried per task (Meta-World's 500-step limit allows 10 of 50 steps).
MAX_WAYPOINTS = 6
#: How much more (metres) a key point may vary in a frame that fits the default box.
SPREAD_SLACK = 0.02
#: Where no candidate's scripted waypoints succeed, the preset is the fewest waypoints whose
#: segments follow the expert's paths within this root mean squared distance (metres).
FIT_RMS = 0.015
#: Runs of one gripper command shorter than this (steps) are the expert's flicker.
DEBOUNCE = 6
#: The fingers have settled when the opening (``obs[3]``) changes by less than this a step.
SETTLED = 0.005
#: ... or this many steps after the close command.
SETTLE_STEPS = 25
#: A key point within this distance (metres) of the object when the gripper closes there is a
#: grasp; only grasping tasks may take the ±0.1 m box.
GRASP_DISTANCE = 0.03


def policy_for(task: str) -> Any:
    """Meta-World's scripted expert of ``task`` (``push-v3`` -> ``SawyerPushV3Policy``)."""
    import metaworld.policies as policies

    name = "Sawyer" + "".join(p.capitalize() for p in task.removesuffix("-v3").split("-"))
    name = {"SawyerPegInsertSide": "SawyerPegInsertionSide"}.get(name, name) + "V3Policy"
    return getattr(policies, name)()


def expert_episode(env: Any, policy: Any, seed: int, max_steps: int) -> dict[str, Any]:
    """One seeded expert episode until its first success (or ``max_steps``): the reset
    observation, the hand path (reset position first) and the gripper command of every step
    (True: closing)."""
    from waypoint_rl.robots.base import reset_env
    from waypoint_rl.robots.metaworld import _seed

    obs, _ = reset_env(env, seed=seed, seed_fn=_seed)
    obs0 = np.asarray(obs, dtype=np.float64).copy()
    hand, grip, opening = [obs0[0:3].copy()], [], [float(obs0[3])]
    success_step = None
    for t in range(max_steps):
        a = policy.get_action(obs)
        obs, _, terminated, truncated, info = env.step(a)
        hand.append(np.asarray(obs[0:3], dtype=np.float64).copy())
        opening.append(float(obs[3]))
        grip.append(bool(a[3] > 0))
        if info.get("success"):
            success_step = t
            break
        if terminated or truncated:
            break
    return {
        "obs0": obs0,
        "hand": np.array(hand),
        "grip": waypoint_grip(debounce(grip), opening, np.array(hand)),
        "expert_grip": grip,
        "success_step": success_step,
    }


def debounce(grip: list[bool]) -> list[bool]:
    """The expert's gripper commands without flicker: a run of one command shorter than
    :data:`DEBOUNCE` steps (some experts toggle for a step or two where a threshold on the
    fingers' opening is crossed) takes the command before it."""
    out = list(grip)
    t = 1
    while t < len(out):
        if out[t] != out[t - 1]:
            end = t
            while end < len(out) and out[end] == out[t]:
                end += 1
            if end - t < DEBOUNCE:
                out[t:end] = [out[t - 1]] * (end - t)
                t = max(t - 1, 1)
                continue
            t = end
        else:
            t += 1
    return out


def waypoint_grip(grip: list[bool], opening: list[float], hand: np.ndarray) -> list[bool]:
    """The expert's gripper commands as a waypoint executes them. Our arm closes the gripper
    standing still at the end of a segment; the expert closes it on the move (Meta-World's
    fingers take some 15 steps), often already heading on once the fingers touch. So a close
    is moved to where the hand was slowest while the expert's fingers closed (from the
    command until the opening ``obs[3]`` shrinks by less than :data:`SETTLED` a step, at most
    :data:`SETTLE_STEPS` steps): where it stood to grasp, or turned from reaching to
    carrying."""
    out = list(grip)
    n = len(grip)
    speed = np.r_[np.inf, np.linalg.norm(hand[2:] - hand[:-2], axis=1) / 2, np.inf]
    for t in range(1, n):
        if grip[t] and not grip[t - 1]:
            # step s takes the opening from opening[s] to opening[s + 1]
            s = t
            while s < n - 1 and grip[s] and s - t < SETTLE_STEPS:
                if s > t + 1 and opening[s] - opening[s + 1] < SETTLED:
                    break
                s += 1
            last = s if grip[s] else s - 1  # the close must start while the expert closes
            c = t + 1 + int(np.argmin(speed[t + 1 : last + 1])) if last > t else t
            out[t:c] = [False] * (c - t)
    return out


def _segment_errors(p: np.ndarray) -> np.ndarray:
    """``err[a, b]`` (``a < b``): the summed squared distance of path points ``a..b`` from
    the straight segment ``p[a] -> p[b]``. (A sum, not the largest distance: an expert's
    jitter about a target, which some show, would set every cut of a largest distance.)"""
    n = len(p)
    err = np.full((n, n), np.inf)
    for a in range(n - 1):
        seg = p[a + 1 :] - p[a]  # (B, 3): the segments a -> b for b > a
        length2 = np.maximum((seg**2).sum(axis=1), 1e-12)
        pts = p[a:] - p[a]  # (P, 3): every point from a on
        s = np.clip(pts @ seg.T / length2, 0.0, 1.0)  # projection of point on segment
        d = np.linalg.norm(pts[:, None, :] - s[:, :, None] * seg[None, :, :], axis=2)
        upto = np.arange(len(pts))[:, None] <= np.arange(1, len(pts))[None, :]
        err[a, a + 1 :] = np.where(upto, d**2, 0.0).sum(axis=0)
    return err


def pieces(episode: dict[str, Any]) -> list[tuple[int, int]]:
    """The path between forced key points, as (start, end) indices of the hand path: forced
    are the last point and every change of the (waypoint) gripper command; the reset
    position starts the first piece. A command changed at step ``t`` takes effect from the
    hand's position ``hand[t]``."""
    grip = episode["grip"]
    n = len(episode["hand"]) - 1
    forced = sorted({t for t in range(1, n) if grip[t] != grip[t - 1]} | {n})
    return list(zip([0, *forced[:-1]], forced, strict=True))


def _piece_cuts(err: np.ndarray, a0: int, b0: int, m_max: int) -> list[tuple[float, list[int]]]:
    """For ``m = 0..m_max`` free key points strictly inside the piece ``a0 -> b0``: the
    smallest summed squared deviation of the path from the polyline through them, and the
    points (a dynamic programme over the path's points)."""
    e = err[a0 : b0 + 1, a0 : b0 + 1]  # local indices 0..L
    size = b0 - a0 + 1
    best = e[0].copy()  # m = 0: the segment 0 -> b
    best[0] = np.inf
    backs = []
    out = [(float(best[-1]), [])]
    for _ in range(1, m_max + 1):
        cand = best[:, None] + e  # through a (rows) to b (columns)
        cand[np.tril_indices(size)] = np.inf  # a < b only
        back = np.argmin(cand, axis=0)
        best = cand[back, np.arange(size)]
        backs.append(back)
        points, b = [], size - 1
        for bk in reversed(backs):
            b = int(bk[b])
            points.append(a0 + b)
        out.append((float(best[-1]), points[::-1]))
    return out


def _compositions(total: int, parts: int) -> list[tuple[int, ...]]:
    if parts == 1:
        return [(total,)]
    return [(i, *rest) for i in range(total + 1) for rest in _compositions(total - i, parts - 1)]


def cut_all(episodes: list[dict[str, Any]], k: int) -> tuple[list[list[int]], tuple, float] | None:
    """The ``k`` key points of every episode, cut alike: the same number of free key points
    in each piece of every episode (the split that keeps the mean over episodes of the
    summed squared deviation smallest), so that key point ``j`` means the same moment in each.
    Also the fit: the root mean squared distance (m) of the paths' points from their
    polylines. None when the episodes have different numbers of pieces or ``k`` is fewer."""
    splits = [pieces(e) for e in episodes]
    r = len(splits[0])
    if any(len(p) != r for p in splits) or k < r:
        return None  # study() passes only episodes of the most common number of pieces
    free = k - r
    tables = []
    for e, ps in zip(episodes, splits, strict=True):
        err = _segment_errors(e["hand"])
        tables.append([_piece_cuts(err, a0, b0, free) for a0, b0 in ps])
    best = None
    for alloc in _compositions(free, r):
        cost = float(np.mean([sum(t[i][m][0] for i, m in enumerate(alloc)) for t in tables]))
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, alloc)
    if best is None:
        return None
    alloc = best[1]
    cuts = []
    for t, ps in zip(tables, splits, strict=True):
        points: list[int] = []
        for i, m in enumerate(alloc):
            points += t[i][m][1] + [ps[i][1]]
        cuts.append(points)
    points = np.mean([len(e["hand"]) for e in episodes])
    return cuts, alloc, float(np.sqrt(best[0] / points))


def cut_like(episode: dict[str, Any], alloc: tuple) -> list[int] | None:
    """The key points of one more episode, with a given split (``cut_all``'s)."""
    ps = pieces(episode)
    if len(ps) != len(alloc):
        return None
    err = _segment_errors(episode["hand"])
    points: list[int] = []
    for (a0, b0), m in zip(ps, alloc, strict=True):
        dev, inner = _piece_cuts(err, a0, b0, m)[m]
        if not np.isfinite(dev):
            return None
        points += [*inner, b0]
    return points


def frame_position(obs0: np.ndarray, frame: str) -> np.ndarray:
    where = FRAMES[frame]
    return np.zeros(3) if where is None else obs0[where]


def pick_frame(per_frame: dict[str, tuple[np.ndarray, float]]) -> str:
    """The frame a key point varies least in; but a frame whose offset fits the default box
    (±0.2 m) rather than one that would widen every box, if it varies at most
    :data:`SPREAD_SLACK` more."""
    best = min(per_frame, key=lambda f: per_frame[f][1])

    def fits(f: str) -> bool:
        return f == "workspace" or float(np.max(np.abs(per_frame[f][0]))) + MARGIN <= 0.2

    if fits(best):
        return best
    near = [
        f
        for f in per_frame
        if f != "workspace" and fits(f) and per_frame[f][1] <= per_frame[best][1] + SPREAD_SLACK
    ]
    return min(near, key=lambda f: per_frame[f][1]) if near else best


def plan_from(
    episodes: list[dict[str, Any]], k: int, frames: list[str] | None
) -> dict[str, Any] | None:
    """The candidate of ``k`` waypoints from the expert episodes: per key point its frame
    (the given ``frames``, else the one it varies least in), mean offset, spread and gripper
    command. None where some episode cannot be cut into ``k`` points."""
    cut = cut_all(episodes, k)
    if cut is None:
        return None
    cuts, alloc, fit = cut
    has_object2 = all(np.any(e["obs0"][11:14] != 0) for e in episodes)
    names = [f for f in FRAMES if f != "object2" or has_object2]
    waypoints = []
    for j in range(k):
        pos = np.array([e["hand"][c[j]] for e, c in zip(episodes, cuts, strict=True)])
        leave = [
            e["grip"][min(c[j], len(e["grip"]) - 1)] for e, c in zip(episodes, cuts, strict=True)
        ]
        per_frame = {}
        for f in names:
            off = pos - np.array([frame_position(e["obs0"], f) for e in episodes])
            centre = np.median(off, axis=0)  # an episode that went its own way moves it less
            spread = float(np.sqrt(((off - centre) ** 2).sum(axis=1).mean()))
            per_frame[f] = (centre, spread)
        frame = frames[j] if frames is not None else pick_frame(per_frame)
        mean, spread = per_frame[frame]
        to_object = float(
            np.mean(
                [
                    np.linalg.norm(e["hand"][c[j]] - e["obs0"][4:7])
                    for e, c in zip(episodes, cuts, strict=True)
                ]
            )
        )
        waypoints.append(
            {
                "frame": frame,
                "offset": [round(float(v), 4) for v in mean],
                "spread": round(spread, 4),
                "grip": 1.0 if sum(leave) * 2 > len(leave) else -1.0,
                "to_object": round(to_object, 4),
                "spreads": {f: round(s, 4) for f, (_, s) in per_frame.items()},
            }
        )
    return {"num_waypoints": k, "split": list(alloc), "fit_rms": fit, "waypoints": waypoints}


def choose_box(plan: dict[str, Any]) -> float | tuple[float, float, float]:
    """Per axis, the smallest half-extent of :data:`BOXES` that holds every anchored mean
    offset with :data:`MARGIN` to spare; ±0.1 m only for a grasp (the gripper closing at the
    object). One number where the three agree."""
    anchored = [np.abs(w["offset"]) for w in plan["waypoints"] if w["frame"] != "workspace"]
    need = np.max(anchored, axis=0) + MARGIN if anchored else np.zeros(3)
    grasp = any(w["grip"] > 0 and w["to_object"] < GRASP_DISTANCE for w in plan["waypoints"])
    sizes = [b for b in BOXES if b != 0.1 or grasp]
    box = tuple(next((b for b in sizes if n <= b), BOXES[-1]) for n in need)
    return box[0] if len(set(box)) == 1 else box


def preset_of(plan: dict[str, Any], box: float) -> dict[str, Any]:
    """The ``gym.make`` kwargs of a candidate (as ``PRESETS`` writes them)."""
    out: dict[str, Any] = {
        "num_waypoints": plan["num_waypoints"],
        "anchors": tuple(w["frame"] for w in plan["waypoints"]),
    }
    if box != 0.2:
        out["anchor_box"] = box
    return out


def contained(episodes: list[dict[str, Any]], plan: dict[str, Any], box: float) -> tuple[int, int]:
    """How many of the expert's key points of ``episodes`` (cut to the candidate's number)
    lie in the candidate's boxes, of how many."""
    inside = total = 0
    k = plan["num_waypoints"]
    for e in episodes:
        cut = cut_like(e, tuple(plan["split"]))
        if cut is None:
            total += k
            continue
        for j, w in zip(cut, plan["waypoints"], strict=True):
            total += 1
            if w["frame"] == "workspace":
                inside += 1
                continue
            off = e["hand"][j] - frame_position(e["obs0"], w["frame"])
            inside += bool(np.all(np.abs(off) <= np.asarray(box) + 1e-9))
    return inside, total


def scripted(
    task: str,
    preset: dict[str, Any],
    waypoints_of: Callable[[np.ndarray], list[tuple[str, Any, float]]],
    seeds: list[int],
) -> dict[str, Any]:
    """Scripted waypoints through ``WaypointEnv`` with ``preset`` on ``seeds``:
    ``waypoints_of(context)`` gives each waypoint's frame, offset (m) and gripper command.
    Returns the successes, their rate and whether every scripted waypoint lay in its box."""
    import gymnasium as gym

    import waypoint_rl  # noqa: F401  (registers the ids)
    from waypoint_rl.robots.metaworld import SUCCESS_BONUS

    env = gym.make(f"waypoint_rl/MetaWorld-{task}", **preset, success_bonus=SUCCESS_BONUS)
    to_action = env.get_wrapper_attr("to_action")
    robot = env.get_wrapper_attr("robot")
    successes, in_box = [], True
    for seed in seeds:
        _, info = env.reset(seed=seed)
        ctx = info["context"]
        for j, (frame, offset, grip) in enumerate(waypoints_of(ctx)):
            i = robot.anchors.get(frame)
            anchor = np.zeros(3) if i is None else ctx[i : i + 3]
            a = to_action(np.r_[anchor + np.asarray(offset, dtype=np.float64), grip], index=j)
            in_box = in_box and bool(np.all(np.abs(a) <= 1.0 + 1e-9))
            _, _, term, trunc, info = env.step(np.clip(a, -1, 1).astype(np.float32))
            if term or trunc:
                break
        successes.append(bool(info["success"]))
    env.close()
    return {"successes": successes, "rate": float(np.mean(successes)), "in_box": in_box}


def mean_waypoints(plan: dict[str, Any]) -> Callable[[np.ndarray], list[tuple[str, Any, float]]]:
    """A candidate's scripted waypoints: its mean offsets, whatever the context."""
    fixed = [(w["frame"], w["offset"], w["grip"]) for w in plan["waypoints"]]
    return lambda context: fixed


def handmade_waypoints(task: str) -> Callable[[np.ndarray], list[tuple[str, Any, float]]] | None:
    """The scripted waypoints worked out by hand for an existing preset
    (``benchmarks/diagnose.py``'s ``ORACLES``), in the preset's frames; None for others."""
    from waypoint_rl.robots.metaworld import PRESETS

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from diagnose import ORACLES

    if task not in ORACLES or task not in PRESETS:
        return None
    frames = [a or "workspace" for a in PRESETS[task]["anchors"]]
    return lambda c: [
        (frames[min(j, len(frames) - 1)], off, grip)
        for j, (off, grip) in enumerate(ORACLES[task](c))
    ]


def study(task: str, args: argparse.Namespace) -> dict[str, Any]:
    """Every candidate of one task, and the chosen one."""
    warnings.filterwarnings("ignore")
    from waypoint_rl.robots.metaworld import PRESETS, make_env

    t0 = time.perf_counter()
    env = make_env(task, seed=0)
    policy = policy_for(task)
    limit = int(env.unwrapped.max_path_length)
    derive = [expert_episode(env, policy, s, limit) for s in args.expert_seeds]
    check = [expert_episode(env, policy, s, limit) for s in args.eval_seeds]
    env.close()
    solved = [e for e in derive if e["success_step"] is not None]
    # The episodes whose gripper changes as most of them do (the key points of the others
    # would not correspond).
    counts = [len(pieces(e)) for e in solved]
    common = max(set(counts), key=lambda c: (counts.count(c), -c)) if counts else 0
    solved = [e for e in solved if len(pieces(e)) == common]
    out: dict[str, Any] = {
        "derive_used": len(solved),
        "task": task,
        "expert_success": {
            "derive": sum(e["success_step"] is not None for e in derive) / len(derive),
            "eval": sum(e["success_step"] is not None for e in check) / len(check),
        },
        "expert_steps": [e["success_step"] for e in derive],
        "gripper_changes": [len(pieces(e)) - 1 for e in derive],
        "existing": task in PRESETS,
        "candidates": [],
    }
    check_solved = [e for e in check if e["success_step"] is not None]
    if not solved:
        out["chosen"] = None
        out["wall_s"] = time.perf_counter() - t0
        return out
    if task in PRESETS:
        fixed = PRESETS[task]
        ks: list[int] = [fixed["num_waypoints"]]
        frames = [a or "workspace" for a in fixed["anchors"]]
    else:
        ks, frames = list(range(1, args.max_waypoints + 1)), None
    for k in ks:
        plan = plan_from(solved, k, frames)
        if plan is None:
            continue
        if task in PRESETS:
            box = PRESETS[task].get("anchor_box", 0.2)
            preset = dict(PRESETS[task])
        else:
            box = choose_box(plan)
            preset = preset_of(plan, box)
        inside, total = contained(check_solved, plan, box)
        result = scripted(task, preset, mean_waypoints(plan), args.eval_seeds)
        out["candidates"].append(
            {
                "preset": {k2: list(v) if isinstance(v, tuple) else v for k2, v in preset.items()},
                "box": box,
                "plan": plan,
                "contained": [inside, total],
                "scripted": result,
            }
        )
        if task not in PRESETS and result["rate"] >= args.threshold:
            break
    handmade = handmade_waypoints(task)
    if handmade is not None:
        out["handmade"] = scripted(task, dict(PRESETS[task]), handmade, args.eval_seeds)
    cands = out["candidates"]
    if not cands:
        out["chosen"] = None
    else:
        good = [i for i, c in enumerate(cands) if c["scripted"]["rate"] >= args.threshold]
        if good:
            out["chosen"], out["weak"] = good[0], False
        else:
            out["weak"] = True
            best = max(c["scripted"]["rate"] for c in cands)
            if best > 0:
                out["chosen"] = next(
                    i for i, c in enumerate(cands) if c["scripted"]["rate"] == best
                )
            else:  # no evidence from success: the fewest segments that follow the path
                out["chosen"] = next(
                    (i for i, c in enumerate(cands) if c["plan"]["fit_rms"] <= FIT_RMS),
                    len(cands) - 1,
                )
    out["wall_s"] = time.perf_counter() - t0
    return out


def _box_text(box: Any) -> str:
    if isinstance(box, list | tuple):
        return "±(" + ", ".join(f"{b:g}" for b in box) + ") m"
    return f"±{box:g} m"


def _frames_text(c: dict[str, Any]) -> str:
    return ", ".join(w["frame"] for w in c["plan"]["waypoints"])


def _plan_text(c: dict[str, Any]) -> str:
    parts = []
    for w in c["plan"]["waypoints"]:
        off = ", ".join(f"{v:+.2f}" for v in w["offset"])
        parts.append(f"{w['frame']} ({off}) {'close' if w['grip'] > 0 else 'open'}")
    return "; ".join(parts)


def table(results: list[dict[str, Any]], args: argparse.Namespace, header: str) -> str:
    lines = [
        "# Meta-World presets from the scripted experts",
        "",
        header,
        "",
        "| task | preset: waypoints (frames) | box | expert success | expert key points in "
        "the boxes | scripted success | scripted waypoints: frame (offset, m) gripper | "
        "tried: waypoints: scripted success (fit) |",
        "|---|---|---:|---:|---:|---:|---|---|",
    ]
    for r in results:
        ex = f"{100 * r['expert_success']['eval']:.0f} %"
        if r.get("chosen") is None:
            why = (
                "none: the expert never succeeded"
                if not r["derive_used"]
                else f"none: no cut into {args.max_waypoints} or fewer waypoints"
            )
            lines.append(f"| {r['task']} | {why} | | {ex} | | | | |")
            continue
        c = r["candidates"][r["chosen"]]
        n = c["plan"]["num_waypoints"]
        inside, total = c["contained"]
        rate = c["scripted"]["rate"]
        mark = " (existing)" if r["existing"] else ""
        weak = " **weak**" if r.get("weak") and not r["existing"] else ""
        if "handmade" in r:
            weak += f" (by hand: {100 * r['handmade']['rate']:.0f} %)"
        box_note = "" if c["scripted"]["in_box"] else " (a scripted waypoint outside)"
        tried = ", ".join(
            f"{x['plan']['num_waypoints']}: {100 * x['scripted']['rate']:.0f} % "
            f"({100 * x['plan']['fit_rms']:.1f} cm)"
            for x in r["candidates"]
        )
        lines.append(
            f"| {r['task']}{mark} | {n} ({_frames_text(c)}) | {_box_text(c['box'])}{box_note} | "
            f"{ex} | {inside}/{total} | {100 * rate:.0f} %{weak} | {_plan_text(c)} | {tried} |"
        )
    return "\n".join(lines) + "\n"


def _seeds(text: str) -> list[int]:
    if ".." in text:
        a, b = text.split("..")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",") if s.strip()]


def main(argv: list[str] | None = None) -> int:
    from waypoint_rl.robots.metaworld import TASKS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", help="comma-separated tasks (default: all 50)")
    p.add_argument("--expert-seeds", type=_seeds, default=_seeds("0..9"), help="e.g. 0..9")
    p.add_argument("--eval-seeds", type=_seeds, default=_seeds("100..109"), help="e.g. 100..109")
    p.add_argument("--threshold", type=float, default=0.8, help="scripted success to accept")
    p.add_argument("--max-waypoints", type=int, default=MAX_WAYPOINTS)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", required=True, help="writes OUT.md and OUT.json")
    args = p.parse_args(argv)
    tasks = list(TASKS) if not args.tasks else [t.strip() for t in args.tasks.split(",")]
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        p.error(f"--tasks: {unknown} are not Meta-World v3 tasks")
    if args.workers < 1:
        p.error("--workers: expected an integer >= 1")
    if not 0 < args.threshold <= 1:
        p.error("--threshold: expected a success rate in (0, 1]")
    t0 = time.perf_counter()
    if args.workers == 1:
        results = [study(t, args) for t in tasks]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(study, tasks, [args] * len(tasks)))
    wall = time.perf_counter() - t0
    versions = {n: version(n) for n in ("metaworld", "mujoco", "numpy")}
    versions["python"] = platform.python_version()
    command = " ".join(["benchmarks/presets.py", *(argv if argv is not None else sys.argv[1:])])
    from waypoint_rl.bench.runner import git_commit

    git = git_commit(Path(__file__).resolve().parent)
    at = f"commit {git['commit']}" + (" with uncommitted changes" if git.get("dirty") else "")
    header = (
        f"Made by `{command}` at {at} ({wall / 60:.1f} min, {args.workers} workers; versions "
        f"{json.dumps(versions)}). Expert key points from seeds {args.expert_seeds[0]}.."
        f"{args.expert_seeds[-1]}; the checks on seeds {args.eval_seeds[0]}.."
        f"{args.eval_seeds[-1]} (MT1 variations of make-seed 0). `box`: the half-extent of "
        "every anchored waypoint's box. `expert success`: on the check seeds. `expert key "
        "points in the boxes`: of the expert's own key points on the check seeds where it "
        "succeeded, cut as the preset's. `scripted success`: the median offsets executed "
        "through `WaypointEnv` with the preset (50 steps per waypoint); `by hand`, for a "
        "preset worked out before (existing, kept as it is: committed benchmarks use it): "
        "its hand-made scripted waypoints (`benchmarks/diagnose.py`). A preset is the fewest "
        f"waypoints reaching {100 * args.threshold:.0f} % scripted success (up to "
        f"{args.max_waypoints}); **weak**: none did, the best is chosen (where none "
        f"succeeded at all: the fewest that follow the expert's path within "
        f"{100 * FIT_RMS:.1f} cm). `tried`: each number of waypoints tried, its scripted "
        "success and its fit (the root mean squared distance of the expert's path from its "
        "segments)."
    )
    text = table(results, args, header)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out + ".md").write_text(text)

    def jsonable(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(type(o).__name__)

    Path(args.out + ".json").write_text(
        json.dumps(
            {
                "command": command,
                "versions": versions,
                "config": {k: v for k, v in vars(args).items()},
                "git": git,
                "wall_s": wall,
                "tasks": results,
            },
            indent=1,
            default=jsonable,
        )
    )
    print(text)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    raise SystemExit(main())
