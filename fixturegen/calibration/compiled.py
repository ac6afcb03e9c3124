"""Compiled plans: what calibrating against a plan needs, kept between runs, so that `fixturegen
calibrate` reads neither YAML nor sympy and derives nothing when the plan and its station are unchanged.

Loading a plan parses its station's expressions with sympy, derives every mounting's closed forms and
compiles their numpy functions: about a second of CPU, the same for every recording made with the plan.
`load_plan_for_calibration(path)` keeps the result as one pickle in the cache folder (reference.cache_dir):

* the plan in floats (`plan.numeric_plan`: tests, sample rate, mountings with their deviations and
  rotations; of the station its name, sources, hash and earth-rate setting);
* its reference models with and without the measured deviations (segments.reference_models), each with
  the station's rendered numpy module or lambdify's source;
* the identifiability functions (PlanFunctions.from_plan), as lambdify's source.

The entry's name hashes the plan file's resolved path with fixturegen itself (version, templates and the
bytes of its own code), so an upgrade or an edited template never reuses an old entry. The entry lists
every file it was made from with its SHA-256 (the plan, the station's sources, mounting fixtures) and is
used only while every one of them still hashes the same. Anything else -- no entry, an unreadable or
foreign one, a changed file -- loads the plan as `load_plan` does (with its error messages) and writes a
new entry; a cache that cannot be written costs time, nothing else.

What needs the derivation itself (the joint estimate of deviations, with CasADi) uses `load_plan`.
"""

from __future__ import annotations

import hashlib
import pickle
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy

from .. import __version__, resources
from ..atomic import atomic_write
from ..hashing import file_hash
from .reference import ReferenceModel, cache_dir

#: Bumped when an entry's layout changes (the code hash covers that too; this names it).
FORMAT = 1


@dataclass
class CompiledPlan:
    """A plan's numeric artefacts: attached to the plan as `plan.__dict__["_compiled"]`, where
    segments.reference_models and PlanFunctions.from_plan find them."""

    reference_models: dict[str, dict[str, ReferenceModel]]  # "measured" | "zero" -> mounting -> model
    plan_functions: object  # observability.PlanFunctions
    #: (from, to) variant -> mounting -> the constant turn between their references, or None (segments.constant_turn)
    turns: dict


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 of what makes an entry besides the files: fixturegen's version, templates and own code, and
    the Python and numpy that made it (entries hold byte code and numpy arrays)."""
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(f"format {FORMAT}\nfixturegen {__version__}\ntemplates {resources.templates_hash()}\n"
                            f"python {sys.version}\nnumpy {numpy.__version__}\n".encode())
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def entry_path(plan_path: str | Path) -> Path:
    """Where the compiled plan of a plan file is kept: named by the plan's resolved path, then fixturegen."""
    place = hashlib.sha256(str(Path(plan_path).resolve()).encode()).hexdigest()
    return cache_dir() / "plans" / f"{Path(plan_path).stem}-{place[:16]}-{code_hash()[:16]}.pickle"


def _remove_stale(entry: Path) -> None:
    """Entries of the same plan file made by another fixturegen (an upgrade, an edited template): never
    used again, so that the cache holds one entry per plan file."""
    stem, place, _ = entry.stem.rsplit("-", 2)
    for other in entry.parent.glob(f"{stem}-{place}-*.pickle"):
        if other != entry:
            other.unlink(missing_ok=True)


def _dependencies(plan) -> list[Path]:
    """Every file the plan's compiled artefacts are made from: the plan, its station's sources, mountings' fixtures."""
    paths = [Path(plan.path), *plan.station.sources]
    for mounting in plan.mountings.values():
        paths += list(getattr(mounting.fixture, "sources", ()))
    return list(dict.fromkeys(Path(p).resolve() for p in paths))


def _fresh(entry) -> bool:
    try:
        return entry["code"] == code_hash() and all(file_hash(path) == digest for path, digest in entry["files"])
    except (OSError, KeyError, TypeError, ValueError):
        return False


def _read(path: Path):
    """The entry at `path` when it is fresh, else None (a missing, unreadable or stale entry alike)."""
    try:
        with open(path, "rb") as handle:
            entry = pickle.load(handle)  # noqa: S301  (fixturegen's own cache folder, checked below)
    except Exception:  # noqa: BLE001  any broken entry means: compile again
        return None
    return entry if isinstance(entry, dict) and _fresh(entry) else None


def compile_plan(plan) -> CompiledPlan:
    """The numeric artefacts of a loaded plan (load_plan), attached to it."""
    from .observability import PlanFunctions
    from .segments import reference_models, turns_between

    models = {kind: reference_models(plan, kind) for kind in ("measured", "zero")}
    turns = {pair: turns_between(plan, *pair) for pair in (("measured", "zero"), ("zero", "measured"))}
    compiled = CompiledPlan(models, PlanFunctions.from_plan(plan), turns)
    plan.__dict__["_compiled"] = compiled
    return compiled


def load_plan_for_calibration(path: str | Path):
    """The plan at `path` with its compiled artefacts: from the cache while it is fresh, else loaded
    (load_plan, FixtureError on bad input), compiled and cached. The plan from the cache is a plan in floats
    (plan.numeric_plan); both give the same calibration."""
    from ..model.plan import load_plan, numeric_plan

    where = entry_path(path)
    entry = _read(where)
    if entry is not None:
        plan = entry["plan"]
        plan.__dict__["_compiled"] = entry["compiled"]
        return plan
    plan = load_plan(path)
    compiled = compile_plan(plan)
    light = numeric_plan(plan)
    entry = {"code": code_hash(), "files": [(p, file_hash(p)) for p in _dependencies(plan)], "plan": light,
             "compiled": compiled}
    try:
        data = pickle.dumps(entry, protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write(where, lambda temporary: Path(temporary).write_bytes(data))
        _remove_stale(where)
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass  # no cache this time: the next run compiles again
    return plan


__all__ = ["CompiledPlan", "compile_plan", "load_plan_for_calibration", "entry_path", "code_hash"]
