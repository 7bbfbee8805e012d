"""The continuum snake (Gazzola et al. 2018; PyElastica's ``examples/ContinuumSnakeCase``) in
warpworm: one rod on a ground plane with anisotropic kinetic friction, driven by a travelling wave
of muscle torques (SPEC section 8).

- :class:`SnakeSettings`: the example's parameters, SI units (``warpworm.snake_reference`` lists
  the lines of ``continuum_snake.py`` they come from);
- :func:`build_continuum_snake`: ``num_worlds`` copies of the example's snake as one batched
  :class:`~warpworm.model.Model`, each world's gait (six B-spline amplitudes and the wavelength)
  set through :func:`set_gaits`;
- :func:`run_snakes`: steps every world over the example's horizon, records the centre of mass as
  the example's callback does and returns each world's :func:`average_speed`, the example's
  post-processing; :func:`snake_solver` gives the solver at the example's step.

``warpworm snake`` runs one gait; ``warpworm snake --optimize`` searches the gait by CMA-ES
(:mod:`warpworm.snake_optimize`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

EXAMPLE = "PyElastica 1.0 examples/ContinuumSnakeCase/continuum_snake.py"
"""Where the set-up comes from."""

# examples/ContinuumSnakeCase/optimized_coefficients.txt of PyElastica (GazzolaLab/PyElastica):
# "3.4e-3,3.3e-3,4.2e-3,2.6e-3,3.6e-3,3.5e-3,1.0" -- six spline amplitudes [N m], then the
# wavelength [in units of L]; continuum_snake.py falls back to the same numbers when the file
# is absent.
OPTIMIZED_COEFFICIENTS = (3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3, 1.0)
OPTIMIZED_B_COEFF = np.array(OPTIMIZED_COEFFICIENTS[:-1])
"""The optimised B-spline amplitudes of the muscle torque [N m]."""
OPTIMIZED_B_COEFF.flags.writeable = False
OPTIMIZED_WAVELENGTH = float(OPTIMIZED_COEFFICIENTS[-1])
"""The optimised wavelength, in units of the rod's length (s runs over [0, 1])."""


