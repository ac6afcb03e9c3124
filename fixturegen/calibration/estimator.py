"""The calibration estimator: weighted linear least squares through per-test sufficient statistics.

Both triads are linear in their coefficients once the references are known (docs/calibration.md)::

    accelerometer:  e_a = f_meas - f     = Theta_a z_a,   z_a = [1, f, f*f]          (7)
    gyroscope:      e_g = w_meas - w     = Theta_g z_g,   z_g = [1, w, f]            (7)

with `Theta` the 3x7 matrix [bias | K | diag(K2)] or [bias | K | G] and `f`, `w` the per-sample
references in the body frame X. Per test and per triad the estimator keeps only fixed-size sums over
samples -- `n`, `S_zz = sum z z^T` (7x7), `S_ze = sum z e^T` (7x3), `S_ee = sum e e^T` (3x3) -- which
is everything weighted least squares needs (the same accumulator ports to an embedded C loop). The
noise of different sensor axes is independent, and each axis owns its own row of `Theta`, so the
normal equations fall apart into one small system per sensor axis, solved by Cholesky.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Protocol, Sequence

import numpy as np

from ..errors import UnplacedInputError
from .imu_model import AccelerometerModel, GyroModel, ImuModel

TRIADS = ("accelerometer", "gyroscope")
AXES = "xyz"
K_FORMS = ("full", "lower")


class CalibrationError(UnplacedInputError):
    """The data cannot determine the model (a rank problem), or the input is inconsistent."""


class SegmentLike(Protocol):
    """What the estimator reads from a segment (fixturegen.calibration.segments.Segment has these attributes)."""

    test_id: int
    type: str  # 'static' | 'rate'
    axis: str | None  # 'tilt' | 'index' | None
    time: np.ndarray  # (n,) s
    acc: np.ndarray  # (n, 3) m/s^2, raw accelerometer output
    gyr: np.ndarray  # (n, 3) rad/s, raw gyro output
    f_ref: np.ndarray  # (n, 3) m/s^2, reference specific force in X
    w_ref: np.ndarray  # (n, 3) rad/s, reference angular rate in X


# --- the model ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CalibrationModel:
    """Which coefficients are estimated.

    `*_K = "full"`: 9 terms (3 scale factors, 6 misalignments). `"lower"`: 6-term lower-triangular K, which
    ties the body frame to the triad (sensor x along body x, sensor y in the body xy plane): the three
    rotation angles a full K would absorb are then fixed, and a fixture rotation becomes observable.
    """

    accelerometer_K: str = "full"
    accelerometer_K2: bool = False
    gyroscope_K: str = "full"
    gyroscope_G: bool = False

    def __post_init__(self):
        for name in ("accelerometer_K", "gyroscope_K"):
            if getattr(self, name) not in K_FORMS:
                raise CalibrationError(f"{name} must be one of {K_FORMS}, got {getattr(self, name)!r}")

    def columns(self, triad: str, axis: int) -> list[int]:
        """The columns of z (the entries of row `axis` of Theta) estimated for one sensor axis."""
        k_form = self.accelerometer_K if triad == "accelerometer" else self.gyroscope_K
        k_columns = [1 + j for j in range(3) if k_form == "full" or j <= axis]
        if triad == "accelerometer":
            third = [4 + axis] if self.accelerometer_K2 else []  # K2 multiplies this axis' own f_i^2
        else:
            third = [4, 5, 6] if self.gyroscope_G else []  # G: all three components of f
        return [0] + k_columns + third

    def parameter_names(self, triad: str) -> list[str]:
        """Names of the triad's estimated coefficients in vector order: bias(3), K (row-major), K2 or G."""
        names = [f"bias_{a}" for a in AXES]
        names += [f"K_{AXES[i]}{AXES[j - 1]}" for i in range(3) for j in self.columns(triad, i) if 1 <= j <= 3]
        third = "K2" if triad == "accelerometer" else "G"
        if triad == "accelerometer":
            names += [f"K2_{AXES[i]}" for i in range(3) for j in self.columns(triad, i) if j >= 4]
        else:
            names += [f"G_{AXES[i]}{AXES[j - 4]}" for i in range(3) for j in self.columns(triad, i) if j >= 4]
        assert all(n.split("_")[0] in ("bias", "K", third) for n in names)
        return names

    def parameter_entries(self, triad: str) -> list[tuple[int, int]]:
        """(row, column of Theta) of each coefficient, in the order of `parameter_names`."""
        bias = [(i, 0) for i in range(3)]
        k = [(i, j) for i in range(3) for j in self.columns(triad, i) if 1 <= j <= 3]
        third = [(i, j) for i in range(3) for j in self.columns(triad, i) if j >= 4]
        return bias + k + third

    def to_dict(self) -> dict:
        return {"accelerometer_K": self.accelerometer_K, "accelerometer_K2": self.accelerometer_K2,
                "gyroscope_K": self.gyroscope_K, "gyroscope_G": self.gyroscope_G}


