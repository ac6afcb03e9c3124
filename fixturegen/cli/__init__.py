"""The `fixturegen` command line (`main`): parse arguments, call one library function, print."""

from .main import main

__all__ = ["main"]
