"""`geoswarm generate` and friends as a user runs them: exit codes, one-line errors, no half-written folders."""

import json

import pytest
from conftest import cli_json, lattice, run_cli, start_cli

from geoswarm.codegen import load
from geoswarm.runtime.cli import main


def assert_one_line_error(proc, fragment):
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert fragment in proc.stderr


@pytest.mark.slow
def test_generate_json_and_manifest(tmp_path):
    out = tmp_path / "sc"
    summary = cli_json(
        "generate",
        "sin(x/a) + cos(y/a)",
        "--coords",
        "x,y",
        "--param",
        "a",
        "--default",
        "a=2",
        "--domain",
        "x=-3:3",
        "--name",
        "sincos",
        "--out",
        str(out),
        "--json",
    )
    assert summary["name"] == "sincos" and summary["out"] == str(out)
    m = json.loads((out / "manifest.json").read_text())
    assert m["kind"] == "graph" and m["expression"] == "sin(x/a) + cos(y/a)" and m["metric"] is None
    assert m["params"] == {"a": None} and m["defaults"] == {"a": 2} and m["dim"] == 2
    assert m["domain"] == {"x": [-3.0, 3.0], "y": [-2.0, 2.0]}
    assert m["functions"]["christoffel"] == 8 and m["functions"]["riemann"] == 16
    assert m["sympy_version"] == "1.14.0" and m["casadi_version"] == "3.8.2"
    assert set(m["files"]) == set(summary["files"]) - {"manifest.json"}
    assert "--out sc" in m["command"] and str(tmp_path) not in m["command"]
    assert set(load(out)) == set(m["functions"])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_generate_refuses_existing_and_force_replaces(tmp_path):
    out = tmp_path / "e"
    args = ["generate", "(x**2+y**2)/a", "--coords", "x,y", "--param", "a=2", "--name", "ell", "--out", str(out)]
    assert run_cli(*args).returncode == 0
    before = (out / "manifest.json").read_bytes()
    proc = run_cli(*args)
    assert_one_line_error(proc, "already exists; pass --force")
    assert (out / "manifest.json").read_bytes() == before
    assert run_cli(*args, "--force").returncode == 0
    assert json.loads((out / "manifest.json").read_text())["params"] == {"a": 2}


