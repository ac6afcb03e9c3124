"""Derivation and verification speed, and closed-form size, against plain SymPy in the same run.

    python benchmarks/bench_derive.py [--repeat 5] [--timeout 60] [--max-n 12] [--station-n 2:24]

1. Every shipped station: load + derive + verify (100 points, 50 digits), median of --repeat runs.
2. A synthetic fixture file of N = 2..12 rotations about x, y, z in turn, each by a nominal angle plus its
   own deviation (`nominal_k + delta_k`), as a fixture file would declare. For each N, in this run:
   * fixturegen: load + derive + verify the file (what `fixturegen verify` does), and the closed form
     alone (chain algebra + product), then CSE;
   * plain SymPy: product of the elementary matrices, then `simplify` on each element (in a child
     process, stopped after --timeout seconds), then CSE;
   * `sympy.physics.vector`: the same chain as successive `orient_axis` frames, then `dcm`.
   Reported: median times, ratios to fixturegen, and operation counts after CSE (`count_ops`).
3. A synthetic station of N = 2..24 rotations (`--station-n`): the index rotation and N - 1 constant ones,
   one deviation each, on the shipped two-axis table. For each N, in this run, what the commands do:
   `eval` (load, derive, the matrices and references factor by factor), `metrics` (the report of
   `fixturegen metrics`), `verify` (100 points) and `generate` (render every file in memory), median wall
   and CPU time. Baselines, each in a child process stopped after --timeout seconds: `eval` as a competent
   engineer would write it on the closed forms, by `sympy.lambdify(cse=True)` (compile + one call), and as
   fixturegen did before, by `.subs(values).evalf()`.
Every closed form is checked against the others numerically before it is timed.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fixturegen.derivation.chain import Rotation, elementary, simplify_chain  # noqa: E402
from fixturegen.derivation.derive import derive  # noqa: E402
from fixturegen.model.documents import find_stations, load  # noqa: E402
from fixturegen.derivation.verify import verify  # noqa: E402
from timing import timed  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NOMINALS_DEG = [45, 90, -30, 60, 90, 15, -45, 120, 90, 30, -60, 75]


def median_time(func, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def synthetic_chain(n: int) -> tuple[list[Rotation], list[sp.Symbol]]:
    deltas = list(sp.symbols(f"delta1:{n + 1}", real=True))
    chain = [Rotation("xyz"[k % 3], NOMINALS_DEG[k] * sp.pi / 180 + deltas[k]) for k in range(n)]
    return chain, deltas


def synthetic_fixture_file(n: int, folder: Path) -> Path:
    """The synthetic chain as a fixture file: what `fixturegen verify` derives and verifies."""
    lines = ["kind: fixture", f"name: synthetic{n}", "chain:"]
    lines += [f"  - {'xyz'[k % 3]}: {NOMINALS_DEG[k]} deg + delta{k + 1}" for k in range(n)]
    lines.append("deviations:")
    for k in range(n):
        lines += [f"  - name: delta{k + 1}", "    value: 20 arcsec", "    sigma: 2 arcsec",
                  "    sign_convention: positive about the rotation's own axis"]
    path = folder / f"synthetic{n}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def ops_after_cse(matrix: sp.Matrix) -> int:
    replacements, reduced = sp.cse(list(matrix))
    return int(sum(sp.count_ops(e) for _, e in replacements) + sum(sp.count_ops(e) for e in reduced))


def fixturegen_closed_form(chain):
    return simplify_chain(chain).matrix()


def naive_product(chain):
    result = sp.eye(3)
    for rotation in chain:
        result = elementary(rotation.axis, rotation.angle) * result
    return result


def _simplify_worker(n, queue):
    chain, _ = synthetic_chain(n)
    start = time.perf_counter()
    simplified = naive_product(chain).applyfunc(sp.simplify)
    elapsed = time.perf_counter() - start
    queue.put((elapsed, ops_after_cse(simplified), sp.srepr(simplified)))


def run_with_timeout(worker, args: tuple, timeout: float):
    """What `worker(*args, queue)` puts on its queue, run in a child process; None after `timeout` s."""
    queue = mp.get_context("fork").Queue()
    process = mp.get_context("fork").Process(target=worker, args=(*args, queue))
    process.start()
    process.join(timeout)
    if process.is_alive():
        process.terminate()
        process.join()
        return None
    return queue.get()


def simplify_with_timeout(n: int, timeout: float):
    """(seconds, ops after CSE, matrix) of product + simplify, or None when it did not finish."""
    found = run_with_timeout(_simplify_worker, (n,), timeout)
    if found is None:
        return None
    elapsed, ops, text = found
    return elapsed, ops, sp.sympify(text)


def physics_vector_dcm(chain):
    from sympy.physics.vector import ReferenceFrame

    frame = ReferenceFrame("F0")
    first = frame
    for k, rotation in enumerate(chain):
        child = ReferenceFrame(f"F{k + 1}")
        axis = {"x": frame.x, "y": frame.y, "z": frame.z}[rotation.axis]
        child.orient_axis(frame, axis, rotation.angle)
        frame = child
    return frame.dcm(first)  # v_last = dcm * v_first: the passive C of the chain


def agree(a: sp.Matrix, b: sp.Matrix, symbols, rng) -> float:
    fa, fb = sp.lambdify(symbols, a), sp.lambdify(symbols, b)
    worst = 0.0
    for _ in range(20):
        point = [rng.uniform(-0.1, 0.1) for _ in symbols]
        worst = max(worst, float(np.abs(np.array(fa(*point), dtype=float) - np.array(fb(*point), dtype=float)).max()))
    return worst


NOMINALS_STATION_DEG = [90, -30, 60, 90, 15, -45, 120, 90, 30, -60, 75, 45] * 2


def synthetic_station_files(n: int, folder: Path) -> Path:
    """A station of n fixture rotations (`index + delta1`, then constants + delta_k) on two_axis.yaml."""
    lines = ["kind: fixture", f"name: chain{n}", "chain:", "  - z: index + delta1"]
    lines += [f"  - {'xyz'[k % 3]}: {NOMINALS_STATION_DEG[k - 1]} deg + delta{k + 1}" for k in range(1, n)]
    lines.append("deviations:")
    for k in range(n):
        lines += [f"  - name: delta{k + 1}", "    value: 20 arcsec", "    sigma: 2 arcsec",
                  "    sign_convention: positive about the rotation's own axis"]
    (folder / f"chain{n}.yaml").write_text("\n".join(lines) + "\n")
    station = folder / f"station{n}.yaml"
    station.write_text(f"kind: station\nname: chain{n}\nturntable: {ROOT / 'fixtures/turntables/two_axis.yaml'}\n"
                       f"fixture: chain{n}.yaml\nsite: {{name: lab, latitude: 35.7 deg, height: 1200 m}}\n"
                       "azimuth: {value: 12.5 deg, sigma: 5 arcsec}\n")
    return station


def _eval_inputs(sd):
    from fixturegen.model.symbols import INDEX, TILT

    values = sd.nominal_values()
    values.update({TILT: sp.Rational(3, 10), INDEX: sp.Rational(-7, 10)})
    return values


def eval_command(path: Path) -> np.ndarray:
    """What `fixturegen eval` computes: load, derive, every matrix factor by factor, f_B and w_B."""
    from fixturegen.derivation.chain import chain_value

    sd = derive(load(path))
    values = _eval_inputs(sd)
    for name in ("C_T_B", "C_T_X", "C_B_X"):
        chain_value(sd.fixture.simple[name], values)
    return chain_value(sd.simple["C_N_X"], values)


def _baseline_worker(path, how, queue):
    sd = derive(load(path))
    values = _eval_inputs(sd)
    start = time.perf_counter()
    matrices = [sd.fixture.C_T_B, sd.fixture.C_T_X, sd.fixture.C_B_X, sd.C_N_X]
    if how == "lambdify":
        symbols = sorted(values, key=str)
        results = [np.array(sp.lambdify(symbols, m, modules="numpy", cse=True)(*[float(values[s]) for s in symbols]))
                   for m in matrices]
    else:
        results = [np.array(m.subs(values).evalf(20), dtype=float) for m in matrices]
    queue.put((time.perf_counter() - start, results[-1].tolist()))


def baseline_eval(path: Path, how: str, timeout: float):
    """(seconds, C_N_X) of evaluating the closed forms, or None when it did not finish in `timeout`."""
    found = run_with_timeout(_baseline_worker, (path, how), timeout)
    return None if found is None else (found[0], np.array(found[1]))


def long_chains(args) -> None:
    import argparse as _argparse

    from fixturegen.codegen import render_station
    from fixturegen.derivation.metrics_report import metrics_command

    lo, hi = (int(v) for v in args.station_n.split(":"))
    print(f"\n## Station of N rotations, one deviation each: commands in process (median of {args.repeat}; "
          f"baselines once, stopped after {args.timeout:g} s)\n")
    print("| N | eval wall (s) | eval CPU (s) | lambdify closed form (s) | ratio | .subs().evalf() (s) | ratio | "
          "metrics wall / CPU (s) | verify wall / CPU (s) | generate wall / CPU (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    folder = Path(tempfile.mkdtemp(prefix="fixturegen-bench-station-"))
    quiet = _argparse.Namespace(path=None, sweep=None, steps=201, plot=None, json=True)
    for n in range(lo, hi + 1):
        path = synthetic_station_files(n, folder)
        ours = eval_command(path)
        t_eval = timed(lambda: eval_command(path), args.repeat)
        columns = []
        for how in ("lambdify", "subs"):
            found = baseline_eval(path, how, args.timeout)
            if found is None:
                columns.append(f"> {args.timeout:g} | > {args.timeout / t_eval[0]:.0f}x")
            else:
                assert np.abs(found[1] - ours).max() < 1e-12
                columns.append(f"{found[0]:.3f} | {found[0] / t_eval[0]:.1f}x")

        def metrics():
            import contextlib
            import io

            document = load(path)
            quiet.path = path
            with contextlib.redirect_stdout(io.StringIO()):
                metrics_command(document, derive(document), quiet)

        t_metrics = timed(metrics, args.repeat)
        t_verify = timed(lambda: verify(derive(load(path))), args.repeat)
        t_generate = timed(lambda: render_station(derive(load(path))), 1)
        print(f"| {n} | {t_eval[0]:.3f} | {t_eval[1]:.3f} | {columns[0]} | {columns[1]} | "
              f"{t_metrics[0]:.2f} / {t_metrics[1]:.2f} | {t_verify[0]:.2f} / {t_verify[1]:.2f} | "
              f"{t_generate[0]:.2f} / {t_generate[1]:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds allowed to each simplify run")
    parser.add_argument("--max-n", type=int, default=12)
    parser.add_argument("--station-n", default="2:24", help="FROM:TO rotations of the station benchmark")
    parser.add_argument("--only-stations", action="store_true", help="run only the station benchmark (3.)")
    args = parser.parse_args()
    if args.only_stations:
        long_chains(args)
        return

    print("## Shipped stations: load + derive + verify (100 points, 50 digits)\n")
    print("| station | first run (s) | median of %d (s) | properties |" % args.repeat)
    print("|---|---|---|---|")
    for path in find_stations(ROOT / "fixtures"):
        start = time.perf_counter()
        report = verify(derive(load(path)))
        first = time.perf_counter() - start
        med = median_time(lambda: verify(derive(load(path))), args.repeat)
        print(f"| {path.stem} | {first:.3f} | {med:.3f} | {len(report.results)} {'hold' if report.holds else 'FAIL'} |")

    print(f"\n## Synthetic chain of N rotations, one deviation each (median of {args.repeat}; "
          f"simplify once, stopped after {args.timeout:g} s)\n")
    print("| N | fixturegen verify file (s) | closed form (ms) | physics.vector (ms) | ratio | "
          "product+simplify (s) | ratio | ops after CSE: fixturegen | simplify | physics.vector |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rng = random.Random(1)
    folder = Path(tempfile.mkdtemp(prefix="fixturegen-bench-"))
    for n in range(2, args.max_n + 1):
        path = synthetic_fixture_file(n, folder)
        assert verify(derive(load(path))).holds
        t_file = median_time(lambda: verify(derive(load(path))), args.repeat)
        chain, deltas = synthetic_chain(n)
        ours = fixturegen_closed_form(chain)
        vector = physics_vector_dcm(chain)
        assert agree(ours, naive_product(chain), deltas, rng) < 1e-13
        assert agree(ours, vector, deltas, rng) < 1e-13, "physics.vector convention differs"
        t_ours = median_time(lambda: fixturegen_closed_form(chain), args.repeat)
        t_vector = median_time(lambda: physics_vector_dcm(chain), args.repeat)
        ops_ours, ops_vector = ops_after_cse(ours), ops_after_cse(vector)
        simplified = simplify_with_timeout(n, args.timeout)
        if simplified is None:
            simp_cols = f"> {args.timeout:g} (did not finish) | > {args.timeout / t_ours:.0f}x | {ops_ours} | - "
        else:
            t_simp, ops_simp, matrix = simplified
            assert agree(ours, matrix, deltas, rng) < 1e-13
            simp_cols = f"{t_simp:.2f} | {t_simp / t_ours:.0f}x | {ops_ours} | {ops_simp} "
        print(f"| {n} | {t_file:.3f} | {t_ours * 1e3:.2f} | {t_vector * 1e3:.2f} | {t_vector / t_ours:.1f}x | {simp_cols}| "
              f"{ops_vector} |", flush=True)
    long_chains(args)


if __name__ == "__main__":
    main()
