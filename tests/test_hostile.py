"""Hostile checkpoints and absurd settings (issue 17): every input gives a result or a
documented exception — never a dead interpreter, a hang, or an exception of another type.

Each input is loaded and then used (plan, observe, predict) in a child process under a
memory cap (``RLIMIT_AS``, 2 GiB) and a timeout; the parent asserts that every child exits
normally and reports, for every case, success or ``ValueError`` (``KeyboardInterrupt``-style
interruption by a per-case alarm counts as clean: a legal but slow learner stopped by a
signal). The random inputs are seeded; the issue's named cases are fixed regression cases.
``pytest tests/test_hostile.py`` runs it all (about a minute).
"""

from __future__ import annotations

import json
import os
import random
import resource
import signal
import struct
import subprocess
import sys
import textwrap
import time
import zipfile
import zlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import waypoint_rl  # noqa: F401
from waypoint_rl import ThompsonEnsemble
from waypoint_rl._core import Ensemble, SequentialBandit

MEMORY_CAP = 2 << 30
#: Inputs per child process (children are batched so the suite stays near a minute).
BATCH = 100
ROOT = Path(__file__).resolve().parent.parent


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


#: The child: reads a list of (kind, path) cases, runs each, prints one line per case.
CHILD = textwrap.dedent(
    """
    import json, signal, sys
    import numpy as np
    from waypoint_rl import ThompsonEnsemble
    from waypoint_rl._core import SequentialBandit

    class Slow(Exception):
        pass

    def alarm(*_):
        raise Slow()

    signal.signal(signal.SIGALRM, alarm)

    def use_bandit(b):
        c = np.full(b.context_dim, 0.1)
        for explore in (True, False):
            p = b.plan(c, explore=explore)
            b.predict_return(c, p)
            b.observe(c, p, 0.5)
        b.plan(c, seed=3)
        b.to_bytes()

    def run(kind, path):
        if kind == "state":
            b = SequentialBandit.from_bytes(open(path, "rb").read())
            use_bandit(b)
        else:
            agent = ThompsonEnsemble.load(path)
            c = np.full(agent.bandit.context_dim, 0.1)
            agent.predict(c, deterministic=True)
            agent.predict(c)
            use_bandit(agent.bandit)

    for kind, path in json.load(sys.stdin):
        signal.setitimer(signal.ITIMER_REAL, 5.0)
        try:
            run(kind, path)
            out = "ok"
        except ValueError:
            out = "ValueError"
        except Slow:
            out = "slow"
        except BaseException as e:
            out = "BAD " + type(e).__name__ + ": " + str(e)[:200]
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        print(path, out, flush=True)
    """
)


def run_children(cases: list[tuple[str, str]], timeout: float = 120) -> dict[str, int]:
    """Runs `cases` in batches of children; asserts every child exits 0 and every case is
    clean; returns the outcome counts."""
    counts: dict[str, int] = {}
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RAYON_NUM_THREADS": "2"}
    for i in range(0, len(cases), BATCH):
        batch = cases[i : i + BATCH]
        proc = subprocess.run(
            [sys.executable, "-c", CHILD],
            input=json.dumps(batch),
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=_cap_memory,
            env=env,
        )
        lines = proc.stdout.splitlines()
        last = lines[-1] if lines else "(none)"
        assert proc.returncode == 0, (
            f"child died with {proc.returncode} after {len(lines)} of {len(batch)} cases "
            f"(last: {last}); stderr: {proc.stderr[-2000:]}"
        )
        assert len(lines) == len(batch), proc.stdout[-2000:]
        for line in lines:
            path, out = line.split(" ", 1)
            assert not out.startswith("BAD"), f"{path}: {out}"
            counts[out] = counts.get(out, 0) + 1
    return counts


# ------------------------------------------------------------------ inputs


@pytest.fixture(scope="module")
def agent_zip(tmp_path_factory) -> Path:
    env = gym.make(
        "waypoint_rl/MetaWorldBandit-reach-v3", num_waypoints=2, steps_per_waypoint=10, grip_steps=2
    )
    agent = ThompsonEnsemble(
        env,
        seed=4,
        episodes_per_waypoint=[6, 6],
        random_episodes=2,
        thompson_episodes=6,
        noise_episodes=6,
        n_members=3,
        hidden=[16, 16],
        min_samples=2,
        train_steps=5,
    )
    agent.learn(total_episodes=8)
    return agent.save(tmp_path_factory.mktemp("agent") / "agent.zip")


