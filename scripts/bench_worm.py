"""Benchmark: the lattice worm in warpworm vs the same worm in PyElastica 1.0, same dt.

    python scripts/bench_worm.py --quick --json out/bench_worm.json   # ~2 minutes on CPU
    python scripts/bench_worm.py --device cuda:0 --json out/bench_worm_gpu.json
    python scripts/bench_worm.py --device cuda:0 --worlds 1,80,4096 --paths episode,passes --no-pyelastica

warpworm steps {1, 16, 256} worlds (``--worlds`` to change) of the default worm (42 muscles, 126
joints; ``assets/lattice_worm.toml``) with random activations in [0, 1] at lambda_0, in one
batched simulation, timed as wall seconds per substep after a warm-up (compilation, graph
capture). PyElastica has no batching: its baseline is one worm per simulator
(``warpworm.reference.pyelastica_worm``), timed per step at the same dt, and N worlds cost N times
that (measured directly for 16 worms without --quick). The table is printed last; --json saves
device, dt, cases[{num_worlds, warpworm_s_per_substep, pyelastica_s_per_substep, speedup,
pyelastica_measured, paths{path: {s_per_substep, worm_substeps_per_s}}}], kernel_breakdown_s
(``--breakdown 80,4096``: wall seconds per launch of each kernel of the passes) and, on CUDA,
episode_kernel (registers, spills, shared memory and resident blocks of the episode kernel, read from
the driver). ``--paths`` times several solver paths side by side in the same run (default: the
device's own path, and on CUDA also the per-element passes); the first one fills the top-level
numbers. ``--block-dims 576,288`` also times the episode kernel at other block sizes, and
``--blocks-per-sm 2`` with the CUDA compiler's registers budgeted for 2 resident blocks per
multiprocessor.
Episodes/s = worlds / (seconds per substep x substeps per episode), physics only.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.reference import pyelastica_worm
from warpworm.worm import LatticeWormConfig, build_lattice_worm


def time_warpworm(
    worlds: int,
    substeps: int,
    device: str,
    dtype: str,
    rng,
    path: str | None = None,
    block_dim: int | None = None,
    blocks_per_sm: int = 1,
) -> float:
    """Wall seconds per substep, in calls of 250 substeps (graph replay) after a warm-up call."""
    worm = build_lattice_worm(num_worlds=worlds, device=device, dtype=dtype)
    solver = worm.solver(path=path, block_dim=block_dim, blocks_per_sm=blocks_per_sm)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(rng.uniform(0.0, 1.0, (worlds, worm.muscle_count)))
    return solver.time_per_substep(state, control, substeps, chunk=250)


def episode_resources(device: str, dtype: str, block_dim: int | None = None, blocks_per_sm: int = 1) -> dict:
    """The episode kernel's registers, spills, shared memory and occupancy (CUDA driver)."""
    from warpworm.kernel_resources import episode_kernel_resources

    worm = build_lattice_worm(num_worlds=1, device=device, dtype=dtype)
    solver = worm.solver(path="episode", block_dim=block_dim, blocks_per_sm=blocks_per_sm)
    solver.step(worm.model.state(), worm.model.control(), 1)
    return episode_kernel_resources(solver)


def kernel_breakdown(worlds: int, device: str, dtype: str, repeats: int = 200) -> dict:
    """Wall us per launch of each kernel of a substep of the passes (and of the per-call /
    per-episode ones), each timed as a captured graph of ``repeats`` launches replayed after a
    warm-up."""
    worm = build_lattice_worm(num_worlds=worlds, device=device, dtype=dtype)
    solver, unfused = worm.solver(path="passes"), worm.solver(path="passes_unfused")
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(np.random.default_rng(0).uniform(0.0, 1.0, (worlds, worm.muscle_count)))
    solver.step(state, control, 10)
    mask = wp.ones(worlds, dtype=wp.int32, device=device)
    calls = {
        "loads, fused (1 launch)": lambda: solver._launch_loads(state, control),
        "loads, unfused (3 launches)": lambda: unfused._launch_loads(state, control),
        "dynamic_step": lambda: solver._launch_dynamic(state, control, solver.dt, control.element_couples),
        "kinematic_half_step (per call)": lambda: solver._kinematic_half_step(state),
        "flag_nonfinite (per call)": lambda: solver._flag_nonfinite(state),
        "reset_worlds (per episode)": lambda: worm.model.reset_worlds(state, mask),
    }
    out = {}
    for name, launch in calls.items():
        with wp.ScopedCapture(device=device, force_module_load=True) as cap:
            for _ in range(repeats):
                launch()
        wp.capture_launch(cap.graph)
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        wp.capture_launch(cap.graph)
        wp.synchronize_device(device)
        out[name] = (time.perf_counter() - t0) / repeats
    return out


