"""Run parameters declared once (geoswarm.runtime.params): every run command's flags, the sweep keys and the
bounds checks are the config declarations, and a config goes flags → config → spec keys → the same config."""

import argparse
import contextlib
import dataclasses
import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.cli import main
from geoswarm.runtime.cli.inputs import control_config, swarm_config
from geoswarm.runtime.cli.parser import COMMAND_OPTIONS, CONTROL_SWARM_EXCLUDE, make_parser
from geoswarm.runtime.control import ControlConfig
from geoswarm.runtime.maps import MapConfig, Region
from geoswarm.runtime.params import declared, flags, for_cli, param, same, spec_keys, validate
from geoswarm.runtime.swarm import SwarmConfig
from geoswarm.runtime.sweep import Spec, SpecError
from geoswarm.runtime.sweep.spec import command_keys, configs

ROOT = Path(__file__).resolve().parents[1]
SINCOS = ROOT / "generated" / "sincos"
ELLIPTIC = ROOT / "generated" / "elliptic"
COMMON = {"-h", "--help", "--json"}
DECLARED = {
    "simulate": set(flags(SwarmConfig).values()),
    "control": set(flags(SwarmConfig, exclude=CONTROL_SWARM_EXCLUDE).values()) | set(flags(ControlConfig).values()),
    "map": set(flags(MapConfig).values()),
}
LATTICE = {"head": [0.0, 0.0, 1.0, 0.0], "followers": 5, "d": 0.1, "ts": 0.1, "T": 1.0}


def subparser(command):
    parser = make_parser()
    action = next(a for a in parser._actions if a.choices and command in a.choices)  # no public walk
    return action.choices[command].complete()


def option_strings(p):
    return {opt for action in p._actions for opt in action.option_strings}


@pytest.mark.parametrize("command", ["simulate", "control", "map"])
def test_each_run_commands_flags_are_its_declared_fields_and_its_options(command):
    p = subparser(command)
    assert option_strings(p) == DECLARED[command] | set(COMMAND_OPTIONS[command]) | COMMON
    text = p.format_help()
    for flag in DECLARED[command]:
        assert re.search(rf"{re.escape(flag)}\b", text), flag


@pytest.mark.parametrize("cls", [SwarmConfig, ControlConfig, MapConfig])
def test_every_field_is_declared_with_help(cls):
    names = {f.name for f in dataclasses.fields(cls)}
    assert {f.name for f, _ in declared(cls)} == names
    for f, p in declared(cls):
        assert p.help and "\n" not in p.help, f.name
        if p.kind == "float" and p.flag:
            assert re.search(r"units|arclength|in \(", p.help), f"{cls.__name__}.{f.name}: say the units"


def test_the_spec_keys_are_the_dataclass_fields():
    swarm = tuple(f.name for f in dataclasses.fields(SwarmConfig) if f.name != "params")
    control = tuple(f.name for f in dataclasses.fields(ControlConfig) if f.name != "threshold")
    assert command_keys("simulate") == spec_keys(SwarmConfig) == swarm
    assert command_keys("control") == swarm + control
    docs = (ROOT / "docs" / "sweep.md").read_text()
    assert all(f"`{k}`" in docs for k in command_keys("control"))
    cli = (ROOT / "docs" / "cli.md").read_text()
    assert all(flag in cli for flags_ in DECLARED.values() for flag in flags_)


@pytest.mark.parametrize("key", ["params", "threshold", "noise-pos", "method"])
def test_what_is_no_spec_key_is_refused(key):
    spec = {"command": "control", "folder": str(ELLIPTIC), "fixed": {**LATTICE, key: 1}}
    with pytest.raises(SpecError, match=f"fixed.{key}: unknown key for control"):
        Spec.of(spec)


