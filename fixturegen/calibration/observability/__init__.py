"""What a plan and an error model can observe of the fixture, and joint estimation of what they can.

The station parameters `p` are the fixture's deviations and the table azimuth `A`. The stacked residuals
of the calibration (per bin of samples, whitened by the noise) depend on the sensor coefficients
`theta` and on `p` through the references. Their Jacobian at the nominal point, with the coefficients
at zero (they are small, ~1e-3), is

    J = [ -H | -G ]     H: mean regressor per bin and axis,   G = d(reference)/dp per bin and axis

* A station parameter whose column of `G` lies in the span of `H` is *absorbed*: a change of it is
  explained exactly by a change of the coefficients, `delta_theta = X delta_p` with
  `X = (H^T W H)^-1 H^T W G`, and the residuals do not move. A constant rotation `phi` of the body
  frame (every deviation of a single-mounting fixture is one) changes the references by `-phi x f`,
  which a full 9-term K absorbs as `delta_K = -[phi x]` (docs/calibration.md).
* What is not absorbed is observable; its Cramer-Rao sigma follows from `(J^T W J)^-1`.

The same binned residuals, with CasADi references, drive the joint (Gauss-Newton) estimation of the
coefficients, the deviations and the azimuth, with the station file's measurements as priors.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Sequence

import numpy as np
import sympy as sp

from ...attitude import skew, vee
from ..estimator import (AXES, TRIADS, CalibrationModel, CalibrationResult, NoiseDensities, SegmentLike, regressors,
                        solve, accumulate)
from ...derivation.derive import StationDerivation, derive_mounting
from ...model.plan import DEFAULT_MOUNTING
from ...quadrature import GL_NODES, GL_WEIGHTS
from ...model.symbols import AZIMUTH, G, INDEX, INDEX_RATE, LAT, TILT, TILT_RATE
from ...units import ARCSEC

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
    `w = w_B + tilt_rate * rate_axes['tilt'] + index_rate * rate_axes['index']`.
    """

    def __init__(self, derivation: StationDerivation):
        self.derivation = derivation
        nominal = derivation.nominal_values()
        self.parameter_symbols = [*derivation.deviation_symbols, AZIMUTH]
        self.parameter_names = [s.name for s in self.parameter_symbols]
        self.measured = np.array([float(nominal[s]) for s in self.parameter_symbols])
        station = derivation.station
        self.prior_sigma = np.array([float(d.sigma) for d in station.deviations] + [float(station.azimuth_sigma)])
        fixed = {LAT: float(nominal[LAT]), G: float(nominal[G])}
        angular = (derivation.w_B + TILT_RATE * derivation.rate_axes["tilt"]
                   + INDEX_RATE * derivation.rate_axes["index"])
        self._expressions = [e.subs(fixed) for e in [*derivation.f_B, *angular]]
        self._arguments = [TILT, INDEX, TILT_RATE, INDEX_RATE, *self.parameter_symbols]
        self._numpy = sp.lambdify(self._arguments, self._expressions, modules="numpy", cse=True)
        derivatives = [sp.diff(e, s) for e in self._expressions for s in self.parameter_symbols]
        self._numpy_jacobian = sp.lambdify(self._arguments, derivatives, modules="numpy", cse=True)
        self._casadi = None

    @property
    def deviation_count(self) -> int:
        return len(self.parameter_symbols) - 1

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
        q = len(self.parameter_symbols)
        stacked = np.stack([np.broadcast_to(np.asarray(o, float), tilt.shape) for o in out], axis=-1)
        stacked = stacked.reshape(tilt.shape + (6, q))
        return stacked[..., :3, :], stacked[..., 3:, :]

    def correction_function(self):
        """numpy function deviations (d,) -> C_B^X (3x3) when the fixture's correction is independent of the
        table angles (a constant body rotation, as for both shipped fixtures); None otherwise."""
        if "_correction" not in self.__dict__:
            matrix = self.derivation.fixture.C_B_X
            symbols = self.parameter_symbols[:-1]
            if matrix.free_symbols - set(symbols):
                self._correction = None
            else:
                function = sp.lambdify([symbols], matrix, modules="numpy")
                self._correction = lambda values: np.array(function(list(values)), dtype=float)
        return self._correction

    def casadi_function(self):
        """CasADi Function (tilt, index, tilt_rate, index_rate, p[q]) -> (f[3], w[3]), from the same
        sympy expressions through `lambdify` with CasADi's sin/cos/sqrt."""
        if self._casadi is None:
            import casadi as ca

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
    another fixture, or one that declares deviations (a refitted fixture), has its own, named
    `<mounting>.<deviation>`. The table azimuth `A` is one parameter, last. The sensor coefficients are
    shared by every mounting (one INS).
    """

    def __init__(self, mountings: dict[str, tuple[StationFunctions, np.ndarray, str]],
                 measured: dict[str, dict[str, float]] | None = None,
                 descriptions: dict[str, str] | None = None):
        """`mountings`: name -> (StationFunctions of its fixture, C_X^S (3x3), parameter group); mountings
        of one group share their deviation parameters (the group named like its first mounting; the
        default mounting's deviations keep their bare names). `measured`: group -> declared deviations (rad),
        default: the StationFunctions' measured values."""
        if not mountings:
            raise ValueError("PlanFunctions needs at least one mounting")
        self.mountings = {name: functions for name, (functions, _, _) in mountings.items()}
        self.rotations = {name: np.asarray(rotation, float) for name, (_, rotation, _) in mountings.items()}
        self.groups = {name: group for name, (_, _, group) in mountings.items()}
        self.descriptions = dict(descriptions or {})
        names, values, sigmas, self._index, group_offset = [], [], [], {}, {}
        for name, (functions, _, group) in mountings.items():
            if group not in group_offset:
                group_offset[group] = len(names)
                deviations = functions.parameter_names[:-1]
                declared = (measured or {}).get(group, {})
                for k, deviation in enumerate(deviations):
                    names.append(deviation if group == DEFAULT_MOUNTING else f"{group}.{deviation}")
                    values.append(float(declared.get(deviation, functions.measured[k])))
                    sigmas.append(float(functions.prior_sigma[k]))
            count = functions.deviation_count
            self._index[name] = np.array([*range(group_offset[group], group_offset[group] + count), -1])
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
        """The mountings the plan's tests use (or the names given), with their derivations and turns."""
        from ...model.plan import DEFAULT_MOUNTING as default

        if mountings is None:
            used = {t.mounting or default for t in plan.tests}
            mountings = [name for name in plan.mountings if name in used] or [default]
        cache: dict[int, StationFunctions] = {}
        entries, measured, descriptions = {}, {}, {}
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
            descriptions[name] = mounting.description
        return cls(entries, measured, descriptions)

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

@dataclass
class Bins:
    """Consecutive samples grouped so that the mean of the model over a bin is computable from a few
    table states: static tests are one bin; rate tests are cut into slices of `bin_angle` of table
    motion, each averaged by 3-point Gauss-Legendre over its angle span (table angles are linear in time
    at a constant rate)."""

    test_id: np.ndarray  # (B,)
    count: np.ndarray  # (B,) samples per bin
    rate_hz: np.ndarray  # (B,) sample rate of the bin's test
    acc_mean: np.ndarray  # (B, 3) measured means (NaN when built from a plan only)
    gyr_mean: np.ndarray  # (B, 3)
    node_tilt: np.ndarray  # (B, m)
    node_index: np.ndarray  # (B, m)
    node_tilt_rate: np.ndarray  # (B, m)
    node_index_rate: np.ndarray  # (B, m)
    node_weight: np.ndarray  # (B, m), rows sum to 1
    mounting: np.ndarray | None = None  # (B,) mounting name of each bin's test; None: all 'default'
    #: (B, 2) whether the bin's test calibrates each triad (TRIADS order; plan `use:`); None: all do.
    use: np.ndarray | None = None
    type: np.ndarray | None = None  # (B,) the test type of each bin; None: unknown

    def __post_init__(self):
        if self.mounting is None:
            self.mounting = np.full(self.test_id.shape, DEFAULT_MOUNTING, dtype=object)
        self.mounting = np.asarray(self.mounting, dtype=object)
        if self.use is None:
            self.use = np.ones((self.test_id.shape[0], len(TRIADS)), bool)
        if self.type is None:
            self.type = np.full(self.test_id.shape, "", dtype=object)

    def triad_counts(self) -> str:
        """What each triad has: 'accelerometer 16 tests (16 static); gyroscope 22 tests (16 static, 6 rate)'."""
        parts = []
        for t, triad in enumerate(TRIADS):
            tests = dict.fromkeys(zip(self.mounting[self.use[:, t]], self.test_id[self.use[:, t]],
                                      self.type[self.use[:, t]]))
            kinds = [k for *_, k in tests]
            detail = ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds) if k)
            parts.append(f"{triad} {len(tests)} tests" + (f" ({detail})" if detail else ""))
        return "; ".join(parts)

    @property
    def duration(self) -> np.ndarray:
        return self.count / self.rate_hz

    def take(self, rows) -> "Bins":
        """The bins at `rows` (an index array or mask), in that order."""
        return Bins(*(getattr(self, f.name)[rows] for f in fields(self)))


