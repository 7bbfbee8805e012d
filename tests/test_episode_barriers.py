"""The episode kernel waits for its block only where the data needs it: its block barriers counted
in the compiled PTX, for CI without a GPU.

Each phase of a substep (``kernels/block_episode.py``) writes its shared tiles without a barrier
(``kernels/shared_write.py``'s ``tile_write``) and ends with one ``block_barrier()`` where the next
phase reads another thread's writes: 2 per substep for the reach worm (after the loads, after the
kick), with or without fatigue (its capacities are advanced in the kick's phase), 3 with a ground
plane (after its contact phase), 5 with the plane's static friction (after the first node phase and
after the static phase). Before, every write was a ``wp.tile_scatter_masked``, which ends with a
barrier: 13 per substep for the worm (sm_75 and sm_90, Warp 1.17 and 1.20), 16 for the continuum
snake, 21 with static friction. The PTX is parsed by ``scripts/kernel_registers.py``
(:func:`ptx_barriers`), which also reports registers, stack frame and, where ``cuobjdump`` is
installed, the SASS barriers and local-memory traffic.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from warpworm import RodSolver
from warpworm.compat import cuda_toolkit_version
from warpworm.kernels.shared_write import shared_write_funcs

#: sm_75 and sm_90 always; sm_70 where this Warp is a CUDA 12 build (as tests/test_cuda_codegen.py)
ARCHS = ([70] if cuda_toolkit_version() < (13, 0) else []) + [75, 90]
VARIANTS = ["worm", "worm_fatigue", "snake", "plane_static"]


def _kernel_registers():
    path = Path(__file__).resolve().parents[1] / "scripts" / "kernel_registers.py"
    spec = importlib.util.spec_from_file_location("kernel_registers", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


kr = _kernel_registers()


def _build_device() -> str:
    return "cpu" if wp.is_cpu_available() else str(wp.get_cuda_devices()[0])


@pytest.fixture(scope="module")
def solvers() -> dict:
    """The float32 episode solver of each variant, built once (``get(variant)``)."""
    cache = {}

    def get(variant: str):
        if variant not in cache:
            cache[variant] = kr.episode_solver(variant, "float32", _build_device())
        return cache[variant]

    return get


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("arch", ARCHS)
def test_a_substep_of_the_episode_kernel_passes_one_barrier_per_phase(solvers, variant, arch, tmp_path):
    """In the PTX: the substep loop holds at most the variant's phase barriers, none of them in a
    loop nested in it (they run once per substep, not once per element trip), and the whole kernel
    no more than those, the state load's and the opening drift's, and the two of Warp's ``tile_zeros``
    of the strain record's stand-in (a model without muscles). Before the per-thread state load and
    store, Warp's ``tile_load``, ``tile_store`` and ``tile_zeros`` added 26 more for the worm (30, now 4)."""
    ptx = kr.compile_episode(solvers(variant), arch, tmp_path, ptx=True)
    counts = kr.ptx_barriers(ptx.read_text(errors="replace"))
    tiles = kr.shared_tile_count(next(tmp_path.glob("*.cu")).read_text())
    bound = kr.SUBSTEP_BARRIERS[variant]
    assert 1 <= counts["substep_loop"] <= bound, f"{variant}, sm_{arch}: {counts}, at most {bound} per substep"
    assert counts["nested"] == 0, f"{variant}, sm_{arch}: barriers inside a phase's loop: {counts}"
    assert counts["kernel"] <= 2 + 2 + bound, f"{variant}, sm_{arch}: {counts}, {tiles} shared tiles"


#: the stack frame [bytes per thread] of the worm's float32 episode kernel at most: the local array of
#: sinf/cosf's slow-path argument reduction (28 B) and a few spilled values. It was 312 B on sm_90 (96
#: registers, 72 STL / 227 LDL), when tile_load/tile_store's per-thread offsets stayed live across the
#: substep loop, with Warp's grid-stride loop around it; 48 B now (sm_70 and sm_90, Warp 1.17).
STACK_FRAME_BOUND = 64


