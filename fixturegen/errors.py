"""User-facing errors: every problem with an input names the file, line, column and field.

The CLI prints `file:line:column: what is wrong; what would be valid` and exits with status 2.
Lines and columns are 1-based, as editors show them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Location:
    """Where something stands in an input file (1-based line and column)."""

    path: Path | str
    line: int = 0
    column: int = 0
    field: str = ""

    def shifted(self, columns: int) -> "Location":
        """The same place, `columns` characters further along the line (for errors inside a string)."""
        return Location(self.path, self.line, self.column + columns, self.field)

    def __str__(self) -> str:
        if self.line:
            return f"{self.path}:{self.line}:{self.column}"
        return str(self.path)


class FixtureError(Exception):
    """Bad input: a message that says what is wrong, where, and what would be valid."""

    def __init__(self, location: Location | None, problem: str, valid: str = ""):
        self.location = location
        self.problem = problem
        self.valid = valid
        super().__init__(self.format())

    def format(self) -> str:
        where = f"{self.location}: " if self.location is not None else ""
        field = f"{self.location.field}: " if self.location is not None and self.location.field else ""
        tail = f"; {self.valid}" if self.valid else ""
        return f"{where}{field}{self.problem}{tail}"


class UnplacedInputError(ValueError):
    """Bad input found where no place in a file is known (the estimator: a plan and recording that cannot
    determine the model). The CLI prints it with the file read last and exits with status 2."""


#: The input file read last: what the CLI's last-resort handler names when something unexpected fails.
_current_input: list[Path | str] = []


def note_input(path: Path | str) -> None:
    """Record that `path` is being read (the readers of YAML files and recordings call this)."""
    _current_input[:] = [path]


def current_input() -> Path | str | None:
    """The file read last, or None before any was read."""
    return _current_input[0] if _current_input else None


def internal_error_line(error: BaseException, args=None) -> str:
    """The one line the CLI prints for an unexpected exception: what, in which file, and what to do."""
    where = current_input()
    if where is None and args is not None:  # nothing read yet: the command's first input argument
        for name in ("path", "paths", "plan", "recording", "stations"):
            value = getattr(args, name, None)
            if value:
                where = value[0] if isinstance(value, list) else value
                break
    place = f" while processing {where}" if where is not None else ""
    kind = type(error).__name__
    detail = str(error).splitlines()[0][:200] if str(error) else ""
    return (f"fixturegen: internal error{place}: {kind}{': ' + detail if detail else ''}; this is a bug: please "
            "report it with the input files; run with --debug for the traceback")
