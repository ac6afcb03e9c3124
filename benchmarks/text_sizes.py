""".text size in bytes of each generated C function, double (`<name>`) and float (`<name>_f`): gcc (x86-64)
and arm-none-eabi-gcc (Cortex-M4F), -O2 with the strict warning flags.
PYTHONPATH=. python benchmarks/text_sizes.py"""

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wshadow",
         "-Wdouble-promotion", "-Wfloat-conversion", "-O2", "-ffunction-sections"]
BUILDS = [("x86-64 gcc", "gcc", "nm", []),
          ("Cortex-M4F", "arm-none-eabi-gcc", "arm-none-eabi-nm",
           ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"])]


def main() -> int:
    builds = [b for b in BUILDS if shutil.which(b[1])]
    print("| function | " + " | ".join(f"{b[0]} {p}" for b in builds for p in ("double", "float")) + " |")
    print("|---|" + "---|" * (2 * len(builds)))
    for source in sorted((ROOT / "generated").glob("*/c/*.c")):
        if source.name == "example_main.c":
            continue
        sizes = []
        with tempfile.TemporaryDirectory() as folder:
            for _, compiler, nm, extra in builds:
                obj = Path(folder) / "t.o"
                subprocess.run([compiler, *FLAGS, *extra, "-c", str(source), "-o", str(obj)], check=True)
                listing = subprocess.run([nm, "-S", str(obj)], capture_output=True, text=True, check=True).stdout
                sizes.append({m.group(2): int(m.group(1), 16) for m in re.finditer(r"^\w+ (\w+) T (\w+)$", listing, re.M)})
        for name in sorted(n for n in sizes[0] if not n.endswith("_f")):
            print(f"| {name} | " + " | ".join(f"{s[name]} | {s[name + '_f']}" for s in sizes) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
