"""SHA-256 of files: the provenance hashes in calibration.json and generated headers, and the keys of
fixturegen's caches. Ground floor (hashlib only), so that any stage can hash without loading the model."""

from __future__ import annotations

import hashlib
from pathlib import Path


def source_hash(paths) -> str:
    """SHA-256 over the bytes of the given files, in order (names excluded: machine-independent).

    Read in 1 MiB chunks, so that hashing a large recording does not hold it in memory."""
    digest = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()


def file_hash(path: str | Path) -> str:
    """SHA-256 of one file's bytes (plan and recording hashes in calibration.json and the calibrators)."""
    return source_hash([path])


__all__ = ["source_hash", "file_hash"]
