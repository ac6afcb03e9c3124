"""The package layout shows the pipeline: every import runs downwards through the stages, so a
maintainer finds each stage in its folder and no stage depends on a later one."""

from __future__ import annotations

import ast
from pathlib import Path

import fixturegen

PACKAGE = Path(fixturegen.__file__).parent
#: The stages, bottom up; a module may import its own stage and the ones below it.
STAGES = ["ground", "model", "derivation", "codegen", "calibration", "navigation", "paper", "api", "cli"]
GROUND = {"errors", "atomic", "hashing", "units", "earth", "attitude", "quadrature", "resources", "workspace", "figures",
          "__init__"}


def stage_of(module: str) -> str:
    """fixturegen.model.plan -> calibration; fixturegen.errors -> ground."""
    parts = module.split(".")[1:]
    if not parts or parts[0] in GROUND:
        return "ground"
    return parts[0]


def imports_of(path: Path, root: Path = PACKAGE) -> list[tuple[int, str]]:
    """(line, absolute module) of every fixturegen import in a file, at any depth (lazy imports too)."""
    module = "fixturegen." + ".".join(path.relative_to(root).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    package = package.removesuffix(".__init__")
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("fixturegen"):
                names = [target + "." + a.name for a in node.names] if target == "fixturegen" else [target]
                found += [(node.lineno, name) for name in names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("fixturegen")]
    return found


def upward_imports(root: Path) -> list[str]:
    upwards = []
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root)
        if relative.as_posix() == "__init__.py":
            continue  # the package's lazy API table names the modules it re-exports
        own = "api" if relative.as_posix() == "api.py" else stage_of("fixturegen." + ".".join(relative.with_suffix("").parts))
        for line, target in imports_of(path, root):
            theirs = "api" if target == "fixturegen.api" else stage_of(target)
            if target.split(".")[-1] == "__version__":
                theirs = "ground"
            if STAGES.index(theirs) > STAGES.index(own):
                upwards.append(f"{relative}:{line} ({own}) imports {target} ({theirs})")
    return upwards


def test_every_import_runs_downwards_through_the_stages():
    upwards = upward_imports(PACKAGE)
    assert not upwards, "\n".join(upwards)


def test_each_stage_is_a_sub_package_with_a_docstring():
    for stage in STAGES[1:7]:
        init = PACKAGE / stage / "__init__.py"
        assert init.is_file(), stage
        assert ast.get_docstring(ast.parse(init.read_text())), f"{stage}/__init__.py says what the stage holds"
    flat = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert set(flat) <= GROUND | {"api"}, f"modules outside a stage: {sorted(set(flat) - GROUND - {'api'})}"


def test_the_check_sees_an_upward_import(tmp_path):
    """The check itself can fail: a model module importing the estimator is reported."""
    fake = tmp_path / "fixturegen"
    (fake / "model").mkdir(parents=True)
    (fake / "model" / "bad.py").write_text("from ..calibration.estimator import calibrate\n")
    assert upward_imports(fake) == ["model/bad.py:1 (model) imports fixturegen.calibration.estimator (calibration)"]
