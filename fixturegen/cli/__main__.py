"""`python -m fixturegen.cli ...`, the same as the `fixturegen` command."""

from .main import run

run()