@pytest.mark.slow
def test_force_never_replaces_a_foreign_folder(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    proc = run_cli("generate", "x*y", "--coords", "x,y", "--name", "p", "--out", str(out), "--force")
    assert_one_line_error(proc, "is not a folder geoswarm generated")
    assert (out / "thesis.tex").read_text() == "precious"


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, fragment",
    [
        (["Abs(x)", "--coords", "x,y", "--name", "p"], "unknown function 'Abs'"),
        (["x*b", "--coords", "x,y", "--name", "p"], "unknown name 'b'"),
        (["x*y", "--coords", "x,y", "--name", "Bad-Name"], "not a C identifier"),
        (["x*y", "--coords", "x,y", "--name", "double"], "C keyword"),
        (["x*y", "--name", "p"], "needs --coords"),
        (["x*y", "--coords", "x,y", "--param", "a=foo", "--name", "p"], "unknown name 'foo'"),
        (["x*y", "--coords", "x,y", "--domain", "x=1", "--name", "p"], "expected NAME=LO:HI"),
        (["__import__('os').system('true')", "--coords", "x,y", "--name", "p"], "'__' is not allowed"),
    ],
)
def test_bad_input_is_one_line(tmp_path, args, fragment):
    proc = run_cli("generate", *args, "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, fragment)
    assert not (tmp_path / "o").exists()


def test_unwritable_out(tmp_path):
    proc = run_cli("generate", "x*y", "--coords", "x,y", "--name", "p", "--out", str(tmp_path / "no" / "such" / "o"))
    assert_one_line_error(proc, "does not exist")


@pytest.mark.slow
def test_generate_from_file_metric(tmp_path):
    src = tmp_path / "sphere.py"
    src.write_text(
        "import sympy as sp\nfrom geoswarm.codegen import Metric\n"
        "th, ph = sp.symbols('theta phi', real=True)\n"
        "SPHERE = Metric(sp.Matrix([[1, 0], [0, sp.sin(th)**2]]), [th, ph], name='sphere',"
        " domain={'theta': (0.3, 2.8), 'phi': (-3, 3)})\n"
        "EXPR = sp.sin(th) * sp.cos(ph)\n"
    )
    proc = run_cli("generate", "--from", f"{src}:SPHERE", "--name", "sph", "--out", str(tmp_path / "s"))
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert m["kind"] == "metric" and m["expression"] is None
    assert m["metric"] == [["1", "0"], ["0", "sin(theta)**2"]]
    f = load(tmp_path / "s")["gaussian_curvature"]
    assert float(f([1.0, 0.2], [])) == pytest.approx(1.0, rel=1e-13)
    proc = run_cli(
        "generate", "--from", f"{src}:EXPR", "--coords", "theta,phi", "--name", "w", "--out", str(tmp_path / "w")
    )
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("generate", "--from", f"{src}:NOPE", "--name", "w", "--out", str(tmp_path / "w2"))
    assert_one_line_error(proc, "no attribute 'NOPE'")


def test_main_in_process_returns_codes(tmp_path, capsys):
    assert main(["generate", "x**2 - y", "--coords", "x,y", "--name", "q", "--out", str(tmp_path / "q")]) == 0
    assert main(["build", str(tmp_path)]) == 2
    assert "not a geoswarm output" in capsys.readouterr().err


def test_version():
    proc = run_cli("--version")
    from geoswarm.codegen import __version__

    assert proc.returncode == 0 and proc.stdout.strip() == f"geoswarm {__version__}"


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv, fragment",
    [
        (
            [
                "simulate",
                "d",
                "--head=0,0,1,0",
                "--followers",
                "10",
                "--d",
                "nan",
                "--ts",
                "0.1",
                "--T",
                "1",
                "--out",
                "r",
            ],
            "argument --d: 'nan' is not a finite real number",
        ),
        (
            [
                "simulate",
                "d",
                "--head=0,0,1,0",
                "--followers",
                "ten",
                "--d",
                "0.1",
                "--ts",
                "0.1",
                "--T",
                "1",
                "--out",
                "r",
            ],
            "argument --followers: 'ten' is not an integer",
        ),
        (["verify", "d", "--seed", "-1"], "argument --seed: must be at least 0 (got -1)"),
        (["verify", "d", "--points", "0"], "argument --points: must be at least 1 (got 0)"),
        (["verify", "d", "--box", "1/0"], "argument --box"),
        (["build"], "the following arguments are required: dir"),
        (
            ["generate", "x*y*z", "--coords", "x,y,z", "--kernel", "gaussian_curvature", "--name", "q", "--out", "q"],
            "--kernel: gaussian_curvature is not a point quantity of this source",
        ),
        (
            ["generate", "x*y", "--coords", "x,y", "--kernel", "christoffel,geodesic_rhs", "--name", "q", "--out", "q"],
            "--kernel: geodesic_rhs is not a point quantity",
        ),
        (["nope"], "invalid choice: 'nope'"),
    ],
)
def test_flag_errors_are_one_line_naming_the_flag(tmp_path, argv, fragment):
    proc = run_cli(*argv, cwd=tmp_path)
    assert_one_line_error(proc, fragment)


def test_a_repeated_parameter_is_refused(tmp_path):
    proc = run_cli(
        "generate",
        "x*y/a",
        "--coords",
        "x,y",
        "--param",
        "a",
        "--param",
        "a=3",
        "--name",
        "p",
        "--out",
        str(tmp_path / "o"),
    )
    assert_one_line_error(proc, "--param a is given twice")
    assert not (tmp_path / "o").exists()


def test_library_errors_name_the_flag(golden_copy, tmp_path):
    proc = run_cli(
        "simulate",
        str(golden_copy("sincos")),
        "--head=0,0,1,0",
        *lattice("10", "0"),
        "--out",
        str(tmp_path / "r"),
    )
    assert_one_line_error(proc, "--d must be a positive finite number (got 0.0)")


GEN = ["generate", "sin(x)*cos(y) + z**2/4 + x*y*z/5", "--coords", "x,y,z", "--name", "w3"]


