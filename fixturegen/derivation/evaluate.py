"""The derived matrices, metrics and reference values of a fixture or station at given inputs
(`fixturegen eval`, and `fixturegen.evaluate` in the Python API)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import sympy as sp

from ..errors import FixtureError, Location
from ..model.symbols import G


def parse_sets(items: list[str] | None, symbols: dict[str, sp.Symbol]) -> dict[sp.Symbol, sp.Expr]:
    """`--set NAME=VALUE` pairs, VALUE an angle with a unit (`index=30deg`, `alpha2=-0.268deg`)."""
    from ..model.expr import parse_angle

    values = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        where = Location("--set", 0, 0, name)
        if not sep:
            raise FixtureError(where, f"{item!r} is not NAME=VALUE", "e.g. --set index=30deg")
        if name not in symbols:
            raise FixtureError(where, f"unknown name {name!r}", f"valid here: {', '.join(symbols)}")
        values[symbols[name]] = parse_angle(text, {}, where)
    return values


def _floats(matrix: sp.Matrix) -> list:
    return np.array(matrix.evalf(20), dtype=float).tolist()


def evaluate(document, inputs: Mapping[str, object] | None = None, derivation=None, sets: list[str] | None = None,
             label: str | None = None) -> dict:
    """Matrices (C_T_B, C_T_X, C_B_X; for a station C_N_X), the correction's metrics and, for a station,
    f_B, w_B and g, at the document's measured values with `inputs` overriding them.

    `inputs` maps names (`tilt`, `index`, deviations) to radians (numbers) or angle texts with a unit
    (`"30 deg"`); `sets` are `NAME=VALUE` texts as `fixturegen eval --set` takes them."""
    from .derive import derive
    from .metrics import matrix_metrics

    derivation = derivation or derive(document)
    station = document if document.kind == "station" else None
    fixture = station.fixture if station else document
    if station:
        symbols, values, required = station.symbols(), derivation.nominal_values(), ["tilt", "index"]
    else:
        symbols, values, required = fixture.symbols(), fixture.measured(), ["index"]
    texts = list(sets or [])
    for name, value in (inputs or {}).items():
        if isinstance(value, str):
            texts.append(f"{name}={value}")
        elif name not in symbols:
            raise FixtureError(Location("inputs", 0, 0, name), f"unknown name {name!r}",
                               f"valid here: {', '.join(symbols)}")
        else:
            values[symbols[name]] = sp.Float(float(value), 20)
    values.update(parse_sets(texts, symbols))
    missing = [name for name in required if symbols[name] not in values]
    if missing:
        raise FixtureError(Location("--set"), f"test variable(s) {', '.join(missing)} not set",
                           "give them with units, e.g. " + " ".join(f"--set {m}=0deg" for m in missing))
    fd = derivation.fixture if station else derivation
    out = {"file": str(label if label is not None else document.path),
           "inputs_rad": {s.name: float(v) for s, v in values.items() if isinstance(s, sp.Symbol)}}
    for name in ("C_T_B", "C_T_X", "C_B_X"):
        out[name] = _floats(getattr(fd, name).subs(values))
    out["metrics"] = matrix_metrics(out["C_B_X"])
    if station:
        out["C_N_X"] = _floats(derivation.C_N_X.subs(values))
        out["f_B"] = [float(v) for v in derivation.f_B.subs(values).evalf(20)]
        out["w_B"] = [float(v) for v in derivation.w_B.subs(values).evalf(20)]
        out["g"] = float(values[G])
    return out


def evaluate_file(path: str | Path, sets: list[str]) -> dict:
    """`fixturegen eval PATH --set NAME=VALUE ...`."""
    from ..model.documents import load

    return evaluate(load(path), sets=sets, label=str(path))
