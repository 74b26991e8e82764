"""The optional dependencies: which extra installs each, and the error a missing one raises.

``pip install waypoint_rl`` installs the core (numpy, Gymnasium, the Rust engine, Meta-World
with MuJoCo, tqdm): the wrappers, :class:`~waypoint_rl.ThompsonEnsemble` and ``waypoint-rl
train`` / ``eval`` on Meta-World need nothing more. Everything else is imported where it is
used, through :func:`require`, so a missing one fails there with the extra to install.

Example:
    >>> from waypoint_rl._extras import require
    >>> sb3 = require("stable_baselines3", "sb3", "ThompsonEnsemble.get_env")  # doctest: +SKIP
    ImportError: ThompsonEnsemble.get_env needs stable-baselines3, which waypoint_rl installs
    with its "sb3" extra: pip install "waypoint_rl[sb3]" (...)
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: extra -> what it adds (the distributions pyproject.toml lists for it).
EXTRAS: dict[str, str] = {
    "sb3": "stable-baselines3 (with torch), tensorboard and rich",
    "baselines": "stable-baselines3, rsl-rl-lib and torch",
    "bench": "rliable, pandas and matplotlib",
    "robosuite": "robosuite and h5py",
    "ray": "ray",
    "video": "imageio, imageio-ffmpeg and Pillow",
}

#: import name -> the distribution pip knows it by.
_DISTRIBUTIONS = {
    "stable_baselines3": "stable-baselines3",
    "rsl_rl": "rsl-rl-lib",
    "imageio_ffmpeg": "imageio-ffmpeg",
    "PIL": "Pillow",
}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; ``extra`` names the extra that installs it."""

    def __init__(self, message: str, *, name: str, extra: str) -> None:
        super().__init__(message, name=name)
        self.extra = extra


def install_hint(extra: str) -> str:
    """The command that installs ``extra``: ``pip install "waypoint_rl[extra]"``."""
    if extra not in EXTRAS:
        raise ValueError(f"extra: expected one of {sorted(EXTRAS)}, got {extra!r}")
    return f'pip install "waypoint_rl[{extra}]"'


def require(module: str, extra: str, what: str) -> ModuleType:
    """``module`` imported, or a :class:`MissingExtraError` (an ``ImportError``) saying that
    ``what`` needs it and which extra installs it. An error raised while ``module`` itself
    imports (a broken install) is kept as the cause and quoted."""
    hint = install_hint(extra)
    try:
        return importlib.import_module(module)
    except ImportError as e:
        top = module.split(".")[0]
        dist = _DISTRIBUTIONS.get(top, top)
        missing = getattr(e, "name", None)
        why = "" if missing in (module, top) else f" (importing it failed: {e})"
        raise MissingExtraError(
            f'{what} needs {dist}, which waypoint_rl installs with its "{extra}" extra: '
            f"{hint}{why}",
            name=module,
            extra=extra,
        ) from e


def available(module: str) -> bool:
    """Whether ``module`` imports (it is imported if so)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True
