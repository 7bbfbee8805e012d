"""PyElastica 1.0's continuum snake, the reference that warpworm's snake (ground contact with
anisotropic friction, muscle torques) is checked against (SPEC section 8).

The set-up is PyElastica's ``examples/ContinuumSnakeCase/continuum_snake.py`` (GazzolaLab/PyElastica)
in its contact-module form (``ea.Contact`` + ``Plane`` + ``RodPlaneContactWithAnisotropicFriction``;
PyElastica 1.0 no longer has the older forms' ``AnisotropicFrictionalPlane``), line by line. That
text still writes ``ea.defaultdict``, which 1.0 no longer exports; with ``collections.defaultdict``
in its place, its ``run_snake`` on PyElastica 1.0.0 gives this module's speeds to the last bit.
:func:`average_speed` is the example's post-processing
(``continuum_snake_postprocessing.compute_projected_velocity``, lines 88-143 of the version whose
``plot_video`` takes the ``xlim``/``ylim`` the example passes) on plain NumPy arrays, so the Warp
snake's trajectory goes through the same arithmetic (to the last bit on the example's record).

What the example does, and this module with it (line numbers of ``continuum_snake.py``):

- rod: ``CosseratRod.straight_rod`` with 50 elements from the origin along +z, normal +y,
  L = 0.35 m, r = 0.011 L, rho = 1000 kg/m^3, E = 1e6 Pa, G = E / (poisson_ratio + 1) with
  poisson_ratio = 0.5, i.e. E / 1.5 (lines 67-89);
- gravity -9.80665 m/s^2 along y (``GravityForces``, lines 93-96);
- ``MuscleTorques(base_length=L, b_coeff, period=2 s, wave_number=2 pi / wavelength,
  phase_shift=0, rest_lengths, ramp_up_time=period, direction=(0, 1, 0), with_spline=True)``
  (lines 106-118; b_coeff and the wavelength are the seven numbers of
  ``optimized_coefficients.txt``, the wavelength last). In 1.0 (``elastica/external_forces.py``)
  base_length is unused: s = cumsum(rest_lengths) / its last value (each element's end), the couple
  min(1, t / T) beta(s) sin(2 pi t / T - k s + phi) is laid out tail to head (reversed) along
  the direction, and couple j (j = 1..n-1) is added to element j and subtracted from element j-1,
  each in its own frame;
- ``Plane(origin (0, -r, 0), normal (0, 1, 0))`` and ``RodPlaneContactWithAnisotropicFriction(
  k=1, nu=1e-6, slip_velocity_tol=1e-8, static_mu_array=0, kinetic_mu_array=[mu, 1.5 mu, 2 mu])``
  with mu = L / (T^2 |g| Fr), Fr = 0.1 (lines 125-144): static friction is zero;
- ``AnalyticalLinearDamper(damping_constant=2e-3, time_step=1e-4)``, PyElastica's deprecated
  protocol (lines 146-152; ``elastica/dissipation.py``, ``_deprecated_damping_protocol``): after
  each step's dynamic update v *= exp(-c dt) on every node (gamma_t = c m_node) and
  omega *= exp(-c dt m_e J^-1) ** dilatation on every element (gamma_r = c m_e, m_e half of each
  neighbouring node's mass and the end nodes' wholly: the element's mass);
- ``PositionVerlet``, final_time = (11 + 0.01) T, total_steps = int(final_time / 1e-4) = 220199,
  stepped with dt = final_time / total_steps = 1.0000045e-4 s (lines 63-64, 224, 239-243), not
  1e-4 s, while the damper was told 1e-4 s;
- a callback every int(1 / (60 fps * 1e-4)) = 166 steps, from step 0 (``finalize`` calls it),
  recording time, step, node positions and velocities, centre-of-mass velocity and position,
  curvature, tangents and the axial slip function (lines 160-233).

Loads act in the order they were added (``synchronize`` runs its operators in registration order):
gravity, the muscle torques, then the contact, which reads the total force and so comes last.
"""

from __future__ import annotations

import time as _time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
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


RECORD_KEYS = (
    "time",
    "step",
    "position",
    "velocity",
    "avg_velocity",
    "center_of_mass",
    "curvature",
    "tangents",
    "friction",
)
"""What the example's callback records, in its names: time [s], step, node positions (3, n+1) [m]
and velocities [m/s], centre-of-mass velocity [m/s] and position [m], curvature kappa (3, n-1)
[1/m], tangents (3, n), and the axial slip function (3, n) (1 where static friction would act)."""


