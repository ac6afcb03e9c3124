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
        out["g"] = float(values[sp.Symbol("g", positive=True)])
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return EXIT_OK


def cmd_generate(args) -> int:
    from .codegen import generate, resolve_stations

    for name, count in generate(resolve_stations(args.stations, args.fixtures), args.out):
        print(f"{args.out / name}: {count} files")
    return EXIT_OK


def cmd_check(args) -> int:
    from .codegen import check, orphan_folders, resolve_stations
    from .model import load_station

    paths = resolve_stations(args.stations, args.fixtures)
    ok, lines = check(paths, args.out, points=args.points)
    print("\n".join(lines))
    if not args.stations:  # every station: a folder of none is stale too
        for orphan in orphan_folders(args.out, [load_station(p).name for p in paths]):
            print(f"{args.out / orphan}: STALE, no station generates it any more (remove it)")
            ok = False
    return EXIT_OK if ok else EXIT_FAIL


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fixturegen", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fixturegen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("verify", help="derive and verify fixture or station files")
    p.add_argument("paths", nargs="+", type=Path)
    p.add_argument("--points", type=int, default=100, help="random points of the numeric checks (default 100)")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("eval", help="evaluate the derived matrices and reference values at given inputs")
    p.add_argument("path", type=Path)
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="e.g. --set index=30deg")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_eval)

    for name, text in (("generate", "generate C, numpy and CasADi code of stations into --out"),
                       ("check", "re-derive, re-verify and regenerate in memory; compare with --out")):
        p = sub.add_parser(name, help=text)
        p.add_argument("stations", nargs="*", metavar="STATION", help="station files or names (default: all)")
        p.add_argument("--out", type=Path, default=Path("generated"), help="output folder (default generated/)")
        p.add_argument("--fixtures", type=Path, default=Path("fixtures"), help="where to find stations")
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
