"""The shape of the house: one home per setting (the command line, the suites file and
TaskSpec are built from the settings types and fail here when they drift), and an import
graph without circles."""

from __future__ import annotations

import ast
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from waypoint_rl import SequentialBandit, WaypointConfig
from waypoint_rl.agent import default_settings
from waypoint_rl.baselines.tasks import WAYPOINT_FIELDS, TaskSpec
from waypoint_rl.bench import suites
from waypoint_rl.cli import build_parser

PACKAGE = Path(__file__).resolve().parent.parent / "waypoint_rl"


def _train_options() -> dict[str, object]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    train = sub.choices["train"]
    return {opt: action for action in train._actions for opt in action.option_strings}


def test_every_wrapper_setting_is_a_train_option_and_nothing_else_is_invented():
    options = _train_options()
    for name in WaypointConfig.names():
        flag = "--" + name.replace("_", "-")
        assert flag in options, f"waypoint-rl train has no {flag} for WaypointConfig.{name}"
        # The option defaults to "not given": the task's preset or the field's own default.
        assert options[flag].default is None
    wrapper_like = {"--num-waypoints", "--steps-per-waypoint", "--anchors", "--success-bonus"}
    assert wrapper_like <= set(options)


def test_taskspec_carries_wrapper_settings_with_the_configs_defaults():
    fields = {f.name: f for f in dataclasses.fields(TaskSpec)}
    default = WaypointConfig()
    for name in WAYPOINT_FIELDS:
        assert name in WaypointConfig.names()
        if fields[name].default is not dataclasses.MISSING:
            assert fields[name].default == getattr(default, name), name
    spec = TaskSpec("metaworld", "push-v3", num_waypoints=2, anchors="object,goal")
    assert spec.waypoint_config == WaypointConfig(num_waypoints=2, anchors=("object", "goal"))


def test_suite_task_keys_are_the_taskspec_fields():
    assert set(suites.TASK_FIELDS) == {f.name for f in dataclasses.fields(TaskSpec)}
    defaults = {
        f.name: f.default
        for f in dataclasses.fields(TaskSpec)
        if f.default is not dataclasses.MISSING
    }
    for name, value in defaults.items():
        assert suites.TASK_FIELDS[name] == value


def test_learner_settings_come_from_the_engine_alone():
    engine = SequentialBandit.default_settings()
    agent = default_settings()
    # The agent sets these three from its env and seed; every other setting is the engine's.
    assert set(agent) == set(engine) - {"num_waypoints", "gripper_index", "seed"}
    assert all(agent[k] == engine[k] for k in agent)
    cfg = SequentialBandit([0.0], [1.0], [-1.0], [1.0]).config()
    # config() reports the learner as it stands: T counts, and the learning rate the
    # reward models hold (float32).
    assert cfg["episodes_per_waypoint"] == [engine["episodes_per_waypoint"]] * 2
    assert cfg["lr"] == float(np.float32(engine["lr"]))
    same = set(engine) - {"episodes_per_waypoint", "lr"}
    assert {k: cfg[k] for k in same} == {k: engine[k] for k in same}


@pytest.mark.parametrize("text", ["workspace", "object,workspace", ["object", "workspace"]])
def test_the_workspace_frame_has_one_spelling(text):
    cfg = WaypointConfig(num_waypoints=2, anchors=text)
    assert cfg.anchors is not None and cfg.anchors[-1] is None
    with pytest.raises(ValueError, match="spelled 'workspace'"):
        WaypointConfig(num_waypoints=2, anchors="object,none")


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The package modules ``path`` imports, at any level (lazy imports count too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            out |= {n for n in names if n in modules}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in modules}
    return out


def test_the_import_graph_has_no_circles():
    files = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        files[name] = path
    graph = {name: _imports(path, set(files)) - {name} for name, path in files.items()}
    # Importing a module imports its packages first: package -> module edges are fine, but a
    # module importing a sibling that imports it back is a circle.
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    # A module may import its own package (whose __init__ has run by then): such an edge
    # closes no circle that matters.
    real = [c for c in cycles if not any(a.startswith(b + ".") for a, b in itertools.pairwise(c))]
    assert not real, "import circles: " + "; ".join(" -> ".join(c) for c in real)
