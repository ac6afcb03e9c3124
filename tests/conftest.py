"""Shared test helpers: paths of the shipped files and a runner for the CLI."""

from pathlib import Path

import pytest

from fixturegen.cli import main

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "fixtures"
STATIONS = sorted((FIXTURES / "stations").glob("*.yaml"))


@pytest.fixture
def run_cli(capsys):
    """Run `fixturegen ARGS...` in-process; returns (exit status, stdout, stderr)."""

    def run(*args):
        status = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return status, out, err

    return run
