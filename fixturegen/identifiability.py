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

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import sympy as sp

from .calibrate import (AXES, TRIADS, CalibrationModel, CalibrationResult, NoiseDensities, SegmentLike, regressors,
                        solve, accumulate)
from .derive import StationDerivation
from .symbols import AZIMUTH, G, INDEX, INDEX_RATE, LAT, TILT, TILT_RATE
from .units import ARCSEC

#: Gauss-Legendre nodes and weights on [0, 1]: the mean of a smooth function over a bin of a rate test.
_GAUSS_NODES = (0.5 + 0.5 * np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)]))
_GAUSS_WEIGHTS = np.array([5 / 18, 8 / 18, 5 / 18])


# --- reference functions ---------------------------------------------------------------------------

class StationFunctions:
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
        self.prior_sigma = np.array([float(d.sigma) for d in station.fixture.deviations] + [float(station.azimuth_sigma)])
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

    @property
    def duration(self) -> np.ndarray:
        return self.count / self.rate_hz


def _segment_angles(segment: SegmentLike) -> tuple[np.ndarray, np.ndarray]:
    try:
        return np.asarray(segment.tilt, float), np.asarray(segment.index, float)
    except AttributeError:
        raise ValueError(f"test {segment.test_id}: joint estimation and identifiability need the table angles "
                         "per sample (segment attributes `tilt` and `index`, rad)") from None


def bins_from_segments(segments: Sequence[SegmentLike], bin_angle: float = np.radians(10.0)) -> Bins:
    rows = []
    for segment in segments:
        tilt, index = _segment_angles(segment)
        time = np.asarray(segment.time, float)
        acc, gyr = np.asarray(segment.acc, float), np.asarray(segment.gyr, float)
        n = time.shape[0]
        rate_hz = (n - 1) / (time[-1] - time[0])
        tilt_rate = (tilt[-1] - tilt[0]) / (time[-1] - time[0]) if segment.type == "rate" else 0.0
        index_rate = (index[-1] - index[0]) / (time[-1] - time[0]) if segment.type == "rate" else 0.0
        if segment.type != "rate":
            rows.append((segment.test_id, n, rate_hz, acc.mean(0), gyr.mean(0), np.full(3, tilt.mean()),
                         np.full(3, index.mean()), 0.0, 0.0))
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
            node_t = (t0 - half_t) + (t1 - t0 + 2 * half_t) * _GAUSS_NODES
            node_i = (i0 - half_i) + (i1 - i0 + 2 * half_i) * _GAUSS_NODES
            rows.append((segment.test_id, count, rate_hz, acc[part].mean(0), gyr[part].mean(0), node_t, node_i,
                         tilt_rate, index_rate))
    return Bins(np.array([r[0] for r in rows]), np.array([r[1] for r in rows], float),
                np.array([r[2] for r in rows]), np.array([r[3] for r in rows]), np.array([r[4] for r in rows]),
                np.array([r[5] for r in rows]), np.array([r[6] for r in rows]),
                np.array([np.full(3, r[7]) for r in rows]), np.array([np.full(3, r[8]) for r in rows]),
                np.tile(_GAUSS_WEIGHTS, (len(rows), 1)))


# --- the linearised analysis ---------------------------------------------------------------------

def _coefficient_labels(model: CalibrationModel) -> list[tuple[str, str, int, int]]:
    """(triad, name, row, column) of every sensor coefficient, accelerometer first."""
    out = []
    for triad in TRIADS:
        for name, (i, j) in zip(model.parameter_names(triad), model.parameter_entries(triad)):
            out.append((triad, name, i, j))
    return out


