"""Interval estimates of the grasp-success protocol (PROTOCOLS §2).

- :func:`wilson` — the Wilson score interval of a binomial proportion;
- :func:`newcombe_paired` — Newcombe's interval (his method 10) for the difference of two
  proportions measured on the same items (e.g. two rankings on the same single-object scenes);
- :func:`paired_bootstrap` — a percentile bootstrap over clusters (scenes) of the difference of
  two ratio-of-sums success rates, for clutter, where one scene holds several correlated attempts
  and two rankings may make different numbers of attempts on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "Z95",
    "newcombe_paired",
    "paired_bootstrap",
    "wilson",
]

Z95 = 1.959963984540054
"""The two-sided 95 % point of the standard normal."""


def wilson(successes: int, trials: int, *, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of ``successes`` out of ``trials`` (``(0, 1)`` for no trials)."""
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"wilson: need 0 <= successes <= trials, got {successes}/{trials}")
    if trials == 0:
        return (0.0, 1.0)
    n = float(trials)
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo, hi = centre - half, centre + half
    # Exact at the ends (rounding would otherwise leave 1e-17 outside [0, 1]).
    if successes == 0:
        lo = 0.0
    if successes == trials:
        hi = 1.0
    return (max(0.0, lo), min(1.0, hi))


def newcombe_paired(first: Sequence[bool], second: Sequence[bool], *,
                    z: float = Z95) -> tuple[float, tuple[float, float]]:
    """Difference p₁ − p₂ of two paired binary outcomes and Newcombe's (1998, method 10) interval.

    ``first[i]`` and ``second[i]`` are the outcomes of the two methods on item ``i``. The interval
    combines the Wilson intervals of both proportions with the correlation φ of the pairs.
    """
    if len(first) != len(second):
        raise ValueError(f"newcombe_paired: {len(first)} and {len(second)} outcomes")
    n = len(first)
    if n == 0:
        return (0.0, (-1.0, 1.0))
    x = np.asarray(first, dtype=bool)
    y = np.asarray(second, dtype=bool)
    a = int(np.sum(x & y))
    b = int(np.sum(x & ~y))
    c = int(np.sum(~x & y))
    d = int(np.sum(~x & ~y))
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson(a + b, n, z=z)
    l2, u2 = wilson(a + c, n, z=z)
    denominator = (a + b) * (c + d) * (a + c) * (b + d)
    phi = (a * d - b * c) / math.sqrt(denominator) if denominator > 0 else 0.0
    theta = p1 - p2
    delta = math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    eps = math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return (theta, (max(-1.0, theta - delta), min(1.0, theta + eps)))


def paired_bootstrap(successes_a: Sequence[int], attempts_a: Sequence[int],
                     successes_b: Sequence[int], attempts_b: Sequence[int], *,
                     resamples: int = 4000, seed: int = 0,
                     level: float = 0.95) -> tuple[float, tuple[float, float]]:
    """Difference of success rates A − B (ratio of sums) over the same clusters, with a
    percentile bootstrap interval that resamples clusters (scenes) with replacement.

    Element ``i`` of each sequence belongs to cluster ``i`` for both methods, so the pairing by
    scene is kept in every resample. Deterministic for a ``seed``.
    """
    sa, na = np.asarray(successes_a, float), np.asarray(attempts_a, float)
    sb, nb = np.asarray(successes_b, float), np.asarray(attempts_b, float)
    if not (len(sa) == len(na) == len(sb) == len(nb)):
        raise ValueError("paired_bootstrap: every sequence needs one entry per cluster")
    k = len(sa)
    if k == 0 or na.sum() == 0 or nb.sum() == 0:
        return (0.0, (-1.0, 1.0))
    diff = sa.sum() / na.sum() - sb.sum() / nb.sum()
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, k, size=(resamples, k))
    counts = np.zeros((resamples, k))
    np.add.at(counts, (np.repeat(np.arange(resamples), k), picks.ravel()), 1.0)
    num_a, den_a = counts @ sa, counts @ na
    num_b, den_b = counts @ sb, counts @ nb
    ok = (den_a > 0) & (den_b > 0)
    samples = num_a[ok] / den_a[ok] - num_b[ok] / den_b[ok]
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [alpha, 1.0 - alpha])
    return (float(diff), (float(lo), float(hi)))
