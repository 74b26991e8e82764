"""The Python face of the Rust engine: numpy in and out, errors that name the argument."""

import os
import pickle
import subprocess
import sys
import threading

import numpy as np
import pytest

from waypoint_rl import STATE_FORMAT_VERSION, Ensemble, SequentialBandit
from waypoint_rl._core import read_obs_part


def small_bandit(**overrides) -> SequentialBandit:
    kwargs = dict(
        num_waypoints=2,
        episodes_per_waypoint=[20, 20],
        random_episodes=5,
        thompson_episodes=30,
        noise_episodes=30,
        n_members=3,
        hidden=[16, 16],
        min_samples=4,
        train_steps=10,
        seed=1,
    )
    kwargs.update(overrides)
    return SequentialBandit(
        [0.0, -1.0], [1.0, 1.0], [-0.5, -0.5, 0.0, -1.0], [0.5, 0.5, 0.3, 1.0], **kwargs
    )


def segments(context: np.ndarray, trajectory: np.ndarray) -> list[float]:
    """The return of each executed waypoint, in order (the default method learns a waypoint
    before the last on its own prefix, so it is told each waypoint's share)."""
    target = np.array([context[0] - 0.5, 0.2 * context[1], 0.1, 1.0])
    return [float(-np.sum((w - target) ** 2)) for w in trajectory]


def reward(context: np.ndarray, trajectory: np.ndarray) -> float:
    return float(sum(segments(context, trajectory)))


