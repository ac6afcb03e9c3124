"""Hostile input ends cleanly: exit 2 with `file:line:col` and what would be valid, no traceback,
nothing written, in bounded time; outputs are written as one set. One test per case of issue 11
(the expression-level cases -- nesting, number length, exponents -- are in the expression tests)."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import textwrap
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from conftest import FIXTURES, PLANS, STATIONS, TRUTHS

FLAT = (FIXTURES / "fixtures" / "flat.yaml").read_text()
STANDARD_FLAT = PLANS / "standard_flat.yaml"


class TookTooLong(BaseException):
    """Raised by the alarm: a BaseException, so that no `except Exception` in the code swallows it."""


@contextmanager
def time_bound(seconds: int):
    """Fail a hang instead of stalling the suite (a bound on hostile input, not a speed measurement)."""
    def expire(signum, frame):
        raise TookTooLong(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def refused(run_cli, folder: Path, *args, seconds: int = 60) -> str:
    """Run the CLI on hostile input: exit 2, one message line, no traceback, nothing new in `folder`."""
    before = sorted(p.name for p in folder.iterdir())
    with time_bound(seconds):
        status, out, err = run_cli(*args)
    assert status == 2, (out, err)
    assert "Traceback" not in err and err.startswith("fixturegen: ") and err.count("\n") == 1, err
    assert sorted(p.name for p in folder.iterdir()) == before, "something was written"
    return err


def write(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


# --- YAML files -----------------------------------------------------------------------------

@pytest.mark.parametrize("character, name", [("\x00", "NUL"), ("\x1b", "ESC"), ("\x7f", "DEL"), ("\ufffe", "U+FFFE")])
def test_control_character_in_yaml(run_cli, tmp_path, character, name):
    text = FLAT.replace("name: flat", f"name: fl{character}at")
    line = next(i for i, row in enumerate(text.splitlines(), 1) if character in row)
    path = write(tmp_path, "f.yaml", text)
    err = refused(run_cli, tmp_path, "verify", path)
    assert f"f.yaml:{line}:9: character U+{ord(character):04X}" in err, err
    assert "is not allowed in YAML" in err and "printable characters only" in err


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="no /proc")
def test_proc_self_environ_given_as_a_file(run_cli, tmp_path):
    err = refused(run_cli, tmp_path, "verify", "/proc/self/environ")
    assert err.startswith("fixturegen: /proc/self/environ:"), err
    assert "is not allowed in YAML" in err or "not a YAML mapping" in err, err  # NUL separators, or an empty one


def test_dev_zero_is_refused_before_it_is_read(run_cli, tmp_path):
    err = refused(run_cli, tmp_path, "verify", "/dev/zero", seconds=10)
    assert err.startswith("fixturegen: /dev/zero: this is not a regular file (a device, FIFO or socket)"), err


def test_station_whose_fixture_is_dev_zero(run_cli, tmp_path):
    station = (STATIONS / "flat.yaml").read_text().replace("../fixtures/flat.yaml", "/dev/zero")
    station = station.replace("../turntables/", f"{STATIONS.parent}/turntables/")
    err = refused(run_cli, tmp_path, "verify", write(tmp_path, "s.yaml", station), seconds=10)
    assert "s.yaml:6:10: fixture: /dev/zero is not a regular file" in err, err


def test_fifo_is_refused_without_blocking(run_cli, tmp_path):
    os.mkfifo(tmp_path / "pipe.yaml")
    err = refused(run_cli, tmp_path, "verify", tmp_path / "pipe.yaml", seconds=10)
    assert "pipe.yaml: this is not a regular file" in err


def test_file_larger_than_the_limit(run_cli, tmp_path):
    from fixturegen.model.bounded_yaml import MAX_YAML_BYTES

    comments = "# " + "x" * 97 + "\n"
    path = write(tmp_path, "f.yaml", FLAT + comments * (MAX_YAML_BYTES // len(comments) + 1))
    err = refused(run_cli, tmp_path, "verify", path)
    assert "f.yaml: this is larger than 1,000,000 bytes" in err and "of at most 1,000,000 bytes" in err


def test_invalid_utf8(run_cli, tmp_path):
    path = write(tmp_path, "f.yaml", FLAT.encode().replace(b"name: flat", b"name: fl\xe9t"))
    assert "f.yaml:3:9: byte 0xe9 is not UTF-8" in refused(run_cli, tmp_path, "verify", path)


@pytest.mark.parametrize("nesting", ["[" * 100_000 + "]" * 100_000, "{a: " * 10_000 + "1" + "}" * 10_000,
                                     "\n  " + "- " * 10_000 + "x"])
def test_deep_yaml_nesting(run_cli, tmp_path, nesting):
    path = write(tmp_path, "f.yaml", FLAT + "extra: " + nesting + "\n")
    err = refused(run_cli, tmp_path, "verify", path)
    assert "mappings and lists nested more than 32 deep; flatten the structure" in err


def test_billion_laughs_alias_bomb(run_cli, tmp_path):
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    text = FLAT.replace("deviations:", "\n".join(lines) + "\ndeviations: *a9\nunused:")
    err = refused(run_cli, tmp_path, "verify", write(tmp_path, "f.yaml", text), seconds=20)
    assert "more than 20,000 YAML nodes with aliases expanded" in err


def test_aliases_within_the_limit_still_load(tmp_path):
    from fixturegen.model.documents import load

    text = FLAT.replace("    range: [-3 deg, 3 deg]", "    range: &span [-3 deg, 3 deg]")
    assert load(write(tmp_path, "f.yaml", text)).deviations[0].name == "alpha"


def _fixture_with(rotations: int, deviations: int) -> str:
    chain = "".join(f"  - {'xyz'[i % 3]}: d{i % deviations}\n" for i in range(rotations))
    items = "".join(f"  - {{name: d{i}, value: 0.1 deg, sigma: 1 arcsec, sign_convention: x}}\n"
                    for i in range(deviations))
    return f"kind: fixture\nname: long\nchain:\n  - z: index\n{chain}deviations:\n{items}"


@pytest.mark.parametrize("rotations, deviations, message", [
    (5000, 3, "chain: 5001 rotations, more than the limit of 100"),
    (100, 201, "deviations: 201 deviations, more than the limit of 200"),
    (250, 20_000, "this is larger than 1,000,000 bytes"),
    (250, 5_000, "more than 20,000 YAML nodes"),
])
def test_chain_length_and_number_of_deviations(run_cli, tmp_path, rotations, deviations, message):
    err = refused(run_cli, tmp_path, "verify", write(tmp_path, "f.yaml", _fixture_with(rotations, deviations)))
    assert message in err, err


def test_deviation_no_rotation_uses(run_cli, tmp_path):
    path = write(tmp_path, "f.yaml", FLAT.replace("index + alpha ", "index "))
    err = refused(run_cli, tmp_path, "verify", path)
    assert "f.yaml:13:5: deviations[0]: deviation 'alpha' is used by no rotation" in err
    assert "(e.g. 'z: index + alpha') or remove it" in err


def test_mistyped_key_is_named_with_the_key_meant(run_cli, tmp_path):
    """A mistyped optional key is an unknown key with the key meant; a mistyped required key is the missing key
    with the key it was mistyped as (tests/test_mistyped_keys.py)."""
    path = write(tmp_path, "f.yaml", FLAT.replace("    description: >\n      Azimuth", "    descripton: >\n      Azimuth"))
    err = refused(run_cli, tmp_path, "verify", path)
    assert "f.yaml:20:5: deviations[0].descripton: unknown key 'descripton'; did you mean 'description'?" in err
    path = write(tmp_path, "f.yaml", FLAT.replace("    value: 2 deg", "    valeu: 2 deg"))
    err = refused(run_cli, tmp_path, "verify", path)
    assert "f.yaml:13:5: deviations[0]: missing key 'value' -- did you mean the key 'valeu' at line 14?" in err


def test_metrics_of_a_correction_that_depends_on_index(run_cli, tmp_path):
    text = textwrap.dedent("""\
        kind: fixture
        name: tilted_base
        chain:
          - x: e
          - z: index
        deviations:
          - {name: e, value: 0.1 deg, sigma: 1 arcsec, sign_convention: about x}
        """)
    err = refused(run_cli, tmp_path, "metrics", write(tmp_path, "f.yaml", text))
    assert "f.yaml:4:8: chain[0].x: the correction C_B_X of 'tilted_base' depends on index" in err
    assert "fixturegen eval FILE --set index=30deg" in err


# --- the last-resort handler ----------------------------------------------------------------

def test_unexpected_exception_is_one_line_with_exit_3(run_cli, tmp_path, monkeypatch):
    import fixturegen.derivation.derive

    def broken(document):
        raise RuntimeError("something nobody expected")

    monkeypatch.setattr(fixturegen.derivation.derive, "derive", broken)
    path = write(tmp_path, "f.yaml", FLAT)
    status, out, err = run_cli("verify", path)
    assert status == 3 and "Traceback" not in err and err.count("\n") == 1, err
    assert err == (f"fixturegen: internal error while processing {path}: RuntimeError: something nobody expected; "
                   "this is a bug: please report it with the input files; run with --debug for the traceback\n")
    with pytest.raises(RuntimeError, match="something nobody expected"):
        run_cli("--debug", "verify", path)


# --- recordings -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A simulated recording of the standard flat plan (22 tests) as its column arrays."""
    from fixturegen.model.plan import load_plan
    from fixturegen.calibration.simulate import load_truth, run

    out = tmp_path_factory.mktemp("sim")
    run(load_plan(STANDARD_FLAT), load_truth(TRUTHS / "industrial.yaml"), 0, out)
    with np.load(out / "recording.npz") as archive:
        return {name: archive[name] for name in archive.files}


