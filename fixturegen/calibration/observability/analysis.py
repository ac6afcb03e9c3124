"""The identifiability report: the rank and null space of the design of (sensor coefficients, station
parameters) over the bins, which deviations are observable, absorbed, or unobservable, and why."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..estimator import (TRIADS, CalibrationModel, NoiseDensities, regressors)
from ...model.plan import DEFAULT_MOUNTING
from ...units import ARCSEC

# --- reference functions ---------------------------------------------------------------------------
from .bins import Bins
from .functions import PlanFunctions, StationFunctions, as_plan_functions, turn_axis


def coefficient_labels(model: CalibrationModel) -> list[tuple[str, str, tuple[tuple[int, int], ...]]]:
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
    """Whitened H (rows: residual rows x 6 sensor axes, columns: coefficients) and G (columns: station
    parameters), the bin-mean references (B, 3) f and w at `parameters`, and the bin-mean regressors
    (triad -> (B, 7)). The residual rows are the bins, a mean_only test's merged into one (Bins.residual_rows)."""
    functions = as_plan_functions(functions)
    shape = bins.node_tilt.shape
    f, w, df, dw = _node_references(functions, bins, parameters, jacobian=True)
    weight = bins.node_weight[..., None]
    mean_f, mean_w = (f * weight).sum(1), (w * weight).sum(1)
    mean_z = {triad: (regressors(triad, f.reshape(-1, 3), w.reshape(-1, 3)).reshape(shape + (7,))
                      * weight).sum(1) for triad in TRIADS}
    mean_d = {"accelerometer": (df * weight[..., None]).sum(1), "gyroscope": (dw * weight[..., None]).sum(1)}
    labels = coefficient_labels(model)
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
    H, Gp = _merged(bins, H), _merged(bins, Gp)
    return H.reshape(-1, len(labels)), Gp.reshape(-1, Gp.shape[-1]), mean_f, mean_w, mean_z


def _merged(bins: Bins, rows: np.ndarray) -> np.ndarray:
    """Whitened per-bin rows (B, ...) as the residual rows the data determine (Bins.residual_rows)."""
    merge = bins.residual_rows()[0]
    return rows if merge is None else np.tensordot(merge, rows, axes=1)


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
    #: Why nothing in the data depends on the parameter (its column of G is zero), when so: it is then left out
    #: of the rank and null space, and the joint estimate holds it at the station's value.
    unobservable_because: str = ""

    @property
    def verdict(self) -> str:
        if self.unobservable_because:
            return "unobservable, left out of the analysis"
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
            target = _merged(self.bins, np.hstack([unexplained["accelerometer"], unexplained["gyroscope"]]) * scale
                             ).reshape(-1)
            delta, *_ = np.linalg.lstsq(H, target, rcond=None)
        out, start = {}, 0
        for triad in TRIADS:
            size = len(self.model.parameter_names(triad))
            out[triad] = delta[start:start + size]
            start += size
        return out

    def text(self) -> str:
        analysed = [f.name for f in self.findings if not f.unobservable_because]
        left_out = [f.name for f in self.findings if f.unobservable_because]
        lines = [f"Identifiability: {len(self.coefficient_names)} sensor coefficients "
                 f"({_model_phrase(self.model)}) and station parameters {', '.join(analysed) or 'none'}"
                 + (f"; left out, as nothing in the data depends on them: {', '.join(left_out)}." if left_out else "."),
                 f"Rank of the whitened Jacobian: {self.rank} of {len(self.coefficient_names) + len(analysed)}.",
                 f"Tests per triad: {self.bins.triad_counts()}.", ""]
        multiple = len(self.functions.mountings) > 1
        if multiple:
            lines[1:1] = _mounting_lines(self.functions)
        for finding in self.findings:
            if finding.unobservable_because:
                lines.append(f"- {finding.name}: {finding.verdict}: {finding.unobservable_because}. It keeps the "
                             f"station's value (measured to {finding.prior_sigma / ARCSEC:.3g} arcsec); a joint "
                             "estimate holds it there.")
                continue
            top = ", ".join(f"{name} {value * ARCSEC:+.3g}/arcsec" for name, value in finding.absorbed_into[:4])
            crb = "inf" if not np.isfinite(finding.crb_sigma) else f"{finding.crb_sigma / ARCSEC:.3g} arcsec"
            joint = "inf" if not np.isfinite(finding.joint_sigma) else f"{finding.joint_sigma / ARCSEC:.3g} arcsec"
            lines.append(f"- {finding.name}: {finding.verdict}; {100 * finding.absorbed_fraction:.4g}% of its signature "
                         f"is explained by the coefficients ({top}); Cramer-Rao sigma {crb} alone, {joint} with every "
                         f"station parameter free (measured to {finding.prior_sigma / ARCSEC:.3g} arcsec).")
        azimuth = self.findings[-1]
        if not azimuth.unobservable_because and _earth_rate_omission(self.functions):
            lines.append(f"- Without the earth rate ({_earth_rate_omission(self.functions)}), {azimuth.name} reaches the "
                         "references only through the specific force: the station's chain turns the table about an "
                         "axis that is not the vertical (e.g. a base that is not level), so the accelerometers see "
                         f"{azimuth.name} only together with that tilt.")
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


