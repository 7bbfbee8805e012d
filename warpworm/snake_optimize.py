"""CMA-ES over the continuum snake's gait (``warpworm snake --optimize``): the six B-spline
amplitudes of the muscle torque and its wavelength, as PyElastica's continuum-snake example was
optimised, each generation's population stepped as one batched model.

- The search runs in normalised coordinates x_i = value_i / :data:`SCALE`_i, ``SCALE`` being the
  example's optimised gait (3.4e-3 .. 4.2e-3 N m for the amplitudes, 1 L for the wavelength), so
  one ``sigma`` suits all seven: sigma = 0.1 is a step of 10 % of the example's value in each.
- Bounds: every amplitude >= 0 (no upper bound), the wavelength within ``wavelength_bounds`` [L]
  (cma's ``bounds`` option, its default ``BoundTransform``).
- Fitness: the forward speed by the example's post-processing (:func:`~warpworm.snake.average_speed`)
  over ``settings.periods`` periods, maximised (cma minimises -speed [m/s]). A world whose
  trajectory goes non-finite is scored by :func:`cma_fitness` as worse than every finite world of
  its generation (a finite value: cma replaces NaN by the generation's median and warns about
  inf); the worlds of a batch are independent, so the others' speeds are untouched.
- The start gait is injected into generation 0 as one of its members (``inject(force=True)``),
  so the best gait of a run is never slower than the start over the same horizon.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .snake import (
    OPTIMIZED_COEFFICIENTS,
    SnakeSettings,
    build_continuum_snake,
    run_snakes,
    set_gaits,
    snake_solver,
)

SCALE = np.array(OPTIMIZED_COEFFICIENTS, dtype=np.float64)
"""The search's unit in each coordinate: the example's optimised gait (six amplitudes [N m], the
wavelength [L]); x = value / SCALE."""
SCALE.flags.writeable = False

NONFINITE_MARGIN = 1.0
"""How much worse than the slowest finite world a non-finite world is scored [m/s]."""

DEFAULT_POPULATION = 64
DEFAULT_GENERATIONS = 20
DEFAULT_SIGMA = 0.1
"""Initial step size in normalised coordinates: 10 % of the example's optimised value per coordinate."""
DEFAULT_WAVELENGTH_BOUNDS = (0.5, 2.0)
"""Wavelength range searched [L]."""
DEFAULT_SEED = 1


def cma_fitness(forward, finite) -> np.ndarray:
    """The values told to cma (which minimises): -forward speed [m/s] for a finite world; for a
    non-finite one (or a NaN speed), max(0, the largest finite value) + :data:`NONFINITE_MARGIN`,
    i.e. a backward speed 1 m/s beyond the generation's slowest finite snake (1 m/s backwards if
    none is finite): always the worst of its generation, and finite."""
    f = -np.asarray(forward, dtype=np.float64).copy()
    ok = np.asarray(finite, dtype=bool) & np.isfinite(f)
    worst = max(0.0, float(f[ok].max())) if ok.any() else 0.0
    f[~ok] = worst + NONFINITE_MARGIN
    return f


def check_options(
    population: int, generations: int, sigma: float, wavelength_bounds, seed: int, settings: SnakeSettings
) -> None:
    """ValueError for options :func:`optimize_gait` cannot run with."""
    lo, hi = (float(v) for v in wavelength_bounds)
    if int(population) < 2:
        raise ValueError(f"population must be at least 2, got {population}")
    if int(generations) < 1:
        raise ValueError(f"generations must be at least 1, got {generations}")
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be positive, got {sigma}")
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"wavelength bounds must be 0 < lo < hi, got {lo:g}, {hi:g}")
    if int(seed) < 1:
        raise ValueError(f"seed must be at least 1 (cma takes 0 for a seed from the clock), got {seed}")
    if not lo <= settings.wavelength <= hi:
        raise ValueError(f"the start wavelength {settings.wavelength:g} L is outside the bounds {lo:g}..{hi:g} L")
    if any(not (math.isfinite(b) and b >= 0) for b in settings.b_coeff):
        raise ValueError(f"the start amplitudes must be >= 0 (the search's bound), got {list(settings.b_coeff)}")


def _none_if_nan(values) -> list:
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


