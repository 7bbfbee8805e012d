"""Device code of warpworm: Warp kernels and ``@wp.func`` helpers only.

Nothing here allocates memory or decides launch order; that is the host side's job
(:mod:`warpworm.solver`). Every kernel exists once per floating-point precision and is
built by a cached factory, e.g. ``rod_kernels(wp.float64)``, so float32 and float64 share
one code path and compile into one Warp module per precision.

Files (one room each):

- :mod:`.linalg`     -- vector/matrix types and the rotation maps (PyElastica's conventions)
- :mod:`.rod`        -- Cosserat-rod geometry, strains, internal forces and couples
- :mod:`.joints`     -- node-pair forces (spring-damper joints, muscles), rotational springs
- :mod:`.fatigue`    -- muscle fatigue: the capacity that scales a muscle's tension, and its law
- :mod:`.loads`      -- the fused per-substep load pass (elements + Voronoi points + pairs)
- :mod:`.torques`    -- muscle torques: a travelling wave of couples along a rod (PyElastica's)
- :mod:`.contact`    -- ground contact: a rod's elements against a plane (PyElastica's RodPlaneContact)
- :mod:`.integrate`  -- position-Verlet half steps, boundary conditions, analytic damping
- :mod:`.observe`    -- per-world reductions (the finite-state check)
- :mod:`.episode`    -- masked per-world resets and the packed per-step readback of a task
- :mod:`.block_episode` -- a whole ``step(k)`` in one launch: one block per world, state in shared memory
- :mod:`.shared_write`  -- a shared-tile store without a barrier, and the block barrier, for the phases above
- :mod:`.model_arrays`  -- the model's constant arrays as three ``@wp.struct`` kernel arguments

Installed from a wheel this package is ``warpworm.kernels``; in a source checkout the
top-level ``kernels/`` folder is attached under that name by ``warpworm/__init__.py``.
"""

from types import SimpleNamespace

from .contact import contact_kernels
from .episode import episode_kernels
from .fatigue import fatigue_kernels
from .integrate import integrate_kernels
from .joints import joint_kernels
from .linalg import linalg_funcs, wp_dtype
from .loads import load_kernels
from .observe import observe_kernels
from .rod import rod_kernels
from .torques import torque_kernels


def all_kernels(dtype) -> SimpleNamespace:
    """Define every kernel of one precision before any is launched, so that precision's Warp
    module is hashed and compiled once (defining a kernel later would force a rebuild)."""
    return SimpleNamespace(
        rod=rod_kernels(dtype),
        joints=joint_kernels(dtype),
        fatigue=fatigue_kernels(dtype),
        loads=load_kernels(dtype),
        integrate=integrate_kernels(dtype),
        observe=observe_kernels(dtype),
        episode=episode_kernels(dtype),
        torques=torque_kernels(dtype),
        contact=contact_kernels(dtype),
    )


__all__ = [
    "all_kernels",
    "contact_kernels",
    "episode_kernels",
    "fatigue_kernels",
    "integrate_kernels",
    "joint_kernels",
    "linalg_funcs",
    "load_kernels",
    "observe_kernels",
    "rod_kernels",
    "torque_kernels",
    "wp_dtype",
]
