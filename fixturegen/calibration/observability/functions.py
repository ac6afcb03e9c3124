"""The station and plan as functions of their parameters (deviations, azimuth, site): references
at table angles, their Jacobians, and the rotation helpers the observability argument uses."""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from ...attitude import vee
from ...model.plan import DEFAULT_MOUNTING
from ..numpy_function import NumpyFunction

if TYPE_CHECKING:
    from ...derivation.derive import StationDerivation

# --- reference functions ---------------------------------------------------------------------------


class _StationParameters:
    """The station parameter vector (deviations, then the azimuth A) of StationFunctions and
    PlanFunctions: both have `measured` and `parameter_names` in that order."""

    def parameters(self, deviations: dict[str, float] | np.ndarray | None = None, azimuth: float | None = None,
                   compensated: bool = True) -> np.ndarray:
        """A station parameter vector: the measured values, or zero deviations when uncompensated."""
        values = self.measured.copy()
        if not compensated:
            values[:-1] = 0.0
        if deviations is not None:
            if isinstance(deviations, dict):
                for name, value in deviations.items():
                    values[self.parameter_names.index(name)] = value
            else:
                values[:-1] = deviations
        if azimuth is not None:
            values[-1] = azimuth
        return values


class StationFunctions(_StationParameters):
    """References f (m/s^2) and w (rad/s) in X as functions of the table state and the station parameters.

    Station parameters, in order: the fixture's deviations, then the table azimuth `A` (rad). Latitude
    and gravity are fixed at the station's values. w includes the table rates:
    `w = w_B + tilt_rate * rate_axes['tilt'] + index_rate * rate_axes['index']`, without the earth rate
    `w_B` where the station's calibration references leave it out (`models_earth_rate`, as segments.py does).
    """

    def __init__(self, derivation: StationDerivation):
        import sympy as sp

        from ...model.symbols import AZIMUTH, G, INDEX, INDEX_RATE, LAT, TILT, TILT_RATE

        self.derivation = derivation
        nominal = derivation.nominal_values()
        self.parameter_symbols = [*derivation.deviation_symbols, AZIMUTH]
        self.parameter_names = [s.name for s in self.parameter_symbols]
        self.measured = np.array([float(nominal[s]) for s in self.parameter_symbols])
        station = derivation.station
        self.prior_sigma = np.array([float(d.sigma) for d in station.deviations] + [float(station.azimuth_sigma)])
        fixed = {LAT: float(nominal[LAT]), G: float(nominal[G])}
        self.earth_rate_omission = station.earth_rate_omission  # why the references leave it out, or None
        #: The first deviations are the table's (turntable, then station file), the same in every mounting.
        self.table_deviation_count = len(station.turntable.deviations) + len(station.own_deviations)
        self.models_earth_rate = self.earth_rate_omission is None
        angular = TILT_RATE * derivation.rate_axes["tilt"] + INDEX_RATE * derivation.rate_axes["index"]
        if self.models_earth_rate:
            angular = derivation.w_B + angular
        self._expressions = [e.subs(fixed) for e in [*derivation.f_B, *angular]]
        self._arguments = [TILT, INDEX, TILT_RATE, INDEX_RATE, *self.parameter_symbols]
        self._numpy = NumpyFunction.lambdify(self._arguments, self._expressions)
        derivatives = [sp.diff(e, s) for e in self._expressions for s in self.parameter_symbols]
        self._numpy_jacobian = NumpyFunction.lambdify(self._arguments, derivatives)
        self._casadi = None

    def __getstate__(self) -> dict:
        """The numbers and the numpy functions (as source), without the derivation and its sympy
        expressions: what identifiability needs, for a compiled plan (calibration/compiled.py). The joint
        estimate's CasADi functions need the derivation."""
        self.correction_function()  # made while the derivation is at hand
        dropped = ("derivation", "parameter_symbols", "_expressions", "_arguments", "_casadi")
        return {k: v for k, v in self.__dict__.items() if k not in dropped}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, derivation=None, _casadi=None)

    @property
    def deviation_count(self) -> int:
        return len(self.parameter_names) - 1

    def references(self, tilt, index, tilt_rate, index_rate, parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f, w), each (n, 3), at table angles/rates (arrays broadcast together) and parameters (q,)."""
        tilt, index, tilt_rate, index_rate = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                                                   (tilt, index, tilt_rate, index_rate)))
        out = self._numpy(tilt, index, tilt_rate, index_rate, *parameters)
        stacked = np.stack([np.broadcast_to(np.asarray(o, float), tilt.shape) for o in out], axis=-1)
        return stacked[..., :3], stacked[..., 3:]

    def reference_jacobian(self, tilt, index, tilt_rate, index_rate, parameters) -> tuple[np.ndarray, np.ndarray]:
        """d f / d p and d w / d p, each (n, 3, q)."""
        tilt, index, tilt_rate, index_rate = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                                                   (tilt, index, tilt_rate, index_rate)))
        out = self._numpy_jacobian(tilt, index, tilt_rate, index_rate, *parameters)
        q = len(self.parameter_names)
        stacked = np.stack([np.broadcast_to(np.asarray(o, float), tilt.shape) for o in out], axis=-1)
        stacked = stacked.reshape(tilt.shape + (6, q))
        return stacked[..., :3, :], stacked[..., 3:, :]

    def correction_function(self):
        """numpy function deviations (d,) -> C_B^X (3x3) when the fixture's correction is independent of the
        table angles (a constant body rotation, as for both shipped fixtures); None otherwise."""
        if "_correction" not in self.__dict__:
            matrix = self.derivation.fixture.C_B_X
            symbols = self.parameter_symbols[:-1]
            self._correction = None if matrix.free_symbols - set(symbols) else \
                NumpyFunction.lambdify([symbols], matrix, cse=False)
        if self._correction is None:
            return None
        return lambda values: np.array(self._correction(list(values)), dtype=float)

    def casadi_function(self):
        """CasADi Function (tilt, index, tilt_rate, index_rate, p[q]) -> (f[3], w[3]), from the same
        sympy expressions through `lambdify` with CasADi's sin/cos/sqrt."""
        if self._casadi is None:
            if self.derivation is None:
                raise RuntimeError("CasADi references need the station's derivation; these StationFunctions "
                                   "come from a compiled plan: load the plan with load_plan for a joint estimate")
            import casadi as ca
            import sympy as sp

            symbols = [ca.SX.sym(name) for name in ("tilt", "index", "tilt_rate", "index_rate")]
            p = ca.SX.sym("p", len(self.parameter_symbols))
            function = sp.lambdify(self._arguments, self._expressions,
                                   modules=[{"sin": ca.sin, "cos": ca.cos, "sqrt": ca.sqrt, "tan": ca.tan}, "math"])
            out = function(*symbols, *[p[k] for k in range(p.shape[0])])
            out = [ca.SX(o) for o in out]
            self._casadi = ca.Function("references", [*symbols, p],
                                       [ca.vertcat(*out[:3]), ca.vertcat(*out[3:])],
                                       ["tilt", "index", "tilt_rate", "index_rate", "p"], ["f", "w"])
        return self._casadi