@dataclass(frozen=True)
class SnakeSettings:
    """The continuum snake's parameters (SI units); the defaults are the example's."""

    b_coeff: tuple[float, ...] = OPTIMIZED_COEFFICIENTS[:-1]
    """B-spline amplitudes of the muscle torque [N m]."""
    wavelength: float = OPTIMIZED_WAVELENGTH
    """Wavelength of the torque wave, in units of L (s is the normalised arc length) [-]."""
    n_elem: int = 50
    """Elements [-]."""
    base_length: float = 0.35
    """Rod length L [m]."""
    radius_ratio: float = 0.011
    """Radius over length: r = 0.011 L [-]."""
    density: float = 1000.0
    """Density rho [kg/m^3]."""
    youngs_modulus: float = 1e6
    """Young's modulus E [Pa]."""
    poisson_ratio: float = 0.5
    """The example's G = E / (poisson_ratio + 1) [-] (SPEC's "E / 1.5")."""
    gravitational_acc: float = -9.80665
    """Gravity along y [m/s^2]."""
    period: float = 2.0
    """Period T of the muscle wave [s]; also its ramp-up time."""
    periods: float = 11.0
    """Periods simulated: final_time = (periods + 0.01) T [-]."""
    phase_shift: float = 0.0
    """Phase shift of the torque wave [rad]."""
    froude: float = 0.1
    """Froude number Fr setting mu = L / (T^2 |g| Fr) [-]."""
    k: float = 1.0
    """Contact stiffness [N/m]."""
    nu: float = 1e-6
    """Contact damping [N s/m]."""
    slip_velocity_tol: float = 1e-8
    """Slip velocity below which static friction acts [m/s]."""
    damping_constant: float = 2e-3
    """c of the deprecated damper protocol: v *= exp(-c dt) per step [1/s]."""
    dt: float = 1e-4
    """The example's ``time_step``: the damper's dt and total_steps = int(final_time / dt) [s]."""
    rendering_fps: int = 60
    """Callback rate: a record every int(1 / (fps dt)) steps [1/s]."""
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """First node's position [m]; (1e-15, 0, 0) moves every node sideways by 1e-15 m."""

    @property
    def base_radius(self) -> float:
        """r = 0.011 L [m]."""
        return self.base_length * self.radius_ratio

    @property
    def shear_modulus(self) -> float:
        """G = E / (0.5 + 1) [Pa]."""
        return self.youngs_modulus / (self.poisson_ratio + 1.0)

    @property
    def mu(self) -> float:
        """Forward kinetic friction coefficient L / (T^2 |g| Fr) [-]."""
        return self.base_length / (self.period * self.period * np.abs(self.gravitational_acc) * self.froude)

    @property
    def kinetic_mu_array(self) -> np.ndarray:
        """[forward, backward, sideways] kinetic friction coefficients [mu, 1.5 mu, 2 mu] [-]."""
        mu = self.mu
        return np.array([mu, 1.5 * mu, 2.0 * mu])

    @property
    def static_mu_array(self) -> np.ndarray:
        """Static friction coefficients: zero in the example [-]."""
        return np.zeros(3)

    @property
    def wave_number(self) -> float:
        """2 pi / wavelength [rad per unit normalised arc length]."""
        return 2.0 * np.pi / self.wavelength

    @property
    def final_time(self) -> float:
        """(periods + 0.01) T [s]."""
        return (self.periods + 0.01) * self.period

    @property
    def total_steps(self) -> int:
        """int(final_time / dt): 220199 for 11 periods (22.02 / 1e-4 rounds below 220200) [-]."""
        return int(self.final_time / self.dt)

    @property
    def step_dt(self) -> float:
        """The step PositionVerlet takes: final_time / total_steps, 1.0000045e-4 s by default [s]."""
        return self.final_time / self.total_steps

    @property
    def step_skip(self) -> int:
        """Steps between records: int(1 / (60 * 1e-4)) = 166 [-]."""
        return int(1.0 / (self.rendering_fps * self.dt))

    @property
    def last_record_step(self) -> int:
        """The step of the last record, (total_steps // step_skip) step_skip: the steps
        :func:`run_snakes` takes (the example's steps after it reach no record) [-]."""
        return (self.total_steps // self.step_skip) * self.step_skip

    def as_dict(self) -> dict:
        """JSON-ready: the fields plus the derived numbers."""
        out = asdict(self)
        out.update(
            base_radius=self.base_radius,
            shear_modulus=self.shear_modulus,
            mu=self.mu,
            kinetic_mu_array=self.kinetic_mu_array.tolist(),
            static_mu_array=self.static_mu_array.tolist(),
            wave_number=self.wave_number,
            final_time=self.final_time,
            total_steps=self.total_steps,
            step_dt=self.step_dt,
            step_skip=self.step_skip,
            last_record_step=self.last_record_step,
        )
        return out


class SnakeSpeed(NamedTuple):
    """:func:`average_speed`'s answer (the example's ``compute_projected_velocity``)."""

    forward: float
    """z component of the mean centre-of-mass velocity projected on the heading [m/s]."""
    lateral: float
    """x component of that same mean projected velocity [m/s] (the example's "lateral")."""
    heading: np.ndarray
    """(3,) unit mean heading: the mean over periods 2..N-1 of the per-period displacement."""
    velocity_along_heading: np.ndarray
    """(K, 3) the centre-of-mass velocity projected on the heading [m/s]."""
    velocity_across_heading: np.ndarray
    """(K, 3) the rest of the centre-of-mass velocity [m/s]."""
    period_step: int
    """Samples taken as one period: int(1 / ((t[-1] - t[-2]) / T)) [-]."""
    number_of_period: int
    """int(t[-1] / T) [-]."""


def average_speed(times, center_of_mass, velocity_center_of_mass, period: float) -> SnakeSpeed:
    """The average forward and lateral speed of the centre of mass [m/s], computed exactly as
    PyElastica's ``continuum_snake_postprocessing.compute_projected_velocity`` computes them.

    ``times`` (K,) [s], ``center_of_mass`` (K, 3) [m] and ``velocity_center_of_mass`` (K, 3)
    [m/s] are samples at a constant interval h from t = 0 (the example's: every 166 steps of
    ~1e-4 s, t = 0 included); ``period`` is T [s]. The example's arithmetic, step by step:

    1. period_step = int(1 / ((t[-1] - t[-2]) / T)): samples per period, rounded down (120 for
       the example's h = 0.0166 s and T = 2 s, so a "period" window is 1.992 s);
       number_of_period = int(t[-1] / T) (11 for 22.02 s);
    2. for i = 1 .. number_of_period - 2, the mean over the samples j in
       [(i + 1) P, (i + 2) P) of com[j] - com[j - P] (P = period_step): the displacement over one
       period; the heading is the mean of these, normalised;
    3. the velocity projected on the heading, (v . d) d, averaged over the samples from
       2 P to the end (t >= ~2 T: the first period ramps the torque up);
    4. forward = that mean vector's z component, lateral = its x component: the example's axes
       (the snake starts along +z, the plane's normal is y). Both are components of the
       motion *along the heading*: "lateral" is not the sideways velocity but the heading's drift
       off +z times the forward speed; forward is negative if the snake heads towards -z.

    Windows count samples, not seconds: a trajectory sampled at another rate gives other windows.
    Raises ValueError for fewer than three periods (the example would average an empty array).
    """
    time_per_period = np.asarray(times, dtype=np.float64) / period
    avg_velocity = np.asarray(velocity_center_of_mass, dtype=np.float64)
    center_of_mass = np.asarray(center_of_mass, dtype=np.float64)
    if avg_velocity.shape != center_of_mass.shape or center_of_mass.shape != (time_per_period.shape[0], 3):
        raise ValueError(
            f"average_speed: times {time_per_period.shape}, center_of_mass {center_of_mass.shape} and "
            f"velocity_center_of_mass {avg_velocity.shape} must be (K,), (K, 3), (K, 3)"
        )
    period_step = int(1.0 / (time_per_period[-1] - time_per_period[-2]))
    number_of_period = int(time_per_period[-1])
    if number_of_period - 2 <= 0:
        raise ValueError(f"average_speed: {time_per_period[-1]:.3g} periods recorded; at least 3 are needed")
    center_of_mass_averaged_over_one_period = np.zeros((number_of_period - 2, 3))
    for i in range(1, number_of_period - 1):
        center_of_mass_averaged_over_one_period[i - 1] = np.mean(
            center_of_mass[(i + 1) * period_step : (i + 2) * period_step]
            - center_of_mass[(i + 0) * period_step : (i + 1) * period_step],
            axis=0,
        )
    direction_of_rod = np.mean(center_of_mass_averaged_over_one_period, axis=0)
    direction_of_rod /= np.linalg.norm(direction_of_rod, ord=2)
    velocity_mag_in_direction_of_rod = np.einsum("ji,i->j", avg_velocity, direction_of_rod)
    velocity_in_direction_of_rod = np.einsum("j,i->ji", velocity_mag_in_direction_of_rod, direction_of_rod)
    velocity_in_rod_roll_dir = avg_velocity - velocity_in_direction_of_rod
    average_velocity_over_simulation = np.mean(velocity_in_direction_of_rod[period_step * 2 :], axis=0)
    return SnakeSpeed(
        forward=float(average_velocity_over_simulation[2]),
        lateral=float(average_velocity_over_simulation[0]),
        heading=direction_of_rod,
        velocity_along_heading=velocity_in_direction_of_rod,
        velocity_across_heading=velocity_in_rod_roll_dir,
        period_step=period_step,
        number_of_period=number_of_period,
    )


def build_continuum_snake(
    num_worlds: int = 1,
    device: str = "cpu",
    dtype: str = "float64",
    *,
    settings: SnakeSettings | None = None,
):
    """``num_worlds`` copies of the example's continuum snake as one :class:`~warpworm.model.Model`.

    The rod (``settings.n_elem`` elements from the origin along +z, normal +y), gravity along y,
    the muscle-torque wave of ``settings.b_coeff`` and ``settings.wavelength`` (ramped up over one
    period), the plane y = -r with the example's contact (k, nu) and kinetic friction
    [mu, 1.5 mu, 2 mu], and PyElastica's deprecated damper (``damping_constant_protocol``), whose
    dt is the example's ``time_step`` while the snake steps at :attr:`SnakeSettings.step_dt`, as
    the example does. Step it with ``RodSolver(model, dt=settings.step_dt)``; every world starts
    with the same gait (set others with :func:`set_gaits`). ``device``: a Warp device;
    ``dtype``: "float64" or "float32".
    """
    from .builder import RodAssemblyBuilder, damping_constant_protocol
    from .geometry import straight_rod_nodes

    s = SnakeSettings() if settings is None else settings
    if int(num_worlds) < 1:
        raise ValueError(f"num_worlds must be >= 1, got {num_worlds!r}")
    r = s.base_radius
    nodes = straight_rod_nodes(s.base_length, s.n_elem, start=np.asarray(s.start, dtype=np.float64))
    gamma_t, gamma_r = damping_constant_protocol(nodes, r, s.density, s.damping_constant)
    scale = s.dt / s.step_dt  # the damper's dt over the step's: exp(-c dt) per step, as the example
    b = RodAssemblyBuilder()
    rod = b.add_rod(
        nodes,
        radius=r,
        density=s.density,
        youngs_modulus=s.youngs_modulus,
        shear_modulus=s.shear_modulus,
        normal=[0.0, 1.0, 0.0],
        damping=gamma_t * scale,
        rotational_damping=gamma_r * scale,
    )
    b.set_gravity([0.0, s.gravitational_acc, 0.0])
    b.add_muscle_torques(
        rod,
        b_coeff=s.b_coeff,
        period=s.period,
        wave_number=s.wave_number,
        phase_shift=s.phase_shift,
        ramp_up_time=s.period,
        direction=[0.0, 1.0, 0.0],
        with_spline=True,
    )
    b.add_ground_plane(
        [0.0, -r, 0.0],
        [0.0, 1.0, 0.0],
        stiffness=s.k,
        damping=s.nu,
        kinetic_friction=s.kinetic_mu_array,
        static_friction=s.static_mu_array,
        slip_velocity_tol=s.slip_velocity_tol,
    )
    return b.finalize(num_worlds=int(num_worlds), dtype=dtype, device=device)


def snake_solver(model, settings: SnakeSettings | None = None, *, path: str | None = None):
    """A :class:`~warpworm.RodSolver` stepping ``model`` at the example's step,
    :attr:`SnakeSettings.step_dt`, on the one-launch episode kernel by default, on the CPU too
    (measured fastest for the snake there: docs/contact.md; ``path`` another). That step is 0.8
    of the snake's stability estimate, as in PyElastica, so the solver's warning that it leaves less
    than a 2x margin is silenced here (that warning only)."""
    import warnings

    from .solver import RodSolver, choose_path

    s = SnakeSettings() if settings is None else settings
    if path is None:
        try:
            path = choose_path(model, "episode")[0]
        except ValueError:  # one world does not fit a block's shared memory
            path = None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "dt = .* leaves less than a 2x margin", UserWarning)
        return RodSolver(model, dt=s.step_dt, path=path)


