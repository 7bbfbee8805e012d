"""Check the physics on one Warp device against stored references: PyElastica 1.0 and the CPU.

    python scripts/check_device.py --device cuda:0                  # ~1 min; no PyElastica needed
    python scripts/check_device.py --device cuda:0 --path passes    # the same with another solver path
    python scripts/check_device.py --make-reference assets/reference/check_device.npz   # CPU + PyElastica

For GPU machines that have Warp but not PyElastica (nor a C++ compiler for Warp's CPU device): the
reference file holds PyElastica 1.0's node positions for the cross-check cases of the test suite
(cantilever and helix, 3,000 steps; crossing helices with a junction and a muscle, with and without
a rotational spring, 1,000 steps) and the lattice worm's terminus after one episode (T = 0.35 s)
for 64 random activation patterns, computed on the CPU device in float64. Every case runs on
``--device`` in float64 and float32 and is compared with the bounds of the tests (relative to the
largest displacement; the worm in metres). Prints a Markdown table (also ``--markdown FILE``) and
exits 1 if any case is out of bounds. ``--path`` picks the solver path (default: the device's own,
the one-launch episode kernel on CUDA); the table's header names the path that ran.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True

from warpworm.reference import (  # noqa: E402
    CROSS_CHECK_CASES,
    CROSS_CHECK_CROSSING_STEPS,
    CROSS_CHECK_ROD_STEPS,
    cantilever_case,
    crossing_helices_builder,
    helix_case,
    pyelastica_cross_check,
    warpworm_cross_check,
)
from warpworm.solver import PATHS, RodSolver  # noqa: E402
from warpworm.worm import build_lattice_worm  # noqa: E402

DEFAULT_REFERENCE = Path(__file__).resolve().parent.parent / "assets" / "reference" / "check_device.npz"
WORM_WORLDS = 64
ROD_TOL = {"float64": 1e-6, "float32": 5e-3}  # of the largest displacement, as the tests
WORM_TOL_M = {"float64": 1e-9, "float32": 1e-5}  # terminus vs CPU float64 [m]; the reach task needs 2 mm


def make_reference(path: Path) -> None:
    """Compute the reference on the CPU device (float64) and with PyElastica 1.0; write ``path``."""
    ref = {name: pyelastica_cross_check(name) for name in CROSS_CHECK_CASES}
    for name, make in (("cantilever", cantilever_case), ("helix", helix_case)):
        ref[f"{name}_rest"] = make().nodes
    for rs in (0, 1):
        ref[f"crossing{rs}_rest"] = (
            crossing_helices_builder(rotational_spring=bool(rs)).finalize(dtype="float64", device="cpu").host.x_rest
        )
    acts = np.random.default_rng(0).uniform(0.0, 1.0, (WORM_WORLDS, 42))
    ref["worm_acts"] = acts
    ref["worm_terminus_cpu64"] = _worm_terminus(acts, "float64", "cpu")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **ref)
    print(f"wrote {path}")


def _worm_terminus(acts: np.ndarray, dtype: str, device: str, path: str | None = None) -> np.ndarray:
    w = build_lattice_worm(num_worlds=len(acts), dtype=dtype, device=device)
    s, c = w.model.state(), w.model.control()
    c.set_activations(acts)
    w.solver(path=path).advance(s, c, w.config.episode_duration)
    return w.terminus(s)


LABELS = {
    "cantilever": "cantilever",
    "helix": "helix",
    "crossing0": "crossing helices + junction + muscle",
    "crossing1": "crossing helices + junction + muscle + rotational spring",
}


def run_checks(ref, device: str, path: str | None = None) -> list[tuple[str, str, float, float]]:
    """(case, dtype, error, bound) per case and dtype."""
    rows = []
    for name in CROSS_CHECK_CASES:
        moved = np.abs(ref[name] - ref[f"{name}_rest"]).max()
        steps = CROSS_CHECK_ROD_STEPS if name in ("cantilever", "helix") else CROSS_CHECK_CROSSING_STEPS
        for dtype in ("float64", "float32"):
            x, _ = warpworm_cross_check(name, dtype=dtype, device=device, path=path)
            rows.append(
                (
                    f"{LABELS[name]} vs PyElastica, {steps} steps",
                    dtype,
                    np.abs(x - ref[name]).max() / moved,
                    ROD_TOL[dtype],
                )
            )
    for dtype in ("float64", "float32"):
        tip = _worm_terminus(ref["worm_acts"], dtype, device, path)
        err = np.linalg.norm(tip - ref["worm_terminus_cpu64"], axis=1).max()
        rows.append(
            (f"worm terminus after T, {len(tip)} random worlds, vs CPU float64 [m]", dtype, err, WORM_TOL_M[dtype])
        )
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda:0", help="Warp device to check (default cuda:0)")
    p.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE, help="stored reference (.npz)")
    p.add_argument(
        "--make-reference",
        type=Path,
        metavar="FILE",
        help="compute the reference here (CPU device + PyElastica) and write FILE, then stop",
    )
    p.add_argument("--markdown", type=Path, help="also write the table to this file")
    p.add_argument("--path", choices=PATHS, help="solver path (default: the device's own; see RodSolver)")
    args = p.parse_args()
    if args.make_reference:
        make_reference(args.make_reference)
        return 0
    if not args.reference.exists():
        p.error(
            f"--reference {args.reference} does not exist (make one with --make-reference on a machine with PyElastica)"
        )
    ref = np.load(args.reference)
    rows = run_checks(ref, args.device, args.path)
    name = wp.get_device(args.device).name
    worm = build_lattice_worm(num_worlds=1, device=args.device)
    ran = {
        dt: RodSolver(
            build_lattice_worm(num_worlds=1, dtype=dt, device=args.device).model, dt=worm.config.dt, path=args.path
        ).path
        for dt in ("float64", "float32")
    }
    lines = [
        f"Device {args.device} ({name}), Warp {wp.__version__}, solver path (worm) float64: {ran['float64']}, "
        f"float32: {ran['float32']}",
        "",
        "| check | dtype | max error (of max displacement, or m) | bound | ok |",
        "|---|---|---:|---:|---|",
    ]
    lines += [f"| {c} | {d} | {e:.2e} | {b:.0e} | {'yes' if e <= b else 'NO'} |" for c, d, e, b in rows]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.markdown:
        args.markdown.write_text(text)
    return 0 if all(e <= b for _, _, e, b in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
