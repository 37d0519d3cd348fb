"""`tessera --help` describes every subcommand, and each subcommand answers its own --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tessera.renderer.cli import main as tessera_main


def test_help_describes_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    assert tessera_main.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in tessera_main.SUBCOMMANDS:
        line = next((row for row in out.splitlines() if row.split()[:1] == [name]), None)
        assert line is not None, f"`tessera --help` does not list {name}"
        assert tessera_main.SUMMARIES[name] in line
        assert tessera_main.SUBCOMMANDS[name] not in out  # a description, not a module path


def test_no_arguments_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert tessera_main.main([]) == 2
    assert "commands:" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(tessera_main.SUBCOMMANDS))
def test_each_subcommand_answers_help(name: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", name, "--help"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"tessera {name}" in proc.stdout



def test_version_is_the_distributions() -> None:
    from importlib import metadata

    proc = subprocess.run([sys.executable, "-m", "tessera.renderer.cli.main", "--version"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"tessera {metadata.version('tessera')}"
