"""``geoswarm bench metrics``: derivation time of every EinsteinPy predefined metric geoswarm accepts, beside
EinsteinPy's own Christoffel and Riemann tensors (the ``bench`` extra), each peer in its own process."""

from __future__ import annotations

import time
from typing import Any

from .core import Row, row, run_peer

PEER_CAP_S = 30.0
DOMAINS = {"t": (0.0, 1.0), "r": (3.0, 10.0), "theta": (0.5, 2.5), "phi": (0.0, 6.0), "chi": (0.5, 1.5)}
PARAM_VALUE = 0.3  # every parameter, so that the horizons stay inside r < 3

EINSTEINPY_PEER = r"""
import sys, time
import einsteinpy.symbolic.predefined as P
from einsteinpy.symbolic import ChristoffelSymbols, RiemannCurvatureTensor
m = getattr(P, sys.argv[1])()
t0 = time.perf_counter()
G = ChristoffelSymbols.from_metric(m)
R = RiemannCurvatureTensor.from_christoffels(G)
print(time.perf_counter() - t0)
"""


def _names() -> list[str]:
    try:
        import einsteinpy.symbolic.predefined as predefined
    except ImportError:
        return []
    return sorted(n for n in dir(predefined) if n[0].isupper() and callable(getattr(predefined, n)))


def as_metric(name: str) -> Any:
    """EinsteinPy's predefined metric ``name`` as a geoswarm Metric: its other symbols runtime parameters
    (all PARAM_VALUE), a domain per coordinate name, the signature read off g at the domain's centre."""
    import einsteinpy.symbolic.predefined as predefined
    import numpy as np
    import sympy as sp

    from geoswarm.codegen import Metric

    m = getattr(predefined, name)()
    g = sp.Matrix(m.tensor().tolist())
    coords = list(m.syms)
    params = sorted(g.free_symbols - set(coords), key=lambda s: s.name)
    domain = {c.name: DOMAINS.get(c.name, (0.5, 1.5)) for c in coords}
    centre = {c: sum(domain[c.name]) / 2 for c in coords} | dict.fromkeys(params, PARAM_VALUE)
    ev = np.linalg.eigvalsh(np.array(g.subs(centre).evalf(), dtype=float))
    signature = (int(np.sum(ev > 0)), int(np.sum(ev < 0)))
    return Metric(
        g,
        coords,
        params=dict.fromkeys(params),
        name=name.lower(),
        signature=signature,
        domain=domain,
        defaults={p.name: PARAM_VALUE for p in params},
    )


def bench_metrics() -> list[Row]:
    """One row per predefined metric: geoswarm's derive (cold SymPy cache) beside EinsteinPy's Γ + Riemann."""
    from sympy.core.cache import clear_cache

    from geoswarm.codegen import derive
    from geoswarm.codegen.errors import GeoswarmError

    names = _names()
    if not names:
        return [row("metrics", "einsteinpy predefined", None, "s", note="einsteinpy not installed (bench extra)")]
    rows = []
    for name in names:
        try:
            source = as_metric(name)
        except GeoswarmError as exc:
            rows.append(row("metrics", name, None, "s", note=f"geoswarm refuses it: {str(exc)[:90]}"))
            continue
        except (TypeError, ValueError) as exc:  # no real g at the chosen centre: this bench's set-up, not geoswarm
            rows.append(row("metrics", name, None, "s", note=f"no real metric at the sample centre: {exc}"))
            continue
        clear_cache()
        t0 = time.perf_counter()
        derive(source)
        ours = time.perf_counter() - t0
        try:
            peer = run_peer(EINSTEINPY_PEER, [name], cap=PEER_CAP_S)
            note = "derive (all of docs/conventions.md) vs einsteinpy Γ + Riemann"
        except RuntimeError as exc:
            peer, note = None, str(exc)
        if peer is None and not note.startswith("peer failed"):
            note = f"einsteinpy over {PEER_CAP_S:g} s"
        rows.append(row("metrics", f"{name} (n = {source.dim})", ours, "s", "einsteinpy", peer, note))
    return rows
