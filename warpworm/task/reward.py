"""The reaching reward (paper eq. 1)."""

from __future__ import annotations

import numpy as np

#: Success radius d [m].
SUCCESS_RADIUS = 1.0e-3
#: Reward of an episode whose worm went non-finite (NaN/inf) [-].
UNSTABLE_REWARD = -2.0
#: Bonus phi for n < d and for d <= n < 2 d.
BONUS_INSIDE, BONUS_NEAR = 2.0, 0.5


def success_tier(distance, radius: float = SUCCESS_RADIUS) -> np.ndarray:
    """2 if n < d, 1 if d <= n < 2d, else 0 (NaN distances: 0)."""
    n = np.asarray(distance, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.where(n < radius, 2, np.where(n < 2 * radius, 1, 0)).astype(np.int8)


def reach_reward(distance, radius: float = SUCCESS_RADIUS, unstable=None, distance_unit: float = 1.0) -> np.ndarray:
    """R = -(n / u)^2 + phi(n), n [m] the distance, u = ``distance_unit`` [m] (1 m: the paper's
    -n^2 with n in metres), phi = 2.0 (n < d), 0.5 (d <= n < 2d), 0 otherwise; -2 where ``unstable``
    is true (or the distance is not finite).

    With the paper's u = 1 m the distance term is of order 1e-6 and two episodes within one tier
    differ by ~1e-7 only; u = d (1e-3 m) gives the term a slope of order 1 per millimetre inside
    every tier (beyond the paper)."""
    n = np.asarray(distance, dtype=np.float64)
    tier = success_tier(n, radius)
    phi = np.choose(tier, [0.0, BONUS_NEAR, BONUS_INSIDE])
    with np.errstate(invalid="ignore"):
        r = -np.square(n / distance_unit) + phi  # u = 1: -(n * n), bitwise
    bad = ~np.isfinite(n) if unstable is None else (np.asarray(unstable, bool) | ~np.isfinite(n))
    return np.where(bad, UNSTABLE_REWARD, r)