def run(bandit: SequentialBandit, episodes: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    plans = []
    for _ in range(episodes):
        context = np.array([rng.uniform(0, 1), rng.uniform(-1, 1)])
        trajectory = bandit.plan(context)
        bandit.observe(context, trajectory, segments(context, trajectory))
        plans.append(trajectory)
    return plans


def test_plan_returns_float64_waypoints_inside_the_box_one_per_learned_waypoint():
    # `execute_tail` executes the waypoints not learned yet too, at the centre of the box
    # with the gripper held a plan has one row per started waypoint.
    # (on in the default method); without it a plan has one row per started waypoint.
    tail = small_bandit(gripper_index=3).plan(np.array([0.5, 0.0]))
    assert tail.shape == (2, 4) and tail[1].tolist() == [0.0, 0.0, 0.15, tail[0, 3]]
    off = small_bandit(execute_tail=False).plan(np.array([0.5, 0.0]))
    assert off.dtype == np.float64 and off.shape == (1, 4)
    bandit = small_bandit()
    plans = run(bandit, 25, seed=0)
    assert bandit.current_waypoint == 1 and bandit.episode_in_waypoint == 5
    assert plans[-1].shape == (2, 4)
    low, high = np.array([-0.5, -0.5, 0.0, -1.0]), np.array([0.5, 0.5, 0.3, 1.0])
    for p in plans:
        assert np.all(p >= low) and np.all(p <= high)


def test_lists_and_integer_arrays_are_accepted_as_array_likes():
    bandit = small_bandit()
    trajectory = bandit.plan([1, 0])
    bandit.observe([1, 0], trajectory.tolist(), [1, 0])
    assert bandit.total_episodes == 1


def test_learner_finishes_every_waypoint_and_then_plans_greedily():
    bandit = small_bandit()
    run(bandit, 40, seed=1)
    assert bandit.done and bandit.current_waypoint == 2
    assert bandit.next_phase == "done"
    a = bandit.plan([0.5, 0.5], explore=False)
    b = bandit.plan([0.5, 0.5])
    assert a.shape == b.shape == (2, 4)
    assert bandit.last_phase == "done"


def test_same_seed_same_plans_different_seed_different_plans():
    a = run(small_bandit(seed=4), 30, seed=3)
    b = run(small_bandit(seed=4), 30, seed=3)
    c = run(small_bandit(seed=5), 30, seed=3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_bytes_round_trip_continues_exactly_as_never_stopping():
    straight = small_bandit()
    expected = run(straight, 30, seed=7)
    first = small_bandit()
    rng = np.random.default_rng(7)
    got = []
    for i in range(30):
        if i == 22:
            first = SequentialBandit.from_bytes(first.to_bytes())
        context = np.array([rng.uniform(0, 1), rng.uniform(-1, 1)])
        trajectory = first.plan(context)
        first.observe(context, trajectory, segments(context, trajectory))
        got.append(trajectory)
    assert all(np.array_equal(x, y) for x, y in zip(expected, got, strict=True))
    assert first.to_bytes() == straight.to_bytes()


def test_greedy_plan_is_deterministic_and_does_not_disturb_learning():
    a, b = small_bandit(), small_bandit()
    run(a, 25, seed=6)
    run(b, 25, seed=6)
    first = a.plan([0.3, -0.2], explore=False)
    np.testing.assert_array_equal(first, a.plan([0.3, -0.2], explore=False))
    assert a.to_bytes() == b.to_bytes()


def test_pickle_uses_the_byte_format():
    bandit = small_bandit()
    run(bandit, 8, seed=2)
    clone = pickle.loads(pickle.dumps(bandit))
    assert clone.to_bytes() == bandit.to_bytes()
    assert clone.config() == bandit.config()


def test_foreign_truncated_and_corrupted_bytes_raise_value_error():
    data = small_bandit().to_bytes()
    assert data[:8] == b"WPRLBNDT" and int.from_bytes(data[8:12], "little") == STATE_FORMAT_VERSION
    with pytest.raises(ValueError, match="magic"):
        SequentialBandit.from_bytes(b"\x80\x04\x95 a pickle, not a bandit state at all")
    with pytest.raises(ValueError, match="truncated"):
        SequentialBandit.from_bytes(data[:-10])
    corrupt = bytearray(data)
    corrupt[len(corrupt) // 2] ^= 0xFF
    with pytest.raises(ValueError, match="checksum"):
        SequentialBandit.from_bytes(bytes(corrupt))
    with pytest.raises(TypeError):
        SequentialBandit.from_bytes("not bytes")


@pytest.mark.parametrize(
    ("call", "exc", "name"),
    [
        (lambda b: b.plan([0.5]), ValueError, "context"),
        (lambda b: b.plan([[0.5, 0.1]]), ValueError, "context"),
        (lambda b: b.plan([0.5, np.nan]), ValueError, "context"),
        (lambda b: b.plan(["a", "b"]), (TypeError, ValueError), "context"),
        (lambda b: b.observe([0.5, 0.1], np.zeros((1, 3)), 1.0), ValueError, "trajectory"),
        (lambda b: b.observe([0.5, 0.1], np.zeros(4), 1.0), ValueError, "trajectory"),
        (lambda b: b.observe([0.5, 0.1], np.full((1, 4), np.inf), 1.0), ValueError, "trajectory"),
        (lambda b: b.observe([0.5, 0.1], np.zeros((1, 4)), float("nan")), ValueError, "ret"),
        (lambda b: b.observe([0.5, 0.1], np.zeros((1, 4)), "x"), TypeError, "ret"),
        (
            lambda b: b.add_samples(np.zeros((3, 2)), np.zeros((2, 1, 4)), np.zeros(3)),
            ValueError,
            "trajectories",
        ),
        (
            lambda b: b.add_samples(np.zeros((3, 5)), np.zeros((3, 1, 4)), np.zeros(3)),
            ValueError,
            "contexts",
        ),
        (
            lambda b: b.predict_return([0.5, 0.1], np.zeros((1, 4)), waypoint=5),
            ValueError,
            "waypoint",
        ),
        (lambda b: b.dataset_size(-1), ValueError, "waypoint"),
    ],
)
def test_bad_inputs_raise_errors_that_name_the_argument(call, exc, name):
    bandit = small_bandit()
    with pytest.raises(exc, match=name):
        call(bandit)
    assert bandit.total_episodes == 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"num_waypoints": 0}, "num_waypoints"),
        ({"episodes_per_waypoint": [10]}, "episodes_per_waypoint"),
        ({"episodes_per_waypoint": [10, 0]}, "episodes_per_waypoint"),
        ({"episodes_per_waypoint": "many"}, "episodes_per_waypoint"),
        ({"n_members": 0}, "n_members"),
        ({"hidden": [0]}, "hidden"),
        ({"hidden": []}, "hidden"),
        ({"lr": -1.0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"batch_size": 0}, "batch_size"),
        ({"n_starts": 0}, "n_starts"),
        ({"noise_prob": 2.0}, "noise_prob"),
        ({"reset_prob": -0.1}, "reset_prob"),
        ({"start_sigma": float("inf")}, "start_sigma"),
        ({"gripper_index": 4}, "gripper_index"),
        ({"gripper_index": -1}, "gripper_index"),
        ({"random_episodes": 50, "thompson_episodes": 10}, "thompson_episodes"),
        ({"return_scale": 0.0}, "return_scale"),
        ({"seed": -3}, "seed"),
        ({"train_steps": -1}, "train_steps"),
    ],
)
def test_bad_settings_raise_value_error_naming_the_setting(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=name):
        small_bandit(**kwargs)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (([0.0], [1.0, 2.0], [-1.0], [1.0]), "context_high"),
        (([0.0], [1.0], [-1.0, 0.0], [1.0]), "waypoint_high"),
        (([0.0], [1.0], [1.0], [-1.0]), "waypoint_high"),
        (([0.0], [1.0], [], []), "waypoint_low"),
        (([2.0], [1.0], [-1.0], [1.0]), "context_high"),
        (([np.nan], [1.0], [-1.0], [1.0]), "context_low"),
        (([[0.0]], [[1.0]], [-1.0], [1.0]), "context_low"),
    ],
)
def test_bad_bounds_raise_value_error_naming_the_bound(args, name):
    with pytest.raises(ValueError, match=name):
        SequentialBandit(*args)


