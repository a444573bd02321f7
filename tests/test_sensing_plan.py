"""The jet's plan (geoswarm.runtime.sensing.plan, docs/sensing.md "Refining R across radii"): the bias measured
across radii, the refined choice, and each query's independence of the others once the plan is made (what lets
a map split its cells into chunks)."""

from __future__ import annotations

import numpy as np

from geoswarm.runtime.sensing import JetPlan, anchor, jet_curvature, plan, select


def test_cross_radius_bias_recovers_a_power_law_bias_under_noise() -> None:
    """K_i = K + β·b_q·R_i^p + noise of variance v_i (the larger ball's fit efficient: each smaller ball adds
    independent noise on top of it): the precision-weighted pairs recover mean bias² = β²·mean(b_q²) to a few
    per cent, and read 0 when there is no bias."""
    rng = np.random.default_rng(0)
    radii = 0.5 * 2.0 ** (np.arange(8) / 4)
    n, p = 4000, 4
    shape = rng.uniform(0.5, 1.5, n)  # the bias varies from probe to probe
    v = 1e-6 * (radii / radii[-1]) ** -6.0
    noise = np.zeros((len(radii), n))
    noise[-1] = np.sqrt(v[-1]) * rng.standard_normal(n)
    for i in range(len(radii) - 2, -1, -1):
        noise[i] = noise[i + 1] + np.sqrt(v[i] - v[i + 1]) * rng.standard_normal(n)
    var = np.repeat(v[:, None], n, axis=1)
    for beta in (0.0, 2e-3):
        K = 1.0 + beta * shape * radii[:, None] ** p + noise
        got = select.cross_radius_bias(radii, K, var, p)
        want = beta**2 * float(np.mean(shape**2))
        assert abs(got - want) <= 0.05 * want + 2e-8, (beta, got, want)


def test_bias_power_is_the_even_order_above_the_fit() -> None:
    assert [select.bias_power(D) for D in (2, 3, 4)] == [2, 2, 4]


def pooled_sincos(sigma: float, seed: int = 0) -> np.ndarray:
    """Two overlapping gridded passes of sincos (a = 2) over [−2, 2]², one turned by 0.3 rad, the chart and the
    height each with noise σ (off-surface, as a map's passes read them)."""
    F, _ = anchor.sincos()
    g = np.arange(-2.0, 2.0 + 1e-9, 0.1)
    X, Y = np.meshgrid(g, g)
    c, s = np.cos(0.3), np.sin(0.3)
    xy = np.concatenate(
        [
            np.column_stack([X.ravel(), Y.ravel()]),
            np.column_stack([c * X.ravel() - s * Y.ravel(), s * X.ravel() + c * Y.ravel()]),
        ]
    )
    rng = np.random.default_rng(seed)
    xy = xy + sigma * rng.standard_normal(xy.shape)
    return np.column_stack([xy, F(xy[:, 0], xy[:, 1]) + sigma * rng.standard_normal(len(xy))])


def test_a_planned_query_does_not_depend_on_the_others() -> None:
    """After the plan (once, on every query), the K and E of a query are the same whether it is estimated with
    all the queries or in a chunk of them: the plan is the only global step."""
    pooled = pooled_sincos(1e-3)
    g = np.linspace(-1.5, 1.5, 24)
    X, Y = np.meshgrid(g, g)
    at = np.column_stack([X.ravel(), Y.ravel()])
    chosen = plan(pooled, at, 1e-3, 1e-3, model="surface")
    assert isinstance(chosen, JetPlan) and chosen.coarse is not None

    def call(q: np.ndarray):
        return jet_curvature(pooled, q, 1e-3, 1e-3, chosen.radius, chosen.degree, "surface", chosen.share)

    whole = call(at)
    for chunk in (slice(0, 100), slice(100, 333), slice(333, None)):
        part = call(at[chunk])
        np.testing.assert_allclose(part.K, whole.K[chunk], rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(part.E, whole.E[chunk], rtol=1e-9, atol=1e-14)


def test_a_given_radius_and_degree_are_kept() -> None:
    pooled = pooled_sincos(1e-4)
    at = pooled[::37, :2]
    assert (plan(pooled, at, 1e-4, radius=0.8, degree=3, model="surface").radius, 3) == (0.8, 3)
    fixed_r = plan(pooled, at, 1e-4, radius=0.8, model="surface")
    assert fixed_r.radius == 0.8 and fixed_r.degree in (2, 3, 4)
    fixed_d = plan(pooled, at, 1e-4, degree=3, model="surface")
    assert fixed_d.degree == 3
