"""Benchmark: warpworm's rod solver vs PyElastica 1.0 on the same rods and dt (CPU device).

    python scripts/bench_rods.py --quick --json out/bench_rods.json   # ~1 minute
    python scripts/bench_rods.py --json out/bench_rods.json           # longer timings

Cases: {1, 16, 256} worlds x {1 helical rod, 12 helical rods} of 40 elements each -- the
lattice worm's structural helices (R 37.5 mm, rise 100 mm, half a turn, r 10 mm, E 70 kPa,
rho 1070 kg/m^3, damping 0.035 N s/m), base clamped, a random tip force per rod and world.
PyElastica has no worlds, so its baseline simulates worlds x rods rods in one simulator (the
same work). Times are wall seconds per substep after a warm-up (graph capture, numba JIT).
The table is printed last; --json saves it with keys device, dt, cases[{num_worlds, rods,
elements_per_rod, warpworm_s_per_substep, pyelastica_s_per_substep, speedup}].
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpworm import RodAssemblyBuilder, RodSolver, helix_nodes
from warpworm.reference import RodCase, add_case_rod, pyelastica_simulator

ELEMENTS = 40
DT = 2.0e-4  # s; the stability estimate for these rods is ~4.7e-4 s


def worm_helix_case(i: int, force) -> RodCase:
    """Structural helix ``i`` of the lattice worm (0-5 right-, 6-11 left-handed) as a clamped rod."""
    r, E, rho, gamma = 0.01, 7.0e4, 1070.0, 0.035
    nodes = helix_nodes(0.0375, 0.1, 0.5, ELEMENTS, right_handed=i < 6, phase=2 * np.pi * (i % 6) / 6)
    return RodCase(
        name=f"helix{i}",
        nodes=nodes,
        radius=r,
        density=rho,
        youngs_modulus=E,
        shear_modulus=E / 3,
        dt=DT,
        damping=gamma,
        rotational_damping=gamma * r * r / 4,
        tip_force=np.asarray(force),
    )


def time_warpworm(worlds: int, rods: int, substeps: int, device: str, dtype: str, rng) -> float:
    """Seconds per substep of warpworm for worlds x rods rods (graph replay after warm-up)."""
    b = RodAssemblyBuilder()
    for i in range(rods):
        add_case_rod(b, worm_helix_case(i, (0.0, 0.0, 0.0)))
    model = b.finalize(num_worlds=worlds, device=device, dtype=dtype)
    solver = RodSolver(model, dt=DT)
    state, control = model.state(), model.control()
    forces = np.zeros((worlds, model.node_count, 3))
    for rod in model.rods:
        forces[:, rod.nodes.stop - 1] = rng.uniform(-1e-3, 1e-3, size=(worlds, 3))
    control.set_node_forces(forces)
    return solver.time_per_substep(state, control, substeps, chunk=500)


def time_pyelastica(worlds: int, rods: int, steps: int, rng) -> float:
    """Seconds per step of one PyElastica simulator holding worlds x rods rods."""
    cases = [worm_helix_case(i, rng.uniform(-1e-3, 1e-3, size=3)) for _ in range(worlds) for i in range(rods)]
    sim, _, stepper = pyelastica_simulator(cases)
    t = np.float64(0.0)
    for _ in range(3):
        t = stepper.step(sim, t, DT)  # numba warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        t = stepper.step(sim, t, DT)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer substeps per timing (about a minute in all)")
    p.add_argument("--json", type=Path, help="write results here")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    args = p.parse_args()
    wp.config.quiet = True
    rng = np.random.default_rng(0)
    cases = []
    for worlds in (1, 16, 256):
        for rods in (1, 12):
            work = worlds * rods
            substeps = max(20, int((2000 if args.quick else 10000) / max(1, work / 12)))
            py_steps = max(5, int((300 if args.quick else 2000) / max(1, work / 12)))
            tw = time_warpworm(worlds, rods, substeps, args.device, args.dtype, rng)
            tp = time_pyelastica(worlds, rods, py_steps, rng)
            cases.append(
                dict(
                    num_worlds=worlds,
                    rods=rods,
                    elements_per_rod=ELEMENTS,
                    warpworm_s_per_substep=tw,
                    pyelastica_s_per_substep=tp,
                    speedup=tp / tw,
                )
            )
            print(
                f"  {worlds:4d} worlds x {rods:2d} rods: warpworm {tw * 1e6:9.1f} us, pyelastica {tp * 1e6:10.1f} us",
                flush=True,
            )
    result = dict(
        device=str(wp.get_device(args.device)),
        device_name=wp.get_device(args.device).name,
        host=platform.processor() or platform.machine(),
        dtype=args.dtype,
        dt=DT,
        warp=wp.__version__,
        quick=args.quick,
        cases=cases,
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(
        f"\nrod solver vs pyelastica 1.0, device {result['device']} ({args.dtype}), dt = {DT} s, "
        f"{ELEMENTS} elements per rod"
    )
    print("| worlds | rods | element-steps/s | warpworm us/substep | pyelastica us/step | speedup |")
    print("|---:|---:|---:|---:|---:|---:|")
    for c in cases:
        eps = c["num_worlds"] * c["rods"] * ELEMENTS / c["warpworm_s_per_substep"]
        print(
            f"| {c['num_worlds']} | {c['rods']} | {eps:.3g} | {c['warpworm_s_per_substep'] * 1e6:.1f} | "
            f"{c['pyelastica_s_per_substep'] * 1e6:.1f} | {c['speedup']:.1f}x |"
        )


if __name__ == "__main__":
    main()