def _wait_for_sibling(parent, name, proc, timeout=60.0):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout and proc.poll() is None:
        if list(parent.glob(f".{name}.geoswarm-*")):
            return True
        time.sleep(0.01)
    return False


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143), ("SIGKILL", -9)])
def test_a_signal_mid_generate_keeps_the_previous_output(tmp_path, sig, code):
    import signal

    out = tmp_path / "w3"
    assert run_cli(*GEN, "--out", str(out)).returncode == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    proc = start_cli(*GEN, "--out", str(out), "--force")
    assert _wait_for_sibling(tmp_path, "w3", proc), "the command never started writing"
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code and "Traceback" not in err, err
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    if sig != "SIGKILL":
        assert sorted(p.name for p in tmp_path.iterdir()) == ["w3"], "no temporary sibling is left"
    else:  # nothing could clean up; the next command that writes w3 does
        assert run_cli(*GEN, "--out", str(out), "--force").returncode == 0
        assert sorted(p.name for p in tmp_path.iterdir()) == ["w3"]


@pytest.mark.slow
def test_two_generates_to_one_folder_exactly_one_wins(tmp_path):
    out = tmp_path / "same"
    procs = [start_cli(*GEN, "--out", str(out)) for _ in range(2)]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    loser = next(err for rc, err in results if rc == 2)
    assert len(loser.strip().splitlines()) == 1 and ("another command" in loser or "already exists" in loser)
    assert json.loads((out / "manifest.json").read_text())["name"] == "w3"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same"]


@pytest.mark.slow
def test_outputs_need_force_and_force_replaces_only_geoswarm_output(tmp_path, golden_copy):
    folder = str(golden_copy("sincos"))
    base = ["simulate", folder, "--head=0,0,1,0", *lattice()]
    out = tmp_path / "r"
    assert run_cli(*base, "--out", str(out)).returncode == 0
    proc = run_cli(*base, "--out", str(out))
    assert_one_line_error(proc, "already exists; pass --force")
    assert run_cli(*base, "--out", str(out), "--force").returncode == 0
    mine = tmp_path / "report"
    mine.mkdir()
    (mine / "summary.json").write_text('{"title": "my summary"}')
    proc = run_cli(*base, "--out", str(mine), "--force")
    assert_one_line_error(proc, "is not a geoswarm run folder")
    assert (mine / "summary.json").read_text() == '{"title": "my summary"}'
    ext = tmp_path / "extension"
    ext.mkdir()
    (ext / "manifest.json").write_text('{"manifest_version": 3, "name": "my browser extension"}')
    proc = run_cli("generate", "x*y", "--coords", "x,y", "--name", "p", "--out", str(ext), "--force")
    assert_one_line_error(proc, "is not a folder geoswarm generated")
    assert "browser extension" in (ext / "manifest.json").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "control", "figures"])
def test_unwritable_or_file_out_is_one_line(tmp_path, golden_copy, command):
    folder = str(golden_copy("elliptic"))
    run_args = [folder, "--head=0,0,1,0", *lattice()]
    args = {"simulate": run_args, "control": [*run_args, "--param", "a=20"], "figures": []}[command]
    (tmp_path / "file").write_text("x")
    proc = run_cli(command, *args, "--out", str(tmp_path / "file"))
    assert_one_line_error(proc, "is a file, not a folder")
    proc = run_cli(command, *args, "--out", str(tmp_path / "file" / "below"))
    assert_one_line_error(proc, "is not a folder")
    assert (tmp_path / "file").read_text() == "x"


def test_an_expression_may_start_with_a_minus(tmp_path):
    proc = run_cli("generate", "-x**2-y**2", "--coords", "x,y", "--name", "neg", "--out", str(tmp_path / "n"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "n" / "manifest.json").read_text())["expression"] == "-x**2 - y**2"
    proc = run_cli("generate", "x*y", "--coords", "x,y", "--name", "p", "--out", str(tmp_path / "q"), "--nope")
    assert_one_line_error(proc, "unrecognized arguments: --nope")


@pytest.mark.slow
def test_json_never_prints_a_bare_nan(tmp_path, golden_copy):
    proc = run_cli(
        "simulate",
        str(golden_copy("sincos")),
        "--head=0,0,1,0",
        *lattice(),
        "--out",
        str(tmp_path / "r"),
        "--json",
    )
    assert proc.returncode == 0 and "NaN" not in proc.stdout and "Infinity" not in proc.stdout
    json.loads(proc.stdout, parse_constant=lambda c: pytest.fail(f"bare {c} in --json output"))


