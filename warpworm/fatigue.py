"""Muscle fatigue parameters and the closed form of the fatigue law (host side).

Each muscle of each world has a capacity f in (0, 1] that scales its tension, F = A f lambda pi r^2
(A its activation, lambda its force ceiling [Pa], r its radius [m]), and evolves by

    df/dt = -A f / tau_f + (1 - A) (1 - f) / tau_r

within every substep, in the kernels (:mod:`warpworm.kernels.fatigue`), and at rest (A = 0) over
``rest_interval`` seconds between two episodes of the task. It starts at 1 with every new
experiment. This is the fatigue/recovery core of the three-compartment model of Xia and Frey Law
(2008) reduced to one state (the "active" and "resting" compartments merged): a used muscle loses
capacity with the fatigue time tau_f, a resting one regains it with the recovery time tau_r.
Defaults and their sources: ``assets/lattice_worm.toml`` ``[fatigue]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MuscleFatigue:
    """Parameters of the fatigue law (module docstring)."""

    fatigue_time: float = 10.0
    """tau_f [s]: a fully active muscle (A = 1) loses capacity as exp(-t / tau_f)."""
    recovery_time: float = 3.333
    """tau_r [s]: a resting muscle (A = 0) regains it as 1 - (1 - f0) exp(-t / tau_r)."""
    rest_interval: float = 1.0
    """Rest between two episodes of the task [s] (A = 0 for that long)."""

    def __post_init__(self):
        for name in ("fatigue_time", "recovery_time"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise ValueError(f"fatigue: {name} must be a positive finite number of seconds, got {v!r}")
        v = self.rest_interval
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"fatigue: rest_interval must be >= 0 s and finite, got {v!r}")

    @classmethod
    def from_config(cls, config) -> "MuscleFatigue":
        """From a :class:`~warpworm.worm.LatticeWormConfig`'s ``fatigue_*`` fields."""
        return cls(config.fatigue_time, config.recovery_time, config.rest_interval)

    def capacity_after(self, capacity, activation, t) -> np.ndarray:
        """The capacity [-] after ``t`` seconds at constant ``activation`` from ``capacity`` (the
        closed-form solution of the law; arrays broadcast), float64."""
        f0 = np.asarray(capacity, dtype=np.float64)
        a = np.clip(np.asarray(activation, dtype=np.float64), 0.0, 1.0)
        rate = a / self.fatigue_time + (1.0 - a) / self.recovery_time
        f_inf = (1.0 - a) / self.recovery_time / rate
        return f_inf + (f0 - f_inf) * np.exp(-rate * np.asarray(t, dtype=np.float64))

    def after_rest(self, capacity) -> np.ndarray:
        """The capacity after the rest interval between episodes (A = 0)."""
        return self.capacity_after(capacity, 0.0, self.rest_interval)


__all__ = ["MuscleFatigue"]