def _segment_angles(segment: SegmentLike) -> tuple[np.ndarray, np.ndarray]:
    try:
        return np.asarray(segment.tilt, float), np.asarray(segment.index, float)
    except AttributeError:
        raise ValueError(f"test {segment.test_id}: joint estimation and identifiability need the table angles "
                         "per sample (segment attributes `tilt` and `index`, rad)") from None


def bins_from_segments(segments: Sequence[SegmentLike], bin_angle: float = np.radians(10.0)) -> Bins:
    rows, mountings, uses, types = [], [], [], []
    for segment in segments:
        tilt, index = _segment_angles(segment)
        start_count = len(rows)
        use = [triad in (getattr(segment, "use", None) or TRIADS) for triad in TRIADS]
        time = np.asarray(segment.time, float)
        acc, gyr = np.asarray(segment.acc, float), np.asarray(segment.gyr, float)
        n = time.shape[0]
        rate_hz = (n - 1) / (time[-1] - time[0])
        moves = segment.type in ("rate", "turn")
        tilt_rate = (tilt[-1] - tilt[0]) / (time[-1] - time[0]) if moves else 0.0
        index_rate = (index[-1] - index[0]) / (time[-1] - time[0]) if moves else 0.0
        if not moves:
            rows.append((segment.test_id, n, rate_hz, acc.mean(0), gyr.mean(0), np.full(3, tilt.mean()),
                         np.full(3, index.mean()), 0.0, 0.0))
            mountings.append(getattr(segment, "mounting", None) or DEFAULT_MOUNTING)
            uses.append(use)
            types.append(segment.type)
            continue
        step = max(abs(tilt_rate), abs(index_rate)) / rate_hz  # table angle per sample
        per_bin = max(1, int(round(bin_angle / step)))
        for start in range(0, n, per_bin):
            part = slice(start, min(n, start + per_bin))
            # Samples stand for the angle span [first - step/2, last + step/2] (midpoint rule).
            t0, t1 = tilt[part][0], tilt[part][-1]
            i0, i1 = index[part][0], index[part][-1]
            count = part.stop - part.start
            half_t = (t1 - t0) / max(count - 1, 1) / 2 if count > 1 else tilt_rate / rate_hz / 2
            half_i = (i1 - i0) / max(count - 1, 1) / 2 if count > 1 else index_rate / rate_hz / 2
            node_t = (t0 - half_t) + (t1 - t0 + 2 * half_t) * GL_NODES
            node_i = (i0 - half_i) + (i1 - i0 + 2 * half_i) * GL_NODES
            rows.append((segment.test_id, count, rate_hz, acc[part].mean(0), gyr[part].mean(0), node_t, node_i,
                         tilt_rate, index_rate))
        mountings += [getattr(segment, "mounting", None) or DEFAULT_MOUNTING] * (len(rows) - start_count)
        uses += [use] * (len(rows) - start_count)
        types += [segment.type] * (len(rows) - start_count)
    return Bins(np.array([r[0] for r in rows]), np.array([r[1] for r in rows], float),
                np.array([r[2] for r in rows]), np.array([r[3] for r in rows]), np.array([r[4] for r in rows]),
                np.array([r[5] for r in rows]), np.array([r[6] for r in rows]),
                np.array([np.full(3, r[7]) for r in rows]), np.array([np.full(3, r[8]) for r in rows]),
                np.tile(GL_WEIGHTS, (len(rows), 1)), np.array(mountings, dtype=object),
                np.array(uses, bool).reshape(-1, len(TRIADS)), np.array(types, dtype=object))


