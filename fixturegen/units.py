"""Units of the quantities people type into files, with exact conversion factors to SI.

Angles are converted with exact rational multiples of pi so that `45 deg` is exactly pi/4 in the
derivation; numeric code uses the float of the same factor.
"""

from __future__ import annotations

import math

import sympy as sp

#: Angle units accepted in files (conventions.md, "Units"): factor to radians, exact.
ANGLE_UNITS: dict[str, sp.Expr] = {
    "deg": sp.pi / 180,
    "arcmin": sp.pi / (180 * 60),
    "arcsec": sp.pi / (180 * 3600),
    "rad": sp.Integer(1),
    "mrad": sp.Rational(1, 1000),
    "urad": sp.Rational(1, 1000000),
}

#: Signs that stand for angle units, as engineers write them: 90°, 89°59'30" (also with primes).
ANGLE_UNIT_SIGNS: dict[str, str] = {"°": "deg", "'": "arcmin", "\u2032": "arcmin", '"': "arcsec", "\u2033": "arcsec"}

#: Length units (site height).
LENGTH_UNITS: dict[str, sp.Expr] = {"m": sp.Integer(1), "km": sp.Integer(1000), "ft": sp.Rational(3048, 10000)}

#: Acceleration units (measured local gravity).
ACCELERATION_UNITS: dict[str, sp.Expr] = {"m/s^2": sp.Integer(1), "m/s2": sp.Integer(1), "mgal": sp.Rational(1, 100000),
                                          "gal": sp.Rational(1, 100)}

UNIT_KINDS: dict[str, dict[str, sp.Expr]] = {
    "angle": ANGLE_UNITS,
    "length": LENGTH_UNITS,
    "acceleration": ACCELERATION_UNITS,
}

DEG = math.pi / 180.0
ARCSEC = math.pi / (180.0 * 3600.0)
ARCMIN = math.pi / (180.0 * 60.0)


def valid_units(kind: str) -> str:
    """A phrase listing the units of a kind, for error messages."""
    return ", ".join(UNIT_KINDS[kind])


def to_degrees(rad: float) -> float:
    return rad / DEG


def to_arcsec(rad: float) -> float:
    return rad / ARCSEC
