"""What the bounded YAML reader costs, and how fast hostile files are answered, in the same run.

    python benchmarks/bench_yaml.py [--repeat 7]

1. Every shipped YAML file: `bounded_yaml.read_yaml` (size and regular-file check, an event pass
   for nesting depth and alias-expanded node count, then the round-trip load) against the baseline
   a competent engineer writes without limits: `YAML(typ="rt").load(path.read_text())`, which is
   what fixturegen did before. Median wall and CPU time over --repeat runs, and the ratio.
2. Hostile files (issue 11): wall and CPU time until the exit-2 error, and the largest legal file
   (just under the node limit) loaded in full.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from ruamel.yaml import YAML

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fixturegen.model.bounded_yaml import MAX_NODES, MAX_YAML_BYTES, read_yaml  # noqa: E402
from fixturegen.errors import FixtureError  # noqa: E402
from timing import timed  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def baseline(path: Path):
    yaml = YAML(typ="rt")
    yaml.preserve_quotes = True
    return yaml.load(path.read_text(encoding="utf-8"))


def refused(path: Path) -> str:
    try:
        read_yaml(path)
    except FixtureError as error:
        return error.problem
    return "loaded"


def hostile_files(folder: Path) -> dict[str, Path]:
    deviation = "  - {{name: d{0}, value: 0.1 deg, sigma: 1 arcsec, sign_convention: x}}\n"
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    # Nodes per deviation item: the mapping, 4 keys, 4 values.
    legal = MAX_NODES // 9 - 10
    texts = {
        "10^5 nested brackets": "a: " + "[" * 100_000 + "]" * 100_000 + "\n",
        "10^4 nested '- '": "a:\n  " + "- " * 10_000 + "x\n",
        "billion laughs": "\n".join(lines) + "\ndeviations: *a9\n",
        "1 MB of comments": ("# " + "x" * 97 + "\n") * (MAX_YAML_BYTES // 100 + 1),
        "5000 deviations, over the node limit (refused)":
            "deviations:\n" + "".join(deviation.format(i) for i in range(5000)),
        f"{legal} deviations, just under the node limit (loaded)":
            "deviations:\n" + "".join(deviation.format(i) for i in range(legal)),
    }
    paths = {}
    for k, (name, text) in enumerate(texts.items()):
        paths[name] = folder / f"hostile{k}.yaml"
        paths[name].write_text(text)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    shipped = sorted(p for folder in ("fixtures", "examples") for p in (ROOT / folder).rglob("*.yaml"))
    print(f"1. shipped files, median of {args.repeat} (wall / CPU, ms)")
    print(f"{'file':<44}{'bytes':>7}{'baseline':>18}{'bounded':>18}{'ratio':>7}")
    total_base = total_bounded = total_base_cpu = total_bounded_cpu = 0.0
    for path in shipped:
        assert baseline(path) == read_yaml(path)  # the same document, before anything is timed
        base, base_cpu = timed(lambda: baseline(path), args.repeat)
        bounded, bounded_cpu = timed(lambda: read_yaml(path), args.repeat)
        total_base += base
        total_bounded += bounded
        total_base_cpu += base_cpu
        total_bounded_cpu += bounded_cpu
        print(f"{str(path.relative_to(ROOT)):<44}{path.stat().st_size:>7}{base * 1e3:>10.2f} /{base_cpu * 1e3:>6.2f}"
              f"{bounded * 1e3:>10.2f} /{bounded_cpu * 1e3:>6.2f}{bounded / base:>7.2f}")
    print(f"{'all files (ratio of wall times)':<51}{total_base * 1e3:>10.2f} /{total_base_cpu * 1e3:>6.2f}"
          f"{total_bounded * 1e3:>10.2f} /{total_bounded_cpu * 1e3:>6.2f}{total_bounded / total_base:>7.2f}")
    print(f"{'all files (ratio of CPU times)':<95}{total_bounded_cpu / total_base_cpu:>7.2f}")

    print("\n2. hostile files: time to the answer (wall / CPU, s)")
    with tempfile.TemporaryDirectory() as folder:
        for name, path in hostile_files(Path(folder)).items():
            wall, cpu = timed(lambda: refused(path), 1)
            print(f"{name:<52}{wall:>7.2f} /{cpu:>6.2f}  {refused(path)[:70]}")


if __name__ == "__main__":
    main()
