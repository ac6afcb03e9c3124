"""Numeric reference values of a station: what an ideal INS senses at given table angles and rates.

`ReferenceModel` evaluates the derived closed forms (derive.py) vectorised over arrays of table
angles, with the site and azimuth fixed and the deviations chosen by the caller:

* measured values (the default): the compensated reference the calibrator should use;
* `deviations={}` or zeros: no compensation (the nominal fixture);
* true values (a truth file): what the simulator feeds the INS.

All outputs are in the INS frame: the fixture's body frame X, turned by the mounting rotation C_X^S
when the INS sits turned on the fixture (plan mountings). SI units throughout.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import sympy as sp

from .derive import StationDerivation

#: Outputs of the compiled functions, in order, with their shapes.
_OUTPUTS = (("f_B", (3,)), ("w_B", (3,)), ("rate_tilt", (3,)), ("rate_index", (3,)), ("C_N_X", (3, 3)))


def _lambdified(derivation: StationDerivation) -> Callable[..., list]:
    """numpy function of (tilt, index, A, lat, g, *deviations) returning the 21 output elements.

    This is the one place to swap in generated code: any callable with the same inputs and the same
    flat output order will do. Compiled once per derivation and kept on it (derivations are not
    hashable, so no lru_cache).
    """
    cached = derivation.__dict__.get("_reference_function")
    if cached is None:
        exprs = (list(derivation.f_B) + list(derivation.w_B) + list(derivation.rate_axes["tilt"])
                 + list(derivation.rate_axes["index"]) + list(derivation.C_N_X))
        cached = sp.lambdify(derivation.inputs, exprs, modules="numpy", cse=True)
        derivation.__dict__["_reference_function"] = cached
    return cached


def _deviation_values(derivation: StationDerivation, deviations: Mapping | None) -> list[float]:
    """Deviation values in input order: measured by default; a mapping (by name or symbol) overrides,
    and names it leaves out are zero ("no compensation" for `{}`)."""
    measured = {d.name: float(d.value) for d in derivation.station.fixture.deviations}
    if deviations is None:
        return [measured[s.name] for s in derivation.deviation_symbols]
    by_name = {(k.name if isinstance(k, sp.Symbol) else str(k)): float(v) for k, v in deviations.items()}
    unknown = sorted(set(by_name) - set(measured))
    if unknown:
        raise KeyError(f"fixture {derivation.station.fixture.name!r} has no deviation(s) {', '.join(unknown)}; "
                       f"its deviations: {', '.join(measured) or 'none'}")
    return [by_name.get(s.name, 0.0) for s in derivation.deviation_symbols]


class ReferenceModel:
    """Reference specific force, earth rate, table rate and attitude of a station, over arrays of angles."""

    def __init__(self, station_derivation: StationDerivation, deviations: Mapping | None = None,
                 azimuth: float | None = None, mounting_rotation: np.ndarray | None = None):
        self.derivation = station_derivation
        nominal = station_derivation.nominal_values()
        symbols = station_derivation.inputs
        self.azimuth = float(nominal[symbols[2]] if azimuth is None else azimuth)
        self.latitude = float(nominal[symbols[3]])
        self.gravity = float(nominal[symbols[4]])
        self.deviation_values = _deviation_values(station_derivation, deviations)
        self.deviations = {s.name: v for s, v in zip(station_derivation.deviation_symbols, self.deviation_values)}
        self.mounting_rotation = None if mounting_rotation is None else np.asarray(mounting_rotation, dtype=float)
        self._function = _lambdified(station_derivation)

    def _evaluate(self, tilt, index) -> dict[str, np.ndarray]:
        tilt = np.atleast_1d(np.asarray(tilt, dtype=float))
        index = np.atleast_1d(np.asarray(index, dtype=float))
        tilt, index = np.broadcast_arrays(tilt, index)
        n = tilt.shape[0]
        flat = self._function(tilt, index, self.azimuth, self.latitude, self.gravity, *self.deviation_values)
        # Elements that do not depend on the angles come back as scalars: broadcast them to n.
        columns = np.empty((n, len(flat)))
        for k, element in enumerate(flat):
            columns[:, k] = element
        out, start = {}, 0
        for name, shape in _OUTPUTS:
            size = int(np.prod(shape))
            out[name] = columns[:, start:start + size].reshape((n,) + shape)
            start += size
        if self.mounting_rotation is not None:
            R = self.mounting_rotation
            for name in ("f_B", "w_B", "rate_tilt", "rate_index"):
                out[name] = out[name] @ R.T
            out["C_N_X"] = R @ out["C_N_X"]
        return out

    def static(self, tilt, index) -> tuple[np.ndarray, np.ndarray]:
        """Specific force (n, 3) m/s^2 and earth rate (n, 3) rad/s in the INS frame at rest."""
        out = self._evaluate(tilt, index)
        return out["f_B"], out["w_B"]

    def rates(self, tilt, index, tilt_rate, index_rate) -> np.ndarray:
        """Angular velocity of the table (relative to the earth) in the INS frame, (n, 3) rad/s.

        The gyros sense this plus the earth rate of `static`; rates are rad/s, scalars or arrays.
        """
        out = self._evaluate(tilt, index)
        tilt_rate = np.reshape(np.asarray(tilt_rate, dtype=float), (-1, 1))
        index_rate = np.reshape(np.asarray(index_rate, dtype=float), (-1, 1))
        return tilt_rate * out["rate_tilt"] + index_rate * out["rate_index"]

    def motion(self, tilt, index, tilt_rate, index_rate) -> tuple[np.ndarray, np.ndarray]:
        """(f, w) with w the total angular rate, earth + table: what an ideal INS senses while turning."""
        out = self._evaluate(tilt, index)
        tilt_rate = np.reshape(np.asarray(tilt_rate, dtype=float), (-1, 1))
        index_rate = np.reshape(np.asarray(index_rate, dtype=float), (-1, 1))
        return out["f_B"], out["w_B"] + tilt_rate * out["rate_tilt"] + index_rate * out["rate_index"]

    def dcm(self, tilt, index) -> np.ndarray:
        """C_N^X (n, 3, 3): from NED to the INS frame."""
        return self._evaluate(tilt, index)["C_N_X"]


__all__ = ["ReferenceModel"]
