"""The `fixturegen` command line.

Exit status: 0 when everything holds, 1 when a property, comparison or check fails, 2 for bad
input (printed as `file:line:column: field: what is wrong; what would be valid`, no traceback),
3 for an internal error (one line naming the file being read; `--debug` shows the traceback).
Each subcommand is a function `cmd_<name>(args) -> int`, registered in `_parser`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from .. import __version__
from ..errors import FixtureError, Location, UnplacedInputError, current_input

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR = 0, 1, 2, 3
#: Whether `main` runs as the command of a process of its own (`run`), not called in a longer-lived one.
_OWN_PROCESS = False


def _workspace(args):
    """The workspace of `--workspace DIR`, else the one that holds the current folder, else None."""
    from ..workspace import find_workspace, load_workspace

    return load_workspace(args.workspace) if args.workspace else find_workspace()


def _outside_workspace(what: str) -> FixtureError:
    from ..workspace import FILENAME

    return FixtureError(Location(str(Path.cwd())), f"{what}: not inside a workspace (no {FILENAME} in this "
                        "folder or any folder above it)", "run it inside a workspace, give --workspace DIR, or "
                        "name the files; `fixturegen init DIR` makes a workspace")


@contextmanager
def _long_lived_imports():
    """Imports that make ~10^5 objects which live as long as the process (sympy's). In a process of its
    own (`run`), the collector pauses while they are made and then freezes them, so that no collection
    scans them again: ~0.04 s CPU of `verify` (docs/speed.md). Left alone in-process (`main`)."""
    import gc

    if not _OWN_PROCESS or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


def cmd_verify(args) -> int:
    with _long_lived_imports():
        from ..derivation.derive import derive
        from ..model.documents import load
        from ..derivation.verify import verify

    paths, every = args.paths, not args.paths
    if every:  # the whole workspace; a broken file is reported and the others are still verified
        workspace = _workspace(args)
        if workspace is None:
            raise _outside_workspace("verify with no files verifies every file of a workspace")
        paths = workspace.documents("turntable", "fixture", "station")
        if not paths:
            raise FixtureError(Location(str(workspace.fixtures)), "no turntable, fixture or station files below "
                               "this folder (YAML files with `kind: turntable`, `fixture` or `station`)",
                               "add one, or name the files to verify")
    failed = bad = False
    for path in paths:
        try:
            report = verify(derive(load(path)), points=args.points)
        except FixtureError as error:
            if not every:
                raise
            print(f"fixturegen: {error.format()}", file=sys.stderr)
            bad = True
            continue
        print(report.text())
        failed |= not report.holds
    return EXIT_BAD_INPUT if bad else EXIT_FAIL if failed else EXIT_OK


def cmd_eval(args) -> int:
    from ..derivation.evaluate import evaluate_file

    out = evaluate_file(args.path, args.set or [])
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from ..derivation.compare import compare
    from ..derivation.derive import derive
    from ..model.documents import load

    result = compare(derive(load(args.path)), args.matrix)
    print(result.text())
    return EXIT_OK if result.equal else EXIT_FAIL


def cmd_metrics(args) -> int:
    from ..derivation.derive import derive
    from ..derivation.metrics_report import metrics_command
    from ..model.documents import load

    document = load(args.path)
    return metrics_command(document, derive(document), args)


def cmd_simulate(args) -> int:
    import time

    from ..model.plan import load_plan
    from ..calibration.simulate import load_truth, run

    started = time.perf_counter()
    paths = run(load_plan(args.plan), load_truth(args.truth), args.seed, args.out, csv=args.csv)
    print(f"simulated in {time.perf_counter() - started:.2f} s: " + ", ".join(map(str, paths)))
    return EXIT_OK


def cmd_calibrate(args) -> int:
    """Calibrate from a plan and a recording (fixturegen.calibration.run.calibrate_plan)."""
    from ..calibration.compiled import load_plan_for_calibration
    from ..calibration.estimator import CalibrationModel
    from ..calibration.run import calibrate_plan, write_outputs
    from ..model.plan import load_plan
    from ..calibration.recording import missing_tests_note, read_recording
    from ..calibration.report import summary_text

    if args.device_id is not None and not args.device_id.strip():
        raise FixtureError(Location("--device-id"), "the device id is empty",
                           "give the INS's serial number (e.g. --device-id SN-0042), or leave the option out")
    # The joint estimate needs the derivation (CasADi references); everything else runs from the compiled plan.
    plan = load_plan(args.plan) if args.estimate_deviations else load_plan_for_calibration(args.plan)
    recording = read_recording(args.recording, plan=plan, allow_missing_tests=args.allow_missing_tests)
    if recording.missing_tests:
        them = "them" if len(recording.missing_tests) > 1 else "it"
        print(f"fixturegen: {args.recording}: {missing_tests_note(recording.missing_tests, plan.name)}; "
              f"calibrating without {them} (--allow-missing-tests)", file=sys.stderr)
    for exclusion in recording.exclusions:
        print(f"fixturegen: {args.recording}: on reading, {exclusion}", file=sys.stderr)
    model = CalibrationModel.from_options(plan.model_options, {
        "accelerometer_K": args.accelerometer_K, "accelerometer_K2": args.K2 or None, "gyroscope_K": args.gyroscope_K,
        "gyroscope_G": "full" if args.G else args.G_form})
    run = calibrate_plan(plan, recording, model, compensation=not args.no_compensation,
                         estimate_deviations=args.estimate_deviations,
                         deviation_priors=not args.no_deviation_priors, progress=args.progress, force=args.force,
                         weighting=args.weights)
    calibration, report = write_outputs(run, args.out, args.device_id, plots=args.plots)
    for name, why in (run.joint.held if run.joint is not None else {}).items():
        print(f"fixturegen: --estimate-deviations: {name} is held at the station's value, not estimated: {why}",
              file=sys.stderr)
    print(summary_text(run.result))
    plots = "" if args.plots == "none" else f" with its residual plots ({args.plots})"
    print(f"wrote {calibration} and {report}{plots}")
    return EXIT_OK


def _station_paths(args) -> tuple[list[Path], Path, Path | None]:
    """(station files, output folder, folder of plans) of `generate` and `check`, from the command line
    and the workspace: with no stations named, every station of the workspace's fixtures folder."""
    from ..codegen import resolve_stations
    from ..workspace import relative

    workspace = _workspace(args)
    out = args.out or (workspace.generated if workspace else None)
    fixtures = args.fixtures or (workspace.fixtures if workspace else None)
    if not args.stations and fixtures is None:
        raise _outside_workspace(f"{args.command} with no stations works on every station of a workspace")
    if out is None:
        raise FixtureError(Location("--out"), "no output folder: not inside a workspace",
                           "give --out DIR, or run inside a workspace (fixturegen.toml names its generated folder)")
    stations = resolve_stations(args.stations, fixtures)
    if not stations:
        raise FixtureError(Location(str(fixtures)), "no station files below this folder (YAML files with "
                           "`kind: station`)", "add a station file, or name one; `fixturegen init` writes examples")
    return stations, relative(Path(out)), None if fixtures is None else relative(Path(fixtures))


def _report_skipped(skipped: list) -> None:
    for error in skipped:
        print(f"fixturegen: plan not loaded, its calibrator is left out: {error.format()}", file=sys.stderr)


def cmd_import(args) -> int:
    from ..calibration.importer import import_log

    print(import_log(args.log, args.columns, args.out).text())
    return EXIT_OK


def cmd_generate(args) -> int:
    from ..codegen import generate
    from ..codegen.calibrator import find_plans, unsupported
    from ..model.plan import load_plan

    stations, out, fixtures = _station_paths(args)
    skipped = [] if args.stations else None  # named stations: a broken plan of another is passed over
    for name, count in generate(stations, out, fixtures, skipped):
        print(f"{out / name}: {count} files")
    _report_skipped(skipped or [])
    for path in find_plans(fixtures) if fixtures is not None and not skipped else []:
        reason = unsupported(load_plan(path))
        if reason:
            print(f"{path}: no calibrator generated: {reason}")
    return EXIT_OK


def cmd_check(args) -> int:
    from ..codegen import check, orphan_folders
    from ..model.documents import load_station

    stations, out, fixtures = _station_paths(args)
    skipped = [] if args.stations else None
    ok, lines = check(stations, out, points=args.points, plans_root=fixtures, skipped=skipped)
    print("\n".join(lines))
    _report_skipped(skipped or [])
    if not args.stations:  # every station: a folder of none is stale too
        for orphan in orphan_folders(out, [load_station(p).name for p in stations]):
            print(f"{out / orphan}: STALE, no station generates it any more (remove it)")
            ok = False
    return EXIT_OK if ok else EXIT_FAIL


def cmd_init(args) -> int:
    from ..workspace import GUIDE_BESIDE_README, init_workspace

    written = init_workspace(args.dir, args.example)
    here = Path(args.dir).resolve() == Path.cwd().resolve()
    guide = next(p.name for p in written if p.name in ("README.md", GUIDE_BESIDE_README))
    print(f"wrote a fixturegen workspace to {args.dir} ({len(written)} files); next: "
          f"{'' if here else f'cd {args.dir}, '}read {guide}, edit fixtures/, then `fixturegen verify`")
    return EXIT_OK


def cmd_apply(args) -> int:
    from ..calibration.apply import apply_file

    applied = apply_file(args.calibration, args.recording, args.out)
    excluded = sum(len(e.rows) for e in applied.exclusions)
    print(f"wrote {args.out}: {applied.n} calibrated samples"
          + (f" ({excluded} rows with non-finite values left out, as on reading)" if excluded else ""))
    return EXIT_OK


def cmd_paper(args) -> int:
    import time

    from ..paper.run import run

    started = time.perf_counter()
    paths = run(args.out, quick=args.quick, seed=args.seed, progress=args.progress)
    print(f"paper evaluation in {time.perf_counter() - started:.1f} s: " + ", ".join(str(p) for p in paths))
    return EXIT_OK


def _one_blas_thread() -> None:
    """Single-threaded BLAS unless the user says otherwise, set before any command imports numpy. The
    arrays here are long and thin ((n, 3) @ (3, 3), Gram products of a few columns), where OpenBLAS threads
    cost several times the CPU they save (6x on a 2-core machine; `paper` 16 -> 8 s CPU, docs/speed.md)."""
    import os

    for name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def _parser() -> argparse.ArgumentParser:
    from ..workspace import EXAMPLE_CHOICES  # light: no heavy library (tests/test_startup.py)

    parser = argparse.ArgumentParser(prog="fixturegen", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fixturegen {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an internal error (exit 3)")
    parser.add_argument("--workspace", type=Path, metavar="DIR",
                        help="the workspace's root folder (default: found from the current folder upwards)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("init", help="write a new workspace: fixturegen.toml, example fixtures, README, CI example")
    p.add_argument("dir", type=Path, metavar="DIR",
                   help="a new folder, or an existing one (e.g. your repository, .) without these files")
    p.add_argument("--example", choices=EXAMPLE_CHOICES, default="all",
                   help="which shipped example station(s) to start from (default all)")
    p.set_defaults(func=cmd_init)

    p = sub.add_parser("verify", help="derive and verify turntable, fixture or station files")
    p.add_argument("paths", nargs="*", type=Path, metavar="PATH",
                   help="turntable, fixture or station file (default: every one of the workspace)")
    p.add_argument("--points", type=int, default=100, help="random points of the numeric checks (default 100)")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("eval", help="evaluate the derived matrices and reference values at given inputs")
    p.add_argument("path", type=Path)
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="e.g. --set index=30deg")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("compare", help="check a matrix typed in by hand against the derived one")
    p.add_argument("path", type=Path, help="fixture or station file")
    p.add_argument("--matrix", type=Path, required=True, help="YAML with 'matrix:' and 'rows:'")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("metrics", help="trace, infinity-norm and rotation angle of the correction; sweeps")
    p.add_argument("path", type=Path, help="fixture or station file")
    p.add_argument("--sweep", action="append", metavar="NAME=FROM:TO",
                   help="sweep a deviation, e.g. --sweep alpha2=-1deg:1deg (repeatable)")
    p.add_argument("--steps", type=int, default=201, help="points per sweep (default 201)")
    p.add_argument("--plot", type=Path, help="write the curves (the paper's Fig. 6) to this PNG")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_metrics)

    p = sub.add_parser("simulate", help="simulate an INS recording of a test plan from a truth file")
    p.add_argument("plan", type=Path)
    p.add_argument("--truth", type=Path, required=True, help="truth.yaml: the true error model and deviations")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0); the same seed, the same files")
    p.add_argument("--csv", action="store_true", help="also write recording.csv")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("calibrate", help="estimate the INS error model from a plan and its recording")
    p.add_argument("plan", type=Path)
    p.add_argument("recording", type=Path)
    p.add_argument("--out", type=Path, required=True,
                   help="output directory (calibration.json, report.md, its residual plots)")
    p.add_argument("--no-compensation", action="store_true", help="references without the fixture's deviations")
    p.add_argument("--estimate-deviations", action="store_true",
                   help="also estimate deviations and table azimuth (nonlinear, CasADi)")
    p.add_argument("--no-deviation-priors", action="store_true",
                   help="with --estimate-deviations: deviations from the data alone, without the station file's "
                        "measurements as priors (the azimuth keeps its prior); needs them observable")
    k_forms = ["none", "scale", "lower", "symmetric", "full"]  # estimator.K_FORMS (not imported: start-up time)
    p.add_argument("--accelerometer-K", choices=k_forms,
                   help="none (bias only), scale (scale factors), lower (6-term lower-triangular: body frame tied "
                        "to the triad), symmetric (K = K^T), full (9 terms; the default unless the plan's model: says)")
    p.add_argument("--gyroscope-K", choices=k_forms, help="as --accelerometer-K")
    p.add_argument("--K2", action="store_true", help="estimate the accelerometer quadratic term")
    p.add_argument("--G", action="store_true", help="estimate the full gyro g-sensitivity (= --G-form full)")
    p.add_argument("--G-form", choices=["none", "diagonal", "full"], help="gyro g-sensitivity terms to estimate")
    p.add_argument("--weights", choices=["tests", "pooled"], default="tests",
                   help="tests: each test weighted by its own noise level (default); pooled: one level per sensor axis")
    p.add_argument("--force", action="store_true",
                   help="calibrate even when the plan does not determine a coefficient (sigma above its expected size)")
    p.add_argument("--allow-missing-tests", action="store_true",
                   help="calibrate from a recording that lacks some of the plan's tests (they are listed)")
    p.add_argument("--progress", action="store_true", default=None,
                   help="progress bar over the tests (default: on a terminal, for long recordings)")
    p.add_argument("--device-id", metavar="ID", help="serial number of the INS, written into calibration.json")
    p.add_argument("--plots", choices=["svg", "png", "none"], default="svg",  # report.PLOT_KINDS (start-up time)
                   help="residual plots of report.md: svg (default), png (matplotlib, slower) or none")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("apply", help="calibrated outputs of a recording, by the inverse of the error model")
    p.add_argument("calibration", type=Path, metavar="CALIBRATION.json")
    p.add_argument("recording", type=Path, metavar="RECORDING", help=".csv or .npz")
    p.add_argument("--out", type=Path, required=True, help="output recording, .csv or .npz (same columns)")
    p.set_defaults(func=cmd_apply)

    p = sub.add_parser("import", help="convert a foreign INS log (CSV) into a recording NPZ by a column map")
    p.add_argument("log", type=Path, metavar="LOG", help="the log: delimited text with a header line")
    p.add_argument("--columns", type=Path, required=True, metavar="MAP",
                   help="YAML column map: columns and units, time base, test sections (docs/calibration-data.md)")
    p.add_argument("--out", type=Path, required=True, help="the recording to write (.npz, SI)")
    p.set_defaults(func=cmd_import)

    p = sub.add_parser("paper", help="regenerate the paper's evaluation: report.md and figures")
    p.add_argument("--out", type=Path, required=True, help="output directory (replaced atomically)")
    p.add_argument("--quick", action="store_true", help="reduced sizes (CI); the full run is the default")
    p.add_argument("--seed", type=int, default=1, help="base seed of every simulation (default 1)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar over the long steps (default: on a terminal)")
    p.set_defaults(func=cmd_paper)

    for name, text in (("generate", "generate C, numpy and CasADi code of stations into --out"),
                       ("check", "re-derive, re-verify and regenerate in memory; compare with --out")):
        p = sub.add_parser(name, help=text)
        p.add_argument("stations", nargs="*", metavar="STATION",
                       help="station files or names (default: every station of the workspace)")
        p.add_argument("--out", type=Path, help="output folder (default: the workspace's generated folder)")
        p.add_argument("--fixtures", type=Path,
                       help="where to find stations and plans (default: the workspace's fixtures folder)")
        if name == "check":
            p.add_argument("--points", type=int, default=100, help="random points of the numeric checks")
        p.set_defaults(func=cmd_generate if name == "generate" else cmd_check)
    return parser


def main(argv: list[str] | None = None) -> int:
    _one_blas_thread()
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except FixtureError as error:
        print(f"fixturegen: {error.format()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `fixturegen ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAIL
    except UnplacedInputError as error:
        print(f"fixturegen: {current_input() or args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:  # the system refused (disk full, read-only file system, permissions): not a bug
        where = f"{error.filename}: " if error.filename else ""
        print(f"fixturegen: {where}{error.strerror or error}; check the free space and permissions of the folders "
              "it reads and writes", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as error:  # noqa: BLE001  (last resort: one line, not a traceback)
        if args.debug:
            raise
        from ..errors import internal_error_line

        print(internal_error_line(error, args), file=sys.stderr)
        return EXIT_INTERNAL_ERROR


def run() -> None:
    """`fixturegen` as a process of its own (the console script, `python -m fixturegen.cli`): `main()`, then
    exit with the objects still alive frozen (gc.freeze), so that the interpreter's last collections skip
    them. After importing sympy they are ~10^5, and those scans cost ~0.08 s CPU of a 0.5 s `verify`
    (docs/speed.md; a larger threshold for young collections saved only ~0.01 s more, so the collector
    keeps its settings while a command runs, but for `_long_lived_imports`). Every file a command writes
    is closed by then. Not in `main()`, which callers may run many times in one long-lived process."""
    import gc

    global _OWN_PROCESS
    _OWN_PROCESS = True
    status = main()
    gc.freeze()
    sys.exit(status)


if __name__ == "__main__":
    run()
