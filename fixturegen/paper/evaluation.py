"""The paper's evaluation, as reusable pieces (docs/evaluation.md): Fig. 8 analytic values, Table 1 MAE,
Table 2 alignment with an azimuth error, and offline navigation against truth (Fig. 9).

"Compensated" always means references computed with the fixture's measured deviations, "uncompensated"
with zero deviations (segments.reference_models). Everything is SI inside; the report converts.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from .. import earth
from ..navigation.alignment import FineAlignment, fine_alignment, misalignment_between
from ..calibration.estimator import CalibrationModel, CalibrationResult, accumulate, solve
from ..calibration.imu_model import DEG_PER_HOUR, MICRO_G, ImuModel
from ..navigation.strapdown import InitialState, NavigationResult, navigate
from ..model.plan import Plan, TestSpec
from ..calibration.reference import ReferenceModel
from ..calibration.segments import model_turns, reference_models, segments, variant_segments
from ..calibration.simulate import Truth, simulate, true_reference_models
from ..units import ARCMIN
from ..navigation.vibration import VibrationRecord, corrected_increments, imu_increments
from ..derivation.derive import derive_mounting

#: The default calibration model of the evaluation: full 9-term K for both triads, gyro g-sensitivity G
#: (the shipped truths have G; only paper_special45_k2 has an accelerometer K2, and Fig. 9 adds it).
EVALUATION_MODEL = CalibrationModel(gyroscope_G=True)


# --- plans -----------------------------------------------------------------------------------------

def shortened_plan(plan: Plan, static_s: float, rate_deg_s: float = 90.0) -> Plan:
    """The same tests, faster (for CI): static tests last ``static_s``; rate tests turn at ``rate_deg_s``
    (sign kept), one whole turn where the plan gives turns, the same angle travel otherwise."""
    rate = math.radians(rate_deg_s)
    tests = []
    for test in plan.tests:
        if test.type == "static":
            tests.append(dataclasses.replace(test, duration_s=static_s))
        elif test.turns:
            tests.append(dataclasses.replace(test, rate_rad_s=math.copysign(rate, test.rate_rad_s), turns=1,
                                             duration_s=2.0 * math.pi / rate))
        else:
            travel = abs(test.rate_rad_s) * test.duration_s
            tests.append(dataclasses.replace(test, rate_rad_s=math.copysign(rate, test.rate_rad_s),
                                             duration_s=travel / rate))
    return dataclasses.replace(plan, tests=tests, name=f"{plan.name}_short")


def static_plan(plan: Plan, tilt: float, index: float, duration_s: float, test_id: int = 1) -> Plan:
    """A plan of one static test at (tilt, index) (rad) on the plan's station: an alignment record."""
    test = TestSpec(test_id, "static", tilt, index, duration_s, description="alignment")
    return dataclasses.replace(plan, tests=[test], name=f"{plan.name}_static")


# --- Fig. 8 ----------------------------------------------------------------------------------------

@dataclass
class AnalyticValues:
    """Reference accelerometer outputs of a plan's static tests (m/s^2): with the measured deviations
    (compensated) and with none (nominal fixture)."""

    test_ids: list[int]
    tilt: np.ndarray  # rad
    index: np.ndarray  # rad
    compensated: np.ndarray  # (n, 3)
    nominal: np.ndarray  # (n, 3)


def analytic_values(plan: Plan) -> AnalyticValues:
    """Fig. 8: the specific force an ideal INS reads in each static test, with and without the deviations."""
    static = [t for t in plan.tests if t.type == "static"]
    tilt = np.array([t.tilt for t in static])
    index = np.array([t.index for t in static])
    derivation = derive_mounting(plan)
    compensated, _ = ReferenceModel(derivation).static(tilt, index)
    nominal, _ = ReferenceModel(derivation, {}).static(tilt, index)
    return AnalyticValues([t.id for t in static], tilt, index, compensated, nominal)


# --- Table 1 ---------------------------------------------------------------------------------------

@dataclass
class CalibrationPair:
    """Calibrations of one recording with and without compensation, for one calibration model."""

    model: CalibrationModel
    compensated: CalibrationResult
    uncompensated: CalibrationResult

    def gyro_mae_deg_h(self) -> tuple[np.ndarray, np.ndarray]:
        """Table 1: MAE of the test-mean gyro residuals (deg/h), (compensated, uncompensated)."""
        return (self.compensated.mean_absolute_error()["gyroscope"] / DEG_PER_HOUR,
                self.uncompensated.mean_absolute_error()["gyroscope"] / DEG_PER_HOUR)

    def accel_mae_ug(self) -> tuple[np.ndarray, np.ndarray]:
        """Table 1: MAE of the test-mean accelerometer residuals (micro-g), (compensated, uncompensated)."""
        return (self.compensated.mean_absolute_error()["accelerometer"] / MICRO_G,
                self.uncompensated.mean_absolute_error()["accelerometer"] / MICRO_G)


