"""Verification of derived matrices: what can be proved cheaply is proved, the rest is checked
numerically at many random points with 50 significant digits.

Proofs, and why they are enough:
* *Proper rotation by construction.* Every closed form is `P * R_n ... R_1` (chain.SimpleChain).
  Each elementary factor is shown exactly to have det = 1 and R R^T = I (cos^2 + sin^2 = 1 of one
  angle), P is an integer signed permutation with det = +1; products of proper rotations are proper.
* *Identity at zero deviations* by exact substitution into the correction's closed form, and on
  its chain (which must collapse to the empty chain).
* *Closed form = product of the file's rotations*, det = +1 and C C^T = I of the closed form itself,
  checked numerically against an independent factor-by-factor product of the file's rotations: at
  `points` random inputs in float64 (numpy, all points at once, tolerance FLOAT_TOLERANCE) for the
  canonical chain the closed form is built from, and at the first PRECISE_POINTS of them with 50
  digits (mpmath, tolerance TOLERANCE) for the closed form itself. These catch any slip in the chain
  algebra or in sympy's arithmetic: a wrong term is an analytic function that is nonzero at almost
  every point, and the 50-digit points see differences far below double precision.
Declared invariants are proved exactly where a structural or small exact check settles them (`_vanishes`:
trigonometric identities by expansion, without `sympy.simplify`, which is tried only when that fails and
the numbers agree), and otherwise checked numerically; each result says which.

Numbers come from walking each expression's DAG once per point (`_evaluate`), in mpmath or in numpy:
`lambdify` would print and compile code for every expression, which costs more than evaluating it at
all the points (docs/speed.md).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Sequence

import mpmath
import numpy as np
import sympy as sp

from .chain import Rotation, SimpleChain, elementary, rotate_rows, simplify_chain
from .derive import FixtureDerivation, StationDerivation, TurntableDerivation
from ..model.documents import Invariant
from ..model.symbols import AZIMUTH, G, INDEX, LAT, TILT

DIGITS = 50
#: Agreement demanded of 50-digit evaluations: far below double precision, far above round-off.
TOLERANCE = mpmath.mpf(10) ** (-(DIGITS - 10))
DEFAULT_POINTS = 100
#: Of the random points, this many are also evaluated with DIGITS digits; all of them in float64.
PRECISE_POINTS = 5
#: Agreement demanded in float64: products of a dozen rotations round to ~1e-15.
FLOAT_TOLERANCE = 1e-12
#: Canonical chains up to this many factors are also evaluated as sympy closed forms (see _check_matrices).
SYMBOLIC_FACTORS = 8
SEED = 20261213


@dataclass(frozen=True)
class PropertyResult:
    """One verified property: holds or not, how it was established, and what was seen."""

    name: str
    holds: bool
    method: str  # "proof", "exact" (substitution) or "numeric (N points, 50 digits)"
    detail: str = ""

    def line(self) -> str:
        mark = "ok  " if self.holds else "FAIL"
        detail = f" -- {self.detail}" if self.detail else ""
        return f"  [{mark}] {self.name} ({self.method}){detail}"


# --- numeric helpers (mpmath scalars, plain lists: fast and independent of sympy matrices) -------

class _Numbers:
    """How `_evaluate` computes: the leaves' values and the functions, in mpmath or in numpy."""

    def __init__(self, library, constant: Callable, name: str):
        self.library, self.constant, self.name = library, constant, name
        self.functions = {sp.sin: library.sin, sp.cos: library.cos, sp.tan: library.tan}


_MPMATH = _Numbers(mpmath, lambda e: mpmath.mpf(int(e)) if e.is_Integer else mpmath.mpf(e.evalf(DIGITS + 10)),
                   "mpmath")
_NUMPY = _Numbers(np, float, "numpy")


