"""Determinism, `fixturegen check` (fresh, stale, failing property), atomic writes, golden files.

Golden files live in tests/golden/; regenerate them with FIXTUREGEN_UPDATE_GOLDEN=1 and review the diff.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
import sympy as sp

from conftest import ROOT, UPDATE_GOLDEN
from fixturegen import cli
from fixturegen.codegen import render_station, write_station
from fixturegen.codegen.printer import ExpressionPrinter, digits17, lower
from fixturegen.codegen.spec import FunctionSpec, output_argument, scalar_argument, station_functions

GOLDEN = ROOT / "tests" / "golden"


def golden(name: str, text: str):
    path = GOLDEN / name
    if UPDATE_GOLDEN:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        pytest.skip(f"golden file {name} updated")
    assert path.exists(), f"no golden file {name}: run with FIXTUREGEN_UPDATE_GOLDEN=1"
    assert text == path.read_text(), f"{name} differs from the golden file (FIXTUREGEN_UPDATE_GOLDEN=1 to accept)"


def test_repository_generated_folder_is_fresh(capsys, monkeypatch):
    """What CI runs: exit 0 when generated/ matches a fresh derivation, verification and rendering."""
    monkeypatch.chdir(ROOT)
    assert cli.main(["check", "--points", "20"]) == 0, capsys.readouterr().out


@pytest.mark.slow
def test_check_reports_stale_missing_and_orphan_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "generated"
    shutil.copytree(ROOT / "generated", out)
    source = out / "special45" / "c" / "special45.c"
    source.write_text(source.read_text().replace("7.8539816339744831e-1", "7.8539816339744830e-1", 1))
    (out / "flat" / "metadata.json").unlink()
    (out / "removed_station").mkdir()
    assert cli.main(["check", "--points", "20", "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "special45: STALE" in text and "changed: c/special45.c" in text and "7.8539816339744830e-1" in text
    assert "missing: metadata.json" in text and "removed_station: STALE" in text
    assert cli.main(["generate", "--out", str(out)]) == 0
    shutil.rmtree(out / "removed_station")
    assert cli.main(["check", "--points", "20", "--out", str(out)]) == 0


def test_check_fails_when_a_property_fails(tmp_path, monkeypatch, capsys):
    """A fixture whose declared invariant is false fails check even with fresh files."""
    fixtures = tmp_path / "fixtures"
    shutil.copytree(ROOT / "fixtures", fixtures)
    path = fixtures / "fixtures" / "flat.yaml"
    path.write_text(path.read_text().replace("independent_of: [index, tilt]", "independent_of: [alpha]"))
    out = tmp_path / "generated"
    monkeypatch.chdir(tmp_path)
    assert cli.main(["generate", "flat", "--fixtures", "fixtures", "--out", str(out)]) == 0
    assert cli.main(["check", "flat", "--fixtures", "fixtures", "--points", "10", "--out", str(out)]) == 1
    assert "flat: a property FAILS" in capsys.readouterr().out


def test_interrupted_generate_leaves_previous_files_intact(tmp_path, derivations, monkeypatch):
    files = render_station(derivations["flat"])
    write_station(tmp_path, "flat", files)
    before = {p: p.read_bytes() for p in (tmp_path / "flat").rglob("*") if p.is_file()}
    changed = {k: v + b"\n" for k, v in files.items()}
    real_open, calls = open, []

    def failing_open(path, mode="r", *args, **kwargs):
        calls.append(path)
        if "w" in mode and len(calls) > 3:
            raise KeyboardInterrupt  # as if the user pressed Ctrl-C halfway
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr("builtins.open", failing_open)
    with pytest.raises(KeyboardInterrupt):
        write_station(tmp_path, "flat", changed)
    monkeypatch.undo()
    assert {p: p.read_bytes() for p in (tmp_path / "flat").rglob("*") if p.is_file()} == before
    write_station(tmp_path, "flat", changed)  # the next run cleans up and completes
    assert (tmp_path / "flat" / "metadata.json").read_bytes() == changed["metadata.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat"]


@pytest.mark.slow
def test_output_is_byte_identical_under_another_hash_seed_and_folder(tmp_path):
    """Sets and dicts iterate differently under another PYTHONHASHSEED; paths differ by folder."""
    copy = tmp_path / "elsewhere"
    shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".git", ".venv", "__pycache__", "generated", ".pytest_cache"))
    environment = {**os.environ, "PYTHONHASHSEED": "4242", "PYTHONPATH": str(copy)}
    subprocess.run([sys.executable, "-m", "fixturegen.cli", "generate", "--out", str(tmp_path / "out")],
                   cwd=copy, env=environment, check=True, capture_output=True)
    for station in ("flat", "special45"):
        ours = {p.relative_to(ROOT / "generated" / station): p.read_bytes()
                for p in (ROOT / "generated" / station).rglob("*") if p.is_file()}
        theirs = {p.relative_to(tmp_path / "out" / station): p.read_bytes()
                  for p in (tmp_path / "out" / station).rglob("*") if p.is_file()}
        assert ours == theirs


def test_trig_is_one_pair_per_distinct_angle_of_the_canonical_chain(derivations):
    sd = derivations["special45"]
    functions = {spec.name: lower(spec) for spec in station_functions(sd)}
    assert functions["dcm"].distinct_angles == len(sd.simple["C_N_X"].angles()) == 5
    assert functions["reference"].distinct_angles == 6  # the chain's five and the latitude
    for model in functions.values():
        assert model.trig_pairs == model.distinct_angles


def test_outputs_equal_the_derivation(derivations):
    """The spec's vector propagation gives the derivation's f_B, w_B and rate axes (50 digits)."""
    sd = derivations["special45"]
    specs = {spec.name: spec for spec in station_functions(sd)}
    point = {s: sp.Rational(k + 3, 7 + k) for k, s in enumerate(sd.inputs)}
    reference = specs["reference"].exact_outputs()
    rate = specs["rate_axes"].exact_outputs()
    derived = list(sd.f_B) + list(sd.w_B)
    derived_rate = list(sd.rate_axes["tilt"]) + list(sd.rate_axes["index"])
    for got, want in zip(reference + rate, derived + derived_rate):
        assert abs(sp.N((got - want).subs(point), 50)) < 1e-45


# --- printer ------------------------------------------------------------------------------------

x, y, z = sp.symbols("x y z", real=True)
PRINTER_CASES = [
    sp.sin(-x) * y,  # -> -(sin x) y: canonical, hoisted
    x * 0 + y + 0,  # zeros gone
    sp.sqrt(2) / 2 * x - sp.Rational(1, 3) * y,
    x ** 2 * y - x / (y * z),
    -(x + y) * z,
    sp.cos(x + sp.pi / 4) * sp.sin(x + sp.pi / 4) + sp.cos(-y),
]


def test_printer_cases_match_golden():
    lines = []
    for number, expression in enumerate(PRINTER_CASES):
        spec = FunctionSpec(f"case{number}", "", (scalar_argument(x, "", ""), scalar_argument(y, "", ""), scalar_argument(z, "", "")),
                            (output_argument("out", sp.Matrix([expression]), "", ""),))
        model = lower(spec)
        printer = ExpressionPrinter("FG_C({})".format, model.constants, explicit_precedence=True)
        lines.append(f"# {sp.sstr(expression)}: {model.ops.text()}")
        lines += [f"{name} = {printer.print(angle)}" for name, angle in model.angles]
        lines += [f"{t.name} = {t.function}({t.angle})" for t in model.trig]
        lines += [f"{s} = {printer.print(e)}" for s, e in model.temporaries]
        lines += [f"out[{i}] = {printer.print(e)}" for _, i, e in model.outputs]
    golden("printer_cases.txt", "\n".join(lines) + "\n")


def test_digits17_round_trips_and_is_exact():
    assert digits17(sp.Integer(2)) == "2.0"
    assert digits17(sp.sqrt(2) / 2) == "7.0710678118654752e-1"
    assert float(digits17(sp.pi)) == float(sp.pi)
    assert digits17(sp.Rational(1458423, 20000000000)) == "7.2921150000000000e-5"


def test_printer_refuses_what_it_cannot_print():
    with pytest.raises(NotImplementedError):
        ExpressionPrinter(str).print(sp.sqrt(x))


def test_special45_reference_matches_golden(derivations):
    """The reference function in all three languages: a change here is a change to review."""
    files = render_station(derivations["special45"])
    text = []
    for path, start in (("c/special45.c", "void special45_reference("), ("c/special45.c", "void special45_reference_f("),
                        ("python/special45.py", "def reference("),
                        ("casadi/special45_casadi.py", "def _reference(")):
        body = files[path].decode()
        begin = body.index(start)
        end = body.index("\n\n", begin)
        text.append(f"== {path}\n{body[begin:end]}\n")
    golden("special45_reference.txt", "\n".join(text))
