"""Cross-building for a Cortex-M4F (arm-none-eabi-gcc, newlib-nano, hard float) through the generated
CMake and make fragments, and running the result under `qemu-arm` (Debian's qemu-user).

qemu-arm runs Linux user-mode programs: the application gets a `_start` that calls `main` and leaves
through the Linux exit system call, and prints with the Linux write call (no semihosting, no crt0:
qemu's ELF loader maps .data and zeroes .bss). The code between is exactly the firmware's: the same
Thumb-2/FPv4-SP objects and newlib-nano's libm. qemu 7.2 refuses M-profile CPUs in user mode, so it
runs them on an A-profile core with VFPv4 (`-cpu cortex-a15`), which executes every instruction the
M4F build uses. Instruction counts come from `-singlestep -d exec,nochain` (one log line per executed
instruction, each tagged with its function).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import Counter
from pathlib import Path

CORTEX_M4 = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"]
QEMU_CPU = "cortex-a15"

#: An ordinary toolchain file, as a firmware project has one.
TOOLCHAIN = f"""set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(CMAKE_C_FLAGS_INIT "{' '.join(CORTEX_M4)}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "--specs=nano.specs --specs=nosys.specs -nostartfiles")
"""

#: Startup and output for qemu-arm: Linux system calls from Thumb code.
STARTUP = r"""
#include <stddef.h>
int main(void);
void app_print(const char *text);
void app_print_hex(unsigned long long bits, int digits);
void _start(void);
static long app_syscall(long number, long a, long b, long c)
{
    register long r0 __asm__("r0") = a;
    register long r1 __asm__("r1") = b;
    register long r2 __asm__("r2") = c;
    register long r7 __asm__("r7") = number;
    __asm__ volatile("svc 0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
    return r0;
}
void app_print(const char *text)
{
    size_t n = 0;
    while (text[n] != '\0') {
        ++n;
    }
    (void)app_syscall(4, 1, (long)text, (long)n);
}
/* `digits` hex digits of `bits` and a space: floats' bits, exactly, without printf's float support */
void app_print_hex(unsigned long long bits, int digits)
{
    char text[18];
    int k;
    for (k = 0; k < digits; ++k) {
        text[k] = "0123456789abcdef"[(bits >> (4 * (digits - 1 - k))) & 15u];
    }
    text[digits] = ' ';
    text[digits + 1] = '\0';
    app_print(text);
}
void _start(void)
{
    (void)app_syscall(1, main(), 0, 0);
    for (;;) {
    }
}
"""


def have_toolchain() -> bool:
    return shutil.which("arm-none-eabi-gcc") is not None


def have_qemu() -> bool:
    return shutil.which("qemu-arm") is not None


def run(command, **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, **kwargs)
    assert result.returncode == 0, f"{' '.join(map(str, command))}\n{result.stdout}\n{result.stderr}"
    return result


def cmake_build(folder: Path, fragments: list[Path], targets: list[str], sources: list[Path], flags: str = "") -> Path:
    """Configure and build `app` from `sources` with the fragments, through the toolchain file; `flags`
    (warnings, include folders) go to every target, the library's too (the CPU flags stay the toolchain's)."""
    (folder / "toolchain.cmake").write_text(TOOLCHAIN)
    includes = "".join(f'include("{f}")\n' for f in fragments)
    options = " ".join(f'"{flag}"' for flag in flags.split())
    (folder / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(firmware C)\n" + f"add_compile_options({options})\n" + includes
        + f"add_executable(app {' '.join(str(s) for s in sources)})\n"
        + f"target_link_libraries(app PRIVATE {' '.join(targets)})\n")
    build = folder / "build"
    run(["cmake", "-S", str(folder), "-B", str(build), f"-DCMAKE_TOOLCHAIN_FILE={folder / 'toolchain.cmake'}",
         "-DCMAKE_BUILD_TYPE=Release"])
    run(["cmake", "--build", str(build)])
    return build / "app"


def make_build(folder: Path, fragment: Path, prefix: str, sources: list[Path], flags: str = "") -> Path:
    """Build `app` with the make include, CC and CFLAGS set as for any cross build."""
    (folder / "Makefile").write_text(
        f"include {fragment}\n"
        f"CC := arm-none-eabi-gcc\nCFLAGS := {' '.join(CORTEX_M4)} -O2 {flags}\n"
        "LDFLAGS := --specs=nano.specs --specs=nosys.specs -nostartfiles\n"
        f"app: {' '.join(str(s) for s in sources)} $({prefix}_SRCS)\n"
        f"\t$(CC) $(CFLAGS) $({prefix}_CPPFLAGS) $(LDFLAGS) $^ -o $@ $({prefix}_LDLIBS)\n")
    run(["make", "-s", "-C", str(folder), "app"])
    return folder / "app"


def hard_float_abi(elf: Path) -> bool:
    """The executable passes floats in VFP registers (the link would fail with a soft-float libm)."""
    attributes = run(["arm-none-eabi-readelf", "-A", str(elf)]).stdout
    return "Tag_ABI_VFP_args: VFP registers" in attributes


def qemu_run(elf: Path, log: Path | None = None, timeout: float = 600) -> tuple[int, str]:
    """(exit status, stdout) of the program under qemu-arm; with `log`, every instruction is logged there."""
    command = ["qemu-arm", "-cpu", QEMU_CPU]
    if log is not None:
        command += ["-singlestep", "-d", "exec,nochain", "-D", str(log)]
    result = subprocess.run([*command, str(elf)], capture_output=True, text=True, timeout=timeout)
    return result.returncode, result.stdout


def instructions_by_function(log: Path) -> Counter:
    """Executed instructions per function symbol, from qemu's exec log."""
    counts: Counter = Counter()
    pattern = re.compile(r"^Trace .*\] (\S+)$")
    with open(log) as handle:
        for line in handle:
            match = pattern.match(line.rstrip("\n"))
            if match:
                counts[match.group(1)] += 1
    return counts


def stack_usage(folder: Path) -> dict[str, int]:
    """Bytes of stack per function, from gcc's -fstack-usage files below `folder`."""
    usage = {}
    for path in folder.rglob("*.su"):
        for line in path.read_text().splitlines():
            location, size, _ = line.split("\t")
            usage[location.rsplit(":", 1)[-1]] = int(size)
    return usage


REFERENCE_F_MAIN = r"""
#include "{station}.h"
void app_print(const char *text);
void app_print_hex(unsigned long long bits, int digits);
static const float points[{n}][{width}] = {{ {points} }};
static void print_bits(float value)
{{
    union {{ float f; unsigned int u; }} bits;
    bits.f = value;
    app_print_hex(bits.u, 8);
}}
int main(void)
{{
    int n, k;
    for (n = 0; n < {n}; ++n) {{
        float f[3], w[3];
        {station}_reference_f(points[n][0], points[n][1], points[n][2], points[n][3], points[n][4], {deviations}f, w);
        for (k = 0; k < 3; ++k) {{
            print_bits(f[k]);
        }}
        for (k = 0; k < 3; ++k) {{
            print_bits(w[k]);
        }}
        app_print("\n");
    }}
    return 0;
}}
"""


def reference_f_with_newlib(c_folder: Path, station: str, points, build: Path):
    """f_B, w_B ((N, 3) each) of `<station>_reference_f` at float `points` (N, 5 + n_dev), built for the
    Cortex-M4F with newlib-nano's libm and run under qemu-arm."""
    import numpy as np

    points = np.asarray(points, dtype=np.float32)
    text = ", ".join("{" + ", ".join(f"{float(v)!r}F" for v in row) + "}" for row in points)
    main = build / "reference_main.c"
    main.write_text(REFERENCE_F_MAIN.format(station=station, n=len(points), width=points.shape[1], points=text,
                                            deviations="&points[n][5], " if points.shape[1] > 5 else ""))
    (build / "startup.c").write_text(STARTUP)
    elf = build / "reference_newlib"
    run(["arm-none-eabi-gcc", *CORTEX_M4, "-O2", "-std=c99", f"-I{c_folder}", "--specs=nano.specs",
         "--specs=nosys.specs", "-nostartfiles", str(main), str(build / "startup.c"), str(c_folder / f"{station}.c"),
         "-o", str(elf), "-lm"])
    status, out = qemu_run(elf)
    assert status == 0, status
    words = np.array([[int(word, 16) for word in line.split()] for line in out.splitlines()], dtype=np.uint32)
    values = words.view(np.float32).astype(np.float64)
    return values[:, :3], values[:, 3:]


COSTS_MAIN = r"""
#include "{plan}_calibrator.h"
void fg_mark(void);
void __attribute__((noinline)) fg_mark(void)
{{
    __asm__ volatile("" ::: "memory");
}}
static {plan}_calibrator_state_f state_f;
static {plan}_calibrator_state state;
int main(void)
{{
    const float acc[3] = {{ 0.1F, 0.2F, -9.8F }};
    const float gyr[3] = {{ 1e-5F, 2e-5F, 3e-5F }};
    const double acc_d[3] = {{ 0.1, 0.2, -9.8 }};
    const double gyr_d[3] = {{ 1e-5, 2e-5, 3e-5 }};
    const float noise = 4.8e-6F; /* 1 arcsec: the encoder angles of a static test scatter */
    int k;
    int status = 0;
    {plan}_calibrator_init_f(&state_f, 0u);
    {plan}_calibrator_init(&state, 0u);
    status |= {plan}_calibrator_add_sample_f(&state_f, {static}, {tilt}F, {index}F, acc, gyr); /* reference once */
    status |= {plan}_calibrator_add_sample_f(&state_f, {rate}, {rate_tilt}F, {rate_index}F, acc, gyr);
    fg_mark();
    for (k = 0; k < {n}; ++k) {{
        status |= {plan}_calibrator_add_sample_f(&state_f, {static}, {tilt}F + noise * (float)(k & 3), {index}F, acc, gyr);
    }}
    fg_mark();
    for (k = 0; k < {n}; ++k) {{
        status |= {plan}_calibrator_add_sample_f(&state_f, {rate}, {rate_tilt}F + {rate_step}F * (float)k,
                                                 {rate_index}F + {rate_step_index}F * (float)k, acc, gyr);
    }}
    fg_mark();
    for (k = 0; k < {n_double}; ++k) {{
        status |= {plan}_calibrator_add_sample(&state, {static}, {tilt} + (double)noise * (double)(k & 3), {index},
                                               acc_d, gyr_d);
    }}
    fg_mark();
    for (k = 0; k < {n_double}; ++k) {{
        status |= {plan}_calibrator_add_sample(&state, {rate}, {rate_tilt} + {rate_step} * (double)k,
                                               {rate_index} + {rate_step_index} * (double)k, acc_d, gyr_d);
    }}
    fg_mark();
    return status;
}}
"""

COST_PHASES = ("float static sample", "float rate sample", "double static sample", "double rate sample")


def calibrator_costs(station_dir: Path, plan, build: Path, samples: int = 256, samples_double: int = 8) -> dict:
    """Instructions per sample (a static and a rate test) of the float and the double calibrator on a
    Cortex-M4F (newlib-nano), counted under qemu-arm in the calibrator and what it calls (the float's
    block folds included, one per 64 samples; the harness loop not); stack bytes (gcc -fstack-usage) of add_sample_f
    and solve_f with their callees in the generated code (libm's own frames not included)."""
    station = station_dir.name
    folder = station_dir / "calibrator" / plan.name
    static = next(k for k, t in enumerate(plan.tests) if t.type == "static")
    rate = next(k for k, t in enumerate(plan.tests) if t.type == "rate")
    test = plan.tests[rate]
    step = float(test.rate_rad_s) * plan.dt
    main = build / "costs_main.c"
    main.write_text(COSTS_MAIN.format(
        plan=plan.name, n=samples, n_double=samples_double, static=static, rate=rate, tilt=repr(float(plan.tests[static].tilt)),
        index=repr(float(plan.tests[static].index)), rate_tilt=repr(float(test.tilt)),
        rate_index=repr(float(test.index)), rate_step=repr(step if test.axis == "tilt" else 0.0),
        rate_step_index=repr(step if test.axis == "index" else 0.0)))
    (build / "startup.c").write_text(STARTUP)
    elf = build / "costs"
    sources = [main, build / "startup.c", folder / f"{plan.name}_calibrator.c", station_dir / "c" / f"{station}.c"]
    run(["arm-none-eabi-gcc", *CORTEX_M4, "-O2", "-std=c99", "-fstack-usage", f"-I{folder}", f"-I{station_dir / 'c'}",
         "--specs=nano.specs", "--specs=nosys.specs", "-nostartfiles", *map(str, sources), "-o", str(elf), "-lm"],
        cwd=build)
    log = build / "costs.log"
    status, _ = qemu_run(elf, log)
    assert status == 0, status
    counts, phase, previous = [0] * (len(COST_PHASES) + 1), -1, None
    pattern = re.compile(r"^Trace .*\] (\S+)$")
    with open(log) as handle:
        for line in handle:
            match = pattern.match(line.rstrip("\n"))
            if not match:
                continue
            symbol = match.group(1)
            if symbol == "fg_mark":
                if previous != "fg_mark":
                    phase += 1
            elif 0 <= phase < len(counts) and symbol != "main":  # the calibrator's own, not the harness loop
                counts[phase] += 1
            previous = symbol
    log.unlink()
    per = {name: counts[k] / (samples if name.startswith("float") else samples_double)
           for k, name in enumerate(COST_PHASES)}
    usage = stack_usage(build)
    prefix = f"{plan.name}_calibrator"

    def frame(name: str) -> int:
        return usage.get(name, 0)  # 0: inlined into its caller

    reference = max(frame(f"{station}_reference"), frame(f"{station}_rate_axes"))
    reference_f = max(frame(f"{station}_reference_f"), frame(f"{station}_rate_axes_f"))
    stack = {
        "add_sample_f": frame(f"{prefix}_add_sample_f") + max(
            frame("static_reference") + frame("motion") + reference, frame("references_f") + reference_f),
        "solve_f": frame(f"{prefix}_solve_f") + frame("solve_sums") + frame("sums_entry"),
        "add_sample": frame(f"{prefix}_add_sample") + frame("references") + frame("motion") + reference,
        "solve": frame(f"{prefix}_solve") + frame("solve_sums") + frame("sums_entry"),
    }
    return {"instructions": per, "stack": stack}