def read_zip(path: Path) -> tuple[dict, bytes]:
    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("agent.json")), zf.read("bandit.bin")


def write_zip(path: Path, meta: dict | bytes | str, blob: bytes) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("agent.json", meta if isinstance(meta, bytes | str) else json.dumps(meta))
        zf.writestr("bandit.bin", blob)
    return path


def reframe(state: bytes, payload: bytes) -> bytes:
    """`payload` in `state`'s frame with the length and CRC fixed up (rust/bandit/state.rs:
    magic 8 bytes, version u32, payload length u64, CRC-32 u32, payload)."""
    return state[:12] + struct.pack("<QI", len(payload), zlib.crc32(payload)) + payload


NASTY_U64 = [0, 1, 2, 255, 1 << 24, 1 << 32, 10**10, 1 << 60, 2**64 - 1, 2**63 - 1]
NASTY_F32 = [float("nan"), float("inf"), 3e38, -1.0, 0.0]


def mutate_payload(p: bytearray, rng: random.Random) -> bytearray:
    for _ in range(rng.randint(1, 3)):
        n = len(p)
        if n < 8:
            break
        kind = rng.randrange(6)
        i = rng.randrange(n - 8)
        if kind == 0:
            p[i] ^= 1 << rng.randrange(8)
        elif kind == 1:
            p[i] = rng.randrange(256)
        elif kind == 2:
            p[i : i + 8] = struct.pack("<Q", rng.choice(NASTY_U64))
        elif kind == 3:
            p[i : i + 4] = struct.pack("<f", rng.choice(NASTY_F32))
        elif kind == 4:
            del p[rng.randrange(n) :]
        else:
            p[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
    return p


NASTY_JSON = [None, -5, 1.5, True, "x", [], {}, 10**30, [[[[]]]], float("nan"), 2**62]


def mutate_meta(meta: dict, rng: random.Random) -> dict | str:
    meta = json.loads(json.dumps(meta))
    kind = rng.randrange(4)
    if kind == 0:  # a top-level value replaced
        meta[rng.choice(sorted(meta))] = rng.choice(NASTY_JSON)
    elif kind == 1:  # a setting or a spec entry replaced
        part = rng.choice(["settings", "spec"])
        meta[part][rng.choice(sorted(meta[part]))] = rng.choice(NASTY_JSON)
    elif kind == 2:  # a key removed
        part = rng.choice([meta, meta["settings"], meta["spec"]])
        part.pop(rng.choice(sorted(part)))
    else:  # not a dict at all, or deeply nested
        return rng.choice(["[]", "null", "3", '"s"', "[" * 100_000 + "]" * 100_000])
    return meta


def test_fuzz_engine_states_and_agent_zips(agent_zip, tmp_path):
    """2000 engine states (random and structure-aware mutations of a real state, CRC fixed
    up) and 1000 agent zips (byte corruptions, JSON schema mutations, mutated engine bytes
    inside a valid zip): loaded and used under the memory cap."""
    rng = random.Random(1717)
    meta, blob = read_zip(agent_zip)
    payload = blob[24:]
    cases: list[tuple[str, str]] = []
    for i in range(2000):
        p = tmp_path / f"s{i}.bin"
        p.write_bytes(reframe(blob, bytes(mutate_payload(bytearray(payload), rng))))
        cases.append(("state", str(p)))
    raw = agent_zip.read_bytes()
    for i in range(1000):
        p = tmp_path / f"a{i}.zip"
        kind = i % 4
        if kind == 0:  # raw corruption of the zip file
            b = bytearray(raw)
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            p.write_bytes(bytes(b))
        elif kind == 1:
            write_zip(p, mutate_meta(meta, rng), blob)
        elif kind == 2:
            write_zip(p, meta, reframe(blob, bytes(mutate_payload(bytearray(payload), rng))))
        else:
            p.write_bytes(raw[: rng.randrange(len(raw))])
        cases.append(("agent", str(p)))
    t = time.perf_counter()
    counts = run_children(cases)
    print(f"\n{len(cases)} hostile inputs in {time.perf_counter() - t:.1f} s: {counts}")
    assert sum(counts.values()) == len(cases)
    # The mutations reach the use paths, not only the loader.
    assert counts.get("ok", 0) > 20


# ------------------------------------------------------------------ the named cases


def config_offsets(cfg: dict) -> dict[str, int]:
    """Where each size of the stored configuration sits in the payload: bincode 1 writes
    the fields of `BanditConfig` in order (rust/bandit/config.rs), sequences as a u64
    length then the entries, integers as u64, the ensemble's floats as f32."""
    c, d = len(cfg["context_low"]), len(cfg["waypoint_low"])
    t, h = len(cfg["episodes_per_waypoint"]), len(cfg["hidden"])
    at = 4 * 8 + 8 * (2 * c + 2 * d)
    out = {"num_waypoints": at}
    at += 8 + 8 + 8 * t + 3 * 8  # num_waypoints, episodes (len + t), the three phases
    out["n_members"] = at
    out["hidden"] = at + 16  # after n_members and the list's length
    at += 8 + 8 + 8 * h + 4 + 8 + 5 * 4  # n_members, hidden, lr, batch_size, 5 f32
    out["train_steps"] = at
    out["n_starts"] = at + 16  # after train_steps and min_samples
    out["random_starts"] = at + 24
    return out


def test_named_hostile_files_are_value_errors(agent_zip, tmp_path):
    meta, blob = read_zip(agent_zip)
    cfg = SequentialBandit.from_bytes(blob).config()
    payload = blob[24:]
    offsets = config_offsets(cfg)
    # The offsets are right: each holds the stored value.
    for name, want in [
        ("n_starts", cfg["n_starts"]),
        ("random_starts", cfg["random_starts"]),
        ("train_steps", cfg["train_steps"]),
        ("n_members", cfg["n_members"]),
        ("hidden", cfg["hidden"][0]),
        ("num_waypoints", cfg["num_waypoints"]),
    ]:
        assert struct.unpack_from("<Q", payload, offsets[name]) == (want,), name

    def with_u64(name: str, new: int) -> bytes:
        p = bytearray(payload)
        p[offsets[name] : offsets[name] + 8] = struct.pack("<Q", new)
        return reframe(blob, bytes(p))

    cases = {
        "n_starts": with_u64("n_starts", 10**10),
        "hidden": with_u64("hidden", 2**60),
        "train_steps": with_u64("train_steps", 2**62),
        "random_starts": with_u64("random_starts", 2**24),
        "n_members": with_u64("n_members", 10**7),
    }
    zips = []
    for name, data in cases.items():
        path = tmp_path / f"{name}.zip"
        write_zip(path, meta, data)
        with pytest.raises(ValueError, match=name):
            SequentialBandit.from_bytes(data)
        zips.append(("agent", str(path)))
    # agent.json problems of the issue: wrong types, a mismatched pair, a bomb.
    for name, edit in {
        "seed_negative": lambda m: m.update(seed=-5),
        "seed_float": lambda m: m.update(seed=1.5),
        "seed_bool": lambda m: m.update(seed=True),
        "spec_null": lambda m: m.update(spec=None),
        "version_bool": lambda m: m.update(format_version=True),
        "missing_settings": lambda m: m.pop("settings"),
        "mismatched": lambda m: m["spec"].update(context_low=[0.0], context_high=[1.0]),
        "waypoint_dim": lambda m: m["spec"].update(waypoint_dim=7),
    }.items():
        m = json.loads(json.dumps(meta))
        edit(m)
        path = write_zip(tmp_path / f"{name}.zip", m, blob)
        with pytest.raises(ValueError, match=str(path.name)):
            ThompsonEnsemble.load(path)
        zips.append(("agent", str(path)))
    for name, text in {"list": "[]", "null": "null", "deep": "[" * 100_000 + "]" * 100_000}.items():
        path = write_zip(tmp_path / f"json_{name}.zip", text, blob)
        with pytest.raises(ValueError):
            ThompsonEnsemble.load(path)
        zips.append(("agent", str(path)))
    # A member marked encrypted (bit 0 of its central-directory flags): zipfile itself
    # would raise a RuntimeError asking for a password.
    raw = bytearray(write_zip(tmp_path / "encrypted.zip", meta, blob).read_bytes())
    at = raw.index(b"PK\x01\x02")  # agent.json's central-directory entry, the first
    raw[at + 8] |= 0x1
    encrypted = tmp_path / "encrypted.zip"
    encrypted.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"agent\.json is marked encrypted"):
        ThompsonEnsemble.load(encrypted)
    zips.append(("agent", str(encrypted)))
    bomb = write_zip(tmp_path / "bomb.zip", b" " * (64 << 20), blob)
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(ValueError, match="limit"):
        ThompsonEnsemble.load(bomb)
    zips.append(("agent", str(bomb)))
    counts = run_children(zips)
    assert counts == {"ValueError": len(zips)}, counts