@pytest.mark.slow
def test_a_derived_constant_beyond_float_is_refused_before_writing(tmp_path):
    # 1e38 fits a float, but F_x = 256e38 x^255 does not: the float build would fail -Werror=overflow.
    proc = run_cli("generate", "1e38*x**256 + y", "--coords", "x,y", "--name", "big", "--out", str(tmp_path / "b"))
    assert_one_line_error(proc, "which a float build cannot hold")
    assert not (tmp_path / "b").exists() and not list(tmp_path.iterdir())


@pytest.mark.slow
def test_figures_refuse_a_folder_of_the_users(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "fig1_formation.png").write_bytes(b"my own figure")
    for extra in ([], ["--force"]):
        proc = run_cli("figures", "--out", str(mine), *extra)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert (mine / "fig1_formation.png").read_bytes() == b"my own figure"


def _subparsers():
    import argparse

    from geoswarm.runtime.cli.parser import make_parser

    ap = make_parser()
    (sub,) = [a for a in ap._actions if isinstance(a, argparse._SubParsersAction)]
    return ap, {name: p.complete() for name, p in sub.choices.items()}


def test_no_flag_is_abbreviated(golden_copy, tmp_path):
    ap, subs = _subparsers()
    assert not ap.allow_abbrev and not any(p.allow_abbrev for p in subs.values())
    proc = run_cli(
        "simulate", str(golden_copy("sincos")), "--head=0,0,1,0", *lattice("10", "0.1"), "--t", "0.5", "--out", "r"
    )
    assert_one_line_error(proc, "unrecognized arguments: --t 0.5")
    assert not (tmp_path / "r").exists()


UNITS = {"--d": "chart units", "--ts": "time units", "--T": "time units", "--step": "chart units"}


def test_every_argument_has_help_with_units():
    import argparse

    _, subs = _subparsers()
    for name, p in subs.items():
        for action in p._actions:
            assert action.help and action.help != argparse.SUPPRESS, (name, action.option_strings or action.dest)
            if action.default not in (None, False, argparse.SUPPRESS):  # a default is shown
                assert "default" in action.help, (name, action.option_strings, action.help)
    for name in ("simulate", "control", "map"):
        helps = {opt: a.help for a in subs[name]._actions for opt in a.option_strings}
        for flag, unit in UNITS.items():
            if flag in helps:
                assert unit in helps[flag], (name, flag, helps[flag])
    (precision,) = [a for a in subs["build"]._actions if "--precision" in a.option_strings]
    assert "float on cortex-m4" in precision.help
    assert run_cli("build", "--help").returncode == 0


@pytest.mark.parametrize("param", ["out", "d", "T", "ts", "scheduler", "step"])
def test_cli_error_text_keeps_a_value_that_starts_with_the_name(param):
    from geoswarm.codegen.errors import InputError

    flag = "--" + param
    assert InputError(f"{param}s_x exists", param=param).for_cli() == f"{param}s_x exists"
    assert InputError(f"{param}/x is a file", param=param).for_cli() == f"{param}/x is a file"
    assert InputError(f"{param} {param}_x is a file", param=param).for_cli() == f"{flag} {param}_x is a file"
    assert InputError(f"{param} must be positive", param=param).for_cli() == f"{flag} must be positive"


def test_params_for_cli_keeps_a_value_that_starts_with_the_label():
    from geoswarm.codegen.errors import InputError
    from geoswarm.runtime.params import for_cli
    from geoswarm.runtime.swarm import SwarmConfig

    exc = InputError("noise_seed must be at least 0", param="noise_seed")
    assert str(for_cli(exc, SwarmConfig)) == "--seed must be at least 0"
    exc = InputError("noise_seeds_x is odd", param="noise_seed")
    assert str(for_cli(exc, SwarmConfig)) == "noise_seeds_x is odd"


SPEC_FIXED = "[fixed]\nhead = [0, 0, 1, 0]\nfollowers = 3\nd = 0.1\nts = 0.1\nT = 1\n"


