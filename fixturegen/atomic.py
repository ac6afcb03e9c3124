"""Atomic writes: a reader sees the old file (or folder) or the whole new one, never a half-written one.

Files: recordings, truth.json (simulate) and plots (metrics), by `atomic_write`/`atomic_write_all`.
Folders: the outputs of calibrate and paper, and each station folder of generate, by
`replace_folder`: filled in a private temporary folder beside the target, then swapped in by rename.
`folder_lock` serialises runs that write into the same folder (two `generate --out X` in parallel CI
jobs). Leftovers of an interrupted run are hidden (dot) folders, removed by the next run.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping

from .errors import FixtureError, Location

#: Prefix of the temporary folders of replace_folder: `.<target>.new.XXXX` and `.<target>.old.XXXX`.
NEW, OLD = "new", "old"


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
            path.parent.mkdir(parents=True, exist_ok=True)  # OSError, as callers with a cache expect
            if path.is_dir():
                raise FixtureError(Location(path), "this is a folder", "give the name of a file to write")
            handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            os.close(handle)
            temporaries[path] = Path(temporary)
            write(Path(temporary))
        umask = _umask()
        for path, temporary in temporaries.items():
            os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; give the file a normal mode
            os.replace(temporary, path)
    except BaseException:
        for temporary in temporaries.values():
            temporary.unlink(missing_ok=True)
        raise


def write_files_as_one(texts: Mapping[Path, str]) -> None:
    """Write new text files (path -> text, UTF-8) as one set into existing folders (atomic_write_all):
    the folders they need are made, and removed again when anything fails, so an error leaves nothing."""
    made: list[Path] = []
    try:
        for path in texts:
            missing = [p for p in reversed(Path(path).parents) if not p.exists()]
            for folder in missing:
                folder.mkdir()
                made.append(folder)
        atomic_write_all({Path(path): (lambda temporary, text=text: Path(temporary).write_text(text, encoding="utf-8"))
                          for path, text in texts.items()})
    except BaseException:
        for folder in reversed(made):
            shutil.rmtree(folder, ignore_errors=True)
        raise


def check_folder_name(folder: Path, option: str = "--out", valid: str | None = None) -> None:
    """An exit-2 error (not FileExistsError later) when `folder` or a parent of it is a file. `valid`: what
    to give instead (default: a folder for `option`)."""
    folder = Path(folder)
    for part in (folder, *folder.parents):
        if part.exists() and not part.is_dir():
            raise FixtureError(Location(option), f"{part} is a file, not a folder",
                               valid or f"give a folder for {option} (it is created if missing)")


def make_folder(folder: Path, option: str = "--out") -> None:
    """mkdir -p, after check_folder_name."""
    check_folder_name(folder, option)
    Path(folder).mkdir(parents=True, exist_ok=True)


def _temporary_name(target: Path, role: str) -> str:
    return f".{target.name}.{role}."


def _claim(folder: Path) -> int | None:
    """An exclusive flock on a temporary folder, held by the run that uses it: a descriptor, or None
    when another live process holds it. A folder nobody holds is a dead run's leftover."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(descriptor)
        return None
    return descriptor


def remove_leftovers(target: Path) -> None:
    """Remove the temporary folders that killed replace_folder runs left beside `target`; restore the
    old folder when a run died between its two renames (target gone, old folder still there). The
    folders of live runs are locked by them (`_claim`) and left alone."""
    parent = target.parent
    if not parent.is_dir():
        return
    for role in (OLD, NEW):
        for leftover in sorted(parent.glob(_temporary_name(target, role) + "*")):
            descriptor = _claim(leftover)
            if descriptor is None:
                continue
            try:
                saved = leftover / target.name
                if role == OLD and saved.is_dir() and not target.exists():
                    os.replace(saved, target)
                shutil.rmtree(leftover, ignore_errors=True)
            finally:
                os.close(descriptor)


def _private_folder(target: Path, role: str) -> tuple[Path, int]:
    """A new temporary folder beside `target`, locked by this run until the descriptor is closed."""
    folder = Path(tempfile.mkdtemp(prefix=_temporary_name(target, role), dir=target.parent))
    return folder, _claim(folder)


def refuse_foreign_files(target: str | Path, only: Iterable[str], option: str = "--out") -> None:
    """An exit-2 error when the folder `target` holds anything but the names in `only` (what a command
    writes there): replace_folder swaps the whole folder, and a user's own files must not go with it.
    Commands that compute for long call it first, so that the refusal comes at once."""
    target = Path(target)
    if not target.is_dir():
        return
    foreign = sorted(p.name for p in target.iterdir() if p.name not in set(only))
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise FixtureError(Location(option), f"{target} holds files this command did not write: {shown}",
                           f"give a new or empty folder for {option}, or the folder of an earlier run "
                           "(it is replaced as a whole)")


def replace_folder(target: str | Path, fill: Callable[[Path], object], only: Iterable[str] | None = None,
                   option: str = "--out") -> object:
    """Fill a new folder by `fill(folder)` and put it in the place of `target`, as one set.

    The new folder is a private temporary one beside `target` (unique name, on the same file system);
    when `fill` has succeeded, the old `target` is renamed into a private folder, the new one renamed
    into place and the old one removed. On any error nothing is left behind and `target` is as it was;
    a run killed outright leaves its folders to the next run, which removes them (remove_leftovers).
    `only`: the names `fill` writes; an existing `target` holding anything else is refused (a user's
    folder is not swapped away). Returns what `fill` returns."""
    target = Path(target)
    make_folder(target.parent if str(target.parent) else Path("."), option)
    if target.exists() and not target.is_dir():
        raise FixtureError(Location(option), f"{target} is a file, not a folder",
                           f"give a folder for {option} (it is created if missing)")
    remove_leftovers(target)
    if only is not None:
        refuse_foreign_files(target, only, option)
    new, new_lock = _private_folder(target, NEW)
    old = old_lock = None
    try:
        result = fill(new)
        os.chmod(new, 0o777 & ~_umask())  # mkdtemp makes 0700; give the folder a normal mode
        if target.exists():
            old, old_lock = _private_folder(target, OLD)
            os.replace(target, old / target.name)
        os.replace(new, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        if old is not None and (old / target.name).exists() and not target.exists():
            os.replace(old / target.name, target)
        shutil.rmtree(new, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise
    finally:
        for descriptor in (new_lock, old_lock):
            if descriptor is not None:
                os.close(descriptor)
    return result


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


@contextmanager
def folder_lock(folder: str | Path, shared: bool = False) -> Iterator[None]:
    """Hold an flock on `folder` itself (exclusive to write, shared to read), created if missing for an
    exclusive lock. The folder is the lock: no lock file is left in it (generated/ is committed)."""
    folder = Path(folder)
    if not shared:
        make_folder(folder)
    elif not folder.is_dir():
        yield
        return
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # closing releases the lock
