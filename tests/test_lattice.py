"""The lattice of docs/swarm.md: geometry of the formation, backends, reference integrator, Jacobi identity."""

import math

import casadi as ca
import numpy as np
import pytest
from conftest import rel_err

from geoswarm.codegen import load as load_casadi
from geoswarm.runtime import load
from geoswarm.runtime.swarm import PAD, SwarmConfig, build_lattice, geodesic_distance
from geoswarm.runtime.swarm.lattice import gdot

pytestmark = pytest.mark.slow  # each test here takes over a second; `make test-fast` leaves them out

HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
PAPER = ["elliptic", "hyperbolic", "sincos"]


def cfg(**kw):
    base = {"head": HEAD, "followers": 20, "d": 0.1, "ts": 0.1, "T": 2.0, "params": [2.0]}
    base.update(kw)
    return SwarmConfig(**base)


@pytest.mark.parametrize("name", PAPER)
def test_minus_J_second_over_J_is_K_from_the_state(name, golden_copy):
    """j = g(J, e); j'' = g(D²J, e) with D²J built from jacobi_rhs and ∂Γ by CasADi AD — no stencil."""
    d = golden_copy(name)
    lib = load(d)
    lat = build_lattice(lib, cfg(followers=30))
    funcs = load_casadi(d)
    xs = ca.SX.sym("x", 2)
    dG = ca.Function("dG", [xs], [ca.jacobian(funcs["christoffel"](xs, [2.0]), xs)])
    got, want = [], []
    for k in range(PAD, lat.x.shape[0] - PAD, 4):
        for i in range(0, 31, 3):
            x, v, J, Jd = lat.x[k, i], lat.vel[k, i], lat.jac[k, i], lat.jac_d[k, i]
            rhs = np.array(funcs["jacobi_rhs"](np.hstack([x, v, J, Jd]), [2.0])).ravel()
            G = lib.call("christoffel", x[None], [2.0]).reshape(2, 2, 2)
            dGv = np.einsum("abcd,d->abc", np.array(dG(x)).reshape(2, 2, 2, 2, order="C"), v)
            DJ = Jd + np.einsum("abc,b,c->a", G, v, J)
            dDJ = (
                rhs[6:8]
                + np.einsum("abc,b,c->a", dGv, v, J)
                + np.einsum("abc,b,c->a", G, rhs[2:4], J)
                + np.einsum("abc,b,c->a", G, v, Jd)
            )
            D2J = dDJ + np.einsum("abc,b,c->a", G, v, DJ)
            j = lat.J[k, i]
            if abs(j) < 0.1:
                continue
            got.append(-float(gdot(lib, x[None], D2J[None], lat.e[k, i][None], [2.0])[0]) / j)
            want.append(float(lib.call("gaussian_curvature", x[None], [2.0])[0, 0]))
    assert rel_err(got, want) < 1e-8


def test_orthogonality_unit_speed_and_spacing(golden_copy):
    d = golden_copy("sincos")
    lib = load(d)
    lat = build_lattice(lib, cfg())
    n0, h0 = lat.vel[:, 0], lat.e[:, 0]  # at s = 0: γ_j' = n_j and e = ḣ(t_j)
    X0 = lat.x[:, 0]
    assert np.max(np.abs(gdot(lib, X0, n0, h0, [2.0]))) < 1e-12
    assert np.allclose(gdot(lib, X0, h0, h0, [2.0]), 1.0, atol=1e-12)
    flat = lat.x.reshape(-1, 2)
    speed = gdot(lib, flat, lat.vel.reshape(-1, 2), lat.vel.reshape(-1, 2), [2.0])
    assert np.max(np.abs(speed - 1)) < 1e-10
    rng = np.random.default_rng(4)
    for _ in range(5):
        k, i = rng.integers(0, lat.x.shape[0]), rng.integers(0, 20)
        dist = geodesic_distance(lib, lat.x[k, i], lat.x[k, i + 1], [2.0])
        assert dist == pytest.approx(0.1, abs=1e-9)
    assert np.allclose(lat.J[:, 0], 1.0, atol=1e-12)


def test_followers_on_the_left_and_mirror(golden_copy):
    lib = load(golden_copy("elliptic"))
    left = build_lattice(lib, cfg(head=(0, 0, 1, 0), params=[20.0]))
    right = build_lattice(lib, cfg(head=(0, 0, 1, 0), side="right", params=[20.0]))
    assert np.all(left.x[:, 1:, 1] > 0) and np.all(right.x[:, 1:, 1] < 0)  # heading +x: left is +y
    assert np.allclose(left.x[..., 1], -right.x[..., 1], atol=1e-12)  # the paraboloid is symmetric


def test_c_and_casadi_backends_agree(golden_copy):
    d = golden_copy("sincos")
    a = build_lattice(load(d, "c"), cfg())
    b = build_lattice(load(d, "casadi"), cfg())
    assert rel_err(a.x, b.x) < 1e-10 and rel_err(a.J, b.J) < 1e-10


def test_rk4_against_reference_dop853(golden_copy):
    d = golden_copy("hyperbolic")
    lib = load(d)
    rk = build_lattice(lib, cfg(step=0.005))
    ref = build_lattice(lib, cfg(reference=True))
    assert np.max(np.abs(rk.x - ref.x)) < 1e-8
    assert np.max(np.abs(rk.J - ref.J)) < 1e-8


def test_batched_geodesic_distances_match_the_lattice_and_finer_shooting(golden_copy):
    """Newton, then chord steps with converged pairs dropping out: neighbours on an orthogonal geodesic are
    d apart by construction (unit speed, step d), perturbed pairs agree with 80-step shooting run to
    convergence, and a pair at zero distance gives 0."""
    from geoswarm.runtime.swarm import geodesic_distances

    lib = load(golden_copy("sincos"))
    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.0), followers=12, d=0.1, ts=0.1, T=1.0, params=[2.0])
    lat = build_lattice(lib, cfg)
    A = lat.x[PAD : PAD + 5, :-1].reshape(-1, 2)
    B = lat.x[PAD : PAD + 5, 1:].reshape(-1, 2)
    assert np.max(np.abs(geodesic_distances(lib, A, B, [2.0]) - 0.1)) < 1e-9
    B = B + 1e-3 * np.random.default_rng(3).standard_normal(B.shape)
    got = geodesic_distances(lib, A, B, [2.0])
    want = geodesic_distances(lib, A, B, [2.0], steps=80, iterations=12)
    assert np.max(np.abs(got - want)) < 1e-11 and np.all(np.abs(got - 0.1) > 0)
    assert geodesic_distances(lib, A[:1], A[:1], [2.0])[0] == 0
