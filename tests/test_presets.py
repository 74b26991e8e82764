"""The Meta-World presets: one for each of the 50 tasks, the ten worked out by hand unchanged,
the forty others what ``benchmarks/presets.py`` chose (its committed table), and the scripted
waypoints of some of them solving their task through ``WaypointEnv``."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import waypoint_rl  # noqa: F401  (registers the ids)
from waypoint_rl.config import parse_anchors
from waypoint_rl.robots.metaworld import PRESETS, SUCCESS_BONUS, TASKS, WEAK_PRESETS, preset

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "benchmarks" / "results" / "presets.json"

#: The presets worked out by hand before the others (committed benchmarks use them): a copy,
#: so that a change to them fails here.
BY_HAND = {
    "reach-v3": {"num_waypoints": 1, "anchors": ("goal",)},
    "button-press-topdown-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    "push-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    "drawer-open-v3": {"num_waypoints": 3, "anchors": ("object", "object", "goal")},
    "pick-place-v3": {"num_waypoints": 2, "anchors": ("object", "goal"), "anchor_box": 0.1},
    "door-open-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    "drawer-close-v3": {"num_waypoints": 1, "anchors": ("goal",)},
    "peg-insert-side-v3": {"num_waypoints": 2, "anchors": ("object", "goal"), "anchor_box": 0.1},
    "window-open-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    "window-close-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
}


def table() -> dict:
    return {t["task"]: t for t in json.loads(TABLE.read_text())["tasks"]}


def chosen(entry: dict) -> dict:
    return entry["candidates"][entry["chosen"]]


def normal(p: dict) -> dict:
    """A preset with its frames and box in one form (the table writes lists)."""
    box = p.get("anchor_box", 0.2)
    return {
        "num_waypoints": p["num_waypoints"],
        "anchors": parse_anchors(list(p["anchors"])),
        "anchor_box": tuple(box) if isinstance(box, list | tuple) else box,
    }


def test_every_task_has_a_preset_and_those_worked_out_by_hand_are_unchanged():
    assert sorted(PRESETS) == sorted(TASKS)
    for task, p in BY_HAND.items():
        assert PRESETS[task] == p, task
    with pytest.raises(ValueError, match="task: expected a Meta-World v3 task"):
        preset("faucet-open")


@pytest.mark.parametrize("task", TASKS)
def test_every_preset_builds_its_env(task):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space maximum and minimum")
        env = gym.make(f"waypoint_rl/MetaWorld-{task}", **preset(task))
    p = PRESETS[task]
    assert env.get_wrapper_attr("success_bonus") == SUCCESS_BONUS
    assert env.get_wrapper_attr("num_waypoints") == p["num_waypoints"]
    assert len(env.get_wrapper_attr("anchors")) == p["num_waypoints"]
    box = np.broadcast_to(np.asarray(p.get("anchor_box", 0.2)), (3,))
    assert env.get_wrapper_attr("anchor_box").tolist() == box.tolist()
    _, info = env.reset(seed=0)
    assert info["context"].shape == (9,)
    env.close()


def test_the_presets_from_the_experts_are_the_committed_tables_choice():
    rows = table()
    assert sorted(rows) == sorted(TASKS)
    for task, row in rows.items():
        assert row["existing"] == (task in BY_HAND), task
        assert normal(chosen(row)["preset"]) == normal(PRESETS[task]), task
    weak = {t for t, r in rows.items() if r.get("weak") and not r["existing"]}
    assert weak == set(WEAK_PRESETS)
    for task in weak:
        n = sum(chosen(rows[task])["scripted"]["successes"])
        assert WEAK_PRESETS[task].startswith(f"its scripted waypoints solved {n} of 10"), task


def scripted_successes(task: str, seeds: range) -> list[bool]:
    """The table's scripted waypoints of ``task`` (median offsets in the preset's frames)
    executed through ``WaypointEnv`` with the preset; each must lie in its box."""
    plan = chosen(table()[task])["plan"]["waypoints"]
    env = gym.make(f"waypoint_rl/MetaWorld-{task}", **preset(task))
    to_action = env.get_wrapper_attr("to_action")
    anchors = env.get_wrapper_attr("robot").anchors
    out = []
    for seed in seeds:
        _, info = env.reset(seed=seed)
        ctx = info["context"]
        for j, w in enumerate(plan):
            i = anchors.get(w["frame"])
            at = np.zeros(3) if i is None else ctx[i : i + 3]
            a = to_action(np.r_[at + np.asarray(w["offset"]), w["grip"]], index=j)
            assert np.all(np.abs(a) <= 1 + 1e-9), f"{task}: waypoint {j} outside its box: {a}"
            _, _, term, trunc, info = env.step(a.astype(np.float32))
        assert term and not trunc
        out.append(bool(info["success"]))
    env.close()
    return out


@pytest.mark.parametrize(
    "task",
    [
        "faucet-open-v3",  # 3 waypoints around the faucet's handle, turning it
        "hammer-v3",  # grasp the hammer, carry it to the nail
        "coffee-push-v3",  # grasp the mug, carry it to the goal
    ],
)
def test_scripted_waypoints_of_presets_from_the_experts_solve_their_task(task):
    """Seeds the table checked (100..104) and five it did not (200..204)."""
    assert sum(scripted_successes(task, range(100, 105))) >= 4
    assert sum(scripted_successes(task, range(200, 205))) >= 4


def test_a_weak_preset_is_weak_in_a_real_run_too():
    """handle-pull-v3: the expert's hand circles in front of and under the handle while it
    rises; straight segments between its key points do not lift it (the table: 0 of 10)."""
    assert "handle-pull-v3" in WEAK_PRESETS
    assert sum(scripted_successes("handle-pull-v3", range(100, 103))) == 0