def _bin_design(functions: StationFunctions, bins: Bins, model: CalibrationModel, parameters: np.ndarray,
                noise: NoiseDensities):
    """Whitened H (rows: bins x 6 sensor axes, columns: coefficients) and G (columns: station
    parameters), the bin-mean references (B, 3) f and w at `parameters`, and the bin-mean regressors
    (triad -> (B, 7))."""
    shape = bins.node_tilt.shape
    f, w = functions.references(bins.node_tilt, bins.node_index, bins.node_tilt_rate, bins.node_index_rate,
                                parameters)
    df, dw = functions.reference_jacobian(bins.node_tilt, bins.node_index, bins.node_tilt_rate,
                                          bins.node_index_rate, parameters)
    weight = bins.node_weight[..., None]
    mean_f, mean_w = (f * weight).sum(1), (w * weight).sum(1)
    mean_z = {triad: (regressors(triad, f.reshape(-1, 3), w.reshape(-1, 3)).reshape(shape + (7,))
                      * weight).sum(1) for triad in TRIADS}
    mean_d = {"accelerometer": (df * weight[..., None]).sum(1), "gyroscope": (dw * weight[..., None]).sum(1)}
    labels = _coefficient_labels(model)
    n_bins = shape[0]
    H = np.zeros((n_bins, 6, len(labels)))
    Gp = np.zeros((n_bins, 6, len(functions.parameter_symbols)))
    root_counts = np.sqrt(bins.count / bins.rate_hz)  # sqrt(duration): the whitening of a bin mean
    for t, triad in enumerate(TRIADS):
        density = noise.density(triad)
        for axis in range(3):
            row = 3 * t + axis
            scale = root_counts / density[axis]
            for c, (label_triad, _, i, j) in enumerate(labels):
                if label_triad == triad and i == axis:
                    H[:, row, c] = mean_z[triad][:, j] * scale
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

    @property
    def verdict(self) -> str:
        if self.absorbed_fraction > 1 - 1e-6:
            return "absorbed"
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
    functions: StationFunctions = field(repr=False)
    bins: Bins = field(repr=False)
    noise: NoiseDensities = field(repr=False)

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
            from .calibrate import theta_of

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
                 ""]
        for finding in self.findings:
            top = ", ".join(f"{name} {value * ARCSEC:+.3g}/arcsec" for name, value in finding.absorbed_into[:4])
            crb = "inf" if not np.isfinite(finding.crb_sigma) else f"{finding.crb_sigma / ARCSEC:.3g} arcsec"
            lines.append(f"- {finding.name}: {finding.verdict}; {100 * finding.absorbed_fraction:.4g}% of its signature "
                         f"is explained by the coefficients ({top}); Cramer-Rao sigma {crb} "
                         f"(measured to {finding.prior_sigma / ARCSEC:.3g} arcsec).")
        if self.null_directions:
            lines.append("")
            lines.append("Directions the data cannot see (null space of the Jacobian):")
            for direction in self.null_directions:
                lines.append("- " + " ".join(f"{v:+.3f}*{n}" for n, v in direction))
        lines.append("")
        lines.append(_gauge_explanation(self.model))
        return "\n".join(lines)


def _model_phrase(model: CalibrationModel) -> str:
    parts = [f"accelerometer K {model.accelerometer_K}" + (" + K2" if model.accelerometer_K2 else ""),
             f"gyro K {model.gyroscope_K}" + (" + G" if model.gyroscope_G else "")]
    return "; ".join(parts)


def _gauge_explanation(model: CalibrationModel) -> str:
    full = [t for t, form in (("accelerometer", model.accelerometer_K), ("gyro", model.gyroscope_K)) if form == "full"]
    text = ("A deviation that is the same rotation phi of the body frame in every test changes every reference "
            "by -phi x (.), which a full 9-term K absorbs exactly as delta K = -[phi x] (and a full G as "
            "delta G = -G [phi x], second order): the residuals do not change, the misalignments do.")
    if len(full) == 2:
        text += (" Both triads have a full K here, so such deviations are absorbed whatever the plan; "
                 "compensation then moves the misalignments to their true values without changing the residuals. "
                 "Tying the body frame to the fixture (a 6-term lower-triangular K) or a plan with several mountings "
                 "whose deviations differ makes them observable.")
    elif full:
        text += (f" Only the {full[0]} K is full; the triangular triad fixes the body frame, so the rotation is "
                 "observable through it, and uncompensated it shows up in the residuals.")
    else:
        text += " Neither K is full: the body frame is tied to the triads and a fixture rotation is observable."
    return text


