"""The `fixturegen` command line.

Exit status: 0 when everything holds, 1 when a property, comparison or check fails, 2 for bad
input (printed as `file:line:column: field: what is wrong; what would be valid`, no traceback).
Each subcommand is a function `cmd_<name>(args) -> int`, registered in `_parser`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import sympy as sp

from . import __version__
from .errors import FixtureError, Location
from .symbols import G

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


def _parse_sets(items: list[str] | None, symbols: dict[str, sp.Symbol]) -> dict[sp.Symbol, sp.Expr]:
    """`--set NAME=VALUE` pairs, VALUE an angle with a unit (`index=30deg`, `alpha2=-0.268deg`)."""
    from .expr import parse_angle

    values = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        where = Location("--set", 0, 0, name)
        if not sep:
            raise FixtureError(where, f"{item!r} is not NAME=VALUE", "e.g. --set index=30deg")
        if name not in symbols:
            raise FixtureError(where, f"unknown name {name!r}", f"valid here: {', '.join(symbols)}")
        values[symbols[name]] = parse_angle(text, {}, where)
    return values


def _floats(matrix: sp.Matrix) -> list:
    return np.array(matrix.evalf(20), dtype=float).tolist()


def cmd_verify(args) -> int:
    from .derive import derive
    from .model import load
    from .verify import verify

    failed = False
    for path in args.paths:
        report = verify(derive(load(path)), points=args.points)
        print(report.text())
        failed |= not report.holds
    return EXIT_FAIL if failed else EXIT_OK


def cmd_eval(args) -> int:
    from .derive import derive
    from .metrics import matrix_metrics
    from .model import load

    document = load(args.path)
    derivation = derive(document)
    station = document if document.kind == "station" else None
    fixture = station.fixture if station else document
    if station:
        symbols = station.symbols()
        values = derivation.nominal_values()
        required = ["tilt", "index"]
    else:
        symbols = fixture.symbols()
        values = fixture.measured()
        required = ["index"]
    values.update(_parse_sets(args.set, symbols))
    missing = [name for name in required if symbols[name] not in values]
    if missing:
        raise FixtureError(Location("--set"), f"test variable(s) {', '.join(missing)} not set",
                           "give them with units, e.g. " + " ".join(f"--set {m}=0deg" for m in missing))
    fd = derivation.fixture if station else derivation
    out = {"file": str(args.path), "inputs_rad": {s.name: float(v) for s, v in values.items()
                                                  if isinstance(s, sp.Symbol)}}
    for name in ("C_T_B", "C_T_X", "C_B_X"):
        out[name] = _floats(getattr(fd, name).subs(values))
    out["metrics"] = matrix_metrics(out["C_B_X"])
    if station:
        out["C_N_X"] = _floats(derivation.C_N_X.subs(values))
        out["f_B"] = [float(v) for v in derivation.f_B.subs(values).evalf(20)]
        out["w_B"] = [float(v) for v in derivation.w_B.subs(values).evalf(20)]
        out["g"] = float(values[G])
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from .compare import compare
    from .derive import derive
    from .model import load

    result = compare(derive(load(args.path)), args.matrix)
    print(result.text())
    return EXIT_OK if result.equal else EXIT_FAIL


def cmd_metrics(args) -> int:
    from .derive import derive
    from .metrics_report import metrics_command
    from .model import load

    document = load(args.path)
    return metrics_command(document, derive(document), args)


def cmd_simulate(args) -> int:
    import time

    from .plan import load_plan
    from .simulate import load_truth, run

    started = time.perf_counter()
    paths = run(load_plan(args.plan), load_truth(args.truth), args.seed, args.out, csv=args.csv)
    print(f"simulated in {time.perf_counter() - started:.2f} s: " + ", ".join(map(str, paths)))
    return EXIT_OK


def cmd_calibrate(args) -> int:
    """Calibrate from a plan and a recording: references with the fixture's measured deviations
    (compensated) or with none (`--no-compensation`); the other variant is run too, for the
    paper's Table 1 comparison in the report."""
    from .calibrate import CalibrationModel, calibrate
    from .identifiability import PlanFunctions, analyse, bins_from_segments
    from .plan import load_plan
    from .recording import read_recording
    from .report import file_hash, summary_text, write_calibration_json, write_report
    from .segments import reference_models
    from .segments import segments as cut_segments

    plan = load_plan(args.plan)
    recording = read_recording(args.recording, plan=plan)
    station = plan.station
    model = CalibrationModel(args.accelerometer_K, args.K2, args.gyroscope_K, args.G)
    compensation = not args.no_compensation
    runs = {}
    for compensated in (compensation, not compensation):  # the other variant only for the Table 1 comparison
        reference = reference_models(plan, "measured" if compensated else "zero")
        tests = cut_segments(plan, recording, reference)
        runs[compensated] = (tests, calibrate(tests, model, progress=args.progress))
    tests, result = runs[compensation]
    hashes = {"station": station.source_hash(), "plan": file_hash(args.plan), "recording": file_hash(args.recording)}
    identifiability = joint = None
    if all(t.tilt is not None and t.index is not None for t in tests):
        functions = PlanFunctions.from_plan(plan)  # every mounting the plan's tests use, one parameter vector
        identifiability = analyse(functions, bins_from_segments(tests), model, _noise_of(result),
                                  functions.parameters(compensated=compensation))
        if args.estimate_deviations:
            joint = _joint_estimate(args, tests, functions, identifiability, model, result)
    elif args.estimate_deviations:
        raise FixtureError(Location(args.recording), "--estimate-deviations needs the table angles per sample",
                           "segments with `tilt` and `index` arrays")
    args.out.mkdir(parents=True, exist_ok=True)
    write_calibration_json(args.out / "calibration.json", result, hashes, compensation, joint)
    report = write_report(args.out, result, hashes, compensation, comparison=runs[not compensation][1],
                          identifiability=identifiability, joint=joint, title=f"Calibration: {station.name}")
    print(summary_text(result))
    print(f"wrote {args.out / 'calibration.json'} and {report}")
    return EXIT_OK


