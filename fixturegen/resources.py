"""Files that ship inside the package: Jinja2 templates, JSON Schemas and the example workspace.

In the repository they live where the project's layout puts them (top-level `templates/` and
`fixtures/`); the build maps them into the package as `fixturegen.templates` and
`fixturegen.examples` (pyproject.toml, `[tool.setuptools.package-dir]`), so an installed wheel and an
editable checkout read them the same way, through importlib.resources, never through the source tree.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.resources
from contextlib import ExitStack
from functools import lru_cache
from pathlib import Path

_FILES = ExitStack()
atexit.register(_FILES.close)

#: Where each kind of shipped file is: (package, folder inside it).
PLACES = {"templates": ("fixturegen.templates", ""), "examples": ("fixturegen.examples", ""),
          "schema": ("fixturegen.model", "schema")}


@lru_cache(maxsize=None)
def folder(kind: str) -> Path:
    """A real folder with the shipped files of `kind` ('templates', 'examples' or 'schema')."""
    package, inside = PLACES[kind]
    traversable = importlib.resources.files(package)
    if inside:
        traversable = traversable / inside
    return Path(_FILES.enter_context(importlib.resources.as_file(traversable)))


def templates_dir() -> Path:
    return folder("templates")


def examples_dir() -> Path:
    """The example workspace's fixtures folder (turntables/, fixtures/, stations/, plans/, truth/)."""
    return folder("examples")


def schema_dir() -> Path:
    return folder("schema")


def _files(root: Path, pattern: str) -> list[Path]:
    return sorted((p for p in root.rglob(pattern) if p.is_file() and "__pycache__" not in p.parts),
                  key=lambda p: p.relative_to(root).as_posix())


@lru_cache(maxsize=None)
def templates_hash() -> str:
    """SHA-256 over the templates' relative paths and bytes, in path order: part of every generated
    file's freshness, so that `check` notices a template that changed after generated/ was written."""
    digest = hashlib.sha256()
    root = templates_dir()
    for path in _files(root, "*.j2"):
        if path.relative_to(root).parts[0] == "workspace":  # what `init` writes, not generated code
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()