def analyse(functions: StationFunctions, bins: Bins, model: CalibrationModel, noise: NoiseDensities,
            parameters: np.ndarray | None = None, tolerance: float = 1e-9) -> IdentifiabilityReport:
    """Rank, null space and absorption of the station parameters for a plan (its bins) and a model."""
    parameters = functions.measured if parameters is None else np.asarray(parameters, float)
    H, Gp, _, _, _ = _bin_design(functions, bins, model, parameters, noise)
    labels = _coefficient_labels(model)
    coefficient_names = [f"{triad}.{name}" for triad, name, _, _ in labels]
    names = coefficient_names + functions.parameter_names
    J = np.hstack([H, Gp])
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    _, singular, vt = np.linalg.svd(J / norms, full_matrices=False)
    singular = singular / singular[0]
    rank = int(np.sum(singular > tolerance ** 0.5))
    null_directions = []
    for vector in vt[rank:]:
        vector = vector / norms  # back to physical units (per unit of each column's parameter)
        vector = vector / np.max(np.abs(vector))
        order = np.argsort(-np.abs(vector))
        null_directions.append([(names[k], float(vector[k])) for k in order if abs(vector[k]) > 1e-3][:8])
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
        findings.append(StationParameterFinding(name, "rad", float(fraction), into, float(crb),
                                                float(functions.prior_sigma[k])))
    return IdentifiabilityReport(model, coefficient_names, functions.parameter_names, singular, rank,
                                 null_directions, findings, absorption, functions, bins, noise)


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

    def text(self) -> str:
        lines = ["| parameter | prior | estimate | posterior sigma | prior sigma | shift / prior sigma |",
                 "|---|---|---|---|---|---|"]
        for name, p0, p, s, s0 in zip(self.parameter_names, self.prior, self.parameters, self.parameter_sigma,
                                      self.prior_sigma):
            lines.append(f"| {name} | {p0 / ARCSEC:.2f} arcsec | {p / ARCSEC:.2f} arcsec | {s / ARCSEC:.3g} arcsec | "
                         f"{s0 / ARCSEC:.3g} arcsec | {(p - p0) / s0:+.2f} |")
        lines.append(f"\nGauss-Newton iterations: {self.iterations}; whitened data cost {self.data_cost:.1f} "
                     f"for {self.degrees_of_freedom} degrees of freedom.")
        return "\n".join(lines)


