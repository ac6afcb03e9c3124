"""Numeric reference values of a station: what an ideal INS senses at given table angles and rates.

`ReferenceModel` evaluates the derived closed forms (derive.py) vectorised over arrays of table
angles, with the site and azimuth fixed and the deviations chosen by the caller:

* measured values (the default): the compensated reference the calibrator should use;
* `deviations={}` or zeros: no compensation (the nominal fixture);
* true values (a truth file): what the simulator feeds the INS.

All outputs are in the INS frame: the fixture's body frame X, turned by the mounting rotation C_X^S
when the INS sits turned on the fixture (plan mountings). SI units throughout.

The numbers come from the station's numpy functions as `fixturegen generate` would write them
(`python/<station>.py`), rendered in memory from the derivation (no sympy at evaluation time), never
read from a generated/ folder: generated/ is the artefact for firmware and review, which `check`
proves fresh. The rendered module is cached by its freshness hash (sources, templates, fixturegen
version) in the user cache folder (`FIXTUREGEN_CACHE_DIR` overrides it; platformdirs otherwise).
`functions="lambdify"` evaluates the derivation's expressions through sympy's lambdify instead (what
the tests compare against); a plan mounting on a fixture other than the station's own has no
generated code and always uses lambdify.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Mapping

import numpy as np

from ..atomic import atomic_write
from ..errors import FixtureError, Location
from .numpy_function import NumpyFunction, byte_code, marshalled

if TYPE_CHECKING:
    from ..derivation.derive import StationDerivation

#: Outputs of the lambdified function, in order, with their shapes.
_OUTPUTS = (("f_B", (3,)), ("w_B", (3,)), ("rate_tilt", (3,)), ("rate_index", (3,)), ("C_N_X", (3, 3)))
_MODULES: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """Where rendered numpy modules are kept between runs: FIXTUREGEN_CACHE_DIR, else the user cache folder."""
    explicit = os.environ.get("FIXTUREGEN_CACHE_DIR")
    if explicit:
        return Path(explicit)
    import platformdirs

    return Path(platformdirs.user_cache_dir("fixturegen", appauthor=False))


def _module_source(derivation: StationDerivation, key: str) -> tuple[str, str]:
    """(source text, file name for tracebacks) of the station's numpy module, from the cache or rendered."""
    cached = cache_dir() / "numpy" / f"{derivation.station.name}-{key[:20]}.py"
    try:
        return cached.read_text(encoding="utf-8"), str(cached)
    except OSError:
        pass
    from ..codegen import numpy_module_source

    source = numpy_module_source(derivation)
    try:  # a cache that cannot be written costs time, nothing else
        atomic_write(cached, lambda temporary: Path(temporary).write_text(source, encoding="utf-8"))
    except OSError:
        return source, f"<fixturegen numpy functions of {derivation.station.name}>"
    return source, str(cached)


def generated_module(derivation: StationDerivation) -> ModuleType:
    """The station's numpy module, as `fixturegen generate` writes it, compiled in memory.

    Rendered from the derivation on first use and cached by freshness hash (module docstring)."""
    from ..codegen import freshness_hash

    key = freshness_hash(derivation)
    if key not in _MODULES:
        source, filename = _module_source(derivation, key)
        module = _compiled_module(key, source, filename, derivation.station.name)
        names = tuple(s.name for s in derivation.deviation_symbols)
        if tuple(module.DEVIATIONS) != names:
            del _MODULES[key]
            raise FixtureError(Location(filename), f"numpy functions with deviations {module.DEVIATIONS} differ "
                               f"from the station's {names}", f"remove the cache folder {cache_dir()}")
    return _MODULES[key]


def _compiled_module(key: str, source: str, filename: str, station: str,
                     code: tuple[str, bytes] | None = None) -> ModuleType:
    """The module of `source` (rendered numpy functions, keyed by freshness hash), compiled once per process
    (or loaded from `code`, numpy_function.byte_code). It keeps what a pickled ReferenceModel carries of it
    as `__fixturegen_source__`: (key, source, file name, station, byte code)."""
    if key not in _MODULES:
        module = ModuleType(f"fixturegen_numpy_{station}_{key[:12]}")
        module.__file__ = filename
        compiled = byte_code(source, filename, code)
        exec(compiled, module.__dict__)  # our own rendered code, keyed by hash
        module.__fixturegen_source__ = (key, source, filename, station, compiled)
        _MODULES[key] = module
    return _MODULES[key]


