"""Quality metrics of a correction matrix C_B^X, and its first-order (small-angle) form.

* trace: 3 for an ideal fixture, 1 + 2 cos(theta) in general (the paper's first criterion);
* infinity-norm (largest absolute row sum): 1 for an ideal fixture (the paper's second);
* theta, the rotation angle of the correction: linear in the deviations for small ones and
  independent of the axes, so it is the one to quote in arcsec. Computed as
  atan2(|vee(C - C^T)| / 2, (trace - 1) / 2), which equals arccos((trace - 1) / 2) but keeps its
  precision for small angles, where arccos loses half the digits.

First order: C_B^X = I - [phi x] + O(|delta|^2) with phi = J delta (passive convention, the body
frame turned by the small rotation vector phi). `first_order` gives J exactly (sympy, at zero
deviations) and a sampled bound of the remainder over the declared deviation ranges.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..attitude import skew, vee
from .derive import FixtureDerivation, StationDerivation
from ..units import ARCSEC


def trace(c) -> float:
    return float(np.trace(np.asarray(c, dtype=float)))


def inf_norm(c) -> float:
    return float(np.max(np.sum(np.abs(np.asarray(c, dtype=float)), axis=1)))


def rotation_angle(c) -> float:
    """Rotation angle of a proper rotation matrix, rad, in [0, pi]."""
    c = np.asarray(c, dtype=float)
    return float(np.arctan2(np.linalg.norm(vee(c)), (np.trace(c) - 1.0) / 2.0))


def matrix_metrics(c) -> dict:
    angle = rotation_angle(c)
    return {"trace": trace(c), "inf_norm": inf_norm(c), "angle_rad": angle, "angle_arcsec": angle / ARCSEC}


@dataclass
class FirstOrder:
    """phi = J delta: the small-angle rotation vector of the correction, per deviation."""

    symbols: list[sp.Symbol]
    jacobian: sp.Matrix  # 3 x n, rad per rad
    remainder_bound: float  # max |C_B^X - (I - [J delta x])| over the sampled deviation ranges
    remainder_at_measured: float

    def table(self) -> list[dict]:
        return [{"deviation": s.name, "phi": [float(v) for v in self.jacobian[:, k]]}
                for k, s in enumerate(self.symbols)]


def first_order(fd: FixtureDerivation, samples: int = 2000, seed: int = 1) -> FirstOrder:
    """The linear form of C_B^X in the deviations, with a sampled bound on its error.

    The bound is the largest element error over every corner of the deviation box and `samples`
    random points inside it; the second-order term grows with |delta|^2 / 2, so corners dominate.
    """
    symbols = fd.deviation_symbols
    zero = {s: 0 for s in symbols}
    correction = fd.C_B_X
    columns = []
    for symbol in symbols:
        derivative = correction.diff(symbol).subs(zero).applyfunc(sp.nsimplify)
        # d/d(delta) of I - [phi x] is -[J_k x]: read J_k from the skew-symmetric derivative.
        columns.append(sp.Matrix([derivative[1, 2], derivative[2, 0], derivative[0, 1]]))
    jacobian = sp.Matrix.hstack(*columns) if columns else sp.zeros(3, 0)
    exact = sp.lambdify(symbols, correction, modules="numpy")
    j = np.array(jacobian.tolist(), dtype=float).reshape(3, len(symbols))

    def remainder(delta: np.ndarray) -> float:
        phi = j @ delta
        linear = np.eye(3) - skew(phi)
        return float(np.max(np.abs(np.array(exact(*delta), dtype=float) - linear)))

    ranges = np.array([[float(d.range[0]), float(d.range[1])] for d in fd.fixture.deviations]).reshape(-1, 2)
    rng = np.random.default_rng(seed)
    points = [np.array(corner) for corner in itertools.product(*ranges)] if len(symbols) else []
    points += list(rng.uniform(ranges[:, 0], ranges[:, 1], size=(samples, len(symbols)))) if len(symbols) else []
    bound = max((remainder(p) for p in points), default=0.0)
    measured = np.array([float(d.value) for d in fd.fixture.deviations])
    return FirstOrder(symbols, jacobian, bound, remainder(measured) if len(symbols) else 0.0)


def sensitivities(sd: StationDerivation) -> dict[str, dict[str, sp.Matrix]]:
    """First-order sensitivity of f_B and w_B to each deviation: d(output)/d(delta) at zero deviations.

    Functions of the test variables (tilt, index), the azimuth, latitude and gravity.
    """
    zero = {s: 0 for s in sd.deviation_symbols}
    return {s.name: {"f_B": sd.f_B.diff(s).subs(zero), "w_B": sd.w_B.diff(s).subs(zero)}
            for s in sd.deviation_symbols}
