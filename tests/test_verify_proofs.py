"""The proofs of `verify` fail on wrong input: a chain factor that is not a rotation (not orthogonal, or
det -1), a permutation that is not proper, a correction that is not the identity at zero deviations, a
declared invariant that is false; the cheap exact identity test (`_vanishes`) never calls a nonzero
expression zero; the expression evaluator agrees with numbers computed here."""

from __future__ import annotations

import dataclasses
import re

import mpmath
import numpy as np
import pytest
import sympy as sp

from conftest import FIXTURES, STATIONS, write
from rotations import rx, ry, rz
from fixturegen.derivation import verify as verify_module
from fixturegen.derivation.chain import SimpleChain, simplify_chain
from fixturegen.derivation.derive import derive, derive_fixture
from fixturegen.derivation.verify import (DIGITS, _check_matrices, _Evaluator, _factors_proper, _identity_at_zero, _Points,
                                          _vanishes, random_points, verify)
from fixturegen.model.documents import load
from fixturegen.model.rotation import Rotation
from fixturegen.model.symbols import INDEX, TILT

X, Y = sp.symbols("x y", real=True)
ALPHA = sp.Symbol("alpha", real=True)


def _failed(report) -> list[str]:
    return [r.name for r in report.results if not r.holds]


# --- elementary factors and the permutation -----------------------------------------------------

def _with_elementary(monkeypatch, wrong_z):
    """verify's elementary rotations, with the one about z replaced by `wrong_z(c, s)` (its proof re-run)."""
    right = verify_module.elementary

    def elementary(axis, angle):
        return sp.Matrix(wrong_z(sp.cos(angle), sp.sin(angle))) if axis == "z" else right(axis, angle)

    monkeypatch.setattr(verify_module, "elementary", elementary)
    verify_module._elementary_is_proper.cache_clear()
    monkeypatch.setattr(verify_module, "_elementary_is_proper",
                        verify_module._elementary_is_proper.__wrapped__)


WRONG_FACTORS = {
    "det -1 (a reflection)": lambda c, s: [[c, s, 0], [-s, c, 0], [0, 0, -1]],
    "not orthogonal, det 1 (a shear)": lambda c, s: [[1, s, 0], [0, 1, 0], [0, 0, 1]],
    "not orthogonal (scaled)": lambda c, s: [[2 * c, 2 * s, 0], [-s, c, 0], [0, 0, 1]],
    "transposed sign of one sine": lambda c, s: [[c, s, 0], [s, c, 0], [0, 0, 1]],
}


@pytest.mark.parametrize("wrong", WRONG_FACTORS.values(), ids=WRONG_FACTORS.keys())
def test_a_factor_that_is_not_a_proper_rotation_fails_the_proof(monkeypatch, wrong):
    _with_elementary(monkeypatch, wrong)
    chain = SimpleChain((Rotation("x", TILT), Rotation("z", INDEX)))
    holds, detail = _factors_proper(chain)
    assert not holds and detail == "factor Rz(index) is not a rotation"
    assert _factors_proper(SimpleChain((Rotation("x", TILT), Rotation("y", INDEX)))) == (True, "2 elementary factor(s)")


def test_verify_of_a_station_reports_the_factor(monkeypatch):
    _with_elementary(monkeypatch, WRONG_FACTORS["det -1 (a reflection)"])
    sd = derive(load(STATIONS / "flat.yaml"))
    report = verify(sd, points=4)
    assert not report.holds
    with_z = {name for name, simple in {**sd.fixture.simple, **sd.simple}.items()
              if any(r.axis == "z" for r in simple.rotations)}
    assert with_z == {"C_T_B", "C_T_X", "C_N_T", "C_N_X"}  # flat: C_B_X = Rx(-alpha)
    assert {n for n in _failed(report) if "by construction" in n} == {
        f"{m} is a proper rotation by construction" for m in with_z}
    assert "factor Rz(" in report.text() and "is not a rotation" in report.text()


@pytest.mark.parametrize("permutation", [((0, 1, 0), (1, 0, 0), (0, 0, 1)),  # orthogonal, det -1
                                         ((1, 1, 0), (0, 1, 0), (0, 0, 1)),  # det 1, not orthogonal
                                         ((2, 0, 0), (0, 1, 0), (0, 0, 1))])  # neither
def test_a_permutation_that_is_not_proper_fails_the_proof(permutation):
    holds, detail = _factors_proper(SimpleChain((Rotation("z", INDEX),), permutation))
    assert not holds and detail == "the quarter-turn permutation is not proper"


