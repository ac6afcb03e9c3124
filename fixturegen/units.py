"""Units of the quantities people type into files, with exact conversion factors to SI.

Angles are converted with exact rational multiples of pi so that `45 deg` is exactly pi/4 in the
derivation (model.expr makes the sympy numbers); numeric code uses the float of the same factor.
"""

from __future__ import annotations

import math
from fractions import Fraction

#: Angle units accepted in files (conventions.md, "Units"): exact factor to radians, as
#: (rational, power of pi); model.expr turns them into sympy numbers. Kept free of sympy so that
#: commands which need only floats (calibrate, apply) do not import it.
ANGLE_FACTORS: dict[str, tuple[Fraction, int]] = {
    "deg": (Fraction(1, 180), 1),
    "arcmin": (Fraction(1, 180 * 60), 1),
    "arcsec": (Fraction(1, 180 * 3600), 1),
    "rad": (Fraction(1), 0),
    "mrad": (Fraction(1, 1000), 0),
    "urad": (Fraction(1, 1000000), 0),
}

#: Signs that stand for angle units, as engineers write them: 90°, 89°59'30" (also with primes).
ANGLE_UNIT_SIGNS: dict[str, str] = {"°": "deg", "'": "arcmin", "\u2032": "arcmin", '"': "arcsec", "\u2033": "arcsec"}

#: Length units (site height), exact factor to metres.
LENGTH_FACTORS: dict[str, tuple[Fraction, int]] = {"m": (Fraction(1), 0), "km": (Fraction(1000), 0),
                                                   "ft": (Fraction(3048, 10000), 0)}

#: Acceleration units (measured local gravity), exact factor to m/s^2.
ACCELERATION_FACTORS: dict[str, tuple[Fraction, int]] = {
    "m/s^2": (Fraction(1), 0), "m/s2": (Fraction(1), 0), "mgal": (Fraction(1, 100000), 0), "gal": (Fraction(1, 100), 0)}

UNIT_KINDS: dict[str, dict[str, tuple[Fraction, int]]] = {
    "angle": ANGLE_FACTORS,
    "length": LENGTH_FACTORS,
    "acceleration": ACCELERATION_FACTORS,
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
