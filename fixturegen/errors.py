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