def test_a_proper_quarter_turn_permutation_passes():
    holds, detail = _factors_proper(SimpleChain((Rotation("z", INDEX),), ((0, 1, 0), (-1, 0, 0), (0, 0, 1))))
    assert holds and detail == "1 elementary factor(s) and a quarter-turn permutation"


@pytest.mark.parametrize("precise", [True, False], ids=["float64 and 50 digits", "float64 alone"])
@pytest.mark.parametrize("permutation, det_error, orthogonal", [
    (((0, 1, 0), (1, 0, 0), (0, 0, 1)), 2.0, True),  # a reflection: C C^T = I, det -1
    (((1, 1, 0), (0, 1, 0), (0, 0, 1)), 0.0, False),  # a shear: det 1, not orthogonal
])
def test_a_closed_form_that_is_not_a_rotation_fails_the_numeric_checks(permutation, det_error, orthogonal, precise):
    """The checks of det and C C^T each see it, in float64 and at 50 digits, beside the failed proof."""
    symbols = [TILT, INDEX]
    chain = (Rotation("z", INDEX), Rotation("x", TILT))
    with mpmath.workdps(DIGITS):
        points = _Points.draw(symbols, {}, 20)
        points = points if precise else _Points(points.columns, [])
        results = {r.name: r for r in _check_matrices({"M": (SimpleChain(chain, permutation), chain)},
                                                      _Evaluator(symbols), points)}
    assert not results["M is a proper rotation by construction"].holds
    assert not results["M closed form equals the product of its rotations"].holds
    rotation = results["M has det = +1 and C C^T = I"]
    assert not rotation.holds
    seen = re.fullmatch(r"max \|det - 1\| (\S+), max \|C C\^T - I\| (\S+) \((\S+) in float64\)", rotation.detail)
    det_50, orth_50, worst_float = (float(v) for v in seen.groups())
    assert worst_float > 0.5  # |det - 1| = 2, or the shear's |C C^T - I| = 1
    if precise:
        assert det_50 == pytest.approx(det_error, abs=1e-40)
        assert (orth_50 < 1e-40) == orthogonal


@pytest.mark.parametrize("slip, det_fails, orthogonality_fails", [
    (sp.diag(1, 1, -1), True, False),  # orthogonal, det -1
    (sp.Matrix([[1, 0, sp.Float("1e-25", 50)], [0, 1, 0], [0, 0, 1]]), False, True),  # det 1, C C^T - I ~ 1e-25
])
def test_a_closed_form_slip_is_seen_at_50_digits(monkeypatch, slip, det_fails, orthogonality_fails):
    """A closed form that is not the product of its factors (here: `slip` times it): the proof by
    construction cannot see it (it reads the chain), float64 does not (it evaluates the chain factor by
    factor), the 50-digit closed form does."""
    from fixturegen.derivation import chain as chain_module

    right = chain_module.product
    monkeypatch.setattr(chain_module, "product", lambda rotations: slip * right(rotations))
    symbols = [TILT, INDEX]
    chain = (Rotation("z", INDEX), Rotation("x", TILT))
    with mpmath.workdps(DIGITS):
        results = {r.name: r for r in _check_matrices({"M": (SimpleChain(chain), chain)}, _Evaluator(symbols),
                                                      _Points.draw(symbols, {}, 20))}
    assert results["M is a proper rotation by construction"].holds
    assert not results["M closed form equals the product of its rotations"].holds
    rotation = results["M has det = +1 and C C^T = I"]
    assert not rotation.holds
    seen = re.fullmatch(r"max \|det - 1\| (\S+), max \|C C\^T - I\| (\S+) \((\S+) in float64\)", rotation.detail)
    det_50, orth_50, worst_float = (float(v) for v in seen.groups())
    assert worst_float < 1e-15
    assert (det_50 > 1e-40) == det_fails and (orth_50 > 1e-40) == orthogonality_fails


# --- identity at zero deviations ------------------------------------------------------------------

def _flat_off_by(offset, in_chain: bool, in_closed_form: bool):
    """The flat fixture's derivation with the correction turned by a constant `offset` (rad) about x, in its
    chain and/or its canonical chain (from which the closed form is built)."""
    fd = derive_fixture(load(FIXTURES / "fixtures" / "flat.yaml"))
    turn = (Rotation("x", offset),)
    correction = fd.correction_chain + turn if in_chain else fd.correction_chain
    simple = dict(fd.simple)
    if in_closed_form:
        simple["C_B_X"] = simplify_chain(fd.correction_chain + turn)
    return dataclasses.replace(fd, correction_chain=correction, simple=simple)


def _identity_results(fd) -> dict[str, tuple[bool, str]]:
    symbols = [TILT, INDEX, *fd.deviation_symbols]
    with mpmath.workdps(DIGITS):
        points = random_points(symbols, {ALPHA: (-0.01, 0.01)}, 3)
        results = _identity_at_zero(fd, _Evaluator(symbols), points)
    return {r.name: (r.holds, r.method) for r in results}