class PlanFunctions(_StationParameters):
    """References of every mounting of a plan, in that mounting's sensor frame S, as functions of one
    station parameter vector shared by all mountings.

    A mounting sees its fixture's derivation (StationFunctions) at its own slice of the parameters, turned
    by its `C_X^S`: `f_S = C_X^S f_X(p_m)`. Mountings on the station's fixture that declare no deviations of
    their own share the default mounting's deviations (the INS turned on the same fixture); a mounting on
    another fixture, or one that declares deviations (a refitted fixture), has its own fixture deviations,
    named `<mounting>.<deviation>`. The table's deviations (turntable and station files) are one set, shared
    by every mounting: it is one table, except one a mounting declares anew (the plan says it differs there).
    The table azimuth `A` is one parameter, last. The sensor coefficients are shared by every mounting (one INS).
    """

    def __init__(self, mountings: dict[str, tuple[StationFunctions, np.ndarray, str]],
                 measured: dict[str, dict[str, float]] | None = None,
                 descriptions: dict[str, str] | None = None, declared: dict[str, Sequence[str]] | None = None):
        """`mountings`: name -> (StationFunctions of its fixture, C_X^S (3x3), parameter group); mountings
        of one group share their deviation parameters (the group named like its first mounting; the
        default mounting's deviations keep their bare names). `measured`: group -> declared deviations (rad),
        default: the StationFunctions' measured values. `declared`: group -> the deviations its mountings
        declare (plan `deviations:`), which a table deviation needs to be the group's own."""
        if not mountings:
            raise ValueError("PlanFunctions needs at least one mounting")
        self.mountings = {name: functions for name, (functions, _, _) in mountings.items()}
        self.rotations = {name: np.asarray(rotation, float) for name, (_, rotation, _) in mountings.items()}
        self.groups = {name: group for name, (_, _, group) in mountings.items()}
        self.descriptions = dict(descriptions or {})
        names, values, sigmas, self._index, group_columns = [], [], [], {}, {}
        for name, (functions, _, group) in mountings.items():
            if group not in group_columns:
                given = (measured or {}).get(group, {})
                table = getattr(functions, "table_deviation_count", 0)
                anew = set((declared or {}).get(group, ()))
                columns = []
                for k, deviation in enumerate(functions.parameter_names[:-1]):
                    shared = group == DEFAULT_MOUNTING or (k < table and deviation not in anew)
                    key = deviation if shared else f"{group}.{deviation}"
                    if key not in names:  # a table deviation: made by the first group, shared by the others
                        names.append(key)
                        values.append(float(given.get(deviation, functions.measured[k])))
                        sigmas.append(float(functions.prior_sigma[k]))
                    columns.append(names.index(key))
                group_columns[group] = columns
            self._index[name] = np.array([*group_columns[group], -1])
        first = next(iter(mountings.values()))[0]
        names.append(first.parameter_names[-1])
        values.append(float(first.measured[-1]))
        sigmas.append(float(first.prior_sigma[-1]))
        q = len(names)
        for name in self._index:
            self._index[name][-1] = q - 1
        self.parameter_names = names
        self.measured = np.array(values)
        self.prior_sigma = np.array(sigmas)
        self._casadi: dict[str, object] = {}

    @classmethod
    def from_plan(cls, plan, mountings: Sequence[str] | None = None) -> "PlanFunctions":
        """The mountings the plan's tests use (or the names given), with their derivations and turns; a
        compiled plan's own (calibration/compiled.py) when it has them."""
        from ...model.plan import DEFAULT_MOUNTING as default

        compiled = plan.__dict__.get("_compiled")
        if mountings is None and compiled is not None:
            return compiled.plan_functions
        from ...derivation.derive import derive_mounting

        if mountings is None:
            used = {t.mounting or default for t in plan.tests}
            mountings = [name for name in plan.mountings if name in used] or [default]
        cache: dict[int, StationFunctions] = {}
        entries, measured, descriptions, declared = {}, {}, {}, {}
        station_fixture = plan.station.fixture
        for name in mountings:
            mounting = plan.mounting(name)
            derivation = derive_mounting(plan, name)
            if id(derivation) not in cache:
                cache[id(derivation)] = StationFunctions(derivation)
            own = mounting.fixture is not station_fixture or bool(mounting.declared)
            group = name if own else DEFAULT_MOUNTING
            rotation = mounting.rotation if mounting.rotation_chain else np.eye(3)
            entries[name] = (cache[id(derivation)], rotation, group)
            measured.setdefault(group, dict(mounting.deviations))
            declared.setdefault(group, tuple(mounting.declared))
            descriptions[name] = mounting.description
        return cls(entries, measured, descriptions, declared)

    @classmethod
    def single(cls, functions: StationFunctions) -> "PlanFunctions":
        """One mounting, the default, INS as designed: the same references as `functions`."""
        return cls({DEFAULT_MOUNTING: (functions, np.eye(3), DEFAULT_MOUNTING)})

    @property
    def deviation_count(self) -> int:
        return len(self.parameter_names) - 1

    def local(self, parameters: np.ndarray, mounting: str = DEFAULT_MOUNTING) -> np.ndarray:
        """The parameter vector of a mounting's own StationFunctions (its deviations, then A)."""
        return np.asarray(parameters, float)[self._index[mounting]]

    def references(self, tilt, index, tilt_rate, index_rate, parameters: np.ndarray,
                   mounting: str = DEFAULT_MOUNTING) -> tuple[np.ndarray, np.ndarray]:
        """(f, w) in the mounting's sensor frame S, each (..., 3)."""
        f, w = self.mountings[mounting].references(tilt, index, tilt_rate, index_rate, self.local(parameters, mounting))
        R = self.rotations[mounting]
        return f @ R.T, w @ R.T

    def reference_jacobian(self, tilt, index, tilt_rate, index_rate, parameters,
                           mounting: str = DEFAULT_MOUNTING) -> tuple[np.ndarray, np.ndarray]:
        """d f / d p and d w / d p in S with respect to the whole parameter vector, each (..., 3, q)."""
        df, dw = self.mountings[mounting].reference_jacobian(tilt, index, tilt_rate, index_rate,
                                                             self.local(parameters, mounting))
        R = self.rotations[mounting]
        shape = df.shape[:-1] + (len(self.parameter_names),)
        out_f, out_w = np.zeros(shape), np.zeros(shape)
        out_f[..., self._index[mounting]] = np.einsum("ij,...jk->...ik", R, df)
        out_w[..., self._index[mounting]] = np.einsum("ij,...jk->...ik", R, dw)
        return out_f, out_w

    def casadi_function(self, mounting: str = DEFAULT_MOUNTING):
        """CasADi Function (tilt, index, tilt_rate, index_rate, p[q]) -> (f[3], w[3]) in S."""
        if mounting not in self._casadi:
            import casadi as ca

            inner = self.mountings[mounting].casadi_function()
            symbols = [ca.SX.sym(name) for name in ("tilt", "index", "tilt_rate", "index_rate")]
            p = ca.SX.sym("p", len(self.parameter_names))
            local = ca.vertcat(*[p[int(k)] for k in self._index[mounting]])
            f, w = inner(*symbols, local)
            R = ca.DM(self.rotations[mounting])
            self._casadi[mounting] = ca.Function(f"references_{mounting}", [*symbols, p],
                                                 [ca.mtimes(R, f), ca.mtimes(R, w)],
                                                 ["tilt", "index", "tilt_rate", "index_rate", "p"], ["f", "w"])
        return self._casadi[mounting]

    def rotation_jacobian(self, parameters: np.ndarray | None = None, mounting: str = DEFAULT_MOUNTING,
                          step: float = 1e-6) -> np.ndarray | None:
        """(3, q): the small rotation of the mounting's sensor frame, in S, per unit change of each station
        parameter -- `C(p + h e_k) C(p)^T = exp(-[h d_k x])` with C = C_X^S C_B^X -- when the fixture's
        correction C_B^X is a constant rotation (independent of the table angles); None otherwise. The
        azimuth column is zero (it turns the table, not the body frame on it)."""
        parameters = self.measured if parameters is None else np.asarray(parameters, float)
        functions = self.mountings[mounting]
        correction = functions.correction_function()
        if correction is None:
            return None
        local = self.local(parameters, mounting)[:-1]
        R = self.rotations[mounting]
        out = np.zeros((3, len(self.parameter_names)))
        for k, column in enumerate(self._index[mounting][:-1]):
            h = np.zeros_like(local)
            h[k] = step
            increment = (R @ correction(local + h)) @ (R @ correction(local - h)).T
            out[:, column] = rotation_vector(increment) / (2 * step)
        return out


