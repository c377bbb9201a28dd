"""Interval estimates the benchmarks report: rates with Wilson intervals, means with
Student-t intervals (pure functions, no dependencies beyond numpy)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Student t quantiles t_{0.975, df} (df 1..20, then the nearest tabulated df below).
_T975 = {
    1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
    9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120,
    17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 25: 2.060, 30: 2.042, 40: 2.021, 60: 2.000,
    120: 1.980,
}  # fmt: skip


def t_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and a 95% Student-t interval of ``values`` (the mean alone for one value)."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2:
        return mean, mean, mean
    df = x.size - 1
    t = _T975[max(k for k in _T975 if k <= df)]
    half = t * float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, mean - half, mean + half


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95% Wilson score interval of a rate ``successes / n`` (Wilson 1927)."""
    if n <= 0:
        raise ValueError(f"a rate needs n >= 1 trials, got {n!r}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes!r}")
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_with_interval(successes: int, n: int) -> str:
    """``"k/n [lo, hi]"``: a rate with its 95% Wilson interval, as the benches print it."""
    lo, hi = wilson_interval(successes, n)
    return f"{successes}/{n} [{lo:.2f}, {hi:.2f}]"
