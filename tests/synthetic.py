"""A small, self-contained test-data generator for the estimator (not the project's simulator).

Per-sample data: table angles along a plan, references from the station's derived functions, outputs from
`ImuModel.forward` plus white noise. Per-test statistics: drawn directly with their exact distribution
(`StatisticsSimulator`), so that a Monte Carlo of hundreds of seeds costs milliseconds per seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from fixturegen.calibration.estimator import TRIADS, NoiseDensities, TestStatistics, TriadStatistics, regressors
from fixturegen.derivation.derive import derive_station
from fixturegen.calibration.observability import StationFunctions
from fixturegen.calibration.imu_model import DEG_PER_HOUR, MICRO_G, PPM, AccelerometerModel, GyroModel, ImuModel
from fixturegen.model.documents import load_station
from fixturegen.units import ARCSEC, DEG

G0 = 9.80665

#: Industrial-grade noise (calibration-primer.md): VRW 0.03 m/s/sqrt(h), ARW 0.05 deg/sqrt(h).
INDUSTRIAL_NOISE = NoiseDensities(accelerometer=[0.03 / 60] * 3, gyroscope=[0.05 * DEG / 60] * 3)


@dataclass(frozen=True)
class PlannedTest:
    test_id: int
    type: str  # 'static' | 'rate'
    axis: str | None  # 'tilt' | 'index' for rate tests
    tilt: float  # rad, start
    index: float  # rad, start
    rate: float  # rad/s about `axis` (0 for static)
    duration: float  # s


@dataclass
class SyntheticSegment:
    """Has the attributes of fixturegen.calibration.segments.Segment, plus the table angles per sample."""

    test_id: int
    type: str
    axis: str | None
    time: np.ndarray
    acc: np.ndarray
    gyr: np.ndarray
    f_ref: np.ndarray
    w_ref: np.ndarray
    tilt: np.ndarray = field(repr=False)
    index: np.ndarray = field(repr=False)


def plan_for(station: str, dwell: float = 60.0, rate_deg_s: float = 10.0, turns: int = 2) -> list[PlannedTest]:
    """Static positions putting every axis up and down, and whole-turn rate tests about both table axes in
    both directions at two index positions (so that three independent body directions turn)."""
    if station == "flat":
        positions = [(t, i) for t in (0, 90, 180, 270) for i in (0, 90, 180, 270)]
    else:
        positions = [(t, i) for t in (0, 45, 90) for i in range(0, 360, 45)]
    tests = [PlannedTest(k, "static", None, t * DEG, i * DEG, 0.0, dwell) for k, (t, i) in enumerate(positions)]
    duration = turns * 360.0 / rate_deg_s
    rates = [("tilt", 0, 0), ("tilt", 0, 90), ("index", 0, 0), ("index", 90, 0)]
    for axis, tilt, index in rates:
        for sign in (+1, -1):
            tests.append(PlannedTest(len(tests), "rate", axis, tilt * DEG, index * DEG, sign * rate_deg_s * DEG,
                                     duration))
    return tests


def typical_truth(with_K2: bool = True, with_G: bool = True, accelerometer_lower: bool = False) -> ImuModel:
    """An industrial-grade INS: biases, scale factors and misalignments of the primer's sizes.
    `accelerometer_lower`: the accelerometer K lower-triangular (the body frame tied to that triad)."""
    acc_K = np.diag([210, -150, 330]) * PPM + np.array([[0, 95, -60], [-40, 0, 120], [75, -110, 0]]) * ARCSEC
    if accelerometer_lower:
        acc_K = np.tril(acc_K)
    gyr_K = np.diag([120, -80, 260]) * PPM + (np.array([[0, -45, 30], [60, 0, -25], [-90, 140, 0]]) * ARCSEC)
    G = np.array([[0.8, -0.3, 0.2], [0.1, 1.1, -0.4], [-0.5, 0.25, 0.6]]) * DEG_PER_HOUR / G0
    return ImuModel(AccelerometerModel([420 * MICRO_G, -310 * MICRO_G, 650 * MICRO_G], acc_K,
                                       np.array([25, -15, 40]) * MICRO_G / G0 ** 2 if with_K2 else None),
                    GyroModel(np.array([2.1, -1.4, 3.3]) * DEG_PER_HOUR, gyr_K, G if with_G else None))


@lru_cache(maxsize=None)
def station_functions(name: str) -> StationFunctions:
    """The station's reference functions (cached: deriving and lambdifying takes ~0.3 s)."""
    return StationFunctions(derive_station(load_station(f"fixtures/stations/{name}.yaml")))


def table_states(test: PlannedTest, fs: float):
    """Per-sample time, tilt, index, tilt_rate, index_rate of one planned test."""
    n = int(round(test.duration * fs))
    time = np.arange(n) / fs
    tilt = np.full(n, test.tilt)
    index = np.full(n, test.index)
    tilt_rate = index_rate = 0.0
    if test.axis == "tilt":
        tilt, tilt_rate = test.tilt + test.rate * time, test.rate
    elif test.axis == "index":
        index, index_rate = test.index + test.rate * time, test.rate
    return time, tilt, index, tilt_rate, index_rate