@dataclass
class _PlannedSegment:
    test_id: int
    type: str
    axis: str | None
    time: np.ndarray
    acc: np.ndarray
    gyr: np.ndarray
    tilt: np.ndarray
    index: np.ndarray
    mounting: str
    use: tuple[str, ...] = TRIADS


def bins_from_plan(plan, bin_angle: float = np.radians(10.0)) -> Bins:
    """The bins of a plan's tests at their commanded angles and sample times, without data (measured
    means NaN): what `analyse` needs to judge a plan before it is run."""
    segments = []
    for test in plan.tests:
        time = plan.sample_times(test)
        tilt, index = plan.table_angles(test, time)
        empty = np.full((time.shape[0], 3), np.nan)
        segments.append(_PlannedSegment(test.id, test.type, test.axis, time, empty, empty, tilt, index,
                                        test.mounting or DEFAULT_MOUNTING, test.use))
    return bins_from_segments(segments, bin_angle)


# --- the linearised analysis ---------------------------------------------------------------------

def _coefficient_labels(model: CalibrationModel) -> list[tuple[str, str, tuple[tuple[int, int], ...]]]:
    """(triad, name, the (row, column) entries of Theta it sets) of every sensor coefficient, accelerometer
    first (two entries for an off-diagonal coefficient of a symmetric K)."""
    out = []
    for triad in TRIADS:
        for name, entries in zip(model.parameter_names(triad), model.parameter_entry_sets(triad)):
            out.append((triad, name, entries))
    return out


def _node_references(functions: PlanFunctions, bins: Bins, parameters: np.ndarray, jacobian: bool = False):
    """References (B, m, 3) at every node of every bin, each bin in its mounting's sensor frame; with
    `jacobian`, also d f / d p and d w / d p (B, m, 3, q)."""
    shape = bins.node_tilt.shape
    q = len(functions.parameter_names)
    f, w = np.zeros(shape + (3,)), np.zeros(shape + (3,))
    df, dw = (np.zeros(shape + (3, q)), np.zeros(shape + (3, q))) if jacobian else (None, None)
    for name in dict.fromkeys(bins.mounting):
        if name not in functions.mountings:
            raise ValueError(f"bins of mounting {name!r}, but the functions have only {', '.join(functions.mountings)}: "
                             "build them with PlanFunctions.from_plan(plan)")
        rows = bins.mounting == name
        states = (bins.node_tilt[rows], bins.node_index[rows], bins.node_tilt_rate[rows], bins.node_index_rate[rows])
        f[rows], w[rows] = functions.references(*states, parameters, mounting=name)
        if jacobian:
            df[rows], dw[rows] = functions.reference_jacobian(*states, parameters, mounting=name)
    return (f, w, df, dw) if jacobian else (f, w)


def _bin_design(functions: StationFunctions, bins: Bins, model: CalibrationModel, parameters: np.ndarray,
                noise: NoiseDensities):
    """Whitened H (rows: bins x 6 sensor axes, columns: coefficients) and G (columns: station
    parameters), the bin-mean references (B, 3) f and w at `parameters`, and the bin-mean regressors
    (triad -> (B, 7))."""
    functions = as_plan_functions(functions)
    shape = bins.node_tilt.shape
    f, w, df, dw = _node_references(functions, bins, parameters, jacobian=True)
    weight = bins.node_weight[..., None]
    mean_f, mean_w = (f * weight).sum(1), (w * weight).sum(1)
    mean_z = {triad: (regressors(triad, f.reshape(-1, 3), w.reshape(-1, 3)).reshape(shape + (7,))
                      * weight).sum(1) for triad in TRIADS}
    mean_d = {"accelerometer": (df * weight[..., None]).sum(1), "gyroscope": (dw * weight[..., None]).sum(1)}
    labels = _coefficient_labels(model)
    n_bins = shape[0]
    H = np.zeros((n_bins, 6, len(labels)))
    Gp = np.zeros((n_bins, 6, len(functions.parameter_names)))
    root_counts = np.sqrt(bins.count / bins.rate_hz)  # sqrt(duration): the whitening of a bin mean
    for t, triad in enumerate(TRIADS):
        density = noise.density(triad)
        for axis in range(3):
            row = 3 * t + axis
            scale = root_counts / density[axis] * bins.use[:, t]  # a test that does not use the triad: no rows
            for c, (label_triad, _, entries) in enumerate(labels):
                for i, j in entries:
                    if label_triad == triad and i == axis:
                        H[:, row, c] += mean_z[triad][:, j] * scale
            Gp[:, row, :] = mean_d[triad][:, axis, :] * scale[:, None]
    return H.reshape(-1, len(labels)), Gp.reshape(-1, Gp.shape[-1]), mean_f, mean_w, mean_z


@dataclass
class StationParameterFinding:
    name: str
    unit: str
    absorbed_fraction: float  # 1 = entirely explained by a change of coefficients
    absorbed_into: list[tuple[str, float]]  # (coefficient, change per radian of the parameter), largest first
    crb_sigma: float  # rad, Cramer-Rao sigma with every coefficient free and no prior (inf if absorbed)
    prior_sigma: float  # rad, the station file's measurement uncertainty
    #: rad, Cramer-Rao sigma with every coefficient *and every other station parameter* free, no prior;
    #: inf when the parameter has a component along an unobservable direction.
    joint_sigma: float = np.inf

    @property
    def verdict(self) -> str:
        if self.absorbed_fraction > 1 - 1e-6:
            return "absorbed"
        if not np.isfinite(self.joint_sigma) and np.isfinite(self.crb_sigma):
            return "observable alone, but part of an unobservable combination"
        if self.crb_sigma > self.prior_sigma:
            return "weakly observable (plan less precise than the measurement)"
        return "observable"


