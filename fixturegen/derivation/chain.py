"""Chains of elementary rotations, and the chain-level algebra that keeps closed forms small.

A chain lists rotations in the order they are applied to the frame, from the outer frame inwards:
`[r1, r2, r3]` gives `C = R3 R2 R1` (docs/conventions.md). Rotations are passive:

    Rx(q) = [[1, 0, 0], [0, c, s], [0, -s, c]]   and likewise for y and z.

`simplify_chain` rewrites a chain into an equal one with fewer, larger factors, using only exact
identities of rotations, each cheap to apply and each an identity of matrices:

* `R_a(p) R_a(q) = R_a(p + q)` (merge adjacent rotations about one axis; inverse pairs cancel);
* `R_a(q) = I` for q = 0;
* `R_a(q + k pi/2) = R_a(q) R_a(k pi/2)` (split off quarter turns), and a quarter turn P moved past
  a rotation turns its axis: `R_u(q) P = P R_{P^T u}(q)`, so every quarter turn collects into one
  signed permutation applied last. Rotations once separated by quarter turns then merge.

This takes microseconds where `sympy.simplify` on the product takes seconds and stops finishing
at about 8 rotations (docs/derivation.md has the measurements).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import sympy as sp

from ..attitude import elementary_from, elementary_numeric
from ..model.rotation import Rotation, elementary

AXES = ("x", "y", "z")
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_HALF_PI = sp.pi / 2


def product(chain: Sequence[Rotation]) -> sp.Matrix:
    """`R_n ... R_1` of a chain, as a sympy matrix (no simplification beyond sympy's automatic one). Two rows
    per factor (rotate_rows): the very expressions of the matrix product, without its products by 0 and 1,
    in a quarter of its time."""
    rows = [[sp.Integer(int(i == j)) for j in range(3)] for i in range(3)]
    for rotation in chain:
        rows = rotate_rows(rotation.axis, sp.cos(rotation.angle), sp.sin(rotation.angle), rows)
    return sp.Matrix(rows)


def inverse_chain(chain: Sequence[Rotation]) -> list[Rotation]:
    """The chain of the transpose: reversed order, negated angles."""
    return [rotation.inverse() for rotation in reversed(chain)]


# --- quarter turns: the 24 rotations that are signed permutation matrices -----------------------

def _quarter_turns(angle: sp.Expr) -> tuple[int, sp.Expr]:
    """Split `angle` into k quarter turns (k mod 4) and a remainder within +-45 deg of the rest."""
    angle = sp.expand(angle)
    constant, rest = angle.as_independent(*angle.free_symbols, as_Add=True) if angle.free_symbols else (angle, 0)
    ratio = constant / _HALF_PI
    if not ratio.is_Rational or ratio == 0:
        return 0, angle
    # Round half towards zero, so that +-45 deg stay as they are written.
    magnitude = abs(ratio)
    whole = sp.floor(magnitude) if magnitude - sp.floor(magnitude) <= sp.Rational(1, 2) else sp.ceiling(magnitude)
    k = int(whole) * (1 if ratio > 0 else -1)
    return k % 4, sp.expand(rest + constant - k * _HALF_PI)


def _signed_permutation(axis: str, k: int) -> np.ndarray:
    """The integer matrix of a passive rotation by k quarter turns about `axis`."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][k % 4]
    return np.array(elementary_from(axis, c, s, lambda rows: rows), dtype=int)


def _turned_axis(p: np.ndarray, axis: str) -> tuple[str, int]:
    """The axis `P^T e_axis` as (axis name, sign): where a rotation's axis goes when P moves past it."""
    column = p.T[:, _AXIS_INDEX[axis]]
    index = int(np.flatnonzero(column)[0])
    return AXES[index], int(column[index])


def _merge_adjacent(chain: Iterable[Rotation]) -> list[Rotation]:
    merged: list[Rotation] = []
    for rotation in chain:
        if merged and merged[-1].axis == rotation.axis:
            last = merged.pop()
            rotation = Rotation(rotation.axis, sp.expand(last.angle + rotation.angle), last.location)
        if sp.expand(rotation.angle) != 0:
            merged.append(rotation)
    return merged


@dataclass(frozen=True)
class SimpleChain:
    """A chain in canonical form: `C = P * R_n ... R_1`, with P a signed permutation (det +1)."""

    rotations: tuple[Rotation, ...]
    permutation: tuple[tuple[int, ...], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))

    def matrix(self) -> sp.Matrix:
        m, p = product(self.rotations), self.permutation  # P M, P a signed permutation: rows picked and signed
        return sp.Matrix(3, 3, lambda i, j: sum((p[i][k] * m[k, j] for k in range(3) if p[i][k]), sp.Integer(0)))

    @property
    def is_identity(self) -> bool:
        return not self.rotations and self.permutation == ((1, 0, 0), (0, 1, 0), (0, 0, 1))

    def angles(self) -> list[sp.Expr]:
        return [rotation.angle for rotation in self.rotations]

    def __str__(self) -> str:
        factors = [str(r) for r in reversed(self.rotations)]
        if self.permutation != ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
            factors.insert(0, "P" + str([list(row) for row in self.permutation]).replace(" ", ""))
        return " ".join(factors) if factors else "I"


