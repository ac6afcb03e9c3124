"""The estimator's input: per test, the samples and the reference values they should have read.

`segments(plan, recording, reference_model)` pairs every sample with the specific force and the
angular rate (earth + table) an ideal INS would sense there, in the INS frame (docs/calibration-data.md):

* table angles from the recording's encoders when it has them, else the plan's commanded angles
  along the test's sample grid (which starts at the test's first time stamp);
* rate tests with `turns` trimmed to exactly those whole turns, so that the earth-rate and gravity
  terms perpendicular to the turning axis average out;
* for recordings of increments (converted to rates), the reference is the mean over each sample's
  interval [t - dt, t], as the increment is; for rate outputs it is the value at t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..errors import FixtureError, Location
from ..quadrature import GL_NODES, GL_WEIGHTS
from ..model.plan import DEFAULT_MOUNTING, Plan, TestSpec
from .recording import Recording
from .reference import ReferenceModel

#: Encoder travel over whole turns may differ from the plan's by this much before it is an error.
TURN_TOLERANCE_RAD = math.radians(0.5)
#: A static test's encoder angles may differ from the plan's position by this much before it is an error.
STATIC_POSITION_TOLERANCE_RAD = math.radians(1.0)


@dataclass
class Segment:
    """One test's samples with their references; SI, INS frame. Fields after `w_ref` are extras."""

    test_id: int
    type: str  # "static" | "rate"
    axis: str | None  # "tilt" | "index" for rate tests
    time: np.ndarray  # (n,) s, the recording's time stamps
    acc: np.ndarray  # (n, 3) m/s^2, measured (rates; increments / dt)
    gyr: np.ndarray  # (n, 3) rad/s, measured
    f_ref: np.ndarray  # (n, 3) m/s^2, reference specific force
    w_ref: np.ndarray  # (n, 3) rad/s, reference angular rate, earth + table
    mounting: str = DEFAULT_MOUNTING
    rate_rad_s: float = 0.0  # signed table rate of a rate test
    tilt: np.ndarray | None = None  # (n,) rad, the table angles the references were computed at
    index: np.ndarray | None = None  # (for increments: at the end of each interval)
    from_encoders: bool = False
    trimmed: int = 0  # samples dropped after the whole turns
    duration_s: float = 0.0  # n * dt: the time the samples cover
    use: tuple[str, ...] = ("accelerometer", "gyroscope")  # the triads this test calibrates (plan `use:`)
    group: str | None = None  # the plan's noise group
    description: str = ""
    mean_only: bool = False  # only the test-mean references are known (a turn at an unknown rate profile)

    @property
    def n(self) -> int:
        return int(self.time.shape[0])


def reference_models(plan: Plan, deviations: str = "measured") -> dict[str, ReferenceModel]:
    """A ReferenceModel per mounting of the plan, for `segments`.

    `deviations="measured"`: each mounting's declared values (compensated calibration);
    `"zero"`: all deviations zero (no compensation). Mounting rotations are part of the test's
    design and always applied. For the true values of a simulation see simulate.true_reference_models.
    A compiled plan (calibration/compiled.py) brings both sets with it.
    """
    if deviations not in ("measured", "zero"):
        raise ValueError(f"deviations must be 'measured' or 'zero', got {deviations!r}")
    compiled = plan.__dict__.get("_compiled")
    if compiled is not None:
        return dict(compiled.reference_models[deviations])
    from ..derivation.derive import derive_mounting

    models = {}
    for name, mounting in plan.mountings.items():
        values = mounting.deviations if deviations == "measured" else {}
        rotation = mounting.rotation if mounting.rotation_chain else None
        models[name] = ReferenceModel(derive_mounting(plan, name), values, None, rotation)
    return models


