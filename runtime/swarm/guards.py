"""The run's guards (docs/swarm.md, "When a run fails"): every agent stays in the folder's declared domain, on
points where g is a metric, at unit metric speed; the first agent that does not fails the run, named with its
time.

A geodesic of the chart can reach the edge of the region where F is real (the rim of a hemisphere) without
any RK4 stage leaving it: the chart speed goes to zero there, the stepper turns back, and every value stays
finite. Its metric speed, constant along an exact geodesic, is what shows it: it drifts from 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend

# codegen.potential.DEFAULT_BOX (not imported: that loads SymPy). A coordinate left at it was given no
# --domain: the box is then only where generate sampled, not a domain a run must stay in.
DEFAULT_BOX = (-2.0, 2.0)
SPEED_TOL = 1e-2  # a unit-speed geodesic further than this from 1 is lost (the paper cases stay within 1e-10)


@dataclass(frozen=True)
class Domain:
    """The declared box of each coordinate given a ``--domain`` (index, name, low, high)."""

    bounds: tuple[tuple[int, str, float, float], ...]

    @classmethod
    def of(cls, manifest: Manifest) -> Domain:
        """The coordinates of ``manifest`` whose box is not the default one."""
        out = []
        for i, name in enumerate(manifest.coords):
            lo, hi = (float(v) for v in manifest.domain.get(name, DEFAULT_BOX))
            if (lo, hi) != DEFAULT_BOX:
                out.append((i, name, lo, hi))
        return cls(tuple(out))

    def outside(self, x: np.ndarray) -> np.ndarray:
        """Whether each point of ``x`` [..., n] lies outside the box (NaN counts as outside)."""
        bad = np.zeros(x.shape[:-1], bool)
        for i, _, lo, hi in self.bounds:
            bad |= ~((x[..., i] >= lo) & (x[..., i] <= hi))
        return bad

    def describe(self, point: np.ndarray) -> str:
        """The first bound ``point`` breaks, as ``x = 0.95 outside [-0.9, 0.9]``."""
        for i, name, lo, hi in self.bounds:
            if not lo <= point[i] <= hi:
                return f"{name} = {point[i]:.6g} outside [{lo:g}, {hi:g}]"
        return "inside"


def metric_rows(lib: Backend, X: np.ndarray, p: Any) -> tuple[np.ndarray, np.ndarray]:
    """g at the rows of X (NaN rows where the library refuses a point) and whether each row is a metric:
    finite, g₁₁ > 0 and det g > 0 (positive definite, n = 2)."""
    g = lib.call("metric", X, p, check=False).reshape(-1, 2, 2)
    with np.errstate(invalid="ignore", over="ignore"):  # NaN rows are the library's refusals: judged below
        ok = np.all(np.isfinite(g), axis=(1, 2)) & (g[:, 0, 0] > 0) & (np.linalg.det(g) > 0)
    return g, ok


def check_start(lib: Backend, domain: Domain, x0: np.ndarray, p: Any) -> None:
    """Refuse a head that starts outside the declared domain or where g is no metric, naming ``--head``."""
    where = ", ".join(f"{v:g}" for v in x0)
    if domain.outside(x0[None])[0]:
        raise InputError(f"head starts at ({where}), outside the declared domain: {domain.describe(x0)}", param="head")
    _, ok = metric_rows(lib, x0[None], p)
    if not ok[0]:
        values = ", ".join(f"{k} = {v:g}" for k, v in zip(lib.manifest.runtime_params, p, strict=False))
        raise InputError(
            f"head starts at ({where}), where g is not a metric (F is not real or not finite there"
            + (f" with {values})" if values else ")"),
            param="head",
        )


def check_head_start(lib: Backend, head: tuple[float, ...], p: Any) -> None:
    """:func:`check_start` for a run's ``head`` on a loaded surface, before anything is written (``simulate``,
    ``control``); a folder that is no Riemannian surface is left to the run's own refusal."""
    if lib.manifest.dim == 2 and lib.manifest.riemannian:
        check_start(lib, Domain.of(lib.manifest), np.array(head[:2], float), p)


def check_states(
    lib: Backend, domain: Domain, x: np.ndarray, vel: np.ndarray, t: np.ndarray, p: Any, head: bool = False
) -> None:
    """Fail the run at the first (time, agent) of ``x``/``vel`` [k, agent, n] outside the declared domain,
    where g is not a metric, or off unit metric speed; ``t`` holds the times of the rows. ``head``: the rows
    are the head's (agent 0) alone."""
    shape = x.shape[:2]
    n = x.shape[-1]
    g, metric = metric_rows(lib, x.reshape(-1, n), p)
    v = vel.reshape(-1, n)
    with np.errstate(invalid="ignore", over="ignore"):
        speed = np.sqrt(np.abs(np.einsum("xi,xij,xj->x", v, g, v)))
    outside = domain.outside(x).reshape(-1)
    drift = ~(np.abs(speed - 1) <= SPEED_TOL)
    bad = outside | ~metric | drift
    if not bad.any():
        return
    row = int(np.argmax(bad))
    k, i = divmod(row, shape[1])
    who = "the head (agent 0)" if head or i == 0 else f"agent {i}"
    when = f"t = {t[k]:g}"
    if outside[row]:
        why = f"left the declared domain at {when} ({domain.describe(x.reshape(-1, n)[row])})"
    elif not metric[row]:
        why = f"reached a point where g is not a metric at {when}: it left the domain where F is real and finite"
    else:
        why = (
            f"lost unit speed at {when} (|x'|_g = {speed[row]:.3g}): the integration crossed a singularity, "
            "the edge of the domain where F is real"
        )
    raise SimulationError(f"{who} {why}")


def nonfinite_at(exc: NonFiniteError, agents: int, t: np.ndarray) -> SimulationError:
    """A generated function's refusal of row ``exc.row`` of a [k, agent] batch, as the agent and time."""
    k, i = divmod(exc.row, agents)
    who = "the head (agent 0)" if i == 0 else f"agent {i}"
    return SimulationError(f"{who} at t = {t[k]:g}: {exc.fn} is not finite there (F is not real or not finite)")