def test_context_free_bandit_is_supported():
    bandit = SequentialBandit([], [], [-1.0], [1.0], num_waypoints=1, n_members=2, hidden=[8])
    trajectory = bandit.plan(np.zeros(0))
    bandit.observe(np.zeros(0), trajectory, 1.0)
    assert trajectory.shape == (1, 1)


def test_config_reports_the_authors_defaults_under_the_paper_method():
    cfg = SequentialBandit([0.0], [1.0], [-1.0] * 4, [1.0] * 4, method="paper").config()
    assert cfg["n_members"] == 10 and cfg["hidden"] == [128, 128]
    assert cfg["episodes_per_waypoint"] == [200, 200] and cfg["num_waypoints"] == 2
    phases = (cfg["random_episodes"], cfg["thompson_episodes"], cfg["noise_episodes"])
    assert phases == (75, 100, 175)
    assert cfg["train_steps"] == 100 and cfg["batch_size"] == 30 and cfg["n_starts"] == 5
    assert cfg["reset_prob"] == 0.05 and abs(cfg["lr"] - 1e-3) < 1e-9
    assert cfg["prior_scale"] == 0.0


def test_the_default_method_differs_from_the_paper_in_schedule_priors_plans_tail_and_flips():
    paper = SequentialBandit.default_settings("paper")
    ours = SequentialBandit.default_settings()
    assert SequentialBandit.methods() == ["default", "paper"]
    changed = {k: ours[k] for k in ours if ours[k] != paper[k]}
    assert changed == {
        "random_episodes": 30,
        "thompson_episodes": 180,
        "noise_episodes": 180,
        "prior_scale": 3.0,
        "joint_plan": True,
        "execute_tail": True,
        "carry_tail_episodes": True,
        "learn_on_prefix": True,
        "whole_return_after": 0.5,
        "carried_skips_random": True,
        "thompson_gripper_flip_prob": 0.2,
        "thompson_gripper_flip_myopic": True,
        "thompson_gripper_flip_until_worse": True,
    }
    bounds = ([0.0], [1.0], [-1.0] * 4, [1.0] * 4)
    assert SequentialBandit(*bounds).config()["prior_scale"] == 3.0
    with pytest.raises(ValueError, match="method: expected one of"):
        SequentialBandit(*bounds, method="papr")
    with pytest.raises(ValueError, match="method"):
        SequentialBandit.default_settings("papr")