@pytest.mark.parametrize("offset", [sp.Rational(1, 1000), sp.pi / 7, sp.Float("1e-30", 40)])
def test_a_correction_off_by_a_constant_is_not_the_identity(offset):
    results = _identity_results(_flat_off_by(offset, in_chain=True, in_closed_form=True))
    assert results["C_B_X = I at zero deviations"][0] is False
    assert results["correction chain collapses to I at zero deviations"] == (False, "proof")


def test_the_two_identity_checks_read_different_things():
    """The closed form and the chain are checked separately: a slip in either is seen."""
    only_closed = _identity_results(_flat_off_by(sp.Rational(1, 1000), in_chain=False, in_closed_form=True))
    assert only_closed["C_B_X = I at zero deviations"][0] is False
    assert only_closed["correction chain collapses to I at zero deviations"] == (True, "proof")
    only_chain = _identity_results(_flat_off_by(sp.Rational(1, 1000), in_chain=True, in_closed_form=False))
    assert only_chain["C_B_X = I at zero deviations"] == (True, "exact")
    assert only_chain["correction chain collapses to I at zero deviations"] == (False, "proof")


def test_a_correction_off_by_a_constant_fails_where_sympy_leaves_elements_open():
    """Rz(pi/7) then Rz(-pi/7) unmerged leaves cos(pi/7)^2 + sin(pi/7)^2, which `expand` does not reduce: those
    elements are checked at 50 digits, every one of them, and Rx(1/1000) after them is seen."""
    fd = derive_fixture(load(FIXTURES / "fixtures" / "flat.yaml"))
    turns = (Rotation("z", sp.pi / 7), Rotation("z", -sp.pi / 7))
    for tail, holds in (((), True), ((Rotation("x", sp.Rational(1, 1000)),), False)):
        simple = SimpleChain(turns + tail)
        results = _identity_results(dataclasses.replace(fd, simple={**fd.simple, "C_B_X": simple}))
        held, method = results["C_B_X = I at zero deviations"]
        assert held is holds and method.startswith("exact for ") and method.endswith(f"numeric ({DIGITS} digits) for the rest")


def test_a_long_correction_off_by_a_constant_fails_factor_by_factor():
    """Past SYMBOLIC_FACTORS factors the closed form is not built; the canonical chain is evaluated instead."""
    fd = derive_fixture(load(FIXTURES / "fixtures" / "flat.yaml"))
    symbols = sp.symbols("d1:11", real=True)
    deviations = tuple(dataclasses.replace(fd.fixture.deviations[0], name=str(d), symbol=d) for d in symbols)
    fd = dataclasses.replace(fd, fixture=dataclasses.replace(fd.fixture, deviations=deviations))
    correction = tuple(Rotation(axis, d) for axis, d in zip("xyzxyzxyzx", symbols))
    for offset, holds in ((None, True), (sp.Rational(1, 10 ** 30), False)):
        simple = simplify_chain(correction + ((Rotation("y", offset),) if offset else ()))
        assert len(simple.rotations) > verify_module.SYMBOLIC_FACTORS
        results = _identity_results(dataclasses.replace(fd, simple={**fd.simple, "C_B_X": simple}))
        assert results["C_B_X = I at zero deviations"] == (holds, f"numeric ({DIGITS} digits)")


# --- declared invariants ----------------------------------------------------------------------------

def test_a_false_axis_invariant_fails_and_shows_the_derived_axis(run_cli, tmp_path):
    text = (FIXTURES / "fixtures" / "special45.yaml").read_text()
    assert "    axis: [sin(index), -cos(index), 0]" in text
    path = write(tmp_path / "special45.yaml", text.replace("    axis: [sin(index), -cos(index), 0]",
                                                            "    axis: [sin(index), cos(index), 0]"))
    status, out, _ = run_cli("verify", path)
    assert status == 1
    assert "[FAIL] invariant 'plate junction horizontal in T'" in out
    assert ("the first-order axis of alpha2 in T is [sin(index), -cos(index), 0], not as declared (element(s) [2])"
            in out)


def test_a_true_axis_invariant_written_otherwise_is_proved_exactly(run_cli, tmp_path):
    """-cos(index) written as -cos(index) (sin(index)^2 + cos(index)^2): equal everywhere, by the identity."""
    text = (FIXTURES / "fixtures" / "special45.yaml").read_text().replace(
        "    axis: [sin(index), -cos(index), 0]", "    axis: [sin(index), -cos(index)*sin(index)^2 - cos(index)^3, 0]")
    status, out, err = run_cli("verify", write(tmp_path / "special45.yaml", text))
    assert status == 0, out + err
    assert "[ok  ] invariant 'plate junction horizontal in T' (exact)" in out


