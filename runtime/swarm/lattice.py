"""The swarm lattice (docs/swarm.md): head geodesic, orthogonal geodesic family, followers at i·d.

All integration is batched: the head is one state, the orthogonal geodesics
are one batch of Jacobi states integrated together (C ``_n`` steppers or
CasADi ``map``); Python only loops over the output stations s = i·d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from geoswarm.codegen.errors import NonFiniteError, SimulationError
from geoswarm.runtime.backends import Backend

from .config import PAD, SwarmConfig
from .guards import Domain, check_start, check_states, nonfinite_at

EPS = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass
class Lattice:
    """Agent states at the padded communication times t_{−2}..t_{J+2} (index k = j + PAD).

    ``x``, ``vel``, ``jac``: [k, agent, coord] positions, geodesic tangents γ_j'
    and Jacobi vectors; ``e``: orientation; ``J``: signed scalar Jacobi field
    g(J, e); ``jac_d``: Jacobi derivative vectors (for root refinement).
    """

    t: np.ndarray
    x: np.ndarray
    vel: np.ndarray
    jac: np.ndarray
    jac_d: np.ndarray
    e: np.ndarray
    J: np.ndarray


def rotate(
    lib: Backend, X: np.ndarray, V: np.ndarray, p: Any, sign: float = 1.0, g: np.ndarray | None = None
) -> np.ndarray:
    """R₊ v = √det g · g⁻¹ ε v (a +90° turn in the metric); ``sign = −1`` gives R₋; ``g`` [rows, 2, 2]: the
    metric at X when the caller has it (the same numbers as evaluating it again)."""
    g = lib.call("metric", X, p).reshape(-1, 2, 2) if g is None else g
    ginv = lib.call("metric_inv", X, p).reshape(-1, 2, 2)
    ev = V @ EPS.T
    turned: np.ndarray = sign * np.sqrt(np.linalg.det(g))[:, None] * np.einsum("xij,xj->xi", ginv, ev)
    return turned


def gdot(lib: Backend, X: np.ndarray, A: np.ndarray, B: np.ndarray, p: Any, g: np.ndarray | None = None) -> np.ndarray:
    """g(A, B) row by row, with g evaluated at the rows of X (``g``: already evaluated there)."""
    g = lib.call("metric", X, p).reshape(-1, 2, 2) if g is None else g
    out: np.ndarray = np.einsum("xi,xij,xj->x", A, g, B)
    return out


def _substeps(length: float, step: float) -> tuple[int, float]:
    m = max(1, math.ceil(abs(length) / step - 1e-9))
    return m, length / m


def _ivp(lib: Backend, rhs: str, S0: np.ndarray, p: Any, t_eval: np.ndarray) -> np.ndarray:
    """DOP853 over the whole batch as one system; returns states at t_eval, shape (len(t_eval), *S0.shape)."""
    shape = S0.shape

    def fun(t: float, y: np.ndarray) -> np.ndarray:
        return lib.call(rhs, y.reshape(shape), p).ravel()

    from scipy.integrate import solve_ivp  # only for --reference: SciPy's import costs more than a run

    sol = solve_ivp(fun, (t_eval[0], t_eval[-1]), S0.ravel(), method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
    if not sol.success:
        raise SimulationError(f"reference integration failed: {sol.message}")
    states: np.ndarray = sol.y.T.reshape(len(t_eval), *shape)
    return states


class _MarchError(Exception):
    def __init__(self, station: int, row: int):
        super().__init__(station, row)
        self.station, self.row = station, row


def _march(lib: Backend, stepper: str, S: np.ndarray, p: Any, length: float, stations: int, step: float) -> np.ndarray:
    """RK4 from S through ``stations`` equal intervals of ``length``; returns states at every station (incl. 0)."""
    m, h = _substeps(length, step)
    pv = np.asarray(p, float)  # converted once, not at every station
    march = getattr(lib, "march", None)  # the C backend's loop over the stations (less overhead per call)
    if march is not None and len(S) and getattr(lib, "dtype", None) == np.float64:
        try:
            return np.asarray(march(stepper, S, pv, h, m, stations))
        except NonFiniteError as exc:
            raise _MarchError(getattr(exc, "station", 0), exc.row) from None
    out = np.empty((stations + 1, *S.shape))
    out[0] = S
    for station in range(1, stations + 1):
        try:
            out[station] = lib.step(stepper, out[station - 1], pv, h, steps=m)
        except NonFiniteError as exc:
            raise _MarchError(station, exc.row) from None
    return out


def head_states(lib: Backend, cfg: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """Head geodesic at t_{−PAD}..t_{J+PAD}: times and (x, ḣ) states, ḣ(0) rescaled to unit metric speed."""
    p = cfg.params
    x0, v0 = np.array(cfg.head[:2]), np.array(cfg.head[2:])
    speed = math.sqrt(float(gdot(lib, x0[None], v0[None], v0[None], p)[0]))
    s0 = np.hstack([x0, v0 / speed])[None, :]
    J = cfg.steps
    if cfg.reference:
        fwd = _ivp(lib, "geodesic_rhs", s0, p, np.arange(J + PAD + 1) * cfg.ts)[:, 0]
        back = _ivp(lib, "geodesic_rhs", s0, p, -np.arange(PAD + 1) * cfg.ts)[:, 0]
    else:
        fwd = _march(lib, "geodesic_rk4", s0, p, cfg.ts, J + PAD, cfg.step)[:, 0]
        try:
            back = _march(lib, "geodesic_rk4", s0, p, -cfg.ts, PAD, cfg.step)[:, 0]
        except _MarchError as exc:  # backwards: station s is t = −s·ts
            raise _MarchError(-exc.station, exc.row) from None
    states = np.vstack([back[:0:-1], fwd])
    return np.arange(-PAD, J + PAD + 1) * cfg.ts, states


def head(lib: Backend, cfg: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """:func:`head_states`, checked (guards.py): a start outside the declared domain or where g is no metric is
    an :class:`InputError` naming ``--head``; a head that goes non-finite, leaves the domain or loses unit
    speed a :class:`SimulationError` naming the time."""
    domain = Domain.of(lib.manifest)
    check_start(lib, domain, np.array(cfg.head[:2], float), cfg.params)
    try:
        t, H = head_states(lib, cfg)
    except _MarchError as exc:
        raise SimulationError(
            f"the head (agent 0) went non-finite at t = {exc.station * cfg.ts:g}: it left the domain where F "
            "is real and finite"
        ) from None
    except NonFiniteError:
        when = "in the reference solve (--reference)" if cfg.reference else "on its first step"
        raise SimulationError(
            f"the head (agent 0) went non-finite {when}: it left the domain where F is real and finite"
        ) from None
    check_states(lib, domain, H[:, None, :2], H[:, None, 2:], t, cfg.params, head=True)
    return t, H


def build_lattice(
    lib: Backend,
    cfg: SwarmConfig,
    heads: tuple[np.ndarray, np.ndarray] | None = None,
    rows: slice | None = None,
) -> Lattice:
    """Head, orthogonal geodesics γ_j from h(t_j) with n_j = R± ḣ(t_j), followers at γ_j(i·d) (docs/swarm.md).

    ``heads`` reuses :func:`head` states, and ``rows`` keeps only those communication times (padded index):
    each γ_j is independent of the others, so a long run is built in blocks of times.
    """
    cfg.validate()
    p, n = cfg.params, 2
    side = 1.0 if cfg.side == "left" else -1.0
    t, H = heads if heads is not None else head(lib, cfg)
    if rows is not None:
        t, H = t[rows], H[rows]
    X0, hd = H[:, :n], H[:, n:]
    nrm = rotate(lib, X0, hd, p, side)
    G = lib.call("christoffel", X0, p).reshape(-1, n, n, n)
    jd0 = -np.einsum("xabc,xb,xc->xa", G, nrm, hd)
    S0 = np.hstack([X0, nrm, hd, jd0])
    try:
        if cfg.reference:
            traj = _ivp(lib, "jacobi_rhs", S0, p, np.arange(cfg.followers + 1) * cfg.d)
        else:
            traj = _march(lib, "jacobi_rk4", S0, p, cfg.d, cfg.followers, cfg.step)
    except _MarchError as exc:
        raise SimulationError(
            f"agent {exc.station} at t = {t[exc.row]:g} went non-finite: the orthogonal "
            "geodesic left the domain where F is real and finite"
        ) from None
    except NonFiniteError as exc:
        raise SimulationError(
            f"the orthogonal geodesic at t = {t[exc.row]:g} went non-finite in the reference "
            "solve (--reference): it left the domain where F is real and finite"
        ) from None
    traj = np.transpose(traj, (1, 0, 2))  # [k, agent, state]
    shape = traj.shape[:2]
    check_states(lib, Domain.of(lib.manifest), traj[..., :n], traj[..., n : 2 * n], t, p)
    flat = traj.reshape(-1, 4 * n)
    x, vel, jac, jac_d = (flat[:, i * n : (i + 1) * n] for i in range(4))
    try:
        g = lib.call("metric", x, p).reshape(-1, n, n)  # once for the turn and the product
        e = rotate(lib, x, vel, p, -side, g)
        Jsc = gdot(lib, x, jac, e, p, g)
    except NonFiniteError as exc:
        raise nonfinite_at(exc, shape[1], t) from None
    bad = ~np.isfinite(Jsc.reshape(shape))
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise SimulationError(f"agent {i} at t = {t[k]:g} is not finite")
    return Lattice(
        t=t,
        x=x.reshape(*shape, n),
        vel=vel.reshape(*shape, n),
        jac=jac.reshape(*shape, n),
        jac_d=jac_d.reshape(*shape, n),
        e=e.reshape(*shape, n),
        J=Jsc.reshape(shape),
    )


XTOL = 1e-12  # conjugate points are refined to this arclength
CHORD_FROM = 1e-3  # geodesic shooting: Newton until the miss is this small, then chord steps (measured fastest)


@dataclass
class Brackets:
    """Sign changes of J between neighbouring agents: the geodesic ``k`` (0 = t_0), the agent ``i`` before
    the change, J's sign there and the Jacobi state of that agent (rows of ``state``)."""

    k: np.ndarray
    i: np.ndarray
    sign: np.ndarray
    state: np.ndarray

    @classmethod
    def of(cls, lat: Lattice, first: int, count: int, offset: int = 0) -> Brackets:
        """The brackets on lattice rows ``first … first + count − 1``, numbered from ``offset``."""
        J = lat.J[first : first + count]
        ks, idx = np.nonzero(np.sign(J[:, :-1]) * np.sign(J[:, 1:]) < 0)
        rows = ks + first
        state = np.hstack([lat.x[rows, idx], lat.vel[rows, idx], lat.jac[rows, idx], lat.jac_d[rows, idx]])
        return cls(ks + offset, idx, np.sign(J[ks, idx]), state.reshape(-1, 8))

    @classmethod
    def join(cls, parts: list[Brackets]) -> Brackets:
        return cls(*(np.concatenate([getattr(b, f) for b in parts]) for f in ("k", "i", "sign", "state")))


