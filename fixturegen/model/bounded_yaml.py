"""Reading YAML within limits: every file ends in an answer or a `file:line:col` error in bounded
time and memory, whatever its bytes (docs/fixture-format.md, "Limits and guarantees").

ruamel.yaml alone is not enough for hostile files: its composer recurses once per nesting level
(RecursionError), its scanner slows down with deep flow nesting, aliases share nodes so that a
"billion laughs" file loads quickly but expands to 10^9 nodes in whatever walks it, and a control
character raises a ReaderError that is not a MarkedYAMLError. So the text is read with a size
limit from regular files only, and each parser event is checked as the composer takes it
(nesting depth, nodes with aliases expanded) before the composer recurses into it.
"""

from __future__ import annotations

import os
import stat
import unicodedata
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.error import MarkedYAMLError, YAMLError
from ruamel.yaml.events import AliasEvent, CollectionEndEvent, CollectionStartEvent, ScalarEvent
from ruamel.yaml.parser import RoundTripParser
from ruamel.yaml.reader import ReaderError

from ..errors import FixtureError, Location, note_input

#: Largest YAML file read (bytes). The shipped files are a few kB; a plan of a thousand tests ~100 kB.
MAX_YAML_BYTES = 1_000_000
#: Deepest nesting of mappings and lists. The shipped files nest 5 deep (an `equals` matrix row).
MAX_NESTING = 32
#: Most nodes (keys, values, list items) with every alias expanded: what any walk of the data visits.
#: 500 deviations take 3,000; a thousand-test plan 8,000. Parsing 20,000 takes about a second.
MAX_NODES = 20_000


def read_text(path: Path, referenced_from: Location | None = None, limit: int = MAX_YAML_BYTES,
              what: str = "a UTF-8 YAML file") -> str:
    """The text of a regular file of at most `limit` bytes; FixtureError otherwise.

    Devices, FIFOs and sockets are refused before they are opened (/dev/zero never ends, a FIFO
    blocks); /proc files claim size 0, so the size is checked on what is read, not on stat."""
    where = referenced_from or Location(path)
    it = f"{path} is" if referenced_from else "this is"  # the location names the file given on the command line
    note_input(path)
    try:
        info = os.stat(path)
        if stat.S_ISDIR(info.st_mode):
            raise FixtureError(where, f"{it} a folder", f"give {what}")
        if not stat.S_ISREG(info.st_mode):
            raise FixtureError(where, f"{it} not a regular file (a device, FIFO or socket)", f"give {what}")
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except FileNotFoundError:
        raise FixtureError(where, f"file not found: {path}",
                           "give a path relative to the file that refers to it" if referenced_from
                           else f"give {what}") from None
    except OSError as exc:
        raise FixtureError(where, f"cannot read {path}: {exc.strerror or exc}", f"give {what}") from None
    if len(data) > limit:
        raise FixtureError(where, f"{it} larger than {limit:,} bytes",
                           f"give {what} of at most {limit:,} bytes (docs/fixture-format.md, limits)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise FixtureError(Location(path, line, column), f"byte 0x{data[exc.start]:02x} is not UTF-8",
                           f"give {what}; save it with UTF-8 encoding") from None


