"""The derived matrices, metrics and reference values of a fixture or station at given inputs
(`fixturegen eval`, and `fixturegen.evaluate` in the Python API)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import sympy as sp

from ..errors import FixtureError, Location
from ..model.symbols import G, LAT

#: Site values `eval --set` accepts besides the file's angles: name -> (unit kind, example).
SITE_SETTINGS = {"lat": ("angle", "lat=35.7deg"), "g": ("acceleration", "g=9.80665m/s^2"),
                 "height": ("length", "height=1200m")}


def parse_sets(items: list[str] | None, symbols: dict[str, sp.Symbol], site: bool = False) -> dict:
    """`--set NAME=VALUE` pairs, VALUE an angle with a unit (`index=30deg`, `alpha2=-0.268deg`), or for a
    station also a site value (`lat=35.7deg`, `g=9.79 m/s^2`, `height=1200m`). Keys: symbols, or the
    name `height`."""
    from ..model.documents import parse_quantity
    from ..model.expr import ACCELERATION_UNITS, LENGTH_UNITS, parse_angle

    values = {}
    valid = list(symbols) + (list(SITE_SETTINGS) if site else [])
    for item in items or []:
        name, sep, text = item.partition("=")
        where = Location("--set", 0, 0, name)
        if not sep:
            raise FixtureError(where, f"{item!r} is not NAME=VALUE", "e.g. --set index=30deg")
        if name not in valid:
            raise FixtureError(where, f"unknown name {name!r}", f"valid here: {', '.join(valid)}")
        if site and name in ("g", "height"):
            units = ACCELERATION_UNITS if name == "g" else LENGTH_UNITS
            kind, example = SITE_SETTINGS[name]
            value = parse_quantity(text, units, kind, example.partition("=")[2], where)
            if name == "g" and not 9.7 < value < 9.9:
                raise FixtureError(where, f"gravity {float(value)} m/s^2 is not a value on earth",
                                   "give local gravity in m/s^2, between 9.7 and 9.9")
            values[G if name == "g" else "height"] = value
        else:
            values[LAT if name == "lat" else symbols[name]] = parse_angle(text, {}, where)
    if LAT in values and not -sp.pi / 2 <= values[LAT] <= sp.pi / 2:
        raise FixtureError(Location("--set", 0, 0, "lat"), "latitude out of range", "between -90 deg and 90 deg")
    return values


def _site_values(station, values: dict) -> None:
    """Gravity after `--set lat=` / `height=` (`values`: what was set): the site's measured g stays,
    else WGS-84 normal gravity at the latitude and height in force (conventions.md)."""
    from .. import earth

    height = values.pop("height", None)
    if G in values or station.site.g_measured is not None:
        if height is not None and G not in values:
            raise FixtureError(Location("--set", 0, 0, "height"), "the site gives a measured g, which height "
                               "does not change", "set g instead, e.g. --set g=9.79 m/s^2")
        return
    if height is not None or LAT in values:
        latitude = float(values.get(LAT, station.site.latitude))
        values[G] = sp.Float(earth.normal_gravity(latitude, float(height if height is not None
                                                                  else station.site.height)), 17)


def _floats(matrix) -> list:
    return np.asarray(matrix, dtype=float).tolist()


def evaluate(document, inputs: Mapping[str, object] | None = None, derivation=None, sets: list[str] | None = None,
             label: str | None = None) -> dict:
    """Matrices (C_T_B, C_T_X, C_B_X; for a station C_N_X), the correction's metrics and, for a station,
    f_B, w_B and g, at the document's measured values with `inputs` overriding them.

    `inputs` maps names (`tilt`, `index`, deviations) to radians (numbers) or angle texts with a unit
    (`"30 deg"`); `sets` are `NAME=VALUE` texts as `fixturegen eval --set` takes them."""
    from .chain import chain_value
    from .derive import OMEGA, derive
    from .metrics import matrix_metrics

    derivation = derivation or derive(document)
    station = document if document.kind == "station" else None
    fixture = station.fixture if station else document
    if station:
        symbols, values, required = station.symbols(), derivation.nominal_values(), ["tilt", "index"]
    elif document.kind == "turntable":  # C_N_T alone: the azimuth is the station's, so it is given too
        symbols, values, required = document.symbols(), document.measured(), ["tilt", "A"]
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
    given = parse_sets(texts, symbols, site=station is not None)
    if station:
        _site_values(station, given)
    values.update(given)
    missing = [name for name in required if symbols[name] not in values]
    if missing:
        raise FixtureError(Location("--set"), f"test variable(s) {', '.join(missing)} not set",
                           "give them with units, e.g. " + " ".join(f"--set {m}=0deg" for m in missing))
    fd = derivation.fixture if station else derivation
    out = {"file": str(label if label is not None else document.path),
           "inputs_rad": {s.name: float(v) for s, v in values.items() if isinstance(s, sp.Symbol)}}
    if document.kind == "turntable":
        out["C_N_T"] = _floats(chain_value(derivation.simple["C_N_T"], values))
        return out
    # Factor by factor (chain.chain_value): substituting into a long closed form walks ~3^n nodes.
    for name in ("C_T_B", "C_T_X", "C_B_X"):
        out[name] = _floats(chain_value(fd.simple[name], values))
    out["metrics"] = matrix_metrics(out["C_B_X"])
    if station:
        c_n_x = chain_value(derivation.simple["C_N_X"], values)
        latitude, g = float(values[LAT]), float(values[G])
        out["C_N_X"] = _floats(c_n_x)
        out["f_B"] = (-g * c_n_x[:, 2]).tolist()
        out["w_B"] = (float(OMEGA) * (np.cos(latitude) * c_n_x[:, 0] - np.sin(latitude) * c_n_x[:, 2])).tolist()
        out["g"] = g
    return out


def evaluate_file(path: str | Path, sets: list[str]) -> dict:
    """`fixturegen eval PATH --set NAME=VALUE ...`."""
    from ..model.documents import load

    return evaluate(load(path), sets=sets, label=str(path))
