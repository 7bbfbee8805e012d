"""Baselines for the crawl task: how far open-loop activation patterns move the crawling lattice
worm (:mod:`warpworm.crawl`), measured as the task measures it but independent of its env.

An episode is ``K`` actions, each the worm's 42 activations A in [0, 1] held for ``hold_s``
seconds (the task's default: K = 10 actions of T / K = 0.1 s, T = 1 s, at the config's dt =
2e-4 s, i.e. 500 substeps per action and 5,000 per episode), from the settled pose
(:func:`~warpworm.crawl.build_crawling_worm`'s start pose). Its **distance** is the displacement
of the junction centroid (:func:`~warpworm.crawl.junction_centroid`) along the worm's heading at
the start (:func:`~warpworm.crawl.body_heading`) over the episode [m]; its **lateral** drift is
the displacement along the start frame's left axis [m].

- :func:`open_loop_distance`: W patterns ``(W, K, 42)`` in one batched model, one world each;
  every baseline below goes through it;
- :func:`peristalsis_pattern`: the earthworm's gait, a travelling wave of ring contraction over the
  7 levels (from the head, level 6 at +x, to the tail by default), every ring at A = 1 for the
  ``duty`` fraction of its cycle; :func:`tune_peristalsis` grids its period, wavelength and
  direction in one batched model and keeps the farthest;
- :func:`direct_search`: an elitist evolutionary search over all K x 42 activations, each
  generation one batched model (started with the tuned wave, all-on/all-off alternation and
  random patterns; crossover and Gaussian mutation clipped to [0, 1]; a fixed seed);
- :func:`random_policy`: uniform random activations per action, the distance's mean and sd;
- :func:`episode_return`: the task's return for a distance and mean activation (its reward per
  action is displacement / 1e-4 m - 0.1 x mean activation, summed over the K actions).

Time on the CPU (2-core AMD EPYC, Warp 1.20.1, float32, the episode kernel ``path="episode"``,
which :func:`crawl_solver` picks): 82-89 us per world-substep for 1 to 64 worlds with the cores to
itself, ~0.43 s per world-episode of 5,000 substeps; 150-170 us when other jobs share the cores.
The default budget of ``scripts/crawl_baselines.py`` is 571 world-episodes: 153 peristalsis
candidates (:data:`DEFAULT_PERIOD_HOLDS` x (:data:`DEFAULT_WAVELENGTHS` x 2 directions + the
standing wave)), :data:`DEFAULT_GENERATIONS` x :data:`DEFAULT_POPULATION` = 12 x 32 = 384 search
episodes, :data:`DEFAULT_RANDOM_EPISODES` = 32 random ones and 2 references, plus settling the
worm once per process (2 s of one world). Measured: 240 s in all with the cores to itself (84 us
per world-substep: the grid 66 s, the search 159 s, the random policy 13 s, settling 1.3 s), 451 s
with a load average of ~7 on the 2 cores.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .crawl import body_heading, build_crawling_worm, crawl_config, crawl_solver, junction_centroid, worm_frame
from .worm import LatticeWorm, LatticeWormConfig

DEFAULT_ACTIONS = 10
"""K: actions per episode (the crawl task's default)."""
DEFAULT_EPISODE_DURATION = 1.0
"""T: episode duration [s] (the crawl task's default); each action is held for T / K."""
DEFAULT_PERIOD_HOLDS = (2, 3, 4, 5, 6, 7, 8, 9, 10)
"""Wave periods the tuner tries, in holds (multiples of T / K): 2 (alternation) .. K (one cycle per episode)."""
DEFAULT_WAVELENGTHS = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 10.0, 14.0)
"""Wavelengths the tuner tries, in levels (the worm has 7: 6 level spacings head to tail), plus the
standing wave (infinite wavelength: every ring in phase), which it adds once."""
DIRECTIONS = ("head_to_tail", "tail_to_head")
"""Directions a wave can travel along the body: from level 6 (the head, at +x) to level 0, or back."""
DEFAULT_POPULATION = 32
"""Patterns per generation of :func:`direct_search` (one batched model)."""
DEFAULT_GENERATIONS = 12
"""Generations of :func:`direct_search`, generation 0 (the start population) included."""
DEFAULT_SIGMA = 0.2
"""The largest standard deviation of the search's Gaussian mutation, in activation units (A in
[0, 1]); each child draws its own in [sigma / 8, sigma]."""
DEFAULT_RANDOM_EPISODES = 32
"""Episodes (worlds) of :func:`random_policy`."""
DEFAULT_SEED = 1
DISTANCE_SCALE = 1e-4
"""The crawl task's reward unit of displacement [m]: reward = displacement / 1e-4 m - ..."""
ACTIVATION_COST = 0.1
"""The crawl task's cost per unit of mean activation per action [reward]."""
_EDGE = 1e-9
"""Phase tolerance (in cycles) at the edges of a ring's on-interval, so rounding cannot flip a sample."""


