"""Registers, stack frame and shared memory of the episode kernel, compiled ahead of time (no GPU needed).

    python scripts/kernel_registers.py --arch 90              # H100 / H200
    pip install "warp-lang==1.17.0" && python scripts/kernel_registers.py --arch 70    # V100

Builds the lattice worm's one-launch episode kernel (``RodSolver(path="episode")``) in float32 and
float64, compiles it with Warp's NVRTC to a cubin for ``--arch`` and reads the numbers the CUDA
driver will use from the cubin's ELF attributes: registers per thread (``EIATTR_REGCOUNT``), the
per-thread stack frame (``EIATTR_FRAME_SIZE``: local memory, spills included), the static shared
memory (the ``.nv.shared`` section), plus Warp's dynamic shared-memory request (its module metadata).
Then: whether the block fits an NVIDIA V100 (96 KB of shared memory per block, 65,536 registers per
multiprocessor). The CUDA 13 toolkit of warp-lang >= 1.18 cannot target sm_70; warp-lang 1.17 can.
On a GPU, ``scripts/bench_worm.py`` reads the same from the driver for the loaded kernel.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import tempfile
from pathlib import Path

import warp as wp

from warpworm.kernel_resources import V100_REGISTERS_PER_SM, V100_SHARED_BYTES_PER_BLOCK
from warpworm.worm import build_lattice_worm

_REGCOUNT, _FRAME_SIZE = 0x2F, 0x11  # EIATTR codes of the .nv.info sections
_EIFMT_SVAL = 0x04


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


def episode_kernel_report(dtype: str, arch: int) -> dict:
    worm = build_lattice_worm(num_worlds=1, dtype=dtype)
    solver = worm.solver(path="episode")
    module = solver._episode.module
    module.options["block_dim"] = solver.block_dim
    with tempfile.TemporaryDirectory() as tmp:
        paths = wp.compile_aot_module(module, arch=arch, module_dir=tmp, use_ptx=False)
        cubin = next(p for p in paths if str(p).endswith(".cubin"))
        sections = elf_sections(Path(cubin).read_bytes())
        meta = json.loads(next(Path(tmp).glob("*.meta")).read_text())
    name = next(s for s in sections if s.startswith(".nv.info.") and "block_episode" in s)
    kernel = name[len(".nv.info.") :]
    regs = nv_info_values(sections[".nv.info"], _REGCOUNT) or nv_info_values(sections[name], _REGCOUNT)
    frame = nv_info_values(sections[name], _FRAME_SIZE) or nv_info_values(sections[".nv.info"], _FRAME_SIZE)
    static = len(sections.get(f".nv.shared.{kernel}", b""))
    dynamic = next(v for k, v in meta.items() if k.endswith("_cuda_kernel_forward_smem_bytes"))
    out = dict(
        dtype=dtype,
        arch=f"sm_{arch}",
        warp=wp.__version__,
        block_dim=solver.block_dim,
        registers_per_thread=max(regs),
        stack_frame_bytes_per_thread=max(frame) if frame else 0,
        static_shared_bytes=static,
        dynamic_shared_bytes=dynamic,
        shared_bytes_per_block=static + dynamic,
    )
    out["registers_per_block"] = out["registers_per_thread"] * solver.block_dim
    out["fits_v100"] = (
        out["shared_bytes_per_block"] <= V100_SHARED_BYTES_PER_BLOCK
        and out["registers_per_block"] <= V100_REGISTERS_PER_SM
    )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arch", type=int, default=90, help="compute capability, e.g. 70, 75, 90 (default 90)")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args()
    wp.config.quiet = True
    rows = [episode_kernel_report(dtype, args.arch) for dtype in ("float32", "float64")]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
    print(f"episode kernel of the lattice worm, sm_{args.arch}, Warp {wp.__version__}, {rows[0]['block_dim']} threads")
    print("| dtype | registers/thread | stack frame B/thread | shared B/block (static + dynamic) | fits a V100 |")
    print("|---|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r['dtype']} | {r['registers_per_thread']} | {r['stack_frame_bytes_per_thread']} | "
            f"{r['shared_bytes_per_block']} ({r['static_shared_bytes']} + {r['dynamic_shared_bytes']}) | "
            f"{'yes' if r['fits_v100'] else 'no'} |"
        )


if __name__ == "__main__":
    sys.exit(main())
