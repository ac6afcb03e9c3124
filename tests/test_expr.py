"""Angles as engineers write them (issue 12) and the expression limits (issue 11): values against
independent exact arithmetic, and every hostile input of the issues as a named test that ends in
exit 2 with file:line:column, what is wrong and what is valid, within a second."""

from __future__ import annotations

import math
import time
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from conftest import FIXTURES, STATIONS, write
from fixturegen.errors import FixtureError, Location
from fixturegen.model.expr import MAX_DEPTH, MAX_DIGITS, MAX_EXPONENT, MAX_LENGTH, MAX_POWER, parse_angle
from fixturegen.calibration.simulate import load_truth
from fixturegen.model.plan import load_plan

HERE = Location("f.yaml", 4, 8, "chain[0].z")
ALPHA = sp.Symbol("alpha", real=True)


def degrees(d: int, m: int = 0, s: int = 0) -> sp.Expr:
    """d deg m arcmin s arcsec in rad, exact, from the sexagesimal definition."""
    return sp.Rational(Fraction(d) + Fraction(m, 60) + Fraction(s, 3600)) * sp.pi / 180


@pytest.mark.parametrize("text, expected", [
    ("90°", degrees(90)),
    ("90 °", degrees(90)),
    ("\u221245 deg", -degrees(45)),  # Unicode minus
    ("\u2212 45°", -degrees(45)),
    ("89 deg 59 arcmin 30 arcsec", degrees(89, 59, 30)),
    ("89°59'30\"", degrees(89, 59, 30)),
    ("89° 59′ 30″", degrees(89, 59, 30)),
    ("-89°59'30\"", -degrees(89, 59, 30)),  # the sign belongs to the whole angle
    ("\u22120°30'", -degrees(0, 30)),
    ("12 deg 30 arcsec", degrees(12, 0, 30)),
    ("pi/4 rad", sp.pi / 4),
    ("pi rad", sp.pi),
    ("2*pi/3 rad", 2 * sp.pi / 3),
    ("1/3 deg", sp.pi / 540),
    ("2*45 deg", sp.pi / 2),
    ("(90 - 45) deg", sp.pi / 4),
    ("45 deg / 2", sp.pi / 8),
    ("0 deg", 0),
])
def test_angles_as_engineers_write_them(text, expected):
    assert sp.simplify(parse_angle(text, {}, HERE) - expected) == 0


def test_a_unit_after_an_angle_applies_to_its_own_number():
    assert parse_angle("alpha + 2*30 arcsec", {"alpha": ALPHA}, HERE) == ALPHA + degrees(0, 1)
    assert parse_angle("90° - alpha", {"alpha": ALPHA}, HERE) == sp.pi / 2 - ALPHA


@pytest.mark.parametrize("text, column, phrases", [
    ("0", 8, ["angle without unit in '0'", "e.g. '0 deg'"]),
    ("pi", 8, ["angle without unit in 'pi'", "e.g. 'pi/4 rad'"]),
    ("pi/4", 8, ["needs an angle", "'pi/4 rad'"]),
    ("89 deg 59", 15, ["number 59 after an angle has no unit", "89 deg 59 arcmin 30 arcsec"]),
    ("89 deg 61 arcmin", 15, ["61 arcmin is not below 60"]),
    ("30 arcmin 5 deg", 20, ["deg after arcmin", "deg, then arcmin, then arcsec"]),
    ("°", 8, ["unit '°' without a number"]),
    ("alpha °", 14, ["unit '°' after an angle"]),
])
def test_bad_angles_say_what_is_valid(text, column, phrases):
    with pytest.raises(FixtureError) as caught:
        parse_angle(text, {"alpha": ALPHA}, HERE)
    message = caught.value.format()
    assert message.startswith(f"f.yaml:4:{column}: chain[0].z: "), message
    for phrase in phrases:
        assert phrase in message, message


def test_pi_is_reserved_and_a_deviation_cannot_take_it(run_cli, tmp_path):
    text = (FIXTURES / "fixtures" / "flat.yaml").read_text().replace("name: alpha", "name: pi") \
        .replace("index + alpha", "index + pi")
    status, _, err = run_cli("verify", write(tmp_path / "f.yaml", text))
    assert status == 2 and "deviation name 'pi' is reserved" in err


def test_every_file_kind_takes_the_same_angle_syntax(run_cli, tmp_path):
    """Chains (fixture), deviation values, plan tests and mounting rotations: one parser."""
    fixture = (FIXTURES / "fixtures" / "flat.yaml").read_text().replace("- y: 90 deg", "- y: 90°") \
        .replace("value: 2 deg", "value: 1°59'59\"")
    path = write(tmp_path / "flat.yaml", fixture)
    status, out, err = run_cli("verify", path)
    assert status == 0, out + err  # the paper's Eq. (3) and (5) still hold with 90° written as a sign
    status, out, _ = run_cli("eval", path, "--set", "index=0°", "--json")
    assert status == 0 and f'"alpha": {float(degrees(1, 59, 59))!r}' in out
    plan = write(tmp_path / "plan.yaml", f"""
        kind: plan
        name: syntax
        station: {STATIONS / 'special45.yaml'}
        sample_rate: 100 Hz
        mountings:
          - name: turned
            rotation:
              - z: pi rad
        tests:
          - {{id: 1, type: static, tilt: "89°59'30\\"", index: \u221245 deg, duration: 1 s}}
          - {{id: 2, type: static, tilt: pi/2 rad, index: 12 deg 30 arcmin, duration: 1 s, mounting: turned}}
        """)
    loaded = load_plan(plan)
    assert loaded.test(1).tilt == pytest.approx(float(degrees(89, 59, 30)), rel=1e-15)
    assert loaded.test(1).index == pytest.approx(-math.pi / 4, rel=1e-15)
    assert loaded.test(2).tilt == pytest.approx(math.pi / 2, rel=1e-15)
    assert loaded.test(2).index == pytest.approx(float(degrees(12, 30)), rel=1e-15)
    assert np.allclose(loaded.mounting("turned").rotation, [[-1, 0, 0], [0, -1, 0], [0, 0, 1]], rtol=0, atol=1e-15)
    truth = (FIXTURES / "truth" / "paper_special45.yaml").read_text()
    assert "alpha2: -0.268 deg" in truth
    truth = truth.replace("alpha2: -0.268 deg", "alpha2: \u22120°16'4.8\"")  # -0.268 deg = -16 arcmin 4.8 arcsec
    loaded_truth = load_truth(write(tmp_path / "truth.yaml", truth))
    assert loaded_truth.deviations["alpha2"] == pytest.approx(-0.268 * math.pi / 180, rel=1e-15)


