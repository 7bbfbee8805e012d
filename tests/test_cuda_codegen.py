"""Every kernel compiles for CUDA, also on a machine without a GPU (CI).

Warp's wheel carries NVRTC, so the CUDA code generated from our kernels can be compiled ahead of
time to PTX with no driver present: sm_75 (Turing, the oldest the CUDA 13 toolkit of the PyPI
wheels targets; V100s, sm_70, need Warp's +cu12 wheel, see README) and sm_90 (H100/H200).
This catches CUDA-only code-generation errors in the kernels, which the CPU tests cannot; the CUDA
*numerics* are checked by the ``cuda`` variants of the other tests where a GPU is present.
"""

import pytest
import warp as wp

from warpworm.kernels import all_kernels, linalg_funcs


@pytest.mark.parametrize("arch", [75, 90])
def test_every_kernel_compiles_to_ptx(dtype, arch, tmp_path):
    all_kernels(dtype)
    name = linalg_funcs(dtype).module
    module = wp.get_module(name)
    paths = wp.compile_aot_module(module, arch=arch, module_dir=tmp_path, use_ptx=True)
    ptx = [p for p in paths if p.suffix == ".ptx"]
    assert ptx, f"no PTX written for {name} (sm_{arch}): {paths}"
    text = ptx[0].read_bytes()
    for kernel in (b"rod_substep", b"dynamic_step", b"substep_loads", b"element_loads", b"voronoi_loads",
                   b"pair_forces", b"element_pair_couples", b"kinematic_half_step", b"flag_nonfinite",
                   b"reset_worlds", b"pack_readback"):
        assert b".entry " in text and kernel in text, f"{kernel.decode()} missing from {ptx[0].name}"