def as_plan_functions(functions) -> PlanFunctions:
    """PlanFunctions as they are, StationFunctions as its single default mounting."""
    return functions if isinstance(functions, PlanFunctions) else PlanFunctions.single(functions)


def turn_axis(rotation: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis, angle in rad) of a rotation matrix: the eigenvector of eigenvalue 1 (robust at 180 deg),
    signed so that its largest component is positive."""
    values, vectors = np.linalg.eig(np.asarray(rotation, float))
    k = int(np.argmin(np.abs(values - 1.0)))
    axis = np.real(vectors[:, k])
    axis = axis / np.linalg.norm(axis)
    if axis[np.argmax(np.abs(axis))] < 0:
        axis = -axis
    angle = float(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0)))
    return axis, angle


# --- bins: per-test (static) or per-angle-slice (rate) means ---------------------------------------



def rotation_vector(C: np.ndarray) -> np.ndarray:
    """phi with C = exp(-[phi x]) for a passive rotation matrix C (the frame turned by phi): for small
    angles C ~ I - [phi x]. The angle comes from atan2, which keeps its digits for small rotations."""
    C = np.asarray(C, float)
    axis_sin = vee(C)  # = -sin(angle) u
    sin_angle = np.linalg.norm(axis_sin)
    angle = np.arctan2(sin_angle, (np.trace(C) - 1) / 2)
    factor = 1.0 if sin_angle == 0.0 else angle / sin_angle
    return -axis_sin * factor


