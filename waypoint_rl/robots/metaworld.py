"""Meta-World v3 (Sawyer arm, mocap position control): the robot interface and env maker.

Facts used (Meta-World 3.1): observation (39) ``[0:3]`` hand xyz, ``[3]`` gripper
opening, ``[4:7]`` first object's position, ``[11:14]`` second object's position (zeros when
there is none), ``[18:36]`` the previous frame, ``[36:39]`` the goal. Action ``Box(-1, 1, (4,))``:
xyz mocap delta of ``action_scale`` (1 cm) per unit, then gripper effort (-1 open, +1 close).
``reset(seed=…)`` is ignored: the env is seeded through ``env.unwrapped.seed``. The declared
observation space has stale goal bounds; the interface supplies the true ones.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from waypoint_rl.robots.base import ObsPart, RobotInterface

#: The 50 Meta-World v3 tasks (checked against ``metaworld.env_dict`` by the tests).
TASKS: tuple[str, ...] = (
    "assembly-v3", "basketball-v3", "bin-picking-v3", "box-close-v3",
    "button-press-topdown-v3", "button-press-topdown-wall-v3", "button-press-v3",
    "button-press-wall-v3", "coffee-button-v3", "coffee-pull-v3", "coffee-push-v3",
    "dial-turn-v3", "disassemble-v3", "door-close-v3", "door-lock-v3", "door-open-v3",
    "door-unlock-v3", "drawer-close-v3", "drawer-open-v3", "faucet-close-v3",
    "faucet-open-v3", "hammer-v3", "hand-insert-v3", "handle-press-side-v3",
    "handle-press-v3", "handle-pull-side-v3", "handle-pull-v3", "lever-pull-v3",
    "peg-insert-side-v3", "peg-unplug-side-v3", "pick-out-of-hole-v3", "pick-place-v3",
    "pick-place-wall-v3", "plate-slide-back-side-v3", "plate-slide-back-v3",
    "plate-slide-side-v3", "plate-slide-v3", "push-back-v3", "push-v3", "push-wall-v3",
    "reach-v3", "reach-wall-v3", "shelf-place-v3", "soccer-v3", "stick-pull-v3",
    "stick-push-v3", "sweep-into-v3", "sweep-v3", "window-close-v3", "window-open-v3",
)  # fmt: skip


#: Reward added once when a task first succeeds in the presets below: a segment's worth of
#: Meta-World's maximal reward (10 per step x 50 steps), so the summed return ranks every
#: successful trajectory above every failed one (Meta-World's dense rewards alone do not).
SUCCESS_BONUS = 500.0

#: The waypoint set-up of every task: how many waypoints, the frame of each at reset
#: ("object": the task's first object, ``obs[4:7]``, e.g. the puck, the peg, or the drawer's,
#: door's or window's handle; "object2": the second, ``obs[11:14]``; "goal": ``obs[36:39]``;
#: "workspace": the plain workspace box) and, where it is not ±0.2 m, the box of their
#: offsets. The ten MT10 tasks were worked out by hand first (the fewest straight-line
#: segments that solve the task with scripted waypoints, checked in the tests and
#: ``benchmarks/diagnose.py``; committed benchmarks use them, so they stay as they are). The
#: other forty come from Meta-World's scripted experts (``benchmarks/presets.py``; its table,
#: ``benchmarks/results/presets.md``, has every one's scripted offsets and checks): each
#: expert's hand path cut into the fewest straight segments whose median offsets, executed
#: as scripted waypoints, solve 8 of 10 fresh resets, each waypoint in the frame its key
#: point varies least in. "(weak)": no cut of 1 to 6 segments did (:data:`WEAK_PRESETS`).
#: Any kwarg of ``gym.make`` overrides them.
PRESETS: dict[str, dict[str, Any]] = {
    "reach-v3": {"num_waypoints": 1, "anchors": ("goal",)},
    "button-press-topdown-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    "push-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Above the handle, down to it, then the pull's end in the goal's frame (where the open
    # drawer has its handle): in the handle's frame the pull needs a y offset of about
    # -0.14 m or less, the box's last 15 %; from the goal, 0 to +0.05 m all open it.
    "drawer-open-v3": {"num_waypoints": 3, "anchors": ("object", "object", "goal")},
    # A grasp needs the hand within a centimetre or so: a tighter frame (±0.1 m).
    "pick-place-v3": {"num_waypoints": 2, "anchors": ("object", "goal"), "anchor_box": 0.1},
    # Above the handle's lever (fingers closing), then down behind it and round to the goal.
    "door-open-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Straight to the goal (the closed drawer's handle): the hand pushes the drawer shut.
    "drawer-close-v3": {"num_waypoints": 1, "anchors": ("goal",)},
    # Grasp the peg (a grasp: ±0.1 m, as pick-place), then carry its head into the goal's hole.
    "peg-insert-side-v3": {"num_waypoints": 2, "anchors": ("object", "goal"), "anchor_box": 0.1},
    # Just -x of the handle, then push it +x to the goal (where the open window has it).
    "window-open-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Just +x of the handle, then push it -x. Meta-World's reset observation reads the handle
    # where the closed window has it (the first step's reads it 0.2 m further +x), so the
    # first offset is x ≈ +0.19, near the box's edge, and the second about 0.
    "window-close-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    # -- From the scripted experts (benchmarks/presets.py). "closing at i": the gripper closes
    # at the end of waypoint i; "scripted n/10": the median offsets solve n of 10 resets.
    # Expert's path in 4 segments, closing at 1: scripted 10/10.
    "assembly-v3": {"num_waypoints": 4, "anchors": ("object", "workspace", "goal", "goal")},
    # Expert's path in 4 segments, closing at 2: scripted 9/10. Box z ±0.4 m.
    "basketball-v3": {
        "num_waypoints": 4,
        "anchors": ("object", "object", "object", "goal"),
        "anchor_box": (0.2, 0.2, 0.4),
    },
    # Expert's path in 5 segments, closing at 2: scripted 8/10. Box z ±0.3 m.
    "bin-picking-v3": {
        "num_waypoints": 5,
        "anchors": ("object", "object", "object", "goal", "goal"),
        "anchor_box": (0.2, 0.2, 0.3),
    },
    # Expert's path in 6 segments, closing at 1: scripted 5/10 (weak). Box x ±0.1 m.
    "box-close-v3": {
        "num_waypoints": 6,
        "anchors": ("object", "object", "object", "workspace", "goal", "goal"),
        "anchor_box": (0.1, 0.2, 0.2),
    },
    # Expert's path in 3 segments, gripper open: scripted 10/10. Box y ±0.3 m.
    "button-press-topdown-wall-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "object", "object"),
        "anchor_box": (0.2, 0.3, 0.2),
    },
    # Expert's path in 1 segment, gripper open: scripted 10/10.
    "button-press-v3": {"num_waypoints": 1, "anchors": ("object",)},
    # Expert's path in 3 segments, closing at 1, opening at 2: scripted 10/10. Box z ±0.3 m.
    "button-press-wall-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "goal", "goal"),
        "anchor_box": (0.2, 0.2, 0.3),
    },
    # Expert's path in 1 segment, gripper open: scripted 10/10.
    "coffee-button-v3": {"num_waypoints": 1, "anchors": ("object",)},
    # Expert's path in 3 segments, closing at 2: scripted 10/10. Box z ±0.3 m.
    "coffee-pull-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "object", "goal"),
        "anchor_box": (0.2, 0.2, 0.3),
    },
    # Expert's path in 3 segments, closing at 2: scripted 10/10. Box z ±0.3 m.
    "coffee-push-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "object", "workspace"),
        "anchor_box": (0.2, 0.2, 0.3),
    },
    # Expert's path in 3 segments, closing at 1: scripted 10/10.
    "dial-turn-v3": {"num_waypoints": 3, "anchors": ("goal", "object", "object")},
    # Expert's path in 3 segments, closing at 2: scripted 9/10.
    "disassemble-v3": {"num_waypoints": 3, "anchors": ("workspace", "object", "goal")},
    # Expert's path in 2 segments, closing at 1: scripted 10/10. Box x ±0.4 m.
    "door-close-v3": {
        "num_waypoints": 2,
        "anchors": ("goal", "goal"),
        "anchor_box": (0.4, 0.2, 0.2),
    },
    # Expert's path in 2 segments, gripper open: scripted 10/10. Box z ±0.3 m.
    "door-lock-v3": {
        "num_waypoints": 2,
        "anchors": ("object", "object"),
        "anchor_box": (0.2, 0.2, 0.3),
    },
    # Expert's path in 3 segments, closing at 1: scripted 10/10.
    "door-unlock-v3": {"num_waypoints": 3, "anchors": ("workspace", "object", "goal")},
    # Expert's path in 2 segments, closing at 1: scripted 10/10.
    "faucet-close-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Expert's path in 3 segments, closing at 1: scripted 10/10.
    "faucet-open-v3": {"num_waypoints": 3, "anchors": ("object", "object", "object")},
    # Expert's path in 2 segments, closing at 1: scripted 10/10.
    "hammer-v3": {"num_waypoints": 2, "anchors": ("object", "workspace")},
    # Expert's path in 3 segments, closing at 1: scripted 9/10.
    "hand-insert-v3": {"num_waypoints": 3, "anchors": ("object", "goal", "goal")},
    # Expert's path in 2 segments, closing at 1: scripted 10/10.
    "handle-press-side-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    # Expert's path in 1 segment, gripper open: scripted 10/10.
    "handle-press-v3": {"num_waypoints": 1, "anchors": ("object",)},
    # Expert's path in 2 segments, closing at 1: scripted 0/10 (weak).
    "handle-pull-side-v3": {"num_waypoints": 2, "anchors": ("goal", "object")},
    # Expert's path in 5 segments, closing at 1: scripted 0/10 (weak).
    "handle-pull-v3": {
        "num_waypoints": 5,
        "anchors": ("object", "object", "object", "object", "object"),
    },
    # Expert's path in 2 segments, closing at 1: scripted 10/10.
    "lever-pull-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    # Expert's path in 6 segments, closing at 2: scripted 7/10 (weak). Box x ±0.1, y ±0.1 m.
    "peg-unplug-side-v3": {
        "num_waypoints": 6,
        "anchors": ("object", "object", "object", "object", "object", "object"),
        "anchor_box": (0.1, 0.1, 0.2),
    },
    # Expert's path in 4 segments, closing at 1: scripted 0/10 (weak). Box ±(0.1, 0.1, 0.3) m.
    "pick-out-of-hole-v3": {
        "num_waypoints": 4,
        "anchors": ("object", "object", "object", "goal"),
        "anchor_box": (0.1, 0.1, 0.3),
    },
    # Expert's path in 2 segments, closing at 1: scripted 8/10.
    "pick-place-wall-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Expert's path in 3 segments, closing at 1: scripted 10/10.
    "plate-slide-back-side-v3": {"num_waypoints": 3, "anchors": ("object", "object", "goal")},
    # Expert's path in 2 segments, gripper open: scripted 10/10.
    "plate-slide-back-v3": {"num_waypoints": 2, "anchors": ("workspace", "goal")},
    # Expert's path in 2 segments, closing at 1: scripted 7/10 (weak).
    "plate-slide-side-v3": {"num_waypoints": 2, "anchors": ("object", "object")},
    # Expert's path in 3 segments, gripper open: scripted 10/10.
    "plate-slide-v3": {"num_waypoints": 3, "anchors": ("workspace", "object", "goal")},
    # Expert's path in 3 segments, closing at 2: scripted 10/10. Box z ±0.4 m.
    "push-back-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "object", "goal"),
        "anchor_box": (0.2, 0.2, 0.4),
    },
    # Expert's path in 3 segments, closing at 1: scripted 10/10.
    "push-wall-v3": {"num_waypoints": 3, "anchors": ("object", "workspace", "goal")},
    # Expert's path in 1 segment, gripper open: scripted 9/10.
    "reach-wall-v3": {"num_waypoints": 1, "anchors": ("goal",)},
    # Expert's path in 3 segments, closing at 1: scripted 10/10. Box y ±0.4 m.
    "shelf-place-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "goal", "goal"),
        "anchor_box": (0.2, 0.4, 0.2),
    },
    # Expert's path in 3 segments, closing at 1: scripted 1/10 (weak). Box y ±0.3 m.
    "soccer-v3": {
        "num_waypoints": 3,
        "anchors": ("object", "goal", "goal"),
        "anchor_box": (0.2, 0.3, 0.2),
    },
    # Expert's path in 4 segments, closing at 1: scripted 8/10.
    "stick-pull-v3": {"num_waypoints": 4, "anchors": ("object", "workspace", "object2", "goal")},
    # Expert's path in 2 segments, closing at 1: scripted 10/10.
    "stick-push-v3": {"num_waypoints": 2, "anchors": ("object", "workspace")},
    # Expert's path in 2 segments, closing at 1: scripted 9/10.
    "sweep-into-v3": {"num_waypoints": 2, "anchors": ("object", "goal")},
    # Expert's path in 3 segments, closing at 1, opening at 2: scripted 4/10 (weak).
    "sweep-v3": {"num_waypoints": 3, "anchors": ("object", "goal", "goal")},
}

#: Presets whose scripted waypoints solve fewer than 8 of 10 resets
#: (``benchmarks/results/presets.md``): task -> what they solved. The expert's own key points
#: lie in their boxes, but straight segments between them do not do what the expert does
#: (e.g. handle-pull: its hand works under the handle and lifts it in small jerks);
#: ``waypoint-rl train`` says so.
WEAK_PRESETS: dict[str, str] = {
    "box-close-v3": "its scripted waypoints solved 5 of 10 resets",
    "handle-pull-side-v3": "its scripted waypoints solved 0 of 10 resets",
    "handle-pull-v3": "its scripted waypoints solved 0 of 10 resets",
    "peg-unplug-side-v3": "its scripted waypoints solved 7 of 10 resets",
    "pick-out-of-hole-v3": "its scripted waypoints solved 0 of 10 resets",
    "plate-slide-side-v3": "its scripted waypoints solved 7 of 10 resets",
    "soccer-v3": "its scripted waypoints solved 1 of 10 resets",
    "sweep-v3": "its scripted waypoints solved 4 of 10 resets",
}


def preset(task: str) -> dict[str, Any]:
    """The waypoint set-up of ``task`` (``PRESETS``, plus ``SUCCESS_BONUS``), as kwargs for
    ``gym.make("waypoint_rl/MetaWorld-<task>", **preset(task))``."""
    if task not in TASKS:
        raise ValueError(f"task: expected a Meta-World v3 task (e.g. reach-v3), got {task!r}")
    return {**PRESETS[task], "success_bonus": SUCCESS_BONUS}


#: Rewards a Meta-World env can be built with (``reward=`` of :func:`make_env`, and
#: ``env_kwargs={"reward": …}`` of our ids): ``"dense"`` (Meta-World's own, the default);
#: ``"object-goal"``, minus the distance (m) from the task's first object to its goal at
#: every step, so the arm's approach earns nothing until the object moves; ``"success"``,
#: 1 at every step the task counts as solved, else 0. The last two are the flat rewards
#: common outside Meta-World, under which a first waypoint's own return says nothing.
REWARDS = ("dense", "object-goal", "success")


class _FlatReward(gym.Wrapper):
    """Replaces the reward of a Meta-World env by ``"object-goal"`` or ``"success"``
    (:data:`REWARDS`); Meta-World's own reward stays in ``info["dense_reward"]``."""

    def __init__(self, env: gym.Env, reward: str) -> None:
        super().__init__(env)
        self.reward = reward

    def step(self, action: Any) -> Any:
        obs, dense, terminated, truncated, info = self.env.step(action)
        info = {**info, "dense_reward": float(dense)}
        if self.reward == "success":
            r = float(info.get("success", 0.0))
        else:  # object-goal: the first object (obs[4:7]) and the goal (obs[36:39])
            o = np.asarray(obs, dtype=np.float64)
            r = -float(np.linalg.norm(o[4:7] - o[36:39]))
        return obs, r, terminated, truncated, info


