"""A first-order bound of the rounding error of the float functions' f_B and w_B, which grows with the
length of the station's canonical chain (docs/codegen.md, "Accuracy").

`reference_f` pushes two vectors through the chain `P R_n ... R_1` one elementary rotation at a time
(spec.rotate_bound): each rotation writes two components as `c x + s y` (two products, one sum) with
c, s from sinf/cosf. With unit roundoff u = 2^-24 and libm's sinf/cosf within `LIBM_ULPS` ulp (at most
2 u |c| each, an ulp being at most 2 u |x|), one rotation adds at most (2 t + 2) u (|c x| + |s y|) <=
(2 t + 2) u |v| to each of the two components it writes, so at most sqrt(2) (2 t + 2) u |v| in the 2-norm;
the rotations are orthogonal, so earlier errors pass through unamplified. A rotation by an angle with a
constant offset (alpha3 + pi/4) takes its sin/cos from the variable part's pair and sqrt(1/2) (c +- s):
counted as two rotations. f_B = -g C e3 is then scaled by g (one more rounding); w_B starts from
Omega [cos lat, 0, -sin lat] (two trig values and two products: sqrt(2) (2 t + 1) u Omega).
The bound holds for any libm with sinf/cosf within `LIBM_ULPS` ulp (glibc and newlib document < 1 ulp);
tests/test_codegen_c.py measures both against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import sympy as sp

from ..derivation.derive import OMEGA, StationDerivation

UNIT_ROUNDOFF = 2.0 ** -24
LIBM_ULPS = 1


@dataclass(frozen=True)
class FloatBound:
    """Bounds of |float result - exact result| per component, for f_B (relative to g) and w_B."""

    steps: int  # elementary rotations of the canonical chain, an offset angle counted twice
    f_per_g: float  # bound of f_B's error / g (1/1: multiply by g in m/s^2)
    w: float  # bound of w_B's error, rad/s

    def f(self, g: float) -> float:
        return self.f_per_g * g

    def text(self, g: float) -> str:
        return (f"|f_B error| <= {self.f_per_g / UNIT_ROUNDOFF:.1f} u g ({self.f(g):.2e} m/s^2 at g = {g:g}), "
                f"|w_B error| <= {self.w:.2e} rad/s; u = 2^-24, {self.steps} rotation steps")


def rotation_steps(sd: StationDerivation) -> int:
    steps = 0
    for rotation in sd.simple["C_N_X"].rotations:
        angle = sp.sympify(rotation.angle)
        constant, _ = angle.as_independent(*angle.free_symbols, as_Add=True)
        steps += 2 if constant != 0 and angle.free_symbols else 1
    return steps


def reference_float_bound(sd: StationDerivation) -> FloatBound:
    u, t = UNIT_ROUNDOFF, LIBM_ULPS
    per_rotation = math.sqrt(2.0) * (2 * t + 2) * u
    steps = rotation_steps(sd)
    f_per_g = per_rotation * steps + u
    w = (per_rotation * steps + math.sqrt(2.0) * (2 * t + 1) * u) * float(OMEGA)
    return FloatBound(steps, f_per_g, w)