@dataclass
class GaitOptimization:
    """:func:`optimize_gait`'s answer; speeds [m/s], amplitudes [N m], wavelengths [L]."""

    settings: SnakeSettings
    """The snake, its horizon (``periods``) and the start gait (``b_coeff``, ``wavelength``)."""
    population: int
    generations: int
    """Generations asked for (``gaits`` holds those run: fewer if cma stopped first)."""
    sigma: float
    wavelength_bounds: tuple[float, float]
    seed: int
    dtype: str
    device: str
    start_forward: float = math.nan
    """The start gait's forward speed (generation 0, world 0) [m/s]."""
    start_lateral: float = math.nan
    best_b_coeff: tuple[float, ...] = ()
    best_wavelength: float = math.nan
    best_forward: float = math.nan
    """The fastest finite gait of all generations, the start included [m/s]."""
    best_lateral: float = math.nan
    best_generation: int = -1
    best_world: int = -1
    gaits: list[np.ndarray] = field(default_factory=list)
    """Per generation, (population, 7): each world's six amplitudes and wavelength."""
    forward: list[np.ndarray] = field(default_factory=list)
    """Per generation, (population,) forward speeds [m/s] (NaN: non-finite)."""
    lateral: list[np.ndarray] = field(default_factory=list)
    finite: list[np.ndarray] = field(default_factory=list)
    fitness: list[np.ndarray] = field(default_factory=list)
    """Per generation, (population,) the values told to cma (:func:`cma_fitness`)."""
    sigmas: list[float] = field(default_factory=list)
    """cma's step size after each generation (normalised coordinates)."""
    generation_wall_s: list[float] = field(default_factory=list)
    stop: dict = field(default_factory=dict)
    """cma's termination criteria met before ``generations`` ran (empty: all ran)."""
    build_s: float = 0.0
    wall_s: float = 0.0
    """Wall time of the whole search, model build included [s]."""
    complete: bool = False

    @property
    def generation_best(self) -> list[float]:
        """The fastest finite forward speed of each generation [m/s] (NaN if none is finite)."""
        return [float(np.nanmax(f)) if np.isfinite(f).any() else math.nan for f in self.forward]

    @property
    def generation_mean(self) -> list[float]:
        """The mean forward speed over each generation's finite worlds [m/s] (NaN if none)."""
        return [float(np.mean(f[np.isfinite(f)])) if np.isfinite(f).any() else math.nan for f in self.forward]

    def as_dict(self) -> dict:
        """JSON-ready (speeds of non-finite worlds as null)."""
        s = self.settings
        return dict(
            settings=s.as_dict(),
            options=dict(
                population=self.population,
                generations=self.generations,
                sigma=self.sigma,
                sigma_units="normalised coordinates x = value / scale",
                scale=SCALE.tolist(),
                bounds=dict(amplitudes_N_m=[0.0, None], wavelength_L=list(self.wavelength_bounds)),
                nonfinite_score=f"max(0, worst finite -speed) + {NONFINITE_MARGIN} m/s",
                seed=self.seed,
                dtype=self.dtype,
                device=self.device,
            ),
            start=dict(
                b_coeff=list(s.b_coeff),
                wavelength=s.wavelength,
                forward_m_per_s=_none_if_nan([self.start_forward])[0],
                lateral_m_per_s=_none_if_nan([self.start_lateral])[0],
                forward_L_per_s=_none_if_nan([self.start_forward / s.base_length])[0],
            ),
            best=dict(
                b_coeff=list(self.best_b_coeff),
                wavelength=self.best_wavelength,
                forward_m_per_s=_none_if_nan([self.best_forward])[0],
                lateral_m_per_s=_none_if_nan([self.best_lateral])[0],
                forward_L_per_s=_none_if_nan([self.best_forward / s.base_length])[0],
                generation=self.best_generation,
                world=self.best_world,
            ),
            per_generation=dict(
                best_forward_m_per_s=_none_if_nan(self.generation_best),
                mean_forward_m_per_s=_none_if_nan(self.generation_mean),
                nonfinite_worlds=[int((~f).sum()) for f in self.finite],
                sigma=list(self.sigmas),
                wall_s=list(self.generation_wall_s),
            ),
            populations=dict(
                gaits=[g.tolist() for g in self.gaits],
                forward_m_per_s=[_none_if_nan(f) for f in self.forward],
                lateral_m_per_s=[_none_if_nan(f) for f in self.lateral],
                fitness=[f.tolist() for f in self.fitness],
            ),
            stop=dict(self.stop),
            build_s=self.build_s,
            wall_s=self.wall_s,
            complete=self.complete,
        )