@dataclass
class IdentifiabilityReport:
    model: CalibrationModel
    coefficient_names: list[str]  # 'accelerometer.K_xy', ...
    parameter_names: list[str]
    singular_values: np.ndarray  # of the column-normalised whitened Jacobian [H | G], descending
    rank: int
    null_directions: list[list[tuple[str, float]]]  # each: (column name, component), largest first
    findings: list[StationParameterFinding]
    absorption: np.ndarray  # X: (n_coefficients, n_parameters), coefficient change per radian
    functions: PlanFunctions = field(repr=False)
    bins: Bins = field(repr=False)
    noise: NoiseDensities = field(repr=False)
    #: Each null direction in full (coefficients then station parameters, physical units, max |.| = 1).
    null_vectors: list[np.ndarray] = field(default_factory=list, repr=False)
    parameters: np.ndarray | None = field(default=None, repr=False)  # the analysis point

    def null_rotations(self, vector: np.ndarray) -> dict[str, np.ndarray] | None:
        """Per mounting, the rotation of the sensor frame (in S, rad per unit of `vector`) that the
        station-parameter part of a null direction makes; None when a fixture's correction is not a
        constant rotation."""
        part = np.asarray(vector)[len(self.coefficient_names):]
        out = {}
        for name in self.functions.mountings:
            jacobian = self.functions.rotation_jacobian(self.parameters, name)
            if jacobian is None:
                return None
            out[name] = jacobian @ part
        return out

    def predicted_bias(self, true_parameters: np.ndarray, used_parameters: np.ndarray, exact: bool = True,
                       coefficients=None) -> dict[str, np.ndarray]:
        """Coefficient bias of a calibration whose references use `used_parameters` when the station's
        truth is `true_parameters`, per triad in the estimator's vector order.

        exact=False: the first-order `X (p_true - p_used)`. exact=True: the weighted projection onto the
        regressors of what noise-free data would leave unexplained, `ref_true - ref_used + Theta (z_true -
        z_used)`; the second term needs the sensor's coefficients (an ImuModel, e.g. a calibration of
        either run) and is dropped without them (it is of order coefficient x deviation)."""
        if not exact:
            delta = self.absorption @ (np.asarray(true_parameters) - np.asarray(used_parameters))
        else:
            from ..estimator import theta_of

            H, _, f_used, w_used, z_used = _bin_design(self.functions, self.bins, self.model, used_parameters,
                                                        self.noise)
            _, _, f_true, w_true, z_true = _bin_design(self.functions, self.bins, self.model, true_parameters,
                                                       self.noise)
            unexplained = {"accelerometer": f_true - f_used, "gyroscope": w_true - w_used}
            if coefficients is not None:
                for triad in TRIADS:
                    unexplained[triad] = unexplained[triad] + (z_true[triad] - z_used[triad]) @ theta_of(coefficients, triad).T
            scale = np.sqrt(self.bins.duration)[:, None] / np.concatenate(
                [self.noise.accelerometer, self.noise.gyroscope])[None, :]
            target = (np.hstack([unexplained["accelerometer"], unexplained["gyroscope"]]) * scale).reshape(-1)
            delta, *_ = np.linalg.lstsq(H, target, rcond=None)
        out, start = {}, 0
        for triad in TRIADS:
            size = len(self.model.parameter_names(triad))
            out[triad] = delta[start:start + size]
            start += size
        return out

    def text(self) -> str:
        lines = [f"Identifiability: {len(self.coefficient_names)} sensor coefficients "
                 f"({_model_phrase(self.model)}) and station parameters {', '.join(self.parameter_names)}.",
                 f"Rank of the whitened Jacobian: {self.rank} of {len(self.coefficient_names) + len(self.parameter_names)}.",
                 f"Tests per triad: {self.bins.triad_counts()}.", ""]
        multiple = len(self.functions.mountings) > 1
        if multiple:
            lines[1:1] = _mounting_lines(self.functions)
        for finding in self.findings:
            top = ", ".join(f"{name} {value * ARCSEC:+.3g}/arcsec" for name, value in finding.absorbed_into[:4])
            crb = "inf" if not np.isfinite(finding.crb_sigma) else f"{finding.crb_sigma / ARCSEC:.3g} arcsec"
            joint = "inf" if not np.isfinite(finding.joint_sigma) else f"{finding.joint_sigma / ARCSEC:.3g} arcsec"
            lines.append(f"- {finding.name}: {finding.verdict}; {100 * finding.absorbed_fraction:.4g}% of its signature "
                         f"is explained by the coefficients ({top}); Cramer-Rao sigma {crb} alone, {joint} with every "
                         f"station parameter free (measured to {finding.prior_sigma / ARCSEC:.3g} arcsec).")
        if self.null_directions:
            lines.append("")
            lines.append("Directions the data cannot see (null space of the Jacobian):")
            for direction, vector in zip(self.null_directions, self.null_vectors):
                lines.append("- " + " ".join(f"{v:+.3f}*{n}" for n, v in direction))
                words = self._null_words(vector)
                if words:
                    lines.append("  " + words)
        elif multiple:
            lines.append("")
            lines.append("No direction is unobservable: the mountings' turns leave no rotation of the sensor frame "
                         "that is the same in every mounting for the fixture's deviations to hide in.")
        lines.append("")
        lines.append(_gauge_explanation(self.model, self.functions))
        return "\n".join(lines)

    def _null_words(self, vector: np.ndarray) -> str:
        rotations = self.null_rotations(vector)
        parameters = self.parameter_names
        part = vector[len(self.coefficient_names):]
        if rotations is None or not np.any(np.abs(part[:-1]) > 1e-3):
            return ""
        combination = " ".join(f"{v:+.3f}*{n}" for n, v in zip(parameters, part) if abs(v) > 1e-3)
        first = next(iter(rotations.values()))
        size = np.linalg.norm(first)
        if size == 0:
            return ""
        same = all(np.linalg.norm(r - first) <= 1e-6 * size for r in rotations.values())
        if not same:
            return (f"The deviations {combination} turn the sensor frame differently in the mountings "
                    f"({', '.join(f'{m}: {_vector(r / size)}' for m, r in rotations.items())}); with coefficients "
                    "also in the combination, see the absorption above.")
        direction = first / size
        text = (f"The deviations {combination} rotate the sensor frame about {_vector(direction)} "
                f"({size:.3g} rad per rad of the combination), the same rotation in every mounting")
        turned = [m for m in rotations if not np.allclose(self.functions.rotations[m], np.eye(3))]
        if turned:
            axes = []
            for m in turned:
                axis, angle = turn_axis(self.functions.rotations[m])
                axes.append(f"'{m}' turns the INS {np.degrees(angle):.4g} deg about {_vector(axis)}")
            text += (": it lies along the turn axis (" + "; ".join(axes) + "), the one component of a fixture rotation "
                     "a turn leaves unchanged")
        return text + ". The shared misalignments absorb it as delta K = -[dphi x]: unobservable."


