"""Property-based fuzzing of the shipped YAML files (hypothesis): a copy of any shipped file with a
few bytes deleted, inserted, replaced or lines repeated is read by the command that reads it, and
every run ends with exit 0, 1 or 2, no traceback, within a time bound.

The quick variant runs on a fixed sequence of examples (derandomized: the same cases on every
machine); the `slow` variant (left out by `make quick`) runs 200 random ones. Expression-level
bombs (`9^999999999`, numbers of 10^5 digits) are left to the expression tests: the tokens here
are the YAML-level and value-level ones of issue 11.
"""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT
from test_limits import time_bound

from fixturegen.cli import main
from fixturegen.errors import FixtureError, UnplacedInputError

SHIPPED = sorted(p.relative_to(ROOT) for folder in ("fixtures", "examples") for p in (ROOT / folder).rglob("*.yaml"))
#: Seconds one mutated file may take, from reading to exit status (generous: a shared CI machine).
TIME_BOUND = 30

TOKENS = [
    # bytes YAML refuses, and tab
    "\x00", "\x1b", "\x7f", "\ufffe", "\t", "\r",
    # YAML structure
    ":", ": ", "- ", "-", "[", "]", "{", "}", ",", "&a ", "*a", "*b", "<<: *a", "? ", "|", ">", "'", '"', "#",
    "---\n", "...\n", "%YAML 1.1\n", "!!python/object/apply:os.system ['true']", "!!binary ", "!!set ", "\n", "\n  ",
    # values
    "", "0", "-1", "1.5", "nan", ".inf", "-.inf", "null", "~", "true", "no", "[]", "{}", "0x1F", "1_000", "0o17",
    "1 deg", "90 deg", "-0 rad", "1e3 arcsec", "index", "tilt", "A", "alpha", "alpha2", "sin(", "cos(45 deg)", ")",
    "(", "deg", "**2", "/0", "0/0", "+", "*", "__import__('os')", "kind: plan", "kind: fixture", "name: x",
]


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A copy of fixtures/ and examples/, so that relative references of a mutated file still resolve."""
    root = tmp_path_factory.mktemp("shipped")
    for folder in ("fixtures", "examples"):
        shutil.copytree(ROOT / folder, root / folder)
    for relative in SHIPPED:
        if kind_of(relative) == "columns":  # what an import map reads: a tiny log and its sections
            folder = root / relative.parent
            (folder / "log.csv").write_text("PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                            + "".join(f"{k},0.1,0.2,9.8,0.01,0.02,0.03\n" for k in range(4)))
            (folder / "sections.csv").write_text("id,start,end\n1,0,2\n2,2,4\n")
    return root


@st.composite
def mutated(draw):
    """(shipped file, mutated text): one to three edits at random places."""
    relative = draw(st.sampled_from(SHIPPED))
    text = (ROOT / relative).read_text()
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["delete", "insert", "replace", "repeat line"]))
        payload = draw(st.one_of(st.sampled_from(TOKENS), st.text(alphabet=":-[]{},&*!|>'\"# \n\t0123456789ae.",
                                                                   max_size=8)))
        span = draw(st.integers(1, 20))
        if kind == "delete":
            text = text[:at] + text[at + span:]
        elif kind == "insert":
            text = text[:at] + payload + text[at:]
        elif kind == "replace":
            text = text[:at] + payload + text[at + span:]
        else:
            start = text.rfind("\n", 0, at) + 1
            end = text.find("\n", at)
            line = text[start:end + 1 if end >= 0 else len(text)]
            text = text[:start] + line * draw(st.integers(2, 50)) + text[start:]
    return relative, text


def kind_of(relative: Path) -> str:
    """The shipped file's kind (its `kind:` line); the printed-matrix examples have none: 'matrix'."""
    match = re.search(r"^kind:\s*(\w+)", (ROOT / relative).read_text(), re.MULTILINE)
    return match.group(1) if match else "matrix"


#: What reads each kind of shipped file.
READERS = {"turntable": "verify", "fixture": "verify", "station": "verify", "plan": "load", "truth": "load",
           "matrix": "compare", "columns": "import"}


def run(tree: Path, relative: Path, text: str) -> tuple[int, str]:
    """Run what reads this kind of file on the mutated copy; (exit status, stderr)."""
    path = tree / relative.parent / f"mutated_{relative.name}"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    reader = READERS[kind_of(relative)]
    if reader == "load":  # loading is what reads them; simulate/calibrate only add arithmetic
        from fixturegen.model.plan import load_plan
        from fixturegen.calibration.simulate import load_truth
        try:
            (load_plan if kind_of(relative) == "plan" else load_truth)(path)
            return 0, ""
        except (FixtureError, UnplacedInputError) as error:
            return 2, str(error)
    if reader == "compare":
        args = ["compare", str(tree / "fixtures" / "fixtures" / "special45.yaml"), "--matrix", str(path)]
    elif reader == "import":  # a four-row log of the map's columns beside it
        args = ["import", str(tree / relative.parent / "log.csv"), "--columns", str(path), "--out",
                str(tree / relative.parent / f"out_{time.monotonic_ns()}.npz")]
    else:
        args = ["verify", "--points", "2", str(path)]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(args)
    return status, err.getvalue()


def check(tree: Path, case: tuple[Path, str]) -> None:
    relative, text = case
    started = time.monotonic()
    with time_bound(TIME_BOUND):
        status, err = run(tree, relative, text)
    assert status in (0, 1, 2), (relative, text, err)
    assert "Traceback" not in err and "internal error" not in err, (relative, text, err)
    assert time.monotonic() - started < TIME_BOUND


QUICK = settings(max_examples=15, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@QUICK
@given(case=mutated())
def test_mutated_shipped_files_end_cleanly(tree, case):
    check(tree, case)


@pytest.mark.slow
@settings(QUICK, max_examples=200, derandomize=False)
@given(case=mutated())
def test_mutated_shipped_files_end_cleanly_many(tree, case):
    check(tree, case)


def test_every_shipped_file_is_fuzzed():
    """The kinds the runner knows cover every shipped file (a new folder would be fuzzed by verify)."""
    assert {p.parts[1] for p in SHIPPED if p.parts[0] == "fixtures"} == {"fixtures", "plans", "stations", "truth",
                                                                          "turntables"}
    assert {kind_of(p) for p in SHIPPED} <= set(READERS), {kind_of(p) for p in SHIPPED} - set(READERS)
    assert {kind_of(p) for p in SHIPPED if p.parts[0] == "examples"} >= {"matrix", "columns", "plan", "station"}
