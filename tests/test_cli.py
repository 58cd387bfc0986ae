"""The `plnet` command line: every sub-command is wired and answers --help."""

import subprocess
import sys

import pytest

from plnet_plugin import cli


def test_top_level_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in text


def test_unknown_command_is_an_error():
    with pytest.raises(SystemExit) as info:
        cli.main(["no-such-command"])
    assert info.value.code == 2


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_subcommand_help(name):
    result = subprocess.run(
        [sys.executable, "-m", "plnet_plugin", name, "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert f"plnet {name}" in result.stdout