def close_tasks(name: str) -> list[str]:
    """The Meta-World v3 tasks closest to ``name`` (e.g. ``faucet-open`` -> ``faucet-open-v3``
    first), at most three."""
    import difflib

    return difflib.get_close_matches(str(name), TASKS, n=3)


def task_hint(name: str) -> str:
    """``"; did you mean [...]?"`` for an unknown task name, or ``""``."""
    close = close_tasks(name)
    return f"; did you mean {close}?" if close else ""


def make_env(
    task: str, seed: int | None = None, reward: str | None = None, **kwargs: Any
) -> gym.Env:
    """The env ``gym.make("Meta-World/MT1", env_name=task, seed=seed, **kwargs)`` builds — the
    same wrapper stack, through ``metaworld.make_mt_envs`` — without Gymnasium's make-time
    checker wrappers (the outer ``gym.make`` of our id adds its own) and without caching the
    MT1 spec in the wrappers, so ``env.spec`` of our id describes our id. A clear error for an
    unknown task.

    Meta-World draws MT1's 50 task variations when the env is built, from ``seed``; without a
    seed they would differ from env to env, and ``reset(seed=…)`` could not reproduce an
    episode across processes. So the variations are always drawn from ``seed`` (0 when it
    is None); an env made without a seed then gets a fresh random RNG, as Gymnasium envs do.
    ``reward`` picks one of :data:`REWARDS` (None: Meta-World's dense reward).
    """
    if reward is not None and reward not in REWARDS:
        raise ValueError(f"reward: expected one of {list(REWARDS)} or None, got {reward!r}")
    if task not in TASKS:
        raise ValueError(f"task: {task!r} is not a Meta-World v3 task{task_hint(task)}")
    import metaworld

    env = metaworld.make_mt_envs(task, seed=0 if seed is None else int(seed), **kwargs)
    if seed is None:
        env.unwrapped.seed(int(np.random.SeedSequence().generate_state(1)[0]))
    if reward not in (None, "dense"):
        env = _FlatReward(env, reward)
    return env


