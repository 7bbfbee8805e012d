"""Registers, stack frame, shared memory and block barriers of the episode kernel, compiled ahead of time.

    python scripts/kernel_registers.py --arch 90              # H100 / H200
    python scripts/kernel_registers.py --arch 75,90 --variants all --json out/kernel_registers.json
    pip install "warp-lang==1.17.0" && python scripts/kernel_registers.py --arch 70    # V100

No GPU is needed. Builds the one-launch episode kernel (``RodSolver(path="episode")``) of each model
variant -- the lattice worm in float32 and float64 (the default), with ``--variants all`` also the
worm with muscle fatigue, the continuum snake on its ground plane, and a rod on a plane with static
friction -- compiles it with Warp's NVRTC for ``--arch`` and reads:

- from the cubin's ELF attributes, the numbers the CUDA driver will use: registers per thread
  (``EIATTR_REGCOUNT``), the per-thread stack frame (``EIATTR_FRAME_SIZE``: local memory, spills
  included), the static shared memory (the ``.nv.shared`` section), plus Warp's dynamic
  shared-memory request (its module metadata); then whether the block fits an NVIDIA V100 (96 KB of
  shared memory per block, 65,536 registers per multiprocessor);
- from the PTX, the block barriers (``bar.sync``/``barrier.sync``): in the whole kernel, and in the
  substep loop (:func:`ptx_barriers`), which ``tests/test_episode_barriers.py`` bounds;
- where ``cuobjdump`` is found (``--cuobjdump``, the PATH, or PyPI's ``nvidia-cuda-cuobjdump``
  installed beside Warp), from the cubin's SASS: its barriers (``BAR``) and local-memory stores and
  loads (``STL``/``LDL``: the spill traffic, plus any local arrays).

The CUDA 13 toolkit of warp-lang >= 1.18 cannot target sm_70; warp-lang 1.17 can. On a GPU,
``scripts/bench_worm.py`` reads registers and local memory from the driver for the loaded kernel.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

from warpworm.kernel_resources import V100_REGISTERS_PER_SM, V100_SHARED_BYTES_PER_BLOCK

_REGCOUNT, _FRAME_SIZE = 0x2F, 0x11  # EIATTR codes of the .nv.info sections
_EIFMT_SVAL = 0x04

#: the model variants, and the block barriers one substep of each needs (kernels/block_episode.py:
#: after the loads and after the kick; one more after the plane's contact; two more with its static
#: friction). Fatigue adds none: the capacities are advanced in the kick's phase.
SUBSTEP_BARRIERS = {"worm": 2, "worm_fatigue": 2, "snake": 3, "plane_static": 5}

_PTX_BARRIER = re.compile(r"^\s*(?:@!?%\w+\s+)?(?:bar|barrier)(?:\.cta)?\.(?:sync|red|arrive)\b")
_PTX_LABEL = re.compile(r"^(\$L__\w+):")
_PTX_BRANCH = re.compile(r"\bbra(?:\.uni)?\s+(\$L__\w+)\s*;")


def episode_solver(variant: str, dtype: str = "float32", device: str = "cpu"):
    """The ``RodSolver(path="episode")`` of one model variant, one world built on ``device``."""
    from warpworm import MuscleFatigue, RodAssemblyBuilder, RodSolver, straight_rod_nodes
    from warpworm.worm import build_lattice_worm

    if variant in ("worm", "worm_fatigue"):
        worm = build_lattice_worm(num_worlds=1, dtype=dtype, device=device)
        fatigue = MuscleFatigue(fatigue_time=10.0, recovery_time=3.333, rest_interval=1.0)
        return worm.solver(path="episode", fatigue=fatigue if variant == "worm_fatigue" else None)
    if variant == "snake":
        from warpworm.snake import SnakeSettings, build_continuum_snake

        model = build_continuum_snake(1, dtype=dtype, device=device)
        return RodSolver(model, dt=SnakeSettings().step_dt, path="episode", check_stability=False)
    if variant == "plane_static":  # a muscle-torque rod on a plane with kinetic and static friction
        import numpy as np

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
        b.add_ground_plane(
            [0, 0, 0], [0, 1, 0], stiffness=1.0, damping=1e-6, kinetic_friction=(1, 1.5, 2), static_friction=(1, 1, 1)
        )
        return RodSolver(b.finalize(dtype=dtype, device=device), dt=5e-5, path="episode", check_stability=False)
    raise ValueError(f"unknown variant {variant!r}: one of {sorted(SUBSTEP_BARRIERS)}")


def compile_episode(solver, arch: int, out_dir: Path, ptx: bool) -> Path:
    """Compile ``solver``'s episode kernel for ``sm_<arch>`` into ``out_dir``: the PTX (``ptx``) or
    the cubin; the generated CUDA source and the module metadata are written beside it."""
    module = solver._episode.module
    module.options["block_dim"] = solver.block_dim
    paths = wp.compile_aot_module(module, arch=arch, module_dir=out_dir, use_ptx=ptx)
    suffix = ".ptx" if ptx else ".cubin"
    return next(Path(p) for p in paths if str(p).endswith(suffix))


def ptx_barriers(text: str) -> dict:
    """Block barriers in the PTX of the episode kernel: ``kernel`` (all of them), ``substep_loop``
    (those inside the substep loop) and ``nested`` (those of the substep loop inside a loop nested
    in it, which would run once per trip of a phase's loop over elements rather than once per
    substep). Loops are found as backward branches (label at line a, branch to it at line b > a:
    lines a..b). The kernel body sits in Warp's grid-stride loop, which holds the first barrier
    (the first tile load's); the substep loop is the widest loop that does not."""
    lines = text.splitlines()
    bars = [i for i, line in enumerate(lines) if _PTX_BARRIER.match(line)]
    labels = {m.group(1): i for i, line in enumerate(lines) if (m := _PTX_LABEL.match(line))}
    loops = []
    for i, line in enumerate(lines):
        m = _PTX_BRANCH.search(line)
        if m and labels.get(m.group(1), i) < i:
            loops.append((labels[m.group(1)], i))
    out = dict(kernel=len(bars), substep_loop=0, nested=0)
    if not bars:
        return out
    candidates = [(a, b) for a, b in loops if not a <= bars[0] <= b]
    if not candidates:
        return out
    a, b = max(candidates, key=lambda loop: loop[1] - loop[0])
    inner = [(c, d) for c, d in loops if a <= c and d <= b and (c, d) != (a, b)]
    out["substep_loop"] = sum(a <= i <= b for i in bars)
    out["nested"] = sum(any(c <= i <= d for c, d in inner) for i in bars)
    return out


def shared_tile_count(cuda_source: str) -> int:
    """The shared tiles the kernel declares (Warp's ``tile_alloc_empty`` in the generated CUDA)."""
    return cuda_source.count("tile_alloc_empty<")


def elf_sections(blob: bytes) -> dict[str, bytes]:
    """Section name -> contents of a 64-bit little-endian ELF file (a cubin)."""
    if blob[:4] != b"\x7fELF" or blob[4] != 2:
        raise ValueError("not a 64-bit ELF file")
    (shoff,) = struct.unpack_from("<Q", blob, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", blob, 0x3A)
    headers = [struct.unpack_from("<IIQQQQIIQQ", blob, shoff + i * shentsize) for i in range(shnum)]
    names_at = headers[shstrndx][4]

    def name(offset: int) -> str:
        end = blob.index(b"\0", names_at + offset)
        return blob[names_at + offset : end].decode()

    return {name(h[0]): (blob[h[4] : h[4] + h[5]] if h[1] != 8 else b"\0" * h[5]) for h in headers}


def nv_info_values(data: bytes, attribute: int) -> list[int]:
    """The values of one EIATTR (each entry: format, attribute, size, function index, value)."""
    values, i = [], 0
    while i + 4 <= len(data):
        fmt, attr, size = data[i], data[i + 1], struct.unpack_from("<H", data, i + 2)[0]
        if fmt == _EIFMT_SVAL:
            if attr == attribute and size >= 8:
                values.append(struct.unpack_from("<I", data, i + 8)[0])
            i += 4 + size
        else:
            i += 4
    return values


def cubin_resources(sections: dict[str, bytes]) -> dict:
    """Registers per thread, stack frame [bytes per thread] and static shared memory [bytes] of the
    episode kernel in a cubin's sections (:func:`elf_sections`)."""
    name = next(s for s in sections if s.startswith(".nv.info.") and "block_episode" in s)
    kernel = name[len(".nv.info.") :]
    regs = nv_info_values(sections[".nv.info"], _REGCOUNT) or nv_info_values(sections[name], _REGCOUNT)
    frame = nv_info_values(sections[name], _FRAME_SIZE) or nv_info_values(sections[".nv.info"], _FRAME_SIZE)
    return dict(
        registers=max(regs),
        stack_frame_bytes=max(frame) if frame else 0,
        static_shared_bytes=len(sections.get(f".nv.shared.{kernel}", b"")),
    )


def find_cuobjdump(explicit: str | None = None) -> str | None:
    """``cuobjdump``: ``explicit``, else on the PATH, else from PyPI's ``nvidia-cuda-cuobjdump``
    (``nvidia/<cuXX or cuda_cuobjdump>/bin/``) on ``sys.path``; None if none is found."""
    if explicit:
        return explicit
    found = shutil.which("cuobjdump")
    if found:
        return found
    for root in map(Path, sys.path):
        for candidate in sorted(root.glob("nvidia/*/bin/cuobjdump")):
            if candidate.is_file():
                return str(candidate)
    return None


def sass_counts(cubin: Path, cuobjdump: str) -> dict:
    """Barriers (``BAR``) and local-memory stores/loads (``STL``/``LDL``) in the cubin's SASS; empty
    where this ``cuobjdump`` cannot read the cubin (CUDA 13's does not disassemble sm_70)."""
    run = subprocess.run([cuobjdump, "-sass", str(cubin)], capture_output=True, text=True)
    if run.returncode != 0:
        return {}
    sass = run.stdout
    ops = re.findall(r"/\*[0-9a-f]{4,}\*/\s+(?:@!?U?P\w+\s+)?([A-Z][A-Z0-9]*)", sass)
    return dict(
        sass_barriers=sum(op == "BAR" for op in ops),
        sass_local_stores=sum(op == "STL" for op in ops),
        sass_local_loads=sum(op == "LDL" for op in ops),
    )


def episode_kernel_report(variant: str, dtype: str, arch: int, cuobjdump: str | None = None) -> dict:
    """One row: the episode kernel of ``variant`` in ``dtype`` compiled for ``sm_<arch>``."""
    solver = episode_solver(variant, dtype)
    with tempfile.TemporaryDirectory() as tmp:
        ptx = compile_episode(solver, arch, Path(tmp) / "ptx", ptx=True)
        barriers = ptx_barriers(ptx.read_text(errors="replace"))
        tiles = shared_tile_count(next(ptx.parent.glob("*.cu")).read_text())
        cubin = compile_episode(solver, arch, Path(tmp) / "cubin", ptx=False)
        sections = elf_sections(cubin.read_bytes())
        meta = json.loads(next(cubin.parent.glob("*.meta")).read_text())
        sass = sass_counts(cubin, cuobjdump) if cuobjdump else {}
    resources = cubin_resources(sections)
    dynamic = next(v for k, v in meta.items() if k.endswith("_cuda_kernel_forward_smem_bytes"))
    out = dict(
        variant=variant,
        dtype=dtype,
        arch=f"sm_{arch}",
        warp=wp.__version__,
        block_dim=solver.block_dim,
        registers_per_thread=resources["registers"],
        stack_frame_bytes_per_thread=resources["stack_frame_bytes"],
        static_shared_bytes=resources["static_shared_bytes"],
        dynamic_shared_bytes=dynamic,
        shared_bytes_per_block=resources["static_shared_bytes"] + dynamic,
        shared_tiles=tiles,
        barriers_kernel=barriers["kernel"],
        barriers_per_substep=barriers["substep_loop"],
        barriers_per_substep_bound=SUBSTEP_BARRIERS[variant],
        **sass,
    )
    out["registers_per_block"] = out["registers_per_thread"] * solver.block_dim
    out["fits_v100"] = (
        out["shared_bytes_per_block"] <= V100_SHARED_BYTES_PER_BLOCK
        and out["registers_per_block"] <= V100_REGISTERS_PER_SM
    )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arch", default="90", help="comma-separated compute capabilities, e.g. 70, 75, 90 (default 90)")
    p.add_argument(
        "--variants",
        default="worm",
        help=f"comma-separated model variants ({', '.join(SUBSTEP_BARRIERS)}) or 'all' (default worm, "
        "in float32 and float64; the others in float32)",
    )
    p.add_argument("--cuobjdump", help="path of cuobjdump for the SASS counts (default: found if installed)")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args()
    wp.config.quiet = True
    variants = list(SUBSTEP_BARRIERS) if args.variants == "all" else args.variants.split(",")
    cuobjdump = find_cuobjdump(args.cuobjdump)
    rows = []
    for arch in (int(a) for a in args.arch.split(",")):
        for variant in variants:
            for dtype in ("float32", "float64") if variant == "worm" else ("float32",):
                rows.append(episode_kernel_report(variant, dtype, arch, cuobjdump))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
    sass = " SASS BAR / STL / LDL |" if cuobjdump else ""
    print(f"episode kernel, Warp {wp.__version__}" + ("" if cuobjdump else " (no cuobjdump: no SASS counts)"))
    print(
        "| variant | dtype | arch | threads | registers/thread | stack frame B/thread | shared B/block "
        f"(static + dynamic) | fits a V100 | barriers: kernel, per substep (bound) |{sass}"
    )
    print("|---|---|---|---:|---:|---:|---:|---|---:|" + ("---:|" if cuobjdump else ""))
    for r in rows:
        line = (
            f"| {r['variant']} | {r['dtype']} | {r['arch']} | {r['block_dim']} | {r['registers_per_thread']} | "
            f"{r['stack_frame_bytes_per_thread']} | {r['shared_bytes_per_block']} ({r['static_shared_bytes']} + "
            f"{r['dynamic_shared_bytes']}) | {'yes' if r['fits_v100'] else 'no'} | {r['barriers_kernel']}, "
            f"{r['barriers_per_substep']} ({r['barriers_per_substep_bound']}) |"
        )
        if cuobjdump:
            counts = (r.get(k, "-") for k in ("sass_barriers", "sass_local_stores", "sass_local_loads"))
            line += f" {' / '.join(map(str, counts))} |"
        print(line)


if __name__ == "__main__":
    sys.exit(main())
