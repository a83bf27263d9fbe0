"""Every `pneumatic-twins` subcommand (and `field` sub-subcommand) prints its --help and exits 0: a
stray '%' in a help text makes argparse raise instead (it was so for `sweep --help`)."""
import argparse

import pytest

from twin_runtime.cli import build_parser


def _commands():
    parser = build_parser()
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.append([name])
                for a in sub._actions:
                    if isinstance(a, argparse._SubParsersAction):
                        out.extend([name, n] for n in a.choices)
    return out


def test_the_subcommands_include_the_field_data_ones():
    cmds = [" ".join(c) for c in _commands()]
    for c in ("replay", "calibrate", "field import", "field generate", "sweep"):
        assert c in cmds


@pytest.mark.parametrize("argv", _commands(), ids=lambda a: " ".join(a))
def test_help_of_every_subcommand_exits_0(argv, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([*argv, "--help"])
    assert e.value.code == 0
    assert "usage:" in capsys.readouterr().out
