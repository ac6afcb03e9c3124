"""Derivation and verification speed, and closed-form size, against plain SymPy in the same run.

    python benchmarks/bench_derive.py [--repeat 5] [--timeout 60] [--max-n 12]

1. Every shipped station: load + derive + verify (100 points, 50 digits), median of --repeat runs.
2. A synthetic fixture file of N = 2..12 rotations about x, y, z in turn, each by a nominal angle plus its
   own deviation (`nominal_k + delta_k`), as a fixture file would declare. For each N, in this run:
   * fixturegen: load + derive + verify the file (what `fixturegen verify` does), and the closed form
     alone (chain algebra + product), then CSE;
   * plain SymPy: product of the elementary matrices, then `simplify` on each element (in a child
     process, stopped after --timeout seconds), then CSE;
   * `sympy.physics.vector`: the same chain as successive `orient_axis` frames, then `dcm`.
   Reported: median times, ratios to fixturegen, and operation counts after CSE (`count_ops`).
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


def simplify_with_timeout(n: int, timeout: float):
    """(seconds, ops after CSE, matrix) of product + simplify, or None when it did not finish."""
    queue = mp.get_context("fork").Queue()
    process = mp.get_context("fork").Process(target=_simplify_worker, args=(n, queue))
    process.start()
    process.join(timeout)
    if process.is_alive():
        process.terminate()
        process.join()
        return None
    elapsed, ops, text = queue.get()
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds allowed to each simplify run")
    parser.add_argument("--max-n", type=int, default=12)
    args = parser.parse_args()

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


if __name__ == "__main__":
    main()
