"""`fixturegen verify`, `eval`, `compare` and `metrics` as a user runs them."""

import json

import mpmath
import numpy as np
import pytest

import wgs84
from conftest import FIXTURES, ROOT
from fixturegen.units import DEG


def test_every_shipped_file_verifies(run_cli):
    paths = sorted(FIXTURES.rglob("*.yaml"))
    paths = [p for p in paths if "kind: plan" not in p.read_text() and "truth" not in p.parts]
    status, out, err = run_cli("verify", *paths)
    assert status == 0, out + err
    assert "FAIL" not in out
    for needed in ["proper rotation by construction (proof)", "C_B_X = I at zero deviations (exact)",
                   "(numeric (100 points in float64, 5 at 50 digits))", "invariant 'paper Eq. (3)' (exact)",
                   "invariant 'paper Eq. (6)' (exact)", "invariant 'X accelerometer zero at 90 deg tilt' (exact)"]:
        assert needed in out


def test_a_false_invariant_fails_with_status_1(run_cli, tmp_path):
    text = (FIXTURES / "fixtures" / "flat.yaml").read_text().replace(
        "    matrix: C_B_X\n    independent_of: [index, tilt]", "    matrix: C_T_B\n    independent_of: [index]")
    path = tmp_path / "flat.yaml"
    path.write_text(text)
    status, out, _ = run_cli("verify", path)
    assert status == 1
    assert "[FAIL] invariant 'correction independent of index'" in out
    assert "max |dC_T_B/d(index)|" in out


def test_a_wrong_declared_matrix_fails(run_cli, tmp_path):
    text = (FIXTURES / "fixtures" / "flat.yaml").read_text().replace(
        "      - [-sin(index), cos(index), 0]", "      - [sin(index), cos(index), 0]")
    path = tmp_path / "flat.yaml"
    path.write_text(text)
    status, out, _ = run_cli("verify", path)
    assert status == 1
    assert "[FAIL] invariant 'paper Eq. (3)'" in out and "(row, column) [(2, 1)]" in out


def test_eval_json_matches_independent_numbers(run_cli):
    status, out, _ = run_cli("eval", FIXTURES / "stations" / "special45.yaml",
                             "--set", "tilt=30deg", "--set", "index=120deg", "--set", "alpha2=-0.268deg", "--json")
    assert status == 0
    data = json.loads(out)
    for key in ("C_T_B", "C_B_X", "C_N_X", "f_B", "w_B", "metrics"):
        assert key in data
    from test_derive import rx, rz

    a2, a3, tilt, index, az = -0.268 * DEG, -0.012 * DEG, 30 * DEG, 120 * DEG, 12.5 * DEG
    c_b_x = rx(a3) @ rx(45 * DEG) @ rz(-a2) @ rx(-45 * DEG)
    c_n_x = c_b_x @ rx(-45 * DEG) @ rz(index) @ rx(tilt) @ rz(az)
    assert np.abs(np.array(data["C_B_X"]) - c_b_x).max() < 1e-15
    assert np.abs(np.array(data["C_N_X"]) - c_n_x).max() < 1e-15
    assert np.abs(np.array(data["f_B"]) + c_n_x @ [0, 0, 9.79573]).max() < 1e-14
    angle = float(mpmath.acos((mpmath.mpf(np.trace(c_b_x)) - 1) / 2))
    assert data["metrics"]["angle_rad"] == pytest.approx(angle, rel=1e-6)
    assert data["metrics"]["inf_norm"] == pytest.approx(np.abs(c_b_x).sum(axis=1).max(), abs=1e-15)


def test_eval_requires_test_variables(run_cli):
    status, _, err = run_cli("eval", FIXTURES / "stations" / "flat.yaml", "--set", "index=0deg")
    assert status == 2 and "test variable(s) tilt not set" in err


