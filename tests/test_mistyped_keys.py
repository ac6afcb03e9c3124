"""A required key that is missing because it was mistyped: the error names the key that is missing and the
key it was probably mistyped as, with its line, even when another required key is missing too. Exact
messages for plan, station (and its site), fixture, turntable and truth files; exit 2 from the CLI."""

from pathlib import Path

import pytest

from fixturegen.errors import FixtureError
from fixturegen.model.documents import load
from fixturegen.model.plan import load_plan
from fixturegen.calibration.simulate import load_truth

from conftest import FIXTURES, PLANS, STATIONS


def rewrite(source: Path, folder: Path, *replacements: tuple[str, str]) -> Path:
    """`source` copied into `folder` with each (old, new) replaced once; every old text must be there."""
    text = source.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = folder / source.name
    path.write_text(text)
    return path


def line_of(path: Path, start: str) -> int:
    """1-based number of the first line of `path` that starts with `start` (indentation included)."""
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if line.startswith(start))


def error_of(loader, path: Path) -> str:
    with pytest.raises(FixtureError) as caught:
        loader(path)
    return caught.value.format()


def test_plan_sample_rate_mistyped(tmp_path):
    plan = rewrite(PLANS / "standard_flat.yaml", tmp_path, ("sample_rate: 200 Hz", "sample_rat: 200 Hz"))
    typo, first = line_of(plan, "sample_rat:"), line_of(plan, "kind:")
    assert error_of(load_plan, plan) == (
        f"{plan}:{first}:1: missing key 'sample_rate' -- did you mean the key 'sample_rat' at line {typo}?; "
        "rename 'sample_rat:' to 'sample_rate:'")


def test_plan_typo_named_when_another_required_key_is_missing(tmp_path):
    """The bug this fixes: a missing `station:` stood first and hid the hint for `sample_rat`."""
    plan = rewrite(PLANS / "standard_flat.yaml", tmp_path, ("sample_rate: 200 Hz", "sample_rat: 200 Hz"),
                   ("station: ../stations/flat.yaml\n", ""))
    typo, first = line_of(plan, "sample_rat:"), line_of(plan, "kind:")
    assert error_of(load_plan, plan) == (
        f"{plan}:{first}:1: missing key 'station'; missing key 'sample_rate' -- did you mean the key 'sample_rat' "
        f"at line {typo}?; add 'station:'; rename 'sample_rat:' to 'sample_rate:'")


def test_plan_two_typos_each_named(tmp_path):
    plan = rewrite(PLANS / "standard_flat.yaml", tmp_path, ("sample_rate: 200 Hz", "sample_rat: 200 Hz"),
                   ("station: ../", "staton: ../"))
    first = line_of(plan, "kind:")
    assert error_of(load_plan, plan) == (
        f"{plan}:{first}:1: missing key 'station' -- did you mean the key 'staton' at line {line_of(plan, 'staton:')}?; "
        f"missing key 'sample_rate' -- did you mean the key 'sample_rat' at line {line_of(plan, 'sample_rat:')}?; "
        "rename 'staton:' to 'station:'; rename 'sample_rat:' to 'sample_rate:'")


def test_station_azimuth_mistyped(tmp_path):
    station = rewrite(STATIONS / "flat.yaml", tmp_path, ("\nazimuth:", "\nazimut:"))
    assert error_of(load, station) == (
        f"{station}:1:1: missing key 'azimuth' -- did you mean the key 'azimut' at line {line_of(station, 'azimut:')}?; "
        "rename 'azimut:' to 'azimuth:'")


def test_station_azimuth_sigma_mistyped(tmp_path):
    station = rewrite(STATIONS / "flat.yaml", tmp_path, ("  sigma: 5 arcsec", "  sigam: 5 arcsec"))
    assert error_of(load, station) == (
        f"{station}:{line_of(station, '  value: 12.5 deg')}:3: azimuth: missing key 'sigma' -- did you mean the key "
        f"'sigam' at line {line_of(station, '  sigam:')}?; rename 'sigam:' to 'sigma:'")


