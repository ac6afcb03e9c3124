"""Generated calibrators: per station and plan, a numpy module and embedded C that accumulate the
estimator's per-test sufficient statistics sample by sample and solve the normal equations by
Cholesky, reproducing `fixturegen calibrate` (fixturegen/calibrate.py) without sympy or fixturegen.

Files, below `<out>/<station>/`:

    calibrator/<plan>/<plan>_calibrator.py   numpy only; embeds the station's numpy reference functions
    calibrator/<plan>/<plan>_calibrator.h    C99, caller-owned state; includes ../../c/<station>.h
    calibrator/<plan>/<plan>_calibrator.c    (link with ../../c/<station>.c and -lm)
    calibrator/<plan>/<plan>_calibrator.cmake, .mk   build fragments (include the station's)

Everything the plan fixes is embedded as literals (test table, sample period, site, azimuth,
measured deviations); the model (full or lower-triangular K, K2, G) is chosen when solving.
Plans whose tests use mountings other than the station's own are not supported (skipped, with a
reason): their references need other fixtures or mounting rotations.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import FixtureError, Location
from ..hashing import file_hash
from ..model.plan import DEFAULT_MOUNTING, Plan, load_plan
from ..quadrature import GL_NODES, GL_WEIGHTS
from .backends.c import provenance
from .backends.python import CHUNK, PythonBackend

FOLDER = "calibrator"
_AXIS_CODES = {None: 0, "tilt": 1, "index": 2}


def literal(value: float) -> str:
    """A double literal that parses back to exactly `value` (shortest round trip, always with a
    decimal point or an exponent so that C reads it as a double)."""
    text = repr(float(value))
    if not math.isfinite(float(value)):
        raise ValueError(f"cannot print {value!r} as a literal")
    return text if any(c in text for c in ".eE") else text + ".0"


def find_plans(root: str | Path) -> list[Path]:
    """Every plan file below `root`, sorted by path (deterministic)."""
    from ..workspace import documents_below

    return documents_below(Path(root), ("plan",))


def plans_of(station, root: str | Path, skipped: list | None = None) -> list[Plan]:
    """The plans below `root` that name `station` (the same station file), sorted by plan name.

    With a `skipped` list, a plan that does not load is appended to it as its FixtureError instead of
    raising: a broken plan of another station must not stop work on this one."""
    target = Path(station.path).resolve()
    plans = []
    for path in find_plans(root):
        try:
            plan = load_plan(path)
        except FixtureError as error:
            if skipped is None:
                raise
            skipped.append(error)
            continue
        if Path(plan.station.path).resolve() == target:
            plans.append(plan)
    names = [p.name for p in plans]
    for name in names:
        if names.count(name) > 1:
            raise FixtureError(Location(str(root)), f"two plans of station {station.name!r} are named {name!r}",
                               "give every plan its own name: it names the generated calibrator")
    return sorted(plans, key=lambda p: p.name)


def unsupported(plan: Plan) -> str | None:
    """Why a plan gets no generated calibrator, or None."""
    others = sorted({t.mounting for t in plan.tests if (t.mounting or DEFAULT_MOUNTING) != DEFAULT_MOUNTING})
    if others:
        return (f"plan {plan.name!r} uses mounting(s) {', '.join(others)}: generated calibrators cover the "
                "station's own mounting only")
    # What the estimator (calibrate.py) has and the generated calibrators do not (yet):
    turns = [str(t.id) for t in plan.tests if t.type == "turn"]
    if turns:
        return (f"plan {plan.name!r} has turn tests ({', '.join(turns)}): generated calibrators cover static and "
                "rate tests")
    partial = [str(t.id) for t in plan.tests if tuple(t.use) != ("accelerometer", "gyroscope")]
    if partial:
        return (f"plan {plan.name!r} has tests for one triad only (use: {', '.join(partial)}): not in generated "
                "calibrators")
    if not plan.station.models_earth_rate:
        return f"plan {plan.name!r}: its station leaves out the earth rate, which generated calibrators always model"
    return None


def _plan_source(plan: Plan, station_sources: list[str]) -> str:
    """The plan's path relative to the common folder of the plan and the station's sources."""
    paths = [Path(p).resolve() for p in station_sources] + [Path(plan.path).resolve()]
    root = Path(os.path.commonpath([str(p.parent) for p in paths]))
    return Path(plan.path).resolve().relative_to(root).as_posix()


def plan_context(plan: Plan, context: dict) -> dict:
    """What the calibrator templates see: the station's context plus the plan's tables."""
    name = plan.name
    if not name.isidentifier() or not name.isascii():
        raise FixtureError(Location(plan.path), f"plan name {name!r} is not a C identifier",
                           "use letters, digits and underscores, starting with a letter")
    derivation = context["derivation"]
    nominal = derivation.nominal_values()
    symbols = derivation.inputs
    measured = {d.name: float(d.value) for d in derivation.station.deviations}
    tests = []
    for test in plan.tests:
        limit = plan.n_samples(test) if test.type == "rate" and test.turns else 0
        tests.append({"id": int(test.id), "type": test.type, "axis": test.axis, "axis_code": _AXIS_CODES[test.axis],
                      "tilt": literal(test.tilt), "index": literal(test.index),
                      "rate": literal(test.rate_rad_s or 0.0), "limit": limit, "description": test.description,
                      "samples": plan.n_samples(test)})
    station_sources = [str(Path(p)) for p in derivation.station.sources]
    python = PythonBackend()
    by_name = {f["spec"].name: f for f in context["functions"]}
    embedded = []
    for function_name in ("reference", "rate_axes"):
        f = by_name[function_name]
        embedded.append({"name": function_name, "spec": f["spec"], "model": f["model"],
                         "parameters": python.parameters(f["spec"]), "body": python.body(f["model"])})
    prefix = f"{name}_calibrator"
    plan_hash = file_hash(plan.path)
    return {
        **{k: v for k, v in context.items() if k != "derivation"},
        "plan": name, "plan_description": " ".join(plan.description.split()), "prefix": prefix,
        "PREFIX": prefix.upper(), "plan_source": _plan_source(plan, station_sources),
        "plan_hash": plan_hash, "tests": tests, "n_tests": len(tests),
        "sample_rate": literal(plan.sample_rate_hz), "sample_period": literal(plan.dt),
        "azimuth": literal(float(nominal[symbols[2]])), "latitude": literal(float(nominal[symbols[3]])),
        "gravity": literal(float(nominal[symbols[4]])),
        "measured_deviations": [literal(measured[d]) for d in context["deviations"]],
        "n_deviations": len(context["deviations"]), "deviation_storage": max(1, len(context["deviations"])),
        "gl_back": [literal(1.0 - x) for x in GL_NODES], "gl_weights": [literal(w) for w in GL_WEIGHTS],
        "embedded": embedded, "chunk": CHUNK,
        "provenance": provenance(prefix, context["info"], ("PLAN_SHA256", "plan_sha256", plan_hash,
                                                           "SHA-256 over the plan's bytes")),
    }


def calibrator_files(plan: Plan, context: dict, render) -> dict[str, str]:
    """The generated calibrator of one plan: path relative to `<out>/<station>/` -> text."""
    ctx = plan_context(plan, context)
    folder = f"{FOLDER}/{plan.name}"
    return {
        f"{folder}/{plan.name}_calibrator.py": render("calibrator/calibrator.py.j2", ctx),
        f"{folder}/{plan.name}_calibrator.h": render("calibrator/calibrator.h.j2", ctx,
                                                     guard=f"FIXTUREGEN_{plan.name.upper()}_CALIBRATOR_H"),
        f"{folder}/{plan.name}_calibrator.c": render("calibrator/calibrator.c.j2", ctx),
        f"{folder}/{plan.name}_calibrator.cmake": render("calibrator/fragment.cmake.j2", ctx),
        f"{folder}/{plan.name}_calibrator.mk": render("calibrator/fragment.mk.j2", ctx),
    }
