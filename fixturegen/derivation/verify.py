"""Verification of derived matrices: what can be proved cheaply is proved, the rest is checked
numerically at many random points with 50 significant digits.

Proofs, and why they are enough:
* *Proper rotation by construction.* Every closed form is `P * R_n ... R_1` (chain.SimpleChain).
  Each elementary factor is shown exactly to have det = 1 and R R^T = I (cos^2 + sin^2 = 1 of one
  angle), P is an integer signed permutation with det = +1; products of proper rotations are proper.
* *Identity at zero deviations* by exact substitution into the correction's closed form, and on
  its chain (which must collapse to the empty chain).
* *Closed form = product of the file's rotations*, det = +1 and C C^T = I of the closed form itself,
  checked numerically (mpmath, 50 digits, against an independent factor-by-factor product) at
  `points` random inputs: these catch any slip in the chain algebra or in sympy's arithmetic.
Declared invariants are proved exactly where a structural or small exact check settles them, and
otherwise checked numerically; each result says which.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Sequence

import mpmath
import sympy as sp

from .chain import Rotation, SimpleChain, elementary, rotate_rows, simplify_chain
from .derive import FixtureDerivation, StationDerivation, TurntableDerivation
from ..model.documents import Invariant
from ..model.symbols import AZIMUTH, G, INDEX, LAT, TILT

DIGITS = 50
#: Agreement demanded of 50-digit evaluations: far below double precision, far above round-off.
TOLERANCE = mpmath.mpf(10) ** (-(DIGITS - 10))
DEFAULT_POINTS = 100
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

class _Evaluator:
    """50-digit evaluation of closed forms and, independently, of chains factor by factor."""

    def __init__(self, symbols: Sequence[sp.Symbol]):
        self.symbols = list(symbols)
        self._cache: dict[int, Callable] = {}
        self._trig_point, self._trig = None, {}

    def compile(self, expr) -> Callable:
        key = id(expr)
        if key not in self._cache:
            # Exact constants (sqrt(6)/4 + ...) become 60-digit floats once, not mpmath sqrt calls per point.
            numeric = expr.evalf(DIGITS + 10) if not isinstance(expr, sp.Symbol) else expr
            self._cache[key] = (sp.lambdify(self.symbols, numeric, modules="mpmath", cse=True), expr)
        return self._cache[key][0]

    def matrix(self, matrix: sp.Matrix, point: Sequence) -> list:
        values = self.compile(matrix)(*point)
        return [[mpmath.mpf(values[i][j]) if not isinstance(values, mpmath.matrix) else values[i, j]
                 for j in range(3)] for i in range(3)]

    def simple_chain(self, simple: SimpleChain, point: Sequence) -> list:
        """P * R_n ... R_1 of a canonical chain at 50 digits."""
        m = self.chain(simple.rotations, point)
        p = simple.permutation
        return [[sum(p[i][k] * m[k][j] for k in range(3) if p[i][k]) for j in range(3)] for i in range(3)]

    def cos_sin(self, angle: sp.Expr, point: Sequence) -> tuple:
        """cos and sin of an angle at a point, once per point: the file's chains share their factors
        (C_T_X and C_N_X, nominal and correction), and the trig is most of a 50-digit product's time."""
        if self._trig_point is not point:
            self._trig_point, self._trig = point, {}
        key = id(angle)
        if key not in self._trig:
            self._trig[key] = mpmath.cos_sin(self.compile(angle)(*point))
        return self._trig[key]

    def chain(self, chain: Sequence[Rotation], point: Sequence) -> list:
        result = [[mpmath.mpf(int(i == j)) for j in range(3)] for i in range(3)]
        for rotation in chain:
            # Two rows per factor (chain.rotate_rows): a plain product wastes most of its time on 0 and 1.
            result = rotate_rows(rotation.axis, *self.cos_sin(rotation.angle, point), result)
        return result


def _max_abs(a, b=None) -> mpmath.mpf:
    return max(abs(a[i][j] - (b[i][j] if b is not None else 0)) for i in range(3) for j in range(3))