def regressors(triad: str, f: np.ndarray, w: np.ndarray) -> np.ndarray:
    """z for each sample (n, 7) from references f (n, 3) and w (n, 3)."""
    f = np.atleast_2d(f)
    ones = np.ones((f.shape[0], 1))
    if triad == "accelerometer":
        return np.hstack([ones, f, f * f])
    return np.hstack([ones, np.atleast_2d(w), f])


def theta_of(model: ImuModel, triad: str) -> np.ndarray:
    """The 3x7 coefficient matrix Theta of one triad of an ImuModel (absent K2/G are zero)."""
    theta = np.zeros((3, 7))
    if triad == "accelerometer":
        acc = model.accelerometer
        theta[:, 0], theta[:, 1:4] = acc.bias, acc.K
        if acc.K2 is not None:
            theta[:, 4:7] = np.diag(acc.K2)
    else:
        gyr = model.gyroscope
        theta[:, 0], theta[:, 1:4] = gyr.bias, gyr.K
        if gyr.G is not None:
            theta[:, 4:7] = gyr.G
    return theta


def parameter_vector(model: ImuModel, calibration_model: CalibrationModel, triad: str) -> np.ndarray:
    """An ImuModel's coefficients in the estimator's vector order (for comparisons with the truth)."""
    theta = theta_of(model, triad)
    return np.array([theta[i, j] for i, j in calibration_model.parameter_entries(triad)])


# --- the sufficient statistics ---------------------------------------------------------------------

@dataclass
class TriadStatistics:
    """Fixed-size sums over one test's samples for one triad: all weighted least squares needs."""

    n: int
    S_zz: np.ndarray  # (7, 7) sum z z^T
    S_ze: np.ndarray  # (7, 3) sum z e^T
    S_ee: np.ndarray  # (3, 3) sum e e^T

    @classmethod
    def zero(cls) -> "TriadStatistics":
        return cls(0, np.zeros((7, 7)), np.zeros((7, 3)), np.zeros((3, 3)))

    def add(self, z: np.ndarray, e: np.ndarray) -> None:
        """Accumulate samples z (m, 7), e (m, 3). One row at a time is the embedded C loop; blocks of
        rows are the same sums, added in numpy's order."""
        self.n += z.shape[0]
        self.S_zz += z.T @ z
        self.S_ze += z.T @ e
        self.S_ee += e.T @ e

    @property
    def mean_z(self) -> np.ndarray:
        return self.S_zz[0] / self.n  # z[0] == 1, so the first row of S_zz is sum z

    @property
    def mean_e(self) -> np.ndarray:
        return self.S_ze[0] / self.n


@dataclass
class TestStatistics:
    """One test's sufficient statistics for both triads, with what identifies the test."""

    test_id: int
    type: str
    axis: str | None
    duration: float  # s, from the first to the last sample plus one sample period
    triads: dict[str, TriadStatistics]

    @property
    def n(self) -> int:
        return self.triads["accelerometer"].n

    @property
    def sample_rate(self) -> float:
        return self.n / self.duration


#: Columns of the joint block [1, f, f*f, w, acc - f, gyr - w] (16) that make each triad's [z, e].
_JOINT_COLUMNS = {"accelerometer": [0, 1, 2, 3, 4, 5, 6, 10, 11, 12], "gyroscope": [0, 7, 8, 9, 1, 2, 3, 13, 14, 15]}