def constant_turn(model: ReferenceModel, other: ReferenceModel, points: int = 64) -> np.ndarray | None:
    """R (3x3) such that `other`'s references are R times `model`'s at every table state, when the two
    differ by a constant turn of the sensor frame; None otherwise.

    Deviations of the fixture alone turn its body frame by the same rotation at every table angle (both
    shipped fixtures: docs/calibration.md, "Fixture compensation and the gauge"), so the references
    without them are R times those with them: specific force, earth rate and both table-rate axes alike.
    Table deviations (a turntable's axis errors) are not such a turn. Decided numerically, at `points`
    table states spread over whole turns of both axes (fixed, so every run decides alike): every output
    must agree to 1e-12 of its size, where a deviation of one arcsecond would show as 5e-6.
    """
    rng = np.random.default_rng(20261216)
    tilt, index = rng.uniform(-math.pi, math.pi, (2, points))
    first, second = model.dcm(tilt, index), other.dcm(tilt, index)
    turn = second[0] @ first[0].T

    def close(got: np.ndarray, want: np.ndarray) -> bool:
        return float(np.max(np.abs(got - want))) <= 1e-12 * max(float(np.max(np.abs(want))), 1e-300)

    vectors = [*zip(model.static(tilt, index), other.static(tilt, index)),
               (model.rates(tilt, index, 1.0, 0.0), other.rates(tilt, index, 1.0, 0.0)),
               (model.rates(tilt, index, 0.0, 1.0), other.rates(tilt, index, 0.0, 1.0))]
    if not close(turn @ first, second) or not all(close(mine @ turn.T, theirs) for mine, theirs in vectors):
        return None
    return turn


def turns_between(plan: Plan, kind: str, other: str) -> dict[str, np.ndarray | None]:
    """mounting -> constant_turn from `kind`'s references ("measured" | "zero") to `other`'s, every mounting.
    A compiled plan brings them decided (compiled.compile_plan)."""
    compiled = plan.__dict__.get("_compiled")
    if compiled is not None:
        return compiled.turns[(kind, other)]
    return model_turns(reference_models(plan, kind), reference_models(plan, other))


def model_turns(first: Mapping[str, ReferenceModel], second: Mapping[str, ReferenceModel]) -> dict[str, np.ndarray | None]:
    """mounting -> constant_turn from `first`'s references to `second`'s, every mounting of `first`."""
    return {name: constant_turn(first[name], second[name]) for name in first}


def variant_segments(plan: Plan, recording: Recording, references: Mapping[str, ReferenceModel],
                     other: Mapping[str, ReferenceModel], turns: Mapping[str, np.ndarray | None]):
    """The segments of a recording with two sets of references: (segments, other_segments, other_turns).

    Where `turns` (model_turns / turns_between from `references` to `other`) has a turn for every mounting
    the tests use, the other set is not evaluated again: `other_segments` are the same segments, and
    `other_turns` (mounting -> 3x3) turns their references inside the accumulation (accumulate's `turn`,
    calibrate's `reference_turns`). Otherwise the other set is evaluated and `other_turns` is None."""
    tests = segments(plan, recording, references)
    found = {t.mounting: turns.get(t.mounting) for t in tests}
    if all(turn is not None for turn in found.values()):
        return tests, tests, found
    return tests, segments(plan, recording, other), None


def _model_for(test: TestSpec, reference_model) -> ReferenceModel:
    name = test.mounting or DEFAULT_MOUNTING
    if isinstance(reference_model, ReferenceModel):
        if name != DEFAULT_MOUNTING:
            raise ValueError(f"test {test.id} uses mounting {name!r}: pass a mapping of ReferenceModels by "
                             "mounting, e.g. segments.reference_models(plan)")
        return reference_model
    if name not in reference_model:
        raise ValueError(f"no ReferenceModel for mounting {name!r} (test {test.id}); given: {', '.join(reference_model)}")
    return reference_model[name]


def _blocks(test_id: np.ndarray) -> dict[int, slice]:
    """Rows of each test id that occupies one contiguous block of rows (every test, in a recording
    read_recording checked), as slices."""
    test_id = np.asarray(test_id)
    if test_id.size == 0:
        return {}
    starts = np.concatenate(([0], np.flatnonzero(test_id[1:] != test_id[:-1]) + 1))
    stops = np.append(starts[1:], test_id.size)
    ids = [int(i) for i in test_id[starts]]
    counts: dict[int, int] = {}
    for i in ids:
        counts[i] = counts.get(i, 0) + 1
    return {i: slice(int(a), int(b)) for i, a, b in zip(ids, starts, stops) if counts[i] == 1}