def _evaluate(expr: sp.Expr, known: dict, numbers: _Numbers):
    """The value of a sympy expression from the values of its symbols in `known`, which also keeps the
    value of every subexpression: a closed form is a DAG whose subtrees repeat, and each is computed
    once. Nodes other than numbers, +, *, rational powers, sin, cos and tan go to `sympy.lambdify`."""
    value = known.get(expr)
    if value is not None:
        return value
    if expr.is_Add or expr.is_Mul:
        terms = [_evaluate(a, known, numbers) for a in expr.args]
        value = terms[0]
        for term in terms[1:]:
            value = value + term if expr.is_Add else value * term
    elif expr.is_Pow and expr.exp.is_Rational:
        base = _evaluate(expr.base, known, numbers)
        if expr.exp == sp.S.Half:
            value = numbers.library.sqrt(base)
        elif expr.exp.is_Integer:
            value = base ** int(expr.exp)
        else:
            value = base ** numbers.constant(expr.exp)
    elif expr.func in numbers.functions:
        value = numbers.functions[expr.func](_evaluate(expr.args[0], known, numbers))
    elif expr.is_Number or expr.is_NumberSymbol:
        value = numbers.constant(expr)
    else:
        symbols = sorted(expr.free_symbols, key=str)
        function = sp.lambdify(symbols, expr.evalf(DIGITS + 10) if numbers is _MPMATH else expr, modules=numbers.name)
        value = function(*(_evaluate(s, known, numbers) for s in symbols))
    known[expr] = value
    return value


class _Evaluator:
    """50-digit evaluation of closed forms and, independently, of chains factor by factor; and the same
    in float64 at every point at once. Values are kept per point, so shared subexpressions and the
    chains' shared factors (C_T_X and C_N_X, nominal and correction) are computed once."""

    def __init__(self, symbols: Sequence[sp.Symbol]):
        self.symbols = list(symbols)
        self._known: dict[int, tuple] = {}  # id(point) -> (point, values of expressions, cos and sin of angles)

    def _at(self, point: Sequence) -> tuple[dict, dict]:
        entry = self._known.get(id(point))
        if entry is None or entry[0] is not point:
            values = {s: mpmath.mpf(v) if not isinstance(v, np.ndarray) else v for s, v in zip(self.symbols, point)}
            entry = self._known[id(point)] = (point, values, {})
        return entry[1], entry[2]

    def value(self, expr, point: Sequence):
        """One expression at a 50-digit point."""
        return _evaluate(sp.sympify(expr), self._at(point)[0], _MPMATH)

    def matrix(self, matrix: sp.Matrix, point: Sequence) -> list:
        known = self._at(point)[0]
        return [[_evaluate(matrix[i, j], known, _MPMATH) for j in range(3)] for i in range(3)]

    def simple_chain(self, simple: SimpleChain, point: Sequence) -> list:
        """P * R_n ... R_1 of a canonical chain at 50 digits."""
        m = self.chain(simple.rotations, point)
        p = simple.permutation
        return [[sum(p[i][k] * m[k][j] for k in range(3) if p[i][k]) for j in range(3)] for i in range(3)]

    def cos_sin(self, angle: sp.Expr, point: Sequence) -> tuple:
        """cos and sin of an angle at a point, once per point: the trig is most of a 50-digit product's time."""
        known, trig = self._at(point)
        if angle not in trig:
            trig[angle] = mpmath.cos_sin(_evaluate(sp.sympify(angle), known, _MPMATH))
        return trig[angle]

    def chain(self, chain: Sequence[Rotation], point: Sequence) -> list:
        result = [[mpmath.mpf(int(i == j)) for j in range(3)] for i in range(3)]
        for rotation in chain:
            # Two rows per factor (chain.rotate_rows): a plain product wastes most of its time on 0 and 1.
            result = rotate_rows(rotation.axis, *self.cos_sin(rotation.angle, point), result)
        return result

    # float64, every point at once: `columns` holds one array of values per symbol.

    def values_float(self, elements: Sequence, columns: Sequence[np.ndarray]) -> np.ndarray:
        """(n, len(elements)) float64 values of the elements at the n points."""
        n = len(columns[0])
        known = self._at(columns)[0]
        values = [_evaluate(sp.sympify(e), known, _NUMPY) for e in elements]
        return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in values]) if values \
            else np.empty((n, 0))

    def chain_float(self, chain: Sequence[Rotation], columns: Sequence[np.ndarray]) -> np.ndarray:
        """R_n ... R_1 at every point, (n, 3, 3), rotating two rows per factor as `chain` does."""
        n = len(columns[0])
        known, trig = self._at(columns)
        result = np.tile(np.eye(3), (n, 1, 1))
        for rotation in chain:
            if rotation.angle not in trig:
                angle = np.broadcast_to(np.asarray(_evaluate(sp.sympify(rotation.angle), known, _NUMPY), float), (n,))
                trig[rotation.angle] = np.cos(angle), np.sin(angle)
            result = rotate_rows(rotation.axis, *trig[rotation.angle], result)
        return result

    def simple_chain_float(self, simple: SimpleChain, columns: Sequence[np.ndarray]) -> np.ndarray:
        return np.asarray(simple.permutation, dtype=float) @ self.chain_float(simple.rotations, columns)


