"""Compare a matrix typed in by hand (e.g. copied from a paper) with the derived one.

The matrix file is YAML::

    matrix: C_X_B            # which derived matrix it stands for (or a transpose of one)
    rows:                    # 3 rows of 3 expression strings over the file's symbols
      - [cos(alpha2), ..., ...]
      - ...

Each element is compared exactly where sympy shows equality, else at 100 random points with 50
digits; the result lists every element that differs and says whether the typed matrix is itself a
proper rotation (paper OCR often is not).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mpmath
import sympy as sp

from ..errors import FixtureError
from ..model.documents import STATION_MATRICES, FIXTURE_MATRICES, _Node, _read_yaml
from ..model.expr import parse_number
from .verify import DIGITS, TOLERANCE, _Evaluator, _det, _orthogonality_error, compare_matrices, random_points, _ranges

_MATRIX_FILE_KEYS = ("matrix", "rows", "description", "source")


@dataclass
class TypedMatrix:
    name: str
    rows: sp.Matrix
    path: Path


#: What a --matrix file holds.
MATRIX_FILE_FORM = "give 'matrix: C_B_X' and 'rows:' with 3 lists of 3 expressions"


def load_typed_matrix(path: Path, symbols: dict, matrices: tuple[str, ...]) -> TypedMatrix:
    root = _Node(_read_yaml(Path(path), None, valid=MATRIX_FILE_FORM), Path(path))
    for key in root.data:
        if key not in _MATRIX_FILE_KEYS:
            raise FixtureError(root.key_location(key), f"unknown key {key!r}",
                               f"valid keys: {', '.join(_MATRIX_FILE_KEYS)}")
    for key in ("matrix", "rows"):
        if key not in root.data:
            raise FixtureError(root.here(), f"missing key {key!r}",
                               MATRIX_FILE_FORM)
    name = root.data["matrix"]
    if name not in matrices:
        raise FixtureError(root.value_location("matrix"), f"unknown matrix {name!r}",
                           f"valid for this file: {', '.join(matrices)}")
    rows_node = root.child("rows")
    if not isinstance(rows_node.data, list) or len(rows_node.data) != 3 or any(
            not isinstance(r, list) or len(r) != 3 for r in rows_node.data):
        raise FixtureError(rows_node.here() if hasattr(rows_node.data, "lc") else root.value_location("rows"),
                           "rows must be 3 lists of 3 expressions", "e.g. - [cos(index), sin(index), 0]")
    rows = sp.Matrix([[parse_number(rows_node.child(i).data[j], symbols, rows_node.child(i).value_location(j))
                       for j in range(3)] for i in range(3)])
    return TypedMatrix(name, rows, Path(path))


@dataclass
class Comparison:
    name: str
    differences: list[tuple[int, int, sp.Expr, sp.Expr]]
    equal_how: set[str]
    typed_det_error: float
    typed_orthogonality_error: float

    @property
    def equal(self) -> bool:
        return not self.differences

    @property
    def typed_is_rotation(self) -> bool:
        return self.typed_det_error < float(TOLERANCE) and self.typed_orthogonality_error < float(TOLERANCE)

    def text(self) -> str:
        lines = []
        if self.equal:
            how = "exactly" if self.equal_how <= {"exact"} else "numerically (100 points, 50 digits)"
            lines.append(f"{self.name}: the typed matrix equals the derived one {how}")
        else:
            lines.append(f"{self.name}: {len(self.differences)} element(s) differ (row, column 1-based):")
            for i, j, derived, typed in self.differences:
                lines.append(f"  ({i + 1}, {j + 1}): derived {sp.sstr(derived)}")
                lines.append(f"          typed   {sp.sstr(typed)}")
        rotation = "is" if self.typed_is_rotation else "is NOT"
        lines.append(f"the typed matrix {rotation} a proper rotation (max |det - 1| {self.typed_det_error:.3g}, "
                     f"max |C C^T - I| {self.typed_orthogonality_error:.3g} over 100 random points)")
        return "\n".join(lines)


def compare(derivation, matrix_file: Path, points: int = 100) -> Comparison:
    station = derivation.station if hasattr(derivation, "station") else None
    fixture = station.fixture if station else derivation.fixture
    symbols = station.symbols() if station else {**fixture.symbols()}
    matrices = derivation.matrices()
    typed = load_typed_matrix(matrix_file, symbols, STATION_MATRICES if station else FIXTURE_MATRICES)
    inputs = [s for s in symbols.values()]
    with mpmath.workdps(DIGITS):
        evaluator = _Evaluator(inputs)
        sample = random_points(inputs, _ranges(derivation), points)
        rows = compare_matrices(matrices[typed.name], typed.rows, evaluator, sample)
        det_error = orth_error = mpmath.mpf(0)
        for point in sample:
            m = evaluator.matrix(typed.rows, point)
            det_error = max(det_error, abs(_det(m) - 1))
            orth_error = max(orth_error, _orthogonality_error(m))
    differences = [(i, j, d, t) for i, j, d, t, equal, _ in rows if not equal]
    return Comparison(typed.name, differences, {how for *_, equal, how in rows if equal},
                      float(det_error), float(orth_error))
