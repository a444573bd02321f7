"""The parameters of a curvature map (docs/maps.md), declared field by field (geoswarm.runtime.params); the
lattice of each pass shares SwarmConfig's declarations."""

from __future__ import annotations

from dataclasses import dataclass

from geoswarm.runtime.params import param, same
from geoswarm.runtime.params import validate as validate_fields
from geoswarm.runtime.swarm import ESTIMATORS, SwarmConfig

from .reconstruct import METHODS
from .region import Region

MAX_GRID = 2000
JET = "jet"  # the map's own method: one jet per grid cell over the pooled measured samples of every pass


@dataclass
class MapConfig:
    """A map: the region, the passes (planned when None), the lattice of each pass, the estimator, the
    position noise, the grid and its reconstruction; ``T=None`` is the time a head needs to cross."""

    region: Region = param(kind="text", flag="--region", help="the chart rectangle, e.g. x=-4:4,y=-4:4 (chart units)")
    followers: int = same(SwarmConfig, "followers", help="followers N on each side of a head (at least 3)")
    d: float = same(SwarmConfig, "d")
    ts: float = same(SwarmConfig, "ts")
    T: float | None = same(
        SwarmConfig,
        "T",
        default=None,
        optional=True,
        help="travel time of each head (time units; default: the time to cross the region)",
    )
    passes: int | None = param(
        None,
        kind="int",
        flag="--passes",
        minimum=1,
        optional=True,
        help="heads per edge (at least 1; default: planned to cover the region)",
    )
    estimator: str = param(
        "metric4",
        kind="str",
        flag="--estimator",
        choices=ESTIMATORS,
        cli_choices=False,  # refused by validate, naming the estimators (docs/maps.md)
        help=f"the swarm's estimator: {', '.join(ESTIMATORS)}",
    )
    noise_pos: float = same(SwarmConfig, "noise_pos")
    noise_height: float | None = same(SwarmConfig, "noise_height")
    seed: int = param(
        0,
        kind="int",
        flag="--seed",
        minimum=0,
        help="seed of the position noise (pass i draws with seed·100003 + i)",
    )
    grid: int = param(
        200, kind="int", flag="--grid", minimum=8, maximum=MAX_GRID, help=f"cells per side of the map (8 to {MAX_GRID})"
    )
    method: str = param(
        "cubic",
        kind="str",
        flag="--reconstruct",
        label="reconstruct",
        choices=METHODS,
        help="how the passes' points are reconstructed on the grid",
    )
    jet_radius: float | None = same(
        SwarmConfig,
        "jet_radius",
        help="radius of the map's jet ball over the pooled samples (chart units; > 0; default: chosen from the noise)",
    )
    jet_degree: int | None = same(SwarmConfig, "jet_degree")
    step: float = same(SwarmConfig, "step")
    params: list[float] = same(SwarmConfig, "params")

    def validate(self) -> None:
        """Refuse what no map can use, naming the parameter (the CLI names the flag)."""
        validate_fields(self)

    @property
    def sigma_height(self) -> float:
        """The std of the measured height's noise: ``noise_height``, else ``noise_pos``."""
        return self.noise_pos if self.noise_height is None else self.noise_height

    def methods(self) -> list[str]:
        """The map's methods but the mesh: the estimator, ``ambient`` (positions only) and the pooled ``jet``."""
        return list(dict.fromkeys([self.estimator, "ambient", JET]))

    def pass_methods(self) -> list[str]:
        """What each pass estimates on its own lattice: every method but the pooled ``jet``, which the map
        computes from every pass's samples at once."""
        return [m for m in self.methods() if m != JET]