@pytest.mark.parametrize(
    ("kwargs", "exc", "start"),
    [
        ({"seed": -3}, ValueError, "seed: expected an integer >= 0, got -3"),
        ({"train_steps": -1}, ValueError, "train_steps: expected an integer >= 0, got -1"),
        ({"gripper_index": -1}, ValueError, "gripper_index: expected an integer >= 0, got -1"),
        ({"episodes_per_waypoint": "many"}, TypeError, "episodes_per_waypoint: invalid type"),
        ({"episodes_per_waypoint": [10, -1]}, ValueError, "episodes_per_waypoint[1]: expected"),
        ({"episodes_per_waypoint": [10.0, 3]}, TypeError, "episodes_per_waypoint[0]: "),
        ({"hidden": [16, -2]}, ValueError, "hidden[1]: expected an integer >= 0, got -2"),
        ({"hidden": 5}, TypeError, "hidden: "),
        ({"n_members": "x"}, TypeError, "n_members: "),
        ({"n_members": 2.0}, TypeError, "n_members: "),
        ({"lr": "x"}, TypeError, "lr: "),
        ({"start_sigma": None}, TypeError, "start_sigma: "),
        ({"normalize_returns": 1}, TypeError, "normalize_returns: "),
        ({"normalize_returns": "no"}, TypeError, "normalize_returns: "),
        ({"joint_plan": 1}, TypeError, "joint_plan: "),
        ({"execute_tail": "yes"}, TypeError, "execute_tail: "),
        ({"carry_tail_episodes": 0}, TypeError, "carry_tail_episodes: "),
        ({"learn_on_prefix": None}, TypeError, "learn_on_prefix: "),
        ({"whole_return_after": 1.5}, ValueError, "whole_return_after: expected a fraction"),
        ({"whole_return_after": -0.5}, ValueError, "whole_return_after: expected a fraction"),
        ({"whole_return_after": float("nan")}, ValueError, "whole_return_after: "),
        ({"whole_return_after": "half"}, TypeError, "whole_return_after: "),
        ({"carried_skips_random": 1}, TypeError, "carried_skips_random: "),
        ({"whole_return_weight": 1.5}, ValueError, "whole_return_weight: expected a weight in"),
        ({"whole_return_weight": -0.1}, ValueError, "whole_return_weight: expected a weight"),
        ({"whole_return_weight": float("inf")}, ValueError, "whole_return_weight: "),
        ({"whole_return_weight": [0.5]}, TypeError, "whole_return_weight: "),
        ({"gripper_flip_starts": "yes"}, TypeError, "gripper_flip_starts: "),
        ({"thompson_gripper_flip_prob": 1.5}, ValueError, "thompson_gripper_flip_prob: expected"),
        ({"thompson_gripper_flip_myopic": 1}, TypeError, "thompson_gripper_flip_myopic: "),
        ({"thompson_gripper_sides": "on"}, TypeError, "thompson_gripper_sides: "),
        ({"thompson_gripper_flip_untried": 0}, TypeError, "thompson_gripper_flip_untried: "),
        ({"thompson_gripper_flip_until_worse": None}, TypeError, "thompson_gripper_flip_until"),
        ({"thompson_gripper_flip_last": "yes"}, TypeError, "thompson_gripper_flip_last: "),
        ({"noise_last_only": 1}, TypeError, "noise_last_only: "),
        ({"seed": 2**64}, ValueError, "seed: "),
    ],
)
def test_bad_settings_messages_start_with_the_setting(kwargs, exc, start):
    with pytest.raises(exc) as info:
        small_bandit(**kwargs)
    assert str(info.value).startswith(start), str(info.value)


def test_unknown_setting_is_a_type_error_naming_it_and_listing_the_settings():
    with pytest.raises(TypeError) as info:
        small_bandit(n_member=3)
    msg = str(info.value)
    assert msg.startswith("n_member: not a setting")
    assert all(k in msg for k in SequentialBandit.default_settings())


def test_default_settings_are_the_authors_and_what_the_constructor_uses():
    d = SequentialBandit.default_settings("paper")
    assert d == {
        "num_waypoints": 2,
        "episodes_per_waypoint": 200,
        "random_episodes": 75,
        "thompson_episodes": 100,
        "noise_episodes": 175,
        "n_members": 10,
        "hidden": [128, 128],
        "lr": 1e-3,
        "batch_size": 30,
        "prior_scale": 0.0,
        "train_steps": 100,
        "min_samples": 30,
        "n_starts": 5,
        "random_starts": 0,
        "start_sigma": 0.2,
        "max_iter": 100,
        "ftol": 1e-6,
        "noise_prob": 0.5,
        "noise_sigma": 0.1,
        "gripper_index": None,
        "gripper_flip_prob": 0.5,
        "reset_prob": 0.05,
        "reset_until": 100,
        "return_scale": 1.0,
        "normalize_returns": True,
        "joint_plan": False,
        "execute_tail": False,
        "carry_tail_episodes": False,
        "learn_on_prefix": False,
        "whole_return_after": 1.0,
        "carried_skips_random": False,
        "whole_return_weight": 0.0,
        "gripper_flip_starts": False,
        "thompson_gripper_flip_prob": 0.0,
        "thompson_gripper_flip_myopic": False,
        "thompson_gripper_sides": False,
        "thompson_gripper_flip_untried": False,
        "thompson_gripper_flip_until_worse": False,
        "thompson_gripper_flip_last": False,
        "noise_last_only": False,
        "seed": 0,
    }
    assert type(d["episodes_per_waypoint"]) is int and type(d["lr"]) is float
    assert type(d["normalize_returns"]) is bool
    d["hidden"].append(1)  # a fresh dict every call
    assert SequentialBandit.default_settings()["hidden"] == [128, 128]
    bounds = ([0.0], [1.0], [-1.0] * 4, [1.0] * 4)
    implicit = SequentialBandit(*bounds)
    explicit = SequentialBandit(*bounds, **SequentialBandit.default_settings())
    assert implicit.to_bytes() == explicit.to_bytes()
    paper = SequentialBandit(*bounds, method="paper")
    spelled = SequentialBandit(*bounds, **SequentialBandit.default_settings("paper"))
    assert paper.to_bytes() == spelled.to_bytes() != implicit.to_bytes()
    cfg = implicit.config()
    assert list(cfg) == [
        "context_low",
        "context_high",
        "waypoint_low",
        "waypoint_high",
        *SequentialBandit.default_settings(),
    ]