def calibrate_refused(run_cli, tmp_path, columns: dict | bytes, *flags) -> str:
    path = tmp_path / "recording.npz"
    if isinstance(columns, bytes):
        path.write_bytes(columns)
    else:
        np.savez(path, **columns)
    return refused(run_cli, tmp_path, "calibrate", STANDARD_FLAT, path, "--out", tmp_path / "out", *flags)


def test_empty_npz(run_cli, tmp_path):
    assert "recording.npz: cannot read" in calibrate_refused(run_cli, tmp_path, b"")


def test_truncated_npz(run_cli, tmp_path, recording):
    np.savez(tmp_path / "whole.npz", **recording)
    half = (tmp_path / "whole.npz").read_bytes()[:100_000]
    (tmp_path / "whole.npz").unlink()
    err = calibrate_refused(run_cli, tmp_path, half)
    assert "recording.npz: cannot read" in err and "BadZipFile" in err


@pytest.mark.parametrize("dtype", [bool, complex])
def test_sensor_column_that_is_not_real(run_cli, tmp_path, recording, dtype):
    columns = {**recording, "acc_x": recording["acc_x"].astype(dtype)}
    err = calibrate_refused(run_cli, tmp_path, columns)
    assert f"recording.npz: acc_x: column of dtype {np.dtype(dtype)}, not real numbers" in err


