"""Muscle torques: PyElastica 1.0's ``MuscleTorques`` (``elastica/external_forces.py``), a travelling
wave of couples along a rod, as ``@wp.func`` bodies and the kernels of the per-element passes.

Element j carries the wave's sample k = N-1-j of its rod (PyElastica lays the wave out tail to
head): at time t the lab couple ``tau_j = d min(1, t / t_ramp) beta_j sin(omega t - k s_j + phi)``
(direction d, amplitude beta_j, arc length s_j: the ``torque_*`` entries of
:data:`~.model_arrays.MODEL_ARRAYS`); element j takes ``+Q_j tau_j`` (j > 0 of its rod) and then
``-Q_j tau_{j+1}`` (j < N-1): both in element j's own frame, exactly as PyElastica adds and
subtracts them (``director_collection[..., :-1] @ torque[..., 1:]``). t is the
world's time at the force evaluation of a substep: ``State.time + (i + 1/2) dt`` for substep i
of a ``step(k)`` call (PositionVerlet evaluates forces after its first half drift).
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .linalg import linalg_funcs
from .model_arrays import model_structs


@functools.cache
def torque_kernels(dtype) -> SimpleNamespace:
    """The muscle-torque functions and kernels for one precision."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    RodArrays = model_structs(dtype).RodArrays

    @wp.func
    def load_time(time0: scalar, substep: wp.int32, dt: scalar):
        """The time of substep ``substep``'s force evaluation [s], from the call's start ``time0``."""
        return time0 + (scalar(substep) + scalar(0.5)) * dt

    @wp.func
    def muscle_torque(rods: RodArrays, k: wp.int32, t: scalar, amplitude: scalar, wave_number: scalar):
        """The lab couple [N m] of the wave sample element k carries, at time t."""
        ramp = wp.min(scalar(1.0), t / rods.torque_ramp_up_time[k])
        phase = rods.torque_angular_frequency[k] * t - wave_number * rods.torque_s[k] + rods.torque_phase[k]
        return rods.torque_direction[k] * (ramp * amplitude * wp.sin(phase))

    @wp.func
    def muscle_torque_couple(rods: RodArrays, j: wp.int32, Q: Any, t: scalar, amplitude: Any, wave_number: Any):
        """The muscle-torque couple on element j in its frame [N m]: +Q_j tau_j - Q_j tau_{j+1}
        (the terms its rod has). ``Q``, ``amplitude``, ``wave_number``: one world's rows."""
        c = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        if rods.torque_first[j] != 0:
            c = c + Q[j] * muscle_torque(rods, j, t, amplitude[j], wave_number[j])
        if rods.torque_next[j] != 0:
            c = c - Q[j] * muscle_torque(rods, j + 1, t, amplitude[j + 1], wave_number[j + 1])
        return c

    @wp.kernel(enable_backward=False, module=la.module)
    def muscle_torque_couples(
        substep: wp.int32,
        dt: scalar,
        rods: RodArrays,
        time: wp.array(dtype=scalar),
        Q: wp.array2d(dtype=mat33),
        amplitude: wp.array2d(dtype=scalar),
        wave_number: wp.array2d(dtype=scalar),
        couple_ext: wp.array2d(dtype=vec3),
        couple_out: wp.array2d(dtype=vec3),
    ):
        """``couple_out = couple_ext + muscle torque couple`` of every element at substep ``substep``."""
        w, j = wp.tid()
        t = load_time(time[w], substep, dt)
        couple_out[w, j] = couple_ext[w, j] + muscle_torque_couple(rods, j, Q[w], t, amplitude[w], wave_number[w])

    @wp.kernel(enable_backward=False, module=la.module)
    def advance_time(time: wp.array(dtype=scalar), substeps: wp.int32, dt: scalar):
        """Every world's time after a ``step(k)`` call of ``substeps`` substeps of ``dt``."""
        w = wp.tid()
        time[w] = time[w] + scalar(substeps) * dt

    return SimpleNamespace(
        load_time=load_time,
        muscle_torque=muscle_torque,
        muscle_torque_couple=muscle_torque_couple,
        muscle_torque_couples=muscle_torque_couples,
        advance_time=advance_time,
    )


__all__ = ["torque_kernels"]
