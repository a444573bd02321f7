"""The probe of a declared domain (codegen/probe.py): jittered, deterministic, and off sets of measure zero."""

import numpy as np
import pytest
import sympy as sp

from geoswarm.codegen import InputError
from geoswarm.codegen.probe import check_defined, evaluate, neighbours, probe_points, real_finite

x, y, z = sp.symbols("x y z", real=True)


def test_the_probe_is_one_jittered_point_per_cell_and_the_same_every_time():
    dom = {"x": (-1.0, 1.4), "y": (0.0, np.pi)}
    pts = probe_points(dom, [x, y])
    assert pts.shape == (36, 2) and np.array_equal(pts, probe_points(dom, [x, y]))
    cells = np.floor((pts - [-1.0, 0.0]) / ([2.4, np.pi]) * 6).astype(int)
    assert len({tuple(c) for c in cells}) == 36  # one point in every cell
    # the old cell-centre grid put x exactly on 0 here (-1 + 2.4 * 2.5 / 6): a coordinate singularity
    assert np.min(np.abs(pts[:, 0])) > 1e-3
    assert probe_points({"x": (-2, 2), "y": (-2, 2), "z": (-2, 2)}, [x, y, z]).shape == (27, 3)


def test_neighbours_are_near_and_deterministic():
    dom = {"x": (-2.0, 2.0), "y": (0.0, 1.0)}
    pt = np.array([0.5, 0.5])
    near = neighbours(pt, dom, [x, y])
    assert near.shape == (4, 2) and np.array_equal(near, neighbours(pt, dom, [x, y]))
    assert np.all(np.abs(near - pt) <= [4e-3, 1e-3]) and not np.any(np.all(near == pt, axis=1))


def test_evaluate_marks_complex_and_undefined_values():
    pts = np.array([[0.5, 0.0], [2.0, 0.0]])
    vals = evaluate([sp.sqrt(1 - x), sp.Integer(3), 1 / y], [x, y], pts)
    assert vals.shape == (2, 3) and np.all(vals[:, 1] == 3)
    assert not real_finite(vals).any()  # 1/y at y = 0 is not finite; sqrt(1 - 2) is not real
    assert real_finite(evaluate([sp.sqrt(1 - x)], [x, y], pts)).tolist() == [True, False]
    assert not real_finite(evaluate([x * sp.zoo], [x, y], pts)).any()


def test_check_defined_refuses_only_what_is_defined_nowhere():
    dom = {"x": (-2.0, 2.0), "y": (-2.0, 2.0)}
    check_defined([sp.sqrt(1 - x**2 - y**2)], [x, y], dom, "potential", {})  # real on part of the box
    with pytest.raises(InputError, match=r"potential is not finite and real anywhere on its domain: at none of"):
        check_defined([sp.log(-1 - x**2) + y], [x, y], dom, "potential", {})
    with pytest.raises(
        InputError, match=r"with a = 0: .* give a --domain, or parameter values \(--param, --default\), where it is"
    ):
        check_defined([x * sp.zoo], [x, y], dom, "potential", {"a": 0})
