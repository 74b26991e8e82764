"""The statistics the package reports: interval estimates, means and standard errors.

One home for every statistic that ``waypoint-rl eval`` (:mod:`waypoint_rl.cli`), the
benchmark report (:mod:`waypoint_rl.bench.aggregate`) and ``benchmarks/learning.py``
compute; the bootstrap estimates across tasks come from rliable, in
:mod:`waypoint_rl.bench.aggregate`.

Example:
    >>> from waypoint_rl.stats import t_interval, wilson_interval
    >>> [round(x, 3) for x in t_interval([1.0, 2.0, 3.0])]
    [2.0, -0.484, 4.484]
    >>> [round(x, 3) for x in wilson_interval(5, 10)]
    [0.237, 0.763]
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score 95 % interval of a success rate (``(0, 1)`` for ``n`` = 0).

    Example:
        >>> [round(x, 4) for x in wilson_interval(0, 10)]
        [0.0, 0.2775]
        >>> wilson_interval(0, 0)
        (0.0, 1.0)
    """
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def t_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t interval of the mean (``None`` values left out; ``nan`` bounds
    for fewer than 2 values, all ``nan`` for none).

    Example:
        >>> [round(x, 3) for x in t_interval([0.2, 0.4, None, 0.9])]
        [0.5, -0.396, 1.396]
        >>> t_interval([0.5])
        (0.5, nan, nan)
    """
    from scipy import stats

    arr = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if arr.size == 0:
        return math.nan, math.nan, math.nan
    m = float(arr.mean())
    if arr.size < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + level / 2, arr.size - 1) * arr.std(ddof=1) / math.sqrt(arr.size))
    return m, m - half, m + half


def mean_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and its 95 % t-interval (:func:`t_interval`), except that for fewer than 2
    values both bounds are the mean (``nan`` for none).

    Example:
        >>> [round(x, 3) for x in mean_interval([1.0, 2.0, 3.0])]
        [2.0, -0.484, 4.484]
        >>> mean_interval([4.0])
        (4.0, 4.0, 4.0)
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.size < 2:
        m = float(arr.mean())
        return m, m, m
    return t_interval(arr)


def mean_of(values: Iterable[float | None]) -> float:
    """The mean of the values that are not ``None`` (``nan`` when none is).

    Example:
        >>> mean_of([1.0, None, 2.0])
        1.5
        >>> mean_of([None])
        nan
    """
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else math.nan


def standard_error(x: np.ndarray, axis: int | None = None) -> np.ndarray:
    """The standard error of the mean, of all of ``x`` or along ``axis``: the sample
    standard deviation (``ddof=1``) over the square root of the count (needs at least 2
    values).

    Example:
        >>> float(standard_error(np.array([1.0, 2.0, 3.0, 4.0])))
        0.6454972243679028
    """
    x = np.asarray(x)
    n = x.size if axis is None else x.shape[axis]
    return x.std(axis=axis, ddof=1) / math.sqrt(n)


def mean_se(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column means of ``rows`` and their standard errors (zeros for a single row).

    Example:
        >>> m, se = mean_se(np.array([[0.0, 1.0], [1.0, 1.0]]))
        >>> m.tolist(), se.tolist()
        ([0.5, 1.0], [0.5, 0.0])
    """
    mean = rows.mean(axis=0)
    if rows.shape[0] < 2:
        return mean, np.zeros_like(mean)
    return mean, standard_error(rows, axis=0)
