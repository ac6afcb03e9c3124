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

from ..attitude import vee
from .chain import ChainFunction, chop
from .chain import first_order as chain_first_order
from .derive import FixtureDerivation, StationDerivation, TurntableDerivation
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
    jacobian: sp.Matrix  # 3 x n, rad per rad; a function of `index` when a deviation precedes the index turn
    remainder_bound: float  # max |C_B^X - (I - [J delta x])| over the sampled deviation ranges
    remainder_at_measured: float

    def table(self) -> list[dict]:
        return [{"deviation": s.name, "phi": _numbers(self.jacobian[:, k])} for k, s in enumerate(self.symbols)]


def _numbers(vector: sp.Matrix) -> list:
    """Floats where the elements are constants, else their text (`0.7071*cos(index)`)."""
    return [float(v) if v.is_number else sp.sstr(v) for v in vector]


def correction_variables(fd: FixtureDerivation) -> list[sp.Symbol]:
    """Symbols of the correction besides the deviations: `index` when a deviation precedes the index turn."""
    found = set().union(*(sp.sympify(r.angle).free_symbols for r in fd.simple["C_B_X"].rotations))
    return sorted(found - set(fd.deviation_symbols), key=str)


def first_order(fd: FixtureDerivation, samples: int = 2000, seed: int = 1, corners: int = 4096) -> FirstOrder:
    """The linear form of C_B^X in the deviations, with a sampled bound on its error.

    J from the chain (chain.first_order: exact up to SYMBOLIC_FACTORS factors, 17-digit floats beyond);
    the bound is the largest element error over the corners of the deviation box (all of them up to
    `corners`, else that many at random) and `samples` random points inside it, evaluated factor by
    factor (chain.ChainFunction); the second-order term grows with |delta|^2 / 2, so corners dominate.
    Other symbols of the correction (`index`) are sampled over a full turn.
    """
    from .verify import SYMBOLIC_FACTORS

    symbols = fd.deviation_symbols
    simple = fd.simple["C_B_X"]
    axes, _ = chain_first_order(simple, symbols, numeric=len(simple.rotations) > SYMBOLIC_FACTORS)
    jacobian = sp.Matrix.hstack(*[axes[s] for s in symbols]) if symbols else sp.zeros(3, 0)
    if not symbols:
        return FirstOrder(symbols, jacobian, 0.0, 0.0)
    variables = correction_variables(fd)
    exact = ChainFunction(fd.simple["C_B_X"], symbols + variables)
    j = sp.lambdify(variables, jacobian, modules="numpy")
    rng = np.random.default_rng(seed)
    ranges = np.array([[float(d.range[0]), float(d.range[1])] for d in fd.fixture.deviations])

    def remainder(delta: np.ndarray) -> float:
        turns = rng.uniform(-np.pi, np.pi, size=(len(delta), len(variables)))
        phi = np.stack([np.array(j(*t), dtype=float) @ d for t, d in zip(turns, delta)]) if variables \
            else delta @ np.array(j(), dtype=float).T
        actual = exact(*delta.T, *turns.T)
        return float(np.max(np.abs(actual - (np.eye(3) - skew_batch(phi)))))

    n = len(symbols)
    if 2 ** n <= corners:
        box = np.array(list(itertools.product(*ranges)))
    else:
        box = np.where(rng.random((corners, n)) < 0.5, ranges[:, 0], ranges[:, 1])
    points = np.vstack([box, rng.uniform(ranges[:, 0], ranges[:, 1], size=(samples, n))])
    measured = np.array([[float(d.value) for d in fd.fixture.deviations]])
    return FirstOrder(symbols, jacobian, remainder(points), remainder(measured))


def skew_batch(v: np.ndarray) -> np.ndarray:
    """[v x] of every row of an (m, 3) array: (m, 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


def deviation_axes(derivation, numeric: bool | None = None, simplified: bool = True) -> dict[str, dict[str, sp.Matrix]]:
    """Each deviation's first-order rotation axis (rad/rad, sign included) in the frames the file has:
    `{name: {"B": ..., "T": ...}}` (a turntable file: T only). B for fixture deviations is the column of J.

    Fixture file: psi in B from the fixture chain T -> X, in T through C_B^T (nominal). Turntable file:
    psi in T from its chain N -> T. Station: psi in B from the whole chain N -> X (every deviation), in T
    through C_B^T, all at zero deviations. Functions of the test variables in general: a fixture turns
    with `index`, so a fixed axis of B is a turning one of T. Exact axes in T are simplified for display
    unless `simplified` is false (verify compares them exactly without it, which is much cheaper).
    """
    from .verify import SYMBOLIC_FACTORS

    station = isinstance(derivation, StationDerivation)
    chain = derivation.simple["C_N_X" if station else "C_N_T" if isinstance(derivation, TurntableDerivation)
                              else "C_T_X"]
    symbols, last = derivation.deviation_symbols, "T" if isinstance(derivation, TurntableDerivation) else "B"
    if numeric is None:
        numeric = len(chain.rotations) > SYMBOLIC_FACTORS
    axes, _ = chain_first_order(chain, symbols, numeric)
    frames = {}
    if not isinstance(derivation, TurntableDerivation):
        fixture = derivation.fixture if station else derivation
        _, c_t_b = chain_first_order(fixture.simple["C_T_X"], fixture.deviation_symbols, numeric)
        frames["T"] = c_t_b.T
    tidy = chop if numeric else (lambda m: m.applyfunc(sp.simplify)) if simplified else (lambda m: m)
    return {s.name: {last: axes[s], **{frame: tidy(m * axes[s]) for frame, m in frames.items()}} for s in symbols}


def sensitivities(sd: StationDerivation) -> dict[str, dict[str, sp.Matrix]]:
    """First-order sensitivity of f_B and w_B to each deviation: d(output)/d(delta) at zero deviations.

    Functions of the test variables (tilt, index), the azimuth, latitude and gravity. Differentiates the
    closed forms: for chains of up to verify.SYMBOLIC_FACTORS factors (metrics_report prints the form
    `f_B x psi_B` for longer ones, whose expressions take seconds and fill pages).
    """
    zero = {s: 0 for s in sd.deviation_symbols}
    return {s.name: {"f_B": sd.f_B.diff(s).subs(zero), "w_B": sd.w_B.diff(s).subs(zero)}
            for s in sd.deviation_symbols}
