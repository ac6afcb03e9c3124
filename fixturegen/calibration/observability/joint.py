"""The joint estimate: deviations and azimuth with the sensor coefficients, by Gauss-Newton on the bin
means (CasADi's exact Jacobian), with priors from the station file and sigmas that include the scatter
of the test means."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..estimator import (TRIADS, CalibrationModel, CalibrationResult, NoiseDensities, SegmentLike, solve, accumulate)
from ...units import ARCSEC

# --- reference functions ---------------------------------------------------------------------------
from .analysis import coefficient_labels, unobservable_parameters
from .bins import Bins, bins_from_segments
from .functions import PlanFunctions, StationFunctions, as_plan_functions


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
    #: station parameters nothing in the data depends on (analysis.unobservable_parameters), name -> why: held at
    #: the station's value by their prior, not estimated (their posterior is their prior)
    held: dict[str, str] = field(default_factory=dict)

    def text(self) -> str:
        lines = ["| parameter | measured (prior) | estimate | posterior sigma | prior sigma | shift / prior sigma |",
                 "|---|---|---|---|---|---|"]
        used = np.ones(len(self.parameter_names), bool) if self.prior_used is None else self.prior_used
        for name, p0, p, s, s0, u in zip(self.parameter_names, self.prior, self.parameters, self.parameter_sigma,
                                         self.prior_sigma, used):
            if name in self.held:
                lines.append(f"| {name} | {p0 / ARCSEC:.2f} arcsec | not estimated: held at the measured value | - | "
                             f"{s0 / ARCSEC:.3g} arcsec | - |")
                continue
            lines.append(f"| {name} | {p0 / ARCSEC:.2f} arcsec{'' if u else ' (not used)'} | {p / ARCSEC:.2f} arcsec | "
                         f"{s / ARCSEC:.3g} arcsec | {s0 / ARCSEC:.3g} arcsec | {(p - p0) / s0:+.2f} |")
        for name, why in self.held.items():
            lines.append(f"\n{name} is not estimated: {why}.")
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


class JointProblem:
    """The whitened residual vector of joint estimation and its CasADi Jacobian, for one set of bins
    (node states and mountings); the measured bin means are an input, so one problem serves many
    Monte Carlo draws. A station parameter nothing in the bins depends on (`held`, name -> why; e.g. the
    azimuth without the earth rate) keeps its prior whatever `prior_mask` says: without it the problem is
    singular there, and the pseudo-inverse would give it a sigma of zero."""

    def __init__(self, bins: Bins, functions: PlanFunctions, model: CalibrationModel, noise: NoiseDensities,
                 prior_mask: np.ndarray):
        import casadi as ca

        self.held = unobservable_parameters(functions, bins, model, noise)
        prior_mask = np.asarray(prior_mask, bool) | np.isin(functions.parameter_names, list(self.held))
        labels = coefficient_labels(model)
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
        merge, row_duration, row_keys = bins.residual_rows(self.order)
        if merge is not None:  # a mean_only test: its whitened test mean only (Bins.residual_rows)
            residual_acc = ca.mtimes(residual_acc, ca.DM(merge.T))
            residual_gyr = ca.mtimes(residual_gyr, ca.DM(merge.T))
        self.n_rows = len(row_keys)
        # The rows with data: a test that does not use a triad has none of that triad's (they are zero).
        used = use if merge is None else (use @ merge.T) > 0
        self.used_rows = int(3 * np.count_nonzero(used))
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
        self.data_rows = 6 * self.n_rows
        # Per triad, the (tests, 3 n_rows) map from its whitened residual rows (rows 3 b + axis, b a bin in
        # `order`, or a mean_only test) to each test's normalised mean residual per sensor axis:
        # sum_b sqrt(d_b) u_b / sqrt(T), T = sum_b d_b. Its rows are orthonormal (disjoint bins, sum_b d_b / T = 1).
        duration, keys = row_duration, row_keys
        tests = list(dict.fromkeys(keys))
        test_of = np.array([tests.index(k) for k in keys])
        total = np.bincount(test_of, weights=duration, minlength=len(tests))
        weight = np.sqrt(duration / total[test_of])
        aggregate = np.zeros((3 * len(tests), 3 * self.n_rows))
        for axis in range(3):
            aggregate[3 * test_of + axis, 3 * np.arange(self.n_rows) + axis] = weight
        self.test_means = aggregate
        self.n_tests = len(tests)

    def __call__(self, x, acc_mean, gyr_mean, prior):
        r, jac = self.evaluate(x, acc_mean[self.order].T, gyr_mean[self.order].T, prior)
        return np.asarray(r).ravel(), np.asarray(jac)


def prior_mask(functions: PlanFunctions, use_priors) -> np.ndarray:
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
                               problem: JointProblem | None = None) -> JointResult:
    """estimate_jointly on bin means (bins_from_segments, or drawn directly in a Monte Carlo).

    Starts from `coefficients` (estimator order, accelerometer then gyro; default zero) and `parameters`
    (default: the measured values). `problem`: a `JointProblem` of these bins to reuse."""
    functions = as_plan_functions(functions)
    if noise is None:
        raise ValueError("estimate_jointly_from_bins needs the noise densities")
    requested = prior_mask(functions, use_priors)
    problem = problem or JointProblem(bins, functions, model, noise, requested)
    held = problem.held
    mask = requested | np.isin(functions.parameter_names, list(held))
    labels = coefficient_labels(model)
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
                         iterations, float(r @ r), float(r[:data_rows] @ r[:data_rows]),
                         problem.used_rows - len(labels), mask,
                         scales, scatter, white_sigma[len(labels):], white_coefficient_sigma, held)
    return result


def _scatter_scales(problem: JointProblem, r: np.ndarray, jac: np.ndarray, covariance: np.ndarray):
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
    size = 3 * problem.n_rows
    for t, triad in enumerate(TRIADS):
        rows = slice(t * size, (t + 1) * size)
        means = problem.test_means @ r[rows]
        projected = problem.test_means @ jac[rows]
        dof = float(3 * problem.n_tests - np.einsum("ij,jk,ik->", projected, covariance, projected))
        chi2 = float(means @ means)
        scatter[triad] = (chi2, dof)
        scales[triad] = float(np.sqrt(chi2 / dof)) if dof >= 3 and chi2 > _chi_square_quantile(dof) else 1.0
    return scales, scatter


def _scaled_covariance(problem: JointProblem, jac: np.ndarray, covariance: np.ndarray,
                       scales: dict[str, float]) -> np.ndarray:
    """The covariance of the joint estimate when each triad's data have s_t times their white-noise sigma and the
    priors their own: the sandwich `C (sum_t s_t^2 J_t^T J_t + J_p^T J_p) C`, C the white-noise covariance (the
    estimate keeps its white-noise weights). Without priors and one scale s for both triads it is s^2 C; a prior
    is a measurement whose sigma the data's scatter does not change."""
    if all(s == 1.0 for s in scales.values()):
        return covariance
    size = 3 * problem.n_rows
    weight = np.ones(jac.shape[0])
    for t, triad in enumerate(TRIADS):
        weight[t * size:(t + 1) * size] = scales[triad] ** 2
    middle = jac.T @ (jac * weight[:, None])
    return covariance @ middle @ covariance