def waypoint_parts(
    task: str,
    config: Any,
    *,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    render_mode: str | None = None,
    robot: RobotInterface | None = None,
) -> tuple[gym.Env, RobotInterface | None]:
    """The env behind ``waypoint_rl/MetaWorld-<task>`` (``env_kwargs`` go to
    :func:`make_env`) and its robot interface (None: :func:`metaworld_robot`, found by the
    wrapper). ``config`` (the ``WaypointConfig``) is not needed here."""
    inner_kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        inner_kwargs["render_mode"] = render_mode
    return make_env(task, seed=seed, **inner_kwargs), robot


def _seed(env: gym.Env, seed: int) -> None:
    env.unwrapped.seed(int(seed))


#: Bounds for object positions, which Meta-World declares as ±inf (metres; far beyond the
#: table, so no simulated object leaves them).
_OBJECT_POS_BOUND = 10.0


def _observation_space(env: gym.Env) -> gym.spaces.Box:
    """Meta-World's observation space with finite object bounds (positions within
    ±10 m, quaternions within ±1) and the goal's true bounds (the declared ones are stale)."""
    u = env.unwrapped
    space = u.sawyer_observation_space
    low, high = space.low.copy(), space.high.copy()
    for frame in (0, 18):
        for obj in (0, 7):
            p = frame + 4 + obj
            low[p : p + 3], high[p : p + 3] = -_OBJECT_POS_BOUND, _OBJECT_POS_BOUND
            low[p + 3 : p + 7], high[p + 3 : p + 7] = -1.0, 1.0
    low[36:39], high[36:39] = u.goal_space.low, u.goal_space.high
    return gym.spaces.Box(low, high, dtype=np.float64)