@dataclass
class SnakeRun:
    """:meth:`PyElasticaSnake.run`'s result."""

    settings: SnakeSettings
    record: dict[str, np.ndarray]
    """The callback's records as arrays, keyed as :data:`RECORD_KEYS`."""
    speed: SnakeSpeed
    """:func:`average_speed` of the record."""
    snapshots: dict[float, np.ndarray] = field(default_factory=dict)
    """Requested time [s] -> node positions (3, n+1) [m] at step round(time / step_dt)."""
    wall_s: float = 0.0
    """Wall time of the stepping (callbacks included, construction excluded) [s]."""


class PyElasticaSnake:
    """The example's simulator, built and finalized, ready to step.

    ``sim`` (the ``BaseSystemCollection``), ``rod`` (the ``CosseratRod``), ``plane``, ``stepper``
    (``PositionVerlet``), ``settings``; ``time`` [s] and ``steps`` so far; ``record`` the
    callback's lists (the example's ``pp_list``). :meth:`step` advances; :attr:`positions` and
    :attr:`velocities` are copies of the rod's node arrays, (3, n+1).
    """

    def __init__(self, settings: SnakeSettings) -> None:
        import elastica as ea
        from elastica._linalg import _batch_dot, _batch_product_k_ik_to_ik
        from elastica.contact_utils import (
            _find_slipping_elements,
            _node_to_element_velocity,
        )

        s = settings
        self.settings = s

        class SnakeSimulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks, ea.Contact):
            pass

        class ContinuumSnakeCallBack(ea.CallBackBaseClass):
            """The example's callback: every ``step_skip`` steps."""

            def __init__(self, step_skip: int, callback_params: dict) -> None:
                ea.CallBackBaseClass.__init__(self)
                self.every = step_skip
                self.callback_params = callback_params

            def make_callback(self, system, time, current_step: int) -> None:
                if current_step % self.every == 0:
                    p = self.callback_params
                    p["time"].append(time)
                    p["step"].append(current_step)
                    p["position"].append(system.position_collection.copy())
                    p["velocity"].append(system.velocity_collection.copy())
                    p["avg_velocity"].append(system.compute_velocity_center_of_mass())
                    p["center_of_mass"].append(system.compute_position_center_of_mass())
                    p["curvature"].append(system.kappa.copy())
                    p["tangents"].append(system.tangents.copy())
                    p["friction"].append(self.get_slip_velocity(system).copy())

            @staticmethod
            def get_slip_velocity(system) -> np.ndarray:
                axial_direction = system.tangents
                element_velocity = _node_to_element_velocity(
                    mass=system.mass, node_velocity_collection=system.velocity_collection
                )
                velocity_mag_along_axial_direction = _batch_dot(element_velocity, axial_direction)
                velocity_along_axial_direction = _batch_product_k_ik_to_ik(
                    velocity_mag_along_axial_direction, axial_direction
                )
                return _find_slipping_elements(velocity_along_axial_direction, s.slip_velocity_tol)

        sim = SnakeSimulator()
        direction = np.array([0.0, 0.0, 1.0])
        normal = np.array([0.0, 1.0, 0.0])
        rod = ea.CosseratRod.straight_rod(
            s.n_elem,
            np.array(s.start, dtype=np.float64),
            direction,
            normal,
            s.base_length,
            s.base_radius,
            s.density,
            youngs_modulus=s.youngs_modulus,
            shear_modulus=s.shear_modulus,
        )
        sim.append(rod)
        sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, s.gravitational_acc, 0.0]))
        self.muscle_kwargs = {
            "base_length": s.base_length,
            "b_coeff": np.array(s.b_coeff, dtype=np.float64),
            "period": s.period,
            "wave_number": s.wave_number,
            "phase_shift": s.phase_shift,
            "rest_lengths": rod.rest_lengths,
            "ramp_up_time": s.period,
            "direction": normal,
            "with_spline": True,
        }
        """The ``MuscleTorques`` keywords."""
        sim.add_forcing_to(rod).using(ea.MuscleTorques, **self.muscle_kwargs)
        plane = ea.Plane(plane_origin=np.array([0.0, -s.base_radius, 0.0]), plane_normal=normal)
        sim.append(plane)
        self.contact_kwargs = {
            "k": s.k,
            "nu": s.nu,
            "slip_velocity_tol": s.slip_velocity_tol,
            "static_mu_array": s.static_mu_array,
            "kinetic_mu_array": s.kinetic_mu_array,
        }
        """The ``RodPlaneContactWithAnisotropicFriction`` keywords."""
        sim.detect_contact_between(rod, plane).using(ea.RodPlaneContactWithAnisotropicFriction, **self.contact_kwargs)
        self.damper_kwargs = {"damping_constant": s.damping_constant, "time_step": s.dt}
        """The ``AnalyticalLinearDamper`` keywords (the deprecated protocol)."""
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, **self.damper_kwargs)
        self.record: dict[str, list] = defaultdict(list)
        sim.collect_diagnostics(rod).using(ContinuumSnakeCallBack, step_skip=s.step_skip, callback_params=self.record)
        sim.finalize()  # records step 0
        self.sim, self.rod, self.plane, self.stepper = sim, rod, plane, ea.PositionVerlet()
        self.time = 0.0
        self.steps = 0

    @property
    def step_dt(self) -> float:
        """The time step [s] (``settings.step_dt``, as the example steps)."""
        return self.settings.step_dt

    def step(self, n: int = 1) -> float:
        """Advance ``n`` PositionVerlet steps (the callback records as it goes); returns the time [s]."""
        sim, stepper, dt = self.sim, self.stepper, self.step_dt
        t = self.time
        for _ in range(n):
            t = stepper.step(sim, t, dt)
        self.time = t
        self.steps += n
        return float(t)

    @property
    def positions(self) -> np.ndarray:
        """Node positions (3, n+1) [m], a copy."""
        return self.rod.position_collection.copy()

    @property
    def velocities(self) -> np.ndarray:
        """Node velocities (3, n+1) [m/s], a copy."""
        return self.rod.velocity_collection.copy()

    def record_arrays(self) -> dict[str, np.ndarray]:
        """The callback's records so far as arrays (``time`` (K,), ``position`` (K, 3, n+1), ...)."""
        return {key: np.asarray(self.record[key]) for key in RECORD_KEYS}

    def run(self, steps: int | None = None, *, snapshot_times=()) -> SnakeRun:
        """Step to ``steps`` (default the example's total_steps, 11.01 periods) from where it is, keeping the node
        positions at ``snapshot_times`` [s] (each at step round(t / step_dt)), and compute :func:`average_speed`."""
        total = self.settings.total_steps if steps is None else int(steps)
        marks = sorted({round(t / self.step_dt): float(t) for t in snapshot_times}.items())
        snapshots = {}
        t0 = _time.perf_counter()
        for mark, t in marks:
            if self.steps <= mark <= total:
                self.step(mark - self.steps)
                snapshots[t] = self.positions
        self.step(total - self.steps)
        wall = _time.perf_counter() - t0
        record = self.record_arrays()
        speed = average_speed(record["time"], record["center_of_mass"], record["avg_velocity"], self.settings.period)
        return SnakeRun(settings=self.settings, record=record, speed=speed, snapshots=snapshots, wall_s=wall)


