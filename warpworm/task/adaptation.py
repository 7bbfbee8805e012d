"""Exercise-driven muscle adaptation between episodes (paper section 2.3).

    lambda_i = min(alpha_i lambda_{i-1}, cap lambda_0),  alpha_i = 1 + beta |eps_{i-1}| + gamma |F_{i-1}|

per muscle, with eps the muscle's largest |strain| in the previous episode and F = A lambda its
force in the units of lambda (Pa). Defaults: beta = 1e-6, gamma = 4e-8 1/Pa, lambda_0 = 2000 Pa,
cap = 2 (from the worm's config). An **unstable episode (the worm went non-finite) leaves lambda
unchanged**: its strain record is meaningless (NaN) and the muscle is not credited with exercise
from a simulation that failed. Non-adaptive worms keep lambda_0 for ever.

Atrophy from disuse (beyond the paper, which names it as its model's gap; off by default, and
then every result is bitwise what it was without it):

    lambda_i = clip(alpha_i (1 - delta (1 - u_{i-1})) lambda_{i-1}, floor lambda_0, cap lambda_0)

with u in [0, 1] the muscle's use in the previous episode (its activation A; the mean over the
episode's actions when there are several) and delta the atrophy rate per episode. An unused muscle
(u = 0, alpha ~ 1) loses the fraction delta of its ceiling per episode down to ``floor lambda_0``;
a used one still grows where alpha (1 - delta (1 - u)) > 1. Defaults (``assets/lattice_worm.toml``):
delta = 1e-4 per episode, floor = 0.5 (ours: an unused muscle halves in ~6,900 episodes, an effect
visible within the paper's 8,500).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Adaptation:
    """Parameters of the adaptation law (see the module docstring)."""

    lambda0: float = 2000.0
    strain_coefficient: float = 1.0e-6
    force_coefficient: float = 4.0e-8
    cap: float = 2.0
    atrophy: bool = False
    """Atrophy from disuse on (see the module docstring)."""
    atrophy_rate: float = 1.0e-4
    """delta: fraction of the ceiling an unused muscle loses per episode [1/episode]."""
    atrophy_floor: float = 0.5
    """Lowest ceiling atrophy leads to [x lambda_0]."""

    def __post_init__(self):
        if not (0.0 <= self.atrophy_rate < 1.0):
            raise ValueError(f"atrophy_rate must lie in [0, 1) per episode, got {self.atrophy_rate!r}")
        if not (0.0 < self.atrophy_floor <= 1.0):
            raise ValueError(f"atrophy_floor must lie in (0, 1] x lambda_0, got {self.atrophy_floor!r}")

    @classmethod
    def from_config(cls, config, *, atrophy: bool = False) -> "Adaptation":
        """From a :class:`~warpworm.worm.LatticeWormConfig` (``atrophy``: switch atrophy on)."""
        return cls(
            config.force_ceiling,
            config.strain_coefficient,
            config.force_coefficient,
            config.force_ceiling_cap,
            bool(atrophy),
            config.atrophy_rate,
            config.atrophy_floor,
        )

    def update(self, ceilings, strain, force, *, adaptive=True, stable=True, use=None) -> np.ndarray:
        """New ceilings ``(..., muscles)`` [Pa] after an episode with largest |strain| ``strain`` and
        force ``force`` = A lambda [Pa] per muscle, and (with atrophy on) each muscle's use ``use`` in
        [0, 1] (its activation). Rows where ``adaptive`` or ``stable`` is false are returned unchanged."""
        lam = np.asarray(ceilings, dtype=np.float64)
        alpha = 1.0 + self.strain_coefficient * np.abs(strain) + self.force_coefficient * np.abs(force)
        if self.atrophy:
            if use is None:
                raise ValueError("atrophy needs each muscle's use in the episode (use=activation in [0, 1])")
            u = np.clip(np.asarray(use, dtype=np.float64), 0.0, 1.0)
            new = np.clip(
                alpha * (1.0 - self.atrophy_rate * (1.0 - u)) * lam,
                self.atrophy_floor * self.lambda0,
                self.cap * self.lambda0,
            )
        else:
            new = np.minimum(alpha * lam, self.cap * self.lambda0)
        keep = ~(np.asarray(adaptive, bool) & np.asarray(stable, bool))
        keep = np.broadcast_to(np.reshape(keep, keep.shape + (1,) * (lam.ndim - keep.ndim)), lam.shape)
        with np.errstate(invalid="ignore"):
            return np.where(keep | ~np.isfinite(new), lam, new)
