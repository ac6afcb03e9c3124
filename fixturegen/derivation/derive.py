"""Closed-form matrices and reference values of fixtures and stations.

    C_T^B  nominal fixture DCM        = chain at zero deviations
    C_T^X  actual fixture DCM         = correction chain * chain (deviations applied)
    C_B^X  correction matrix          = C_T^X (C_T^B)^T      (identity at zero deviations)
    C_N^T  turntable DCM              = turntable chain (tilt, A)
    C_N^X  full DCM                   = C_B^X C_T^B C_N^T = C_T^X C_N^T
    f_B    specific force at rest     = -C_N^X g_N,       g_N = [0, 0, g]
    w_B    earth rate in the body     =  C_N^X w_ie_N,    w_ie_N = Omega [cos lat, 0, -sin lat]

Every matrix is built from a chain in canonical form (chain.simplify_chain), never by simplifying a
product: merging rotations on the chain is exact, takes microseconds, and leaves the fewest angles,
which is what makes the generated code fast (docs/derivation.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import sympy as sp

from .chain import Rotation, SimpleChain, inverse_chain, rate_axes, simplify_chain
from ..earth import OMEGA_IE
from ..model.documents import Fixture, Station, Turntable
from ..model.symbols import AZIMUTH, G, INDEX, LAT, TILT

#: Earth rate as an exact rational (rad/s), so that closed forms stay exact.
OMEGA = sp.Rational(str(OMEGA_IE))


@dataclass
class FixtureDerivation:
    """The fixture's matrices. Chains are kept so that verification can use their structure."""

    fixture: Fixture
    nominal_chain: tuple[Rotation, ...]  # T -> B
    actual_chain: tuple[Rotation, ...]  # T -> X
    correction_chain: tuple[Rotation, ...]  # B -> X: inverse of nominal, then actual
    simple: dict[str, SimpleChain] = field(default_factory=dict)

    @property
    def deviation_symbols(self) -> list[sp.Symbol]:
        return [d.symbol for d in self.fixture.deviations]

    @cached_property
    def C_T_B(self) -> sp.Matrix:
        return self.simple["C_T_B"].matrix()

    @cached_property
    def C_T_X(self) -> sp.Matrix:
        return self.simple["C_T_X"].matrix()

    @cached_property
    def C_B_X(self) -> sp.Matrix:
        return self.simple["C_B_X"].matrix()

    def matrices(self) -> dict[str, sp.Matrix]:
        """The derived matrices by name, with their transposes (`C_X_B` is `C_B_X.T`)."""
        found = {"C_T_B": self.C_T_B, "C_T_X": self.C_T_X, "C_B_X": self.C_B_X}
        return _with_transposes(found)


def _with_transposes(found: dict[str, sp.Matrix]) -> dict[str, sp.Matrix]:
    result = dict(found)
    for name, matrix in found.items():
        _, a, b = name.split("_")
        result[f"C_{b}_{a}"] = matrix.T
    return result


def derive_fixture(fixture: Fixture) -> FixtureDerivation:
    zero = {d.symbol: 0 for d in fixture.deviations}
    nominal = tuple(r.subs(zero) for r in fixture.chain)
    actual = tuple(fixture.chain) + tuple(fixture.correction)
    correction = tuple(inverse_chain(nominal)) + actual
    derivation = FixtureDerivation(fixture, nominal, actual, correction)
    derivation.simple = {
        "C_T_B": simplify_chain(nominal),
        "C_T_X": simplify_chain(actual),
        "C_B_X": simplify_chain(correction),
    }
    return derivation