# --------------------------------------------------------------------------- helpers
def hold_substeps(hold_s: float, dt: float) -> int:
    """Substeps of ``dt`` [s] in one action held for ``hold_s`` [s]; ValueError unless ``hold_s`` is
    a positive whole number of substeps (to 1e-6 of one)."""
    _check_seconds("hold_s", hold_s)
    n = hold_s / dt
    if round(n) < 1 or abs(n - round(n)) > 1e-6:
        raise ValueError(f"hold_s = {hold_s!r} s must be a whole number (>= 1) of substeps of dt = {dt!r} s")
    return int(round(n))


def _check_actions(K) -> int:
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"K (actions per episode) must be an integer >= 1, got {K!r}")
    return int(K)


def _check_seconds(name: str, value) -> float:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
    return float(value)


def _check_count(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_patterns(worm: LatticeWorm, patterns) -> np.ndarray:
    """``patterns`` as a float64 array ``(W, K, M)`` for ``worm`` (W its worlds, M its muscles),
    every entry finite and in [0, 1]; ValueError otherwise."""
    p = np.asarray(patterns, dtype=np.float64)
    W, M = worm.model.num_worlds, worm.muscle_count
    if p.ndim != 3 or p.shape[0] != W or p.shape[2] != M or p.shape[1] < 1:
        raise ValueError(
            f"patterns must be (worlds, actions, muscles) = ({W}, K >= 1, {M}) for this worm, got shape {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError("patterns must be finite")
    if p.min() < 0.0 or p.max() > 1.0:
        raise ValueError(f"activations must lie in [0, 1], got {p.min():.6g} .. {p.max():.6g}")
    return p


def episode_return(distance, mean_activation, K: int):
    """The crawl task's return [reward] of an episode of ``K`` actions that moved ``distance`` [m]
    with activations of mean ``mean_activation`` [-]: sum over actions of displacement /
    :data:`DISTANCE_SCALE` - :data:`ACTIVATION_COST` x the action's mean activation, i.e.
    distance / 1e-4 m - 0.1 K mean_activation."""
    return np.asarray(distance) / DISTANCE_SCALE - ACTIVATION_COST * int(K) * np.asarray(mean_activation)


# --------------------------------------------------------------------------- one batch
def open_loop_distance(worm: LatticeWorm, solver, patterns, hold_s: float, *, progress=None) -> dict:
    """Run world w of ``worm``'s model through ``patterns[w]`` (``(W, K, M)`` activations in
    [0, 1], W = the model's worlds, M its muscles): action k holds ``patterns[w, k]`` for ``hold_s``
    seconds (a whole number of the solver's substeps), all worlds in one batch, from the model's
    start pose (a fresh :meth:`~warpworm.model.Model.state`: the settled pose of
    :func:`~warpworm.crawl.build_crawling_worm`).

    Returns a dict of ``(W,)`` float64 arrays:

    - ``distance``: the junction centroid's displacement along the start heading [m];
    - ``lateral``: its displacement along the start frame's left axis (up x heading) [m];
    - ``finite``: whether the world stayed finite (``distance`` and ``lateral`` are NaN where not);
    - ``mean_activation``: the pattern's mean activation over actions and muscles [-].

    ``progress``: a callable given the number of actions done after each action (e.g. a tqdm
    bar's ``update``-style hook)."""
    if solver.model is not worm.model:
        raise ValueError("solver must step this worm's model (worm.solver(...) or crawl_solver(worm))")
    p = check_patterns(worm, patterns)
    n = hold_substeps(hold_s, solver.dt)
    state, control = worm.model.state(), worm.model.control()
    x0 = state.positions()
    c0, h0 = junction_centroid(worm, x0), body_heading(worm, x0)
    frame = worm_frame(h0)  # (W, 3, 3): forward, left, up
    for k in range(p.shape[1]):
        control.set_activations(p[:, k])
        solver.step(state, control, n)
        if progress is not None:
            progress(k + 1)
    x1 = state.positions()
    finite = ~state.nonfinite_worlds().astype(bool) & np.all(np.isfinite(x1), axis=(1, 2))
    d = junction_centroid(worm, x1) - c0
    local = np.einsum("wij,wj->wi", frame, d)
    distance = np.where(finite, local[:, 0], np.nan)
    lateral = np.where(finite, local[:, 1], np.nan)
    return dict(distance=distance, lateral=lateral, finite=finite, mean_activation=p.mean(axis=(1, 2)))


def run_patterns(
    patterns,
    hold_s: float,
    *,
    config: LatticeWormConfig | None = None,
    device: str = "cpu",
    dtype: str = "float32",
    progress=None,
) -> dict:
    """:func:`open_loop_distance` for ``patterns`` ``(W, K, M)`` on a new crawling worm of W worlds
    (``config`` or the bundled crawler) on ``device`` in ``dtype``, stepped by :func:`crawl_solver`."""
    p = np.asarray(patterns, dtype=np.float64)
    if p.ndim != 3 or p.shape[0] < 1:
        raise ValueError(f"patterns must be (worlds >= 1, actions, muscles), got shape {p.shape}")
    worm = build_crawling_worm(config, num_worlds=p.shape[0], device=device, dtype=dtype)
    return open_loop_distance(worm, crawl_solver(worm), p, hold_s, progress=progress)


def _bar(total: int, desc: str, unit: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled)


# --------------------------------------------------------------------------- patterns
def muscle_levels(worm: LatticeWorm) -> np.ndarray:
    """Each muscle's level ``(M,)`` (0 = tail, ``levels - 1`` = head); ValueError for a layout with a
    muscle between two levels (no ring to contract)."""
    levels = np.array([m.level for m in worm.muscles], dtype=np.int64)
    if np.any(levels < 0):
        raise ValueError(f"muscles {np.flatnonzero(levels < 0).tolist()} join two levels: not a ring layout")
    return levels


def ring_wave(
    levels: int,
    K: int,
    hold_s: float,
    period_s: float,
    wavelength_levels: float,
    duty: float = 0.5,
    direction: str = "head_to_tail",
) -> np.ndarray:
    """Which rings are on at each action, ``(K, levels)`` booleans: ring ``l`` is on at action k
    where the wave's phase at the action's middle time t_k = (k + 1/2) ``hold_s`` [s],

        phase = 2 pi (t_k / period_s - d_l / wavelength_levels),

    lies in [0, 2 pi duty) modulo 2 pi; d_l is the ring's distance in levels from where the wave
    starts: ``levels - 1 - l`` for ``"head_to_tail"`` (from the head, level ``levels - 1``, to the
    tail, level 0: a ring turns on 1 / wavelength_levels of a period after the one nearer the
    head), ``l`` for ``"tail_to_head"``. ``wavelength_levels = inf``: the standing wave (every
    ring in phase, direction immaterial). Phases within 1e-9 cycle of an edge count as on the
    edge (the interval is closed at 0, open at duty)."""
    K = _check_actions(K)
    levels = _check_count("levels", levels)
    _check_seconds("hold_s", hold_s)
    _check_seconds("period_s", period_s)
    lam = float(wavelength_levels)
    if math.isnan(lam) or lam <= 0:
        raise ValueError(f"wavelength_levels must be > 0 levels (inf: the standing wave), got {wavelength_levels!r}")
    if not (isinstance(duty, (int, float, np.floating)) and 0.0 <= duty <= 1.0):
        raise ValueError(f"duty must be a fraction in [0, 1], got {duty!r}")
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    ring = np.arange(levels)
    d = (levels - 1 - ring) if direction == "head_to_tail" else ring
    t = (np.arange(K) + 0.5) * float(hold_s)
    lag = d / lam if math.isfinite(lam) else np.zeros(levels)  # in cycles
    cycles = t[:, None] / float(period_s) - lag[None, :]
    frac = np.mod(cycles, 1.0)
    frac = np.where(frac > 1.0 - _EDGE, 0.0, frac)
    return frac < float(duty) - _EDGE


def peristalsis_pattern(
    worm: LatticeWorm,
    K: int,
    hold_s: float,
    period_s: float,
    wavelength_levels: float,
    duty: float = 0.5,
    direction: str = "head_to_tail",
) -> np.ndarray:
    """The earthworm's gait as ``(K, M)`` activations: every muscle of ring (level) l at A = 1
    while :func:`ring_wave` has that ring on at action k, else 0. ``period_s`` [s], the wave's
    period; ``wavelength_levels`` [levels], its length along the body (inf: a standing wave);
    ``duty`` [-], the fraction of a cycle a ring is contracted; ``direction``: ``"head_to_tail"``
    (the earthworm's: rings contract in a wave from level 6 at +x, the heading, to level 0) or
    ``"tail_to_head"``. Actions are sampled at their middle time (k + 1/2) ``hold_s`` [s]."""
    levels = muscle_levels(worm)
    on = ring_wave(worm.config.levels, K, hold_s, period_s, wavelength_levels, duty, direction)
    return on[:, levels].astype(np.float64)


def alternation_pattern(worm: LatticeWorm, K: int, start_on: bool = True) -> np.ndarray:
    """Every muscle on (A = 1) and off in turn, action by action, ``(K, M)``: on at even actions
    (``start_on``) or at odd ones."""
    K = _check_actions(K)
    on = (np.arange(K) % 2 == 0) == bool(start_on)
    return np.repeat(on[:, None], worm.muscle_count, axis=1).astype(np.float64)


# --------------------------------------------------------------------------- the tuner
@dataclass
class PeristalsisTuning:
    """:func:`tune_peristalsis`'s answer: the grid, each candidate's result, the farthest."""

    K: int
    hold_s: float
    """[s]"""
    candidates: list[dict]
    """Per world: ``period_s`` [s], ``period_holds``, ``wavelength_levels`` (inf: standing),
    ``duty``, ``direction``."""
    patterns: np.ndarray
    """(G, K, M) the candidates' activations."""
    distance: np.ndarray
    """(G,) [m] (NaN: non-finite)."""
    lateral: np.ndarray
    """(G,) [m]"""
    finite: np.ndarray
    mean_activation: np.ndarray
    best: int
    """Index of the farthest finite candidate (-1 if none is finite)."""
    wall_s: float = 0.0
    """Wall time, model build included [s]."""

    @property
    def best_pattern(self) -> np.ndarray:
        """(K, M) the farthest candidate's activations."""
        return self.patterns[self.best]

    @property
    def best_distance(self) -> float:
        """[m]"""
        return float(self.distance[self.best]) if self.best >= 0 else math.nan

    @property
    def best_candidate(self) -> dict:
        return dict(self.candidates[self.best]) if self.best >= 0 else {}

    def as_dict(self) -> dict:
        """JSON-ready (infinite wavelengths and non-finite distances as null)."""
        cands = [
            {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in c.items()}
            for c in self.candidates
        ]
        return dict(
            K=self.K,
            hold_s=self.hold_s,
            grid_size=len(self.candidates),
            candidates=cands,
            distance_m=_json_floats(self.distance),
            lateral_m=_json_floats(self.lateral),
            finite=[bool(f) for f in self.finite],
            mean_activation=_json_floats(self.mean_activation),
            best_index=self.best,
            best=cands[self.best] if self.best >= 0 else None,
            best_distance_m=_json_floats([self.best_distance])[0],
            best_pattern=self.best_pattern.tolist() if self.best >= 0 else None,
            patterns=self.patterns.astype(int).tolist() if np.all(self.patterns % 1 == 0) else self.patterns.tolist(),
            wall_s=self.wall_s,
        )


def peristalsis_grid(
    K: int,
    hold_s: float,
    *,
    period_holds=None,
    wavelengths=DEFAULT_WAVELENGTHS,
    directions=DIRECTIONS,
    duties=(0.5,),
    standing: bool = True,
) -> list[dict]:
    """The tuner's candidates: every ``period_holds`` (periods in holds, integers >= 2; default 2..K)
    x ``wavelengths`` (levels, > 0 finite) x ``directions`` x ``duties``, plus (``standing``) the
    standing wave at every period and duty once."""
    K = _check_actions(K)
    if period_holds is None:
        period_holds = tuple(range(2, max(K, 2) + 1))
    periods = [_check_count("period_holds entries", p, 2) for p in period_holds]
    lams = [float(x) for x in wavelengths]
    if any(not (math.isfinite(x) and x > 0) for x in lams):
        raise ValueError(f"wavelengths must be finite and > 0 levels (the standing wave is added apart), got {lams}")
    for d in directions:
        if d not in DIRECTIONS:
            raise ValueError(f"directions must be among {', '.join(DIRECTIONS)}, got {d!r}")
    for u in duties:
        if not (isinstance(u, (int, float)) and 0.0 < u < 1.0):
            raise ValueError(f"duties must be fractions in (0, 1), got {u!r}")
    out = []
    for u in duties:
        for p in periods:
            for lam in lams:
                for d in directions:
                    out.append(dict(period_holds=p, period_s=p * hold_s, wavelength_levels=lam, duty=u, direction=d))
            if standing:
                out.append(
                    dict(period_holds=p, period_s=p * hold_s, wavelength_levels=math.inf, duty=u, direction="standing")
                )
    if not out:
        raise ValueError("the peristalsis grid is empty")
    return out


def tune_peristalsis(
    K: int = DEFAULT_ACTIONS,
    hold_s: float = DEFAULT_EPISODE_DURATION / DEFAULT_ACTIONS,
    *,
    period_holds=None,
    wavelengths=DEFAULT_WAVELENGTHS,
    directions=DIRECTIONS,
    duties=(0.5,),
    config: LatticeWormConfig | None = None,
    device: str = "cpu",
    dtype: str = "float32",
    progress: bool = True,
) -> PeristalsisTuning:
    """Grid the travelling wave (:func:`peristalsis_grid`: periods ``period_holds`` x ``hold_s``
    [s], ``wavelengths`` [levels] and the standing wave, ``directions``, ``duties``) for an
    episode of ``K`` actions of ``hold_s`` seconds, all candidates in ONE batched model (one world
    each), and pick the farthest finite one."""
    t0 = time.perf_counter()
    K = _check_actions(K)
    cands = peristalsis_grid(
        K, hold_s, period_holds=period_holds, wavelengths=wavelengths, directions=directions, duties=duties
    )
    config = config or crawl_config()
    hold_substeps(hold_s, config.dt)
    worm = build_crawling_worm(config, num_worlds=len(cands), device=device, dtype=dtype)
    patterns = np.stack(
        [
            peristalsis_pattern(
                worm,
                K,
                hold_s,
                c["period_s"],
                c["wavelength_levels"],
                c["duty"],
                "head_to_tail" if c["direction"] == "standing" else c["direction"],
            )
            for c in cands
        ]
    )
    bar = _bar(K, f"peristalsis grid ({len(cands)} worlds)", "action", progress)
    try:
        r = open_loop_distance(worm, crawl_solver(worm), patterns, hold_s, progress=lambda k: bar.update(1))
    finally:
        bar.close()
    ok = r["finite"] & np.isfinite(r["distance"])
    best = int(np.flatnonzero(ok)[np.argmax(r["distance"][ok])]) if ok.any() else -1
    return PeristalsisTuning(
        K=K,
        hold_s=float(hold_s),
        candidates=cands,
        patterns=patterns,
        distance=r["distance"],
        lateral=r["lateral"],
        finite=r["finite"],
        mean_activation=r["mean_activation"],
        best=best,
        wall_s=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------- direct search
@dataclass
class DirectSearchResult:
    """:func:`direct_search`'s answer; distances [m], activations [-]."""

    K: int
    hold_s: float
    """[s]"""
    population: int
    generations: int
    sigma: float
    elite: int
    seed: int
    best_pattern: np.ndarray
    """(K, M) the farthest pattern of all generations."""
    best_distance: float
    """[m]"""
    best_lateral: float
    best_generation: int
    best_world: int
    start_distance: float
    """The farthest of the given start patterns (``initial``; NaN without) [m]."""
    history: list[float]
    """The best distance so far after each generation [m] (non-decreasing)."""
    generation_best: list[float] = field(default_factory=list)
    generation_mean: list[float] = field(default_factory=list)
    """Per generation, the best and the mean distance of its finite worlds [m]."""
    patterns: list[np.ndarray] = field(default_factory=list)
    """Per generation, (population, K, M) the patterns run."""
    distances: list[np.ndarray] = field(default_factory=list)
    """Per generation, (population,) their distances [m] (NaN: non-finite)."""
    origins: list[str] = field(default_factory=list)
    """Generation 0's members: "initial", "alternation", "random"."""
    generation_wall_s: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    """Wall time, model build included [s]."""

    @property
    def evaluations(self) -> int:
        """Episodes run: generations x population."""
        return sum(len(d) for d in self.distances)

    def as_dict(self, patterns: bool = True) -> dict:
        """JSON-ready; ``patterns``: include every generation's patterns."""
        out = dict(
            K=self.K,
            hold_s=self.hold_s,
            population=self.population,
            generations=self.generations,
            budget_episodes=self.evaluations,
            sigma=self.sigma,
            elite=self.elite,
            seed=self.seed,
            best_distance_m=_json_floats([self.best_distance])[0],
            best_lateral_m=_json_floats([self.best_lateral])[0],
            best_generation=self.best_generation,
            best_world=self.best_world,
            start_distance_m=_json_floats([self.start_distance])[0],
            best_pattern=self.best_pattern.tolist(),
            history_best_so_far_m=_json_floats(self.history),
            generation_best_m=_json_floats(self.generation_best),
            generation_mean_m=_json_floats(self.generation_mean),
            distances_m=[_json_floats(d) for d in self.distances],
            generation0_origins=list(self.origins),
            generation_wall_s=list(self.generation_wall_s),
            wall_s=self.wall_s,
        )
        if patterns:
            out["patterns"] = [p.tolist() for p in self.patterns]
        return out


def direct_search(
    K: int = DEFAULT_ACTIONS,
    hold_s: float = DEFAULT_EPISODE_DURATION / DEFAULT_ACTIONS,
    *,
    generations: int = DEFAULT_GENERATIONS,
    population: int = DEFAULT_POPULATION,
    sigma: float = DEFAULT_SIGMA,
    elite: int | None = None,
    initial=None,
    binary_fraction: float = 0.5,
    seed: int = DEFAULT_SEED,
    config: LatticeWormConfig | None = None,
    device: str = "cpu",
    dtype: str = "float32",
    progress: bool = True,
    callback=None,
) -> DirectSearchResult:
    """The farthest open-loop pattern (K x M activations, each action held ``hold_s`` seconds) found
    by an elitist evolutionary search on distance, in a budget of ``generations`` x
    ``population`` episodes; every generation is one batched model of ``population`` worlds
    (built once, each generation started afresh from the settled pose).

    Generation 0: the ``initial`` patterns (``(n, K, M)`` or ``(K, M)``, e.g. the tuned
    peristalsis), the all-on/all-off alternation (both phases: on at even actions, on at odd
    ones), then random patterns up to ``population``: uniform in [0, 1], and a ``binary_fraction``
    of them binary (each entry 0 or 1 with probability 1/2); with fewer slots than given
    patterns, the first ``population`` of them. Each later generation: ``population`` children of
    the ``elite`` farthest patterns found so far (default population // 4, at least 1), each a
    parent chosen uniformly among them, with probability 1/2 crossed with another (each action
    taken from either with probability 1/2), plus Gaussian noise on a random share (uniform in
    [0.05, 1], per child) of its entries, of an sd drawn per child log-uniformly in [``sigma`` / 8,
    ``sigma``] (activation units), clipped to [0, 1]. ``seed`` fixes the random numbers (NumPy
    ``default_rng``); the simulation is deterministic, so the same arguments give the same result.
    The best found is never worse than the best start pattern (both ran in the same model), and
    ``history`` (the best so far per generation) never falls. ``callback``: given the result so far
    after every generation."""
    t0 = time.perf_counter()
    K = _check_actions(K)
    P = _check_count("population", population, 2)
    G = _check_count("generations", generations, 1)
    if not (isinstance(sigma, (int, float, np.floating)) and math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive standard deviation in activation units, got {sigma!r}")
    E = max(1, P // 4) if elite is None else _check_count("elite", elite, 1)
    if E > P:
        raise ValueError(f"elite ({E}) must not exceed population ({P})")
    if not (isinstance(binary_fraction, (int, float)) and 0.0 <= binary_fraction <= 1.0):
        raise ValueError(f"binary_fraction must lie in [0, 1], got {binary_fraction!r}")
    _check_count("seed", seed, 0)
    config = config or crawl_config()
    hold_substeps(hold_s, config.dt)
    M = len(config.muscle_pairs if config.muscle_pairs is not None else config.ring_pairs())
    start = []
    if initial is not None:
        init = np.asarray(initial, dtype=np.float64)
        if init.ndim == 2:
            init = init[None]
        if init.ndim != 3 or init.shape[1:] != (K, M):
            raise ValueError(f"initial must be (K, M) or (n, K, M) = (.., {K}, {M}), got shape {init.shape}")
        if not np.all(np.isfinite(init)) or init.min() < 0 or init.max() > 1:
            raise ValueError("initial patterns must be finite activations in [0, 1]")
        start = [p for p in init]
    rng = np.random.default_rng(int(seed))
    worm = build_crawling_worm(config, num_worlds=P, device=device, dtype=dtype)
    origins = ["initial"] * len(start)
    members = start + [alternation_pattern(worm, K, True), alternation_pattern(worm, K, False)]
    origins += ["alternation", "alternation"]
    members, origins = members[:P], origins[:P]
    n_random = P - len(members)
    n_binary = int(round(binary_fraction * n_random))
    for i in range(n_random):
        if i < n_random - n_binary:
            members.append(rng.uniform(0.0, 1.0, (K, M)))
            origins.append("random")
        else:
            members.append((rng.uniform(0.0, 1.0, (K, M)) < 0.5).astype(np.float64))
            origins.append("random_binary")
    solver = crawl_solver(worm)
    res = DirectSearchResult(
        K=K,
        hold_s=float(hold_s),
        population=P,
        generations=G,
        sigma=float(sigma),
        elite=E,
        seed=int(seed),
        best_pattern=members[0].copy(),
        best_distance=math.nan,
        best_lateral=math.nan,
        best_generation=-1,
        best_world=-1,
        start_distance=math.nan,
        history=[],
        origins=origins,
    )
    pool_p = np.zeros((0, K, M))
    pool_d = np.zeros(0)
    pop = np.stack(members)
    from tqdm.auto import tqdm

    bar = tqdm(total=G, desc=f"crawl direct search ({P} per generation)", unit="gen", disable=not progress)
    steps = tqdm(total=K, unit="action", leave=False, disable=not progress)
    try:
        for g in range(G):
            tg = time.perf_counter()
            if g > 0:
                pop = _children(rng, pool_p, P, sigma)
            steps.reset(total=K)
            steps.set_description(f"generation {g}")
            r = open_loop_distance(worm, solver, pop, hold_s, progress=lambda k: steps.update(1))
            d = r["distance"]
            ok = r["finite"] & np.isfinite(d)
            res.patterns.append(pop.copy())
            res.distances.append(d.copy())
            res.generation_best.append(float(np.max(d[ok])) if ok.any() else math.nan)
            res.generation_mean.append(float(np.mean(d[ok])) if ok.any() else math.nan)
            if g == 0 and start:
                s = d[: len(start)]
                res.start_distance = float(np.nanmax(s)) if np.isfinite(s).any() else math.nan
            if ok.any():
                w = int(np.flatnonzero(ok)[np.argmax(d[ok])])
                if not d[w] <= res.best_distance:  # also while best_distance is NaN
                    res.best_distance, res.best_lateral = float(d[w]), float(r["lateral"][w])
                    res.best_pattern = pop[w].copy()
                    res.best_generation, res.best_world = g, w
                pool_p = np.concatenate([pool_p, pop[ok]])
                pool_d = np.concatenate([pool_d, d[ok]])
                keep = np.argsort(-pool_d, kind="stable")[:E]
                pool_p, pool_d = pool_p[keep], pool_d[keep]
            elif not len(pool_p):  # nothing finite yet: mutate this generation instead
                pool_p = pop[:E].copy()
            res.history.append(res.best_distance)
            res.generation_wall_s.append(time.perf_counter() - tg)
            res.wall_s = time.perf_counter() - t0
            bar.update(1)
            bar.set_postfix(best=f"{1e3 * res.best_distance:.3f} mm")
            if callback is not None:
                callback(res)
    finally:
        steps.close()
        bar.close()
    res.wall_s = time.perf_counter() - t0
    return res


def _children(rng: np.random.Generator, parents: np.ndarray, P: int, sigma: float) -> np.ndarray:
    """P children of ``parents`` ``(E, K, M)``: a uniform parent, crossed (probability 1/2) action by
    action with another, plus Gaussian noise on a random share of its entries, clipped to [0, 1].
    Each child draws its own noise sd log-uniformly in [sigma / 8, sigma] and its share uniformly in
    [0.05, 1], so a generation mixes small and sparse steps with large and dense ones (a fixed dense
    sd = 0.2 never improved on the tuned wave in 12 x 32 episodes; this did within 2 generations)."""
    E, K, M = parents.shape
    a = rng.integers(0, E, P)
    b = rng.integers(0, E, P)
    cross = (rng.uniform(size=P) < 0.5)[:, None] & (rng.uniform(size=(P, K)) < 0.5)
    kids = np.where(cross[:, :, None], parents[b], parents[a])
    sd = sigma * 2.0 ** rng.uniform(-3.0, 0.0, P)
    share = rng.uniform(0.05, 1.0, P)
    mask = rng.uniform(size=(P, K, M)) < share[:, None, None]
    kids = kids + mask * rng.normal(0.0, 1.0, (P, K, M)) * sd[:, None, None]
    return np.clip(kids, 0.0, 1.0)


# --------------------------------------------------------------------------- random policy
def random_policy(
    K: int = DEFAULT_ACTIONS,
    hold_s: float = DEFAULT_EPISODE_DURATION / DEFAULT_ACTIONS,
    *,
    episodes: int = DEFAULT_RANDOM_EPISODES,
    seed: int = DEFAULT_SEED,
    config: LatticeWormConfig | None = None,
    device: str = "cpu",
    dtype: str = "float32",
    progress: bool = True,
) -> dict:
    """Uniform random activations (each of the M muscles ~ U[0, 1], drawn afresh for every action)
    over ``episodes`` episodes of ``K`` actions of ``hold_s`` seconds, one world each in one batched
    model (NumPy ``default_rng(seed)``).

    Returns ``distance``, ``lateral`` (``(N,)`` [m]), ``finite``, ``mean_activation``, the
    ``patterns`` ``(N, K, M)``, ``mean`` and ``sd`` (sample sd, ddof = 1; 0 for one episode) of the
    finite distances [m], and ``wall_s``."""
    t0 = time.perf_counter()
    K = _check_actions(K)
    N = _check_count("episodes", episodes)
    _check_count("seed", seed, 0)
    config = config or crawl_config()
    hold_substeps(hold_s, config.dt)
    rng = np.random.default_rng(int(seed))
    worm = build_crawling_worm(config, num_worlds=N, device=device, dtype=dtype)
    patterns = rng.uniform(0.0, 1.0, (N, K, worm.muscle_count))
    bar = _bar(K, f"random policy ({N} worlds)", "action", progress)
    try:
        r = open_loop_distance(worm, crawl_solver(worm), patterns, hold_s, progress=lambda k: bar.update(1))
    finally:
        bar.close()
    d = r["distance"][r["finite"]]
    r.update(
        patterns=patterns,
        mean=float(d.mean()) if len(d) else math.nan,
        sd=float(d.std(ddof=1)) if len(d) > 1 else (0.0 if len(d) else math.nan),
        wall_s=time.perf_counter() - t0,
    )
    return r


def _json_floats(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).ravel()]


__all__ = [
    "ACTIVATION_COST",
    "DEFAULT_ACTIONS",
    "DEFAULT_EPISODE_DURATION",
    "DEFAULT_GENERATIONS",
    "DEFAULT_PERIOD_HOLDS",
    "DEFAULT_POPULATION",
    "DEFAULT_RANDOM_EPISODES",
    "DEFAULT_SEED",
    "DEFAULT_SIGMA",
    "DEFAULT_WAVELENGTHS",
    "DIRECTIONS",
    "DISTANCE_SCALE",
    "DirectSearchResult",
    "PeristalsisTuning",
    "alternation_pattern",
    "check_patterns",
    "crawl_solver",
    "direct_search",
    "episode_return",
    "hold_substeps",
    "muscle_levels",
    "open_loop_distance",
    "peristalsis_grid",
    "peristalsis_pattern",
    "random_policy",
    "ring_wave",
    "run_patterns",
    "tune_peristalsis",
]
