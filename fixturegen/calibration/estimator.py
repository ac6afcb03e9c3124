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

#: Forms of K (both triads): bias only, scale factors only, 6-term lower triangle, 6-term symmetric, all 9.
K_FORMS = ("none", "scale", "lower", "symmetric", "full")
#: Forms of the gyro g-sensitivity G: absent, its diagonal (each gyro sensitive to the force along its
#: own axis), all 9 terms.
G_FORMS = ("none", "diagonal", "full")


@dataclass(frozen=True)
class CalibrationModel:
    """Which coefficients are estimated.

    `*_K`: "full" -- 9 terms (3 scale factors, 6 misalignments); "lower" -- 6-term lower-triangular K,
    which ties the body frame to the triad (sensor x along body x, sensor y in the body xy plane), so
    the three rotation angles a full K would absorb are fixed and a fixture rotation becomes
    observable; "symmetric" -- K = K^T, the 6 non-orthogonality terms without the rotation part (one
    coefficient K_ij = K_ji shared by two sensor axes); "scale" -- the 3 scale factors; "none" -- bias
    only. `gyroscope_G`: "none", "diagonal" or "full" (False/True are read as "none"/"full").
    """

    accelerometer_K: str = "full"
    accelerometer_K2: bool = False
    gyroscope_K: str = "full"
    gyroscope_G: str = "none"

    def __post_init__(self):
        for name in ("accelerometer_K", "gyroscope_K"):
            if getattr(self, name) not in K_FORMS:
                raise CalibrationError(f"{name} must be one of {', '.join(K_FORMS)}, got {getattr(self, name)!r}")
        g_form = self.gyroscope_G
        if isinstance(g_form, (bool, np.bool_)):  # the older boolean option
            g_form = "full" if g_form else "none"
        if g_form not in G_FORMS:
            raise CalibrationError(f"gyroscope_G must be one of {', '.join(G_FORMS)}, got {self.gyroscope_G!r}")
        object.__setattr__(self, "gyroscope_G", g_form)
        if not isinstance(self.accelerometer_K2, (bool, np.bool_)):
            raise CalibrationError(f"accelerometer_K2 must be true or false, got {self.accelerometer_K2!r}")
        object.__setattr__(self, "accelerometer_K2", bool(self.accelerometer_K2))

    @property
    def has_G(self) -> bool:
        return self.gyroscope_G != "none"

    def k_form(self, triad: str) -> str:
        return self.accelerometer_K if triad == "accelerometer" else self.gyroscope_K

    def _k_entries(self, triad: str, axis: int) -> list[int]:
        """Columns j (1..3) of Theta row `axis` that hold an estimated K entry."""
        form = self.k_form(triad)
        if form in ("full", "symmetric"):
            return [1, 2, 3]
        if form == "lower":
            return [1 + j for j in range(axis + 1)]
        return [1 + axis] if form == "scale" else []

    def columns(self, triad: str, axis: int) -> list[int]:
        """The columns of z (the entries of row `axis` of Theta) that depend on estimated coefficients."""
        if triad == "accelerometer":
            third = [4 + axis] if self.accelerometer_K2 else []  # K2 multiplies this axis' own f_i^2
        else:
            third = {"none": [], "diagonal": [4 + axis], "full": [4, 5, 6]}[self.gyroscope_G]
        return [0] + self._k_entries(triad, axis) + third

    def parameter_entry_sets(self, triad: str) -> list[tuple[tuple[int, int], ...]]:
        """Per coefficient in vector order, the (row, column) entries of Theta it sets: one entry, or two
        for an off-diagonal coefficient of a symmetric K (K_ij = K_ji)."""
        symmetric = self.k_form(triad) == "symmetric"
        bias = [((i, 0),) for i in range(3)]
        k = [((i, j),) if not symmetric or i == j - 1 else ((i, j), (j - 1, i + 1))
             for i in range(3) for j in self._k_entries(triad, i) if not symmetric or j - 1 >= i]
        third = [((i, j),) for i in range(3) for j in self.columns(triad, i) if j >= 4]
        return bias + k + third

    def parameter_entries(self, triad: str) -> list[tuple[int, int]]:
        """(row, column of Theta) of each coefficient, in the order of `parameter_names` (the first
        entry of a shared symmetric coefficient: its upper-triangle position)."""
        return [entries[0] for entries in self.parameter_entry_sets(triad)]

    def basis(self, triad: str) -> np.ndarray:
        """B (21, p): the row-major 3x7 Theta of coefficient vector `values` is (B @ values).reshape(3, 7)."""
        sets = self.parameter_entry_sets(triad)
        out = np.zeros((21, len(sets)))
        for k, entries in enumerate(sets):
            for i, j in entries:
                out[7 * i + j, k] = 1.0
        return out

    def parameter_names(self, triad: str) -> list[str]:
        """Names of the triad's estimated coefficients in vector order: bias(3), K (row-major), K2 or G."""
        names = []
        for i, j in self.parameter_entries(triad):
            if j == 0:
                names.append(f"bias_{AXES[i]}")
            elif j <= 3:
                names.append(f"K_{AXES[i]}{AXES[j - 1]}")
            elif triad == "accelerometer":
                names.append(f"K2_{AXES[i]}")
            else:
                names.append(f"G_{AXES[i]}{AXES[j - 4]}")
        return names

    def to_dict(self) -> dict:
        return {"accelerometer_K": self.accelerometer_K, "accelerometer_K2": self.accelerometer_K2,
                "gyroscope_K": self.gyroscope_K, "gyroscope_G": self.gyroscope_G}

    @classmethod
    def from_options(cls, *layers: dict) -> "CalibrationModel":
        """The model of option layers, later ones winning where they give a value (not None): e.g. the
        plan's `model:` section, then the command line."""
        options = {}
        for layer in layers:
            options.update({k: v for k, v in layer.items() if v is not None})
        return cls(**options)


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
    #: The plan's noise group of the test (its weights pool the group's noise; its scatter is tested with
    #: the group's); None: the test's own noise, scatter tested with the tests of its type.
    group: str | None = None
    use: tuple[str, ...] = TRIADS  # the triads the test calibrates
    #: Only the test's mean references are known (a turn at an unknown rate profile): the sums hold the
    #: mean regressors, and the test's noise level is taken from the other tests.
    mean_only: bool = False
    description: str = ""

    @property
    def n(self) -> int:
        return self.triads["accelerometer"].n

    @property
    def name(self) -> str:
        return f"test {self.test_id}" + (f" ({self.description})" if self.description else "")

    @property
    def scatter_group(self) -> str:
        return self.group or self.type

    @property
    def sample_rate(self) -> float:
        return self.n / self.duration