def accumulate(segment: SegmentLike, block: int = 4096) -> TestStatistics:
    """The sufficient statistics of one segment, accumulated in blocks of `block` samples.

    Per block the 16 distinct columns of both triads' [z, e] -- 1, f, f*f, w, acc - f, gyr - w -- are
    built as the rows of a buffer that stays in cache (contiguous rows: 2x faster than a row-major
    [z, e] here), and one Gram product per block gives S_zz, S_ze and S_ee of both triads together;
    a row at a time this is the embedded C loop.
    """
    time = np.asarray(segment.time, dtype=float)
    n = time.shape[0]
    if n < 2:
        raise CalibrationError(f"test {segment.test_id}: {n} sample(s); a test needs at least 2")
    arrays = {name: np.asarray(getattr(segment, name), dtype=float) for name in ("acc", "gyr", "f_ref", "w_ref")}
    for name, array in arrays.items():
        if array.shape != (n, 3):
            raise CalibrationError(f"test {segment.test_id}: {name} has shape {array.shape}, expected ({n}, 3)")
    f_all, w_all, acc_all, gyr_all = (arrays[name].T for name in ("f_ref", "w_ref", "acc", "gyr"))
    gram = np.zeros((16, 16))
    columns = np.empty((16, min(block, n)))
    columns[0] = 1.0
    for start in range(0, n, block):
        part = slice(start, min(n, start + block))
        f, w = f_all[:, part], w_all[:, part]
        c = columns[:, :part.stop - part.start]
        c[1:4] = f
        np.multiply(f, f, out=c[4:7])
        c[7:10] = w
        np.subtract(acc_all[:, part], f, out=c[10:13])
        np.subtract(gyr_all[:, part], w, out=c[13:16])
        gram += c @ c.T
    grams = {triad: gram[np.ix_(index, index)] for triad, index in _JOINT_COLUMNS.items()}
    stats = {triad: TriadStatistics(n, g[:7, :7].copy(), g[:7, 7:].copy(), g[7:, 7:].copy()) for triad, g in grams.items()}
    period = (time[-1] - time[0]) / (n - 1)
    return TestStatistics(int(segment.test_id), str(segment.type), segment.axis, float(time[-1] - time[0] + period),
                          stats)


# --- noise ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class NoiseDensities:
    """White-noise densities per sensor axis: accelerometer VRW in m/s/sqrt(s) (= m/s^2/sqrt(Hz)), gyro
    ARW in rad/sqrt(s). The per-sample standard deviation at sample rate fs is density * sqrt(fs)."""

    accelerometer: np.ndarray
    gyroscope: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "accelerometer", np.broadcast_to(np.asarray(self.accelerometer, float), (3,)).copy())
        object.__setattr__(self, "gyroscope", np.broadcast_to(np.asarray(self.gyroscope, float), (3,)).copy())

    def density(self, triad: str) -> np.ndarray:
        return self.accelerometer if triad == "accelerometer" else self.gyroscope


# --- the solution ---------------------------------------------------------------------------------

@dataclass
class TriadSolution:
    names: list[str]
    entries: list[tuple[int, int]]
    values: np.ndarray  # (p,) SI
    covariance: np.ndarray  # (p, p), SI^2
    theta: np.ndarray  # (3, 7) with the unestimated entries zero
    noise_density: np.ndarray  # (3,) the noise density the weights assume (given or estimated)
    noise_source: str  # 'given' | 'residual'
    #: (3,) factor applied to each sensor axis's sigmas because its test means scatter more than white
    #: noise explains (bias instability, unmodelled errors); 1 where they do not (see _scatter_scale).
    sigma_scale: np.ndarray = field(default_factory=lambda: np.ones(3))

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


@dataclass
class TestResidual:
    """One test's residuals after calibration, per sensor axis (SI)."""

    test_id: int
    type: str
    axis: str | None
    n: int
    mean: dict[str, np.ndarray]  # triad -> (3,) mean of (measured - model) over the test
    rms: dict[str, np.ndarray]  # triad -> (3,) per-sample RMS of (measured - model)
    mean_sigma: dict[str, np.ndarray]  # triad -> (3,) standard deviation of `mean` expected from white noise


