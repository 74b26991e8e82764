"""The results file: one JSON object per line, one line per finished run (JSONL).

Writes are crash-safe: each record is one ``os.write`` of one complete line to a file opened
with ``O_APPEND``, then ``fsync``; a sweep holds an exclusive ``flock`` on the file so two
sweeps cannot run the same runs. A line torn by a crash mid-write is cut off before the next
sweep appends (:func:`repair_torn_tail`); readers skip it (:func:`read_records`).

A run is identified by its key ``(suite, task, agent, seed, episodes, config_hash)``; a sweep
skips every key that already has an ``"ok"`` record and runs the others, so runs that failed
(``"error"`` records) are retried.

A record (``schema`` 1; keys sorted in the file)::

    schema            1
    status            "ok" | "error"
    suite, task, agent, seed, episodes      the run's key, with config_hash
    config_hash       16 hex digits of SHA-256 over the canonical JSON of the requested
                      config: {task, overrides, episodes, eval_episodes, eval_seed}
    config            {"agent": the agent's resolved hyperparameters (its ``config``; null
                      if it was never made), "task": TaskSpec fields (``success`` only
                      where it is "final"), "overrides": --set values, "episodes",
                      "eval_episodes", "eval_seed"}
    eval_episodes, eval_seed                evaluation episode i is reset with eval_seed + i
    train             {"returns": [...], "successes": [...], "low_level_steps": [...] (one
                      entry per training episode), "episodes", "total_low_level_steps"}
    eval              {"success_rate", "mean_return", "successes": [...], "returns": [...],
                      "low_level_steps", "episodes", "seeds": [first, last],
                      "success_rule": "any" | "final", the rule the successes counted
                      (absent from records made before it was recorded: "any")} or null
    train_s, eval_s, wall_s                 seconds: training, evaluation, the whole run
    started_at, finished_at                 UTC, ISO 8601
    command           the sweep's command line
    git               {"commit": HEAD or null, "dirty": uncommitted changes or null,
                      "diff_sha256": SHA-256 of `git diff HEAD`, where dirty}
    backend           "process" | "ray" | "inline"
    versions          {"python", "numpy", "waypoint_rl", "torch", ...}: installed versions
    machine           {"cpu_count", "cpus_usable", "platform", "machine", "processor",
                      "python"}: no host name
    strip             a waypoint agent's frame strip (:mod:`waypoint_rl.bench.strips`):
                      {"path": the PNG, relative to the results file's folder
                      ("<results>-strips/<name>.png"), "seed": its evaluation episode's,
                      "panels", "return", "success", "render_s"}, or {"error": {"type",
                      "message"}, "render_s"} where it could not be rendered; null (or
                      absent, in records made before strips) where none was rendered
    error             null, or {"stage": "make_agent" | "train" | "evaluate" | "worker",
                      "type", "message", "traceback"}
    merged            only on a record copied by ``waypoint-rl bench merge``
                      (:func:`merge_results`): {"from": the source file, "command"}; every
                      other field is the run's own

Example:
    >>> from waypoint_rl.bench.results import read_records, done_keys
    >>> records = read_records("results.jsonl")  # doctest: +SKIP
    >>> done = done_keys(records)  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

#: Version of the record layout (``record["schema"]``).
SCHEMA_VERSION = 1
#: The fields that identify a run.
KEY_FIELDS = ("suite", "task", "agent", "seed", "episodes", "config_hash")
#: The first evaluation episode's seed; episode ``i`` uses ``EVAL_SEED + i``.
EVAL_SEED = 1_000_000

RunKey = tuple[str, str, str, int, int, str]


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays, tuples and paths turned into JSON types, and
    non-finite floats into None (strict JSON has no NaN)."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in value]
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    item = getattr(value, "item", None)  # numpy scalars
    tolist = getattr(value, "tolist", None)  # numpy arrays
    if callable(tolist) and getattr(value, "ndim", 0) > 0:
        return to_jsonable(tolist())
    if callable(item):
        with contextlib.suppress(TypeError, ValueError):
            return to_jsonable(item())
    return repr(value)


def canonical_json(value: Any) -> str:
    """Sorted-key, whitespace-free JSON: the same value always gives the same text."""
    return json.dumps(to_jsonable(value), sort_keys=True, separators=(",", ":"))


def config_hash(config: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of a run's requested config (canonical JSON)."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()[:16]


def run_key(record: Mapping[str, Any]) -> RunKey:
    """The identity of a run: ``(suite, task, agent, seed, episodes, config_hash)``."""
    return (
        str(record["suite"]),
        str(record["task"]),
        str(record["agent"]),
        int(record["seed"]),
        int(record["episodes"]),
        str(record["config_hash"]),
    )


def _is_record(line: bytes) -> bool:
    """Whether ``line`` is one whole JSON object (a record)."""
    try:
        return isinstance(json.loads(line), dict)
    except ValueError:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        return False


def repair_torn_tail(path: str | Path) -> int:
    """Cut a torn last line (no final newline: a write interrupted by a crash) off the file
    so that the next appended record starts on a line of its own. A last line that is a
    whole record and lacks only its newline (the crash came between the two) is kept and
    its newline written. Returns the number of bytes dropped (0 when the file is whole,
    absent, or only lacked the newline)."""
    p = Path(path)
    if not p.exists():
        return 0
    with p.open("rb+") as f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return 0
        # Scan back for the last newline in blocks: results files can be large.
        pos, keep = size, 0
        while pos > 0:
            start = max(0, pos - 65536)
            f.seek(start)
            block = f.read(pos - start)
            i = block.rfind(b"\n")
            if i >= 0:
                keep = start + i + 1
                break
            pos = start
        f.seek(keep)
        if _is_record(f.read(size - keep)):
            f.seek(size)
            f.write(b"\n")
            f.flush()
            os.fsync(f.fileno())
            return 0
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
        return size - keep


def iter_records(path: str | Path, *, warn: bool = True) -> Iterator[dict[str, Any]]:
    """The records of a results file in order. Blank lines are skipped; so are lines that are
    not JSON objects (a torn last line after a crash, or a damaged one), with a warning
    naming the file and line unless ``warn=False``."""
    p = Path(path)
    with p.open("rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    for n, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            record = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            record = None
        if not isinstance(record, dict):
            if warn:
                torn = n == len(lines)  # no newline after it
                what = "a torn last line (interrupted write)" if torn else "not a JSON object"
                warnings.warn(f"{p}:{n}: skipped, {what}", RuntimeWarning, stacklevel=2)
            continue
        yield record


def read_records(path: str | Path, *, warn: bool = True) -> list[dict[str, Any]]:
    """All records of a results file (none when it does not exist); see :func:`iter_records`."""
    p = Path(path)
    if not p.exists():
        return []
    return list(iter_records(p, warn=warn))


def done_keys(records: Iterable[Mapping[str, Any]]) -> set[RunKey]:
    """Keys of the runs that finished successfully (status ``"ok"``)."""
    out: set[RunKey] = set()
    for r in records:
        if r.get("status") == "ok":
            with contextlib.suppress(KeyError, TypeError, ValueError):
                out.add(run_key(r))
    return out


class ResultsWriter:
    """Appends records to a results file, one atomic line each, fsync'd; holds an exclusive
    lock on the file while open (another sweep on the same file fails at once).

    Example:
        >>> with ResultsWriter("results.jsonl") as w:  # doctest: +SKIP
        ...     w.append({"status": "ok", ...})
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            raise RuntimeError(
                f"--out: {self.path} is being written by another sweep (it holds the lock); "
                "wait for it or write to another file"
            ) from None

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one record as one line: a single ``write`` of the whole line, then fsync."""
        line = (canonical_json(record) + "\n").encode()
        written = os.write(self._fd, line)
        if written != len(line):  # pragma: no cover - regular files write whole buffers
            raise OSError(f"{self.path}: short write ({written} of {len(line)} bytes)")
        os.fsync(self._fd)

    def close(self) -> None:
        """Release the lock and close the file."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def merge_results(
    sources: Iterable[str | Path],
    out: str | Path,
    *,
    agents: Iterable[str] | None = None,
    tasks: Iterable[str] | None = None,
    command: str | None = None,
) -> tuple[int, int]:
    """Copy the finished (``"ok"``) runs of ``sources`` into ``out`` (created or appended
    to), optionally only those of ``agents`` / ``tasks``. Each record keeps its own
    provenance (command, git, versions, machine, timings) unchanged and gains ``merged``:
    ``{"from": the source file, "command": this merge's command line}``; a run's frame
    strip is copied into ``out``'s strips folder (:func:`_copy_strip`). A run whose key is
    already in ``out`` (or in an earlier source) is skipped, so merging twice copies nothing
    twice. Returns ``(copied, skipped)``."""
    out = Path(out)
    keep_agents = None if agents is None else set(agents)
    keep_tasks = None if tasks is None else set(tasks)
    copied = skipped = 0
    with ResultsWriter(out) as writer:
        repair_torn_tail(out)
        done = done_keys(read_records(out))
        for src in sources:
            src = Path(src)
            if not src.exists():
                raise FileNotFoundError(f"results: {src} does not exist")
            if src.resolve() == out.resolve():
                raise ValueError(f"results: {src} is the --out file itself")
            for r in iter_records(src):
                if r.get("status") != "ok":
                    continue
                if keep_agents is not None and r.get("agent") not in keep_agents:
                    continue
                if keep_tasks is not None and r.get("task") not in keep_tasks:
                    continue
                key = run_key(r)
                if key in done:
                    skipped += 1
                    continue
                r = {**r, "merged": {"from": os.fspath(src), "command": command}}
                r["strip"] = _copy_strip(r.get("strip"), src, out)
                writer.append(r)
                done.add(key)
                copied += 1
    return copied, skipped


def _copy_strip(strip: Any, src: Path, out: Path) -> Any:
    """A merged record's ``strip``: its PNG copied from ``src``'s strips folder into
    ``out``'s (the path made relative to ``out``'s folder), or, where the PNG is missing,
    the strip's error saying so. Strips without a path pass through."""
    if not isinstance(strip, dict) or not isinstance(strip.get("path"), str):
        return strip
    from waypoint_rl.bench.strips import strips_dir

    source = src.parent / strip["path"]
    folder = strips_dir(out)
    target = folder / source.name
    try:
        if source.resolve() != target.resolve():
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
    except OSError as e:
        rest = {k: v for k, v in strip.items() if k != "path"}
        return {**rest, "error": {"type": type(e).__name__, "message": f"merging the strip: {e}"}}
    return {**strip, "path": f"{folder.name}/{target.name}"}
