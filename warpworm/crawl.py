"""The crawling lattice worm (SPEC section 8): the paper's worm unclamped, lying on its side on a
ground plane with friction taken about its heading, settled under gravity before it crawls.

- :func:`crawl_config`: the bundled ``assets/lattice_worm_crawl.toml`` (every value with its unit
  and source), with overrides;
- :func:`settled_pose`: the worm settled at zero activation for the config's ``settle_time``,
  computed once per (config, precision, device) in a process and cached;
- :func:`build_crawling_worm`: ``num_worlds`` such worms whose states and resets start from that
  settled pose (:meth:`~warpworm.model.Model.set_start_pose`);
- :func:`junction_centroid`, :func:`body_heading`, :func:`worm_frame`: where the worm is and where
  it points, from its junctions, as the crawl task observes and rewards them.
"""

from __future__ import annotations

import functools

import numpy as np

from .worm import LYING_HEADING, LatticeWorm, LatticeWormConfig, asset_path, build_lattice_worm

CRAWL_ASSET = "lattice_worm_crawl.toml"
"""The crawler's bundled config (beside ``lattice_worm.toml``)."""

UP = np.array([0.0, 0.0, 1.0])
"""The plane's normal: up [lab]."""


def crawl_config(**overrides) -> LatticeWormConfig:
    """The bundled crawler config, with ``overrides`` (LatticeWormConfig field names) applied."""
    config = LatticeWormConfig.from_toml(asset_path(CRAWL_ASSET))
    return config.replace(**overrides) if overrides else config


def _check_crawler(config: LatticeWormConfig) -> None:
    if not (config.lying and config.ground):
        raise ValueError("a crawling worm needs lying = true and a ground plane (ground = true); see crawl_config()")
    if config.clamp_base:
        raise ValueError("a crawling worm must not be clamped (clamp_base = false)")


@functools.lru_cache(maxsize=16)
def _settled(config: LatticeWormConfig, dtype: str, device: str) -> tuple[np.ndarray, np.ndarray]:
    worm = build_lattice_worm(config, num_worlds=1, device=device, dtype=dtype)
    state, control = worm.model.state(), worm.model.control()
    steps = int(round(config.settle_time / config.dt))
    if steps:
        crawl_solver(worm).step(state, control, steps)
    if state.nonfinite_worlds()[0]:
        raise FloatingPointError(f"the crawling worm went non-finite while settling for {config.settle_time} s")
    x, Q = state.positions()[0].astype(np.float64), state.directors()[0].astype(np.float64)
    x.flags.writeable = False
    Q.flags.writeable = False
    return x, Q


def settled_pose(
    config: LatticeWormConfig, dtype: str = "float32", device: str = "cpu"
) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (nodes, 3) [m], directors (elements, 3, 3))`` of one crawling worm after
    ``config.settle_time`` seconds at zero activation from its rest shape, stepped at
    ``config.dt`` in ``dtype`` on ``device`` (read-only arrays, cached per process: the same
    arguments give the same arrays)."""
    _check_crawler(config)
    return _settled(config, str(dtype), str(device))


def build_crawling_worm(
    config: LatticeWormConfig | None = None,
    *,
    num_worlds: int = 1,
    device: str = "cpu",
    dtype: str = "float32",
    **overrides,
) -> LatticeWorm:
    """``num_worlds`` crawling worms (``config`` or :func:`crawl_config`, with ``overrides``) in one
    model whose new states and resets start from the :func:`settled_pose` at rest."""
    config = config or crawl_config()
    if overrides:
        config = config.replace(**overrides)
    _check_crawler(config)
    worm = build_lattice_worm(config, num_worlds=num_worlds, device=device, dtype=dtype)
    worm.model.set_start_pose(*settled_pose(config, dtype, device))
    return worm


def crawl_solver(worm: LatticeWorm, path: str | None = None, **kwargs):
    """A :class:`~warpworm.RodSolver` of the crawling worm at its config's dt: on the one-launch
    episode kernel wherever one world fits a block (on the CPU too, where it is the fastest path
    for this worm, about 9x the per-rod path), else the device's path; ``path`` another."""
    from .solver import choose_path

    if path is None:
        try:
            path = choose_path(worm.model, "episode")[0]
        except ValueError:  # one world does not fit a block's shared memory
            path = None
    return worm.solver(path=path, **kwargs)


def junction_centroid(worm: LatticeWorm, positions: np.ndarray) -> np.ndarray:
    """Centroid of the junctions [m], ``(..., 3)``, from node positions ``(..., nodes, 3)``."""
    return worm.junction_points(positions).mean(axis=-2)


def body_heading(worm: LatticeWorm, positions: np.ndarray) -> np.ndarray:
    """The worm's heading in the plane, ``(..., 3)`` unit vectors: from the centroid of its base
    ring of junctions (level 0) to that of its top ring, projected into the plane."""
    j = worm.junction_points(positions)
    levels = np.array([jn.level for jn in worm.junctions])
    d = j[..., levels == worm.config.levels - 1, :].mean(axis=-2) - j[..., levels == 0, :].mean(axis=-2)
    d = d - (d @ UP)[..., None] * UP
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(n > 0, d / np.where(n > 0, n, 1.0), LYING_HEADING)


def worm_frame(heading: np.ndarray) -> np.ndarray:
    """Rows (forward, left, up) of the worm's frame, ``(..., 3, 3)``, for in-plane unit ``heading``
    ``(..., 3)``: a lab vector v has worm-frame coordinates ``frame @ v``."""
    h = np.asarray(heading, dtype=np.float64)
    left = np.cross(np.broadcast_to(UP, h.shape), h)
    return np.stack([h, left, np.broadcast_to(UP, h.shape)], axis=-2)


__all__ = [
    "CRAWL_ASSET",
    "UP",
    "body_heading",
    "build_crawling_worm",
    "crawl_config",
    "crawl_solver",
    "junction_centroid",
    "settled_pose",
    "worm_frame",
]