def simplify_chain(chain: Sequence[Rotation]) -> SimpleChain:
    """The canonical form of a chain: quarter turns collected into one permutation, rotations merged."""
    rotations = list(chain)
    while True:
        moved: list[Rotation] = []
        p = np.eye(3, dtype=int)
        # Scan in order of application, keeping C_k = P_k M_k with M_k free of quarter turns.
        for rotation in rotations:
            k, rest = _quarter_turns(rotation.angle)
            if rest != 0:
                axis, sign = _turned_axis(p, rotation.axis)
                moved.append(Rotation(axis, sign * rest, rotation.location))
            if k:
                p = _signed_permutation(rotation.axis, k) @ p
        merged = _merge_adjacent(moved)
        if len(merged) == len(moved):
            return SimpleChain(tuple(merged), tuple(tuple(int(v) for v in row) for row in p))
        # A merge may have made a new quarter turn (-45 deg twice): scan again, with the
        # permutation collected so far as quarter turns applied last.
        rotations = merged + _permutation_as_rotations(p)


def _permutation_as_rotations(p: np.ndarray) -> list[Rotation]:
    """Elementary quarter turns whose product (in chain order) is the signed permutation `p`."""
    for first in AXES:
        for k1 in range(4):
            for second in AXES:
                for k2 in range(4):
                    for third in AXES:
                        for k3 in range(4):
                            q = (_signed_permutation(third, k3) @ _signed_permutation(second, k2)
                                 @ _signed_permutation(first, k1))
                            if np.array_equal(q, p):
                                return [Rotation(a, k * _HALF_PI) for a, k in
                                        ((first, k1), (second, k2), (third, k3)) if k]
    raise AssertionError("not a rotation")  # unreachable: every proper signed permutation is found


def rate_axes(chain: Sequence[Rotation], variable: sp.Symbol) -> sp.Matrix:
    """Angular velocity of the chain's last frame per unit rate of `variable`, in that frame.

    For a passive chain `C = R_n ... R_1`, a rate of the k-th angle turns the frames after it about
    their common axis: omega = sum_k (R_n ... R_{k+1}) e_k d(theta_k)/d(variable).
    """
    omega = sp.zeros(3, 1)
    for k, rotation in enumerate(chain):
        weight = sp.diff(rotation.angle, variable)
        if weight == 0:
            continue
        unit = sp.zeros(3, 1)
        unit[_AXIS_INDEX[rotation.axis]] = weight
        omega += product(chain[k + 1:]) * unit
    return omega


# --- numeric evaluation, factor by factor ---------------------------------------------------------
# A closed form of n factors is a DAG whose subtrees repeat: walked as a tree (`subs`, `evalf`,
# `lambdify`) it costs about 3^n. Evaluating the canonical chain factor by factor costs n small
# angle evaluations and n two-row updates (docs/derivation.md).

#: The two rows an elementary rotation about each axis mixes (the third row is unchanged).
OTHER_ROWS = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}


def rotate_rows(axis: str, c, s, m):
    """R_axis * m for a rotation with cosine c and sine s, touching only the two rows it mixes.

    `m` is a list of three rows (mpmath or float scalars) or an array whose last two axes are 3 x 3
    (numpy: c and s broadcast over the leading axes)."""
    i, j = OTHER_ROWS[axis]
    if isinstance(m, np.ndarray):
        out = m.copy()
        c, s = np.asarray(c)[..., None], np.asarray(s)[..., None]
        out[..., i, :] = c * m[..., i, :] + s * m[..., j, :]
        out[..., j, :] = c * m[..., j, :] - s * m[..., i, :]
        return out
    out = list(m)
    out[i] = [c * a + s * b for a, b in zip(m[i], m[j])]
    out[j] = [c * b - s * a for a, b in zip(m[i], m[j])]
    return out


