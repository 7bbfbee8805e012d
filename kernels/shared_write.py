"""A write into a shared-memory tile without a block barrier, and the block barrier on its own.

``wp.tile_scatter_masked(t, i, value, mask)`` stores ``value`` at ``t[i]`` where ``mask`` is true
and then waits for the whole block (Warp's ``WP_TILE_SYNC()``, ``__syncthreads()`` on CUDA): one
barrier per write. A kernel whose threads write several tiles in one phase and read them only in
the next needs one barrier per phase, not per write. Here the two halves are apart:

- :func:`shared_write_funcs` ``(dtype).tile_write(t, i, value, mask)``: the store of
  ``tile_scatter_masked`` -- ``if (mask) t.data(wp::tile_coord(i)) = value;`` in Warp's
  ``native/tile.h`` (1.17 and 1.20), the shared tile's ``data`` being its pointer into shared memory
  with the tile's layout -- and nothing else. Lanes with ``mask`` false write nothing. Overloaded
  for the precision's scalar, 3-vector and 3x3-matrix tiles of any 1-D shape. ``t`` must be a shared
  tile (a register tile has no ``data`` to call: the C++ does not compile).
- :func:`block_barrier`: ``WP_TILE_SYNC()``, the barrier Warp's tile functions end with:
  ``__syncthreads()`` on CUDA; on the CPU a no-op where a block runs as one lane, and the switch to
  the block's next lane with Warp's cooperative CPU blocks (``wp.config.enable_cpu_blocks``,
  Warp >= 1.18), so the CPU runs every barrier the GPU does.

Two more block-level pieces the episode kernel needs beside them: :func:`block_threads`, the
block size as the compiled constant ``WP_TILE_BLOCK_DIM`` (``wp.block_dim()`` is ``blockDim.x``, a
run-time value, on CUDA), and :func:`fresh_index`, an integer through a volatile move, so that
addresses computed from it after a long loop are not kept live (or spilled) from before it.

A kernel using them calls :func:`block_barrier` once at the end of each phase whose writes another
thread reads (or whose reads another thread's next write would clobber); where a phase writes a
tile that the same phase reads at another thread's index, it needs a barrier before the write too.
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .linalg import linalg_funcs

#: the store of ``wp.tile_scatter_masked`` (Warp's native/tile.h), without its ``WP_TILE_SYNC()``
_WRITE = "if (mask) t.data(wp::tile_coord(i)) = value;\n"
#: Warp's block barrier: ``__syncthreads()`` on CUDA, the next lane (or nothing) on the CPU
_BARRIER = "WP_TILE_SYNC();\n"
#: the block size the module was compiled for (Warp compiles a module per block size)
_BLOCK_THREADS = "return WP_TILE_BLOCK_DIM;\n"
#: the same integer, through a volatile move the CUDA compiler cannot see through
_FRESH_INDEX = """#if defined(__CUDA_ARCH__)
int fresh;
asm volatile("mov.b32 %0, %1;" : "=r"(fresh) : "r"(i));
return fresh;
#else
return i;
#endif
"""


@wp.func_native(_BARRIER)
def block_barrier():
    """Wait until every thread of the block has reached this barrier: their shared-memory writes
    before it are then visible to every thread after it (``__syncthreads()`` on CUDA)."""
    ...


@wp.func_native(_BLOCK_THREADS)
def block_threads() -> wp.int32:
    """The threads of a block as compiled: ``wp.block_dim()`` for a kernel launched with
    ``wp.launch_tiled`` (Warp builds a module per block size: ``blockDim.x`` on CUDA; on the CPU 1,
    or the cooperative block's lanes), but a compile-time constant, so loops over a block's share
    of nodes and elements have constant trip counts the compiler resolves."""
    ...


@wp.func_native(_FRESH_INDEX)
def fresh_index(i: wp.int32) -> wp.int32:
    """``i``, through a move the CUDA compiler cannot see through: addresses computed from it are
    computed anew where it is called, not kept (or spilled) from an earlier use of ``i`` -- the
    episode kernel's store after its substep loop reuses none of the load's addresses from before
    it. On the CPU ``i`` itself."""
    ...


@functools.cache
def shared_write_funcs(dtype) -> SimpleNamespace:
    """``tile_write(t, i, value, mask)`` for one precision: ``t[i] = value`` where ``mask``, with no
    barrier, on a shared tile of scalars, 3-vectors or 3x3 matrices (one overloaded function)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33

    @wp.func_native(_WRITE)
    def tile_write(t: wp.tile(dtype=scalar, shape=Any), i: wp.int32, value: scalar, mask: wp.bool):
        """``t[i] = value`` where ``mask`` (a shared tile of scalars), no barrier."""
        ...

    @wp.func_native(_WRITE)
    def tile_write(t: wp.tile(dtype=vec3, shape=Any), i: wp.int32, value: vec3, mask: wp.bool):  # noqa: F811
        """``t[i] = value`` where ``mask`` (a shared tile of 3-vectors), no barrier."""
        ...

    @wp.func_native(_WRITE)
    def tile_write(t: wp.tile(dtype=mat33, shape=Any), i: wp.int32, value: mat33, mask: wp.bool):  # noqa: F811
        """``t[i] = value`` where ``mask`` (a shared tile of 3x3 matrices), no barrier."""
        ...

    return SimpleNamespace(
        tile_write=tile_write, block_barrier=block_barrier, block_threads=block_threads, fresh_index=fresh_index
    )


__all__ = ["block_barrier", "block_threads", "fresh_index", "shared_write_funcs"]