def test_config_keeps_its_value_forms():
    bandit = small_bandit(episodes_per_waypoint=np.int64(7), lr=0.003, gripper_index=3)
    cfg = bandit.config()
    assert cfg["episodes_per_waypoint"] == [7, 7]
    assert cfg["lr"] == float(np.float32(0.003)) and type(cfg["lr"]) is float
    assert cfg["gripper_index"] == 3 and cfg["hidden"] == [16, 16]
    assert cfg["context_low"] == [0.0, -1.0] and type(cfg["context_low"][0]) is float
    assert all(type(cfg[k]) is int for k in ("n_members", "seed", "num_waypoints"))
    # numpy scalars and tuples are read as the Python values they hold.
    same = small_bandit(
        episodes_per_waypoint=[np.int64(7), 7],
        lr=np.float64(0.003),
        gripper_index=np.int32(3),
        hidden=(16, np.int64(16)),
        normalize_returns=np.bool_(True),
    )
    assert same.config() == cfg


def test_last_phase_follows_every_plan_and_resets_on_load():
    bandit = small_bandit()
    assert bandit.last_phase == "random" and bandit.last_member is None
    run(bandit, 6, seed=0)
    bandit.plan([0.5, 0.0])
    assert bandit.last_phase == "thompson" and bandit.last_member in range(3)
    bandit.plan([0.5, 0.0], explore=False)
    assert bandit.last_phase == "mean" and bandit.last_member is None
    bandit.plan([0.5, 0.0], seed=4)
    assert bandit.last_phase == "thompson"
    with pytest.raises(ValueError):
        bandit.plan([0.5])
    assert bandit.last_phase == "thompson"
    assert SequentialBandit.from_bytes(bandit.to_bytes()).last_phase == "random"
    assert pickle.loads(pickle.dumps(bandit)).last_phase == "random"


class TestReadObsPart:
    def test_reads_flat_and_keyed_parts_as_float64_copies(self):
        flat = np.arange(6.0)
        out = read_obs_part(flat, 1, 4)
        np.testing.assert_array_equal(out, [1.0, 2.0, 3.0])
        assert out.dtype == np.float64
        out[0] = 99.0
        assert flat[1] == 1.0
        obs = {"a": np.arange(4, dtype=np.float32), "b": [[1, 2], [3, 4]]}
        np.testing.assert_array_equal(read_obs_part(obs, 0, 2, "a"), [0.0, 1.0])
        np.testing.assert_array_equal(read_obs_part(obs, 1, 4, "b"), [2.0, 3.0, 4.0])
        # Not contiguous, and in C order as reshape(-1) gives it.
        strided = np.arange(12.0).reshape(3, 4).T
        np.testing.assert_array_equal(read_obs_part(strided, 2, 5), strided.reshape(-1)[2:5])
        np.testing.assert_array_equal(read_obs_part(np.float64(3.5), 0, 1), [3.5])

    def test_errors_name_the_part_and_say_what_the_observation_has(self):
        with pytest.raises(ValueError) as info:
            read_obs_part({"x": np.zeros(3), "y": 1}, 0, 3, "eef", "ee_pos")
        assert str(info.value) == "ee_pos: the observation has no key 'eef' (it has ['x', 'y'])"
        with pytest.raises(ValueError) as info:
            read_obs_part(np.zeros(3), 0, 3, "eef", "context")
        assert str(info.value) == "context: the observation has no key 'eef' (it has ndarray)"
        with pytest.raises(ValueError) as info:
            read_obs_part({"eef": np.zeros(3)}, 1, 4, "eef")
        assert str(info.value) == (
            "observation: slice 1:4 is out of range for the observation['eef'] of size 3"
        )
        with pytest.raises(ValueError) as info:
            read_obs_part(np.zeros(2), 0, 3, name="ee_pos")
        assert str(info.value) == (
            "ee_pos: slice 0:3 is out of range for the observation of size 2"
        )
        with pytest.raises(TypeError, match=r"^observation: expected real numbers .* dtype <U3"):
            read_obs_part({"eef": "abc"}, 0, 1, "eef")
        with pytest.raises(TypeError, match=r"^ee_pos: expected real numbers .* complex128"):
            read_obs_part({"eef": [1j, 2.0]}, 0, 1, "eef", "ee_pos")


