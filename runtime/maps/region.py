"""The rectangle a map covers, its G×G grid of cells, and the passes of the swarm laid over it."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.codegen.literal import real_value

Metric = Callable[[np.ndarray], np.ndarray]
MAX_PASSES = 200
_PART = re.compile(r"^\s*([A-Za-z_]\w*)\s*=\s*([^:]+):([^:]+)\s*$")


@dataclass(frozen=True)
class Region:
    """The chart rectangle [x0, x1] × [y0, y1] of a map."""

    x0: float
    x1: float
    y0: float
    y1: float

    @classmethod
    def parse(cls, text: str, coords: list[str]) -> Region:
        """``x=-4:4,y=-4:4`` in the folder's coordinate names (bounds through the whitelist parser)."""
        parts = [p for p in text.split(",") if p.strip()]
        bounds: dict[str, tuple[float, float]] = {}
        for part in parts:
            m = _PART.match(part)
            if m is None:
                raise InputError(f"region {text!r}: expected NAME=LO:HI for each coordinate", param="region")
            name, lo, hi = m.groups()
            if name not in coords:
                raise InputError(
                    f"region: {name!r} is not a coordinate (coordinates: {', '.join(coords)})", param="region"
                )
            try:
                bounds[name] = (real_value(lo), real_value(hi))
            except GeoswarmError as exc:
                raise InputError(f"region {name}: {exc}", param="region") from None
            if not bounds[name][0] < bounds[name][1]:
                raise InputError(f"region {name}: the low bound must be below the high one", param="region")
        if sorted(bounds) != sorted(coords):
            raise InputError(f"region: give each of {', '.join(coords)} once, e.g. {coords[0]}=-4:4", param="region")
        (x0, x1), (y0, y1) = bounds[coords[0]], bounds[coords[1]]
        return cls(x0, x1, y0, y1)

    def grid(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """The centres of a size × size grid of cells: (xs, ys), each of length ``size``."""
        dx, dy = (self.x1 - self.x0) / size, (self.y1 - self.y0) / size
        return self.x0 + dx * (np.arange(size) + 0.5), self.y0 + dy * (np.arange(size) + 0.5)

    def record(self) -> dict[str, Any]:
        return {"x": [self.x0, self.x1], "y": [self.y0, self.y1]}


OVERLAP = 0.75  # a strip is counted as covering only this share of its half-width
MARGIN = 0.05  # heads start and end this share of the region's width outside it


def plan_passes(
    region: Region, followers: int, d: float, passes: int | None, metric: Metric
) -> list[tuple[list[float], str]]:
    """Heads entering along the left edge (``MARGIN`` outside it) heading +x, and along the right edge heading
    −x (geodesics bend away from a line on a saddle and towards it on a cap: what one family misses near its
    far edge, the other has near its start); each runs twice, followers on its left and on its right,
    so a head covers a strip of half-width N·d in arc length. In the chart that
    is at least N·d / √g_yy, with g_yy at its largest over the strip, so the heads are placed bottom to top,
    each strip reaching down to the last one's top with ``OVERLAP`` of its half-width (the rest absorbs the
    bending of the heads). ``passes`` lays that many heads at the centres of equal bands instead.
    A region taller than it is wide is flown along y instead (the same plan, with x and y swapped)."""
    if region.y1 - region.y0 > region.x1 - region.x0:
        swapped = Region(region.y0, region.y1, region.x0, region.x1)
        flipped = plan_passes(swapped, followers, d, passes, lambda X: metric(X[:, ::-1])[:, ::-1])
        return [([h[1], h[0], h[3], h[2]], side) for h, side in flipped]
    if passes is not None:
        band = (region.y1 - region.y0) / passes
        ys = [region.y0 + band * (k + 0.5) for k in range(passes)]
        shifts = [band / 4] * passes
    else:
        ys = _greedy_heads(region, followers * d, metric)
        shifts = [OVERLAP * _half_width(region, y, followers * d, metric) / 2 for y in ys]
    m = MARGIN * (region.x1 - region.x0)
    # The head itself carries no estimate (a stencil needs agents on both sides), so the second family runs
    # a little off the first one's lines and covers them.
    heads = [[region.x0 - m, y, 1.0, 0.0] for y in ys]
    heads += [[region.x1 + m, y + dy, -1.0, 0.0] for y, dy in zip(ys, shifts, strict=True)]
    return [(h, side) for h in heads for side in ("left", "right")]


def _half_width(region: Region, y: float, reach: float, metric: Metric) -> float:
    """The chart half-width a strip of arc half-width ``reach`` centred on y at least has."""
    xs = np.linspace(region.x0, region.x1, 60)
    ys = np.linspace(y - reach, y + reach, 21)
    X, Y = np.meshgrid(xs, ys)
    g = metric(np.column_stack([X.ravel(), Y.ravel()]))
    return reach / float(np.sqrt(np.max(g[:, 3])))


def _greedy_heads(region: Region, reach: float, metric: Metric) -> list[float]:
    ys: list[float] = []
    covered = region.y0
    while covered < region.y1 and len(ys) < MAX_PASSES:
        y = covered + OVERLAP * reach
        for _ in range(4):  # the head's own strip decides where it goes: a short fixed-point iteration
            y = covered + OVERLAP * _half_width(region, y, reach, metric)
        ys.append(y)
        covered = y + OVERLAP * _half_width(region, y, reach, metric)
    return ys


def crossing_time(metric: Metric, region: Region, heads: list[list[float]], samples: int = 400) -> float:
    """Arc length a head needs to cross the region and its margins along its starting line, the longest over
    the heads: ∫ √(u·g·u) ds along the head's chart direction u (a unit-speed head; the planner's heads run
    along x or y); ``metric`` maps rows of points to rows of g."""
    longest = 0.0
    for h in heads:
        u = np.array(h[2:]) / np.hypot(h[2], h[3])
        extent = region.x1 - region.x0 if abs(u[0]) >= abs(u[1]) else region.y1 - region.y0
        s = np.linspace(0.0, extent * (1 + 2 * MARGIN), samples)
        pts = np.array(h[:2]) + s[:, None] * u
        g = metric(pts).reshape(-1, 2, 2)
        speed = np.sqrt(np.einsum("i,nij,j->n", u, g, u))
        longest = max(longest, float(np.sum((speed[1:] + speed[:-1]) / 2 * np.diff(s))))
    return longest