@dataclass
class CalibrationResult:
    model: CalibrationModel
    solutions: dict[str, TriadSolution]
    residuals: list[TestResidual]
    statistics: list[TestStatistics] = field(repr=False, default_factory=list)

    def imu_model(self) -> ImuModel:
        acc, gyr = self.solutions["accelerometer"].theta, self.solutions["gyroscope"].theta
        return ImuModel(AccelerometerModel(acc[:, 0], acc[:, 1:4], np.diag(acc[:, 4:7]).copy() if self.model.accelerometer_K2 else None),
                        GyroModel(gyr[:, 0], gyr[:, 1:4], gyr[:, 4:7].copy() if self.model.gyroscope_G else None))

    def sigma_model(self) -> dict:
        """1-sigma of each coefficient in the layout of ImuModel.to_dict (unestimated entries 0)."""
        out = {}
        for triad in TRIADS:
            solution = self.solutions[triad]
            sigma = np.zeros((3, 7))
            for (i, j), s in zip(solution.entries, solution.sigma):
                sigma[i, j] = s
            part = {"bias": sigma[:, 0].tolist(), "K": sigma[:, 1:4].tolist()}
            if triad == "accelerometer" and self.model.accelerometer_K2:
                part["K2"] = np.diag(sigma[:, 4:7]).tolist()
            if triad == "gyroscope" and self.model.gyroscope_G:
                part["G"] = sigma[:, 4:7].tolist()
            out[triad] = part
        return out

    def mean_absolute_error(self) -> dict[str, np.ndarray]:
        """Per triad, per sensor axis: mean over tests of |test-mean residual| (the paper's Table 1)."""
        return {triad: np.mean([np.abs(r.mean[triad]) for r in self.residuals], axis=0) for triad in TRIADS}

    def residual_rms(self) -> dict[str, np.ndarray]:
        """Per triad, per sensor axis: RMS over all samples of the residual."""
        out = {}
        for triad in TRIADS:
            total = sum(r.n * r.rms[triad] ** 2 for r in self.residuals)
            out[triad] = np.sqrt(total / sum(r.n for r in self.residuals))
        return out