def test_compare_finds_the_misprinted_element_of_eq8(run_cli):
    status, out, _ = run_cli("compare", FIXTURES / "fixtures" / "special45.yaml",
                             "--matrix", ROOT / "examples" / "paper" / "eq8_as_printed.yaml")
    assert status == 1
    assert "1 element(s) differ" in out and "(2, 2): derived" in out
    assert "the typed matrix is NOT a proper rotation" in out


def test_compare_accepts_the_corrected_eq8(run_cli):
    status, out, _ = run_cli("compare", FIXTURES / "stations" / "special45.yaml",
                             "--matrix", ROOT / "examples" / "paper" / "eq8_corrected.yaml")
    assert status == 0
    assert "equals the derived one exactly" in out and "is a proper rotation" in out


def test_compare_with_a_matrix_file_of_bare_rows_says_what_to_write(run_cli, tmp_path):
    (tmp_path / "m.yaml").write_text("- [1, 0, 0]\n- [0, 1, 0]\n- [0, 0, 1]\n")
    status, _, err = run_cli("compare", FIXTURES / "stations" / "flat.yaml", "--matrix", tmp_path / "m.yaml")
    assert status == 2 and err.strip() == (f"fixturegen: {tmp_path / 'm.yaml'}:1:1: the file is not a YAML mapping; "
                                           "give 'matrix: C_B_X' and 'rows:' with 3 lists of 3 expressions")


def test_metrics_first_order_and_sweep_plot(run_cli, tmp_path):
    plot = tmp_path / "fig6.png"
    status, out, _ = run_cli("metrics", FIXTURES / "stations" / "special45.yaml", "--sweep", "alpha2=-1deg:1deg",
                             "--sweep", "alpha3=-1deg:1deg", "--steps", "21", "--plot", plot, "--json")
    assert status == 0
    data = json.loads(out)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A turn by alpha2 about the plate junction: the body x-y plane at 45 deg, i.e. -(0, 1, 1)/sqrt(2).
    assert np.allclose(data["first_order"]["J"]["alpha2"], [0, -2 ** -0.5, -2 ** -0.5], atol=1e-15)
    assert np.allclose(data["first_order"]["J"]["alpha3"], [1, 0, 0], atol=1e-15)
    # The angle of the correction equals |J delta| to first order at the measured deviations.
    linear = np.hypot(0.268, 0.012) * 3600
    assert data["at_measured"]["angle_arcsec"] == pytest.approx(linear, rel=1e-4)
    sweep = data["sweeps"][0]
    assert sweep["trace"][10] == pytest.approx(3.0, abs=1e-15) and sweep["inf_norm"][10] == pytest.approx(1.0)
    # trace = 1 + 2 cos(theta) along the sweep, with theta = |alpha2|.
    assert np.allclose(sweep["trace"], 1 + 2 * np.cos(np.array(sweep["values_deg"]) * DEG), atol=1e-14)
    assert np.allclose(sweep["angle_arcsec"], np.abs(sweep["values_deg"]) * 3600, rtol=1e-9)


def test_metrics_rejects_an_unknown_sweep(run_cli, tmp_path):
    status, _, err = run_cli("metrics", FIXTURES / "fixtures" / "flat.yaml", "--sweep", "beta=0deg:1deg")
    assert status == 2 and "'beta' is not a deviation of this fixture; valid: alpha" in err


def test_a_false_zero_invariant_fails_and_a_bad_element_is_bad_input(run_cli, tmp_path):
    base = "kind: fixture\nname: f\nchain:\n  - z: index\ndeviations: []\ninvariants:\n"
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(base + '  - {name: a, zero: "C_T_B[2][2]", at: {index: 0 deg}}\n')
    status, out, _ = run_cli("verify", wrong)
    assert status == 1 and "[FAIL] invariant 'a'" in out and "max |C_T_B[2][2]| 1.0" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text(base + '  - {name: a, zero: "f_B[0]"}\n')
    status, _, err = run_cli("verify", bad)
    assert status == 2
    assert "bad.yaml:7:22: invariants[0].zero: 'f_B[0]' is not an output element here; write M[i][j]" in err


