"""``waypoint-rl`` in a fresh process, for the tests of the command line."""

from __future__ import annotations

import subprocess
import sys
from typing import Any


def cli(*args: str, **kw: Any) -> subprocess.CompletedProcess:
    """``waypoint-rl ARGS`` (``python -m waypoint_rl.cli``) with its output captured as text;
    ``kw`` go to ``subprocess.run`` (``cwd``, ``env``, ``timeout``, …)."""
    return subprocess.run(
        [sys.executable, "-m", "waypoint_rl.cli", *args], capture_output=True, text=True, **kw
    )