def _orthogonality_error(m) -> mpmath.mpf:
    mmt = [[sum(m[i][k] * m[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    return max(abs(mmt[i][j] - (1 if i == j else 0)) for i in range(3) for j in range(3))


def _det(m):
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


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

@lru_cache(maxsize=None)
def _elementary_is_proper(axis: str) -> bool:
    """Exact, for any angle q: det R = 1 and R R^T = I, reducing sin(q)^2 to 1 - cos(q)^2."""
    q = sp.Symbol("q", real=True)
    r = elementary(axis, q)
    reduce = lambda e: sp.expand(sp.expand(e).subs(sp.sin(q) ** 2, 1 - sp.cos(q) ** 2))  # noqa: E731
    return reduce(r.det()) == 1 and (r * r.T).applyfunc(reduce) == sp.eye(3)


def _factors_proper(simple: SimpleChain) -> tuple[bool, str]:
    """Exact: every elementary factor, and the permutation, is a proper rotation."""
    for rotation in simple.rotations:
        if not _elementary_is_proper(rotation.axis):
            return False, f"factor {rotation} is not a rotation"
    p = sp.Matrix(simple.permutation)
    if p.det() != 1 or p * p.T != sp.eye(3):
        return False, "the quarter-turn permutation is not proper"
    return True, f"{len(simple.rotations)} elementary factor(s)" + (
        "" if simple.permutation == ((1, 0, 0), (0, 1, 0), (0, 0, 1)) else " and a quarter-turn permutation")


def _check_matrices(named: dict[str, tuple[SimpleChain, Sequence[Rotation]]], evaluator: _Evaluator,
                    points: list[list]) -> list[PropertyResult]:
    results = []
    method = f"numeric ({len(points)} points, {DIGITS} digits)"
    for name, (simple, chain) in named.items():
        holds, detail = _factors_proper(simple)
        results.append(PropertyResult(f"{name} is a proper rotation by construction", holds, "proof", detail))
        # The sympy expression of a long product is a DAG whose subtrees repeat; walking it as a tree
        # (evalf, subs) costs ~3^n. Past SYMBOLIC_FACTORS factors, evaluate the canonical chain
        # factor by factor instead: the very product the closed form is built from.
        symbolic = len(simple.rotations) <= SYMBOLIC_FACTORS
        closed = simple.matrix() if symbolic else None
        worst_chain = worst_orth = worst_det = mpmath.mpf(0)
        for point in points:
            m = evaluator.matrix(closed, point) if symbolic else evaluator.simple_chain(simple, point)
            worst_chain = max(worst_chain, _max_abs(m, evaluator.chain(chain, point)))
            worst_orth = max(worst_orth, _orthogonality_error(m))
            worst_det = max(worst_det, abs(_det(m) - 1))
        how = "" if symbolic else f", canonical chain of {len(simple.rotations)} factors evaluated factor by factor"
        results.append(PropertyResult(f"{name} closed form equals the product of its rotations",
                                      worst_chain < TOLERANCE, method,
                                      f"max |difference| {mpmath.nstr(worst_chain, 3)}{how}"))
        results.append(PropertyResult(f"{name} has det = +1 and C C^T = I", worst_orth < TOLERANCE and
                                      worst_det < TOLERANCE, method,
                                      f"max |det - 1| {mpmath.nstr(worst_det, 3)}, "
                                      f"max |C C^T - I| {mpmath.nstr(worst_orth, 3)}"))
    return results


def _identity_at_zero(derivation: FixtureDerivation, evaluator: "_Evaluator", points) -> list[PropertyResult]:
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
        worst = max(abs(mpmath.mpf(evaluator.compile(e)(*points[0]))) for e in open_elements)
        closed = PropertyResult("C_B_X = I at zero deviations", worst < TOLERANCE,
                                f"exact for {9 - len(open_elements)} elements, numeric ({DIGITS} digits) for the rest",
                                f"max |C_B_X - I| {mpmath.nstr(worst, 3)}")
    return [closed, collapses]


def _equal_elements(derived: sp.Expr, typed: sp.Expr, evaluator: _Evaluator, points) -> tuple[bool, str]:
    """Whether two element expressions are equal: exactly when sympy shows it, else numerically."""
    difference = sp.expand(derived - typed)
    if difference == 0:
        return True, "exact"
    worst = max(abs(mpmath.mpf(evaluator.compile(difference)(*point))) for point in points)
    if worst > TOLERANCE:
        return False, f"differs by up to {mpmath.nstr(worst, 3)}"
    if sp.simplify(sp.expand_trig(difference)) == 0:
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
               evaluator: _Evaluator, points, symbols_by_name: dict[str, sp.Symbol], derivation=None) -> PropertyResult:
    name = f"invariant '{invariant.name}'"
    numeric = f"numeric ({len(points)} points, {DIGITS} digits)"
    if invariant.deviation is not None:
        return _axis_invariant(invariant, derivation, evaluator, points)
    if invariant.independent_of:
        matrix = matrices[invariant.matrix]
        variables = [symbols_by_name[v] for v in invariant.independent_of]
        present = [v for v in variables if matrix.has(v)]
        if not present:
            return PropertyResult(name, True, "proof", f"{invariant.matrix} does not contain "
                                  f"{', '.join(invariant.independent_of)}")
        # The symbol appears; it may still cancel. Its partial derivatives must vanish everywhere.
        worst = mpmath.mpf(0)
        for variable in present:
            derivative = matrix.diff(variable)
            for point in points:
                worst = max(worst, _max_abs(evaluator.matrix(derivative, point)))
        return PropertyResult(name, worst < TOLERANCE, numeric,
                              f"max |d{invariant.matrix}/d({', '.join(map(str, present))})| {mpmath.nstr(worst, 3)}")
    if invariant.equals is not None:
        rows = compare_matrices(matrices[invariant.matrix], sp.Matrix(invariant.equals), evaluator, points)
        bad = [(i + 1, j + 1) for i, j, _, _, equal, _ in rows if not equal]
        hows = {how for *_, equal, how in rows if equal}
        if bad:
            return PropertyResult(name, False, numeric, f"{invariant.matrix} differs at (row, column) {bad}")
        return PropertyResult(name, True, "exact" if hows <= {"exact"} else numeric,
                              f"{invariant.matrix} equals the declared matrix")
    # zero: an output element vanishes at the given values, for every deviation.
    element = _element(invariant.zero, outputs).subs(invariant.at)
    if sp.simplify(element) == 0:
        return PropertyResult(name, True, "exact", f"{invariant.zero} = 0 at the given values")
    worst = max(abs(mpmath.mpf(evaluator.compile(element)(*point))) for point in points)
    return PropertyResult(name, worst < TOLERANCE, numeric, f"max |{invariant.zero}| {mpmath.nstr(worst, 3)}")


def _axis_invariant(invariant: Invariant, derivation, evaluator: _Evaluator, points) -> PropertyResult:
    """A deviation's first-order axis in B or T (metrics.deviation_axes): exact up to SYMBOLIC_FACTORS
    factors, then each element compared exactly where sympy shows it, else numerically."""
    from .metrics import deviation_axes

    name = f"invariant '{invariant.name}'"
    derived = deviation_axes(derivation, numeric=False)[invariant.deviation][invariant.axis_in]
    results = [_equal_elements(derived[k], invariant.axis[k], evaluator, points) for k in range(3)]
    bad = [k + 1 for k, (equal, _) in enumerate(results) if not equal]
    shown = ", ".join(sp.sstr(e) for e in derived)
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
        verdict = "all properties hold" if self.holds else \
            f"{sum(not r.holds for r in self.results)} propert(y/ies) FAIL"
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
    points = random_points(symbols, _ranges(station or fd), count)
    named = _fixture_matrices(fd)
    if station is not None:
        named["C_N_T"] = (station.simple["C_N_T"], station.turntable_chain)
        named["C_N_X"] = (station.simple["C_N_X"], station.full_chain)
    results = _check_matrices(named, evaluator, points)
    results += _identity_at_zero(fd, evaluator, points)
    if station is not None and station.deviation_symbols != fd.deviation_symbols:
        results.append(_table_error_collapses(station.turntable_chain, station.deviation_symbols))
    by_name = {s.name: s for s in symbols}
    invariants = list(fd.fixture.invariants) + (list(station.station.turntable.invariants) +
                                                list(station.station.invariants) if station is not None else [])
    if invariants:  # the closed forms only where an invariant reads them: a long product takes seconds
        matrices = station.matrices() if station is not None else fd.matrices()
        outputs = station.outputs() if station is not None else matrices
        results += [_invariant(inv, matrices, outputs, evaluator, points, by_name, station or fd)
                    for inv in invariants]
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
    points = random_points(symbols, _ranges(td), count)
    named = {"C_N_T": (td.simple["C_N_T"], td.turntable.chain)}
    results = _check_matrices(named, evaluator, points)
    if td.deviation_symbols:
        results.append(_table_error_collapses(td.turntable.chain, td.deviation_symbols))
    matrices = td.matrices()
    by_name = {s.name: s for s in symbols}
    results += [_invariant(inv, matrices, matrices, evaluator, points, by_name, td) for inv in td.turntable.invariants]
    return Report(str(td.turntable.path), results)