def _model_phrase(model: CalibrationModel) -> str:
    parts = [f"accelerometer K {model.accelerometer_K}" + (" + K2" if model.accelerometer_K2 else ""),
             f"gyro K {model.gyroscope_K}" + {"none": "", "diagonal": " + diagonal G",
                                              "full": " + G"}[model.gyroscope_G]]
    return "; ".join(parts)


def _vector(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in np.where(np.abs(v) < 5e-4, 0.0, v)) + ")"


def _mounting_lines(functions: PlanFunctions) -> list[str]:
    lines = [f"Mountings ({len(functions.mountings)}; the sensor coefficients are shared by all):"]
    for name in functions.mountings:
        rotation = functions.rotations[name]
        if np.allclose(rotation, np.eye(3)):
            turn = "INS as designed"
        else:
            axis, angle = turn_axis(rotation)
            turn = f"INS turned {np.degrees(angle):.4g} deg about {_vector(axis)} of the body frame (C_X^S)"
        group = functions.groups[name]
        shared = ("the station fixture's deviations" if group == DEFAULT_MOUNTING
                  else f"its own deviations ({group}.*)")
        lines.append(f"- {name}: {turn}; {shared}.")
    return lines


def _gauge_explanation(model: CalibrationModel, functions: PlanFunctions | None = None) -> str:
    multiple = functions is not None and len(functions.mountings) > 1
    full = [t for t, form in (("accelerometer", model.accelerometer_K), ("gyro", model.gyroscope_K)) if form == "full"]
    text = ("A deviation that is the same rotation phi of the body frame in every test changes every reference "
            "by -phi x (.), which a full 9-term K absorbs exactly as delta K = -[phi x] (and a full G as "
            "delta G = -G [phi x], second order): the residuals do not change, the misalignments do.")
    if multiple and full:
        text += (" Here the plan has several mountings: a constant fixture rotation phi appears in the sensor frame as "
                 "C_X^S phi in each mounting (phi in the default one, C_X^S phi in a turned one), and one set of "
                 "coefficients can absorb it only where C_X^S phi = phi for every mounting, i.e. its component along "
                 "the common turn axis. Every other component of phi shows up in the residuals and is observable "
                 "even with a full K"
                 + ("" if len(full) == 2 else "; the triangular triad ties the body frame to the fixture besides")
                 + ".")
    elif len(full) == 2:
        text += (" Both triads have a full K and the plan has one mounting, so such deviations are absorbed "
                 "whatever its tests; compensation then moves the misalignments to their true values without changing "
                 "the residuals. Tying the body frame to the fixture (a 6-term lower-triangular K) makes them "
                 "observable; so does turning the INS on the fixture between mountings (plan `mountings`), except the "
                 "component of the rotation along the turn axis.")
    elif full:
        text += (f" Only the {full[0]} K is full; the triangular triad fixes the body frame, so the rotation is "
                 "observable through it, and uncompensated it shows up in the residuals.")
    else:
        text += " Neither K is full: the body frame is tied to the triads and a fixture rotation is observable."
    return text


def analyse(functions: StationFunctions, bins: Bins, model: CalibrationModel, noise: NoiseDensities,
            parameters: np.ndarray | None = None, tolerance: float = 1e-9) -> IdentifiabilityReport:
    """Rank, null space and absorption of the station parameters for a plan (its bins) and a model."""
    functions = as_plan_functions(functions)
    parameters = functions.measured if parameters is None else np.asarray(parameters, float)
    H, Gp, _, _, _ = _bin_design(functions, bins, model, parameters, noise)
    labels = _coefficient_labels(model)
    coefficient_names = [f"{triad}.{name}" for triad, name, _ in labels]
    names = coefficient_names + functions.parameter_names
    J = np.hstack([H, Gp])
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    _, raw_singular, vt = np.linalg.svd(J / norms, full_matrices=False)
    singular = raw_singular / raw_singular[0]
    rank = int(np.sum(singular > tolerance ** 0.5))
    null_directions, null_vectors = [], []
    for vector in vt[rank:]:
        vector = vector / norms  # back to physical units (per unit of each column's parameter)
        vector = vector / np.max(np.abs(vector))
        null_vectors.append(vector)
        order = np.argsort(-np.abs(vector))
        null_directions.append([(names[k], float(vector[k])) for k in order if abs(vector[k]) > 1e-3][:8])
    # Cramer-Rao covariance with every coefficient and station parameter free (no priors), on the
    # observable subspace: a parameter with a component in the null space has no finite sigma.
    n_coefficients = len(coefficient_names)
    observable_cov = (vt[:rank].T / raw_singular[:rank] ** 2) @ vt[:rank]
    null_basis = vt[rank:]
    absorption, *_ = np.linalg.lstsq(H, Gp, rcond=None)
    explained = H @ absorption
    findings = []
    for k, name in enumerate(functions.parameter_names):
        column = Gp[:, k]
        norm = np.linalg.norm(column)
        fraction = 1.0 if norm == 0 else 1.0 - np.linalg.norm(column - explained[:, k]) / norm
        order = np.argsort(-np.abs(absorption[:, k]))
        into = [(coefficient_names[c], float(absorption[c, k])) for c in order
                if abs(absorption[c, k]) > 1e-3 * np.max(np.abs(absorption[:, k]) + 1e-300)]
        # Cramer-Rao sigma of this parameter alone (the other station parameters held) with every
        # coefficient free: the part of its whitened column the coefficients cannot explain.
        unexplained = np.linalg.norm(column - explained[:, k])
        crb = np.inf if unexplained <= 1e-6 * max(norm, 1e-300) else 1.0 / unexplained
        column_index = n_coefficients + k
        in_null = np.linalg.norm(null_basis[:, column_index]) if null_basis.size else 0.0
        joint = np.inf if in_null > 1e-6 else float(np.sqrt(observable_cov[column_index, column_index])
                                                      / norms[column_index])
        findings.append(StationParameterFinding(name, "rad", float(fraction), into, float(crb),
                                                float(functions.prior_sigma[k]), joint))
    return IdentifiabilityReport(model, coefficient_names, functions.parameter_names, singular, rank,
                                 null_directions, findings, absorption, functions, bins, noise, null_vectors,
                                 parameters)


