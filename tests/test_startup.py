"""What a command loads before it is done: the heavy modules stay off the path that does not need them.

Each command runs in a fresh interpreter that writes its ``sys.modules`` when the command returns; the tests
assert on that set, never on a time (the timings are `geoswarm bench startup`'s).
"""

import json
import os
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


def loaded(tmp_path, *args: str, env: dict[str, str] | None = None) -> set[str]:
    """The modules ``geoswarm ARGS...`` has imported when it returns (it must succeed), ``env`` added to
    its environment."""
    out = tmp_path / "modules.json"
    argv = [sys.executable, "-c", PROBE, str(out), *args]
    proc = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, **(env or {})})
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
def test_the_figure_is_drawn_by_a_forked_drawer_without_pyplot_and_the_same_bytes(golden_copy, tmp_path):
    """The run's process loads no matplotlib (its drawer does, while the run computes); drawn here instead
    (GEOSWARM_FIGURE_PROCESS=0) it loads Figure and Agg, never pyplot, and writes the same file."""
    d = golden_copy("sincos")
    flags = [str(d), HEAD, *lattice("10", T="2"), "--force"]
    forked = loaded(tmp_path, "simulate", *flags, "--out", str(tmp_path / "forked"))
    assert not tops(forked) & {"matplotlib", "PIL", "scipy", "sympy", "casadi", "jinja2"}
    here = loaded(tmp_path, "simulate", *flags, "--out", str(tmp_path / "here"), env={"GEOSWARM_FIGURE_PROCESS": "0"})
    assert "matplotlib.figure" in here and "matplotlib.pyplot" not in here
    assert not tops(here) & {"sympy", "casadi", "jinja2"} and "scipy.spatial" not in here
    png = (tmp_path / "forked" / "formation.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png == (tmp_path / "here" / "formation.png").read_bytes()


def test_a_drawer_sent_no_figure_is_ended_and_reaped():
    from geoswarm.runtime.cli.drawer import Drawer

    drawer = Drawer()
    pid = drawer._pid
    drawer.close()
    assert drawer._pid is None
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # already reaped: no zombie left behind


def test_a_drawer_that_died_leaves_the_figure_to_this_process(tmp_path):
    import signal

    import numpy as np

    from geoswarm.runtime import plots
    from geoswarm.runtime.cli.drawer import Drawer

    t = np.linspace(0, 1, 11)[:, None]
    x = np.stack([t + np.arange(4) * 0.1, t * 0.5 + np.zeros(4)], axis=-1)
    drawer = Drawer()
    os.kill(drawer._pid, signal.SIGKILL)
    with plots.formation_drawn_by(drawer.draw):
        fig = plots.formation_figure({"x": x, "K": np.ones(x.shape[:2])}, tmp_path / "f.png", "t")
    drawer.close()
    assert fig is not None and (tmp_path / "f.png").stat().st_size > 10_000