def _position(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of a character offset."""
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _character_name(character: str) -> str:
    names = {"\x00": "NUL", "\x1b": "ESC", "\x7f": "DEL"}
    return names.get(character) or unicodedata.name(character, "a control or non-character")


def _yaml_error(exc: YAMLError, text: str, path: Path) -> FixtureError:
    if isinstance(exc, ReaderError):
        character = chr(exc.character) if isinstance(exc.character, int) else str(exc.character)
        line, column = _position(text, exc.position)
        return FixtureError(Location(path, line, column),
                            f"character U+{ord(character[:1] or '?'):04X} ({_character_name(character[:1])}) is not "
                            "allowed in YAML", "remove it: YAML allows tab, newline and printable characters only")
    if isinstance(exc, MarkedYAMLError) and (exc.problem_mark or exc.context_mark):
        mark = exc.problem_mark or exc.context_mark
        problem = " ".join(part for part in (exc.context, exc.problem) if part)
        return FixtureError(Location(path, mark.line + 1, mark.column + 1), f"YAML syntax error: {problem}",
                            "fix the YAML syntax (indentation, quotes, brackets, one value per key)")
    return FixtureError(Location(path), f"YAML error: {exc}", "fix the YAML syntax")


class _EventLimits:
    """Nesting depth and alias-expanded node count, kept up to date event by event."""

    def __init__(self, path: Path):
        self.path = path
        self.depth = self.nodes = 0
        self.sizes: dict[str, int] = {}  # anchor -> nodes of the anchored node, its aliases expanded
        self.open: list[tuple[str | None, int]] = []  # collections begun: (anchor, nodes before)

    def account(self, event) -> None:
        if isinstance(event, ScalarEvent):
            self.nodes += 1
            if event.anchor:
                self.sizes[event.anchor] = 1
        elif isinstance(event, CollectionStartEvent):
            self.nodes += 1
            self.depth += 1
            if self.depth > MAX_NESTING:
                raise FixtureError(self._where(event), f"mappings and lists nested more than {MAX_NESTING} deep",
                                   "flatten the structure (docs/fixture-format.md, limits)")
            self.open.append((event.anchor, self.nodes - 1))
        elif isinstance(event, CollectionEndEvent):
            self.depth -= 1
            anchor, before = self.open.pop()
            if anchor:
                self.sizes[anchor] = self.nodes - before
        elif isinstance(event, AliasEvent):
            self.nodes += self.sizes.get(event.anchor, 1)
        if self.nodes > MAX_NODES:
            raise FixtureError(self._where(event), f"more than {MAX_NODES:,} YAML nodes"
                               + (" with aliases expanded" if self.sizes else ""),
                               "give a smaller file; aliases (*name) count once per use "
                               "(docs/fixture-format.md, limits)")

    def _where(self, event) -> Location:
        mark = event.start_mark
        return Location(self.path, mark.line + 1, mark.column + 1)


def _refuse_tag(event, limits: _EventLimits) -> None:
    """No file here uses explicit YAML tags (`!!set`, `!!binary`, `!foo`); refused where they stand, since
    ruamel constructs some on the wrong kind of node with an AttributeError (`!!set` on a scalar)."""
    tag = getattr(event, "tag", None)
    if tag is not None:
        shown = "!!" + tag[len("tag:yaml.org,2002:"):] if tag.startswith("tag:yaml.org,2002:") else tag
        raise FixtureError(limits._where(event), f"YAML tag {shown!r} is not used in these files",
                           "remove it: values are plain scalars, lists and mappings (docs/fixture-format.md)")


def _bounded_parser(path: Path) -> type:
    """ruamel's round-trip parser, checking each event as the composer takes it: the check runs before
    the composer recurses into a collection, and the parser itself is iterative (one pass, no recursion)."""

    class BoundedParser(RoundTripParser):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.limits = _EventLimits(path)

        def get_event(self):
            event = super().get_event()
            self.limits.account(event)
            _refuse_tag(event, self.limits)
            return event

    return BoundedParser


def load_yaml(text: str, path: Path):
    """Compose YAML text (round trip: line numbers kept) within the limits; FixtureError on bad input."""
    yaml = YAML(typ="rt")
    yaml.preserve_quotes = True
    yaml.Parser = _bounded_parser(path)
    try:
        return yaml.load(text)
    except YAMLError as exc:
        raise _yaml_error(exc, text, path) from None


def read_yaml(path: Path, referenced_from: Location | None = None):
    """`read_text` and `load_yaml`: the loaded document of a file."""
    return load_yaml(read_text(path, referenced_from), path)


__all__ = ["read_text", "load_yaml", "read_yaml", "MAX_YAML_BYTES", "MAX_NESTING", "MAX_NODES"]