def test_predict_return_has_one_value_per_member_in_return_units():
    """The models learn scaled (return_scale) and standardised targets; predict_return
    undoes both: returns around 1000 are predicted around 1000, and 10x the returns give
    10x the predictions, whatever return_scale."""
    rng = np.random.default_rng(0)
    n = 40
    contexts = np.column_stack([rng.uniform(0, 1, n), rng.uniform(-1, 1, n)])
    trajectories = rng.uniform([-0.5, -0.5, 0.0, -1.0], [0.5, 0.5, 0.3, 1.0], (n, 1, 4))
    w = trajectories[:, 0]
    returns = 1000.0 + 50.0 * (contexts[:, 0] - contexts[:, 1] + 2 * w[:, 0] - w[:, 3])

    def fit(returns: np.ndarray, **settings) -> np.ndarray:
        """The ensemble mean at the training points after one long training round."""
        bandit = small_bandit(
            num_waypoints=1,
            episodes_per_waypoint=[n + 1],
            hidden=[32, 32],
            train_steps=3000,
            reset_prob=0.0,  # no member re-initialised after training
            **settings,
        )
        bandit.add_samples(contexts[:-1], trajectories[:-1], returns[:-1])
        bandit.observe(contexts[-1], trajectories[-1], returns[-1])  # trains on all n
        assert bandit.dataset_size() == n
        preds = np.array(
            [bandit.predict_return(c, t) for c, t in zip(contexts, trajectories, strict=True)]
        )
        assert preds.shape == (n, 3) and np.all(np.isfinite(preds))  # one per member
        return preds.mean(axis=1)

    spread = returns.std()  # ~50: predictions within a return unit, not standardised
    fitted = fit(returns, return_scale=0.01)
    np.testing.assert_allclose(fitted, returns, rtol=0, atol=0.01 * spread)
    # standardised targets are the same for every scale of the returns or return_scale
    np.testing.assert_allclose(fit(10 * returns, return_scale=0.01), 10 * fitted, rtol=1e-5)
    np.testing.assert_allclose(fit(returns, return_scale=1.0), fitted, rtol=1e-5)
    # without standardisation the models fit scaled targets around 1000 x 0.001 = 1
    raw = fit(returns, return_scale=0.001, normalize_returns=False)
    np.testing.assert_allclose(raw, returns, rtol=0, atol=0.1 * spread)


