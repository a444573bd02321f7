"""The ``jet`` estimator on a run: the measured lattice as a sampled surface (docs/swarm.md, "jet").

Every agent at every communication time reads its position (x + n_x, y + n_y) and the field there,
F(x, y) + n_z (F as the ``ambient`` estimator gets it). Those points, pooled over the whole run, are samples of
the surface; ``jet`` reads K at each of them from the osculating jet of the samples around it. It is a pure
function of the samples and the declared noise (geoswarm.runtime.sensing), no generated code called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geoswarm.runtime.backends.source import RowFunction

from .config import SwarmConfig


def measured_points(x: np.ndarray, F: RowFunction, noise: np.ndarray | None) -> np.ndarray:
    """The measured 3-D points [j, agent, 3] of true chart positions ``x`` [j, agent, 2]: x + n_x, y + n_y and
    F(x, y) + n_z, with ``noise`` [j, agent, 3] (None: exact)."""
    height = F(x.reshape(-1, 2)).reshape(*x.shape[:-1], 1)
    pts = np.concatenate([x, height], axis=-1)
    return pts if noise is None else pts + noise


NARROWEST = 3  # points per lattice axis a quadric across it needs: on fewer no jet is determined


def jet_on_lattice(
    points: np.ndarray, cfg: SwarmConfig, threads: int = 1, out: tuple[Any, Any] | None = None
) -> tuple[Any, Any]:
    """K and its error bar E [j, agent] of the ``jet`` estimator at every measured point of ``points``
    [j, agent, 3]: the lattice jet (sensing/lattice_jet.py; polynomials in the agent index and the time),
    told the run's declared noise (``noise_pos`` on x and y, ``sigma_height`` on the height; the ambient
    model) and ``cfg``'s ``jet_radius`` / ``jet_degree`` (None: chosen). The window is chosen once for the
    run and filtered band of rows by band of rows into K and E, so the jet holds a band's work, not the
    lattice's (the numbers are the one-shot lattice_jet's, bit for bit), ``threads`` bands at once, into
    ``out`` (K, E: arrays or RowFiles written by rows) when given. On a lattice narrower than the lattice
    jet's least window: :func:`narrow_jet`."""
    if not jet_fits(*points.shape[:2]):
        K, E = narrow_jet(points, cfg)
        if out is None:
            return K, E
        out[0][:], out[1][:] = K, E
        return out
    from geoswarm.runtime.sensing.lattice_jet import lattice_jet_rows  # the sensing library: only when the jet runs

    K, E = out if out is not None else (np.empty(points.shape[:2]), np.empty(points.shape[:2]))
    for rows, est in lattice_jet_rows(
        points,
        sigma_pos=cfg.noise_pos,
        sigma_height=cfg.sigma_height,
        radius=cfg.jet_radius,
        degree=cfg.jet_degree,
        model="ambient",
        threads=threads,
    ):
        K[rows], E[rows] = est.K, est.E
    return K, E


def narrow_jet(points: np.ndarray, cfg: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """K and E [j, agent] of a lattice narrower than the lattice jet's least window (fewer than 6 followers,
    or under 7 communication times): the PCA jet (sensing/jet.py ``jet_curvature``) on the run's measured
    points as scattered samples, with the run's declared noise and ``jet_radius`` / ``jet_degree``; NaN
    everywhere on a lattice narrower than NARROWEST points on an axis (:func:`narrow_reason`)."""
    from geoswarm.runtime.sensing import jet_curvature  # the sensing library: only when the jet runs

    shape = points.shape[:2]
    if narrow_reason(*shape) is not None:
        return np.full(shape, np.nan), np.full(shape, np.nan)
    flat = points.reshape(-1, 3)
    est = jet_curvature(flat, flat, cfg.noise_pos, cfg.sigma_height, cfg.jet_radius, cfg.jet_degree, model="ambient")
    return est.K.reshape(shape), est.E.reshape(shape)


def narrow_reason(times: int, agents: int) -> str | None:
    """Why no jet estimates a lattice of ``times`` × ``agents`` (fewer than NARROWEST points on an axis: the
    surface's curvature across it is undetermined), in one line; None when one does."""
    if min(times, agents) >= NARROWEST:
        return None
    return (
        f"the lattice of {agents} agents x {times} communication times has fewer than {NARROWEST} points on an "
        "axis: no jet determines the curvature across it"
    )


def jet_fits(times: int, agents: int) -> bool:
    """Whether a lattice of ``times`` × ``agents`` holds the lattice jet's least window (2·MIN_HALF + 1 points
    per axis); a narrower one gets :func:`narrow_jet`."""
    from geoswarm.runtime.sensing.lattice_jet import MIN_HALF

    return min(times, agents) >= 2 * MIN_HALF + 1
