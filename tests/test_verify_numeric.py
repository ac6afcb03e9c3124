"""The numeric checks of `verify`: float64 at every point catches a slip of double-precision size, the
50-digit points catch one far below it, and the float64 points are the ones `random_points` would draw
from the same ranges (uniform, reproducible)."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
import sympy as sp

from fixturegen.derivation.chain import SimpleChain
from fixturegen.model.rotation import Rotation
from fixturegen.model.symbols import INDEX, TILT
from fixturegen.derivation.verify import DIGITS, FLOAT_TOLERANCE, TOLERANCE, _check_matrices, _Evaluator, _Points, float_points

ALPHA = sp.Symbol("alpha", real=True)
SYMBOLS = [TILT, INDEX, ALPHA]
RANGES = {ALPHA: (-0.01, 0.01)}


def _closed_form_check(slip: float) -> tuple[bool, str]:
    """Verify a closed form Rx(tilt) Rz(index + alpha) against a chain whose last angle is off by `slip`."""
    simple = SimpleChain((Rotation("z", INDEX + ALPHA), Rotation("x", TILT)))
    chain = [Rotation("z", INDEX + ALPHA + sp.Float(slip, 60)), Rotation("x", TILT)]
    with mpmath.workdps(DIGITS):  # as verify() runs the checks
        results = _check_matrices({"M": (simple, chain)}, _Evaluator(SYMBOLS), _Points.draw(SYMBOLS, RANGES, 200))
    (equal,) = [r for r in results if "closed form equals" in r.name]
    return equal.holds, equal.detail


def test_a_true_closed_form_holds():
    holds, detail = _closed_form_check(0.0)
    assert holds, detail


@pytest.mark.parametrize("slip", [1e-3, 1e-9, FLOAT_TOLERANCE * 10])
def test_a_slip_float64_sees_fails(slip):
    holds, detail = _closed_form_check(slip)
    assert not holds, detail


@pytest.mark.parametrize("slip", [1e-20, 1e-35])
def test_a_slip_below_double_precision_fails_at_50_digits(slip):
    assert float(TOLERANCE) < slip
    holds, detail = _closed_form_check(slip)
    assert not holds, detail


def test_float_points_cover_the_declared_ranges_uniformly():
    tilt, index, alpha = float_points(SYMBOLS, RANGES, 20000)
    for values, (lo, hi) in ((tilt, (-np.pi, np.pi)), (index, (-np.pi, np.pi)), (alpha, (-0.01, 0.01))):
        assert lo <= values.min() and values.max() <= hi
        # uniform: mean and variance of U(lo, hi) within 5 standard errors
        n, width = len(values), hi - lo
        assert abs(values.mean() - (lo + hi) / 2) < 5 * width / np.sqrt(12 * n)
        assert values.var() == pytest.approx(width**2 / 12, rel=0.05)
    again = float_points(SYMBOLS, RANGES, 20000)
    assert all(np.array_equal(a, b) for a, b in zip(again, (tilt, index, alpha)))
