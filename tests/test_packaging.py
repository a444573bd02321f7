"""The wheel is complete: built, installed into a fresh venv outside the repo, and used from another directory.

The fresh venv gets geoswarm from the wheel alone (``--no-deps --no-index``);
its third-party dependencies are borrowed from the test's own environment by
a ``.pth`` line, which adds that site-packages directory to ``sys.path``
without running its ``.pth`` hooks, so the repo's editable install is not
visible there. Every file geoswarm itself needs must therefore be in the wheel.
"""

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, need_tool


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    dist = base / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
        check=True,
        capture_output=True,
        text=True,
    )
    (wheel,) = dist.glob("geoswarm-*.whl")
    env_dir = base / "env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True)
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(site, "geoswarm_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = base / "elsewhere"
    work.mkdir()
    return {"wheel": wheel, "bin": env_dir / "bin", "work": work, "env_dir": env_dir}


def _run(env, *args):
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(
        [str(env["bin"] / "geoswarm"), *args], cwd=env["work"], capture_output=True, text=True, env=clean, timeout=600
    )


def test_wheel_ships_every_file_a_build_needs(wheel_env):
    names = set(zipfile.ZipFile(wheel_env["wheel"]).namelist())
    assert "geoswarm/templates/c/m4_startup.c" in names
    assert {f"geoswarm/templates/c/{t}" for t in ("header.h.j2", "source.c.j2", "macros.j2")} <= names
    assert "geoswarm/generated/sincos/manifest.json" in names and "geoswarm/generated/sincos/sincos.c" in names
    assert any(n.endswith("licenses/LICENSE") for n in names)
    assert {
        "geoswarm/runtime/backends/c.py",
        "geoswarm/runtime/swarm/lattice.py",
        "geoswarm/codegen/golden.py",
    } <= names


def test_installed_geoswarm_is_the_wheel(wheel_env):
    proc = subprocess.run(
        [str(wheel_env["bin"] / "python"), "-c", "import geoswarm.codegen as c; print(c.__file__)"],
        cwd=wheel_env["work"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(proc.stdout.strip()).is_relative_to(wheel_env["env_dir"])
    assert _run(wheel_env, "--version").stdout.strip() == "geoswarm 0.1.0"


def test_generate_and_build_from_the_wheel(wheel_env):
    proc = _run(
        wheel_env,
        "generate",
        "sin(x/a) + cos(y/a)",
        "--coords",
        "x,y",
        "--param",
        "a",
        "--default",
        "a=2",
        "--name",
        "sincos",
        "--out",
        "sincos",
    )
    assert proc.returncode == 0, proc.stderr
    proc = _run(wheel_env, "build", "sincos", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"failed": 0' in proc.stdout


def test_cortex_m4_build_and_run_from_the_wheel(wheel_env):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    if not (wheel_env["work"] / "sincos").is_dir():
        assert (
            _run(wheel_env, "generate", "x*y/4", "--coords", "x,y", "--name", "sincos", "--out", "sincos").returncode
            == 0
        )
    proc = _run(wheel_env, "build", "sincos", "--target", "cortex-m4", "--precision", "float", "--run", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"failed": 0' in proc.stdout and '"exit_code": 0' in proc.stdout
