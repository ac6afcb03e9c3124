"""Calibration test plans: which table positions and rates, for how long, at which sample rate.

A plan file (`kind: plan`, docs/test-plans.md) names a station, the INS sample rate, optional
mountings (the INS refitted, turned on the fixture, or on another fixture between tests) and a list
of tests. A *static* test holds the table at (tilt, index) for a duration; a *rate* test turns one
table axis at a constant signed rate, either for a duration or for whole turns, with the other axis
held at a fixed angle. Everything is SI inside: radians, rad/s, seconds, Hz.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..attitude import elementary_numeric
from ..errors import FixtureError, Location

# The documents, their YAML reader and sympy are imported by the loaders only: a plan's data classes must
# load without them, for the compiled plans of calibration (calibration/compiled.py, a pickle of these).
if TYPE_CHECKING:
    from .documents import Fixture, Station
    from .rotation import Rotation
    from .yamlio import Node

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0}
FREQUENCY_UNITS = {"Hz": 1.0, "kHz": 1e3}
RATE_UNITS = {"deg/s": math.pi / 180, "rad/s": 1.0, "deg/min": math.pi / 180 / 60, "deg/h": math.pi / 180 / 3600,
              "rpm": 2 * math.pi / 60}
TEST_TYPES = ("static", "rate", "turn")
TABLE_AXES = ("tilt", "index")
#: The mounting of tests that name none: the station's own fixture, as measured, INS as designed.
DEFAULT_MOUNTING = "default"
#: Whole turns must fill a whole number of samples to this relative tolerance (docs/test-plans.md).
_WHOLE_SAMPLES_TOLERANCE = 1e-6

_STATIC_KEYS = {"id", "type", "description", "tilt", "index", "duration", "mounting", "use", "group"}
#: What a test may calibrate (`use:`): the triads, by the names the estimator uses.
TRIAD_NAMES = ("accelerometer", "gyroscope")
_RATE_KEYS = _STATIC_KEYS | {"axis", "rate", "turns"}
#: A turn test: a total angle (whole `turns` or `angle`) about one axis at an unknown rate profile.
_TURN_KEYS = _STATIC_KEYS | {"axis", "turns", "angle"}


@dataclass(frozen=True)
class Mounting:
    """How the INS sits on the table in some tests: which fixture, its declared deviations, and an
    extra rotation of the INS on the fixture (`C_X^S`, sensor frame S; identity when not turned)."""

    name: str
    description: str
    fixture: Fixture
    deviations: dict[str, float]  # declared (measured) values, rad, every deviation of the fixture
    rotation_chain: tuple[Rotation, ...]
    location: Location | None = None
    #: Names of the deviations the plan declares for this mounting (a refitted fixture); empty: the
    #: fixture's own values, i.e. the same physical deviations as the default mounting on that fixture.
    declared: tuple[str, ...] = ()

    @cached_property
    def rotation(self) -> np.ndarray:
        """C_X^S: from the fixture's body frame X to the INS sensor frame S (3x3 float)."""
        rotation = np.eye(3)
        for step in self.rotation_chain:  # [r1, r2] gives R2 R1 (docs/conventions.md)
            rotation = elementary_numeric(step.axis, float(step.angle)) @ rotation
        return rotation


@dataclass(frozen=True)
class TestSpec:
    """One test. Angles in rad, rate in rad/s (signed: positive increases the table angle).

    For a rate test `tilt` and `index` are the angles at the start; the one of the turning axis then
    grows as `angle + rate * t`. `duration_s` is derived from `turns` when the plan gives turns.
    """

    __test__ = False  # not a pytest test class, despite the name

    id: int
    type: str
    tilt: float
    index: float
    duration_s: float
    axis: str | None = None
    rate_rad_s: float | None = None
    turns: int | None = None
    mounting: str | None = None
    description: str = ""
    location: Location | None = field(default=None, compare=False)
    use: tuple[str, ...] = TRIAD_NAMES  # the triads this test calibrates
    group: str | None = None  # noise group: tests that share a noise level and a scatter test
    #: A turn test's signed total angle (rad); its `rate_rad_s` is the nominal mean rate angle / duration.
    angle_rad: float | None = None

    @property
    def moves(self) -> bool:
        """The table turns during the test (a rate or a turn test)."""
        return self.type in ("rate", "turn")