def _max_abs(a, b=None) -> mpmath.mpf:
    return max(abs(a[i][j] - (b[i][j] if b is not None else 0)) for i in range(3) for j in range(3))


def _orthogonality_error(m) -> mpmath.mpf:
    mmt = [[sum(m[i][k] * m[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    return max(abs(mmt[i][j] - (1 if i == j else 0)) for i in range(3) for j in range(3))


def _det(m):
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def float_points(symbols: Sequence[sp.Symbol], ranges: dict, count: int, seed: int = SEED) -> list[np.ndarray]:
    """Reproducible random inputs in float64, one array per symbol, uniform over the ranges `random_points`
    uses (its own generator: the first points are not `random_points`' ones)."""
    draws = np.random.default_rng(seed).random((count, len(symbols)))
    columns = []
    for k, symbol in enumerate(symbols):
        lo, hi = (float(v) for v in ranges.get(symbol, (-mpmath.pi, mpmath.pi)))
        columns.append(lo + (hi - lo) * draws[:, k])
    return columns


def _float_max_abs(a: np.ndarray, b: np.ndarray | None = None) -> float:
    return float(np.max(np.abs(a - b if b is not None else a))) if a.size else 0.0


def random_points(symbols: Sequence[sp.Symbol], ranges: dict, count: int, seed: int = SEED) -> list[list]:
    """Reproducible random inputs: deviations within their declared ranges, angles over a full turn."""
    rng = random.Random(seed)
    points = []
    for _ in range(count):
        point = []
        for symbol in symbols:
            lo, hi = ranges.get(symbol, (-mpmath.pi, mpmath.pi))
            point.append(mpmath.mpf(lo) + (mpmath.mpf(hi) - mpmath.mpf(lo)) * mpmath.mpf(rng.random()))
        points.append(point)
    return points


# --- the properties -----------------------------------------------------------------------------

def _vanishes(expr) -> bool:
    """Exact and cheap (no `sympy.simplify`): True proves that `expr` is 0 for all values of its symbols;
    False proves nothing. `expand_trig` writes sines and cosines of sums as products of those of single
    terms, then every sin(u)^k with k >= 2 becomes sin(u)^(k mod 2) (1 - cos(u)^2)^(k div 2); each step
    is an identity, so 0 at the end is a proof. For polynomials in sines and cosines of independent
    symbols, with coefficients sympy writes one way only (rationals, square roots), the monomials left are
    linearly independent functions, so a zero expression ends at 0."""
    reduced = sp.expand(sp.expand_trig(expr))
    if reduced == 0:
        return True
    squared_sine = lambda e: e.is_Pow and isinstance(e.base, sp.sin) and e.exp.is_Integer and e.exp >= 2  # noqa: E731
    one_sine = lambda e: e.base ** (e.exp % 2) * (1 - sp.cos(e.base.args[0]) ** 2) ** (e.exp // 2)  # noqa: E731
    return sp.expand(reduced.replace(squared_sine, one_sine)) == 0


@lru_cache(maxsize=None)
def _elementary_is_proper(axis: str) -> bool:
    """Exact, for any angle q: det R = 1 and R R^T = I."""
    q = sp.Symbol("q", real=True)
    r = elementary(axis, q)
    return _vanishes(r.det() - 1) and all(_vanishes(e) for e in r * r.T - sp.eye(3))


def _factors_proper(simple: SimpleChain) -> tuple[bool, str]:
    """Exact: every elementary factor, and the permutation, is a proper rotation (the permutation in
    integer arithmetic)."""
    for rotation in simple.rotations:
        if not _elementary_is_proper(rotation.axis):
            return False, f"factor {rotation} is not a rotation"
    p = simple.permutation
    orthogonal = all(sum(p[i][k] * p[j][k] for k in range(3)) == int(i == j) for i in range(3) for j in range(3))
    if _det(p) != 1 or not orthogonal:
        return False, "the quarter-turn permutation is not proper"
    return True, f"{len(simple.rotations)} elementary factor(s)" + (
        "" if simple.permutation == ((1, 0, 0), (0, 1, 0), (0, 0, 1)) else " and a quarter-turn permutation")


@dataclass(frozen=True)
class _Points:
    """The random inputs of the numeric checks: all in float64 (`columns`, one array per symbol) and the
    first few as 50-digit points (`precise`)."""

    columns: list
    precise: list

    @property
    def method(self) -> str:
        return f"numeric ({len(self.columns[0])} points in float64, {len(self.precise)} at {DIGITS} digits)"

    @staticmethod
    def draw(symbols: Sequence[sp.Symbol], ranges: dict, count: int) -> "_Points":
        return _Points(float_points(symbols, ranges, count), random_points(symbols, ranges, min(count, PRECISE_POINTS)))


def _check_matrices(named: dict[str, tuple[SimpleChain, Sequence[Rotation]]], evaluator: _Evaluator,
                    points: _Points) -> list[PropertyResult]:
    results = []
    identity = np.eye(3)
    for name, (simple, chain) in named.items():
        holds, detail = _factors_proper(simple)
        results.append(PropertyResult(f"{name} is a proper rotation by construction", holds, "proof", detail))
        # The sympy expression of a long product is a DAG whose subtrees repeat; walking it as a tree
        # (evalf, subs) costs ~3^n. Past SYMBOLIC_FACTORS factors, evaluate the canonical chain
        # factor by factor instead: the very product the closed form is built from.
        symbolic = len(simple.rotations) <= SYMBOLIC_FACTORS
        closed = simple.matrix() if symbolic else None
        # float64 at every point checks the chain algebra (canonical chain against the file's chain, factor
        # by factor); the 50-digit points check the closed form itself against the file's chain.
        m = evaluator.simple_chain_float(simple, points.columns)
        float_chain = _float_max_abs(m, evaluator.chain_float(chain, points.columns))
        float_orth = _float_max_abs(m @ np.swapaxes(m, 1, 2), identity)
        float_det = _float_max_abs(np.linalg.det(m), np.ones(len(m)))
        worst_chain = worst_orth = worst_det = mpmath.mpf(0)
        for point in points.precise:
            m = evaluator.matrix(closed, point) if symbolic else evaluator.simple_chain(simple, point)
            worst_chain = max(worst_chain, _max_abs(m, evaluator.chain(chain, point)))
            worst_orth = max(worst_orth, _orthogonality_error(m))
            worst_det = max(worst_det, abs(_det(m) - 1))
        how = "" if symbolic else f", canonical chain of {len(simple.rotations)} factors evaluated factor by factor"
        results.append(PropertyResult(f"{name} closed form equals the product of its rotations",
                                      worst_chain < TOLERANCE and float_chain < FLOAT_TOLERANCE, points.method,
                                      f"max |difference| {mpmath.nstr(worst_chain, 3)} ({float_chain:.1e} in "
                                      f"float64){how}"))
        results.append(PropertyResult(f"{name} has det = +1 and C C^T = I", worst_orth < TOLERANCE and
                                      worst_det < TOLERANCE and max(float_orth, float_det) < FLOAT_TOLERANCE,
                                      points.method,
                                      f"max |det - 1| {mpmath.nstr(worst_det, 3)}, "
                                      f"max |C C^T - I| {mpmath.nstr(worst_orth, 3)} "
                                      f"({max(float_det, float_orth):.1e} in float64)"))
    return results


def _numeric_max_abs(elements: Sequence, evaluator: _Evaluator, points: _Points) -> tuple[mpmath.mpf, float]:
    """Largest |value| of expressions over the precise points (50 digits) and over all points (float64)."""
    precise = max((abs(evaluator.value(e, point)) for e in elements for point in points.precise),
                  default=mpmath.mpf(0))
    return precise, _float_max_abs(evaluator.values_float(elements, points.columns))


def _identity_at_zero(derivation: FixtureDerivation, evaluator: "_Evaluator", points: list) -> list[PropertyResult]:
    """Identity at zero deviations, exactly: on the chain (substitute, then the chain algebra must
    cancel every factor) and on the closed form (substitute, then each element must expand to 0 or
    1). Closed forms of constant angles other than multiples of 45 deg may leave algebraic numbers
    that `expand` cannot reduce cheaply; those elements are checked at 50 digits instead."""
    zero = {s: 0 for s in derivation.deviation_symbols}
    chain = simplify_chain([r.subs(zero) for r in derivation.correction_chain])
    collapses = PropertyResult("correction chain collapses to I at zero deviations", chain.is_identity, "proof",
                               "chain algebra" if chain.is_identity else f"left: {chain}")
    simple = derivation.simple["C_B_X"]
    if len(simple.rotations) > SYMBOLIC_FACTORS:  # too long to substitute into as a tree: see _check_matrices
        at_zero = evaluator.simple_chain(SimpleChain(tuple(r.subs(zero) for r in simple.rotations),
                                                     simple.permutation), points[0])
        worst = _max_abs(at_zero, [[int(i == j) for j in range(3)] for i in range(3)])
        closed = PropertyResult("C_B_X = I at zero deviations", worst < TOLERANCE, f"numeric ({DIGITS} digits)",
                                f"max |C_B_X - I| {mpmath.nstr(worst, 3)}, canonical chain factor by factor")
        return [closed, collapses]
    residue = [sp.expand(e) for e in derivation.C_B_X.xreplace(zero) - sp.eye(3)]
    open_elements = [e for e in residue if e != 0]
    if not open_elements:
        closed = PropertyResult("C_B_X = I at zero deviations", True, "exact", "substituted into the closed form")
    else:
        worst = max(abs(evaluator.value(e, points[0])) for e in open_elements)
        closed = PropertyResult("C_B_X = I at zero deviations", worst < TOLERANCE,
                                f"exact for {9 - len(open_elements)} elements, numeric ({DIGITS} digits) for the rest",
                                f"max |C_B_X - I| {mpmath.nstr(worst, 3)}")
    return [closed, collapses]


def _equal_elements(derived: sp.Expr, typed: sp.Expr, evaluator: _Evaluator, points) -> tuple[bool, str]:
    """Whether two element expressions are equal: exactly when sympy shows it, else numerically."""
    difference = sp.expand(derived - typed)
    if difference == 0:
        return True, "exact"
    worst = max(abs(evaluator.value(difference, point)) for point in points)
    if worst > TOLERANCE:
        return False, f"differs by up to {mpmath.nstr(worst, 3)}"
    if _vanishes(difference) or sp.simplify(sp.expand_trig(difference)) == 0:
        return True, "exact"
    return True, "numeric"


def compare_matrices(derived: sp.Matrix, typed: sp.Matrix, evaluator: _Evaluator, points):
    """Element-by-element comparison: [(row, column, derived, typed, equal, how)]."""
    rows = []
    for i in range(3):
        for j in range(3):
            equal, how = _equal_elements(derived[i, j], typed[i, j], evaluator, points)
            rows.append((i, j, derived[i, j], typed[i, j], equal, how))
    return rows


def _invariant(invariant: Invariant, matrices: dict[str, sp.Matrix], outputs: dict[str, sp.Matrix],
               evaluator: _Evaluator, points: _Points, symbols_by_name: dict[str, sp.Symbol],
               axes: Callable[[], dict] | None = None) -> PropertyResult:
    """One declared invariant; `axes` gives the file's first-order deviation axes (_axes_once)."""
    name = f"invariant '{invariant.name}'"
    numeric = points.method
    if invariant.deviation is not None:
        return _axis_invariant(invariant, axes(), evaluator, points.precise)
    if invariant.independent_of:
        matrix = matrices[invariant.matrix]
        variables = [symbols_by_name[v] for v in invariant.independent_of]
        present = [v for v in variables if matrix.has(v)]
        if not present:
            return PropertyResult(name, True, "proof", f"{invariant.matrix} does not contain "
                                  f"{', '.join(invariant.independent_of)}")
        # The symbol appears; it may still cancel. Its partial derivatives must vanish everywhere.
        derivatives = [e for variable in present for e in matrix.diff(variable)]
        worst, worst_float = _numeric_max_abs(derivatives, evaluator, points)
        return PropertyResult(name, worst < TOLERANCE and worst_float < FLOAT_TOLERANCE, numeric,
                              f"max |d{invariant.matrix}/d({', '.join(map(str, present))})| {mpmath.nstr(worst, 3)} "
                              f"({worst_float:.1e} in float64)")
    if invariant.equals is not None:
        rows = compare_matrices(matrices[invariant.matrix], sp.Matrix(invariant.equals), evaluator, points.precise)
        bad = [(i + 1, j + 1) for i, j, _, _, equal, _ in rows if not equal]
        hows = {how for *_, equal, how in rows if equal}
        if bad:
            return PropertyResult(name, False, numeric, f"{invariant.matrix} differs at (row, column) {bad}")
        return PropertyResult(name, True, "exact" if hows <= {"exact"} else numeric,
                              f"{invariant.matrix} equals the declared matrix")
    # zero: an output element vanishes at the given values, for every deviation.
    element = _element(invariant.zero, outputs).subs(invariant.at)
    if _vanishes(element):
        return PropertyResult(name, True, "exact", f"{invariant.zero} = 0 at the given values")
    worst, worst_float = _numeric_max_abs([element], evaluator, points)
    holds = worst < TOLERANCE and worst_float < FLOAT_TOLERANCE
    if holds and sp.simplify(element) == 0:  # what the cheap proof missed, only once the numbers agree
        return PropertyResult(name, True, "exact", f"{invariant.zero} = 0 at the given values")
    return PropertyResult(name, holds, numeric,
                          f"max |{invariant.zero}| {mpmath.nstr(worst, 3)} ({worst_float:.1e} in float64)")


def _axes_once(derivation) -> Callable[[], dict]:
    """The derivation's exact first-order deviation axes (metrics.deviation_axes), unsimplified: computed
    when an invariant first asks, then kept for the others."""
    from .metrics import deviation_axes

    return lru_cache(maxsize=None)(lambda: deviation_axes(derivation, numeric=False, simplified=False))


def _axis_invariant(invariant: Invariant, axes: dict, evaluator: _Evaluator, points) -> PropertyResult:
    """A deviation's first-order axis in B or T (metrics.deviation_axes): exact up to SYMBOLIC_FACTORS
    factors, then each element compared exactly where sympy shows it, else numerically."""
    name = f"invariant '{invariant.name}'"
    derived = axes[invariant.deviation][invariant.axis_in]
    results = [_equal_elements(derived[k], invariant.axis[k], evaluator, points) for k in range(3)]
    bad = [k + 1 for k, (equal, _) in enumerate(results) if not equal]
    # Shown in the file's own words where it is proved equal to them, else simplified (costly, but rare).
    shown = ", ".join(sp.sstr(invariant.axis[k] if how == "exact" else sp.simplify(derived[k]))
                      for k, (_, how) in enumerate(results))
    if bad:
        return PropertyResult(name, False, f"numeric ({len(points)} points, {DIGITS} digits)",
                              f"the first-order axis of {invariant.deviation} in {invariant.axis_in} is [{shown}], "
                              f"not as declared (element(s) {bad})")
    how = "exact" if all(how == "exact" for _, how in results) else f"numeric ({len(points)} points, {DIGITS} digits)"
    return PropertyResult(name, True, how, f"first-order axis of {invariant.deviation} in {invariant.axis_in}: "
                          f"[{shown}]")


def _element(text: str, outputs: dict[str, sp.Matrix]) -> sp.Expr:
    name, _, rest = text.partition("[")
    indices = [int(part.strip("[]")) for part in ("[" + rest).split("][")]
    matrix = outputs[name]
    return matrix[indices[0], indices[1] if len(indices) > 1 else 0]


@dataclass
class Report:
    """All properties of one file."""

    path: str
    results: list[PropertyResult]

    @property
    def holds(self) -> bool:
        return all(r.holds for r in self.results)

    def text(self) -> str:
        failed = sum(not r.holds for r in self.results)
        verdict = "all properties hold" if self.holds else f"{failed} {'property' if failed == 1 else 'properties'} FAIL"
        return "\n".join([f"{self.path}: {verdict}", *(r.line() for r in self.results)])


def verify(derivation, points: int = DEFAULT_POINTS) -> Report:
    """Verify a fixture or station derivation; see the module docstring for what is proved."""
    with mpmath.workdps(DIGITS):
        if isinstance(derivation, StationDerivation):
            return _verify_station(derivation, points)
        if isinstance(derivation, TurntableDerivation):
            return _verify_turntable(derivation, points)
        return _verify_fixture(derivation, points)


def _ranges(derivation) -> dict:
    """Sampling ranges: every deviation of the file (a station's: turntable, station and fixture) in its
    declared range, latitude and gravity over the earth's."""
    deviations = derivation.station.deviations if isinstance(derivation, StationDerivation) else \
        derivation.turntable.deviations if isinstance(derivation, TurntableDerivation) else \
        derivation.fixture.deviations
    ranges = {d.symbol: (mpmath.mpf(sp.N(d.range[0], DIGITS + 5)), mpmath.mpf(sp.N(d.range[1], DIGITS + 5)))
              for d in deviations}
    ranges[LAT] = (-mpmath.pi / 2, mpmath.pi / 2)
    ranges[G] = (mpmath.mpf("9.78"), mpmath.mpf("9.84"))
    return ranges


def _fixture_matrices(fd: FixtureDerivation) -> dict:
    return {"C_T_B": (fd.simple["C_T_B"], fd.nominal_chain), "C_T_X": (fd.simple["C_T_X"], fd.actual_chain),
            "C_B_X": (fd.simple["C_B_X"], fd.correction_chain)}


def _verify_fixture(fd: FixtureDerivation, count: int, station: StationDerivation | None = None) -> Report:
    symbols = [TILT, INDEX, AZIMUTH, LAT, G, *(station or fd).deviation_symbols]
    evaluator = _Evaluator(symbols)
    points = _Points.draw(symbols, _ranges(station or fd), count)
    named = _fixture_matrices(fd)
    if station is not None:
        named["C_N_T"] = (station.simple["C_N_T"], station.turntable_chain)
        named["C_N_X"] = (station.simple["C_N_X"], station.full_chain)
    results = _check_matrices(named, evaluator, points)
    results += _identity_at_zero(fd, evaluator, points.precise)
    if station is not None and station.deviation_symbols != fd.deviation_symbols:
        results.append(_table_error_collapses(station.turntable_chain, station.deviation_symbols))
    by_name = {s.name: s for s in symbols}
    invariants = list(fd.fixture.invariants) + (list(station.station.turntable.invariants) +
                                                list(station.station.invariants) if station is not None else [])
    if invariants:  # the closed forms only where an invariant reads them: a long product takes seconds
        matrices = station.matrices() if station is not None else fd.matrices()
        outputs = station.outputs() if station is not None else matrices
        axes = _axes_once(station or fd)
        results += [_invariant(inv, matrices, outputs, evaluator, points, by_name, axes) for inv in invariants]
    path = station.station.path if station is not None else fd.fixture.path
    return Report(str(path), results)


def _table_error_collapses(chain: Sequence[Rotation], deviations: Sequence[sp.Symbol]) -> PropertyResult:
    """Exact: at zero deviations the table's chain (base, then turntable) equals its nominal chain,
    i.e. the chain `actual * nominal^T` collapses to the empty chain by the chain algebra."""
    zero = {s: 0 for s in deviations}
    nominal = [r.subs(zero) for r in chain]
    error = simplify_chain([r.inverse() for r in reversed(nominal)] + [r.subs(zero) for r in chain])
    return PropertyResult("turntable error C_N_T (C_N_T at zero)^T collapses to I at zero deviations",
                          error.is_identity, "proof", "chain algebra" if error.is_identity else f"left: {error}")


def _verify_station(sd: StationDerivation, count: int) -> Report:
    return _verify_fixture(sd.fixture, count, station=sd)


def _verify_turntable(td: TurntableDerivation, count: int) -> Report:
    symbols = [TILT, AZIMUTH, *td.deviation_symbols]
    evaluator = _Evaluator(symbols)
    points = _Points.draw(symbols, _ranges(td), count)
    named = {"C_N_T": (td.simple["C_N_T"], td.turntable.chain)}
    results = _check_matrices(named, evaluator, points)
    if td.deviation_symbols:
        results.append(_table_error_collapses(td.turntable.chain, td.deviation_symbols))
    matrices = td.matrices()
    by_name = {s.name: s for s in symbols}
    axes = _axes_once(td)
    results += [_invariant(inv, matrices, matrices, evaluator, points, by_name, axes) for inv in td.turntable.invariants]
    return Report(str(td.turntable.path), results)