def simulate_segments(functions: StationFunctions, plan: list[PlannedTest], truth: ImuModel,
                      noise: NoiseDensities | None, fs: float, rng: np.random.Generator,
                      true_parameters: np.ndarray | None = None,
                      used_parameters: np.ndarray | None = None) -> list[SyntheticSegment]:
    """Raw outputs from the true station (`true_parameters`, default: measured) and references from
    `used_parameters` (default: the same, i.e. compensated)."""
    true_parameters = functions.measured if true_parameters is None else true_parameters
    used_parameters = true_parameters if used_parameters is None else used_parameters
    segments = []
    for test in plan:
        time, tilt, index, tilt_rate, index_rate = table_states(test, fs)
        f_true, w_true = functions.references(tilt, index, tilt_rate, index_rate, true_parameters)
        f_ref, w_ref = functions.references(tilt, index, tilt_rate, index_rate, used_parameters)
        acc = truth.accelerometer.forward(f_true)
        gyr = truth.gyroscope.forward(w_true, f_true)
        if noise is not None:
            acc = acc + rng.standard_normal(acc.shape) * noise.accelerometer * np.sqrt(fs)
            gyr = gyr + rng.standard_normal(gyr.shape) * noise.gyroscope * np.sqrt(fs)
        segments.append(SyntheticSegment(test.test_id, test.type, test.axis, time, acc, gyr, f_ref, w_ref, tilt, index))
    return segments


class StatisticsSimulator:
    """Per-test sufficient statistics with exactly their distribution under white Gaussian noise.

    For one test and triad, with noise-free regressors z_k and noise-free targets e0_k, the sums are
    S_zz = sum z z^T, S_ze = sum z (e0 + n)^T, S_ee = sum (e0 + n)(e0 + n)^T. Project the noise (columns
    independent, standard deviation s_i) on the span of B = [z, e0]: its coefficients a (r x 3) are
    N(0, s_i^2) and sum B n^T = V_r sqrt(S_r) a; the rest of the noise gives an independent Wishart(n - r)
    matrix. Drawing a and the Wishart is all a Monte Carlo seed needs.
    """

    def __init__(self, functions: StationFunctions, plan: list[PlannedTest], truth: ImuModel, noise: NoiseDensities,
                 fs: float, true_parameters: np.ndarray | None = None, used_parameters: np.ndarray | None = None):
        self.noise, self.fs = noise, fs
        clean = simulate_segments(functions, plan, truth, None, fs, np.random.default_rng(0), true_parameters,
                                  used_parameters)
        self.tests = []
        for segment in clean:
            parts = {}
            for triad in TRIADS:
                z = regressors(triad, segment.f_ref, segment.w_ref)
                e0 = (segment.acc - segment.f_ref) if triad == "accelerometer" else (segment.gyr - segment.w_ref)
                basis = np.hstack([z, e0])
                gram = basis.T @ basis
                values, vectors = np.linalg.eigh(gram)
                keep = values > 1e-12 * values[-1]
                root = vectors[:, keep] * np.sqrt(values[keep])  # sum B n^T = root @ a
                parts[triad] = (gram, root, int(keep.sum()))
            self.tests.append((segment, parts))

    def draw(self, rng: np.random.Generator) -> list[TestStatistics]:
        out = []
        for segment, parts in self.tests:
            n = segment.time.shape[0]
            triads = {}
            for triad in TRIADS:
                gram, root, rank = parts[triad]
                sigma = self.noise.density(triad) * np.sqrt(self.fs)
                a = rng.standard_normal((rank, 3)) * sigma
                cross = root @ a  # (10, 3): sum z n^T over the first 7 rows, sum e0 n^T over the last 3
                wishart = _wishart(rng, n - rank, sigma)
                S_zz = gram[:7, :7]
                S_ze = gram[:7, 7:] + cross[:7]
                S_ee = gram[7:, 7:] + cross[7:] + cross[7:].T + a.T @ a + wishart
                triads[triad] = TriadStatistics(n, S_zz.copy(), S_ze, S_ee)
            out.append(TestStatistics(segment.test_id, segment.type, segment.axis, n / self.fs, triads))
        return out


def _wishart(rng: np.random.Generator, dof: int, sigma: np.ndarray) -> np.ndarray:
    """Wishart(dof, diag(sigma^2)) by the Bartlett decomposition."""
    factor = np.zeros((3, 3))
    for i in range(3):
        factor[i, i] = np.sqrt(rng.chisquare(dof - i))
        factor[i, :i] = rng.standard_normal(i)
    scaled = sigma[:, None] * factor
    return scaled @ scaled.T