@pytest.mark.parametrize("bad, shown", [(1e300, "1e+300"), (2 ** 64 - 1, "18446744073709551615")])
def test_test_id_out_of_range(run_cli, tmp_path, recording, bad, shown):
    ids = recording["test_id"].astype(np.uint64 if isinstance(bad, int) else float)
    ids[-5:] = bad
    err = calibrate_refused(run_cli, tmp_path, {**recording, "test_id": ids})
    assert f"test_id[{len(ids) - 5}]: test id {shown} is out of range" in err, err
    assert "at most 9,007,199,254,740,992 in magnitude" in err


def test_csv_test_id_too_large_for_a_whole_number(run_cli, tmp_path):
    rows = [f"{k * 0.01!r},{tid},0,0,-9.8,0,0,0" for k, tid in enumerate([1] * 5 + ["99999999999999999999999"] * 5)]
    path = write(tmp_path, "r.csv", "time_s,test_id,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n" + "\n".join(rows) + "\n")
    err = refused(run_cli, tmp_path, "calibrate", STANDARD_FLAT, path, "--out", tmp_path / "out")
    assert "r.csv:7:6: test_id: test id 1e+23 is out of range" in err, err  # line 7: "0.05,9999..."


def test_test_with_one_sample(run_cli, tmp_path, recording):
    ids = recording["test_id"]
    keep = (ids != ids[0]) | (np.arange(len(ids)) == 0)
    err = calibrate_refused(run_cli, tmp_path, {k: v[keep] for k, v in recording.items()})
    assert "recording.npz: test_id[0]: test 1 has 1 sample(s); a test needs at least 2 samples" in err