def test_site_latitude_mistyped_and_height_missing(tmp_path):
    """Site section: the typo of one required key and a second one missing, both in one message."""
    station = rewrite(STATIONS / "flat.yaml", tmp_path, ("  latitude: 35.7 deg", "  latitud: 35.7 deg"),
                      ("  height: 1200 m\n", ""))
    assert error_of(load, station) == (
        f"{station}:{line_of(station, '  name: Example laboratory')}:3: site: missing key 'latitude' -- did you mean "
        f"the key 'latitud' at line {line_of(station, '  latitud:')}?; missing key 'height'; "
        "rename 'latitud:' to 'latitude:'; add 'height:'")


def test_fixture_deviation_value_mistyped(tmp_path):
    fixture = rewrite(FIXTURES / "fixtures" / "flat.yaml", tmp_path, ("    value: 2 deg", "    valeu: 2 deg"))
    assert error_of(load, fixture) == (
        f"{fixture}:{line_of(fixture, '  - name: alpha')}:5: deviations[0]: missing key 'value' -- did you mean the "
        f"key 'valeu' at line {line_of(fixture, '    valeu:')}?; rename 'valeu:' to 'value:'")


@pytest.mark.parametrize("source, typo", [("fixtures/flat.yaml", "chian"), ("turntables/two_axis.yaml", "chains")])
def test_chain_mistyped(tmp_path, source, typo):
    path = rewrite(FIXTURES / source, tmp_path, ("\nchain:", f"\n{typo}:"))
    assert error_of(load, path) == (
        f"{path}:{line_of(path, 'kind:')}:1: missing key 'chain' -- did you mean the key '{typo}' at line "
        f"{line_of(path, typo + ':')}?; rename '{typo}:' to 'chain:'")


@pytest.mark.parametrize("source, loader, typo", [("turntables/two_axis.yaml", load, "knd"),
                                                  ("truth/industrial.yaml", load_truth, "kin"),
                                                  ("plans/standard_flat.yaml", load_plan, "kidn")])
def test_kind_mistyped(tmp_path, source, loader, typo):
    """`kind` is checked before the schema (it picks the schema): its typo is named there too."""
    kind = (FIXTURES / source).parent.name.rstrip("s")  # the folder names the kind: plans, truth, turntables
    path = rewrite(FIXTURES / source, tmp_path, (f"kind: {kind}", f"{typo}: {kind}"))
    line = line_of(path, f"{typo}:")
    assert error_of(loader, path) == (f"{path}:{line}:1: missing key 'kind' -- did you mean the key '{typo}' at line "
                                      f"{line}?; rename '{typo}:' to 'kind:'")


def test_kind_missing_without_typo_keeps_the_valid_kinds(tmp_path):
    turntable = rewrite(FIXTURES / "turntables" / "two_axis.yaml", tmp_path, ("kind: turntable\n", ""))
    assert error_of(load, turntable).endswith(": missing key 'kind'; valid kinds: turntable, fixture, station")


def test_cli_exit_2_with_the_hint(run_cli, tmp_path):
    plan = rewrite(PLANS / "standard_flat.yaml", tmp_path, ("sample_rate: 200 Hz", "sample_rat: 200 Hz"))
    status, out, err = run_cli("simulate", plan, "--truth", FIXTURES / "truth" / "industrial.yaml",
                               "--out", tmp_path / "run")
    assert status == 2 and out == "" and "Traceback" not in err
    assert f"missing key 'sample_rate' -- did you mean the key 'sample_rat' at line {line_of(plan, 'sample_rat:')}?" in err
    assert not (tmp_path / "run").exists()


def test_an_optional_key_mistyped_beside_a_missing_one_is_named_too(tmp_path):
    """The missing key's error stands first in the file; it names the mapping's unknown keys as well, with the
    key meant where one is close, instead of hiding them until the missing key is added."""
    plan = rewrite(PLANS / "standard_flat.yaml", tmp_path, ("\ndescription: >", "\ndescripton: >"),
                   ("station: ../stations/flat.yaml\n", "station: ../stations/flat.yaml\nseed: 3\n"),
                   ("sample_rate: 200 Hz\n", ""))
    assert error_of(load_plan, plan) == (
        f"{plan}:{line_of(plan, 'kind:')}:1: missing key 'sample_rate'; unknown key 'descripton' at line "
        f"{line_of(plan, 'descripton:')} -- did you mean 'description'?; unknown key 'seed' at line "
        f"{line_of(plan, 'seed:')}; add 'sample_rate:'; valid keys here: description, kind, model, mountings, name, "
        "sample_rate, station, tests")