def test_eval_set_accepts_site_values(run_cli):
    """lat, g and height: gravity follows WGS-84 (Somigliana, computed here) unless g is measured or set."""
    def evaluate(path, *sets):
        status, out, err = run_cli("eval", path, "--set", "tilt=0deg", "--set", "index=0deg", *sets, "--json")
        assert status == 0, err
        return json.loads(out)

    flat = FIXTURES / "stations" / "flat.yaml"
    data = evaluate(flat, "--set", "lat=45deg", "--set", "height=100m")
    expected = wgs84.normal_gravity(np.pi / 4, 100.0)
    assert data["g"] == pytest.approx(expected, rel=1e-15) and data["inputs_rad"]["lat"] == pytest.approx(np.pi / 4)
    c_n_x = np.array(data["C_N_X"])
    assert np.allclose(data["w_B"], wgs84.OMEGA_IE * (np.cos(np.pi / 4) * c_n_x[:, 0] - np.sin(np.pi / 4) * c_n_x[:, 2]),
                       rtol=0, atol=1e-19)
    data = evaluate(FIXTURES / "stations" / "special45.yaml", "--set", "g=9.8 m/s^2")
    assert data["g"] == 9.8 and np.allclose(data["f_B"], -9.8 * np.array(data["C_N_X"])[:, 2], rtol=0, atol=1e-15)
    status, _, err = run_cli("eval", FIXTURES / "stations" / "special45.yaml", "--set", "tilt=0deg", "--set",
                             "index=0deg", "--set", "height=10m")
    assert status == 2 and "--set: height: the site gives a measured g, which height does not change" in err
    status, _, err = run_cli("eval", flat, "--set", "tilt=0deg", "--set", "index=0deg", "--set", "g=98 m/s^2")
    assert status == 2 and "gravity 98.0 m/s^2 is not a value on earth" in err


def test_verify_as_a_process_keeps_its_exit_status_and_output(tmp_path):
    """`python -m fixturegen.cli` (cli.main.run, as the console script): 0, 1 and 2 reach the shell, the
    report is complete and bad input is one line, with the collector frozen at exit."""
    import subprocess
    import sys

    def run(*args):
        done = subprocess.run([sys.executable, "-m", "fixturegen.cli", "verify", *map(str, args)],
                              capture_output=True, text=True, timeout=120)
        return done.returncode, done.stdout, done.stderr

    status, out, err = run(FIXTURES / "stations" / "special45.yaml")
    assert status == 0 and err == ""
    assert out.startswith(f"{FIXTURES / 'stations' / 'special45.yaml'}: all properties hold\n")
    assert out.endswith("[ok  ] invariant 'X accelerometer zero at 90 deg tilt' (exact) -- f_B[0] = 0 at the given values\n")
    wrong = tmp_path / "flat.yaml"
    wrong.write_text((FIXTURES / "fixtures" / "flat.yaml").read_text().replace(
        "      - [-sin(index), cos(index), 0]", "      - [sin(index), cos(index), 0]"))
    status, out, _ = run(wrong)
    assert status == 1 and "[FAIL] invariant 'paper Eq. (3)'" in out
    status, out, err = run(tmp_path / "missing.yaml")
    assert status == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert f"{tmp_path / 'missing.yaml'}: file not found" in err


def test_verify_in_process_leaves_the_collector_alone(run_cli):
    """cli.main.run pauses and freezes the collector for its own process; `main` called in-process must not."""
    import gc

    frozen, enabled = gc.get_freeze_count(), gc.isenabled()
    status, _, _ = run_cli("verify", FIXTURES / "stations" / "flat.yaml")
    assert status == 0
    assert (gc.get_freeze_count(), gc.isenabled()) == (frozen, enabled)