def _lambdified(derivation: StationDerivation) -> NumpyFunction:
    """numpy function of (tilt, index, A, lat, g, *deviations) returning the 21 output elements, by sympy's
    lambdify: the reference the generated functions are tested against, and what a mounting on a fixture
    other than the station's own uses (no code is generated for it). Compiled once per derivation and
    kept on it (derivations are not hashable, so no lru_cache).
    """
    cached = derivation.__dict__.get("_reference_function")
    if cached is None:
        exprs = (list(derivation.f_B) + list(derivation.w_B) + list(derivation.rate_axes["tilt"])
                 + list(derivation.rate_axes["index"]) + list(derivation.C_N_X))
        cached = NumpyFunction.lambdify(derivation.inputs, exprs)
        derivation.__dict__["_reference_function"] = cached
    return cached


def _own_fixture(derivation: StationDerivation) -> bool:
    """Whether the derivation's fixture is the station file's own (plan mountings may swap in another)."""
    fixture = derivation.station.fixture
    return Path(fixture.path).resolve() in {Path(p).resolve() for p in derivation.station.sources}


def _deviation_values(derivation: StationDerivation, deviations: Mapping | None) -> list[float]:
    """Deviation values in input order: measured by default; a mapping (by name or symbol) overrides,
    and names it leaves out are zero ("no compensation" for `{}`)."""
    measured = {d.name: float(d.value) for d in derivation.station.deviations}
    if deviations is None:
        return [measured[s.name] for s in derivation.deviation_symbols]
    by_name = {getattr(k, "name", None) or str(k): float(v) for k, v in deviations.items()}  # names or symbols
    unknown = sorted(set(by_name) - set(measured))
    if unknown:
        raise KeyError(f"fixture {derivation.station.fixture.name!r} has no deviation(s) {', '.join(unknown)}; "
                       f"its deviations: {', '.join(measured) or 'none'}")
    return [by_name.get(s.name, 0.0) for s in derivation.deviation_symbols]


