"""The package as a user installs it: the wheel ``maturin build --release`` makes (abi3 for
CPython >= 3.11), installed non-editable into a fresh venv with the core dependencies only
(no torch, SB3, rliable, matplotlib, TensorBoard), runs ``waypoint-rl train`` on reach-v3;
``maturin sdist`` builds and ships what a build from it needs.

Slow-ish (a release build of the Rust core unless ``target/`` is warm, and pip installing
Meta-World, MuJoCo and scipy into the venv, pinned by constraints.txt from pip's index): it
runs in ``make test``. ``WAYPOINT_RL_SKIP_PACKAGING=1`` skips it where pip has no index.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.packaging

#: Importable in the full install, absent from the core one.
EXTRAS_ONLY = ("torch", "stable_baselines3", "rsl_rl", "rliable", "matplotlib", "tensorboard")


def _maturin() -> str:
    here = Path(sys.executable).parent / "maturin"
    found = str(here) if here.exists() else shutil.which("maturin")
    if found is None:
        pytest.fail("maturin is not installed (make test installs it into .venv)")
    return found


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, **kw)
    assert proc.returncode == 0, f"{cmd}:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheels")
    _run([_maturin(), "build", "--release", "--quiet", "--out", str(out)], cwd=ROOT)
    (path,) = out.glob("*.whl")
    return path


def test_the_wheel_is_abi3_for_cpython_311_and_up(wheel):
    # name-version-python-abi-platform.whl: one wheel for every CPython >= 3.11.
    python_tag, abi_tag = wheel.name.split("-")[2:4]
    assert (python_tag, abi_tag) == ("cp311", "abi3"), wheel.name
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        meta = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        tags = zf.read(next(n for n in names if n.endswith(".dist-info/WHEEL"))).decode()
    assert "Tag: cp311-abi3-" in tags
    assert "waypoint_rl/_core.abi3.so" in names and "waypoint_rl/py.typed" in names
    assert "Requires-Python: >=3.11" in meta
    core = [
        line.split(":", 1)[1].strip()
        for line in meta.splitlines()
        if line.startswith("Requires-Dist:") and "extra ==" not in line
    ]
    names_only = sorted(re.split(r"[<>=\[ ]", c, maxsplit=1)[0] for c in core)
    assert names_only == ["gymnasium", "metaworld", "mujoco", "numpy", "scipy", "tqdm"]
    for extra in ("sb3", "baselines", "bench", "robosuite", "ray", "video", "all"):
        assert f"Provides-Extra: {extra}" in meta, extra


def test_the_core_install_trains_on_reach_without_torch(wheel, tmp_path):
    if os.environ.get("WAYPOINT_RL_SKIP_PACKAGING") == "1":
        pytest.skip("WAYPOINT_RL_SKIP_PACKAGING=1")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    pip = [str(py), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    _run([*pip, "-c", str(ROOT / "constraints.txt"), str(wheel)])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["RAYON_NUM_THREADS"] = "2"
    work = tmp_path / "work"  # not the repository: the installed package, not the source
    work.mkdir()

    probe = (
        "import importlib.util, json, waypoint_rl\n"
        f"names = {EXTRAS_ONLY!r}\n"
        "print(json.dumps({m: importlib.util.find_spec(m) is not None for m in names}))\n"
        "print(waypoint_rl.__file__)\n"
    )
    found, location = _run([str(py), "-c", probe], cwd=work, env=env).stdout.splitlines()
    assert json.loads(found) == dict.fromkeys(EXTRAS_ONLY, False)
    assert location.strip().startswith(str(venv)), location  # the installed copy
    torch = subprocess.run([str(py), "-c", "import torch"], capture_output=True, text=True)
    assert torch.returncode != 0 and "No module named 'torch'" in torch.stderr

    train = [
        str(venv / "bin" / "waypoint-rl"),
        "train",
        "--env",
        "reach-v3",
        "--num-waypoints",
        "1",
        "--episodes",
        "8",
        "--eval-episodes",
        "3",
        "--no-progress",
        "--run-name",
        "r",
        "--set",
        "n_members=3",
        "--set",
        "hidden=[16,16]",
    ]
    proc = _run(train, cwd=work, env=env)
    run = work / "runs" / "r"
    assert f"run folder: {Path('runs') / 'r'}" in proc.stdout, proc.stdout
    assert "success rate" in proc.stdout and "over 3 seeded episodes" in proc.stdout
    assert (run / "metrics.csv").read_text().count("\n") == 1 + 8
    assert json.loads((run / "eval.json").read_text())["episodes"] == 3
    assert not (run / "learning_curve.png").exists()
    assert 'pip install "waypoint_rl[bench]"' in proc.stderr
    evaluated = _run(
        [str(venv / "bin" / "waypoint-rl"), "eval", "runs/r", "--episodes", "2"], cwd=work, env=env
    )
    assert "over 2 seeded episodes" in evaluated.stdout
    # A missing extra names itself: the library baselines need [baselines].
    sac = subprocess.run(
        [
            str(py),
            "-c",
            "from waypoint_rl.baselines import TaskSpec, make_agent\n"
            "make_agent('sac', TaskSpec('metaworld', 'reach-v3', num_waypoints=1), seed=0)",
        ],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
    )
    assert sac.returncode != 0 and 'pip install "waypoint_rl[baselines]"' in sac.stderr


def test_the_sdist_holds_the_sources_and_docs_and_a_wheel_builds_from_it(tmp_path):
    out = tmp_path / "sdist"
    _run([_maturin(), "sdist", "--out", str(out)], cwd=ROOT)
    (path,) = out.glob("*.tar.gz")
    with tarfile.open(path) as tf:
        names = {n.split("/", 1)[1] for n in tf.getnames() if "/" in n}
    for needed in (
        "Cargo.toml",
        "Cargo.lock",
        "pyproject.toml",
        "README.md",
        "rust/lib.rs",
        "waypoint_rl/__init__.py",
        "waypoint_rl/bench/suites.toml",
        "constraints.txt",
        "docs/README.md",
        "docs/method.md",
        "docs/authors-settings.md",
        "docs/library-quirks.md",
        "docs/departures.md",
        "docs/learner-development.md",
    ):
        assert needed in names, needed
    assert not any(n.endswith(".so") for n in names), "a compiled extension in the sdist"
    assert not any(n.startswith("benchmarks/results/") for n in names)
    # A wheel builds from it alone (the repository's target/ keeps the dependencies compiled).
    with tarfile.open(path) as tf:
        tf.extractall(tmp_path / "src", filter="data")
    (src,) = (tmp_path / "src").iterdir()
    env = {
        **os.environ,
        "CARGO_TARGET_DIR": os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target")),
    }
    wheels = tmp_path / "from-sdist"
    _run([_maturin(), "build", "--release", "--quiet", "--out", str(wheels)], cwd=src, env=env)
    (wheel,) = wheels.glob("*.whl")
    assert "-cp311-abi3-" in wheel.name
    with zipfile.ZipFile(wheel) as zf:
        assert "waypoint_rl/_core.abi3.so" in zf.namelist()
