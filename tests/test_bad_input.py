"""Bad input: exit status 2, `file:line:column: field: problem; what would be valid`, no traceback,
nothing written. One test per case of issue 2."""

import textwrap
from pathlib import Path

import pytest

from conftest import FIXTURES

FLAT = (FIXTURES / "fixtures" / "flat.yaml").read_text()
TURNTABLE = (FIXTURES / "turntables" / "two_axis.yaml").read_text()
STATION = (FIXTURES / "stations" / "flat.yaml").read_text()


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def line_of(text: str, fragment: str) -> int:
    """1-based line number of the first line containing `fragment`."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


def expect_error(run_cli, tmp_path, path: Path, line: int, column: int | None, *phrases: str):
    before = sorted(p.name for p in tmp_path.iterdir())
    status, out, err = run_cli("verify", path)
    assert status == 2, (out, err)
    assert out == ""  # nothing reported as derived
    assert "Traceback" not in err
    location = f"{path.name}:{line}:" + (f"{column}:" if column is not None else "")
    assert location in err, err
    for phrase in phrases:
        assert phrase in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    return err


def test_yaml_syntax_error(run_cli, tmp_path):
    text = FLAT.replace("  - y: 90 deg", "  - y: [90 deg")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "deviations:"), None, "YAML syntax error")


def test_unknown_key(run_cli, tmp_path):
    text = FLAT.replace("    sigma: 10 arcsec", "    sigma: 10 arcsec\n    tolerance: 5 arcsec")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "tolerance:"), 5, "unknown key 'tolerance'",
                 "valid keys here: description, name, range, sigma, sign_convention, value")


def test_unknown_axis(run_cli, tmp_path):
    text = FLAT.replace("  - y: 90 deg", "  - w: 90 deg")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "- w: 90 deg"), 5, "unknown axis 'w'", "valid axes: x, y, z")


def test_angle_without_unit(run_cli, tmp_path):
    text = FLAT.replace("  - y: 90 deg", "  - y: 90")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "- y: 90"), 8, "chain[1].y", "angle without unit",
                 "deg, arcmin, arcsec, rad, mrad, urad")


def test_unknown_unit(run_cli, tmp_path):
    text = FLAT.replace("  - y: 90 deg", "  - y: 90 grad")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "- y: 90 grad"), 11, "unknown unit 'grad'",
                 "valid angle units: deg")


def test_undefined_symbol(run_cli, tmp_path):
    text = FLAT.replace("  - z: index + alpha ", "  - z: index + beta ")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "index + beta"), 16, "undefined symbol 'beta'",
                 "defined here: alpha, index")


def test_duplicate_deviation_names(run_cli, tmp_path):
    text = FLAT.replace("invariants:", textwrap.dedent("""\
          - name: alpha
            value: 1 arcsec
            sigma: 1 arcsec
            sign_convention: positive up
        invariants:"""))
    path = write(tmp_path, "f.yaml", text)
    second = [i for i, line in enumerate(text.splitlines(), 1) if "- name: alpha" in line][1]
    expect_error(run_cli, tmp_path, path, second, 11, "duplicate deviation name 'alpha'",
                 f"first at line {line_of(text, '- name: alpha')}")


def test_deviation_without_value(run_cli, tmp_path):
    text = FLAT.replace("    value: 2 deg\n", "")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "- name: alpha"), 5, "missing key 'value'",
                 "give the measured value with a unit")


def test_deviation_with_non_numeric_value(run_cli, tmp_path):
    text = FLAT.replace("    value: 2 deg", "    value: two deg")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "value: two deg"), 12, "deviations[0].value",
                 "is not a number", "e.g. '0.268 deg'")


@pytest.mark.parametrize("value,unit", [("-40 m", "m"), ("-40 arcsecs", "arcsecs")])
def test_deviation_with_a_unit_that_is_not_an_angle(run_cli, tmp_path, value, unit):
    text = FLAT.replace("    value: 2 deg", f"    value: {value}")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, f"value: {value}"), 12, "deviations[0].value",
                 f"'{value}' has the unit '{unit}', not an angle unit", "e.g. '0.268 deg'")


def test_empty_chain(run_cli, tmp_path):
    text = TURNTABLE.split("chain:")[0] + "chain: []\n"
    path = write(tmp_path, "t.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "chain: []"), 8, "empty list",
                 "list at least one rotation")


def test_missing_referenced_file(run_cli, tmp_path):
    write(tmp_path, "flat.yaml", FLAT)
    text = STATION.replace("../turntables/two_axis.yaml", "no_such_table.yaml") \
        .replace("../fixtures/flat.yaml", "flat.yaml")
    path = write(tmp_path, "s.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "turntable:"), 12, "file not found",
                 "no_such_table.yaml")


def test_circular_reference(run_cli, tmp_path):
    write(tmp_path, "table.yaml", TURNTABLE)
    text = STATION.replace("../turntables/two_axis.yaml", "table.yaml").replace("../fixtures/flat.yaml", "s.yaml")
    path = write(tmp_path, "s.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "fixture:"), 10, "circular reference: s.yaml -> s.yaml")


def test_reference_of_the_wrong_kind(run_cli, tmp_path):
    write(tmp_path, "flat.yaml", FLAT)
    text = STATION.replace("../turntables/two_axis.yaml", "flat.yaml").replace("../fixtures/flat.yaml", "flat.yaml")
    path = write(tmp_path, "s.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "turntable:"), 12, "'flat.yaml' is a fixture file",
                 "refer to a turntable file")


def test_duplicate_yaml_key(run_cli, tmp_path):
    text = FLAT.replace("kind: fixture\n", "kind: fixture\nkind: fixture\n")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "kind:") + 1, 1, "duplicate key")


def test_unknown_kind(run_cli, tmp_path):
    text = FLAT.replace("kind: fixture", "kind: jig")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "kind: jig"), 7, "unknown document kind 'jig'",
                 "valid kinds: turntable, fixture, station")


def test_test_variable_in_the_wrong_file(run_cli, tmp_path):
    text = FLAT.replace("  - z: index + alpha ", "  - z: tilt + alpha ")
    path = write(tmp_path, "f.yaml", text)
    expect_error(run_cli, tmp_path, path, line_of(text, "tilt + alpha"), 8, "undefined symbol 'tilt'")


def test_bad_set_value(run_cli):
    status, out, err = run_cli("eval", FIXTURES / "stations" / "flat.yaml", "--set", "tilt=90", "--set", "index=0deg")
    assert status == 2 and out == ""
    assert "--set: tilt: angle without unit in '90'" in err


def test_unknown_set_name(run_cli):
    status, _, err = run_cli("eval", FIXTURES / "fixtures" / "flat.yaml", "--set", "beta=1deg")
    assert status == 2
    assert "unknown name 'beta'; valid here: index, alpha" in err


def test_a_plan_given_to_verify(run_cli):
    status, out, err = run_cli("verify", FIXTURES / "plans" / "standard_flat.yaml")
    assert status == 2 and out == ""
    assert "standard_flat.yaml:6:7: kind: a plan file is not a turntable, fixture or station" in err
    assert "give it to 'fixturegen simulate' or 'fixturegen calibrate'" in err
    status, out, err = run_cli("verify", FIXTURES / "truth" / "paper_flat_azimuth.yaml")
    assert status == 2 and "a truth file is not a turntable, fixture or station; give it to 'fixturegen simulate " \
        "--truth'; verify its station file" in err