def _solve_spd(matrix: np.ndarray, rhs: np.ndarray, names: list[str], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Solve and invert a symmetric positive definite system by Cholesky, after Jacobi scaling (the
    columns mix a bias, forces ~10 m/s^2 and squares ~100 m^2/s^4; scaling keeps the factor accurate).
    Raises CalibrationError naming the parameter combination the data cannot determine."""
    scale = np.sqrt(np.diag(matrix))
    if np.any(scale == 0):
        missing = [n for n, s in zip(names, scale) if s == 0]
        raise CalibrationError(f"{what}: no test excites {', '.join(missing)}")
    scaled = matrix / np.outer(scale, scale)
    eigenvalues, vectors = np.linalg.eigh(scaled)
    if eigenvalues[0] < 1e-12 * eigenvalues[-1]:
        combination = vectors[:, 0]
        big = np.argsort(-np.abs(combination))[:4]
        terms = " ".join(f"{combination[k]:+.2f}*{names[k]}" for k in big if abs(combination[k]) > 0.05)
        raise CalibrationError(f"{what}: the plan cannot separate the coefficients; the combination "
                               f"{terms} is not observable (relative eigenvalue {eigenvalues[0] / eigenvalues[-1]:.1e})")
    factor = np.linalg.cholesky(scaled)
    identity = np.eye(len(scale))
    inverse_factor = np.linalg.solve(factor, identity)  # L^-1, triangular solve
    inverse = inverse_factor.T @ inverse_factor
    solution = inverse @ (rhs / scale) / scale
    covariance = inverse / np.outer(scale, scale)
    return solution, covariance


def _normal_equations(statistics: Sequence[TestStatistics], triad: str, axis: int, columns: list[int],
                      weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A = sum_t w_t S_zz[c, c], r = sum_t w_t S_ze[c, axis] over tests t (weights per test)."""
    index = np.ix_(columns, columns)
    matrix = sum(w * s.triads[triad].S_zz[index] for w, s in zip(weights, statistics))
    rhs = sum(w * s.triads[triad].S_ze[columns, axis] for w, s in zip(weights, statistics))
    return matrix, rhs


def _residual_sum_of_squares(stats: TriadStatistics, theta: np.ndarray) -> np.ndarray:
    """Per axis sum over samples of (e - Theta z)^2, from the sums alone."""
    return (np.diag(stats.S_ee) - 2 * np.einsum("ij,ji->i", theta, stats.S_ze)
            + np.einsum("ij,jk,ik->i", theta, stats.S_zz, theta))


def solve(statistics: Sequence[TestStatistics], model: CalibrationModel = CalibrationModel(),
          noise: NoiseDensities | None = None) -> CalibrationResult:
    """Weighted least squares of both triads from per-test statistics.

    Weights: per sample 1 / (density^2 * fs_t), fs_t the test's sample rate, from the given noise
    densities; without them the noise is estimated per sensor axis from the residual variance of an
    equally weighted first solution (one pass suffices: the weights are then constant per axis, and a
    constant weight does not change the solution, only the covariance).
    """
    statistics = list(statistics)
    if not statistics:
        raise CalibrationError("no tests to calibrate from")
    rates = np.array([s.sample_rate for s in statistics])
    solutions = {}
    for triad in TRIADS:
        names, entries = model.parameter_names(triad), model.parameter_entries(triad)
        theta = np.zeros((3, 7))
        blocks = []
        densities = np.zeros(3)
        for axis in range(3):
            columns = model.columns(triad, axis)
            axis_names = [n for n, (i, _) in zip(names, entries) if i == axis]
            what = f"{triad} axis {AXES[axis]}"
            if noise is not None:
                density = noise.density(triad)[axis]
                weights = 1.0 / (density ** 2 * rates)
                matrix, rhs = _normal_equations(statistics, triad, axis, columns, weights)
                values, covariance = _solve_spd(matrix, rhs, axis_names, what)
            else:
                # Equal weights (per second of data, so tests at other rates count by duration).
                unit = 1.0 / rates
                matrix, rhs = _normal_equations(statistics, triad, axis, columns, unit)
                values, unit_covariance = _solve_spd(matrix, rhs, axis_names, what)
                axis_theta = np.zeros((3, 7))
                axis_theta[axis, columns] = values
                # Squares scaled by 1/fs: their expectation is density^2 per sample, whatever the rate.
                rss = sum(_residual_sum_of_squares(s.triads[triad], axis_theta)[axis] / r
                          for s, r in zip(statistics, rates))
                dof = sum(s.n for s in statistics) - len(columns)
                if dof <= 0:
                    raise CalibrationError(f"{what}: {dof} degrees of freedom left for the noise estimate")
                density = np.sqrt(rss / dof)
                covariance = unit_covariance * density ** 2
            densities[axis] = density
            theta[axis, columns] = values
            blocks.append(covariance)
        covariance = _block_diagonal(blocks)
        # Reorder from axis-major (how the blocks were solved) to the documented vector order.
        axis_major = [(i, j) for i in range(3) for j in model.columns(triad, i)]
        order = [axis_major.index(entry) for entry in entries]
        covariance = covariance[np.ix_(order, order)]
        values = np.array([theta[i, j] for i, j in entries])
        solutions[triad] = TriadSolution(names, entries, values, covariance, theta, densities,
                                         "given" if noise is not None else "residual")
    residuals = [_test_residual(s, solutions) for s in statistics]
    for triad in TRIADS:
        _scatter_scale(solutions[triad], residuals, triad, model)
    return CalibrationResult(model, solutions, residuals, statistics)


#: One-sided level of the chi-square test on the test means beyond which sigmas are scaled.
SCATTER_LEVEL_Z = 2.326  # the 99 % point of the standard normal


def _chi_square_quantile(dof: int, z: float = SCATTER_LEVEL_Z) -> float:
    """Wilson-Hilferty approximation of the chi-square quantile (accurate to ~1 % for dof >= 3)."""
    return dof * (1.0 - 2.0 / (9.0 * dof) + z * np.sqrt(2.0 / (9.0 * dof))) ** 3


def _scatter_scale(solution: TriadSolution, residuals: list, triad: str, model: CalibrationModel) -> None:
    """Scale a sensor axis's sigmas when its test means scatter significantly more than white noise.

    White-noise weights give the Cramer-Rao sigma of the model, which is honest only if the noise is
    white. Bias instability moves each test's mean by more than its white-noise sigma, and longer
    dwells do not help (calibration-primer.md). The per-test mean residuals, normalised by their
    white-noise sigma, are then chi-square with (tests - parameters) degrees of freedom; when their
    sum exceeds the 99 % point, the axis's covariance is scaled by chi^2 / dof (the Birge ratio),
    so that its sigmas include the observed scatter. Coefficients do not change.
    """
    for axis in range(3):
        dof = len(residuals) - len(model.columns(triad, axis))
        if dof < 3:
            continue
        chi2 = sum(float(r.mean[triad][axis] / r.mean_sigma[triad][axis]) ** 2 for r in residuals)
        if chi2 > _chi_square_quantile(dof):
            scale = np.sqrt(chi2 / dof)
            solution.sigma_scale[axis] = scale
            rows = [k for k, (i, _) in enumerate(solution.entries) if i == axis]
            solution.covariance[rows, :] *= scale
            solution.covariance[:, rows] *= scale


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    size = sum(b.shape[0] for b in blocks)
    out = np.zeros((size, size))
    start = 0
    for b in blocks:
        out[start:start + b.shape[0], start:start + b.shape[0]] = b
        start += b.shape[0]
    return out


def _test_residual(stats: TestStatistics, solutions: dict[str, TriadSolution]) -> TestResidual:
    mean, rms, mean_sigma = {}, {}, {}
    for triad in TRIADS:
        s, theta = stats.triads[triad], solutions[triad].theta
        mean[triad] = s.mean_e - theta @ s.mean_z
        rms[triad] = np.sqrt(np.maximum(_residual_sum_of_squares(s, theta), 0.0) / s.n)
        mean_sigma[triad] = solutions[triad].noise_density / np.sqrt(stats.duration)
    return TestResidual(stats.test_id, stats.type, stats.axis, stats.n, mean, rms, mean_sigma)


def calibrate(segments: Iterable[SegmentLike], model: CalibrationModel = CalibrationModel(),
              noise: NoiseDensities | None = None, progress: bool | None = None) -> CalibrationResult:
    """Accumulate each segment's statistics and solve (the end-to-end estimator)."""
    segments = list(segments)
    if progress is None:  # a bar only where someone waits: long recordings on a terminal
        import sys

        progress = sys.stderr.isatty() and sum(len(s.time) for s in segments) > 2_000_000
    if progress:
        from tqdm import tqdm

        segments = tqdm(segments, desc="accumulating tests", unit="test")
    return solve([accumulate(segment) for segment in segments], model, noise)


def stacked_lstsq(segments: Iterable[SegmentLike], model: CalibrationModel = CalibrationModel(),
                  noise: NoiseDensities | None = None) -> dict[str, np.ndarray]:
    """The naive reference solution: every sample's regression row stacked, numpy `lstsq`, per triad.

    Used to check the sufficient-statistics path and as the benchmark's baseline; same weights.
    """
    segments = list(segments)
    out = {}
    for triad in TRIADS:
        rows, targets, rates = [], [], []
        for segment in segments:
            f, w = np.asarray(segment.f_ref, float), np.asarray(segment.w_ref, float)
            measured = np.asarray(segment.acc if triad == "accelerometer" else segment.gyr, float)
            rows.append(regressors(triad, f, w))
            targets.append(measured - (f if triad == "accelerometer" else w))
            time = np.asarray(segment.time, float)
            n = time.shape[0]
            rate = (n - 1) / (time[-1] - time[0])
            rates.append(np.full(n, rate))
        z, e, rate = np.vstack(rows), np.vstack(targets), np.concatenate(rates)
        theta = np.zeros((3, 7))
        for axis in range(3):
            columns = model.columns(triad, axis)
            weight = 1.0 / rate if noise is None else 1.0 / (noise.density(triad)[axis] ** 2 * rate)
            root = np.sqrt(weight)[:, None]
            values, *_ = np.linalg.lstsq(z[:, columns] * root, e[:, axis] * root[:, 0], rcond=None)
            theta[axis, columns] = values
        out[triad] = np.array([theta[i, j] for i, j in model.parameter_entries(triad)])
    return out
