"""One pass of a map, as a worker runs it: the swarm, its kept estimates, and the mesh anchor on the same
measured positions (docs/maps.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geoswarm.codegen.errors import InputError
from geoswarm.runtime import extras
from geoswarm.runtime.backends import Backend
from geoswarm.runtime.backends.source import potential_function
from geoswarm.runtime.params import field_names
from geoswarm.runtime.swarm import ESTIMATORS, SwarmConfig, run_swarm
from geoswarm.runtime.swarm.config import PAD
from geoswarm.runtime.swarm.estimators import position_noise, usable

SWARM_KEYS = field_names(SwarmConfig)  # what a pass is given of its run


@dataclass(frozen=True)
class PassConfig:
    """One pass as it travels to a worker: its swarm run and the methods (estimators) to keep."""

    run: SwarmConfig
    methods: tuple[str, ...]


@dataclass(frozen=True)
class PassResult:
    """One pass on its lattice [time, agent]: ``x``, the measured positions; ``k``, per method (each
    estimator asked for, and ``mesh``), κ̂ where rules (i)–(ii) keep it and NaN elsewhere; ``samples``, the
    measured points (x, y, measured height) [time, agent, 3] that the mesh triangulates and the map's jet
    pools."""

    x: np.ndarray
    k: dict[str, np.ndarray]
    samples: np.ndarray


def grid_faces(times: int, agents: int) -> np.ndarray:
    """Two triangles per quad of the (time, agent) lattice, vertex ``j * agents + i``, all split the same way."""
    j, i = np.meshgrid(np.arange(times - 1), np.arange(agents - 1), indexing="ij")
    a = (j * agents + i).ravel()
    b, c, e = a + agents, a + agents + 1, a + 1
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, e])])


def mesh_curvature(points: np.ndarray) -> np.ndarray:
    """Discrete Gaussian curvature at every vertex of the lattice surface ``points`` [time, agent, 3]: trimesh's
    angle defect 2π − Σθ over the barycentric area (a third of the incident triangles'), Meyer et al. 2003."""
    trimesh = extras.load("trimesh")

    times, agents = points.shape[:2]
    mesh = trimesh.Trimesh(points.reshape(-1, 3), grid_faces(times, agents), process=False)
    area = mesh.faces_sparse @ mesh.area_faces / 3.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(mesh.vertex_defects / area).reshape(times, agents)


def run_pass(lib: Backend, pc: PassConfig) -> PassResult:
    """One pass on its lattice: the estimates of each of ``pc.methods`` that rules (i)–(ii) keep (nothing here
    knows the exact K), and the angle defect at the interior vertices that the same rules keep."""
    cfg = pc.run
    result = run_swarm(lib, cfg, mask=False)
    arrays = result.arrays
    noise = position_noise(arrays["x"].shape, PAD, cfg.noise_pos, cfg.noise_seed, cfg.sigma_height)  # as seen
    x, J = arrays["x"] + noise[..., :2], arrays["J"]
    k: dict[str, np.ndarray] = {}
    for name in pc.methods:
        if name not in ESTIMATORS:
            raise InputError(f"estimator must be one of {', '.join(ESTIMATORS)} (got {name!r})", param="estimator")
        kappa = arrays[f"kappa_{name}"]
        k[name] = np.where(usable(J, name) & np.isfinite(kappa), kappa, np.nan)
    F = potential_function(lib.manifest, cfg.params, lib)
    if F is None:
        raise InputError("a curvature map needs a graph potential F (its mesh is the surface (x, F(x)))")
    height = F(x.reshape(-1, 2)).reshape(x.shape[:2]) + noise[..., 2]
    lifted = np.concatenate([x, height[..., None]], axis=-1)
    km = mesh_curvature(lifted)
    keep = usable(J, "metric") & np.isfinite(km)
    keep[0], keep[-1] = False, False  # the first and last times are the mesh's boundary
    k["mesh"] = np.where(keep, km, np.nan)
    return PassResult(x=x, k=k, samples=lifted)
