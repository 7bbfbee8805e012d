"""One entry of a model array, read straight from its data pointer.

``arr[i]`` in a Warp kernel wraps a negative index as Python does (``if (i < 0) i += shape[0]``)
and scales the index by the array's runtime stride: per read, the array's shape, stride and data
pointer come from the kernel's parameter space and three integer instructions precede the load.
The substep's phases read the model's arrays (rest values, stiffnesses, masses, topology) tens of
times per thread and substep; in the one-launch episode kernel those reads' constant loads and
index arithmetic were a large share of the instructions it ran (Nsight Compute's per-instruction
counts, docs/performance.md).

:func:`array_entry_funcs` ``(dtype).entry(arr, i)`` is ``arr.data[i]``: the same value as ``arr[i]``
for the contiguous 1-D arrays the model packs (:mod:`warpworm.builder` uploads every model array
contiguous) and an index ``0 <= i < len(arr)``, which every model index is; no wrap, no stride.
Overloaded for int32 and the precision's scalar, 3-vector and 3x3-matrix arrays. It takes arrays
only: a ``wp.func_native`` overload for a shared tile of any shape (``shape=Any``) returns no value
in Warp's code generation, so one world's rows that may be shared tiles are still read as ``t[i]``.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs

#: ``arr[i]`` of a contiguous 1-D array with 0 <= i < len(arr): the element at the data pointer + i
_ENTRY = "return arr.data[i];\n"


@functools.cache
def array_entry_funcs(dtype) -> SimpleNamespace:
    """``entry(arr, i)`` for one precision: ``arr[i]`` of a contiguous 1-D model array of int32,
    scalars, 3-vectors or 3x3 matrices, for 0 <= i < len(arr) (one overloaded function)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33

    @wp.func_native(_ENTRY)
    def entry(arr: wp.array(dtype=wp.int32), i: wp.int32) -> wp.int32:
        """``arr[i]`` of a contiguous int32 array, 0 <= i < len(arr)."""
        ...

    @wp.func_native(_ENTRY)
    def entry(arr: wp.array(dtype=scalar), i: wp.int32) -> scalar:  # noqa: F811
        """``arr[i]`` of a contiguous array of scalars, 0 <= i < len(arr)."""
        ...

    @wp.func_native(_ENTRY)
    def entry(arr: wp.array(dtype=vec3), i: wp.int32) -> vec3:  # noqa: F811
        """``arr[i]`` of a contiguous array of 3-vectors, 0 <= i < len(arr)."""
        ...

    @wp.func_native(_ENTRY)
    def entry(arr: wp.array(dtype=mat33), i: wp.int32) -> mat33:  # noqa: F811
        """``arr[i]`` of a contiguous array of 3x3 matrices, 0 <= i < len(arr)."""
        ...

    return SimpleNamespace(entry=entry)


__all__ = ["array_entry_funcs"]
