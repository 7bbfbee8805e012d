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
  each in the frame of the element it acts on (``director_collection[..., :-1] @ torque[..., 1:]``);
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
from dataclasses import dataclass, field

import numpy as np

from .snake import (  # noqa: F401  (the example's set-up and post-processing, re-exported)
    EXAMPLE,
    OPTIMIZED_B_COEFF,
    OPTIMIZED_COEFFICIENTS,
    OPTIMIZED_WAVELENGTH,
    SnakeSettings,
    SnakeSpeed,
    average_speed,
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