# --- joint estimation -------------------------------------------------------------------------------

@dataclass
class JointResult:
    parameter_names: list[str]
    parameters: np.ndarray  # station parameters (rad)
    parameter_sigma: np.ndarray  # rad, posterior 1-sigma (data and priors)
    prior: np.ndarray
    prior_sigma: np.ndarray
    coefficients: dict[str, np.ndarray]  # triad -> vector (estimator order)
    coefficient_sigma: dict[str, np.ndarray]
    iterations: int
    cost: float  # final whitened sum of squares (data + priors)
    data_cost: float
    degrees_of_freedom: int
    #: (q,) which station parameters had their measurement as a prior; None: all
    prior_used: np.ndarray | None = None
    #: triad -> factor on that triad's white-noise sigmas in the covariance (the Birge ratio of its test-mean
    #: residuals where they scatter beyond white noise at 99 %, else 1); see _scatter_scales.
    sigma_scale: dict[str, float] = field(default_factory=lambda: {t: 1.0 for t in TRIADS})
    #: triad -> (chi^2 of its normalised test-mean residuals, expected value under white noise)
    scatter: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: the sigmas of white noise alone (before sigma_scale)
    white_parameter_sigma: np.ndarray | None = None
    white_coefficient_sigma: dict[str, np.ndarray] | None = None

    def text(self) -> str:
        lines = ["| parameter | measured (prior) | estimate | posterior sigma | prior sigma | shift / prior sigma |",
                 "|---|---|---|---|---|---|"]
        used = np.ones(len(self.parameter_names), bool) if self.prior_used is None else self.prior_used
        for name, p0, p, s, s0, u in zip(self.parameter_names, self.prior, self.parameters, self.parameter_sigma,
                                         self.prior_sigma, used):
            lines.append(f"| {name} | {p0 / ARCSEC:.2f} arcsec{'' if u else ' (not used)'} | {p / ARCSEC:.2f} arcsec | "
                         f"{s / ARCSEC:.3g} arcsec | {s0 / ARCSEC:.3g} arcsec | {(p - p0) / s0:+.2f} |")
        lines.append(f"\nGauss-Newton iterations: {self.iterations}; whitened data cost {self.data_cost:.1f} "
                     f"for {self.degrees_of_freedom} degrees of freedom.")
        if self.scatter:
            parts = []
            for triad in TRIADS:
                chi2, dof = self.scatter[triad]
                parts.append(f"{triad} chi^2 {chi2:.1f} for {dof:.1f} degrees of freedom, sigma scale "
                             f"{self.sigma_scale[triad]:.3g}")
            scaled = [t for t in TRIADS if self.sigma_scale[t] != 1.0]
            lines.append("\nTest-mean residuals against white noise (chi-square at 99 %): " + "; ".join(parts) + ". "
                         + ("The posterior sigmas include the scatter of the " + " and ".join(scaled) + " test means "
                            "beyond white noise (bias instability, unmodelled errors): that triad's data count with "
                            "their white-noise sigmas times the scale." if scaled else
                            "The test means scatter as white noise predicts; the sigmas are the white-noise ones."))
        for name, p0, p, s, s0, u in zip(self.parameter_names, self.prior, self.parameters, self.parameter_sigma,
                                         self.prior_sigma, used):
            shift = (p - p0) / s0
            if u and abs(shift) > 3 and s < 0.5 * s0:
                lines.append(f"\nThe data put {name} {abs(shift):.3g} measurement sigmas from the station file's value: "
                             "the measurement (or its sigma) is wrong. Its prior still pulls the estimate towards it by "
                             f"about (posterior sigma / prior sigma)^2 x shift = {(s / s0) ** 2 * abs(p - p0) / ARCSEC:.3g} "
                             "arcsec; `--no-deviation-priors` estimates the deviations from the data alone.")
        return "\n".join(lines)


def estimate_jointly(segments: Sequence[SegmentLike], functions: StationFunctions | PlanFunctions,
                     model: CalibrationModel = CalibrationModel(), noise: NoiseDensities | None = None,
                     start: CalibrationResult | None = None, bin_angle: float = np.radians(10.0),
                     max_iterations: int = 20, use_priors: bool | Sequence[str] = True) -> JointResult:
    """Nonlinear least squares for the sensor coefficients, the deviations and the table azimuth.

    Residuals: bin means of (measured - model) for both triads, whitened; the station file's measured
    deviations and azimuth enter as priors with their sigmas (without them an absorbed deviation would
    make the problem singular). Gauss-Newton with CasADi's exact Jacobian of the residual vector.
    `functions`: a StationFunctions (one mounting) or PlanFunctions (the mountings of a plan; each
    segment's `mounting` picks its references). `use_priors`: True (all), False (none) or the names of
    the station parameters that get their prior.
    """
    segments = list(segments)
    if start is None:
        start = solve([accumulate(s) for s in segments], model, noise)
    if noise is None:
        noise = NoiseDensities(start.solutions["accelerometer"].noise_density, start.solutions["gyroscope"].noise_density)
    coefficients = np.concatenate([start.solutions["accelerometer"].values, start.solutions["gyroscope"].values])
    return estimate_jointly_from_bins(bins_from_segments(segments, bin_angle), functions, model, noise,
                                      coefficients, max_iterations=max_iterations, use_priors=use_priors)