def calibrate_both(plan: Plan, recording, model: CalibrationModel = EVALUATION_MODEL) -> CalibrationPair:
    """Calibrate a recording with compensated and uncompensated references."""
    return calibrate_models(plan, recording, {"": model}, reference_models(plan, "measured"),
                            reference_models(plan, "zero"))[""]


def calibrate_models(plan: Plan, recording, models: dict[str, CalibrationModel],
                     compensated: dict[str, ReferenceModel],
                     uncompensated: dict[str, ReferenceModel]) -> dict[str, CalibrationPair]:
    """Calibrate one recording under each error model, with two sets of references. The per-test
    statistics do not depend on the model, so each reference set is accumulated once; where the sets
    differ by a constant turn of the sensor frame (deviations of the fixture alone: segments.constant_turn),
    the second is the first turned inside the accumulation, not evaluated again."""
    tests, other_tests, turns = variant_segments(plan, recording, compensated, uncompensated,
                                                 model_turns(compensated, uncompensated))
    statistics = [[accumulate(s) for s in tests],
                  [accumulate(s, turn=(turns or {}).get(s.mounting)) for s in other_tests]]
    return {name: CalibrationPair(model, solve(statistics[0], model), solve(statistics[1], model))
            for name, model in models.items()}


def azimuth_references(plan: Plan, azimuth: float, deviations: str = "zero") -> dict[str, ReferenceModel]:
    """`segments.reference_models` with the table azimuth ``azimuth`` (rad) instead of the station's."""
    return {name: ReferenceModel(m.derivation, m.deviations, azimuth, m.mounting_rotation)
            for name, m in reference_models(plan, deviations).items()}


#: Column groups of a triad's Theta (3, 7): bias | K | K2 (accelerometer, diagonal) or G (gyroscope).
THETA_GROUPS = {"accelerometer": {"bias": slice(0, 1), "K": slice(1, 4), "K2": slice(4, 7)},
                "gyroscope": {"bias": slice(0, 1), "K": slice(1, 4), "G": slice(4, 7)}}