def captured_equals_uncaptured(device: str, dtype: str, worlds: int = 8, substeps: int = 300) -> bool:
    """One episode chunk with graph capture and one with plain launches: bitwise the same?"""
    out = []
    acts = np.random.default_rng(1).uniform(0.0, 1.0, (worlds, 42))
    for use_graph in (True, False):
        worm = build_lattice_worm(num_worlds=worlds, device=device, dtype=dtype)
        state, control = worm.model.state(), worm.model.control()
        control.set_activations(acts)
        solver = worm.solver(use_graph=use_graph)
        for _ in range(2):
            solver.step(state, control, substeps)
        out.append(state.positions())
    return bool(np.array_equal(out[0], out[1]))


def time_pyelastica(worms: int, steps: int, dt: float, rng) -> float:
    """Seconds per step of one PyElastica simulator holding ``worms`` worms."""
    sims = [pyelastica_worm(rng.uniform(0.0, 1.0, 42), dt) for _ in range(worms)]
    t = [np.float64(0.0)] * worms
    for _ in range(3):  # numba warm-up
        for i, (sim, _, stepper, _) in enumerate(sims):
            t[i] = stepper.step(sim, t[i], dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        for i, (sim, _, stepper, _) in enumerate(sims):
            t[i] = stepper.step(sim, t[i], dt)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="shorter timings (about two minutes on CPU)")
    p.add_argument("--json", type=Path, help="write results here")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--worlds", default="1,16,256", help="comma-separated world counts")
    p.add_argument("--no-pyelastica", action="store_true", help="skip the baseline (e.g. on a GPU host without it)")
    p.add_argument("--breakdown", default="", help="comma-separated world counts for a per-kernel breakdown")
    p.add_argument(
        "--paths",
        default="",
        help="comma-separated solver paths to time side by side (default: the device's own, plus the passes on CUDA)",
    )
    p.add_argument("--block-dims", default="", help="comma-separated block sizes to also time the episode kernel at")
    p.add_argument(
        "--blocks-per-sm",
        default="",
        help="comma-separated resident-block budgets (>= 2) to also time the episode kernel at "
        "(RodSolver(blocks_per_sm=...): the CUDA compiler's register budget)",
    )
    p.add_argument(
        "--pyelastica-s-per-step",
        type=float,
        default=None,
        help="use this measured PyElastica time per step [s] of one worm (e.g. from the CPU host) "
        "instead of timing it here",
    )
    args = p.parse_args()
    wp.config.quiet = True
    rng = np.random.default_rng(0)
    dt = LatticeWormConfig.from_toml().dt
    py_one = args.pyelastica_s_per_step
    if py_one is None and not args.no_pyelastica:
        py_one = time_pyelastica(1, 100 if args.quick else 1000, dt, rng)
        print(f"  pyelastica, 1 worm: {py_one * 1e3:.3f} ms per step", flush=True)
    py_16 = (
        None if (args.quick or args.no_pyelastica or args.pyelastica_s_per_step) else time_pyelastica(16, 50, dt, rng)
    )
    dev = wp.get_device(args.device)
    default_path = build_lattice_worm(num_worlds=1, device=args.device, dtype=args.dtype).solver().path
    paths = [q for q in args.paths.split(",") if q] or ([default_path] + (["passes"] if dev.is_cuda else []))
    variants = (
        [(q, None, 1) for q in paths]
        + [("episode", int(b), 1) for b in args.block_dims.split(",") if b]
        + [("episode", None, int(n)) for n in args.blocks_per_sm.split(",") if n]
    )
    cases = []
    for worlds in [int(w) for w in args.worlds.split(",")]:
        substeps = max(50, int((2000 if args.quick else 10000) / max(1.0, worlds / 8)))
        timed = {}
        for path, block_dim, per_sm in variants:
            label = path + ("" if block_dim is None else f"@{block_dim}") + ("" if per_sm == 1 else f"@{per_sm}/SM")
            t = time_warpworm(worlds, substeps, args.device, args.dtype, rng, path, block_dim, per_sm)
            timed[label] = dict(s_per_substep=t, worm_substeps_per_s=worlds / t)
            print(
                f"  {worlds:5d} worlds, {label:>12}: {t * 1e6:9.2f} us/substep, {worlds / t:.3g} worm-substeps/s",
                flush=True,
            )
        tw = timed[paths[0]]["s_per_substep"]
        measured = args.pyelastica_s_per_step is None and (worlds == 1 or (worlds == 16 and py_16 is not None))
        tp = None if py_one is None else (py_16 if worlds == 16 and py_16 is not None else worlds * py_one)
        cases.append(
            dict(
                num_worlds=worlds,
                path=paths[0],
                warpworm_s_per_substep=tw,
                pyelastica_s_per_substep=tp,
                speedup=None if tp is None else tp / tw,
                pyelastica_measured=measured if tp else False,
                worm_substeps_per_s=worlds / tw,
                paths=timed,
            )
        )
    same = captured_equals_uncaptured(args.device, args.dtype)
    print(f"  captured graph == plain launches (8 worlds, 2 x 300 substeps): {same}", flush=True)
    breakdown = {int(w): kernel_breakdown(int(w), args.device, args.dtype) for w in args.breakdown.split(",") if w}
    resources = {}
    if dev.is_cuda and any(v[0] == "episode" for v in variants):
        for _, block_dim, per_sm in [v for v in variants if v[0] == "episode"]:
            try:
                r = episode_resources(args.device, args.dtype, block_dim, per_sm)
            except Exception as exc:  # a driver query that fails must not cost the timings above
                resources[f"{block_dim}x{per_sm}"] = dict(error=repr(exc))
                print(f"episode kernel resources (block {block_dim}, {per_sm}/SM): {exc!r}")
                continue
            r["blocks_per_sm_budget"] = per_sm
            resources[str(r["block_dim"]) + ("" if per_sm == 1 else f"x{per_sm}")] = r
    result = dict(
        device=str(dev),
        device_name=dev.name,
        host=platform.processor() or platform.machine(),
        dtype=args.dtype,
        dt=dt,
        warp=wp.__version__,
        date=time.strftime("%Y-%m-%d"),
        quick=args.quick,
        command=" ".join(["python"] + sys.argv),
        cases=cases,
        kernel_breakdown_s=breakdown,
        episode_kernel=resources,
        captured_equals_uncaptured=same,
        episode_substeps=int(round(LatticeWormConfig.from_toml().episode_duration / dt)),
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(
        f"\nlattice worm (42 muscles, 126 joints) vs pyelastica 1.0, device {result['device']} "
        f"({dev.name}, {args.dtype}), dt = {dt} s"
    )
    labels = list(cases[0]["paths"]) if cases else []
    print("| worlds | " + " | ".join(f"{q} us/substep | {q} worm-substeps/s" for q in labels) + " |")
    print("|---:|" + "---:|---:|" * len(labels))
    for c in cases:
        print(
            f"| {c['num_worlds']} | "
            + " | ".join(
                f"{c['paths'][q]['s_per_substep'] * 1e6:.2f} | {c['paths'][q]['worm_substeps_per_s']:.3g}"
                for q in labels
            )
            + " |"
        )
    for r in (r for r in resources.values() if "error" not in r):
        budget = "" if r.get("blocks_per_sm_budget", 1) == 1 else f" (budget {r['blocks_per_sm_budget']}/SM)"
        print(
            f"episode kernel, block {r['block_dim']}{budget}: {r['registers_per_thread']} registers/thread, "
            f"{r['local_bytes_per_thread']} B local (spills)/thread, {r['shared_bytes_per_block']} B shared/block, "
            f"{r['blocks_per_sm']} blocks ({r['warps_per_sm']} warps)/SM; fits a V100: shared "
            f"{r['fits_v100_shared']}, registers {r['fits_v100_registers']}"
        )
    print(f"\n{paths[0]} path vs pyelastica:")
    print("| worlds | worm-substeps/s | warpworm us/substep | pyelastica us/step | speedup | episodes/s |")
    print("|---:|---:|---:|---:|---:|---:|")
    for c in cases:
        tp = c["pyelastica_s_per_substep"]
        note = " (N x CPU host's 1 worm)" if args.pyelastica_s_per_step else " (N x 1 worm)"
        py = "-" if tp is None else f"{tp * 1e6:.0f}{'' if c['pyelastica_measured'] else note}"
        sp = "-" if c["speedup"] is None else f"{c['speedup']:.1f}x"
        print(
            f"| {c['num_worlds']} | {c['worm_substeps_per_s']:.3g} | {c['warpworm_s_per_substep'] * 1e6:.1f} | "
            f"{py} | {sp} | {c['num_worlds'] / (c['warpworm_s_per_substep'] * result['episode_substeps']):.3g} |"
        )
    for worlds, times in breakdown.items():
        print(f"\nper-kernel wall time, {worlds} worlds (graph replay of 200 launches each):")
        print("| kernel | us per launch |")
        print("|---|---:|")
        for name, t in times.items():
            print(f"| {name} | {t * 1e6:.2f} |")


if __name__ == "__main__":
    main()