def conjugate_points(lib: Backend, cfg: SwarmConfig, lat: Lattice | Brackets) -> dict[str, Any]:
    """Zeros of J along each γ_j (j = 0..J) within s ≤ N·d: bracketed between agents, refined by bisection
    to ``XTOL``; returns ``{"geodesics_with_zero", "min_s", "roots"}``.

    Batched: every bracket starts as wide as d, so all of them halve together and each round is one call of
    the Jacobi stepper on the states at the brackets' left ends (moved to the midpoint where J keeps its sign
    there), however many brackets there are.
    """
    br = lat if isinstance(lat, Brackets) else Brackets.of(lat, PAD, cfg.steps + 1)
    side = 1.0 if cfg.side == "left" else -1.0
    p, d = cfg.params, cfg.d
    roots: dict[int, list[float]] = {}
    if br.k.size:
        S, lo, w = br.state.copy(), np.zeros(br.k.size), d
        while w > XTOL:
            w /= 2
            m, h = _substeps(w, cfg.step / 4)
            mid = lib.step("jacobi_rk4", S, p, h, steps=m)
            e = rotate(lib, mid[:, :2], mid[:, 2:4], p, -side)
            keep = np.sign(gdot(lib, mid[:, :2], mid[:, 4:6], e, p)) == br.sign
            S[keep], lo[keep] = mid[keep], lo[keep] + w
        for k, i, s in sorted(zip(br.k.tolist(), br.i.tolist(), (lo + w / 2).tolist(), strict=True)):
            roots.setdefault(k, []).append(i * d + s)
    firsts = [min(r) for r in roots.values()]
    return {
        "geodesics_with_zero": len(roots),
        "min_s": min(firsts) if firsts else None,
        "roots": {str(j): r for j, r in sorted(roots.items())},
    }


