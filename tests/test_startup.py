"""Start-up stays light: `fixturegen --help`, `--version` and argument errors import none of the heavy
libraries; a command imports them when it runs (benchmarks/bench_startup.py measures the CPU time)."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("numpy", "sympy", "casadi", "matplotlib", "jinja2", "mpmath", "numba", "pyarrow")


def modules_loaded_by(*cli_args: str) -> set:
    """The top-level modules in sys.modules after `fixturegen ARGS` ran in a fresh interpreter."""
    script = ("import sys\nfrom fixturegen.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
              "print('MODULES', ' '.join(sorted({name.split('.')[0] for name in sys.modules})))")
    done = subprocess.run([sys.executable, "-c", script, *cli_args], capture_output=True, text=True, check=True)
    # --help prints text of its own (which names numpy): only the last line lists the modules
    marker, *names = done.stdout.splitlines()[-1].split()
    assert marker == "MODULES"
    return set(names)


def test_help_and_version_import_no_heavy_library():
    for args in (["--help"], ["--version"], ["verify", "--help"], ["calibrate"]):
        loaded = modules_loaded_by(*args)
        assert not loaded & set(HEAVY), (args, sorted(loaded & set(HEAVY)))


def test_a_command_still_imports_what_it_needs(tmp_path):
    missing = tmp_path / "absent.yaml"
    # verify of a missing file fails with a bad-input message, after importing sympy for the derivation
    assert "sympy" in modules_loaded_by("verify", str(missing))
