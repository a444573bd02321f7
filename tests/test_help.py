"""Every argument of every command has help; an option's help gives its default (unless it is a flag or
required), and a length, time or other dimensioned quantity names its units (docs/cli.md)."""

import argparse

import pytest

from geoswarm.runtime.cli.parser import make_parser
from geoswarm.runtime.params import number

UNITS = ("chart units", "time units", "percent", "dimensionless")
# Quantities read as text or vectors (not through ``number``) that still carry units.
DIMENSIONED = {"head", "region", "box"}


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: p.complete() for name, p in sub.choices.items()}  # complete(): the declared flags too


def _arguments() -> list[tuple[str, argparse.Action]]:
    return [
        (name, a)
        for name, p in _commands().items()
        for a in p._actions
        if not isinstance(a, (argparse._HelpAction, argparse._VersionAction))
    ]


ARGUMENTS = _arguments()


def _id(item: tuple[str, argparse.Action]) -> str:
    name, action = item
    return f"{name} {action.option_strings[0] if action.option_strings else action.dest}"


def _is_flag(action: argparse.Action) -> bool:
    return action.nargs == 0  # store_true, store_false, store_const: nothing to default


@pytest.mark.parametrize("item", ARGUMENTS, ids=_id)
def test_every_argument_has_help(item):
    _name, action = item
    assert action.help and action.help.strip(), "no help text"


@pytest.mark.parametrize("item", [i for i in ARGUMENTS if i[1].option_strings], ids=_id)
def test_every_option_gives_its_default(item):
    _name, action = item
    if _is_flag(action) or action.required:
        return
    assert "default" in action.help, f"help does not give the default: {action.help!r}"


@pytest.mark.parametrize("item", [i for i in ARGUMENTS if i[1].option_strings], ids=_id)
def test_dimensioned_options_name_their_units(item):
    _name, action = item
    if action.type is not number and action.dest not in DIMENSIONED:
        return
    assert any(u in action.help for u in UNITS), f"help names no units ({', '.join(UNITS)}): {action.help!r}"


def test_every_command_has_a_walked_option():
    """The walk sees the declared flags too (a parser that were not completed would hide them)."""
    seen = {(name, a.dest) for name, a in ARGUMENTS}
    assert {("simulate", "head"), ("map", "region"), ("control", "rho"), ("verify", "box")} <= seen