class TestEnsemble:
    def test_fits_data_and_gradient_matches_finite_differences(self):
        rng = np.random.default_rng(0)
        x = rng.uniform(-1, 1, (200, 3))
        y = np.sin(2 * x[:, 0]) + x[:, 1] * x[:, 2]
        ens = Ensemble(3, n_members=4, hidden=[64, 64], seed=0)
        first = ens.train(x, y, steps=1)
        for _ in range(15):
            last = ens.train(x, y, steps=100)
        assert last < 0.1 * first
        assert ens.train_steps == 1501
        p = np.array([0.2, -0.3, 0.5])
        for member in (None, 2):
            value, grad = ens.value_and_gradient(p, member=member)
            assert grad.shape == (3,)
            h = 1e-2
            for i in range(3):
                e = np.eye(3)[i] * h
                fd = (ens.predict([p + e], member)[0] - ens.predict([p - e], member)[0]) / (2 * h)
                assert abs(fd - grad[i]) < 2e-2 * (1 + abs(fd))
            assert abs(value - ens.predict([p], member)[0]) < 1e-5

    def test_mean_is_the_average_of_members(self):
        ens = Ensemble(2, n_members=5, hidden=[8], seed=3)
        x = np.random.default_rng(1).normal(size=(7, 2))
        members = ens.predict_members(x)
        assert members.shape == (5, 7)
        np.testing.assert_allclose(ens.predict(x), members.mean(axis=0), rtol=1e-5, atol=1e-6)

    def test_reset_member_changes_only_that_member(self):
        ens = Ensemble(2, n_members=3, hidden=[8], seed=3)
        x = np.ones((1, 2))
        before = ens.predict_members(x)
        ens.reset_member(1)
        after = ens.predict_members(x)
        assert before[0, 0] == after[0, 0] and before[2, 0] == after[2, 0]
        assert before[1, 0] != after[1, 0]

    @pytest.mark.parametrize(
        ("call", "name"),
        [
            (lambda e: e.train(np.zeros((4, 3)), np.zeros(4)), "x"),
            (lambda e: e.train(np.zeros((4, 2)), np.zeros(3)), "y"),
            (lambda e: e.train(np.zeros((4, 2)), np.full(4, np.nan)), "y"),
            (lambda e: e.predict(np.zeros((2, 2)), member=9), "member"),
            (lambda e: e.value_and_gradient(np.zeros(3)), "x"),
            (lambda e: e.reset_member(3), "member"),
            (lambda e: e.train(np.zeros((4, 2)), np.zeros(4), kernel="gpu"), "kernel"),
        ],
    )
    def test_bad_inputs_name_the_argument(self, call, name):
        with pytest.raises(ValueError, match=name):
            call(Ensemble(2, n_members=3, hidden=[8]))

    def test_every_kernel_trains_the_same_ensemble_at_either_side_of_auto_s_width_rule(self):
        """ "auto" (the default) takes the fused kernel up to 512 x 512 weights and the
        reference above: either way the three kernels train bit-for-bit the same members."""
        rng = np.random.default_rng(0)
        for hidden in ([16, 16], [520]):
            x, y = rng.normal(size=(40, 3)), rng.normal(size=40)
            x[:, 0] *= 0.1
            ens = {
                k: Ensemble(3, n_members=2, hidden=hidden, seed=1)
                for k in ("default", "auto", "fused", "reference")
            }
            for k, e in ens.items():
                e.train(x, y, 3) if k == "default" else e.train(x, y, 3, kernel=k)
            preds = [e.predict_members(x) for e in ens.values()]
            for p in preds[1:]:
                np.testing.assert_array_equal(p, preds[0])

    def test_bad_settings_name_the_setting(self):
        with pytest.raises(ValueError, match="input_dim"):
            Ensemble(0)
        with pytest.raises(ValueError, match="lr"):
            Ensemble(2, lr=0.0)


def test_gil_is_released_while_training():
    """Another Python thread keeps running while the engine trains: it ticks again and again
    between train() starting and returning. No clock is read: where training is too quick
    for enough ticks (a fast machine), it trains for twice as many steps, and again."""
    ens = Ensemble(8, n_members=10, hidden=[128, 128], seed=0)
    x = np.random.default_rng(0).normal(size=(300, 8))
    y = x.sum(axis=1)

    def ticks_while_training(steps: int) -> int:
        started, finished = threading.Event(), threading.Event()
        ticks = 0

        def count():
            nonlocal ticks
            started.wait()
            while not finished.wait(0.0005):  # waiting releases the GIL to train()
                ticks += 1

        t = threading.Thread(target=count)
        t.start()
        started.set()
        ens.train(x, y, steps=steps)
        finished.set()
        t.join()
        return ticks

    # With the GIL held the counter could tick only around the call, once or twice (when
    # it takes the GIL as train() is entered or returns), however long training takes.
    counts = []
    for steps in (50 * 2**k for k in range(9)):
        counts.append(ticks_while_training(steps))
        if counts[-1] >= 20:
            break
    assert counts[-1] >= 20, counts