def _unobservable(functions: PlanFunctions, G: np.ndarray) -> dict[str, str]:
    """Station parameters whose column of the whitened G is zero, i.e. nothing the tests measure depends on
    them, with why (name -> reason): the table azimuth when the references leave out the earth rate, or any
    parameter the tests' references happen not to depend on at the analysis point."""
    scale = np.abs(G).max(initial=0.0)
    hidden = {}
    for k, name in enumerate(functions.parameter_names):
        if np.abs(G[:, k]).max(initial=0.0) > 1e-12 * scale:
            continue
        if k == len(functions.parameter_names) - 1 and _earth_rate_omission(functions):
            hidden[name] = (f"{_earth_rate_omission(functions)}, so the references leave out the earth rate; "
                            "without it nothing the INS senses depends on the table azimuth: the gyros see only the "
                            "table's turns, the accelerometers only gravity, which lies along the axis the azimuth "
                            "turns the table about (the vertical, where the base is level)")
        else:
            hidden[name] = "no reference of the plan's tests depends on it at the analysis point"
    return hidden


def _earth_rate_omission(functions: PlanFunctions) -> str | None:
    """Station.earth_rate_omission of the plan's station (every mounting shares its site and azimuth)."""
    return next(iter(functions.mountings.values())).earth_rate_omission


def unobservable_parameters(functions: StationFunctions | PlanFunctions, bins: Bins, model: CalibrationModel,
                            noise: NoiseDensities, parameters: np.ndarray | None = None) -> dict[str, str]:
    """The station parameters nothing in these bins depends on at `parameters` (default: the measured
    values), name -> why; `analyse` leaves them out and the joint estimate holds them at their prior."""
    functions = as_plan_functions(functions)
    parameters = functions.measured if parameters is None else np.asarray(parameters, float)
    return _unobservable(functions, _bin_design(functions, bins, model, parameters, noise)[1])


def analyse(functions: StationFunctions, bins: Bins, model: CalibrationModel, noise: NoiseDensities,
            parameters: np.ndarray | None = None, tolerance: float = 1e-9) -> IdentifiabilityReport:
    """Rank, null space and absorption of the station parameters for a plan (its bins) and a model."""
    functions = as_plan_functions(functions)
    parameters = functions.measured if parameters is None else np.asarray(parameters, float)
    H, Gp, _, _, _ = _bin_design(functions, bins, model, parameters, noise)
    labels = coefficient_labels(model)
    coefficient_names = [f"{triad}.{name}" for triad, name, _ in labels]
    names = coefficient_names + functions.parameter_names
    hidden = _unobservable(functions, Gp)
    n_coefficients = len(coefficient_names)
    # The columns analysed: every coefficient and each station parameter something in the data depends on.
    columns = np.array([k for k, name in enumerate(names) if name not in hidden])
    J = np.hstack([H, Gp])[:, columns]
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    _, raw_singular, vt = np.linalg.svd(J / norms, full_matrices=False)
    singular = raw_singular / raw_singular[0]
    rank = int(np.sum(singular > tolerance ** 0.5))
    null_directions, null_vectors = [], []
    for part in vt[rank:]:
        vector = np.zeros(len(names))
        vector[columns] = part / norms  # back to physical units (per unit of each column's parameter)
        vector = vector / np.max(np.abs(vector))
        null_vectors.append(vector)
        order = np.argsort(-np.abs(vector))
        null_directions.append([(names[k], float(vector[k])) for k in order if abs(vector[k]) > 1e-3][:8])
    # Cramer-Rao covariance with every coefficient and station parameter free (no priors), on the
    # observable subspace: a parameter with a component in the null space has no finite sigma.
    observable_cov = (vt[:rank].T / raw_singular[:rank] ** 2) @ vt[:rank]
    null_basis = vt[rank:]
    absorption, *_ = np.linalg.lstsq(H, Gp, rcond=None)
    explained = H @ absorption
    findings = []
    for k, name in enumerate(functions.parameter_names):
        if name in hidden:
            findings.append(StationParameterFinding(name, "rad", 0.0, [], np.inf, float(functions.prior_sigma[k]),
                                                    np.inf, hidden[name]))
            continue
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
        column_index = int(np.flatnonzero(columns == n_coefficients + k)[0])
        in_null = np.linalg.norm(null_basis[:, column_index]) if null_basis.size else 0.0
        joint = np.inf if in_null > 1e-6 else float(np.sqrt(observable_cov[column_index, column_index])
                                                      / norms[column_index])
        findings.append(StationParameterFinding(name, "rad", float(fraction), into, float(crb),
                                                float(functions.prior_sigma[k]), joint))
    return IdentifiabilityReport(model, coefficient_names, functions.parameter_names, singular, rank,
                                 null_directions, findings, absorption, functions, bins, noise, null_vectors,
                                 parameters)


# --- joint estimation -------------------------------------------------------------------------------