class _JointProblem:
    """The whitened residual vector of joint estimation and its CasADi Jacobian, for one set of bins
    (node states and mountings); the measured bin means are an input, so one problem serves many
    Monte Carlo draws."""

    def __init__(self, bins: Bins, functions: PlanFunctions, model: CalibrationModel, noise: NoiseDensities,
                 prior_mask: np.ndarray):
        import casadi as ca

        labels = _coefficient_labels(model)
        q = len(functions.parameter_names)
        self.n_coefficients, self.n_bins = len(labels), bins.node_tilt.shape[0]
        x = ca.MX.sym("x", len(labels) + q)
        p = x[len(labels):]
        theta = {triad: [[0] * 7 for _ in range(3)] for triad in TRIADS}
        for c, (triad, _, entries) in enumerate(labels):
            for i, j in entries:
                theta[triad][i][j] = x[c]
        theta = {triad: ca.vertcat(*[ca.horzcat(*row) for row in rows]) for triad, rows in theta.items()}
        m = bins.node_tilt.shape[1]
        means_acc, means_gyr = [], []
        for name in dict.fromkeys(bins.mounting):
            part = bins.take(bins.mounting == name)
            n_part = part.node_tilt.shape[0]
            mapped = functions.casadi_function(name).map(n_part * m)
            f, w = mapped(part.node_tilt.reshape(1, -1), part.node_index.reshape(1, -1),
                          part.node_tilt_rate.reshape(1, -1), part.node_index_rate.reshape(1, -1),
                          ca.repmat(p, 1, n_part * m))
            averaging = np.zeros((n_part * m, n_part))
            for b in range(n_part):
                averaging[b * m:(b + 1) * m, b] = part.node_weight[b]
            averaging = ca.DM(averaging)
            ones = ca.DM.ones(1, n_part * m)
            means_acc.append(ca.mtimes(f + ca.mtimes(theta["accelerometer"], ca.vertcat(ones, f, f * f)), averaging))
            means_gyr.append(ca.mtimes(w + ca.mtimes(theta["gyroscope"], ca.vertcat(ones, w, f)), averaging))
        # Bins grouped by mounting, in order of first appearance: the measured means follow that order.
        self.order = np.concatenate([np.flatnonzero(bins.mounting == name) for name in dict.fromkeys(bins.mounting)])
        root_duration = np.sqrt(bins.duration[self.order])[None, :]
        use = bins.use[self.order].T.astype(float)  # (2, B): a bin whose test does not use a triad has no residual
        acc_mean = ca.MX.sym("acc", 3, self.n_bins)
        gyr_mean = ca.MX.sym("gyr", 3, self.n_bins)
        whiten_acc = ca.DM(root_duration * use[0] / noise.accelerometer[:, None])
        whiten_gyr = ca.DM(root_duration * use[1] / noise.gyroscope[:, None])
        residual_acc = (acc_mean - ca.horzcat(*means_acc)) * whiten_acc
        residual_gyr = (gyr_mean - ca.horzcat(*means_gyr)) * whiten_gyr
        pieces = [ca.vec(residual_acc), ca.vec(residual_gyr)]
        rows = np.flatnonzero(prior_mask)
        if rows.size:
            prior = ca.MX.sym("prior", q)
            sigma = ca.DM(functions.prior_sigma)
            pieces.append(ca.vertcat(*[(p[int(k)] - prior[int(k)]) / sigma[int(k)] for k in rows]))
        else:
            prior = ca.MX.sym("prior", q)
        residual = ca.vertcat(*pieces)
        self.evaluate = ca.Function("residual", [x, acc_mean, gyr_mean, prior], [residual, ca.jacobian(residual, x)])
        self.data_rows = 6 * self.n_bins
        # Per triad, the (tests, 3 n_bins) map from its whitened bin residuals (rows 3 b + axis, b in `order`)
        # to each test's normalised mean residual per sensor axis: sum_b sqrt(d_b) u_b / sqrt(T), T = sum_b d_b.
        # Its rows are orthonormal (disjoint bins, sum_b d_b / T = 1).
        duration = bins.duration[self.order]
        keys = list(zip(bins.mounting[self.order], bins.test_id[self.order]))
        tests = list(dict.fromkeys(keys))
        test_of = np.array([tests.index(k) for k in keys])
        total = np.bincount(test_of, weights=duration, minlength=len(tests))
        weight = np.sqrt(duration / total[test_of])
        aggregate = np.zeros((3 * len(tests), 3 * self.n_bins))
        for axis in range(3):
            aggregate[3 * test_of + axis, 3 * np.arange(self.n_bins) + axis] = weight
        self.test_means = aggregate
        self.n_tests = len(tests)

    def __call__(self, x, acc_mean, gyr_mean, prior):
        r, jac = self.evaluate(x, acc_mean[self.order].T, gyr_mean[self.order].T, prior)
        return np.asarray(r).ravel(), np.asarray(jac)


def _prior_mask(functions: PlanFunctions, use_priors) -> np.ndarray:
    if use_priors is True:
        return np.ones(len(functions.parameter_names), bool)
    if use_priors is False or use_priors is None:
        return np.zeros(len(functions.parameter_names), bool)
    unknown = sorted(set(use_priors) - set(functions.parameter_names))
    if unknown:
        raise ValueError(f"no station parameter(s) {', '.join(unknown)}; these are: {', '.join(functions.parameter_names)}")
    return np.array([name in set(use_priors) for name in functions.parameter_names])


