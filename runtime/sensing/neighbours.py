"""The balls of samples around centre points: the count of samples within R of every centre, then each
batch's neighbours by one k-nearest query capped at R (``distance_upper_bound``), laid out as padded rows
for the batched fits, each batch padded to its own largest ball."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.spatial import cKDTree

PAIRS_PER_CHUNK = 100_000  # centre × neighbour slots per batch: about 40 MB of work arrays at degree 6


class Neighbours:
    """Samples [M, 3], searched in space or, for ``chart`` queries, in (x, y) (a disc, the height unknown);
    the tree is built once and serves any radius."""

    def __init__(self, samples: np.ndarray, chart: bool) -> None:
        self.samples = np.asarray(samples, dtype=float)
        self.chart = chart
        self._tree = cKDTree(self.samples[:, :2] if chart else self.samples)
        self._pad = np.concatenate([self.samples, np.zeros((1, 3))])

    def counts(self, centres: np.ndarray, R: float) -> np.ndarray:
        """The number of samples within R of each centre."""
        return np.asarray(self._tree.query_ball_point(centres, R, return_length=True), dtype=int).reshape(-1)

    def rows(self, centres: np.ndarray, R: float, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Padded neighbour indices [c, k] of each centre within R (index M where there is none; k at least
        the largest count, found when not given) and the count per centre."""
        k = max(1, int(self.counts(centres, R).max(initial=1))) if k is None else k
        _, idx = self._tree.query(centres, k=k, distance_upper_bound=R)
        idx = np.asarray(idx).reshape(len(centres), k)
        return idx, (idx < len(self.samples)).sum(axis=1)

    def chunks(self, centres: np.ndarray, R: float) -> Iterator[tuple[np.ndarray, ...]]:
        """Batches of contiguous centre rows with (rows, neighbour points [c, k, 3], valid [c, k], origin
        [c, 3]) for radius R; the origin is the centre itself, or for a chart centre its (x, y) at the mean
        height of its ball."""
        counts = np.maximum(self.counts(centres, R), 1)
        s = 0
        while s < len(centres):
            # the longest run from s whose length × largest ball stays within the budget
            top = np.maximum.accumulate(counts[s : s + PAIRS_PER_CHUNK])
            e = s + max(1, int(np.searchsorted(top * np.arange(1, len(top) + 1), PAIRS_PER_CHUNK, side="right")))
            r = np.arange(s, e)
            ix, cnt = self.rows(centres[r], R, int(top[e - s - 1]))
            valid = ix < len(self.samples)
            pts = self._pad[ix]
            if self.chart:
                z = pts[..., 2].sum(axis=1) / np.maximum(cnt, 1)
                origin = np.column_stack([centres[r], z])
            else:
                origin = centres[r]
            yield r, pts, valid, origin
            s = e