def segments(plan: Plan, recording: Recording,
             reference_model: ReferenceModel | Mapping[str, ReferenceModel]) -> list[Segment]:
    """Every test of the recording, in recording order, as a Segment (see the module docstring).

    `reference_model`: one ReferenceModel (plans with a single mounting), or a mapping mounting name
    -> ReferenceModel such as `reference_models(plan)`. Raises FixtureError when a test is not in the
    plan, is shorter than its whole turns, or its encoders did not travel the plan's turns.
    """
    dt = recording.dt or plan.dt
    known = set(plan.test_ids)
    blocks = _blocks(recording.test_id)
    result = []
    for test_id in recording.test_ids:
        where = Location(recording.source or "recording", 0, 0, f"test {test_id}")
        if test_id not in known:
            raise FixtureError(where, f"test id {test_id} is not in plan {plan.name!r}",
                               "read the recording with the plan it was made with")
        test = plan.test(test_id)
        model = _model_for(test, reference_model)
        # A test's rows: a slice (views, no copies) where they are one block, as read_recording ensures.
        rows = blocks.get(test_id)
        if rows is None:
            rows = recording.rows_of(test_id)
        first = rows.start if isinstance(rows, slice) else rows[0]
        start = recording.first_time.get(test_id, float(recording.time[first]))
        trimmed = 0
        grid = None
        if (test.type == "rate" and test.turns) or not recording.has_encoders:
            # Position of each sample on the test's grid; the stamp of increments ends their interval.
            grid = np.round((recording.time[rows] - start) / dt).astype(np.int64)
        if test.type == "rate" and test.turns:
            needed = plan.n_samples(test)
            if grid[-1] + 1 < needed:
                raise FixtureError(where, f"test {test_id} has {grid[-1] + 1} samples, its {test.turns} whole "
                                   f"turn(s) at {math.degrees(test.rate_rad_s):g} deg/s need {needed}",
                                   "record the whole turns, or give the test a duration instead of turns")
            keep = grid < needed
            kept = int(keep.sum())
            trimmed = len(keep) - kept
            if isinstance(rows, slice) and keep[:kept].all():  # time increases: the whole turns come first
                rows, grid = slice(rows.start, rows.start + kept), grid[:kept]
            else:
                rows = (np.arange(rows.start, rows.stop) if isinstance(rows, slice) else rows)[keep]
                grid = grid[keep]
        mean_only = False
        if test.type == "turn":
            tilt, index, tilt_rate, index_rate, mean_only = _turn_states(test, recording, rows, dt, where)
        elif recording.has_encoders:
            tilt, index = recording.tilt[rows], recording.index[rows]
            tilt_rate, index_rate = plan.table_rates(test)
        else:
            tilt, index = plan.table_angles(test, (grid + (1 if recording.from_increments else 0)) * dt)
            tilt_rate, index_rate = plan.table_rates(test)
        if test.type == "static" and recording.has_encoders:
            _check_static_position(test, tilt, index, where)
        if test.type == "rate" and test.turns and recording.has_encoders:
            turning = tilt if test.axis == "tilt" else index
            travel = abs(turning[-1] - turning[0]) + abs(test.rate_rad_s) * dt
            if abs(travel - 2 * math.pi * test.turns) > TURN_TOLERANCE_RAD:
                raise FixtureError(where, f"the {test.axis} encoder travelled {math.degrees(travel):.4g} deg, "
                                   f"the plan's {test.turns} turn(s) are {360 * test.turns} deg",
                                   "check that the recording belongs to this plan (rates, turns, test ids)")
        if recording.from_increments and test.type == "rate" or (recording.from_increments and mean_only):
            # Mean over [t - dt, t]: nodes inside the interval, angle going back at the commanded rate.
            back = (1.0 - GL_NODES[None, :]) * dt
            node_tilt = (tilt[:, None] - tilt_rate * back).ravel()
            node_index = (index[:, None] - index_rate * back).ravel()
            f, w = model.motion(node_tilt, node_index, tilt_rate, index_rate)
            f_ref = np.einsum("nkj,k->nj", f.reshape(-1, 3, 3), GL_WEIGHTS)
            w_ref = np.einsum("nkj,k->nj", w.reshape(-1, 3, 3), GL_WEIGHTS)
        else:
            f_ref, w_ref = model.motion(tilt, index, tilt_rate, index_rate)
        time = recording.time[rows]
        result.append(Segment(test_id, test.type, test.axis, time, recording.acc[rows],
                              recording.gyr[rows], f_ref, w_ref, test.mounting or DEFAULT_MOUNTING,
                              test.rate_rad_s or 0.0, tilt, index, recording.has_encoders, trimmed,
                              len(time) * dt, test.use, test.group, test.description, mean_only))
        if not plan.station.models_earth_rate:  # earth_rate: false, or the azimuth unknown
            result[-1].w_ref = result[-1].w_ref - model.static(tilt, index)[1]
    return result