def pyelastica_continuum_snake(
    b_coeff=OPTIMIZED_B_COEFF,
    wavelength: float = OPTIMIZED_WAVELENGTH,
    *,
    dt: float = 1e-4,
    periods: float = 11.0,
    damping_constant: float = 2e-3,
    start=(0.0, 0.0, 0.0),
    **settings,
) -> PyElasticaSnake:
    """PyElastica 1.0's continuum snake as the example sets it up, finalized at t = 0.

    ``b_coeff`` [N m] and ``wavelength`` [L]: the muscle wave (default the optimised ones);
    ``dt`` [s]: the example's ``time_step`` (the damper's dt; it steps final_time / total_steps);
    ``periods``: the run's length in periods of T = 2 s (plus 0.01); ``damping_constant`` [1/s];
    ``start`` [m]: the first node (the rod runs along +z from it); any other
    :class:`SnakeSettings` field by keyword. ``.run()`` integrates the example's 11.01 periods.
    """
    s = SnakeSettings(
        b_coeff=tuple(float(b) for b in np.asarray(b_coeff).ravel()),
        wavelength=float(wavelength),
        dt=float(dt),
        periods=float(periods),
        damping_constant=float(damping_constant),
        start=tuple(float(x) for x in start),
        **settings,
    )
    return PyElasticaSnake(s)


def stored_continuum_snake() -> dict:
    """The stored measurement of ``scripts/pyelastica_snake.py`` (``assets/reference/continuum_snake.json``):
    speeds [m/s], wall time, the node positions at t = 0.5 s, the rounding-sensitivity numbers, settings, host."""
    import json

    from .worm import asset_path

    with open(asset_path("reference/continuum_snake.json")) as f:
        return json.load(f)