#: Columns of the joint block [1, f, f*f, w, acc - f, gyr - w] (16) that make each triad's [z, e].
_JOINT_COLUMNS = {"accelerometer": [0, 1, 2, 3, 4, 5, 6, 10, 11, 12], "gyroscope": [0, 7, 8, 9, 1, 2, 3, 13, 14, 15]}


def accumulate(segment: SegmentLike, block: int = 4096, turn: np.ndarray | None = None) -> TestStatistics:
    """The sufficient statistics of one segment, accumulated in blocks of `block` samples.

    Per block the 16 distinct columns of both triads' [z, e] -- 1, f, f*f, w, acc - f, gyr - w -- are
    built as the rows of a buffer that stays in cache (contiguous rows: 2x faster than a row-major
    [z, e] here), and one Gram product per block gives S_zz, S_ze and S_ee of both triads together;
    a row at a time this is the embedded C loop. `turn` (3x3): use `turn @ f_ref` and `turn @ w_ref` as the
    references, turned block by block (the other variant of segments.constant_turn, without a copy).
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
        if turn is not None:
            f, w = turn @ f, turn @ w
        c = columns[:, :part.stop - part.start]
        c[1:4] = f
        np.multiply(f, f, out=c[4:7])
        c[7:10] = w
        np.subtract(acc_all[:, part], f, out=c[10:13])
        np.subtract(gyr_all[:, part], w, out=c[13:16])
        gram += c @ c.T
    grams = {triad: gram[np.ix_(index, index)] for triad, index in _JOINT_COLUMNS.items()}
    stats = {triad: TriadStatistics(n, g[:7, :7].copy(), g[:7, 7:].copy(), g[7:, 7:].copy()) for triad, g in grams.items()}
    mean_only = bool(getattr(segment, "mean_only", False))
    if mean_only:  # sum z z^T, sum z e^T of the test means: n zbar zbar^T, n zbar ebar^T (S_ee as measured)
        for triad_stats in stats.values():
            mean_z, mean_e = triad_stats.mean_z, triad_stats.mean_e
            triad_stats.S_zz, triad_stats.S_ze = n * np.outer(mean_z, mean_z), n * np.outer(mean_z, mean_e)
    use = tuple(getattr(segment, "use", None) or TRIADS)
    period = (time[-1] - time[0]) / (n - 1)
    return TestStatistics(int(segment.test_id), str(segment.type), segment.axis, float(time[-1] - time[0] + period),
                          stats, getattr(segment, "group", None), use, mean_only,
                          str(getattr(segment, "description", "") or ""))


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
    noise_source: str  # 'given' | 'residual' (pooled) | 'residual per test'
    #: (3,) factor applied to each sensor axis's sigmas because its test means scatter more than white
    #: noise explains (bias instability, unmodelled errors); 1 where they do not (see _scatter_scale).
    sigma_scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    #: (tests, 3) the noise density each test's weights assume (NaN where the test does not use the triad).
    test_density: np.ndarray | None = None
    #: Per scatter group and sensor axis: (group, axis, tests, chi^2, dof, scale) of the test-mean scatter test.
    scatter: list[tuple[str, int, int, float, float, float]] = field(default_factory=list)
    weights: np.ndarray | None = field(default=None, repr=False)  # (tests, 3) per-sample weights of the fit
    white_covariance: np.ndarray | None = field(default=None, repr=False)  # before scaling; None: not scaled

    @property
    def white_sigma(self) -> np.ndarray:
        """1-sigma from white noise alone (without the scatter scaling)."""
        return np.sqrt(np.diag(self.covariance if self.white_covariance is None else self.white_covariance))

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
    use: tuple[str, ...] = TRIADS
    mean_only: bool = False  # a turn test without encoders: its per-sample residuals include the unknown motion


@dataclass
class CalibrationResult:
    model: CalibrationModel
    solutions: dict[str, TriadSolution]
    residuals: list[TestResidual]
    statistics: list[TestStatistics] = field(repr=False, default_factory=list)
    #: Tests whose residual scatter is far beyond their group's (see `flag_noisy_tests`).
    flags: list["NoisyTest"] = field(default_factory=list)

    def imu_model(self) -> ImuModel:
        acc, gyr = self.solutions["accelerometer"].theta, self.solutions["gyroscope"].theta
        return ImuModel(AccelerometerModel(acc[:, 0], acc[:, 1:4], np.diag(acc[:, 4:7]).copy() if self.model.accelerometer_K2 else None),
                        GyroModel(gyr[:, 0], gyr[:, 1:4], gyr[:, 4:7].copy() if self.model.has_G else None))

    def sigma_model(self, white: bool = False) -> dict:
        """1-sigma of each coefficient in the layout of ImuModel.to_dict (unestimated entries 0); `white`:
        from white noise alone, without the scaling for test means that scatter beyond it."""
        out = {}
        for triad in TRIADS:
            solution = self.solutions[triad]
            values = solution.white_sigma if white else solution.sigma
            sigma = (np.abs(self.model.basis(triad)) @ values).reshape(3, 7)  # shared entries: same sigma
            part = {"bias": sigma[:, 0].tolist(), "K": sigma[:, 1:4].tolist()}
            if triad == "accelerometer" and self.model.accelerometer_K2:
                part["K2"] = np.diag(sigma[:, 4:7]).tolist()
            if triad == "gyroscope" and self.model.has_G:
                part["G"] = sigma[:, 4:7].tolist()
            out[triad] = part
        return out

    def mean_absolute_error(self) -> dict[str, np.ndarray]:
        """Per triad, per sensor axis: mean over tests of |test-mean residual| (the paper's Table 1)."""
        return {triad: np.mean([np.abs(r.mean[triad]) for r in self.residuals if triad in r.use], axis=0)
                for triad in TRIADS}

    def residual_rms(self) -> dict[str, np.ndarray]:
        """Per triad, per sensor axis: RMS over all samples of the residual (of the tests that use the triad and
        whose per-sample references are known)."""
        out = {}
        for triad in TRIADS:
            users = [r for r in self.residuals if triad in r.use and not r.mean_only]
            out[triad] = np.sqrt(sum(r.n * r.rms[triad] ** 2 for r in users) / sum(r.n for r in users))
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


@dataclass(frozen=True)
class _TriadStack:
    """One triad's sums of every test, stacked along a first axis of tests: the solver works on these
    arrays at once instead of test by test (the same sums; only the order of the additions differs)."""

    n: np.ndarray  # (tests,)
    S_zz: np.ndarray  # (tests, 7, 7)
    S_ze: np.ndarray  # (tests, 7, 3)
    S_ee_diagonal: np.ndarray  # (tests, 3)

    @classmethod
    def of(cls, statistics: Sequence[TestStatistics], triad: str) -> "_TriadStack":
        sums = [s.triads[triad] for s in statistics]
        return cls(np.array([t.n for t in sums], dtype=float), np.array([t.S_zz for t in sums]),
                   np.array([t.S_ze for t in sums]), np.array([np.diag(t.S_ee) for t in sums]))

    @property
    def mean_z(self) -> np.ndarray:
        return self.S_zz[:, 0] / self.n[:, None]  # z[0] == 1: the first row of S_zz is sum z

    @property
    def mean_e(self) -> np.ndarray:
        return self.S_ze[:, 0] / self.n[:, None]

    def residual_sum_of_squares(self, theta: np.ndarray) -> np.ndarray:
        """(tests, 3): per test and sensor axis the sum over samples of (e - Theta z)^2, from the sums alone."""
        return (self.S_ee_diagonal - 2 * np.einsum("ij,tji->ti", theta, self.S_ze)
                + np.einsum("ij,tjk,ik->ti", theta, self.S_zz, theta))

    def mean_residual(self, theta: np.ndarray) -> np.ndarray:
        """(tests, 3): each test's mean of e - Theta z."""
        return self.mean_e - self.mean_z @ theta.T


def _normal_equations(stack: _TriadStack, basis: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triad's normal equations in its coefficients: B^T A B, B^T r, with A (21x21) block diagonal per
    sensor axis i, A_i = sum_t w_ti S_zz, r_i = sum_t w_ti S_ze[:, i] (weights per test and axis, (tests, 3)),
    and B the model's basis (a shared symmetric-K coefficient adds two sensor axes' equations)."""
    matrix, rhs = np.zeros((21, 21)), np.zeros(21)
    for axis in range(3):
        rows = slice(7 * axis, 7 * axis + 7)
        matrix[rows, rows] = np.tensordot(weights[:, axis], stack.S_zz, 1)
        rhs[rows] = weights[:, axis] @ stack.S_ze[:, :, axis]
    return basis.T @ matrix @ basis, basis.T @ rhs


def _solve_triad(stack: _TriadStack, triad: str, model: CalibrationModel,
                 weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(values, covariance for unit-variance weights, Theta) of one triad's weighted least squares."""
    basis = model.basis(triad)
    matrix, rhs = _normal_equations(stack, basis, weights)
    values, covariance = _solve_spd(matrix, rhs, model.parameter_names(triad), triad)
    return values, covariance, (basis @ values).reshape(3, 7)


#: How weights are chosen when no noise densities are given: "tests" -- each test's own white-noise level
#: per sensor axis (pooled over a plan's noise group), "pooled" -- one level per sensor axis for all tests
#: (what the generated calibrators do).
WEIGHTINGS = ("tests", "pooled")


def _test_densities(statistics: Sequence[TestStatistics], stack: _TriadStack, triad: str, model: CalibrationModel,
                    rates: np.ndarray, used: np.ndarray, weighting: str) -> tuple[np.ndarray, np.ndarray]:
    """(tests, 3) noise density per test and sensor axis, and the (3,) summary density, both from the
    residuals of an equally weighted first solution."""
    unit = np.where(used, 1.0 / rates, 0.0)[:, None].repeat(3, axis=1)  # equal per second of data
    _, _, theta = _solve_triad(stack, triad, model, unit)
    rss = stack.residual_sum_of_squares(theta)
    if weighting == "pooled":
        # Squares scaled by 1/fs: their expectation is density^2 per sample, whatever the rate.
        pooled = (rss / rates[:, None])[used].sum(axis=0)
        dof = stack.n[used].sum() - np.array([len(model.columns(triad, i)) for i in range(3)])
        if np.any(dof <= 0):
            raise CalibrationError(f"{triad}: {dof.min():.0f} degrees of freedom left for the noise estimate")
        density = np.sqrt(pooled / dof)
        return np.where(used[:, None], density[None, :], np.nan), density
    # Within each test: the squares about the test's own mean residual, scaled by 1/fs so that their
    # expectation is density^2 per degree of freedom (n - 1). About the test's own mean: a shifted test
    # mean (bias instability) is not white noise.
    squares = np.maximum(rss - stack.n[:, None] * stack.mean_residual(theta) ** 2, 0.0) / rates[:, None]
    dof = stack.n - 1
    mean_only = np.array([s.mean_only for s in statistics])
    own = used & ~mean_only & (dof > 0)
    if not own.any():
        raise CalibrationError(f"{triad}: no test whose own samples give its noise level (only turn tests)")
    densities = np.full((len(statistics), 3), np.nan)
    densities[own] = np.sqrt(squares[own] / dof[own, None])
    groups = np.array([s.group for s in statistics], dtype=object)
    for group in {s.group for s, o in zip(statistics, own) if o and s.group is not None}:
        members = own & (groups == group)
        densities[members] = np.sqrt(squares[members].sum(axis=0) / dof[members].sum())
    summary = np.sqrt(squares[own].sum(axis=0) / dof[own].sum())
    # Tests that cannot measure their own noise (turns at an unknown rate profile) get the median level of
    # those that can: their samples vary with the motion, their mean does not.
    borrowed = used & ~own
    densities[borrowed] = np.median(densities[own], axis=0)
    # Noise-free data (a simulation without noise): the levels are rounding errors, meaningless as weights;
    # such an axis is weighted equally per second of data, as with pooled weights.
    signal = np.sqrt(stack.S_ee_diagonal[used].sum(axis=0) / stack.n[used].sum())
    # Below 1e-6 of the signal: no sensor is that quiet relative to its own errors; rounding and model residue.
    rounding = 1e-6 * signal / np.sqrt(np.median(rates[used])) + 1e-150
    noise_free = summary <= rounding
    densities[:, noise_free] = np.maximum(summary, rounding)[noise_free]
    # A test far quieter than the others is suspect, not a reason for a huge weight: floor at 1/1000 of the pool.
    floor = 1e-3 * np.maximum(summary, rounding)
    densities = np.where(used[:, None], np.maximum(densities, floor), np.nan)
    return densities, summary


def solve(statistics: Sequence[TestStatistics], model: CalibrationModel = CalibrationModel(),
          noise: NoiseDensities | None = None, force: bool = False, weighting: str = "tests") -> CalibrationResult:
    """Weighted least squares of both triads from per-test statistics.

    Weights: per sample 1 / (density^2 * fs_t), fs_t the test's sample rate. Densities are given
    (`noise`), or estimated from the residuals of an equally weighted first solution: per test and sensor
    axis from its samples' scatter about the test's own mean (`weighting="tests"`, pooled over a plan's
    noise group; a turn test takes the median of the others), or one per sensor axis over all samples
    (`"pooled"`). A test calibrates only the triads in its `use`. The test means are then checked for
    scatter beyond white noise per scatter group (`_scatter_scale`), tests whose noise is far beyond their
    group's are flagged (`flag_noisy_tests`), and coefficients the plan cannot determine are refused (see
    `check_determined`) unless `force`.
    """
    statistics = list(statistics)
    if not statistics:
        raise CalibrationError("no tests to calibrate from")
    if weighting not in WEIGHTINGS:
        raise CalibrationError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
    rates = np.array([s.sample_rate for s in statistics])
    stacks = {triad: _TriadStack.of(statistics, triad) for triad in TRIADS}
    solutions = {}
    for triad in TRIADS:
        names, entries = model.parameter_names(triad), model.parameter_entries(triad)
        used = np.array([triad in s.use for s in statistics])
        if not used.any():
            raise CalibrationError(f"no test uses the {triad} (plan `use:`)")
        if noise is not None:
            summary = noise.density(triad).copy()
            densities = np.where(used[:, None], summary[None, :], np.nan)
        else:
            densities, summary = _test_densities(statistics, stacks[triad], triad, model, rates, used, weighting)
        weights = np.where(used[:, None], 1.0 / (np.nan_to_num(densities, nan=1.0) ** 2 * rates[:, None]), 0.0)
        values, covariance, theta = _solve_triad(stacks[triad], triad, model, weights)
        solutions[triad] = TriadSolution(names, entries, values, covariance, theta, summary,
                                         "given" if noise is not None else
                                         ("residual" if weighting == "pooled" else "residual per test"),
                                         test_density=densities, weights=weights)
    residuals = _test_residuals(statistics, stacks, solutions)
    flags = flag_noisy_tests(statistics, solutions)
    for triad in TRIADS:
        # A flagged test's mean is off by its disturbance, not by the group's instability: left out of the test.
        excluded = {(f.index, f.axis) for f in flags if f.triad == triad}
        _scatter_scale(solutions[triad], residuals, statistics, stacks[triad], triad, model, excluded,
                       weighting == "pooled")
    result = CalibrationResult(model, solutions, residuals, statistics, flags)
    if not force:
        check_determined(result)
    return result


#: A test whose noise density on some sensor axis exceeds this multiple of its scatter group's median is
#: flagged (its own weights already keep it from inflating the others' sigmas).
NOISY_TEST_FACTOR = 3.0


@dataclass(frozen=True)
class NoisyTest:
    name: str  # 'test 7 (description)'
    index: int  # position in the statistics
    triad: str
    axis: int
    density: float  # its noise density
    group_median: float  # the median density of its scatter group

    def __str__(self) -> str:
        return (f"{self.name}: {self.triad} {AXES[self.axis]} noise {self.density / self.group_median:.1f}x its "
                "group's median")


def flag_noisy_tests(statistics: Sequence[TestStatistics], solutions: dict[str, "TriadSolution"]) -> list[NoisyTest]:
    """Tests whose own noise level is far beyond (NOISY_TEST_FACTOR) the median of their scatter group
    (groups of three tests or more; the median is robust: one disturbed test does not move it)."""
    flags = []
    for triad in TRIADS:
        densities = solutions[triad].test_density
        groups: dict[str, list[int]] = {}
        for k, s in enumerate(statistics):
            if triad in s.use and not s.mean_only:
                groups.setdefault(s.scatter_group, []).append(k)
        for members in groups.values():
            if len(members) < 3:
                continue
            median = np.median(densities[members], axis=0)
            for k in members:
                for axis in range(3):
                    if densities[k, axis] > NOISY_TEST_FACTOR * median[axis]:
                        flags.append(NoisyTest(statistics[k].name, k, triad, axis, float(densities[k, axis]),
                                               float(median[axis])))
    return flags


#: The magnitude a coefficient of a working INS is expected not to exceed (SI), by kind: a sigma above
#: it means the plan does not determine the coefficient (e.g. a gyro scale factor from the earth rate
#: alone). Generous bounds for MEMS-grade sensors, so that only an undetermined coefficient trips them.
EXPECTED_MAGNITUDE = {
    ("accelerometer", "bias"): 0.5,  # m/s^2, ~50 mg
    ("accelerometer", "K"): 0.05,  # 5 % scale factor, ~3 deg misalignment
    ("accelerometer", "K2"): 1e-3,  # 1/(m/s^2), ~1 % of full scale per g
    ("gyroscope", "bias"): 0.1,  # rad/s, ~6 deg/s
    ("gyroscope", "K"): 0.05,
    ("gyroscope", "G"): 1e-3,  # rad/s per m/s^2, ~0.56 deg/s per g
}


def undetermined(result: CalibrationResult) -> list[tuple[str, str, float, float]]:
    """(triad, coefficient, sigma, expected magnitude) of every coefficient whose sigma exceeds the
    magnitude expected of it (EXPECTED_MAGNITUDE)."""
    out = []
    for triad in TRIADS:
        solution = result.solutions[triad]
        for name, sigma in zip(solution.names, solution.sigma):
            bound = EXPECTED_MAGNITUDE[(triad, name.split("_")[0])]
            if not sigma <= bound:
                out.append((triad, name, float(sigma), bound))
    return out


def check_determined(result: CalibrationResult) -> None:
    """Raise CalibrationError naming each coefficient the plan does not determine (`undetermined`)."""
    found = undetermined(result)
    if found:
        listed = "; ".join(f"{triad} {name}: sigma {sigma:.3g} > {bound:g} (SI)" for triad, name, sigma, bound in found)
        raise CalibrationError(f"the plan does not determine {listed} (e.g. a gyro K with only the earth rate "
                               "turning the gyros)")


#: One-sided level of the chi-square test on the test means beyond which sigmas are scaled.
SCATTER_LEVEL_Z = 2.326  # the 99 % point of the standard normal


def _chi_square_quantile(dof: int, z: float = SCATTER_LEVEL_Z) -> float:
    """Wilson-Hilferty approximation of the chi-square quantile (accurate to ~1 % for dof >= 3)."""
    return dof * (1.0 - 2.0 / (9.0 * dof) + z * np.sqrt(2.0 / (9.0 * dof))) ** 3


def _scatter_scale(solution: TriadSolution, residuals: list, statistics: Sequence[TestStatistics],
                   stack: _TriadStack, triad: str, model: CalibrationModel,
                   excluded: set[tuple[int, int]] = frozenset(), pooled: bool = False) -> None:
    """Scale the sigmas where the test means of a scatter group scatter significantly more than white noise.

    White-noise weights give the Cramer-Rao sigma of the model, which is honest only if the noise is
    white. Bias instability moves each test's mean by more than its white-noise sigma, and longer
    dwells do not help (calibration-primer.md). Per scatter group (a plan's noise group, else the tests of
    one type) and sensor axis, the test means normalised by their white-noise sigma are chi-square with
    sum_t (1 - h_t) degrees of freedom, h_t the leverage of test t's mean in the fit. Where the group alone
    exceeds the 99 % point, or all groups together do and this group's chi^2 exceeds its dof, the group's
    tests count with s^2 = chi^2 / dof times their white-noise variance (the Birge ratio) in the
    covariance, C (sum_t s_t^2 I_t) C, C the white-noise covariance and I_t test t's information;
    coefficients do not change. One overall ratio would let a turbulent group inflate a quiet one's sigmas;
    the overall test keeps the power that small groups alone lack. Tests in `excluded` ((test, axis), the
    flagged ones) do not count: a one-off disturbance must not inflate every sigma. `pooled` (the pooled
    weighting, as the generated calibrators): all tests one group, tests - coefficients degrees of freedom.
    """
    basis = model.basis(triad)
    covariance = solution.covariance
    scales = np.ones((len(statistics), 3))
    groups: dict[str, list[int]] = {}
    for k, s in enumerate(statistics):
        if triad in s.use:
            groups.setdefault("all" if pooled else s.scatter_group, []).append(k)
    sets = model.parameter_entry_sets(triad)
    means = np.array([r.mean[triad] for r in residuals])  # (tests, 3)
    mean_sigmas = np.array([r.mean_sigma[triad] for r in residuals])
    counted = np.ones((len(statistics), 3), dtype=bool)
    for k, axis in excluded:
        counted[k, axis] = False
    members_of = {group: np.array(members) for group, members in groups.items()}
    for axis in range(3):
        rows = basis[7 * axis:7 * axis + 7]
        mean_regressors = stack.mean_z @ rows  # (tests, p)
        leverage = np.einsum("tp,pq,tq->t", mean_regressors, covariance, mean_regressors) / mean_sigmas[:, axis] ** 2
        normalised = (means[:, axis] / mean_sigmas[:, axis]) ** 2
        tested = {}
        for group, members in members_of.items():
            kept = members[counted[members, axis]]
            chi2, dof = float(normalised[kept].sum()), float((1.0 - leverage[kept]).sum())
            if pooled:
                dof = len(kept) - sum(any(i == axis for i, _ in entries) for entries in sets)
            tested[group] = (chi2, dof)
        total_chi2, total_dof = (sum(v[i] for v in tested.values()) for i in (0, 1))
        overall = total_dof >= 3 and total_chi2 > _chi_square_quantile(total_dof)
        for group, (chi2, dof) in tested.items():
            alone = dof >= 3 and chi2 > _chi_square_quantile(dof)
            scale = float(np.sqrt(chi2 / dof)) if (alone or (overall and dof >= 1 and chi2 > dof)) else 1.0
            solution.scatter.append((group, axis, len(groups[group]), chi2, dof, scale))
            scales[groups[group], axis] = scale
            solution.sigma_scale[axis] = max(solution.sigma_scale[axis], scale)
    if np.all(scales == 1.0):
        return
    middle = np.zeros_like(covariance)
    for axis in range(3):
        rows = basis[7 * axis:7 * axis + 7]
        middle += rows.T @ np.tensordot(solution.weights[:, axis] * scales[:, axis] ** 2, stack.S_zz, 1) @ rows
    solution.white_covariance = covariance
    solution.covariance = covariance @ middle @ covariance


def _test_residuals(statistics: Sequence[TestStatistics], stacks: dict[str, _TriadStack],
                    solutions: dict[str, TriadSolution]) -> list[TestResidual]:
    """Every test's residuals: mean, per-sample RMS and the mean's white-noise sigma, per triad."""
    durations = np.array([s.duration for s in statistics])
    mean, rms, mean_sigma = {}, {}, {}
    for triad in TRIADS:
        stack, solution = stacks[triad], solutions[triad]
        mean[triad] = stack.mean_residual(solution.theta)
        rms[triad] = np.sqrt(np.maximum(stack.residual_sum_of_squares(solution.theta), 0.0) / stack.n[:, None])
        # A test that does not fit the triad: its residual is shown against the triad's typical noise.
        used = np.array([triad in s.use for s in statistics])
        density = np.where(used[:, None], solution.test_density, solution.noise_density[None, :])
        mean_sigma[triad] = density / np.sqrt(durations)[:, None]
    return [TestResidual(s.test_id, s.type, s.axis, s.n, {t: mean[t][k] for t in TRIADS},
                         {t: rms[t][k] for t in TRIADS}, {t: mean_sigma[t][k] for t in TRIADS}, s.use, s.mean_only)
            for k, s in enumerate(statistics)]


def calibrate(segments: Iterable[SegmentLike], model: CalibrationModel = CalibrationModel(),
              noise: NoiseDensities | None = None, progress: bool | None = None,
              force: bool = False, weighting: str = "tests",
              reference_turns: dict | None = None) -> CalibrationResult:
    """Accumulate each segment's statistics and solve (the end-to-end estimator). `reference_turns`:
    mounting -> 3x3 turn of that mounting's references (accumulate's `turn`; segments.constant_turn)."""
    segments = list(segments)
    if progress is None:  # a bar only where someone waits: long recordings on a terminal
        import sys

        progress = sys.stderr.isatty() and sum(len(s.time) for s in segments) > 2_000_000
    if progress:
        from tqdm import tqdm

        segments = tqdm(segments, desc="accumulating tests", unit="test")
    turns = reference_turns or {}
    return solve([accumulate(segment, turn=turns.get(getattr(segment, "mounting", None))) for segment in segments],
                 model, noise, force, weighting)
