"""What a command loads before it is done: the heavy modules stay off the path that does not need them.

Each command runs in a fresh interpreter that writes its ``sys.modules`` when the command returns; the tests
assert on that set, never on a time (the timings are `geoswarm bench startup`'s).
"""

import json
import subprocess
import sys

import pytest
from conftest import lattice

PROBE = """
import json, sys
from geoswarm.runtime.cli import main
try:
    code = main(sys.argv[2:])
except SystemExit as exc:
    code = exc.code
with open(sys.argv[1], "w") as f:
    json.dump({"code": code, "modules": sorted(sys.modules)}, f)
"""
# Never needed by --help, a run's numbers or a run without its figure.
HEAVY = ("sympy", "mpmath", "casadi", "matplotlib", "PIL", "jinja2", "tqdm", "dask", "distributed", "pyarrow")
HEAD = "--head=0,0,cos(pi/18),sin(pi/18)"  # the paper's: read without SymPy


def loaded(tmp_path, *args: str) -> set[str]:
    """The modules ``geoswarm ARGS...`` has imported when it returns (it must succeed)."""
    out = tmp_path / "modules.json"
    proc = subprocess.run([sys.executable, "-c", PROBE, str(out), *args], capture_output=True, text=True)
    record = json.loads(out.read_text())
    assert record["code"] in (0, None), proc.stderr
    return set(record["modules"])


def tops(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


@pytest.mark.parametrize("command", [[], ["simulate"], ["control"]])
def test_help_loads_no_numpy_and_nothing_heavy(tmp_path, command):
    got = tops(loaded(tmp_path, *command, "--help"))
    assert not got & {*HEAVY, "numpy", "scipy"}


@pytest.mark.slow
def test_simulate_without_its_figure_loads_no_sympy_casadi_matplotlib_or_jinja2(golden_copy, tmp_path):
    d = golden_copy("sincos")
    flags = [str(d), "--param", "a=2", HEAD, *lattice("10", T="2"), "--no-plot", "--out", str(tmp_path / "run")]
    got = loaded(tmp_path, "simulate", *flags)  # the first run of the folder: its library is built too
    assert not tops(got) & set(HEAVY)
    # --reference and the conjugate roots only; the k-d tree is the scattered-sample jet's, not the lattice's
    assert not got & {"scipy.integrate", "scipy.optimize", "scipy.spatial"}


@pytest.mark.slow
def test_the_figure_is_drawn_without_pyplot(golden_copy, tmp_path):
    d = golden_copy("sincos")
    flags = [str(d), HEAD, *lattice("10", T="2"), "--force", "--out", str(tmp_path / "run")]
    got = loaded(tmp_path, "simulate", *flags)
    assert "matplotlib.figure" in got and (tmp_path / "run" / "formation.png").is_file()
    assert "matplotlib.pyplot" not in got and not tops(got) & {"sympy", "casadi", "jinja2"}
    assert "scipy.spatial" not in got