def test_a_false_zero_invariant_of_a_station_fails(run_cli, tmp_path):
    """f_B[0] vanishes at 90 deg tilt for the special45 station, not at 60 deg."""
    text = (STATIONS / "special45.yaml").read_text()
    assert "    at: {tilt: 90 deg, index: 0 deg}" in text
    text = text.replace("    at: {tilt: 90 deg, index: 0 deg}", "    at: {tilt: 60 deg, index: 0 deg}")
    status, out, _ = run_cli("verify", write(tmp_path / "station.yaml", text.replace("../", f"{FIXTURES}/")))
    assert status == 1
    assert "[FAIL] invariant 'X accelerometer zero at 90 deg tilt'" in out and "max |f_B[0]|" in out


# --- the exact identity test ------------------------------------------------------------------------

@pytest.mark.parametrize("zero", [
    sp.sin(X) ** 2 + sp.cos(X) ** 2 - 1,
    sp.sin(X + Y) - sp.sin(X) * sp.cos(Y) - sp.cos(X) * sp.sin(Y),
    sp.sin(X) ** 4 - sp.cos(X) ** 4 + 2 * sp.cos(X) ** 2 - 1,
    sp.cos(X + sp.pi / 4) - sp.sqrt(2) / 2 * (sp.cos(X) - sp.sin(X)),
    sp.sin(X) ** 3 - sp.sin(X) + sp.sin(X) * sp.cos(X) ** 2,
])
def test_vanishes_proves_trigonometric_identities(zero):
    assert _vanishes(zero)


@pytest.mark.parametrize("nonzero", [
    sp.sin(X) ** 2 - sp.cos(X) ** 2,
    sp.sin(X) ** 2 + sp.cos(X) ** 2 - 1 + sp.Float("1e-40", 50),
    sp.sin(X + Y) - sp.sin(X) * sp.cos(Y),
    sp.sin(X) ** 3 - sp.sin(X),
    sp.cos(X + sp.pi / 4) - sp.sqrt(2) / 2 * (sp.cos(X) + sp.sin(X)),
    X * sp.sin(Y) ** 2 - X,
])
def test_vanishes_never_calls_a_nonzero_expression_zero(nonzero):
    assert not _vanishes(nonzero)


# --- the evaluator ----------------------------------------------------------------------------------

def test_the_evaluator_agrees_with_an_independent_product():
    """The closed form of Ry(90 deg) Rz(index + alpha) Rx(tilt) at 50 digits and in float64, against numpy."""
    simple = simplify_chain([Rotation("x", TILT), Rotation("z", INDEX + ALPHA), Rotation("y", sp.pi / 2)])
    closed = simple.matrix()
    symbols = [TILT, INDEX, ALPHA]
    points = _Points.draw(symbols, {ALPHA: (-0.01, 0.01)}, 50)
    evaluator = _Evaluator(symbols)
    columns = points.columns
    with mpmath.workdps(DIGITS):
        for point in points.precise:
            tilt, index, alpha = (float(v) for v in point)
            expected = ry(np.pi / 2) @ rz(index + alpha) @ rx(tilt)
            assert np.abs(np.array(evaluator.matrix(closed, point), dtype=float) - expected).max() < 1e-15
        values = evaluator.values_float(list(closed), columns).reshape(-1, 3, 3)
    expected = np.array([ry(np.pi / 2) @ rz(i + a) @ rx(t) for t, i, a in zip(*columns)])
    assert np.abs(values - expected).max() < 1e-15


def test_the_evaluator_hands_other_functions_to_lambdify():
    evaluator = _Evaluator([X, Y])
    expr = sp.Abs(X) * sp.atan(Y) + sp.cos(X) ** -2 + Y ** sp.Rational(3, 2)
    with mpmath.workdps(DIGITS):
        point = [mpmath.mpf(-0.75), mpmath.mpf(0.5)]
        expected = mpmath.mpf(0.75) * mpmath.atan(0.5) + mpmath.sec(-0.75) ** 2 + mpmath.mpf(0.5) ** 1.5
        assert abs(evaluator.value(expr, point) - expected) < mpmath.mpf(10) ** -45
    columns = [np.array([-0.75, 2.0]), np.array([0.5, 0.25])]
    expected = np.abs(columns[0]) * np.arctan(columns[1]) + np.cos(columns[0]) ** -2 + columns[1] ** 1.5
    assert np.allclose(evaluator.values_float([expr], columns)[:, 0], expected, rtol=1e-15, atol=0)