def gait_amplitudes(model, b_coeff) -> np.ndarray:
    """Each element's muscle-torque amplitude [N m], ``(W, elements)``, for ``b_coeff`` ``(W, 6)``
    (or ``(6,)`` for every world): the example's spline sampled at the rod's arc lengths, laid out
    as the model lays out its own (element j carries sample N-1-j)."""
    from .builder import muscle_torque_spline

    c = np.atleast_2d(np.asarray(b_coeff, dtype=np.float64))
    s = model.host.torque_s
    return np.stack([muscle_torque_spline(row, s) for row in c])


def set_gaits(model, control, b_coeff, wavelength) -> None:
    """Give world w the gait ``b_coeff[w]`` (six spline amplitudes [N m]) and ``wavelength[w]``
    [L] (``(6,)`` and a number: every world the same)."""
    w = model.num_worlds
    amplitude = gait_amplitudes(model, b_coeff)
    lam = np.broadcast_to(np.asarray(wavelength, dtype=np.float64), (w,))
    if amplitude.shape[0] == 1:
        amplitude = np.repeat(amplitude, w, axis=0)
    if amplitude.shape[0] != w:
        raise ValueError(f"b_coeff: {amplitude.shape[0]} gaits for {w} worlds")
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise ValueError(f"wavelength must be > 0 and finite, got {lam}")
    control.set_muscle_torques(amplitude=amplitude, wave_number=2.0 * np.pi / lam)