class ReferenceModel:
    """Reference specific force, earth rate, table rate and attitude of a station, over arrays of angles."""

    def __init__(self, station_derivation: StationDerivation, deviations: Mapping | None = None,
                 azimuth: float | None = None, mounting_rotation: np.ndarray | None = None,
                 functions: str = "generated"):
        self.derivation = station_derivation
        nominal = station_derivation.nominal_values()
        symbols = station_derivation.inputs
        self.azimuth = float(nominal[symbols[2]] if azimuth is None else azimuth)
        self.latitude = float(nominal[symbols[3]])
        self.gravity = float(nominal[symbols[4]])
        self.deviation_values = _deviation_values(station_derivation, deviations)
        self.deviations = {s.name: v for s, v in zip(station_derivation.deviation_symbols, self.deviation_values)}
        self.mounting_rotation = None if mounting_rotation is None else np.asarray(mounting_rotation, dtype=float)
        if functions not in ("generated", "lambdify"):
            raise ValueError(f"functions must be 'generated' or 'lambdify', got {functions!r}")
        if functions == "generated" and not _own_fixture(station_derivation):
            functions = "lambdify"  # a mounting's other fixture: no generated code exists for it
        self.functions = functions
        self._module = generated_module(station_derivation) if functions == "generated" else None
        self._function = _lambdified(station_derivation) if functions == "lambdify" else None

    def __getstate__(self) -> dict:
        """Everything but the derivation (sympy) and the compiled module, which travels as its source: a
        ReferenceModel pickles and loads without sympy (calibration/compiled.py)."""
        state = {k: v for k, v in self.__dict__.items() if k not in ("derivation", "_module")}
        if self._module is not None:
            *text, code = self._module.__fixturegen_source__
            state["_module_source"] = (*text, marshalled(code))
        return state

    def __setstate__(self, state: dict) -> None:
        source = state.pop("_module_source", None)
        self.__dict__.update(state, derivation=None, _module=None)
        if source is not None:
            self._module = _compiled_module(*source)

    def _evaluate(self, tilt, index, parts=("reference", "rate_axes", "dcm")) -> dict[str, np.ndarray]:
        tilt = np.atleast_1d(np.asarray(tilt, dtype=float))
        index = np.atleast_1d(np.asarray(index, dtype=float))
        tilt, index = np.broadcast_arrays(tilt, index)
        n = tilt.shape[0]
        if n > 1 and tilt[0] == tilt[-1] and index[0] == index[-1] and (tilt == tilt[0]).all() and (index == index[0]).all():
            # A static test at commanded angles: one evaluation, repeated (the same numbers per element).
            one = self._evaluate(tilt[:1], index[:1], parts)
            return {name: np.repeat(value, n, axis=0) for name, value in one.items()}
        if self._module is not None:
            out = self._generated(tilt, index, parts)
        else:
            out = self._lambdify(tilt, index, n)
        if self.mounting_rotation is not None:
            R = self.mounting_rotation
            for name in ("f_B", "w_B", "rate_tilt", "rate_index"):
                if name in out:
                    out[name] = out[name] @ R.T
            if "C_N_X" in out:
                out["C_N_X"] = R @ out["C_N_X"]
        return out

    def _generated(self, tilt, index, parts) -> dict[str, np.ndarray]:
        module, out = self._module, {}
        # A fixture with no deviations (`deviations: []`) has functions without that argument.
        deviations = (np.asarray(self.deviation_values, dtype=float),) if module.DEVIATIONS else ()
        if "reference" in parts:
            out["f_B"], out["w_B"] = module.reference(tilt, index, self.azimuth, self.latitude, self.gravity, *deviations)
        if "rate_axes" in parts:
            out["rate_tilt"], out["rate_index"] = module.rate_axes(tilt, index, *deviations)
        if "dcm" in parts:
            out["C_N_X"] = module.dcm(tilt, index, self.azimuth, *deviations)
        return out

    def _lambdify(self, tilt, index, n) -> dict[str, np.ndarray]:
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
        return out

    def static(self, tilt, index) -> tuple[np.ndarray, np.ndarray]:
        """Specific force (n, 3) m/s^2 and earth rate (n, 3) rad/s in the INS frame at rest."""
        out = self._evaluate(tilt, index, ("reference",))
        return out["f_B"], out["w_B"]

    def rates(self, tilt, index, tilt_rate, index_rate) -> np.ndarray:
        """Angular velocity of the table (relative to the earth) in the INS frame, (n, 3) rad/s.

        The gyros sense this plus the earth rate of `static`; rates are rad/s, scalars or arrays.
        """
        out = self._evaluate(tilt, index, ("rate_axes",))
        tilt_rate = np.reshape(np.asarray(tilt_rate, dtype=float), (-1, 1))
        index_rate = np.reshape(np.asarray(index_rate, dtype=float), (-1, 1))
        return tilt_rate * out["rate_tilt"] + index_rate * out["rate_index"]

    def motion(self, tilt, index, tilt_rate, index_rate) -> tuple[np.ndarray, np.ndarray]:
        """(f, w) with w the total angular rate, earth + table: what an ideal INS senses while turning."""
        if np.ndim(tilt_rate) == 0 and np.ndim(index_rate) == 0 and tilt_rate == 0 and index_rate == 0:
            return self.static(tilt, index)  # at rest: no table-rate terms to evaluate
        out = self._evaluate(tilt, index, ("reference", "rate_axes"))
        tilt_rate = np.reshape(np.asarray(tilt_rate, dtype=float), (-1, 1))
        index_rate = np.reshape(np.asarray(index_rate, dtype=float), (-1, 1))
        return out["f_B"], out["w_B"] + tilt_rate * out["rate_tilt"] + index_rate * out["rate_index"]

    def dcm(self, tilt, index) -> np.ndarray:
        """C_N^X (n, 3, 3): from NED to the INS frame."""
        return self._evaluate(tilt, index, ("dcm",))["C_N_X"]


__all__ = ["ReferenceModel"]
