"""`fixturegen metrics`: the correction's quality metrics, its first-order form and the sweeps of
the paper's Fig. 6 (trace, infinity-norm and rotation angle against each deviation)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import sympy as sp

from ..atomic import atomic_write
from .chain import ChainFunction, chain_value
from .derive import OMEGA
from ..errors import FixtureError, Location
from ..figures import Margins, new_figure, save_png
from ..model.expr import parse_angle
from .metrics import (correction_variables, deviation_axes, first_order, inf_norm, matrix_metrics, rotation_angle,
                      sensitivities, trace)
from ..units import ARCSEC, DEG
from .verify import SYMBOLIC_FACTORS


def parse_sweep(text: str, names: dict[str, sp.Symbol]) -> tuple[sp.Symbol, float, float]:
    """`NAME=FROM:TO` with units, e.g. `alpha2=-1deg:1deg`."""
    where = Location("--sweep", 0, 0, text.partition("=")[0])
    name, sep, span = text.partition("=")
    lo_text, colon, hi_text = span.partition(":")
    if not sep or not colon:
        raise FixtureError(where, f"{text!r} is not NAME=FROM:TO", "e.g. --sweep alpha2=-1deg:1deg")
    if name not in names:
        raise FixtureError(where, f"{name!r} is not a deviation of this fixture",
                           f"valid: {', '.join(names) or 'none'}")
    lo, hi = float(parse_angle(lo_text, {}, where)), float(parse_angle(hi_text, {}, where))
    if not lo < hi:
        raise FixtureError(where, "FROM must be smaller than TO", "e.g. alpha2=-1deg:1deg")
    return names[name], lo, hi


def sweep(fd, symbol: sp.Symbol, lo: float, hi: float, steps: int) -> dict:
    """Metrics of C_B^X along one deviation, the others held at zero (their isolated effect); other
    symbols of the correction (`index`, when a deviation precedes the index turn) at zero too."""
    symbols = fd.deviation_symbols + correction_variables(fd)
    values = np.linspace(lo, hi, steps)
    # Factor by factor (chain.ChainFunction): lambdify of a long closed form prints a tree of ~3^n nodes.
    corrections = ChainFunction(fd.simple["C_B_X"], symbols)(*[values if s == symbol else 0.0 for s in symbols])
    rows = {"trace": [], "inf_norm": [], "angle_arcsec": []}
    for c in np.broadcast_to(corrections, (steps, 3, 3)):
        rows["trace"].append(trace(c))
        rows["inf_norm"].append(inf_norm(c))
        rows["angle_arcsec"].append(rotation_angle(c) / ARCSEC)
    return {"deviation": symbol.name, "values_deg": (values / DEG).tolist(), **rows}


def _numbers(vector) -> list:
    """Floats where the elements are constants, else their text with 6 significant digits."""
    def text(v):
        v = v.evalf(6) if v.atoms(sp.Float) else v
        return sp.sstr(v.xreplace({f: sp.Integer(int(f)) for f in v.atoms(sp.Float) if f == int(f)}))
    return [float(v) if v.is_number else text(v) for v in vector]


def _text(value) -> str:
    return f"{value:+.6f}" if isinstance(value, float) else value


#: Fig. 6's margins (inches): a title on top, tick labels of up to 7 characters ("2.99995") and the axis
#: label left of each panel.
SWEEP_MARGINS = Margins(left=1.0, right=0.15, bottom=0.5, top=0.4, between_columns=0.95)


def sweeps_figure(sweeps: list[dict], title: str):
    fig, (axes,) = new_figure(13, 4, SWEEP_MARGINS, columns=3)
    panels = [("trace", "trace of $C_B^X$ (ideal: 3)"), ("inf_norm", r"$\infty$-norm of $C_B^X$ (ideal: 1)"),
              ("angle_arcsec", "rotation angle of $C_B^X$ (arcsec)")]
    for ax, (key, label) in zip(axes, panels):
        for s in sweeps:
            ax.plot(s["values_deg"], s[key], label=f"{s['deviation']} (others 0)")
        ax.set_xlabel("deviation (deg)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.legend()
    fig.suptitle(title)
    return fig


def plot_sweeps(sweeps: list[dict], path: Path, title: str) -> None:
    figure = sweeps_figure(sweeps, title)
    # an interrupted run leaves no half-written PNG
    atomic_write(path, lambda tmp: save_png(figure, tmp))


def turntable_metrics(document, derivation, args) -> int:
    """A turntable file: the first-order axis of each of its deviations in T (its error rotation)."""
    axes = {name: _numbers(by["T"]) for name, by in deviation_axes(derivation).items()}
    if args.json:
        print(json.dumps({"file": str(args.path), "axes": {name: {"T": v} for name, v in axes.items()}}, indent=1))
        return 0
    print(f"{args.path}: turntable; first-order rotation axis of each deviation (rad/rad) in the table frame T:")
    for name, vector in axes.items():
        print(f"    {name:>8}: T [{', '.join(_text(v) for v in vector)}]")
    if not axes:
        print("    (no deviations)")
    return 0


def _require_constant_correction(fd) -> None:
    """The metrics are numbers of one matrix: a correction that changes with a table angle has none."""
    angles = sorted(s.name for s in fd.C_B_X.free_symbols - set(fd.deviation_symbols))
    if angles:
        fixture = fd.fixture
        raise FixtureError(fixture.chain[0].location,
                           f"the correction C_B_X of {fixture.name!r} depends on {', '.join(angles)} (a deviation "
                           "before the index rotation in the chain): it has no single trace, norm or angle",
                           "evaluate it at given angles with 'fixturegen eval FILE --set index=30deg', or put the "
                           "deviations after the index rotation")


def metrics_command(document, derivation, args) -> int:
    if document.kind == "turntable":
        if args.sweep or args.plot:
            raise FixtureError(Location("--sweep"), "a turntable file has no correction to sweep",
                               "give a fixture or station file")
        return turntable_metrics(document, derivation, args)
    station = document if document.kind == "station" else None
    fd = derivation.fixture if station else derivation
    fixture = fd.fixture
    names = {d.name: d.symbol for d in fixture.deviations}
    _require_constant_correction(fd)
    if args.steps < 2:
        raise FixtureError(Location("--steps"), f"{args.steps} points per sweep", "give at least 2, e.g. --steps 201")
    sweeps_requested = [parse_sweep(text, names) for text in (args.sweep or [])]
    if args.plot and not sweeps_requested:
        raise FixtureError(Location("--plot"), "nothing to plot", "add --sweep NAME=FROM:TO")
    if args.plot and not Path(args.plot).parent.exists():
        raise FixtureError(Location("--plot"), f"folder {Path(args.plot).parent} does not exist", "create it first")
    measured = fixture.measured()
    variables = correction_variables(fd)
    at_measured = chain_value(fd.simple["C_B_X"], {**measured, **{v: 0 for v in variables}})
    linear = first_order(fd)
    axes = deviation_axes(derivation)
    out = {
        "file": str(args.path),
        "at_measured": {"deviations_arcsec": {d.name: float(d.value) / ARCSEC for d in fixture.deviations},
                        **matrix_metrics(at_measured)},
        "first_order": {
            "form": "C_B_X = I - [phi x], phi = J delta",
            "J": {d["deviation"]: d["phi"] for d in linear.table()},
            "remainder_bound": linear.remainder_bound,
            "remainder_at_measured": linear.remainder_at_measured,
            "ranges_deg": {d.name: [float(d.range[0]) / DEG, float(d.range[1]) / DEG] for d in fixture.deviations},
        },
        "axes": {name: {frame: _numbers(v) for frame, v in by.items()} for name, by in axes.items()},
    }
    if variables:
        out["at_measured"]["at"] = {v.name: 0.0 for v in variables}
    if station and len(derivation.simple["C_N_X"].rotations) > SYMBOLIC_FACTORS:
        out["sensitivity_form"] = "df_B/d delta = f_B x psi_B, dw_B/d delta = w_B x psi_B (psi_B: axes, B)"
    elif station:
        omega = sp.Symbol("Omega")  # print earth rate by name, not as the rational 7.292115e-5
        out["sensitivity"] = {name: {k: [sp.sstr(e if k == "f_B" else omega * sp.factor_terms(sp.expand(e / OMEGA)))
                                         for e in v] for k, v in by.items()}
                              for name, by in sensitivities(derivation).items()}
    sweeps = [sweep(fd, symbol, lo, hi, args.steps) for symbol, lo, hi in sweeps_requested]
    if sweeps:
        out["sweeps"] = sweeps
    if args.plot:
        plot_sweeps(sweeps, Path(args.plot), f"Correction matrix of '{fixture.name}' (the paper's Fig. 6)")
        out["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    m = out["at_measured"]
    print(f"{args.path}: correction C_B_X at the measured deviations "
          + ", ".join(f"{k} = {v:.1f} arcsec" for k, v in m["deviations_arcsec"].items())
          + "".join(f", {name} = 0" for name in m.get("at", {})))
    print(f"  trace      {m['trace']:.12f}   (ideal 3)")
    print(f"  inf-norm   {m['inf_norm']:.12f}   (ideal 1)")
    print(f"  angle      {m['angle_arcsec']:.3f} arcsec")
    print("  first order: C_B_X = I - [phi x], phi = J delta, with J columns (rad/rad):")
    for name, column in out["first_order"]["J"].items():
        print(f"    {name:>8}: [{', '.join(_text(v) for v in column)}]")
    print(f"  first-order error: {linear.remainder_at_measured:.3g} at the measured values, "
          f"<= {linear.remainder_bound:.3g} over the declared ranges (sampled, element max)")
    print("  first-order rotation axis of each deviation (rad/rad), in the nominal body frame B and the table "
          "frame T:" if "B" in next(iter(out["axes"].values()), {"B": 0}) else
          "  first-order rotation axis of each deviation (rad/rad), in the table frame T:")
    for name, by in out["axes"].items():
        print(f"    {name:>8}: " + "; ".join(f"{frame} [{', '.join(_text(v) for v in vector)}]"
                                              for frame, vector in by.items()))
    if "sensitivity_form" in out:
        print(f"  sensitivity at zero deviations: {out['sensitivity_form']}")
    elif station:
        print("  sensitivity of f_B (m/s^2 per rad) and w_B (rad/s per rad) at zero deviations:")
        for name, by in out["sensitivity"].items():
            for key, values in by.items():
                print(f"    d{key}/d{name} = [{'; '.join(values)}]")
    for s in sweeps:
        print(f"  sweep {s['deviation']} {s['values_deg'][0]:g}..{s['values_deg'][-1]:g} deg: trace "
              f"{min(s['trace']):.9f}..{max(s['trace']):.9f}, inf-norm {min(s['inf_norm']):.9f}.."
              f"{max(s['inf_norm']):.9f}, angle up to {max(s['angle_arcsec']):.1f} arcsec")
    if args.plot:
        print(f"  plot: {args.plot}")
    return 0
