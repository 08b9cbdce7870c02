"""Every number a person types on the command line is range-checked against physical bounds
(runtime/arguments.py CLI_BOUNDS): out of range, NaN or not a number is one usage line naming
the option and its unit (exit 2) before anything starts; no option takes a bare int or float."""

from __future__ import annotations

import argparse

import pytest

from runtime.arguments import CLI_BOUNDS, within
from runtime.cli import build_parser


def every_command() -> dict[str, argparse.ArgumentParser]:
    """Command path ('scout ping') -> its parser, every level of sub-commands."""
    out: dict[str, argparse.ArgumentParser] = {}

    def walk(prefix: str, parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    out[f"{prefix} {name}".strip()] = sub
                    walk(f"{prefix} {name}", sub)

    walk("", build_parser())
    return out


def test_no_option_takes_an_unbounded_int_or_float():
    bare = [
        f"{cmd} {'/'.join(a.option_strings)}"
        for cmd, p in every_command().items()
        for a in p._actions
        if a.type in (int, float)
    ]
    assert bare == []


def test_every_bounded_option_is_an_option_of_some_command():
    used = {o for p in every_command().values() for a in p._actions for o in a.option_strings}
    assert set(CLI_BOUNDS) - used == set()


@pytest.mark.parametrize("option", sorted(set(CLI_BOUNDS) - {"--speed"}))
def test_a_number_beyond_its_physical_bounds_is_refused_naming_the_unit(option):
    lowest, highest, unit, low_open = CLI_BOUNDS[option]
    parse = within(option)
    assert parse(str(highest)) == highest
    if not low_open:
        assert parse(str(lowest)) == lowest
    for text in (str(highest * 10), str(lowest - 1), "nan", "1e308", "lots"):
        with pytest.raises(argparse.ArgumentTypeError) as e:
            parse(text)
        assert unit in str(e.value) and "\n" not in str(e.value)
    if low_open:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(str(lowest))


@pytest.mark.parametrize(
    "option,argv",
    [
        ("--speed", ["run", "plans/examples/open.yaml", "--speed", "1e308"]),
        ("--wait-reconnect", ["run", "plans/examples/open.yaml", "--wait-reconnect", "1e308"]),
        ("--px-per-m", ["show", "plans/examples/open.yaml", "-o", "x.png", "--px-per-m", "1e9"]),
        ("--jobs", ["verify", "plans/examples/open.yaml", "--jobs", "100000"]),
        ("--base-port", ["sim", "plans/scenes/open.yaml", "--base-port", "70000"]),
        ("--web-port", ["run", "plans/examples/open.yaml", "--serve-web", "--web-port", "70000"]),
    ],
)
def test_the_cli_refuses_an_absurd_number_before_anything_starts(option, argv, capsys, tmp_path):
    from runtime.cli import main

    argv = [*argv, "--runs-dir", str(tmp_path / "runs")] if argv[0] == "run" else argv
    try:
        status = main(argv)
    except SystemExit as e:  # argparse's own usage error
        status = e.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert option in err[-1] and "\n" not in err[-1], err
    assert not (tmp_path / "runs").exists()  # refused before a run folder
