"""What a compiled CUDA kernel of warpworm uses on the device: registers, spills, shared memory,
resident blocks per multiprocessor. Read from the CUDA driver (``cuFuncGetAttribute``,
``cuOccupancyMaxActiveBlocksPerMultiprocessor``) for the kernel Warp loaded, so the numbers are
the ones the launch gets; for benchmarks and reports (``scripts/bench_worm.py``).
"""

from __future__ import annotations

import ctypes
import ctypes.util

import warp as wp

from .solver import RodSolver

#: CUfunction_attribute values (cuda.h)
_ATTRIBUTES = {
    "max_threads_per_block": 0,
    "static_shared_bytes": 1,
    "local_bytes_per_thread": 3,
    "registers_per_thread": 4,
    "binary_version": 6,
}
#: 32-bit registers per multiprocessor and shared memory per block of an NVIDIA V100 (sm_70), the
#: oldest GPU the design card names (NVIDIA Volta tuning guide)
V100_REGISTERS_PER_SM = 65536
V100_SHARED_BYTES_PER_BLOCK = 96 * 1024


def _libcuda():
    name = ctypes.util.find_library("cuda") or "libcuda.so.1"
    return ctypes.CDLL(name)


def _cu_function(kernel, device, block_dim: int):
    """The CUfunction handle Warp loaded for ``kernel`` at ``block_dim`` on ``device``."""
    module = kernel.module
    for (context, dim), module_exec in module.execs.items():
        if context == device.context and dim == block_dim:
            return module_exec.get_kernel_hooks(kernel)
    raise RuntimeError(f"{kernel.key} is not loaded on {device} with block_dim {block_dim}")


def episode_kernel_resources(solver: RodSolver) -> dict:
    """Registers, spills and shared memory of ``solver``'s episode kernel on its CUDA device (run
    one ``step`` first so it is loaded), the resident blocks per multiprocessor, and whether the
    block fits a V100 (shared memory per block and registers per block)."""
    if solver.path != "episode":
        raise ValueError(f"the solver runs path {solver.path!r}, not the episode kernel")
    device = wp.get_device(solver.model.device)
    if not device.is_cuda:
        raise ValueError("kernel resources are read from the CUDA driver: the solver must be on a CUDA device")
    hooks = _cu_function(solver._episode, device, solver.block_dim)
    func = ctypes.c_void_p(
        hooks.forward if isinstance(hooks.forward, int) else ctypes.cast(hooks.forward, ctypes.c_void_p).value
    )
    cuda = _libcuda()
    out = {}
    for name, attr in _ATTRIBUTES.items():
        value = ctypes.c_int(0)
        if cuda.cuFuncGetAttribute(ctypes.byref(value), ctypes.c_int(attr), func) != 0:
            raise RuntimeError(f"cuFuncGetAttribute({name}) failed")
        out[name] = value.value
    dynamic = int(hooks.forward_smem_bytes)
    blocks = ctypes.c_int(0)
    if (
        cuda.cuOccupancyMaxActiveBlocksPerMultiprocessor(
            ctypes.byref(blocks), func, ctypes.c_int(solver.block_dim), ctypes.c_size_t(dynamic)
        )
        != 0
    ):
        raise RuntimeError("cuOccupancyMaxActiveBlocksPerMultiprocessor failed")
    shared = dynamic + out["static_shared_bytes"]
    regs_per_block = out["registers_per_thread"] * solver.block_dim
    out.update(
        block_dim=solver.block_dim,
        dynamic_shared_bytes=dynamic,
        shared_bytes_per_block=shared,
        blocks_per_sm=blocks.value,
        warps_per_sm=blocks.value * solver.block_dim // 32,
        registers_per_block=regs_per_block,
        dtype=str(wp.dtype_to_numpy(solver.model.dtype).__name__),
        fits_v100_shared=shared <= V100_SHARED_BYTES_PER_BLOCK,
        fits_v100_registers=regs_per_block <= V100_REGISTERS_PER_SM,
    )
    return out


__all__ = ["V100_REGISTERS_PER_SM", "V100_SHARED_BYTES_PER_BLOCK", "episode_kernel_resources"]
