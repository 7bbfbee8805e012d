"""Print the measured errors of the rod engine's validation cases (the README's table).

    python scripts/validate_rods.py [--device cpu]        # ~1 minute on CPU

The tests (``python -m pytest -q``) assert the bounds; this script prints what they measure,
for float64 and float32: the cantilever statics and first bending frequency against beam
theory (:mod:`warpworm.validation`) and the PyElastica 1.0 cross-check (:mod:`warpworm.reference`,
needs the test extra).
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

from warpworm.reference import build_warpworm, cantilever_case, helix_case, run_pyelastica
from warpworm.validation import Cantilever, load_cases, measured_bending_frequency, relaxed_response

STEPS = 3000  # PyElastica cross-check steps (as tests/test_vs_pyelastica.py)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    wp.config.quiet = True
    rod = Cantilever()
    dtypes = ("float64", "float32")
    rows = []
    for name, response, load, seconds, offset, theory in load_cases(rod):
        errs = [
            relaxed_response(rod, response, device=args.device, dtype=d, seconds=seconds, **load)[0] - offset
            for d in dtypes
        ]
        rows.append((f"{name} vs beam theory", " / ".join(f"{e / theory - 1:+.3%}" for e in errs)))
    omegas = [measured_bending_frequency(rod, device=args.device, dtype=d)[0] for d in dtypes]
    rows.append(
        (
            "first bending frequency vs Euler-Bernoulli",
            " / ".join(f"{w / rod.first_bending_frequency() - 1:+.3%}" for w in omegas),
        )
    )
    for make in (cantilever_case, helix_case):
        case = make()
        x_ref = run_pyelastica(case, STEPS)
        disp = np.abs(x_ref - case.nodes).max()
        errs = []
        for d in dtypes:
            model, solver, state, control = build_warpworm(case, dtype=d, device=args.device)
            solver.step(state, control, STEPS)
            errs.append(np.abs(state.positions()[0].astype(np.float64) - x_ref).max() / disp)
        rows.append(
            (
                f"vs PyElastica 1.0, {case.name}, {STEPS} steps (error / max displacement)",
                " / ".join(f"{e:.2g}" for e in errs),
            )
        )
    print(f"\nrod engine validation, device {args.device}; measured float64 / float32")
    print("| case | measured |")
    print("| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")


if __name__ == "__main__":
    main()