@dataclass(frozen=True)
class Plan:
    name: str
    description: str
    station: Station
    sample_rate_hz: float
    tests: list[TestSpec]
    mountings: dict[str, Mounting]
    path: Path
    #: The plan's `model:` section: calibration-model options (CalibrationModel's field names).
    model_options: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return 1.0 / self.sample_rate_hz

    def test(self, test_id: int) -> TestSpec:
        for test in self.tests:
            if test.id == test_id:
                return test
        raise KeyError(f"plan {self.name!r} has no test {test_id}")

    @property
    def test_ids(self) -> list[int]:
        return [test.id for test in self.tests]

    def n_samples(self, test: TestSpec) -> int:
        """Samples of a test at the plan's rate: duration * rate, rounded (exact for whole turns)."""
        return int(round(test.duration_s * self.sample_rate_hz))

    def sample_times(self, test: TestSpec) -> np.ndarray:
        """Test-relative sample times t_k = k / sample_rate, k = 0 .. n-1 (s)."""
        return np.arange(self.n_samples(test)) / self.sample_rate_hz

    def table_angles(self, test: TestSpec, times: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Commanded (tilt, index) in rad at test-relative times (default: the sample times)."""
        t = self.sample_times(test) if times is None else np.asarray(times, dtype=float)
        tilt = np.full(t.shape, test.tilt)
        index = np.full(t.shape, test.index)
        if test.moves:  # a turn test: at its nominal mean rate (the recording's profile is unknown)
            turning = tilt if test.axis == "tilt" else index
            turning += test.rate_rad_s * t
        return tilt, index

    def table_rates(self, test: TestSpec) -> tuple[float, float]:
        """(tilt rate, index rate) in rad/s during the test."""
        if not test.moves:
            return 0.0, 0.0
        return (test.rate_rad_s, 0.0) if test.axis == "tilt" else (0.0, test.rate_rad_s)

    def mounting(self, name: str | None) -> Mounting:
        return self.mountings[name or DEFAULT_MOUNTING]

    def mounting_station(self, name: str | None) -> Station:
        """The station as seen by a mounting: same turntable, site and azimuth, the mounting's fixture."""
        mounting = self.mounting(name)
        if mounting.fixture is self.station.fixture:
            return self.station
        return dataclasses.replace(self.station, fixture=mounting.fixture)


# --- a plan in floats ---------------------------------------------------------------------------

@dataclass(frozen=True)
class NumericRotation:
    """An elementary rotation at a float angle (rad): a mounting's turn in a plan in floats."""

    axis: str
    angle: float


@dataclass(frozen=True)
class SiteSummary:
    earth_rate: bool


@dataclass(frozen=True)
class FixtureSummary:
    name: str
    path: Path


@dataclass(frozen=True)
class StationSummary:
    """What calibrating against a plan reads of its station, in floats: the `station` of a plan in floats
    (`numeric_plan`; calibration/compiled.py keeps such plans between runs). `hash` is the SHA-256 of
    `sources` when the summary was made; the compiled plan is used only while the files still have it."""

    name: str
    path: Path
    sources: tuple[Path, ...]
    hash: str
    fixture: FixtureSummary
    site: SiteSummary
    azimuth_sigma: float
    models_earth_rate: bool
    earth_rate_omission: str | None = None  # Station.earth_rate_omission: why the references leave it out

    def source_hash(self) -> str:
        return self.hash


def _plain(value):
    """YAML values (ruamel's scalar and container types) as plain Python ones."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    for kind in (bool, int, float, str):
        if isinstance(value, kind):
            return kind(value)
    return value


def numeric_plan(plan: Plan) -> Plan:
    """The plan with its station and fixtures as summaries (floats and names, no sympy), for calibration:
    tests, sample rate, mountings' deviations and rotations as they are. A fixture shared by the station and
    mountings stays one object (calibration tells mountings on the station's own fixture by identity)."""
    fixtures: dict[int, FixtureSummary] = {}

    def fixture(document) -> FixtureSummary:
        return fixtures.setdefault(id(document), FixtureSummary(document.name, Path(document.path)))

    station = plan.station
    summary = StationSummary(station.name, Path(station.path), tuple(Path(p) for p in station.sources),
                             station.source_hash(), fixture(station.fixture), SiteSummary(bool(station.site.earth_rate)),
                             float(station.azimuth_sigma), bool(station.models_earth_rate), station.earth_rate_omission)
    mountings = {name: dataclasses.replace(
        m, fixture=fixture(m.fixture), deviations={k: float(v) for k, v in m.deviations.items()},
        rotation_chain=tuple(NumericRotation(step.axis, float(step.angle)) for step in m.rotation_chain))
        for name, m in plan.mountings.items()}
    return dataclasses.replace(plan, station=summary, mountings=mountings, model_options=_plain(plan.model_options))


# --- loading -------------------------------------------------------------------------------------

def _positive(node: Node, key: str, value: float, what: str, example: str) -> float:
    if not value > 0:
        raise FixtureError(node.value_location(key), f"{what} must be positive, got {node.data[key]!r}",
                           f"e.g. {example!r}")
    return value


def _mountings(root: Node, station: Station) -> dict[str, Mounting]:
    from .documents import _chain, _reference
    from .yamlio import numeric_angle

    default = Mounting(DEFAULT_MOUNTING, "the station's fixture as measured, INS as designed", station.fixture,
                       {d.name: float(d.value) for d in station.deviations}, ())
    found = {DEFAULT_MOUNTING: default}
    if "mountings" not in root.data:
        return found
    node = root.child("mountings")
    for i in range(len(node.data)):
        item = node.child(i)
        name = str(item.data["name"])
        if name in found:
            first = found[name].location
            raise FixtureError(item.value_location("name"),
                               f"duplicate mounting name {name!r}" + (f" (first at line {first.line})" if first else
                                                                      f" ({DEFAULT_MOUNTING!r} is reserved)"),
                               "give every mounting its own name")
        fixture = _reference(item, "fixture", "fixture", ()) if "fixture" in item.data else station.fixture
        if fixture is not station.fixture:
            _check_table_deviation_names(item, station, fixture)
        # The table's deviations (turntable and station files) stay; the fixture's are the mounting's fixture's.
        deviations = {d.name: float(d.value) for d in
                      station.turntable.deviations + station.own_deviations + fixture.deviations}
        declared = ()
        if "deviations" in item.data:
            dev_node = item.child("deviations")
            for key in dev_node.data:
                if key not in deviations:
                    raise FixtureError(dev_node.key_location(key), f"fixture {fixture.name!r} has no deviation {key!r}",
                                       f"its deviations: {', '.join(deviations) or 'none'}")
                deviations[key] = float(numeric_angle(dev_node, key, f"deviation {key!r}"))
            declared = tuple(dev_node.data)
        rotation = _chain(item, "rotation", {}) if "rotation" in item.data else ()
        found[name] = Mounting(name, str(item.get("description", "")), fixture, deviations, rotation, item.here(),
                               declared)
    return found


def _check_table_deviation_names(item: Node, station: Station, fixture: Fixture) -> None:
    """A mounting's other fixture sits on the station's table: its deviations must not share a name with the
    table's (turntable and station files), or one name would merge two physical angles into one (one entry of
    the mounting's deviations, one symbol of its derivation)."""
    from .documents import deviation_name_clash

    clash = deviation_name_clash(station.turntable, station, fixture)
    if clash is not None:
        deviation, owner, first, first_owner = clash
        raise FixtureError(item.value_location("fixture"),
                           f"deviation {deviation.name!r} of {owner} ({deviation.location}) has the name of a deviation "
                           f"of {first_owner} ({first.location}): the mounting would merge two angles into one",
                           f"rename the deviation in the fixture file {deviation.location.path} (and where its chain or "
                           "correction uses it)")


def _test(item: Node, sample_rate: float, mountings: dict[str, Mounting]) -> TestSpec:
    from .yamlio import numeric_angle, quantity

    test_type = item.data["type"]
    test_id = int(item.data["id"])
    allowed = {"static": _STATIC_KEYS, "rate": _RATE_KEYS, "turn": _TURN_KEYS}[test_type]
    for key in item.data:
        if key not in allowed:
            raise FixtureError(item.key_location(key), f"key {key!r} is not valid in a {test_type} test",
                               f"valid keys of a {test_type} test: {', '.join(sorted(allowed))}")

    def angle(key: str, default: float | None = None) -> float:
        if key not in item.data:
            if default is None:
                raise FixtureError(item.here(), f"{test_type} test {test_id}: missing key {key!r}",
                                   f"give the {key} angle with a unit, e.g. '{key}: 0 deg'")
            return default
        return float(numeric_angle(item, key, key))

    mounting = item.get("mounting")
    if mounting is not None and mounting not in mountings:
        raise FixtureError(item.value_location("mounting"), f"unknown mounting {mounting!r}",
                           f"defined mountings: {', '.join(mountings)}")
    description = str(item.get("description", ""))
    extras = {"use": _use(item, test_id), "group": None if item.get("group") is None else str(item.get("group"))}
    if test_type == "static":
        if "duration" not in item.data:
            raise FixtureError(item.here(), f"static test {test_id}: missing key 'duration'", "e.g. 'duration: 60 s'")
        duration = _positive(item, "duration", quantity(item, "duration", TIME_UNITS, "duration", "60 s"),
                             "duration", "60 s")
        test = TestSpec(test_id, "static", angle("tilt"), angle("index"), duration, mounting=mounting,
                        description=description, location=item.here(), **extras)
    elif test_type == "turn":
        test = _turn(item, test_id, angle, mounting, description, extras)
        duration = test.duration_s
    else:
        for key, hint in (("axis", "'axis: index' or 'axis: tilt'"), ("rate", "e.g. 'rate: 10 deg/s'")):
            if key not in item.data:
                raise FixtureError(item.here(), f"rate test {test_id}: missing key {key!r}", hint)
        axis = item.data["axis"]
        other = "index" if axis == "tilt" else "tilt"
        rate = quantity(item, "rate", RATE_UNITS, "rate", "10 deg/s")
        if rate == 0:
            raise FixtureError(item.value_location("rate"), "a rate test needs a non-zero rate",
                               "give a signed rate, e.g. '-10 deg/s'; a table at rest is a static test")
        has_duration, has_turns = "duration" in item.data, "turns" in item.data
        if has_duration == has_turns:
            where = item.key_location("turns") if has_turns else item.here()
            raise FixtureError(where, f"rate test {test_id}: give either 'duration' or 'turns'"
                               + (", not both" if has_turns else ""), "e.g. 'turns: 2' (whole turns) or 'duration: 30 s'")
        turns = None
        if has_turns:
            turns = int(item.data["turns"])
            if turns < 1:
                raise FixtureError(item.value_location("turns"), f"turns must be a positive whole number, got {turns}",
                                   "e.g. 'turns: 2'")
            duration = turns * 2 * math.pi / abs(rate)
            samples = duration * sample_rate
            if abs(samples - round(samples)) > _WHOLE_SAMPLES_TOLERANCE * samples:
                raise FixtureError(item.value_location("rate"),
                                   f"{turns} turn(s) at {item.data['rate']} take {duration:.6g} s = {samples:.6g} samples "
                                   f"at {sample_rate:g} Hz; whole turns need a whole number of samples",
                                   "choose a rate such that turns * 360 / rate * sample_rate is whole, e.g. 10 deg/s")
        else:
            duration = _positive(item, "duration", quantity(item, "duration", TIME_UNITS, "duration", "30 s"),
                                 "duration", "30 s")
        fixed = angle(other)
        start = angle(axis, 0.0)
        tilt, index = (start, fixed) if axis == "tilt" else (fixed, start)
        test = TestSpec(test_id, "rate", tilt, index, duration, axis, rate, turns, mounting, description, item.here(),
                        **extras)
    if duration * sample_rate < 2 - 1e-9:
        raise FixtureError(item.value_location("duration") if "duration" in item.data else item.here(),
                           f"test {test_id} lasts {duration:g} s, less than two samples at {sample_rate:g} Hz",
                           "give a duration of at least two sample intervals")
    return test


def _turn(item: Node, test_id: int, angle, mounting, description: str, extras: dict) -> TestSpec:
    """A turn test: `axis`, `turns` (whole, signed by their direction) or `angle`, and a nominal `duration`."""
    from .yamlio import numeric_angle, quantity

    for key, hint in (("axis", "'axis: index' or 'axis: tilt'"), ("duration", "the nominal duration, e.g. '20 s'")):
        if key not in item.data:
            raise FixtureError(item.here(), f"turn test {test_id}: missing key {key!r}", hint)
    if ("turns" in item.data) == ("angle" in item.data):
        both = "angle" in item.data
        raise FixtureError(item.key_location("angle") if both else item.here(),
                           f"turn test {test_id}: give either 'turns' or 'angle'" + (", not both" if both else ""),
                           "e.g. 'turns: 1' or 'angle: -360 deg' (signed: positive increases the table angle)")
    turns = None
    if "turns" in item.data:
        turns = item.data["turns"]
        if isinstance(turns, bool) or not isinstance(turns, int) or turns == 0:
            raise FixtureError(item.value_location("turns"), f"turns must be a non-zero whole number, got {turns!r}",
                               "e.g. 'turns: 1' or 'turns: -2'; any other total: 'angle: 450 deg'")
        total = 2 * math.pi * turns
    else:
        total = float(numeric_angle(item, "angle", "angle"))
        if total == 0:
            raise FixtureError(item.value_location("angle"), "a turn test needs a non-zero angle",
                               "e.g. 'angle: 360 deg'; a table at rest is a static test")
    duration = _positive(item, "duration", quantity(item, "duration", TIME_UNITS, "duration", "20 s"), "duration",
                         "20 s")
    axis = item.data["axis"]
    fixed, start = angle("index" if axis == "tilt" else "tilt"), angle(axis, 0.0)
    tilt, index = (start, fixed) if axis == "tilt" else (fixed, start)
    return TestSpec(test_id, "turn", tilt, index, duration, axis, total / duration, turns, mounting, description,
                    item.here(), angle_rad=total, **extras)


def _use(item: Node, test_id: int) -> tuple[str, ...]:
    """The test's `use:` list (default both triads), each named once."""
    if "use" not in item.data:
        return TRIAD_NAMES
    use = [str(name) for name in item.data["use"]]
    if len(set(use)) != len(use):
        raise FixtureError(item.value_location("use"), f"test {test_id}: use lists a triad twice: {use}",
                           "e.g. 'use: [gyroscope]'")
    return tuple(name for name in TRIAD_NAMES if name in use)


def load_plan(path: str | Path) -> Plan:
    """Load and check a plan file. Raises FixtureError (file:line:col) on bad input."""
    from .documents import _reference
    from .yamlio import quantity, read_document

    root = read_document(path, "plan")
    station = _reference(root, "station", "station", ())
    sample_rate = _positive(root, "sample_rate", quantity(root, "sample_rate", FREQUENCY_UNITS, "sample rate",
                                                          "200 Hz"), "sample rate", "200 Hz")
    mountings = _mountings(root, station)
    tests, seen = [], {}
    node = root.child("tests")
    for i in range(len(node.data)):
        item = node.child(i)
        test_id = item.data["id"]
        if test_id in seen:
            raise FixtureError(item.value_location("id"), f"duplicate test id {test_id} (first at line {seen[test_id]})",
                               "give every test its own id")
        seen[test_id] = item.value_location("id").line
        tests.append(_test(item, sample_rate, mountings))
    model_options = {str(k): v for k, v in root.data["model"].items()} if "model" in root.data else {}
    return Plan(str(root.data["name"]), str(root.get("description", "")), station, sample_rate, tests, mountings,
                Path(path), model_options)


__all__ = ["Plan", "TestSpec", "Mounting", "load_plan", "numeric_plan", "StationSummary", "DEFAULT_MOUNTING", "TIME_UNITS", "FREQUENCY_UNITS",
           "RATE_UNITS"]