@pytest.mark.parametrize("arch", ARCHS)
def test_the_worms_float32_episode_kernel_keeps_a_small_stack_frame(solvers, arch, tmp_path):
    """From the cubin's attributes: the worm's episode kernel in float32 (576 threads, so at most 96
    registers each) spills only a few values."""
    cubin = kr.compile_episode(solvers("worm"), arch, tmp_path, ptx=False)
    resources = kr.cubin_resources(kr.elf_sections(cubin.read_bytes()))
    assert resources["stack_frame_bytes"] <= STACK_FRAME_BOUND, f"sm_{arch}: {resources}"


def test_the_ptx_parser_finds_the_substep_loop_and_the_barriers_nested_in_it():
    ptx = "\n".join(
        [
            "$L__BB0_1:",  # Warp's grid-stride loop
            "\tbar.sync \t0;",  # a tile load's
            "\tbar.sync \t0;",  # the opening drift's
            "$L__BB0_2:",  # the substep loop
            "$L__BB0_3:",  # a phase's loop over elements
            "\tst.shared.f32 \t[%r1], %f1;",
            "\t@%p1 bra \t$L__BB0_3;",
            "\tbarrier.sync \t0;",
            "\tbar.sync \t0;",
            "\t@%p2 bra \t$L__BB0_2;",
            "\t@%p3 bra \t$L__BB0_1;",
            "\tret;",
        ]
    )
    assert kr.ptx_barriers(ptx) == dict(kernel=4, substep_loop=2, nested=0)
    nested = ptx.replace("\tst.shared.f32 \t[%r1], %f1;", "\tbar.sync \t0;")
    assert kr.ptx_barriers(nested) == dict(kernel=5, substep_loop=3, nested=1)


BLOCK = wp.constant(64)
_sw = shared_write_funcs(wp.float32)
tile_write, block_barrier = _sw.tile_write, _sw.block_barrier


@wp.kernel(enable_backward=False, module="unique")
def _write_then_read_the_neighbour(
    values: wp.array2d(dtype=wp.float32),
    out: wp.array2d(dtype=wp.float32),
    out_vec: wp.array2d(dtype=wp.vec3),
    out_mat: wp.array2d(dtype=wp.mat33),
):
    w, lane = wp.tid()
    stride = wp.block_dim()
    s = wp.tile_zeros(shape=BLOCK, dtype=wp.float32, storage="shared")
    v = wp.tile_zeros(shape=BLOCK, dtype=wp.vec3, storage="shared")
    m = wp.tile_zeros(shape=BLOCK, dtype=wp.mat33, storage="shared")
    trips = (BLOCK + stride - 1) // stride
    for it in range(trips):  # every lane writes its own entries, every third one masked out
        i = wp.min(lane + it * stride, BLOCK - 1)
        on = lane + it * stride < BLOCK and i % 3 != 0
        x = values[w, i]
        tile_write(s, i, x, on)
        tile_write(v, i, wp.vec3(x, 2.0 * x, 3.0 * x), on)
        tile_write(m, i, wp.mat33(x, 0.0, 0.0, 0.0, x, 0.0, 0.0, 0.0, x), on)
    block_barrier()
    for it in range(trips):  # and reads its neighbour's, written by another lane
        i = lane + it * stride
        if i < BLOCK:
            k = (i + 1) % BLOCK
            out[w, i] = s[k]
            out_vec[w, i] = v[k]
            out_mat[w, i] = m[k]


