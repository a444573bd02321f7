"""The balls of samples around centre points: every (centre, sample) pair within R from two cKDTrees at once
(``sparse_distance_matrix``), laid out as padded rows for the batched fits."""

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

    def rows(self, centres: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
        """Padded neighbour indices [c, k] of each centre within R (index M where there is none) and the
        count per centre."""
        pairs = cKDTree(centres).sparse_distance_matrix(self._tree, R, output_type="ndarray")
        q, j = pairs["i"].astype(np.int32), pairs["j"]
        if len(q) > 1 and np.any(q[1:] < q[:-1]):
            order = np.argsort(q, kind="stable")
            q, j = q[order], j[order]
        counts = np.bincount(q, minlength=len(centres))
        k = max(1, int(counts.max(initial=1)))
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        idx = np.full((len(centres), k), len(self.samples))
        idx[q, np.arange(len(q)) - start[q]] = j
        return idx, counts

    def chunks(self, centres: np.ndarray, R: float) -> Iterator[tuple[np.ndarray, ...]]:
        """Batches of (centre rows, neighbour points [c, k, 3], valid [c, k], origin [c, 3]) for radius R;
        the origin is the centre itself, or for a chart centre its (x, y) at the mean height of its ball."""
        idx, counts = self.rows(centres, R)
        k = idx.shape[1]
        step = max(1, PAIRS_PER_CHUNK // k)
        for s in range(0, len(centres), step):
            r = np.arange(s, min(s + step, len(centres)))
            ix = idx[r]
            valid = ix < len(self.samples)
            pts = self._pad[ix]
            if self.chart:
                z = pts[..., 2].sum(axis=1) / np.maximum(counts[r], 1)
                origin = np.column_stack([centres[r], z])
            else:
                origin = centres[r]
            yield r, pts, valid, origin