# --- expression limits: hostile input ends in exit 2 at once ---------------------------------------

def hostile(run_cli, tmp_path, replace: tuple[str, str], column: int, *phrases: str) -> str:
    """Put `replace` into the shipped flat fixture, verify it: exit 2 within a second, nothing written."""
    source = (FIXTURES / "fixtures" / "flat.yaml").read_text()
    assert replace[0] in source
    text = source.replace(*replace)
    path = write(tmp_path / "f.yaml", text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if replace[1].splitlines()[-1][:20] in row)
    started = time.process_time()
    status, out, err = run_cli("verify", path)
    assert time.process_time() - started < 1.0
    assert status == 2 and out == "" and "Traceback" not in err, err
    assert f"f.yaml:{line}:{column}: " in err, err[:300]
    for phrase in phrases:
        assert phrase in err, err[:300]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.yaml"]
    return err


def test_1000_nested_parentheses(run_cli, tmp_path):
    angle = "(" * 1000 + "90 deg" + ")" * 1000
    hostile(run_cli, tmp_path, ("y: 90 deg", f"y: {angle}"), 8 + MAX_DEPTH, "nested too deeply (parentheses",
            f"at most {MAX_DEPTH} levels")


def test_minus_repeated_ten_thousand_times(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: " + "-" * 10**4 + "90 deg"), 8 + MAX_DEPTH,
            "nested too deeply (signs in a row)")


def test_sin_nested_a_thousand_times_in_an_equals_matrix(run_cli, tmp_path):
    element = "sin(" * 1000 + "index" + ")" * 1000
    err = hostile(run_cli, tmp_path, ("- [0, 0, -1]\n      - [-sin(index), ", f"- [0, 0, -1]\n      - [{element}, "),
                  10 + 4 * MAX_DEPTH + 3, "invariants[0].equals[1][0]", "nested too deeply")
    assert len(err) < 400  # the message does not repeat the expression


def test_power_with_a_huge_exponent(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: 9^999999999 * 1 deg"), 10, "power 999999999 is too large",
            f"whole exponents up to {MAX_POWER}")


def test_parenthesised_power_of_two(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: (2^99999999) * 1 deg"), 11, "power 99999999 is too large")


def test_powers_of_powers_cannot_grow_past_the_limit(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: ((2^64)^64)^64 * 1 deg"), 16, "makes a number beyond about 1e300")


def test_exponent_of_a_billion(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: 1e999999999 deg"), 8, "exponent of 1e999999999 is out of range",
            f"exponents from -{MAX_EXPONENT} to {MAX_EXPONENT}")


def test_exponent_of_minus_a_billion(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: 1e-999999999 deg"), 8, "exponent of 1e-999999999 is out of range")


def test_number_of_a_hundred_thousand_digits(run_cli, tmp_path):
    err = hostile(run_cli, tmp_path, ("value: 2 deg", "value: " + "7" * 10**5 + " deg"), 12,
                  "has 100000 digits", f"at most {MAX_DIGITS} significant digits")
    assert len(err) < 400


def test_product_of_large_numbers(run_cli, tmp_path):
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: 1e300*1e300*1e300 deg"), 8, "is out of range",
            "within about 1e-300 .. 1e300")


def test_sum_of_a_hundred_thousand_terms(run_cli, tmp_path):
    # Written tersely: ruamel alone needs about 1.5 us per character of a plain scalar.
    hostile(run_cli, tmp_path, ("y: 90 deg", "y: " + "+".join(["1°"] * 10**5)), 8,
            "expression of 299999 characters is too long", f"at most {MAX_LENGTH} characters")
    started = time.process_time()
    with pytest.raises(FixtureError, match="too long"):
        parse_angle(" + ".join(["1 deg"] * 10**5), {}, HERE)
    assert time.process_time() - started < 0.1


def test_site_height_number_is_checked_too(run_cli, tmp_path):
    text = (STATIONS / "flat.yaml").read_text()
    assert "height:" in text
    text = "\n".join("  height: 1e999999999 m" if row.strip().startswith("height:") else row
                     for row in text.splitlines())
    text = text.replace("../turntables/", f"{FIXTURES}/turntables/").replace("../fixtures/", f"{FIXTURES}/fixtures/")
    started = time.process_time()
    status, _, err = run_cli("verify", write(tmp_path / "s.yaml", text))
    assert time.process_time() - started < 1.0
    assert status == 2 and "exponent of 1e999999999 is out of range" in err and "site.height" in err


def test_within_the_limits_long_expressions_are_quick():
    """The largest sum the length limit allows is parsed in well under a second."""
    text = " + ".join(["1 arcsec"] * (MAX_LENGTH // 11))
    started = time.process_time()
    value = parse_angle(text, {}, HERE)
    assert time.process_time() - started < 0.5
    assert value == (MAX_LENGTH // 11) * sp.pi / 648000