def test_recording_that_lacks_planned_tests(run_cli, tmp_path, recording):
    ids = recording["test_id"]
    columns = {k: v[(ids != 3) & (ids != 4)] for k, v in recording.items()}
    err = calibrate_refused(run_cli, tmp_path, columns)
    assert "tests 3, 4 of plan 'standard_flat' are not in the recording" in err
    assert "calibrate without them with --allow-missing-tests" in err


def test_allow_missing_tests_lists_them(run_cli, tmp_path, recording):
    ids = recording["test_id"]
    np.savez(tmp_path / "r.npz", **{k: v[ids != 22] for k, v in recording.items()})
    status, out, err = run_cli("calibrate", STANDARD_FLAT, tmp_path / "r.npz", "--out", tmp_path / "out",
                               "--allow-missing-tests")
    assert status == 0, err
    assert "test 22 of plan 'standard_flat' is not in the recording; calibrating without it" in err
    assert ("**Note:** test 22 of the plan is not in the recording; calibrated without it (--allow-missing-tests)"
            in (tmp_path / "out" / "report.md").read_text().splitlines())
    assert {r["test_id"] for r in json.loads((tmp_path / "out" / "calibration.json").read_text())["residuals"]} \
        == set(range(1, 22))


def test_static_test_shorter_than_planned(run_cli, tmp_path, recording):
    from fixturegen.model.plan import load_plan

    plan = load_plan(STANDARD_FLAT)
    test = plan.test(2)
    assert test.type == "static" and test.duration_s == 60.0  # the case of the issue: 60 s planned
    seven_seconds = int(7 * plan.sample_rate_hz)
    ids = recording["test_id"]
    rows = np.flatnonzero(ids == 2)
    keep = np.ones(len(ids), bool)
    keep[rows[seven_seconds:]] = False
    err = calibrate_refused(run_cli, tmp_path, {k: v[keep] for k, v in recording.items()})
    assert f"test_id[{rows[0]}]: static test 2 lasts 7 s ({seven_seconds} samples), the plan's 60 s" in err, err


