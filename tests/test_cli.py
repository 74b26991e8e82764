"""The command line: the README's main job must keep working."""

import io

import numpy as np
import pytest

from waypoint_rl.cli import main
from waypoint_rl.demo import demo_return, run_demo


def test_demo_learns_the_synthetic_task_it_reports():
    out = io.StringIO()
    result = run_demo(episodes=60, seed=3, out=out)
    assert result["episodes"] == 120
    # A random trajectory scores about -0.9 on this task; the optimum is 3.
    assert result["eval_mean_return"] > 1.5, out.getvalue()
    assert "greedy plan on 50 new contexts" in out.getvalue()


def test_demo_return_is_maximal_at_the_known_optimum():
    context = np.array([0.2, -0.4])
    best = np.array([[0.1, 0.3, 0.08], [-0.4, -0.2, 0.26]])
    assert demo_return(context, best) == pytest.approx(3.0)
    assert demo_return(context, best + 0.3) < 1.0


def test_cli_rejects_a_bad_episode_count(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--episodes", "1"])
    assert exc.value.code == 2
    assert "--episodes" in capsys.readouterr().err
