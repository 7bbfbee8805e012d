"""Every kernel compiles for CUDA, also on a machine without a GPU (CI).

Warp's wheel carries NVRTC, so the CUDA code generated from our kernels can be compiled ahead of
time to PTX with no driver present: sm_75 (Turing, the oldest the CUDA 13 toolkit of PyPI's
warp-lang >= 1.18 targets) and sm_90 (H100/H200); with warp-lang 1.17 (CUDA 12.9, the V100 install)
also sm_70.
This catches CUDA-only code-generation errors in the kernels, which the CPU tests cannot; the CUDA
*numerics* are checked by the ``cuda`` variants of the other tests where a GPU is present. The
one-launch episode kernel is built per model, in a module of its own, and is compiled here for the
worm.
"""

import pytest
import warp as wp

from warpworm.compat import cuda_toolkit_version
from warpworm.kernels import all_kernels, linalg_funcs

#: sm_75 (Turing) and sm_90 (Hopper) always; sm_70 (V100) where this Warp is a CUDA 12 build
#: (PyPI's warp-lang 1.17: CUDA 12.9, which still targets Volta), which the CI's second pass runs
ARCHS = ([70] if cuda_toolkit_version() < (13, 0) else []) + [75, 90]


def _build_device() -> str:
    """Where to build the worm whose kernel is compiled: the CPU, or a GPU where this Warp has no
    CPU compiler (a GPU-only install)."""
    return "cpu" if wp.is_cpu_available() else str(wp.get_cuda_devices()[0])


def _episode_ptx(solver, arch: int, out_dir) -> str:
    """The PTX text of ``solver``'s episode kernel compiled for ``sm_<arch>`` into ``out_dir``."""
    module = solver._episode.module
    module.options["block_dim"] = solver.block_dim
    paths = wp.compile_aot_module(module, arch=arch, module_dir=out_dir, use_ptx=True)
    ptx = [p for p in paths if p.suffix == ".ptx"]
    assert ptx, f"no PTX written for the episode kernel (sm_{arch}): {paths}"
    return ptx[0].read_text()


@pytest.mark.parametrize("arch", ARCHS)
def test_every_kernel_compiles_to_ptx(dtype, arch, tmp_path):
    all_kernels(dtype)
    name = linalg_funcs(dtype).module
    module = wp.get_module(name)
    paths = wp.compile_aot_module(module, arch=arch, module_dir=tmp_path, use_ptx=True)
    ptx = [p for p in paths if p.suffix == ".ptx"]
    assert ptx, f"no PTX written for {name} (sm_{arch}): {paths}"
    text = ptx[0].read_bytes()
    for kernel in (
        b"rod_substep",
        b"dynamic_step",
        b"substep_loads",
        b"element_loads",
        b"voronoi_loads",
        b"pair_forces",
        b"element_pair_couples",
        b"kinematic_half_step",
        b"flag_nonfinite",
        b"reset_worlds",
        b"pack_readback",
        b"muscle_torque_couples",
        b"advance_time",
        b"plane_contact_forces",
        b"add_contact_to_nodes",
        b"add_contact_couples",
        b"plane_static_friction",
        b"add_static_to_nodes",
        b"rod_substep_on_plane",
    ):
        assert b".entry " in text and kernel in text, f"{kernel.decode()} missing from {ptx[0].name}"


@pytest.mark.parametrize("arch", ARCHS)
def test_the_episode_kernel_compiles_to_ptx_within_its_shared_memory_estimate(dtype, arch, tmp_path):
    """The worm's one-launch episode kernel: its PTX entry with the block size as its launch bound,
    and Warp's own shared-memory request for it (the module metadata) within the estimate that
    :func:`warpworm.solver.choose_path` compares with the device's limit."""
    import json

    from warpworm.solver import episode_shared_bytes
    from warpworm.worm import build_lattice_worm

    worm = build_lattice_worm(num_worlds=1, dtype=dtype, device=_build_device())
    solver = worm.solver(path="episode")
    text = _episode_ptx(solver, arch, tmp_path)
    assert ".entry block_episode" in text and f".maxntid {solver.block_dim}, 1, 1" in text
    meta = json.loads(next(tmp_path.glob("*.meta")).read_text())
    requested = [v for k, v in meta.items() if k.endswith("_cuda_kernel_forward_smem_bytes")]
    assert len(requested) == 1
    # the estimate adds STATIC_SHARED_BYTES (4 KB) for the kernel's static shared memory (2.4-3.4 KB measured)
    assert requested[0] + 3408 <= episode_shared_bytes(worm.model) <= requested[0] + 4096


@pytest.mark.parametrize("plane", [False, True], ids=["torques", "torques+plane"])
@pytest.mark.parametrize("arch", ARCHS)
def test_the_episode_kernel_with_muscle_torques_compiles_to_ptx(dtype, arch, plane, tmp_path):
    """A rod with muscle torques (the continuum snake's), and with a ground plane with kinetic and
    static friction: the episode kernel's variants with their shared tiles compile, within their
    shared-memory estimates."""
    import json

    import numpy as np

    from warpworm import RodAssemblyBuilder, RodSolver, straight_rod_nodes
    from warpworm.solver import episode_shared_bytes

    b = RodAssemblyBuilder()
    rod = b.add_rod(straight_rod_nodes(0.35, 50), radius=0.00385, density=1000.0, youngs_modulus=1e6)
    b.add_muscle_torques(
        rod,
        b_coeff=[3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3],
        period=2.0,
        wave_number=2 * np.pi,
        ramp_up_time=2.0,
        direction=[0.0, 1.0, 0.0],
        with_spline=True,
    )
    if plane:
        b.add_ground_plane(
            [0, 0, 0], [0, 1, 0], stiffness=1.0, damping=1e-6, kinetic_friction=(1, 1.5, 2), static_friction=(1, 1, 1)
        )
    model = b.finalize(dtype=dtype, device=_build_device())
    solver = RodSolver(model, dt=5e-5, path="episode")
    text = _episode_ptx(solver, arch, tmp_path)
    assert ".entry block_episode" in text
    meta = json.loads(next(tmp_path.glob("*.meta")).read_text())
    requested = [v for k, v in meta.items() if k.endswith("_cuda_kernel_forward_smem_bytes")]
    assert len(requested) == 1 and requested[0] + 3408 <= episode_shared_bytes(model) <= requested[0] + 4096


@pytest.mark.parametrize("arch", ARCHS)
def test_the_episode_kernel_takes_a_blocks_per_sm_launch_bound(arch, tmp_path):
    """``RodSolver(blocks_per_sm=2)``: the episode kernel's PTX asks the compiler for 2 resident
    blocks per multiprocessor besides the block size (``.minnctapersm 2``); the default asks for none."""
    from warpworm.worm import build_lattice_worm

    worm = build_lattice_worm(num_worlds=1, device=_build_device())
    texts = {}
    for blocks in (1, 2):
        solver = worm.solver(path="episode", blocks_per_sm=blocks)
        texts[blocks] = _episode_ptx(solver, arch, tmp_path / f"b{blocks}")
        assert f".maxntid {solver.block_dim}, 1, 1" in texts[blocks]
    assert ".minnctapersm 2" in texts[2] and ".minnctapersm" not in texts[1]