#: A small learner run through its whole schedule (plan / observe, Thompson sampling and
#: the maximiser's parallel starts, joint plans), then a greedy plan: writes every plan and
#: the learner's bytes beside argv[1], prints the process's thread count.
THREADS_SCRIPT = """
import sys
from pathlib import Path

import numpy as np
from waypoint_rl import SequentialBandit

bandit = SequentialBandit(
    [0.0, -1.0], [1.0, 1.0], [-0.5, -0.5, 0.0, -1.0], [0.5, 0.5, 0.3, 1.0],
    num_waypoints=2, episodes_per_waypoint=[20, 20], random_episodes=5, n_members=5,
    hidden=[32, 32], min_samples=4, train_steps=20, random_starts=2, seed=3,
)
rng = np.random.default_rng(0)
plans = []
while not bandit.done:
    context = np.array([rng.uniform(0, 1), rng.uniform(-1, 1)])
    trajectory = bandit.plan(context)
    target = np.array([context[0] - 0.5, 0.2 * context[1], 0.1, 1.0])
    bandit.observe(context, trajectory, -np.sum((trajectory - target) ** 2, axis=1))
    plans.append(trajectory)
plans.append(bandit.plan([0.5, 0.5], explore=False))
out = Path(sys.argv[1])
out.with_suffix(".plans").write_bytes(np.concatenate([p.ravel() for p in plans]).tobytes())
out.with_suffix(".bandit").write_bytes(bandit.to_bytes())
status = Path("/proc/self/status")
lines = status.read_text().splitlines() if status.exists() else []
print(next((line.split()[1] for line in lines if line.startswith("Threads:")), "unknown"))
"""


def test_plans_and_learner_do_not_depend_on_the_thread_count(tmp_path):
    """The ensemble trains its members and the maximiser runs its starts in parallel (rayon):
    with one thread or two, a learner's plans and bytes are the same, bit for bit."""
    got = {}
    for threads in (1, 2):
        env = {**os.environ, "RAYON_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": "1"}
        out = tmp_path / f"threads{threads}"
        proc = subprocess.run(
            [sys.executable, "-c", THREADS_SCRIPT, str(out)],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        plans = out.with_suffix(".plans").read_bytes()
        got[threads] = (plans, out.with_suffix(".bandit").read_bytes(), proc.stdout.strip())
    (plans1, bytes1, count1), (plans2, bytes2, count2) = got[1], got[2]
    # 40 plans of 2 rows (the tail executed) and a greedy one, float64
    assert len(plans1) == (20 * 2 + 20 * 2 + 2) * 4 * 8
    assert len(set(np.frombuffer(plans1).tolist())) > 100  # not one plan again and again
    assert plans1 == plans2
    assert bytes1 == bytes2
    if count1 != "unknown":  # Linux: rayon started one worker thread, then two
        assert int(count2) == int(count1) + 1


def test_learn_on_prefix_needs_each_segments_return_while_a_waypoint_before_the_last_learns():
    bandit = small_bandit()
    context = np.array([0.5, 0.0])
    trajectory = bandit.plan(context)
    assert trajectory.shape == (2, 4)  # the tail runs too
    before = bandit.to_bytes()
    with pytest.raises(ValueError, match=r"^ret: expected the return of each executed"):
        bandit.observe(context, trajectory, 1.0)
    with pytest.raises(ValueError, match=r"^ret: expected 1 to 2 segment returns"):
        bandit.observe(context, trajectory, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"^ret: expected a number .* or shape \(s,\)"):
        bandit.observe(context, trajectory, [[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"^ret: expected finite values"):
        bandit.observe(context, trajectory, [1.0, np.nan])
    with pytest.raises(ValueError, match=r"^returns: expected the return of each executed"):
        bandit.observe_batch(context[None], trajectory[None], [1.0])
    assert bandit.to_bytes() == before
    # Without the tail (or with learn_on_prefix off) a total is all the learner needs.
    small_bandit(learn_on_prefix=False).observe(context, trajectory, 1.0)
    small_bandit(execute_tail=False).observe(context, trajectory[:1], 1.0)


def test_a_batch_takes_each_episodes_segment_returns():
    rng = np.random.default_rng(4)
    batch = small_bandit()
    contexts = np.column_stack([rng.uniform(0, 1, 3), rng.uniform(-1, 1, 3)])
    trajectories = np.stack([p for p, _, _ in batch.plan_batch(contexts, explore=True)])
    rets = np.array([segments(c, t) for c, t in zip(contexts, trajectories, strict=True)])
    before = batch.to_bytes()
    with pytest.raises(ValueError, match=r"^returns: expected the return of each executed"):
        batch.observe_batch(contexts, trajectories, rets.sum(axis=1))
    with pytest.raises(ValueError, match=r"^returns: expected shape \(n,\) .* or \(n, s\)"):
        batch.observe_batch(contexts, trajectories, rets[..., None])
    assert batch.to_bytes() == before
    batch.observe_batch(contexts, trajectories, rets)
    assert batch.total_episodes == 3
