import json
import os
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from geoswarm.codegen.golden import GOLDEN as GOLDEN_SOURCES

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
GOLDEN = list(GOLDEN_SOURCES)  # the golden set is defined once, in geoswarm.codegen.golden
CLI = (sys.executable, "-m", "geoswarm.runtime.cli")  # `geoswarm` as the checkout's editable install runs it


def rel_err(a, b) -> float:
    """docs/conventions.md: max|a − b| / max|b| over the whole sample and all components."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def np_rk4(f, s, h):
    """One classical RK4 step in NumPy: the reference the generated steppers are held to."""
    k1 = f(s)
    k2 = f(s + h / 2 * k1)
    k3 = f(s + h / 2 * k2)
    k4 = f(s + h * k3)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def lattice(followers: str = "5", d: str = "0.1", ts: str = "0.1", T: str = "1") -> list[str]:
    """The lattice flags of ``simulate`` and ``control`` as a user types them (a small, fast run by default)."""
    return ["--followers", followers, "--d", d, "--ts", ts, "--T", T]


def run_cli(
    *args: str | os.PathLike[str],
    cwd: str | os.PathLike[str] | None = None,
    env: Mapping[str, str] | None = None,
    timeout: float | None = None,
    exe: str | os.PathLike[str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """Run ``geoswarm ARGS...`` as a user does, in a child process, and return it with stdout/stderr as text.

    By default the child is ``python -m geoswarm.runtime.cli`` under the test's own interpreter (so the
    checkout's editable install); ``exe`` names another ``geoswarm`` executable instead (an installed wheel's).
    The exit code is returned, never checked: tests assert on it.
    """
    argv = [str(exe)] if exe is not None else list(CLI)
    return subprocess.run([*argv, *map(str, args)], capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


def cli_json(*args: str | os.PathLike[str], **kw: Any) -> Any:
    """``run_cli`` for a command that must succeed: asserts exit 0 (showing its stderr) and parses stdout as JSON.

    The caller passes ``--json`` itself; keyword arguments are those of ``run_cli``.
    """
    proc = run_cli(*args, **kw)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def start_cli(*args: str | os.PathLike[str], **kw: Any) -> "subprocess.Popen[str]":
    """Start ``geoswarm ARGS...`` like ``run_cli`` but without waiting (for signal and race tests).

    stdout and stderr are pipes of text; keyword arguments go to ``subprocess.Popen``.
    """
    return subprocess.Popen([*CLI, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def need_tool(*tools: str) -> None:
    """Skip when a cross tool is missing, or fail when GEOSWARM_REQUIRE_CROSS=1 (as CI sets)."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        msg = (
            f"missing {', '.join(missing)} (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"
        )
        if os.environ.get("GEOSWARM_REQUIRE_CROSS") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def golden_copy(tmp_path):
    """A private copy of a generated/ folder (tests build into it without touching the tree)."""

    def make(name: str) -> Path:
        dest = tmp_path / name
        if dest.exists():
            return dest
        shutil.copytree(GENERATED / name, dest, ignore=shutil.ignore_patterns("build"))
        return dest

    return make


@pytest.fixture(autouse=True, scope="session")
def _private_sweep_cache(tmp_path_factory):
    """Sweep workers build into ``$GEOSWARM_CACHE``: the tests (and the processes they start) use their own,
    never the user's ``~/.cache/geoswarm``."""
    old = os.environ.get("GEOSWARM_CACHE")
    os.environ["GEOSWARM_CACHE"] = str(tmp_path_factory.mktemp("geoswarm-cache"))
    yield
    if old is None:
        del os.environ["GEOSWARM_CACHE"]
    else:
        os.environ["GEOSWARM_CACHE"] = old
