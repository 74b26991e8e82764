"""Frame strips of benchmark runs: what the greedy plan of a waypoint agent does.

At the end of every ``ours`` / ``ours-paper`` run (agents with
:attr:`~waypoint_rl.baselines.base.BenchAgent.plans_waypoints`), the runner renders the
trained agent's greedy plan on the run's first evaluation episode (seed ``eval_seed``) as a
frame strip PNG — the start, each waypoint reached, the end, with the waypoint markers and
the episode's return and success (:func:`waypoint_rl.video.record_strip`) — and stores it
beside the results file: ``<results>-strips/<suite>_<task>_<agent>_seed<S>_<config_hash>.png``
(``results.jsonl`` → ``results-strips/``). The record's ``strip`` field gives its path
relative to the results file's folder, or the error that stopped it; ``waypoint-rl report``
shows one strip per task.

The strip is rendered in a child process (the agent saved to a temporary ``.zip``, the task's
waypoint env made again from its TaskSpec), so that a crash or a hang of the OpenGL driver
costs the strip, never the run: its record is written either way. Rendering is headless
(EGL or OSMesa, :func:`waypoint_rl.video.ensure_gl_backend`) and needs Pillow (the ``video``
extra); ``waypoint-rl bench --no-strips`` (``run_sweep(strips=False)``) renders none.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: Seconds a strip may take to render (a stuck OpenGL driver is stopped after it).
STRIP_TIMEOUT_S = 300.0
#: Width and height of each panel of a strip, in pixels.
STRIP_SIZE = 240


def strips_dir(results: str | os.PathLike) -> Path:
    """The folder of a results file's strips: ``runs.jsonl`` → ``runs-strips/`` beside it."""
    path = Path(results)
    return path.with_name(f"{path.stem}-strips")


def strip_name(record: Mapping[str, Any]) -> str:
    """The file name of a run's strip: ``<suite>_<task>_<agent>_seed<S>_<config_hash>.png``
    (the run's key; characters other than letters, digits, ``.``, ``-`` made ``-``)."""

    def slug(v: Any) -> str:
        return re.sub(r"[^A-Za-z0-9.-]+", "-", str(v)).strip("-") or "-"

    return (
        f"{slug(record['suite'])}_{slug(record['task'])}_{slug(record['agent'])}_"
        f"seed{int(record['seed'])}_{slug(record['config_hash'])}.png"
    )


def render_run_strip(
    agent: Any,
    task_fields: Mapping[str, Any],
    seed: int,
    eval_seed: int,
    timeout: float = STRIP_TIMEOUT_S,
) -> tuple[dict[str, Any], bytes | None]:
    """The strip of a trained benchmark agent (a BenchAgent that ``plans_waypoints``) on
    the episode seeded ``eval_seed`` of its task (``task_fields``: the TaskSpec's fields;
    ``seed``: the env's make-time seed, the run's), rendered in a child process.

    Returns ``(info, png)``: ``info`` is ``{"seed", "panels", "return", "success",
    "render_s"}`` and ``png`` the PNG's bytes, or, where it failed, ``{"error": {"type",
    "message"}, "render_s"}`` and None. Never raises (but for ``KeyboardInterrupt``)."""
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="waypoint-rl-strip-") as tmp:
            folder = Path(tmp)
            model = agent.save_model(folder / "agent.zip")
            job = {
                "agent": str(model),
                "task": dict(task_fields),
                "seed": int(seed),
                "eval_seed": int(eval_seed),
                "png": str(folder / "strip.png"),
                "info": str(folder / "info.json"),
            }
            (folder / "job.json").write_text(json.dumps(job))
            env = dict(os.environ)
            # The child imports this very package, wherever it comes from.
            here = str(Path(__file__).resolve().parents[2])
            env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH")) if p)
            try:
                proc = subprocess.run(
                    [sys.executable, "-m", "waypoint_rl.bench.strips", str(folder / "job.json")],
                    capture_output=True,
                    text=True,
                    timeout=timeout,
                    env=env,
                    stdin=subprocess.DEVNULL,
                )
            except subprocess.TimeoutExpired:
                raise TimeoutError(
                    f"rendering the strip took over {timeout:g} s (the OpenGL driver hung?)"
                ) from None
            if proc.returncode != 0:
                raise RuntimeError(_child_error(proc))
            info = json.loads(Path(job["info"]).read_text())
            png = Path(job["png"]).read_bytes()
    except Exception as e:
        error = {"type": type(e).__name__, "message": str(e)}
        return {"error": error, "render_s": time.perf_counter() - t0}, None
    return {**info, "render_s": time.perf_counter() - t0}, png


def _child_error(proc: subprocess.CompletedProcess[str]) -> str:
    """What the child that rendered a strip said before it failed (its last error line)."""
    lines = [ln for ln in (proc.stderr or "").splitlines() if ln.strip()]
    said = next((ln for ln in reversed(lines) if ln.startswith("strip: ")), None)
    if said is not None:
        return said[len("strip: ") :]
    code = proc.returncode
    how = f"was killed by signal {-code}" if code < 0 else f"exited with status {code}"
    tail = f": {lines[-1]}" if lines else ""
    return f"the process rendering the strip {how}{tail}"


def _render(job: Mapping[str, Any]) -> dict[str, Any]:
    """The child's work: load the agent, make the task's waypoint env, render the strip."""
    import numpy as np

    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl.baselines.ours import greedy_plan
    from waypoint_rl.baselines.tasks import make_waypoint_env
    from waypoint_rl.bench.suites import task_spec
    from waypoint_rl.video import ensure_gl_backend, record_strip

    ensure_gl_backend()  # before the suite's simulator picks a back end of its own
    spec = task_spec(job["task"])
    env = make_waypoint_env(spec, int(job["seed"]))
    try:
        agent = ThompsonEnsemble.load(job["agent"])

        def plan(context: Any) -> Any:
            return np.stack(greedy_plan(agent, env, context, spec.num_waypoints))

        out = record_strip(
            plan, env, job["png"], seed=int(job["eval_seed"]), width=STRIP_SIZE, height=STRIP_SIZE
        )
    finally:
        env.close()
    return {k: out[k] for k in ("seed", "panels", "return", "success")}


def main(argv: list[str] | None = None) -> int:
    """``python -m waypoint_rl.bench.strips JOB.json``: the child process of
    :func:`render_run_strip`. Writes the PNG and its info where the job says; on failure
    prints ``strip: <type>: <message>`` (and the traceback) on stderr and exits 1."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("strip: usage: python -m waypoint_rl.bench.strips JOB.json", file=sys.stderr)
        return 2
    try:
        job = json.loads(Path(args[0]).read_text())
        info = _render(job)
        Path(job["info"]).write_text(json.dumps(info))
    except Exception as e:
        traceback.print_exc()
        text = " ".join(str(e).split())
        print(f"strip: {type(e).__name__}: {text}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