def test_static_test_within_one_percent_is_accepted(tmp_path, recording):
    from fixturegen.model.plan import load_plan
    from fixturegen.calibration.recording import read_recording

    ids = recording["test_id"]
    rows = np.flatnonzero(ids == 2)
    keep = np.ones(len(ids), bool)
    keep[rows[-len(rows) // 200:]] = False  # 0.5 % short
    np.savez(tmp_path / "r.npz", **{k: v[keep] for k, v in recording.items()})
    assert read_recording(tmp_path / "r.npz", load_plan(STANDARD_FLAT)).test_ids == list(range(1, 23))


# --- outputs as one set ---------------------------------------------------------------------

@pytest.mark.parametrize("command", ["generate", "calibrate", "simulate"])
def test_out_naming_an_existing_file(run_cli, tmp_path, recording, command):
    np.savez(tmp_path / "r.npz", **recording)
    taken = write(tmp_path, "taken", "a file the user wants to keep\n")
    args = {"generate": ["generate", "--fixtures", FIXTURES],
            "calibrate": ["calibrate", STANDARD_FLAT, tmp_path / "r.npz"],
            "simulate": ["simulate", STANDARD_FLAT, "--truth", TRUTHS / "industrial.yaml"]}[command]
    err = refused(run_cli, tmp_path, *args, "--out", taken, seconds=300)
    assert err == f"fixturegen: --out: {taken} is a file, not a folder; give a folder for --out (it is created if " \
                  "missing)\n"
    assert taken.read_text() == "a file the user wants to keep\n"


def test_calibrate_refuses_a_folder_of_other_files(run_cli, tmp_path, recording):
    np.savez(tmp_path / "r.npz", **recording)
    (tmp_path / "mine").mkdir()
    write(tmp_path / "mine", "notes.txt", "keep me\n")
    err = refused(run_cli, tmp_path, "calibrate", STANDARD_FLAT, tmp_path / "r.npz", "--out", tmp_path / "mine")
    assert "mine holds files this command did not write: notes.txt" in err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me\n"


def test_calibrate_replaces_its_outputs_as_a_set(run_cli, tmp_path, recording, monkeypatch):
    from fixturegen.calibration import report, run

    np.savez(tmp_path / "r.npz", **recording)
    out = tmp_path / "out"
    assert run_cli("calibrate", STANDARD_FLAT, tmp_path / "r.npz", "--out", out)[0] == 0
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(first) == ["calibration.json", "report.md", "residuals_accelerometer.svg", "residuals_gyroscope.svg"]
    assert set(first) <= set(run.OUTPUT_FILES)

    def killed(*args, **kwargs):  # the second run dies after calibration.json, while plotting
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "plot_residuals", killed)
    with pytest.raises(KeyboardInterrupt):
        run_cli("calibrate", STANDARD_FLAT, tmp_path / "r.npz", "--out", out, "--no-compensation")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first  # the first run's set, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "r.npz"]  # no temporaries left


def test_failed_fill_leaves_the_folder_and_no_temporaries(tmp_path):
    from fixturegen.atomic import replace_folder

    target = tmp_path / "out"
    target.mkdir()
    write(target, "a.txt", "old\n")

    def fill(folder: Path):
        write(folder, "a.txt", "new\n")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        replace_folder(target, fill)
    assert (target / "a.txt").read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_swap_interrupted_between_the_renames_is_repaired(tmp_path):
    """A run killed after renaming the old folder away but before renaming the new one in: the next
    run puts the old folder back before it writes, and removes both temporaries."""
    from fixturegen.codegen import write_station

    (tmp_path / ".flat.old.abc123" / "flat").mkdir(parents=True)
    write(tmp_path / ".flat.old.abc123" / "flat", "old.c", "old\n")
    (tmp_path / ".flat.new.def456").mkdir()
    write(tmp_path / ".flat.new.def456", "half.c", "half\n")
    from fixturegen.atomic import remove_leftovers

    remove_leftovers(tmp_path / "flat")
    assert (tmp_path / "flat" / "old.c").read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat"]
    write_station(tmp_path, "flat", {"new.c": b"new\n"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat"]
    assert [p.name for p in (tmp_path / "flat").iterdir()] == ["new.c"]


def test_leftovers_of_killed_runs_are_removed_and_live_ones_kept(tmp_path):
    """A run killed outright (SIGKILL: no clean-up) leaves `.out.new.*`; the next run removes it. A
    folder that a live run holds (its flock) is left alone, so parallel runs do not break each other."""
    import fcntl

    from fixturegen.atomic import replace_folder

    (tmp_path / ".out.new.dead0001").mkdir()
    write(tmp_path / ".out.new.dead0001", "calibration.json", "")  # the 0-byte file of the issue
    live = tmp_path / ".out.new.live0001"
    live.mkdir()
    holder = os.open(live, os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_EX)  # as the live run's replace_folder holds it
    try:
        replace_folder(tmp_path / "out", lambda folder: write(folder, "calibration.json", "{}\n"))
        assert sorted(p.name for p in tmp_path.iterdir()) == [".out.new.live0001", "out"]
    finally:
        os.close(holder)
    replace_folder(tmp_path / "out", lambda folder: write(folder, "calibration.json", "{}\n"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _write_versions(out: str, version: int, rounds: int, enough=None) -> None:
    """One 'generate' run after another: version `version` of a 40-file station, `rounds` times, and on
    (at most 50 times as many) until `enough` is set: on a loaded machine the reader may get no turn
    inside a fixed number of rounds."""
    from fixturegen.atomic import folder_lock
    from fixturegen.codegen import write_station

    files = {f"c/file{k:02d}.c": f"version {version}\n".encode() * 100 for k in range(40)}
    for done in range(50 * rounds):
        if done >= rounds and (enough is None or enough.is_set()):
            break
        with folder_lock(out):
            write_station(Path(out), "station", files)


def test_concurrent_generate_runs_serialise(tmp_path):
    """Two writers and a reader of one --out folder at once: the reader always finds a whole set of
    one version (what `check` would see), never a missing folder or a mix; no temporaries remain."""
    from fixturegen.atomic import folder_lock

    _write_versions(str(tmp_path), 0, 1)
    context = multiprocessing.get_context("fork")
    enough = context.Event()  # the reader has seen two versions: the writers may stop after their 15 rounds
    writers = [context.Process(target=_write_versions, args=(str(tmp_path), v, 15, enough)) for v in (1, 2)]
    for writer in writers:
        writer.start()
    seen = set()
    with time_bound(120):
        while any(w.is_alive() for w in writers):
            with folder_lock(tmp_path, shared=True):
                folder = tmp_path / "station" / "c"
                assert folder.is_dir(), "the station folder is missing"
                contents = {p.read_bytes() for p in folder.iterdir()}
                assert len(list(folder.iterdir())) == 40 and len(contents) == 1, "a mixed or partial set"
                seen |= contents
            if len(seen) > 1:
                enough.set()
        for writer in writers:
            writer.join()
    assert [w.exitcode for w in writers] == [0, 0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["station"]
    assert len(seen) > 1  # the reader did look while the writers ran


# --- command-line values found by the fuzzing of issue 11 ----------------------------------------

def test_metrics_sweep_of_fewer_than_two_points(run_cli, tmp_path):
    err = refused(run_cli, tmp_path, "metrics", STATIONS / "special45.yaml", "--sweep", "alpha2=-1deg:1deg",
                  "--steps", "0")
    assert err == "fixturegen: --steps: 0 points per sweep; give at least 2, e.g. --steps 201\n"


def test_metrics_plot_naming_a_folder(run_cli, tmp_path):
    (tmp_path / "plots").mkdir()
    err = refused(run_cli, tmp_path, "metrics", STATIONS / "special45.yaml", "--sweep", "alpha2=-1deg:1deg",
                  "--plot", tmp_path / "plots")
    assert err == f"fixturegen: {tmp_path / 'plots'}: this is a folder; give the name of a file to write\n"
    assert list((tmp_path / "plots").iterdir()) == []


def test_negative_seed(run_cli, tmp_path):
    err = refused(run_cli, tmp_path, "simulate", STANDARD_FLAT, "--truth", TRUTHS / "industrial.yaml",
                  "--out", tmp_path / "sim", "--seed", "-1")
    assert err == "fixturegen: --seed: seed -1 is out of range; give a whole number from 0 to 2^128 - 1\n"


def test_binary_file_given_as_a_csv_recording(run_cli, tmp_path):
    path = write(tmp_path, "r.csv", b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)) * 4)
    err = refused(run_cli, tmp_path, "calibrate", STANDARD_FLAT, path, "--out", tmp_path / "out")
    assert err.startswith(f"fixturegen: {path}:1:1: '\\x7fELF\\x02\\x01\\x01\\x00") and "unknown column" in err
    assert err.isascii() or all(c.isprintable() for c in err.strip()), err


@pytest.mark.parametrize("tagged", ["!!set ", "!!binary ", "!!python/object/apply:os.system ['true'] ", "!foo "])
def test_an_explicit_yaml_tag_is_bad_input_where_it_stands(run_cli, tmp_path, tagged):
    """ruamel builds `!!set` on a scalar with an AttributeError (found by test_fuzz): every tag is refused."""
    text = (FIXTURES / "fixtures" / "flat.yaml").read_text().replace("name: flat", f"name: {tagged}flat", 1)
    err = refused(run_cli, tmp_path, "verify", write(tmp_path, "f.yaml", text))
    line = text.splitlines().index(f"name: {tagged}flat") + 1
    shown = tagged.split()[0]
    assert f"f.yaml:{line}:7: YAML tag '{shown}' is not used in these files" in err


def test_static_test_whose_encoders_read_another_position(run_cli, tmp_path, recording):
    # Tests swapped, or the recording of another plan: the encoders show it (industrial.yaml records them).
    from fixturegen.model.plan import load_plan

    test = load_plan(STANDARD_FLAT).test(7)
    assert test.type == "static"
    columns = dict(recording)
    rows = columns["test_id"] == 7
    columns["tilt_rad"] = columns["tilt_rad"].copy()
    columns["tilt_rad"][rows] += np.pi  # 180 deg away from the plan's position
    err = calibrate_refused(run_cli, tmp_path, columns)
    planned = np.degrees(test.tilt) % 360
    assert (f"recording.npz: test 7: the tilt encoder reads {(planned + 180) % 360:.4g} deg, the plan's static test 7 "
            f"is at {planned:.4g} deg; check that the recording belongs to this plan (test ids, positions, angle "
            "units)") in err
    columns["tilt_rad"][rows] += -np.pi + np.radians(0.2) + 2 * np.pi  # a whole turn and 0.2 deg off: the same place
    np.savez(tmp_path / "recording.npz", **columns)
    status, _, err = run_cli("calibrate", STANDARD_FLAT, tmp_path / "recording.npz", "--out", tmp_path / "out2")
    assert status == 0, err