@dataclass
class StationDerivation:
    """The station's matrices and the reference values of static and rate tests."""

    station: Station
    fixture: FixtureDerivation
    turntable_chain: tuple[Rotation, ...]  # N -> T
    full_chain: tuple[Rotation, ...]  # N -> X
    simple: dict[str, SimpleChain] = field(default_factory=dict)

    @property
    def deviation_symbols(self) -> list[sp.Symbol]:
        """The turntable's, the station's and the fixture's deviations (model.Station.deviations)."""
        return [d.symbol for d in self.station.deviations]

    @property
    def inputs(self) -> list[sp.Symbol]:
        """Every input of the reference values, in the order of the generated functions."""
        return [TILT, INDEX, AZIMUTH, LAT, G, *self.deviation_symbols]

    @cached_property
    def C_N_T(self) -> sp.Matrix:
        return self.simple["C_N_T"].matrix()

    @cached_property
    def C_N_X(self) -> sp.Matrix:
        return self.simple["C_N_X"].matrix()

    @cached_property
    def f_B(self) -> sp.Matrix:
        """Specific force sensed at rest, body frame X, m/s^2: -C_N^X [0, 0, g]."""
        return -G * self.C_N_X[:, 2]

    @cached_property
    def w_B(self) -> sp.Matrix:
        """Earth rate in the body frame X, rad/s: C_N^X Omega [cos lat, 0, -sin lat]."""
        return OMEGA * (sp.cos(LAT) * self.C_N_X[:, 0] - sp.sin(LAT) * self.C_N_X[:, 2])

    @cached_property
    def rate_axes(self) -> dict[str, sp.Matrix]:
        """Body-frame (X) angular velocity per unit table rate (rad/s per rad/s) about each table axis.

        In a rate test the gyros sense w_B + rate * rate_axes[axis]; the earth-rate and gravity terms
        then change with the table angle, which the calibrator integrates over the test.
        """
        return {"tilt": rate_axes(self.full_chain, TILT), "index": rate_axes(self.full_chain, INDEX)}

    def matrices(self) -> dict[str, sp.Matrix]:
        found = {"C_N_T": self.C_N_T, "C_N_X": self.C_N_X}
        return {**self.fixture.matrices(), **_with_transposes(found)}

    def outputs(self) -> dict[str, sp.Matrix]:
        return {**self.matrices(), "f_B": self.f_B, "w_B": self.w_B}

    def nominal_values(self) -> dict[sp.Symbol, sp.Expr]:
        """The station's fixed inputs: table azimuth, site latitude and gravity, measured deviations."""
        return {AZIMUTH: self.station.azimuth, LAT: self.station.site.latitude,
                G: sp.Float(self.station.site.g, 17) if self.station.site.g_measured is None
                else self.station.site.g_measured, **self.station.measured()}


def derive_station(station: Station) -> StationDerivation:
    fixture = derive_fixture(station.fixture)
    turntable = tuple(station.base) + tuple(station.turntable.chain)
    full = turntable + fixture.actual_chain
    derivation = StationDerivation(station, fixture, turntable, full)
    derivation.simple = {"C_N_T": simplify_chain(turntable), "C_N_X": simplify_chain(full)}
    return derivation


@dataclass
class TurntableDerivation:
    """A turntable file alone: its DCM C_N^T over tilt, A and the table's deviations."""

    turntable: Turntable
    simple: dict[str, SimpleChain] = field(default_factory=dict)

    @property
    def deviation_symbols(self) -> list[sp.Symbol]:
        return [d.symbol for d in self.turntable.deviations]

    @property
    def nominal_chain(self) -> tuple[Rotation, ...]:
        """The chain at zero deviations: the table as designed."""
        zero = {s: 0 for s in self.deviation_symbols}
        return tuple(r.subs(zero) for r in self.turntable.chain)

    @property
    def error_chain(self) -> tuple[Rotation, ...]:
        """Actual after inverse nominal, `C_N_T (C_N_T at zero)^T`: the table's error rotation, in T."""
        return tuple(inverse_chain(self.nominal_chain)) + tuple(self.turntable.chain)

    @cached_property
    def C_N_T(self) -> sp.Matrix:
        return self.simple["C_N_T"].matrix()

    def matrices(self) -> dict[str, sp.Matrix]:
        return _with_transposes({"C_N_T": self.C_N_T})


def derive(document):
    """Derive a turntable, fixture or station file's matrices."""
    if document.kind == "station":
        return derive_station(document)
    if document.kind == "fixture":
        return derive_fixture(document)
    return TurntableDerivation(document, {"C_N_T": simplify_chain(document.chain)})


def derive_mounting(plan, name: str | None = None) -> StationDerivation:
    """The derived station as a plan mounting sees it (its fixture on the station's table and site);
    cached on the plan, since derivations take tenths of a second and mountings often share a fixture."""
    from ..model.plan import DEFAULT_MOUNTING

    key = name or DEFAULT_MOUNTING
    cache = plan.__dict__.setdefault("_derivations", {})
    if key not in cache:
        mounting = plan.mounting(key)
        same_fixture = [k for k in cache if plan.mountings[k].fixture is mounting.fixture]
        cache[key] = cache[same_fixture[0]] if same_fixture else derive_station(plan.mounting_station(key))
    return cache[key]
