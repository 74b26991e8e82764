"""The record every agent reports per training episode (its own module so the recording
helpers and the agents can share it without import cycles)."""

from __future__ import annotations

from typing import TypedDict


class EpisodeRecord(TypedDict):
    """One training episode, recorded identically for every agent.

    ``episode``: 0-based index among the agent's training episodes; ``ret``: the sum of the
    env's rewards over the episode (success bonus included; the learner's reward scaling
    excluded); ``success``: the episode succeeded by the task's rule (``TaskSpec.success``: at
    some step, the default, or at its last step);
    ``low_level_steps``: simulator steps this episode executed (``num_waypoints *
    steps_per_waypoint`` for low-level agents; fewer for ``ours`` while it learns the first
    waypoints, since it executes only the waypoints learned so far plus the current one).
    """

    episode: int
    ret: float
    success: bool
    low_level_steps: int
