"""Exercise-driven muscle adaptation between episodes (paper section 2.3).

    lambda_i = min(alpha_i lambda_{i-1}, cap lambda_0),  alpha_i = 1 + beta |eps_{i-1}| + gamma |F_{i-1}|

per muscle, with eps the muscle's largest |strain| in the previous episode and F = A lambda its
force in the units of lambda (Pa). Defaults: beta = 1e-6, gamma = 4e-8 1/Pa, lambda_0 = 2000 Pa,
cap = 2 (from the worm's config). An **unstable episode (the worm went non-finite) leaves lambda
unchanged**: its strain record is meaningless (NaN) and the muscle is not credited with exercise
from a simulation that failed. Non-adaptive worms keep lambda_0 for ever.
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

    @classmethod
    def from_config(cls, config) -> "Adaptation":
        """From a :class:`~warpworm.worm.LatticeWormConfig`."""
        return cls(config.force_ceiling, config.strain_coefficient, config.force_coefficient, config.force_ceiling_cap)

    def update(self, ceilings, strain, force, *, adaptive=True, stable=True) -> np.ndarray:
        """New ceilings ``(..., muscles)`` [Pa] after an episode with largest |strain| ``strain`` and
        force ``force`` = A lambda [Pa] per muscle. Rows where ``adaptive`` or ``stable`` is false are
        returned unchanged."""
        lam = np.asarray(ceilings, dtype=np.float64)
        alpha = 1.0 + self.strain_coefficient * np.abs(strain) + self.force_coefficient * np.abs(force)
        new = np.minimum(alpha * lam, self.cap * self.lambda0)
        keep = ~(np.asarray(adaptive, bool) & np.asarray(stable, bool))
        keep = np.broadcast_to(np.reshape(keep, keep.shape + (1,) * (lam.ndim - keep.ndim)), lam.shape)
        with np.errstate(invalid="ignore"):
            return np.where(keep | ~np.isfinite(new), lam, new)
