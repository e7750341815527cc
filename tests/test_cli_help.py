"""The ``--help`` of every command: each option's help text intact (rich markup eats text in square
brackets) and its default shown, in the one form ``[default: ...]``."""

import re
from pathlib import Path

import pytest
import typer
import typer.rich_utils
from typer.testing import CliRunner

from ferl.cli import app

COMMAND = typer.main.get_command(app)


def commands(group=COMMAND, path=()):
    """``(path, click command)`` of every command of ``ferl``, subcommands included."""
    for name, command in group.commands.items():
        if hasattr(command, "commands"):  # a group (typer vendors its own click: no isinstance)
            yield from commands(command, (*path, name))
        else:
            yield (*path, name), command


def shows_a_default(option):
    """Every option but ``--help`` and flags without a ``--no-`` form (``--quick``: off unless given)."""
    return option.name != "help" and not (option.is_flag and not option.secondary_opts)


def option_line(output, option):
    """The line of ``--help`` that starts the option's row (wide enough that no row wraps)."""
    pattern = re.compile(rf"^│ {re.escape(option.opts[0])}\s")
    lines = [line for line in output.splitlines() if pattern.match(line)]
    assert len(lines) == 1, (option.opts, output)
    return lines[0]


ALL = list(commands())


def test_every_command_is_checked():
    names = {" ".join(path) for path, _ in ALL}
    assert {"train gridworld", "train robot", "bench", "sweep", "reproduce robot", "animate"} <= names


@pytest.mark.parametrize(("path", "command"), ALL, ids=[" ".join(p) for p, _ in ALL])
def test_help_keeps_every_text_and_default(monkeypatch, path, command):
    monkeypatch.setattr(typer.rich_utils, "MAX_WIDTH", 400)
    result = CliRunner().invoke(app, [*path, "--help"])
    assert result.exit_code == 0, result.output
    options = [p for p in command.params if p.param_type_name == "option" and p.name != "help"]
    assert options or path == ("report",)
    for param in options:
        line = option_line(result.output, param)
        assert " ".join(param.help.split()) in " ".join(line.split()), (param.name, line)
        assert "[" not in param.help, f"--{param.name}: square brackets in help (rich markup): {param.help!r}"
        if shows_a_default(param):
            assert line.count("[default: ") == 1, (param.name, line)
            if isinstance(param.show_default, str):
                assert f"[default: ({param.show_default})]" in line


def test_case_is_quoted_in_help_and_readme():
    result = CliRunner().invoke(app, ["animate", "--help"])
    assert "'S->NE'" in result.output
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert "--case S->" not in readme and "--case 'S->NE'" in readme