def optimize_gait(
    *,
    settings: SnakeSettings | None = None,
    population: int = DEFAULT_POPULATION,
    generations: int = DEFAULT_GENERATIONS,
    sigma: float = DEFAULT_SIGMA,
    wavelength_bounds=DEFAULT_WAVELENGTH_BOUNDS,
    seed: int = DEFAULT_SEED,
    device: str = "cpu",
    dtype: str = "float64",
    progress: bool = True,
    callback=None,
) -> GaitOptimization:
    """CMA-ES (``cma.CMAEvolutionStrategy``, ask and tell) over the gait, from ``settings``' gait
    (default the example's optimised one) over ``settings.periods`` periods.

    Every generation is one batched model of ``population`` worlds (built once, started afresh
    from rest each generation) stepped by :func:`~warpworm.snake.run_snakes`. ``sigma``: the
    initial step in normalised coordinates (see the module's docstring); ``wavelength_bounds``
    (lo, hi) [L]; ``seed`` >= 1: cma's (0 would mean a seed from the clock). ``callback``: called
    with the result so far after every generation. Stops early only where cma's own termination
    criteria (other than the generation count) are met; those are in ``stop``."""
    import cma
    from tqdm.auto import tqdm

    s = SnakeSettings() if settings is None else settings
    check_options(population, generations, sigma, wavelength_bounds, seed, s)
    lo, hi = (float(v) for v in wavelength_bounds)
    res = GaitOptimization(
        settings=s,
        population=int(population),
        generations=int(generations),
        sigma=float(sigma),
        wavelength_bounds=(lo, hi),
        seed=int(seed),
        dtype=dtype,
        device=str(device),
    )
    t0 = time.perf_counter()
    x0 = np.array([*s.b_coeff, s.wavelength], dtype=np.float64) / SCALE
    lower = [0.0] * 6 + [lo / SCALE[6]]
    upper = [np.inf] * 6 + [hi / SCALE[6]]
    es = cma.CMAEvolutionStrategy(
        x0,
        float(sigma),
        {
            "popsize": int(population),
            "bounds": [lower, upper],
            "seed": int(seed),
            "maxiter": int(generations),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        },
    )
    es.inject([x0], force=True)  # the start gait is generation 0's first member
    model = build_continuum_snake(int(population), device=device, dtype=dtype, settings=s)
    solver = snake_solver(model, s)
    control = model.control()
    res.build_s = time.perf_counter() - t0
    bar = tqdm(total=int(generations), desc="snake gait CMA-ES", unit="gen", disable=not progress)
    steps = tqdm(total=s.last_record_step, unit="step", leave=False, disable=not progress)
    try:
        for g in range(int(generations)):
            tg = time.perf_counter()
            X = es.ask()
            x = np.array(X, dtype=np.float64)
            if g == 0 and not np.allclose(x[0], x0, rtol=1e-12, atol=0.0):
                raise RuntimeError("cma did not return the injected start gait as generation 0's first member")
            gaits = x * SCALE
            if g == 0:
                gaits[0] = [*s.b_coeff, s.wavelength]  # exactly the start, not x0 * SCALE's rounding
            set_gaits(model, control, gaits[:, :6], gaits[:, 6])
            steps.reset(total=s.last_record_step)
            steps.set_description(f"generation {g}")
            run = run_snakes(model, solver, model.state(), control, s, progress=lambda k: steps.update(k - steps.n))
            fitness = cma_fitness(run.forward, run.finite)
            es.tell(X, fitness.tolist())
            res.gaits.append(gaits)
            res.forward.append(run.forward.copy())
            res.lateral.append(run.lateral.copy())
            res.finite.append(run.finite.copy())
            res.fitness.append(fitness)
            res.sigmas.append(float(es.sigma))
            res.generation_wall_s.append(time.perf_counter() - tg)
            if g == 0:
                res.start_forward, res.start_lateral = float(run.forward[0]), float(run.lateral[0])
            ok = run.finite & np.isfinite(run.forward)
            if ok.any():
                w = int(np.flatnonzero(ok)[np.argmax(run.forward[ok])])
                if not run.forward[w] <= res.best_forward:  # also where best_forward is still NaN
                    res.best_forward, res.best_lateral = float(run.forward[w]), float(run.lateral[w])
                    res.best_b_coeff = tuple(float(v) for v in gaits[w, :6])
                    res.best_wavelength = float(gaits[w, 6])
                    res.best_generation, res.best_world = g, w
            res.wall_s = time.perf_counter() - t0
            bar.update(1)
            bar.set_postfix(best=f"{res.best_forward:.5f} m/s")
            stop = {k: v for k, v in es.stop().items() if k != "maxiter"}
            res.stop = {k: (v if isinstance(v, (int, float, str)) else str(v)) for k, v in stop.items()}
            if callback is not None and g + 1 < int(generations) and not stop:
                callback(res)  # the last generation's is the complete result's, below
            if stop:
                break
    finally:
        steps.close()
        bar.close()
    res.wall_s = time.perf_counter() - t0
    res.complete = True
    if callback is not None:
        callback(res)
    return res


def plot_speed_per_generation(res: GaitOptimization, path) -> None:
    """Best and mean forward speed per generation, and the start gait's as a horizontal line
    (PNG through :func:`~warpworm.rundir.files.atomic_output`; matplotlib's Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .rundir.files import atomic_output

    gens = np.arange(len(res.forward))
    example = tuple(res.settings.b_coeff) + (res.settings.wavelength,) == tuple(OPTIMIZED_COEFFICIENTS)
    start = "the example's optimised gait" if example else "the start gait"
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(gens, res.generation_best, marker="o", label="best of the generation")
    ax.plot(gens, res.generation_mean, marker=".", label="mean of its finite worlds")
    ax.axhline(res.start_forward, color="k", ls="--", lw=1, label=start)
    ax.set_xlabel("generation")
    ax.set_ylabel("average forward speed [m/s]")
    ax.set_title(
        f"continuum snake, CMA-ES: {res.population} gaits per generation, {res.settings.periods:g} periods",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    if len(gens) <= 20:
        ax.set_xticks(gens)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


__all__ = [
    "DEFAULT_GENERATIONS",
    "DEFAULT_POPULATION",
    "DEFAULT_SEED",
    "DEFAULT_SIGMA",
    "DEFAULT_WAVELENGTH_BOUNDS",
    "GaitOptimization",
    "NONFINITE_MARGIN",
    "SCALE",
    "check_options",
    "cma_fitness",
    "optimize_gait",
    "plot_speed_per_generation",
]