def test_single_byte_zip_corruptions_raise_only_value_error(agent_zip, tmp_path):
    raw = agent_zip.read_bytes()
    rng = random.Random(5)
    for i in range(150):
        b = bytearray(raw)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        path = tmp_path / f"c{i}.zip"
        path.write_bytes(bytes(b))
        try:
            ThompsonEnsemble.load(path)
        except ValueError as e:
            assert path.name in str(e)


NAMED_SETTINGS = {
    "Ensemble(4, hidden=[10**6]*3)": "E.Ensemble(4, hidden=[10**6] * 3)",
    "Ensemble(10**12)": "E.Ensemble(10**12)",
    "Ensemble(2, hidden=[2**62])": "E.Ensemble(2, hidden=[2**62])",
    "SequentialBandit(hidden=[10**6]*3)": "E.SequentialBandit(lo, hi, lo, hi, hidden=[10**6] * 3)",
    "SequentialBandit(hidden=[2**62])": "E.SequentialBandit(lo, hi, lo, hi, hidden=[2**62])",
    "n_members=10**7": "E.SequentialBandit(lo, hi, lo, hi, n_members=10**7)",
    "num_waypoints=10**9": "E.SequentialBandit(lo, hi, lo, hi, num_waypoints=10**9)",
    "n_starts=10**10": "E.SequentialBandit(lo, hi, lo, hi, n_starts=10**10)",
    "train_steps=2**62": "E.SequentialBandit(lo, hi, lo, hi, train_steps=2**62)",
    "random_starts=2**24": "E.SequentialBandit(lo, hi, lo, hi, random_starts=2**24)",
    "context of 1e8 entries": "E.SequentialBandit(np.zeros(10**8), np.ones(10**8), lo, hi)",
    "Ensemble.train(steps=2**62)": "E.Ensemble(2).train([[0, 0]], [1.0], steps=2**62)",
    "read_obs_part(stop=2**62)": "E.read_obs_part(np.zeros(3), 0, 2**62)",
}