def metaworld_robot(env: gym.Env) -> RobotInterface:
    """The interface of a Meta-World env: waypoints ``[x, y, z, gripper]`` in the hand's
    mocap box; context = the objects' positions and the goal at reset."""
    u = env.unwrapped
    hand_space = u.sawyer_observation_space
    # Objects and goals lie in the hand's reachable space; absent objects read as zeros.
    pos_lo = np.minimum(hand_space.low[0:3].astype(float), 0.0)
    pos_hi = np.maximum(hand_space.high[0:3].astype(float), 0.0)
    return RobotInterface(
        name=f"metaworld:{getattr(u, 'env_name', type(u).__name__)}",
        ee_pos=ObsPart(0, 3),
        waypoint_low=(*np.asarray(u.mocap_low, dtype=float), -1.0),
        waypoint_high=(*np.asarray(u.mocap_high, dtype=float), 1.0),
        context=(ObsPart(4, 7), ObsPart(11, 14), ObsPart(36, 39)),
        context_low=tuple(np.tile(pos_lo, 3)),
        context_high=tuple(np.tile(pos_hi, 3)),
        pos_action=0,
        pos_scale=float(u.action_scale),
        gripper_action=3,
        gripper_open=-1.0,
        gripper_close=1.0,
        # The mocap integrates the commanded deltas while the hand lags behind it: a gain of
        # 0.3 of the error per step settles within a few mm in 40 steps without overshoot
        # (0.1-1.0 measured: 0.3 had the smallest final error on reach-v3).
        kp=0.3,
        track_while_gripping=True,
        success_key="success",
        seed_fn=_seed,
        observation_space_fn=_observation_space,
        anchors={"object": 0, "object2": 3, "goal": 6},
        gripper_obs=ObsPart(3, 4),  # the fingers' opening
    )