class SnakeRunResult(NamedTuple):
    """:func:`run_snakes`' answer, one entry per world."""

    forward: np.ndarray
    """(W,) average forward speed [m/s] (:func:`average_speed`; NaN for a world gone non-finite)."""
    lateral: np.ndarray
    """(W,) average lateral speed [m/s] (NaN likewise)."""
    finite: np.ndarray
    """(W,) whether the world's trajectory stayed finite."""
    times: np.ndarray
    """(K,) record times [s]."""
    center_of_mass: np.ndarray
    """(K, W, 3) centre of mass at the records [m]."""


def run_snakes(
    model, solver, state, control, settings: SnakeSettings | None = None, *, progress=None
) -> SnakeRunResult:
    """Step every world over the example's horizon (``settings.total_steps`` steps), recording the
    centre of mass and its velocity every ``settings.step_skip`` steps from step 0 as the example's
    callback does, and return each world's speeds by the example's post-processing.
    ``progress``: a callable given the steps done so far after every record (e.g. a tqdm update)."""
    s = SnakeSettings() if settings is None else settings
    m = model.host.node_mass
    total, skip = s.total_steps, s.step_skip
    times, com, vcom = [], [], []
    for k in range(0, total + 1, skip):
        if k:
            solver.step(state, control, skip)
            if progress is not None:
                progress(k)
        times.append(k * s.step_dt)
        com.append(np.einsum("n,wnc->wc", m, state.positions()) / m.sum())
        vcom.append(np.einsum("n,wnc->wc", m, state.velocities()) / m.sum())
    times, com, vcom = np.array(times), np.array(com), np.array(vcom)
    finite = np.all(np.isfinite(com), axis=(0, 2)) & np.all(np.isfinite(vcom), axis=(0, 2))
    forward = np.full(model.num_worlds, np.nan)
    lateral = np.full(model.num_worlds, np.nan)
    for w in np.flatnonzero(finite):
        speed = average_speed(times, com[:, w], vcom[:, w], s.period)
        forward[w], lateral[w] = speed.forward, speed.lateral
    return SnakeRunResult(forward=forward, lateral=lateral, finite=finite, times=times, center_of_mass=com)


__all__ = [
    "EXAMPLE",
    "OPTIMIZED_B_COEFF",
    "OPTIMIZED_COEFFICIENTS",
    "OPTIMIZED_WAVELENGTH",
    "SnakeRunResult",
    "SnakeSettings",
    "SnakeSpeed",
    "average_speed",
    "build_continuum_snake",
    "gait_amplitudes",
    "run_snakes",
    "set_gaits",
    "snake_solver",
]
