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


def jet_on_lattice(
    points: np.ndarray, cfg: SwarmConfig, threads: int = 1, out: tuple[Any, Any] | None = None
) -> tuple[Any, Any]:
    """K and its error bar E [j, agent] of the ``jet`` estimator at every measured point of ``points``
    [j, agent, 3]: the lattice jet (sensing/lattice_jet.py; polynomials in the agent index and the time),
    told the run's declared noise (``noise_pos`` on x and y, ``sigma_height`` on the height; the ambient
    model) and ``cfg``'s ``jet_radius`` / ``jet_degree`` (None: chosen). The window is chosen once for the
    run and filtered band of rows by band of rows into K and E, so the jet holds a band's work, not the
    lattice's (the numbers are the one-shot lattice_jet's, bit for bit), ``threads`` bands at once, into
    ``out`` (K, E: arrays or RowFiles written by rows) when given."""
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


def jet_fits(times: int, agents: int) -> bool:
    """Whether a lattice of ``times`` × ``agents`` holds the lattice jet's least window (2·MIN_HALF + 1 points
    per axis); on a narrower one the jet is NaN everywhere, which is not a run without estimates."""
    from geoswarm.runtime.sensing.lattice_jet import MIN_HALF

    return min(times, agents) >= 2 * MIN_HALF + 1