def estimate_jointly_from_bins(bins: Bins, functions: StationFunctions | PlanFunctions,
                               model: CalibrationModel = CalibrationModel(), noise: NoiseDensities | None = None,
                               coefficients: np.ndarray | None = None, parameters: np.ndarray | None = None,
                               max_iterations: int = 20, use_priors: bool | Sequence[str] = True,
                               problem: _JointProblem | None = None) -> JointResult:
    """estimate_jointly on bin means (bins_from_segments, or drawn directly in a Monte Carlo).

    Starts from `coefficients` (estimator order, accelerometer then gyro; default zero) and `parameters`
    (default: the measured values). `problem`: a `_JointProblem` of these bins to reuse."""
    functions = as_plan_functions(functions)
    if noise is None:
        raise ValueError("estimate_jointly_from_bins needs the noise densities")
    mask = _prior_mask(functions, use_priors)
    problem = problem or _JointProblem(bins, functions, model, noise, mask)
    labels = _coefficient_labels(model)
    x_value = np.concatenate([np.zeros(len(labels)) if coefficients is None else np.asarray(coefficients, float),
                              functions.measured if parameters is None else np.asarray(parameters, float)])
    prior = functions.measured
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        r, jac = problem(x_value, bins.acc_mean, bins.gyr_mean, prior)
        step, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        x_value = x_value + step
        # Converged when the step is a negligible fraction of each unknown's own uncertainty.
        information = np.linalg.pinv(jac.T @ jac)
        if np.all(np.abs(step) <= 1e-6 * np.sqrt(np.maximum(np.diag(information), 1e-300))):
            break
    r, jac = problem(x_value, bins.acc_mean, bins.gyr_mean, prior)
    white = np.linalg.pinv(jac.T @ jac)
    scales, scatter = _scatter_scales(problem, r, jac, white)
    covariance = _scaled_covariance(problem, jac, white, scales)
    sigma, white_sigma = np.sqrt(np.diag(covariance)), np.sqrt(np.diag(white))
    data_rows = problem.data_rows
    out_coefficients, coefficient_sigma, white_coefficient_sigma, offset = {}, {}, {}, 0
    for triad in TRIADS:
        size = len(model.parameter_names(triad))
        out_coefficients[triad] = x_value[offset:offset + size]
        coefficient_sigma[triad] = sigma[offset:offset + size]
        white_coefficient_sigma[triad] = white_sigma[offset:offset + size]
        offset += size
    result = JointResult(functions.parameter_names, x_value[len(labels):], sigma[len(labels):],
                         functions.measured.copy(), functions.prior_sigma.copy(), out_coefficients, coefficient_sigma,
                         iterations, float(r @ r), float(r[:data_rows] @ r[:data_rows]), data_rows - len(labels), mask,
                         scales, scatter, white_sigma[len(labels):], white_coefficient_sigma)
    return result


def _scatter_scales(problem: _JointProblem, r: np.ndarray, jac: np.ndarray, covariance: np.ndarray):
    """Per triad, the Birge ratio of its test-mean residuals after the joint fit where they scatter beyond white
    noise (as calibrate._scatter_scale does per sensor axis for the linear estimator), else 1.

    The statistic is the sum over tests and sensor axes of the triad of the squared test-mean residual over its
    white-noise sigma, N / sqrt(T). Test means, not bin means: bias instability (correlation times of minutes)
    moves every bin of a test together, and in bins of a few seconds it drowns in the white noise of each bin.
    Its expectation under white noise is its number of rows minus the trace of the fit's hat matrix seen through
    the test means, `3 tests - tr(M J Cov J^T M^T)`: exact for shared station parameters and priors (a parameter
    fixed by its prior takes no degree of freedom), where a count of parameters per triad is not. Above the 99 %
    point of chi-square with that many degrees of freedom, the scale is sqrt(chi^2 / dof).

    Per triad, not overall: the two triads' instabilities relative to their white noise differ widely (the
    primer's typical INS, 60 s tests: ~15 micro-g against 6.6 micro-g for the accelerometers, 0.2 deg/h against
    0.39 deg/h for the gyros), so one overall ratio would overstate one triad's sigmas and understate the other's.
    Not per sensor axis: the station parameters are shared by all axes, which leaves no per-axis count of
    degrees of freedom, and one triad's axes usually share an instability specification."""
    from ..estimator import _chi_square_quantile

    scales, scatter = {}, {}
    size = 3 * problem.n_bins
    for t, triad in enumerate(TRIADS):
        rows = slice(t * size, (t + 1) * size)
        means = problem.test_means @ r[rows]
        projected = problem.test_means @ jac[rows]
        dof = float(3 * problem.n_tests - np.einsum("ij,jk,ik->", projected, covariance, projected))
        chi2 = float(means @ means)
        scatter[triad] = (chi2, dof)
        scales[triad] = float(np.sqrt(chi2 / dof)) if dof >= 3 and chi2 > _chi_square_quantile(dof) else 1.0
    return scales, scatter


def _scaled_covariance(problem: _JointProblem, jac: np.ndarray, covariance: np.ndarray,
                       scales: dict[str, float]) -> np.ndarray:
    """The covariance of the joint estimate when each triad's data have s_t times their white-noise sigma and the
    priors their own: the sandwich `C (sum_t s_t^2 J_t^T J_t + J_p^T J_p) C`, C the white-noise covariance (the
    estimate keeps its white-noise weights). Without priors and one scale s for both triads it is s^2 C; a prior
    is a measurement whose sigma the data's scatter does not change."""
    if all(s == 1.0 for s in scales.values()):
        return covariance
    size = 3 * problem.n_bins
    weight = np.ones(jac.shape[0])
    for t, triad in enumerate(TRIADS):
        weight[t * size:(t + 1) * size] = scales[triad] ** 2
    middle = jac.T @ (jac * weight[:, None])
    return covariance @ middle @ covariance


def rotation_vector(C: np.ndarray) -> np.ndarray:
    """phi with C = exp(-[phi x]) for a passive rotation matrix C (the frame turned by phi): for small
    angles C ~ I - [phi x]. The angle comes from atan2, which keeps its digits for small rotations."""
    C = np.asarray(C, float)
    axis_sin = vee(C)  # = -sin(angle) u
    sin_angle = np.linalg.norm(axis_sin)
    angle = np.arctan2(sin_angle, (np.trace(C) - 1) / 2)
    factor = 1.0 if sin_angle == 0.0 else angle / sin_angle
    return -axis_sin * factor


__all__ = ["StationFunctions", "PlanFunctions", "as_plan_functions", "turn_axis", "estimate_jointly_from_bins",
           "bins_from_plan", "Bins", "bins_from_segments", "analyse", "IdentifiabilityReport",
           "StationParameterFinding", "estimate_jointly", "JointResult", "rotation_vector", "skew", "AXES"]