def chain_value(simple: SimpleChain, values: dict, digits: int = 30) -> np.ndarray:
    """`P R_n ... R_1` at the given symbol values, as floats computed with `digits` digits (mpmath):
    correctly rounded results, in milliseconds for any chain length."""
    import mpmath

    with mpmath.workdps(digits):
        m = [[mpmath.mpf(int(i == j)) for j in range(3)] for i in range(3)]
        for rotation in simple.rotations:
            # sympy's cos and sin of the exact angle: cos(pi/2) is 0, not 1e-31.
            angle = sp.sympify(rotation.angle).xreplace(values)
            c, s = (mpmath.mpf(sp.N(f(angle), digits)) for f in (sp.cos, sp.sin))
            m = rotate_rows(rotation.axis, c, s, m)
        p = simple.permutation
        return np.array([[float(sum(p[i][k] * m[k][j] for k in range(3))) for j in range(3)] for i in range(3)])


class ChainFunction:
    """`P R_n ... R_1` of a canonical chain as a numpy function of `symbols`, for many points at once:
    arguments broadcast, the result has shape `broadcast shape + (3, 3)`."""

    def __init__(self, simple: SimpleChain, symbols: Sequence[sp.Symbol]):
        self.axes = [rotation.axis for rotation in simple.rotations]
        self.angles = sp.lambdify(list(symbols), [rotation.angle for rotation in simple.rotations], modules="numpy")
        self.permutation = np.array(simple.permutation, dtype=float)

    def __call__(self, *args) -> np.ndarray:
        shape = np.broadcast(*args).shape if args else ()
        m = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
        for axis, angle in zip(self.axes, self.angles(*args)):
            q = np.broadcast_to(np.asarray(angle, dtype=float), shape)
            m = rotate_rows(axis, np.cos(q), np.sin(q), m)
        return self.permutation @ m


def first_order(chain: Sequence[Rotation] | SimpleChain, deviations: Sequence[sp.Symbol], numeric: bool = False
                ) -> tuple[dict[sp.Symbol, sp.Matrix], sp.Matrix]:
    """(psi, C_0) of `C = (I - [sum_j psi_j delta_j x]) C_0 + O(delta^2)`, psi_j in the chain's last frame.

    With `C = A_k R_k(theta_k) B_k` and `R_k' = -[e_k x] R_k`, a small change of theta_k changes C by
    `-[(A_k e_k) x] C`; so psi_j = sum_k (d theta_k / d delta_j) A_k e_k, with A_k the product of the
    factors after k (and a canonical chain's permutation), all at zero deviations; C_0 is the whole
    product there. Exact (expanded at every factor, which keeps products of constant angles small), or
    with `numeric` in floats with the other symbols kept (`0.7071*cos(index)`): constant factors are
    multiplied in numpy and only the factors of test variables symbolically, so that long chains take
    milliseconds. A canonical chain (simplify_chain) gives the same result with fewer factors.
    """
    rotations = chain.rotations if isinstance(chain, SimpleChain) else tuple(chain)
    permutation = chain.permutation if isinstance(chain, SimpleChain) else np.eye(3, dtype=int)
    zero = {d: sp.Integer(0) for d in deviations}
    axes = {d: sp.zeros(3, 1) for d in deviations}
    # A_k, built from the last factor backwards: numpy while every factor so far is constant.
    after = np.array(permutation, dtype=float) if numeric else sp.Matrix(permutation)
    for rotation in reversed(rotations):
        angle = sp.sympify(rotation.angle)
        for d in deviations:
            weight = angle.diff(d).xreplace(zero)
            if weight != 0:
                axes[d] += weight * sp.Matrix(after[:, _AXIS_INDEX[rotation.axis]])
        angle = angle.xreplace(zero)
        if isinstance(after, np.ndarray) and angle.is_number:
            after = after @ elementary_numeric(rotation.axis, float(angle))
        else:
            after = (sp.Matrix(after) * elementary(rotation.axis, angle)).applyfunc(sp.expand)
    if numeric:
        return {d: chop(axis) for d, axis in axes.items()}, chop(sp.Matrix(after))
    return {d: axis.applyfunc(sp.expand) for d, axis in axes.items()}, after


def chop(matrix: sp.Matrix, tiny: float = 1e-14) -> sp.Matrix:
    """Expanded, with round-off coefficients (|c| < tiny) set to zero: for float forms that are printed."""
    def clean(e):
        e = sp.expand(sp.sympify(e))
        return e.xreplace({f: 0 for f in e.atoms(sp.Float) if abs(f) < tiny})
    return matrix.applyfunc(clean)