def cli_error(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, err.getvalue().strip()


# (command, field, flag, CLI text, spec value): bounds, a choice, and the checks across fields
BOUNDS = [
    ("simulate", "followers", "--followers", "2", 2),
    ("simulate", "d", "--d", "0", 0),
    ("simulate", "ts", "--ts", "-0.1", -0.1),
    ("simulate", "T", "--T", "0.05", 0.05),
    ("simulate", "step", "--step", "1e-9", 1e-9),
    ("simulate", "noise_pos", "--noise-pos", "-1", -1),
    ("simulate", "noise_seed", "--seed", "-1", -1),
    ("simulate", "head", "--head", "0,0,1", [0, 0, 1]),
    ("simulate", "head", "--head", "0,0,0,0", [0, 0, 0, 0]),
    ("simulate", "side", "--side", "up", "up"),
    ("control", "k", "--k", "1", 1),
    ("control", "k", "--k", "20", 20),
    ("control", "rho", "--rho", "0", 0),
    ("control", "rho", "--rho", "2", 2),
    ("control", "noise", "--noise", "-1", -1),
    ("control", "seed", "--seed", "-1", -1),
    ("control", "data", "--data", "x", "x"),
    ("control", "noise_window", "--noise-window", "x", "x"),
]


def _tail(text, names):
    """The refusal without its prefix: argparse's ``argument --d:``, the CLI's ``--d`` or the spec's ``fixed.d:``."""
    text = text.split(": error: ", 1)[-1]
    text = re.sub(r"^fixed\.\w+: ", "", text)
    for name in names:
        for prefix in (f"argument {name}: ", f"{name} ", f"{name}="):
            if text.startswith(prefix):
                return text[len(prefix) :]
    return text


@pytest.mark.parametrize("command, name, flag, text, value", BOUNDS)
def test_each_bound_is_refused_alike_by_the_cli_and_by_a_spec(command, name, flag, text, value, tmp_path):
    folder = SINCOS if command == "simulate" else ELLIPTIC
    given = {"--head": "0,0,1,0", "--followers": "5", "--d": "0.1", "--ts": "0.1", "--T": "1", flag: text}
    argv = [command, str(folder), *(f"{k}={v}" for k, v in given.items()), "--out", str(tmp_path / "o")]
    rc, err = cli_error(argv)
    assert rc == 2 and len(err.splitlines()) == 1, err
    spec = {"command": command, "folder": str(folder), "fixed": {**LATTICE, name: value}}
    with pytest.raises(SpecError) as info:
        list(Spec.of(spec).cells())
    refusal = str(info.value)
    key = "T" if "needs at least" in refusal or "at least ts" in refusal else name
    assert refusal.startswith(f"fixed.{key}: "), refusal
    assert not (tmp_path / "o").exists()
    if "invalid choice" in err or "is a list of" in refusal:  # argparse lists the choices, a spec checks
        assert flag in err and name in refusal  # the shape of its value first: both name the parameter
        return
    key_flag = "--T" if key == "T" else flag
    cli, by_spec = _tail(err, [key_flag]), _tail(refusal, [key])
    assert by_spec == cli or by_spec.startswith(cli + ": "), (err, refusal)  # a declared reason may follow


def test_the_map_bounds_are_the_swarms_and_name_the_flag():
    cfg = MapConfig(region=Region(-1.0, 1.0, 0.0, 1.0), followers=5, d=0.1, ts=0.1, params=[2.0])
    for name, bad, flag in [("d", 0.0, "--d"), ("grid", 5000, "--grid"), ("method", "x", "--reconstruct")]:
        with pytest.raises(InputError) as info:
            validate(dataclasses.replace(cfg, **{name: bad}))
        assert info.value.for_cli().startswith(f"{flag} must be"), info.value.for_cli()
    assert dataclasses.replace(cfg, T=None).validate() is None


def test_an_error_names_the_flag_the_declaration_gives():
    exc = InputError("noise_seed must be at least 0 (got -1)", param="noise_seed")
    assert str(for_cli(exc, SwarmConfig)) == "--seed must be at least 0 (got -1)"
    assert for_cli(InputError("d must be", param="d"), SwarmConfig).for_cli() == "--d must be"


def _round_trip(command, folder, argv, tmp_path):
    args = make_parser().parse_args([command, str(folder), *argv, "--out", str(tmp_path / "o")])
    from geoswarm.codegen.manifest import Manifest

    cfg = swarm_config(args, Manifest.read(folder))
    cc = control_config(args) if command == "control" else None
    values = {**dataclasses.asdict(cfg), **(dataclasses.asdict(cc) if cc else {})}
    fixed = {
        k: list(v) if k == "head" else v for k, v in values.items() if k in command_keys(command) and v is not None
    }
    fixed["a"] = cfg.params[0]
    cell = next(Spec.of({"command": command, "folder": str(folder), "fixed": fixed}).cells())
    return (cfg, cc), configs(command, Manifest.read(folder), cell.params)


def test_flags_to_config_to_spec_keys_give_the_same_config(tmp_path):
    argv = ["--head=-1,0.5,cos(pi/18),sin(pi/18)", "--followers", "7", "--d", "0.2", "--ts", "0.1", "--T", "2"]
    argv += ["--side", "right", "--step", "0.02", "--reference", "--param", "a=3", "--noise-pos", "1e-3"]
    given, back = _round_trip("simulate", SINCOS, [*argv, "--seed", "4"], tmp_path)
    assert given == back and given[0].noise_seed == 4 and given[0].noise_pos == 1e-3 and given[0].reference
    ctl = ["--k", "4", "--data", "approximate", "--rho", "0.5", "--noise", "1e-4", "--seed", "9", "--no-switch"]
    given, back = _round_trip("control", ELLIPTIC, [*argv[:-2], *ctl, "--noise-window", "clean"], tmp_path)
    assert given == back
    cfg, cc = given
    assert (cfg.noise_seed, cfg.noise_pos) == (0, 0.0)  # control's --seed is the velocity noise's
    assert (cc.seed, cc.switch, cc.k, cc.noise_window) == (9, False, 4, "clean")


def test_a_declaration_shared_by_two_configs_keeps_its_bounds():
    @dataclasses.dataclass
    class Toy:
        n: int = param(kind="int", flag="--n", minimum=2, help="count")
        step: float = same(SwarmConfig, "step")

    assert Toy(n=2).step == 0.01
    with pytest.raises(InputError, match=r"^n must be at least 2 \(got 1\)$"):
        validate(Toy(n=1))
    with pytest.raises(InputError, match=r"^step must be a positive finite number"):
        validate(Toy(n=2, step=0.0))


def test_the_parser_imports_a_commands_configs_only_when_that_command_is_parsed():
    code = (
        "import sys\nfrom geoswarm.runtime.cli.parser import make_parser\nmake_parser().format_help()\n"
        "print(any(m.startswith(('geoswarm.runtime.swarm', 'geoswarm.runtime.control', 'numpy')) for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"params": [float("nan")]}, "params must be finite numbers"),
        ({"params": [1.0, float("inf")]}, "params must be finite numbers"),
        ({"followers": 2.5}, "followers must be an integer (got 2.5)"),
    ],
)
def test_the_python_api_refuses_what_the_cli_refuses(change: dict, words: str) -> None:
    """SwarmConfig.validate refuses non-finite runtime parameters and a fractional count, as --param and
    --followers do (issue 20: the same validators in the CLI, specs and the Python API)."""
    from geoswarm.codegen.errors import InputError
    from geoswarm.runtime.swarm import SwarmConfig

    cfg = SwarmConfig(**{"head": (0.0, 0.0, 1.0, 0.0), "followers": 10, "d": 0.1, "ts": 0.1, "T": 1.0, **change})
    with pytest.raises(InputError, match=re.escape(words)):
        cfg.validate()


@pytest.mark.parametrize("text", ["nan", "-inf", "Infinity", "+NaN", "oo"])
def test_a_non_finite_number_is_refused_by_name(text: str) -> None:
    """--d nan and the like: one plain cause, not a complaint about an unknown name."""
    from geoswarm.runtime.params import number

    with pytest.raises(argparse.ArgumentTypeError, match=r"is not a finite real number$"):
        number(text)