def coefficient_change(pair: CalibrationPair) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Uncompensated minus compensated coefficients, per triad and group (bias, K, K2/G): the change
    itself (SI, Theta layout) and in units of the compensated estimate's 1-sigma (0 where a coefficient
    is not estimated)."""
    out = {}
    for triad, groups in THETA_GROUPS.items():
        solution = pair.compensated.solutions[triad]
        change = pair.uncompensated.solutions[triad].theta - solution.theta
        sigma = np.zeros((3, 7))
        for entries, s in zip(pair.compensated.model.parameter_entry_sets(triad), solution.sigma):
            for i, j in entries:  # both entries of a shared symmetric-K coefficient
                sigma[i, j] = s
        in_sigma = np.divide(np.abs(change), sigma, out=np.zeros_like(change), where=sigma > 0)
        out[triad] = {group: {"change": change[:, cols], "sigmas": in_sigma[:, cols]}
                      for group, cols in groups.items()}
    return out


def correction_rotation(plan: Plan) -> np.ndarray:
    """``C_B^X`` of the plan's default mounting at the measured deviations (independent of tilt, index
    for the shipped fixtures): ``C_N^X(measured) C_N^B(nominal)^T`` at tilt = index = 0."""
    derivation = derive_mounting(plan)
    return ReferenceModel(derivation).dcm(0.0, 0.0)[0] @ ReferenceModel(derivation, {}).dcm(0.0, 0.0)[0].T


# --- alignment (Table 2) ---------------------------------------------------------------------------

@dataclass
class AlignmentOutcome:
    """A static record, calibrated with given coefficients and aligned.

    ``fine``: the fine alignment of the calibrated record; ``attitude_error``: its misalignment against
    the true ``C_N^B`` (rad, about N, E, D); ``gyro_residual``, ``accel_residual`` (body, rad/s and m/s^2):
    mean calibrated output minus the references of the *assumed* attitude (the table's, computed with
    the azimuth the engineer believes) -- the per-axis bias an alignment on the table reads.
    """

    fine: FineAlignment
    attitude_error: np.ndarray
    gyro_residual: np.ndarray
    accel_residual: np.ndarray


def align_with_coefficients(gyro_raw: np.ndarray, accel_raw: np.ndarray, coefficients: ImuModel,
                            c_n_b_true: np.ndarray, lat: float, height: float, gravity: float,
                            assumed: tuple | None = None) -> AlignmentOutcome:
    """Static record (raw rates) -> apply coefficients -> fine alignment, errors against truth.

    ``assumed`` = (omega_b, f_b): the references of the attitude the engineer assumes (default: the true
    attitude's). Rates in rad/s, specific force in m/s^2.
    """
    f, w = coefficients.apply(accel_raw, gyro_raw)
    fine = fine_alignment(w, f, lat, height, gravity)
    if assumed is None:
        g_n = np.array([0.0, 0.0, gravity])
        assumed = (c_n_b_true @ earth.earth_rate_ned(lat), -(c_n_b_true @ g_n))
    return AlignmentOutcome(fine, misalignment_between(c_n_b_true, fine.c_n_b),
                            w.mean(axis=0) - assumed[0], f.mean(axis=0) - assumed[1])


@dataclass
class AzimuthAlignment:
    """One alignment of Table 2: the same record against references with the true azimuth
    (compensated) and with the azimuth off by ``azimuth_error`` (uncompensated)."""

    seed: int
    compensated: AlignmentOutcome
    uncompensated: AlignmentOutcome


def table2_alignments(plan: Plan, truth: Truth, coefficients: ImuModel, seeds: list[int], tilt: float,
                      index: float, duration_s: float, azimuth_error: float = 18.0 * ARCMIN) -> list[AzimuthAlignment]:
    """Table 2: static alignments on the plan's station at (tilt, index), calibrated with ``coefficients``.

    Compensated: references with the true table azimuth; uncompensated: the azimuth off by
    ``azimuth_error`` (rad). Both with the measured fixture deviations. Each seed is one alignment (its own
    record, noise and bias-instability state).
    """
    one = static_plan(plan, tilt, index, duration_s)
    true_model = true_reference_models(one, truth)["default"]
    c_true = true_model.dcm(tilt, index)[0]
    site = plan.station.site
    lat, height, gravity = true_model.latitude, float(site.height), true_model.gravity
    out = []
    for seed in seeds:
        recording = simulate(one, truth, seed, progress=False)
        outcomes = []
        for error in (0.0, azimuth_error):
            assumed = ReferenceModel(derive_mounting(plan), None, true_model.azimuth + error)
            f_ref, w_ref = assumed.static(tilt, index)
            outcomes.append(align_with_coefficients(recording.gyr, recording.acc, coefficients, c_true, lat, height,
                                                    gravity, (w_ref[0], f_ref[0])))
        out.append(AzimuthAlignment(seed, *outcomes))
    return out


def axis_toward_index(model: ReferenceModel, tilt: float, axis: int, heading: float = math.pi / 2) -> float:
    """The index angle (rad, in [0, 2 pi)) at which body ``axis`` points at ``heading`` (rad from North;
    default East) at this tilt, for an axis that the index axis turns about the vertical (tilt 0 on
    the flat fixture: body y, z). From the model's own DCM: the heading of the axis is sampled every
    degree and refined by secant steps. Raises ValueError when the axis is not horizontal there."""
    grid = np.radians(np.arange(0.0, 360.0, 1.0))

    def direction(index):
        return model.dcm(np.full(np.size(index), tilt), np.atleast_1d(index))[:, axis, :]

    def miss(index):  # heading error of the axis, wrapped to (-pi, pi]
        d = direction(index)
        return np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - heading)))

    if np.max(np.abs(direction(grid)[:, 2])) > 1e-3:
        raise ValueError(f"body axis {'xyz'[axis]} is not horizontal at tilt {math.degrees(tilt):g} deg")
    a = float(grid[np.argmin(np.abs(miss(grid)))])
    b = a + math.radians(0.5)
    fa, fb = float(miss(a)[0]), float(miss(b)[0])
    for _ in range(8):
        if fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        fb = float(miss(b)[0])
    return b % (2.0 * math.pi)


# --- navigation (Fig. 9) ---------------------------------------------------------------------------

@dataclass
class NavigationErrors:
    """Navigation against truth: ``position`` (n+1, 3) m N, E, D and ``velocity`` (n+1, 3) m/s errors."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    label: str = ""

    @functools.cached_property
    def horizontal(self) -> np.ndarray:
        """Horizontal position error (m); kept, since the report and Fig. 9 read it several times."""
        return np.hypot(self.position[:, 0], self.position[:, 1])

    def decimated(self, step: int) -> "NavigationErrors":
        return NavigationErrors(self.time[::step], self.position[::step], self.velocity[::step], self.label)


def navigation_errors(result: NavigationResult, record: VibrationRecord, label: str = "") -> NavigationErrors:
    """Position and velocity error of a navigation of ``record`` against its truth."""
    position = result.position_error_ned() - (record.position_ned - record.position_ned[0])
    velocity = result.v_ned - record.velocity_ned
    return NavigationErrors(result.time, position, velocity, label)


def navigate_record(record: VibrationRecord, dtheta: np.ndarray, dv: np.ndarray,
                    initial: InitialState | None = None) -> NavigationResult:
    """Navigate increments of a record (height held), from the true state unless ``initial`` is given."""
    return navigate(initial or record.initial_state(), dtheta, dv, record.dt, increments=True,
                    gravity=record.gravity)


@dataclass
class NavigationRun:
    """Navigations of one record with several coefficient sets: label -> errors."""

    record: VibrationRecord
    imu_seed: int
    errors: dict[str, NavigationErrors] = field(default_factory=dict)


def navigate_with_coefficients(record: VibrationRecord, truth: Truth, imu_seed: int,
                               coefficients: dict[str, ImuModel],
                               initial: dict[str, InitialState] | None = None,
                               raw: tuple | None = None) -> NavigationRun:
    """Raw IMU increments of the record (truth's errors and noise, ``imu_seed``), corrected with each set
    of coefficients and navigated; errors against truth. ``initial``: per label, an initial state other
    than the true one (e.g. from a self-alignment). ``raw``: ``imu_increments(record, truth, imu_seed)``
    when the caller has it already (Fig. 9 uses each record's twice)."""
    dtheta_raw, dv_raw = raw if raw is not None else imu_increments(record, truth, imu_seed)
    run = NavigationRun(record, imu_seed)
    for label, model in coefficients.items():
        dtheta, dv = corrected_increments(model, dtheta_raw, dv_raw, record.dt)
        start = (initial or {}).get(label)
        run.errors[label] = navigation_errors(navigate_record(record, dtheta, dv, start), record, label)
    return run


def self_aligned_states(record: VibrationRecord, truth: Truth, imu_seed: int, coefficients: dict[str, ImuModel],
                        raw: tuple | None = None) -> dict[str, tuple[InitialState, np.ndarray]]:
    """Initial states from a fine alignment of a static record with each coefficient set, and the
    alignment's attitude error against the true case attitude (rad, N E D). ``raw`` as for
    ``navigate_with_coefficients``."""
    dtheta_raw, dv_raw = raw if raw is not None else imu_increments(record, truth, imu_seed)
    out = {}
    for label, model in coefficients.items():
        dtheta, dv = corrected_increments(model, dtheta_raw, dv_raw, record.dt)
        fine = fine_alignment(dtheta / record.dt, dv / record.dt, record.lat, record.height, record.gravity)
        state = InitialState(record.lat, record.lon, record.height, fine.c_n_b)
        out[label] = (state, misalignment_between(record.c_n_b(0), fine.c_n_b))
    return out


def schuler_tilt_position(tilt_ned: np.ndarray, gravity: float, lat: float, time: np.ndarray) -> np.ndarray:
    """Horizontal position error (N, E; m) of a navigator at rest whose specific force is resolved in a
    frame tilted by the small rotation ``tilt_ned`` (rad, about N, E, D): the acceleration error
    ``(-g e_E, g e_N)`` of a constant tilt through the Schuler loop, ``g e (1 - cos(w_s t)) / w_s^2``,
    ``w_s = sqrt(g / R)`` (coupling through the tilt's own growth ignored)."""
    r_n, r_e = earth.radii_of_curvature(lat)
    w_s = math.sqrt(gravity / math.sqrt(float(r_n) * float(r_e)))
    shape = (1.0 - np.cos(w_s * time)) / w_s**2
    return np.column_stack([-gravity * tilt_ned[1] * shape, gravity * tilt_ned[0] * shape])


__all__ = ["EVALUATION_MODEL", "shortened_plan", "static_plan", "AnalyticValues", "analytic_values",
           "CalibrationPair", "calibrate_both", "calibrate_models", "azimuth_references", "THETA_GROUPS",
           "coefficient_change", "correction_rotation", "axis_toward_index", "AlignmentOutcome", "align_with_coefficients",
           "AzimuthAlignment", "table2_alignments", "NavigationErrors", "navigation_errors", "navigate_record",
           "NavigationRun", "navigate_with_coefficients", "self_aligned_states", "schuler_tilt_position"]