def estimate_jointly(segments: Sequence[SegmentLike], functions: StationFunctions,
                     model: CalibrationModel = CalibrationModel(), noise: NoiseDensities | None = None,
                     start: CalibrationResult | None = None, bin_angle: float = np.radians(10.0),
                     max_iterations: int = 20, use_priors: bool = True) -> JointResult:
    """Nonlinear least squares for the sensor coefficients, the deviations and the table azimuth.

    Residuals: bin means of (measured - model) for both triads, whitened; the station file's measured
    deviations and azimuth enter as priors with their sigmas (without them an absorbed deviation would
    make the problem singular). Gauss-Newton with CasADi's exact Jacobian of the residual vector.
    """
    import casadi as ca

    segments = list(segments)
    if start is None:
        start = solve([accumulate(s) for s in segments], model, noise)
    if noise is None:
        noise = NoiseDensities(start.solutions["accelerometer"].noise_density, start.solutions["gyroscope"].noise_density)
    bins = bins_from_segments(segments, bin_angle)
    n_bins, m = bins.node_tilt.shape
    labels = _coefficient_labels(model)
    q = len(functions.parameter_symbols)

    x = ca.MX.sym("x", len(labels) + q)
    p = x[len(labels):]
    theta = {triad: [[0] * 7 for _ in range(3)] for triad in TRIADS}
    for c, (triad, _, i, j) in enumerate(labels):
        theta[triad][i][j] = x[c]
    theta = {triad: ca.vertcat(*[ca.horzcat(*row) for row in rows]) for triad, rows in theta.items()}

    mapped = functions.casadi_function().map(n_bins * m)
    f, w = mapped(bins.node_tilt.reshape(1, -1), bins.node_index.reshape(1, -1),
                  bins.node_tilt_rate.reshape(1, -1), bins.node_index_rate.reshape(1, -1), ca.repmat(p, 1, n_bins * m))
    averaging = np.zeros((n_bins * m, n_bins))
    for b in range(n_bins):
        averaging[b * m:(b + 1) * m, b] = bins.node_weight[b]
    averaging = ca.DM(averaging)
    ones = ca.DM.ones(1, n_bins * m)
    z_acc = ca.vertcat(ones, f, f * f)
    z_gyr = ca.vertcat(ones, w, f)
    model_acc = ca.mtimes(f + ca.mtimes(theta["accelerometer"], z_acc), averaging)  # (3, B)
    model_gyr = ca.mtimes(w + ca.mtimes(theta["gyroscope"], z_gyr), averaging)
    root_duration = np.sqrt(bins.duration)[None, :]
    residual_acc = (ca.DM(bins.acc_mean.T) - model_acc) * ca.DM(root_duration / noise.accelerometer[:, None])
    residual_gyr = (ca.DM(bins.gyr_mean.T) - model_gyr) * ca.DM(root_duration / noise.gyroscope[:, None])
    pieces = [ca.vec(residual_acc), ca.vec(residual_gyr)]
    if use_priors:
        pieces.append((p - ca.DM(functions.measured)) / ca.DM(functions.prior_sigma))
    residual = ca.vertcat(*pieces)
    evaluate = ca.Function("residual", [x], [residual, ca.jacobian(residual, x)])

    x_value = np.concatenate([start.solutions["accelerometer"].values, start.solutions["gyroscope"].values,
                              functions.measured])
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        r, jac = evaluate(x_value)
        r, jac = np.asarray(r).ravel(), np.asarray(jac)
        step, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        x_value = x_value + step
        # Converged when the step is a negligible fraction of each unknown's own uncertainty.
        information = np.linalg.pinv(jac.T @ jac)
        if np.all(np.abs(step) <= 1e-6 * np.sqrt(np.maximum(np.diag(information), 1e-300))):
            break
    r, jac = evaluate(x_value)
    r, jac = np.asarray(r).ravel(), np.asarray(jac)
    covariance = np.linalg.pinv(jac.T @ jac)
    sigma = np.sqrt(np.diag(covariance))
    data_rows = 6 * n_bins
    coefficients, coefficient_sigma, offset = {}, {}, 0
    for triad in TRIADS:
        size = len(model.parameter_names(triad))
        coefficients[triad] = x_value[offset:offset + size]
        coefficient_sigma[triad] = sigma[offset:offset + size]
        offset += size
    return JointResult(functions.parameter_names, x_value[len(labels):], sigma[len(labels):], functions.measured.copy(),
                       functions.prior_sigma.copy(), coefficients, coefficient_sigma, iterations, float(r @ r),
                       float(r[:data_rows] @ r[:data_rows]), data_rows - len(labels))


def rotation_vector(C: np.ndarray) -> np.ndarray:
    """phi with C = exp(-[phi x]) for a passive rotation matrix C (the frame turned by phi): for small
    angles C ~ I - [phi x]."""
    C = np.asarray(C, float)
    angle = np.arccos(np.clip((np.trace(C) - 1) / 2, -1.0, 1.0))
    skew = (C - C.T) / 2  # = -sin(angle) [u x]
    axis_sin = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    factor = 1.0 if angle < 1e-12 else angle / np.sin(angle)
    return -axis_sin * factor


def skew(vector: np.ndarray) -> np.ndarray:
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


__all__ = ["StationFunctions", "Bins", "bins_from_segments", "analyse", "IdentifiabilityReport",
           "StationParameterFinding", "estimate_jointly", "JointResult", "rotation_vector", "skew", "AXES"]