def _joint_estimate(args, tests, functions, identifiability, model, result):
    """--estimate-deviations: deviations and azimuth with the sensor coefficients, by Gauss-Newton.
    With --no-deviation-priors the deviations come from the data alone, which needs them observable."""
    from .identifiability import estimate_jointly

    priors = True
    if args.no_deviation_priors:
        hidden = [f.name for f in identifiability.findings[:-1] if not np.isfinite(f.joint_sigma)]
        if hidden:
            raise FixtureError(Location(args.plan), f"--no-deviation-priors: {', '.join(hidden)} cannot be "
                               "estimated from this plan and model (see the identifiability report)",
                               "keep the station's measurements as priors, or use a plan with mountings "
                               "or a lower-triangular K that observes them")
        priors = [functions.parameter_names[-1]]  # the azimuth keeps its measurement
    return estimate_jointly(tests, functions, model, _noise_of(result), start=result, use_priors=priors)


def _noise_of(result):
    from .calibrate import NoiseDensities

    return NoiseDensities(result.solutions["accelerometer"].noise_density, result.solutions["gyroscope"].noise_density)


def cmd_generate(args) -> int:
    from .codegen import generate, resolve_stations
    from .codegen.calibrator import find_plans, unsupported
    from .plan import load_plan

    for name, count in generate(resolve_stations(args.stations, args.fixtures), args.out, args.fixtures):
        print(f"{args.out / name}: {count} files")
    for path in find_plans(args.fixtures):
        reason = unsupported(load_plan(path))
        if reason:
            print(f"{path}: no calibrator generated: {reason}")
    return EXIT_OK


def cmd_check(args) -> int:
    from .codegen import check, orphan_folders, resolve_stations
    from .model import load_station

    paths = resolve_stations(args.stations, args.fixtures)
    ok, lines = check(paths, args.out, points=args.points, plans_root=args.fixtures)
    print("\n".join(lines))
    if not args.stations:  # every station: a folder of none is stale too
        for orphan in orphan_folders(args.out, [load_station(p).name for p in paths]):
            print(f"{args.out / orphan}: STALE, no station generates it any more (remove it)")
            ok = False
    return EXIT_OK if ok else EXIT_FAIL


def cmd_paper(args) -> int:
    import time

    from .paper import run

    started = time.perf_counter()
    paths = run(args.out, quick=args.quick, seed=args.seed)
    print(f"paper evaluation in {time.perf_counter() - started:.1f} s: " + ", ".join(str(p) for p in paths))
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fixturegen", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fixturegen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("verify", help="derive and verify turntable, fixture or station files")
    p.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="turntable, fixture or station file")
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
    p.add_argument("--out", type=Path, required=True, help="output directory (calibration.json, report.md)")
    p.add_argument("--no-compensation", action="store_true", help="references without the fixture's deviations")
    p.add_argument("--estimate-deviations", action="store_true",
                   help="also estimate deviations and table azimuth (nonlinear, CasADi)")
    p.add_argument("--no-deviation-priors", action="store_true",
                   help="with --estimate-deviations: deviations from the data alone, without the station file's "
                        "measurements as priors (the azimuth keeps its prior); needs them observable")
    p.add_argument("--accelerometer-K", choices=["full", "lower"], default="full",
                   help="9-term K, or 6-term lower-triangular (body frame tied to the triad)")
    p.add_argument("--gyroscope-K", choices=["full", "lower"], default="full")
    p.add_argument("--K2", action="store_true", help="estimate the accelerometer quadratic term")
    p.add_argument("--G", action="store_true", help="estimate the gyro g-sensitivity")
    p.add_argument("--progress", action="store_true", default=None,
                   help="progress bar over the tests (default: on a terminal, for long recordings)")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("paper", help="regenerate the paper's evaluation: report.md and figures")
    p.add_argument("--out", type=Path, required=True, help="output directory (replaced atomically)")
    p.add_argument("--quick", action="store_true", help="reduced sizes (CI); the full run is the default")
    p.add_argument("--seed", type=int, default=1, help="base seed of every simulation (default 1)")
    p.set_defaults(func=cmd_paper)

    for name, text in (("generate", "generate C, numpy and CasADi code of stations into --out"),
                       ("check", "re-derive, re-verify and regenerate in memory; compare with --out")):
        p = sub.add_parser(name, help=text)
        p.add_argument("stations", nargs="*", metavar="STATION", help="station files or names (default: all)")
        p.add_argument("--out", type=Path, default=Path("generated"), help="output folder (default generated/)")
        p.add_argument("--fixtures", type=Path, default=Path("fixtures"),
                       help="where to find stations and plans (default fixtures/)")
        if name == "check":
            p.add_argument("--points", type=int, default=100, help="random points of the numeric checks")
        p.set_defaults(func=cmd_generate if name == "generate" else cmd_check)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except FixtureError as error:
        print(f"fixturegen: {error.format()}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