@pytest.mark.parametrize("name", sorted(NAMED_SETTINGS))
def test_named_absurd_settings_are_quick_value_errors(name):
    code = (
        "import numpy as np, time, waypoint_rl._core as E\n"
        "lo, hi = [-1.0] * 3, [1.0] * 3\n"
        "t = time.perf_counter()\n"
        "try:\n"
        f"    {NAMED_SETTINGS[name]}\n"
        "    print('no error')\n"
        "except ValueError as e:\n"
        "    print('ValueError', round(time.perf_counter() - t, 3), e)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=_cap_memory,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("ValueError"), proc.stdout + proc.stderr[-2000:]


def test_add_samples_and_observe_refuse_what_does_not_fit_float32_and_change_nothing():
    b = SequentialBandit([-1.0], [1.0], [-1.0, -1.0], [1.0, 1.0], num_waypoints=1, min_samples=1)
    before = b.to_bytes()
    with pytest.raises(
        ValueError, match=r"^returns: return 1000.* overflows float32 \(at index 1\)"
    ):
        b.add_samples([[0.0], [0.1]], [[[0.0, 0.0]], [[0.1, 0.1]]], [1.0, 1e39])
    with pytest.raises(ValueError, match="ret"):
        b.observe([0.0], [[0.0, 0.0]], 1e39)
    with pytest.raises(ValueError, match="context"):
        b.observe([0.0, 1.0], [[0.0, 0.0]], 1.0)
    assert b.to_bytes() == before
    assert b.dataset_size() == 0 and b.total_episodes == 0
    b.observe([0.0], [[0.0, 0.0]], 1.0)
    b.observe([0.1], [[0.1, 0.0]], 2.0)
    assert b.dataset_size() == 2 and b.total_episodes == 2


def test_ensemble_training_that_would_overflow_float32_is_refused_and_changes_nothing():
    """y = 3e38 is finite in float32, but its square is not: the loss was NaN, silently."""
    e = Ensemble(1, seed=0)
    x = np.array([[0.1], [0.5], [-0.3]])
    e.train(x, np.array([0.0, 1.0, 2.0]), steps=3)
    before = e.predict_members(x).tobytes(), e.train_steps
    with pytest.raises(ValueError, match=r"^y: expected values of magnitude at most 1e15"):
        e.train(x, np.array([3e38, 0.0, 1.0]), steps=5)
    with pytest.raises(ValueError, match=r"^x: expected values of magnitude"):
        e.train(np.array([[1e20], [0.0], [1.0]]), np.zeros(3), steps=5)
    fast = Ensemble(1, seed=0, lr=1e30)
    fast_before = fast.predict_members(x).tobytes()
    with pytest.raises(ValueError, match="training diverged"):
        fast.train(x, np.array([1e14, -1e14, 1e14]), steps=20)
    assert fast.predict_members(x).tobytes() == fast_before and fast.train_steps == 0
    assert (e.predict_members(x).tobytes(), e.train_steps) == before
    assert np.isfinite(e.train(x, np.array([1e12, -1e12, 5e11]), steps=20))


def _reach(**kwargs):
    return gym.make("waypoint_rl/MetaWorld-reach-v3", **kwargs)


SMALL_CASES = {
    # name: (call, exception, message start)
    "complex context": (
        lambda: SequentialBandit([-1.0], [1.0], [-1.0], [1.0]).plan(np.array([0.1 + 2j])),
        TypeError,
        "context: expected real numbers",
    ),
    "complex list as x": (
        lambda: Ensemble(1).predict([[1 + 1j]]),
        TypeError,
        "x: expected real numbers",
    ),
    "strings as returns": (
        lambda: SequentialBandit([-1.0], [1.0], [-1.0], [1.0]).add_samples(
            [[0.0]], [[[0.0], [0.0]]], ["1"]
        ),
        TypeError,
        "returns: expected real numbers",
    ),
    "ragged context": (
        lambda: SequentialBandit([-1.0], [1.0], [-1.0], [1.0]).plan([[0.1], [0.1, 0.2]]),
        TypeError,
        "context: expected an array of real numbers",
    ),
    "num_waypoints=True": (
        lambda: SequentialBandit([-1.0], [1.0], [-1.0], [1.0], num_waypoints=True),
        TypeError,
        "num_waypoints: expected a number, got True",
    ),
    "hidden=[True]": (
        lambda: Ensemble(2, hidden=[True]),
        TypeError,
        "hidden: expected numbers, got [True]",
    ),
    "make(num_waypoints=True)": (
        lambda: _reach(num_waypoints=True),
        ValueError,
        "num_waypoints: expected an integer >= 1, got True",
    ),
    "reset(options='str')": (
        lambda: _reach().reset(options="str"),
        TypeError,
        "options: expected None or a dict, got str",
    ),
    "reset(seed=1.5)": (
        lambda: _reach().reset(seed=1.5),
        ValueError,
        "seed: expected None or an integer >= 0, got 1.5",
    ),
    "reset(seed=True)": (
        lambda: gym.make("waypoint_rl/MetaWorldBandit-reach-v3").reset(seed=True),
        ValueError,
        "seed: expected None or an integer >= 0, got True",
    ),
    "bandit reset(options={'num_waypoints': True})": (
        lambda: gym.make("waypoint_rl/MetaWorldBandit-reach-v3").reset(
            options={"num_waypoints": True}
        ),
        ValueError,
        "options['num_waypoints']: expected an integer",
    ),
    "render_mode='bogus'": (
        lambda: _reach(render_mode="bogus"),
        ValueError,
        "render_mode: expected one of ['human', 'rgb_array', 'depth_array'] or None",
    ),
    "complex action": (
        lambda: (lambda e: (e.reset(seed=0), e.step(np.zeros(4, dtype=complex))))(_reach()),
        TypeError,
        "action: expected real numbers",
    ),
    "complex observation to predict": (
        lambda: ThompsonEnsemble(_reach(), seed=0).predict(np.zeros(39, dtype=complex)),
        TypeError,
        "observation: expected real numbers",
    ),
    "ThompsonEnsemble(seed=True)": (
        lambda: ThompsonEnsemble(_reach(), seed=True),
        ValueError,
        "seed: expected a non-negative integer or None, got True",
    ),
}


@pytest.mark.parametrize("name", sorted(SMALL_CASES))
def test_smaller_hostile_inputs_are_refused_by_name(name):
    """Each was accepted (its imaginary part or its truth silently dropped, a string of
    options ignored) or failed deep inside with a message that did not name it."""
    call, exc, start = SMALL_CASES[name]
    with pytest.raises(exc) as info:
        call()
    assert str(info.value).startswith(start), str(info.value)


def test_what_the_stricter_checks_still_accept():
    b = SequentialBandit([-1.0], [1.0], [-1.0, -1.0], [1.0, 1.0])
    for context in ([True], [1], np.array([0.5], dtype=np.float32), np.asfortranarray([0.5])):
        assert b.plan(context).shape == (2, 2)  # the first waypoint is learned, the tail runs
    env = _reach(render_mode="rgb_array")
    env.reset(seed=np.int64(3))
    env.reset(seed=0, options={})
    assert SequentialBandit([-1.0], [1.0], [-1.0], [1.0], normalize_returns=False)


# ------------------------------------------------------------------ Ctrl-C

INTERRUPT_CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import waypoint_rl._core as E
    what = sys.argv[1]
    if what == "observe":
        b = E.SequentialBandit(
            [-1.0] * 4, [1.0] * 4, [-1.0] * 3, [1.0] * 3,
            num_waypoints=1, min_samples=1, train_steps=1_000_000, n_members=8,
            hidden=[256, 256], batch_size=256, reset_prob=0.0,
        )
        for i in range(300):
            b.add_samples([[0.1 * (i % 7)] * 4], [[[0.1, 0.2, 0.3]]], [float(i % 5)])
        before = b.to_bytes()
        call = lambda: b.observe([0.0] * 4, [[0.0, 0.0, 0.0]], 1.0)
        state = b.to_bytes
    else:
        e = E.Ensemble(6, n_members=8, hidden=[256, 256], batch_size=256)
        x = np.random.default_rng(0).uniform(-1, 1, (500, 6))
        y = x.sum(axis=1)
        e.train(x, y, steps=3)
        before = e.predict_members(x).tobytes() + bytes(str(e.train_steps), "ascii")
        call = lambda: e.train(x, y, steps=1_000_000)
        state = lambda: e.predict_members(x).tobytes() + bytes(str(e.train_steps), "ascii")
    print("ready", flush=True)
    t = time.perf_counter()
    try:
        call()
        print("finished")
    except KeyboardInterrupt:
        print("interrupted", round(time.perf_counter() - t, 3))
    assert state() == before, "the learner changed"
    if what == "observe":
        b.plan([0.0] * 4)
        print("usable", b.total_episodes)
    else:
        e.train(x, y, steps=2)
        print("usable", e.train_steps)
    """
)


@pytest.mark.parametrize("what", ["observe", "train"])
def test_ctrl_c_interrupts_long_training_and_leaves_the_learner_as_it_was(what):
    proc = subprocess.Popen(
        [sys.executable, "-c", INTERRUPT_CHILD, what],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        sent = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        took = time.perf_counter() - sent
    finally:
        proc.kill()
    assert proc.returncode == 0, err[-2000:]
    lines = out.split("\n")
    assert lines[0].startswith("interrupted"), out + err
    assert lines[1].startswith("usable"), out + err
    # KeyboardInterrupt within ~3 s of the signal (the child also restores and plans).
    assert took < 3.0, took