@pytest.mark.parametrize("command", ["sweep", "generate"])
def test_an_out_error_keeps_the_value(tmp_path, golden_copy, command):
    (tmp_path / "outputs_x").write_text("not a folder")
    (tmp_path / "spec.toml").write_text(f'command = "simulate"\nfolder = "{golden_copy("sincos")}"\n' + SPEC_FIXED)
    argv = ["spec.toml"] if command == "sweep" else ["x*y", "--coords", "x,y", "--name", "q"]
    proc = run_cli(command, *argv, "--out", "outputs_x", cwd=tmp_path)
    assert_one_line_error(proc, "outputs_x")
    assert "--outputs_x" not in proc.stderr


@pytest.mark.parametrize(
    "target, given, used", [("host", None, "double"), ("cortex-m4", None, "float"), ("cortex-m4", "double", "double")]
)
def test_build_precision_follows_the_target(target, given, used):
    from geoswarm.runtime.cli import make_parser
    from geoswarm.runtime.cli.inputs import build_precision

    argv = ["build", "d", "--target", target] + (["--precision", given] if given else [])
    args = make_parser().parse_args(argv)
    assert build_precision(args.target, args.precision) == used


def _stderr_on_a_terminal(*argv, cwd):
    """Run ``geoswarm ARGV`` with stderr on a pseudo-terminal (where progress bars show); returns (code, stderr)."""
    import fcntl
    import os
    import pty
    import struct
    import subprocess
    import sys
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a new pty has 0 columns
    proc = subprocess.Popen(
        [sys.executable, "-m", "geoswarm.runtime.cli", *map(str, argv)], cwd=cwd, stdout=subprocess.PIPE, stderr=slave
    )
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    proc.communicate(timeout=120)
    return proc.returncode, b"".join(chunks).decode("utf-8", "replace")


def test_generate_reports_its_stages(tmp_path):
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import STAGES, write_generated

    seen = []
    write_generated(Potential.parse("x*y", ["x", "y"], {}, name="q"), tmp_path / "q", progress=seen.append)
    assert tuple(seen) == STAGES


@pytest.mark.slow
@pytest.mark.parametrize("json_flag", [False, True])
def test_generate_and_control_show_progress_on_a_terminal_only(tmp_path, golden_copy, json_flag):
    extra = ["--json"] if json_flag else []
    code, err = _stderr_on_a_terminal(
        "generate", "x*y", "--coords", "x,y", "--name", "q", "--out", "q", *extra, cwd=tmp_path
    )
    assert code == 0
    assert ("generate: 4/4" in err) != json_flag, err
    run = ["control", golden_copy("sincos"), "--head=0,0,1,0", *lattice("4", "0.1", "0.1", "1"), "--out", "r"]
    code, err = _stderr_on_a_terminal(*run, "--no-switch", *extra, cwd=tmp_path)
    assert code == 0, err
    from geoswarm.runtime.control import PREDICTORS

    assert (f"control: {len(PREDICTORS)}/{len(PREDICTORS)}" in err) != json_flag, err
    # piped (not a terminal): nothing but errors on stderr
    proc = run_cli("generate", "x*y", "--coords", "x,y", "--name", "q2", "--out", "q2", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == ""


@pytest.mark.slow
def test_a_cortex_m4_build_is_single_precision_unless_asked(golden_copy):
    from conftest import need_tool

    need_tool("arm-none-eabi-gcc")
    d = golden_copy("sincos")
    assert cli_json("build", d, "--target", "cortex-m4", "--json")["precision"] == "float"
    assert cli_json("build", d, "--target", "cortex-m4", "--precision", "double", "--json")["precision"] == "double"
    assert cli_json("build", d, "--json")["precision"] == "double"


def test_a_map_of_a_plane_is_no_estimate_in_one_line(tmp_path):
    """K ≡ 0: no scaled error exists; the map says so instead of printing NaN."""
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    write_generated(Potential.parse("x + 2*y", ["x", "y"], name="plane"), tmp_path / "plane")
    region = ["--region", "x=-1:1,y=-1:1", "--followers", "8", "--d", "0.1", "--ts", "0.1", "--grid", "16"]
    proc = run_cli("map", tmp_path / "plane", *region, "--out", tmp_path / "m")
    assert proc.returncode == 0 and "Warning" not in proc.stderr and "nan" not in proc.stdout, proc.stderr
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["status"] == "no_estimate" and summary["reason"].startswith("K = 0 on every cell of the grid")
    assert proc.stderr.strip() == f"geoswarm map: no estimate: {summary['reason']}"
    assert all(e["median_scaled_pct"] is None for e in summary["estimators"].values())