def _check_static_position(test: TestSpec, tilt: np.ndarray, index: np.ndarray, where: Location) -> None:
    """A static test's encoders must read the plan's position (to STATIC_POSITION_TOLERANCE_RAD, modulo whole
    turns): a recording of another plan, or tests swapped, would otherwise be calibrated against the
    encoders' angles under the wrong plan's names without a word."""
    for axis, angles, planned in (("tilt", tilt, test.tilt), ("index", index, test.index)):
        read = float(np.angle(np.mean(np.exp(1j * angles))))  # circular mean: 359.9 and 0.1 deg are one place
        off = math.remainder(read - planned, 2 * math.pi)
        if abs(off) > STATIC_POSITION_TOLERANCE_RAD:
            raise FixtureError(where, f"the {axis} encoder reads {_place_deg(read)} deg, the plan's "
                               f"static test {test.id} is at {_place_deg(planned)} deg",
                               "check that the recording belongs to this plan (test ids, positions, angle units)")


def _place_deg(angle: float) -> str:
    """A table position in degrees from 0 to 360 as a message shows it (359.999 is 0)."""
    return f"{round(math.degrees(angle), 2) % 360.0:.4g}"


def _turn_states(test: TestSpec, recording: Recording, rows, dt: float, where: Location):
    """(tilt, index, tilt_rate, index_rate, mean_only) of a turn test's samples.

    With encoders: the recorded angles, and the turning rate as their time derivative. Without: the
    profile is unknown, only the total angle; the samples are placed at a uniform rate over the recorded
    duration (n dt), which gives the test-mean references exactly (the table rate's mean is angle / T
    whatever the profile), and the estimator uses only the means (`mean_only`)."""
    time = recording.time[rows]
    n = time.shape[0]
    if recording.has_encoders:
        tilt, index = recording.tilt[rows], recording.index[rows]
        turning = tilt if test.axis == "tilt" else index
        rate = np.gradient(turning, time) if n > 1 else np.zeros(n)
        travel = turning[-1] - turning[0] + (rate[-1] * dt if n else 0.0)
        if abs(travel - test.angle_rad) > TURN_TOLERANCE_RAD + 0.02 * abs(test.angle_rad):
            raise FixtureError(where, f"the {test.axis} encoder travelled {math.degrees(travel):.4g} deg, the plan's "
                               f"turn is {math.degrees(test.angle_rad):.4g} deg",
                               "check the turn's angle and sign in the plan against the recording")
        zero = np.zeros(n)
        return tilt, index, (rate if test.axis == "tilt" else zero), (rate if test.axis == "index" else zero), False
    rate = test.angle_rad / (n * dt)  # the mean rate over the samples' span [t_0, t_0 + n dt)
    start = test.tilt if test.axis == "tilt" else test.index
    turning = start + rate * np.arange(n) * dt
    tilt = turning if test.axis == "tilt" else np.full(n, test.tilt)
    index = turning if test.axis == "index" else np.full(n, test.index)
    return tilt, index, (rate if test.axis == "tilt" else 0.0), (rate if test.axis == "index" else 0.0), True


__all__ = ["Segment", "segments", "reference_models", "constant_turn", "turns_between", "model_turns",
           "variant_segments"]