def _run_neighbours(device: str) -> None:
    rng = np.random.default_rng(4)
    values = rng.uniform(1.0, 2.0, (2, 64)).astype(np.float32)
    a = wp.array(values, dtype=wp.float32, device=device)
    out = wp.zeros((2, 64), dtype=wp.float32, device=device)
    out_vec = wp.zeros((2, 64), dtype=wp.vec3, device=device)
    out_mat = wp.zeros((2, 64), dtype=wp.mat33, device=device)
    wp.launch_tiled(
        _write_then_read_the_neighbour, dim=(2,), inputs=[a, out, out_vec, out_mat], block_dim=64, device=device
    )
    k = (np.arange(64) + 1) % 64
    expected = np.where(k % 3 != 0, values[:, k], 0.0).astype(np.float32)
    np.testing.assert_array_equal(out.numpy(), expected)
    np.testing.assert_array_equal(out_vec.numpy(), expected[..., None] * np.float32([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(out_mat.numpy(), expected[..., None, None] * np.eye(3, dtype=np.float32))


def test_tile_write_writes_only_where_masked_in_and_the_barrier_publishes_it(device):
    """Every lane writes its entries of a scalar, a vector and a matrix tile (masked-out entries keep
    their zeros), one ``block_barrier()``, then reads its neighbour's entry, written by another lane."""
    _run_neighbours(device)


# Warp's cooperative CPU blocks came after 1.17 (the oldest Warp supported): the test exists where they do.
if hasattr(wp.config, "enable_cpu_blocks"):

    def test_the_barrier_switches_the_lanes_of_a_cooperative_cpu_block():
        """With ``wp.config.enable_cpu_blocks`` a block's 64 lanes run one after another up to each
        barrier: the neighbour's entry is read only after every lane has written."""
        previous = wp.config.enable_cpu_blocks
        wp.config.enable_cpu_blocks = True
        try:
            _run_neighbours("cpu")
        finally:
            wp.config.enable_cpu_blocks = previous

    @pytest.mark.parametrize(
        ("variant", "block_dim", "substeps"),
        [
            ("plane_static", 64, 300),
            ("plane_static", 16, 300),
            ("snake", 16, 300),
            ("worm_fatigue", 128, 100),
            ("worm_fatigue", 640, 100),
        ],
    )
    def test_the_phases_with_cooperating_cpu_lanes_equal_the_passes(variant, block_dim, substeps):
        """The episode kernel's phases with the fewest barriers, on Warp's cooperative CPU blocks
        (lanes that switch only at barriers, in lane order): the rod on a plane with static friction
        and muscle torques at one element per lane (64) and at several (16 lanes for 50 elements,
        where element 16's lane runs before element 15's), the continuum snake (its node phase and
        kick sharing one barrier) at 16 lanes, and the worm with fatigue (its capacities advanced in
        the kick's phase) at 128 lanes and at 640 (a lane per node),
        equal the passes to the last bit."""
        previous = wp.config.enable_cpu_blocks
        wp.config.enable_cpu_blocks = True
        try:
            out = {}
            for path in ("episode", "passes"):
                base = kr.episode_solver(variant, "float32", "cpu")
                model, fatigue = base.model, base.fatigue
                state, control = model.state(), model.control()
                x0 = state.positions().copy()
                if model.muscle_count:
                    control.set_activations(np.random.default_rng(8).uniform(0.0, 1.0, (1, model.muscle_count)))
                options = dict(block_dim=block_dim) if path == "episode" else {}
                solver = RodSolver(
                    model, dt=base.dt, path=path, fatigue=fatigue, use_graph=False, check_stability=False, **options
                )
                for k in (substeps // 2, substeps - substeps // 2):
                    solver.step(state, control, k)
                out[path] = dict(
                    x=state.positions(),
                    v=state.velocities(),
                    Q=state.directors(),
                    omega=state.angular_velocities(),
                    strain=state.muscle_strains(),
                )
                if fatigue is not None:
                    out[path]["capacity"] = state.muscle_capacities()
        finally:
            wp.config.enable_cpu_blocks = previous
        assert np.abs(out["passes"]["x"] - x0).max() > 1e-6  # it moves
        for name in out["passes"]:
            np.testing.assert_array_equal(out["episode"][name], out["passes"][name], err_msg=name)
