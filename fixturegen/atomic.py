"""Atomic file writes: a reader sees the old file or the whole new one, never a half-written one.

Used for recordings, truth.json (simulate) and plots (metrics). generated/ and the paper's output
folder are whole folders, swapped by their own writers (codegen.write_station, paper.write).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Mapping


def atomic_write(path: str | Path, write) -> None:
    """Call `write(temporary_path)`, then rename onto `path`: readers never see a half-written file."""
    atomic_write_all({Path(path): write})


def atomic_write_all(writers: Mapping[Path, object]) -> None:
    """Write several files as one: each `write(temporary_path)` runs first, and only when all have
    succeeded are the temporaries renamed onto their paths. On any error no file is touched."""
    temporaries: dict[Path, Path] = {}
    try:
        for path, write in writers.items():
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            os.close(handle)
            temporaries[path] = Path(temporary)
            write(Path(temporary))
        umask = os.umask(0)
        os.umask(umask)
        for path, temporary in temporaries.items():
            os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; give the file a normal mode
            os.replace(temporary, path)
    except BaseException:
        for temporary in temporaries.values():
            temporary.unlink(missing_ok=True)
        raise