def geodesic_distance(lib: Backend, a: Any, b: Any, p: Any, steps: int = 200) -> float:
    """Geodesic distance between nearby points by shooting: find v with exp_a(v) = b, return |v|_g.

    ``scipy.optimize.root`` on the RK4 endpoint (``steps`` steps over unit time); the
    chart difference is the first guess, good for points closer than the injectivity radius.
    """
    from scipy.optimize import root

    a, b = np.asarray(a, float), np.asarray(b, float)
    n = a.size

    def miss(v: np.ndarray) -> np.ndarray:
        off: np.ndarray = lib.step("geodesic_rk4", np.hstack([a, v])[None, :], p, 1.0 / steps, steps=steps)[0, :n] - b
        return off

    sol = root(miss, b - a, method="hybr", tol=1e-14)
    if not sol.success:
        raise SimulationError(f"shooting from {a} to {b} did not converge: {sol.message}")
    return float(np.sqrt(gdot(lib, a[None], sol.x[None], sol.x[None], p)[0]))


def geodesic_distances(
    lib: Backend, A: np.ndarray, B: np.ndarray, p: Any, steps: int = 10, iterations: int = 6
) -> np.ndarray:
    """Batched geodesic distance of nearby point pairs by Newton shooting on exp_a(v) = b.

    Ten RK4 steps suffice for the pairs of a formation (d ≈ 0.1): on sincos they agree with 80 steps to
    2e-13 absolute, against formation errors of 1e-6 and more, at a quarter of the cost of twenty.

    The Jacobian ∂ exp_a(v)/∂v comes from the generated Jacobi stepper (the
    variational equation, J(0) = 0, J'(0) = e_k), so all pairs converge together
    in a few iterations from the chart difference. Once the miss is below ``CHORD_FROM`` the last Jacobian
    is reused (chord steps, geodesic stepper only), and converged pairs drop out of the batch: 1.9x faster
    than Newton throughout, to the same 2e-13.
    """
    A, B = np.atleast_2d(A).astype(float), np.atleast_2d(B).astype(float)
    m, n = A.shape
    v = B - A
    active = np.arange(m)  # a pair that has converged leaves the batch: later rounds shoot the few left
    jac = np.empty((m, n, n))
    for _ in range(iterations):
        a, va, k = A[active], v[active], active.size
        S = np.concatenate([np.hstack([a, va, np.zeros((k, n)), np.tile(e, (k, 1))]) for e in np.eye(n)])
        S = lib.step("jacobi_rk4", S, p, 1.0 / steps, steps=steps).reshape(n, k, 4 * n)
        miss = S[0, :, :n] - B[active]
        jac[active] = np.stack([S[j, :, 2 * n : 3 * n] for j in range(n)], axis=-1)  # [pair, coord, k]
        v[active] = va - np.linalg.solve(jac[active], miss[..., None])[..., 0]
        err = np.max(np.abs(miss), axis=1)
        active = active[err >= 1e-14]
        if not active.size or err.max() < CHORD_FROM:
            break
    # Close to the root the Jacobian hardly changes: chord steps reuse it and shoot the geodesic alone
    # (2n numbers per pair instead of n Jacobi states of 4n).
    for _ in range(2 * iterations):
        if not active.size:
            break
        S = lib.step("geodesic_rk4", np.hstack([A[active], v[active]]), p, 1.0 / steps, steps=steps)
        miss = S[:, :n] - B[active]
        v[active] -= np.linalg.solve(jac[active], miss[..., None])[..., 0]
        active = active[np.max(np.abs(miss), axis=1) >= 1e-14]
    dist: np.ndarray = np.sqrt(np.maximum(gdot(lib, A, v, v, p), 0))
    return dist
