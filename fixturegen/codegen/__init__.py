"""Code generation: embedded C, numpy and CasADi functions of each station, from one set of
expressions (spec.py) through Jinja2 templates (templates/ at the repository root, shipped in the
package as fixturegen.templates; fixturegen/resources.py).

    generate(stations, out_dir)   render every station and write `out_dir/<station>/` atomically
    check(stations, out_dir)      re-derive, re-verify, render in memory and compare with out_dir

Output is deterministic: the same sources give byte-identical files on any machine (sorted
angles, canonical CSE order, numbered temporaries, paths relative to the sources' common folder,
no dates, no machine names).
"""

from __future__ import annotations

import difflib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import jinja2
import sympy as sp

from .. import __version__
from .. import resources
from ..atomic import folder_lock, replace_folder
from ..derivation.derive import OMEGA, StationDerivation, derive_station
from ..errors import FixtureError, Location
from ..model.documents import find_stations, load_station
from .backends import BACKENDS, PythonBackend
from .accuracy import reference_float_bound
from .calibrator import calibrator_files, plans_of, unsupported
from .printer import digits17, lower
from .spec import station_functions



def _environment() -> jinja2.Environment:
    environment = jinja2.Environment(loader=jinja2.FileSystemLoader(str(resources.templates_dir())), trim_blocks=True,
                                     lstrip_blocks=True, keep_trailing_newline=True,
                                     undefined=jinja2.StrictUndefined, autoescape=False)
    environment.filters["rstrip"] = lambda text: str(text).rstrip()
    return environment


def _source_names(sd: StationDerivation) -> list[str]:
    """Source paths relative to their common folder: the same text on every machine and cwd."""
    paths = [Path(p).resolve() for p in sd.station.sources]
    root = Path(os.path.commonpath([str(p.parent) for p in paths]))
    return [p.relative_to(root).as_posix() for p in paths]


def _check_identifier(sd: StationDerivation) -> None:
    name = sd.station.name
    if not name.isidentifier() or not name.isascii():
        raise FixtureError(Location(sd.station.path), f"station name {name!r} is not a C identifier",
                           "use letters, digits and underscores, starting with a letter")


def generator_hash() -> str:
    """SHA-256 of what besides the sources makes the generated files: fixturegen's version and its
    templates. In every file's header, so that `check` sees a new version or an edited template."""
    import hashlib

    return hashlib.sha256(f"fixturegen {__version__}\ntemplates {resources.templates_hash()}\n".encode()).hexdigest()


def freshness_hash(sd: StationDerivation) -> str:
    """SHA-256 of everything a station's generated files are made from: its YAML sources, the templates
    and the fixturegen version (the key of the in-memory numpy functions' cache, reference.py)."""
    import hashlib

    return hashlib.sha256(f"{sd.station.source_hash()} {generator_hash()}".encode()).hexdigest()


def station_context(sd: StationDerivation) -> dict:
    """Everything the templates see for one station (backends add their printed bodies)."""
    _check_identifier(sd)
    name = sd.station.name
    functions = []
    for spec in station_functions(sd):
        full = f"{name}_{spec.name}"
        functions.append({"spec": spec, "model": lower(spec), "full_name": full, "FULL_NAME": full.upper()})
    info = {
        "version": __version__, "station": name, "source_hash": sd.station.source_hash(),
        "generator_hash": generator_hash(),
        "sources": _source_names(sd),
        "closed_forms": [("C_B^X", str(sd.fixture.simple["C_B_X"])), ("C_N^X", str(sd.simple["C_N_X"]))],
        "omega": digits17(OMEGA), "functions": functions,
    }
    nominal = sd.nominal_values()
    example = {"A": digits17(nominal[sd.inputs[2]]), "lat": digits17(nominal[sd.inputs[3]]),
               "g": digits17(sp.sympify(nominal[sd.inputs[4]])),
               "deviations": [(d.name, digits17(nominal[d])) for d in sd.deviation_symbols]}
    return {"station": name, "PREFIX": name.upper(), "info": info, "functions": functions,
            "deviations": [d.name for d in sd.deviation_symbols], "example": example,
            "float_bound": reference_float_bound(sd).text(float(nominal[sd.inputs[4]]))}


def _metadata(context: dict) -> str:
    def argument(a):
        entry = {"name": a.name, "shape": list(a.shape), "size": a.size, "unit": a.unit, "doc": a.doc}
        if a.element_names:
            entry["elements"] = list(a.element_names)
        return entry

    info = context["info"]
    data = {
        "station": context["station"], "fixturegen_version": info["version"], "source_hash": info["source_hash"],
        "generator_hash": info["generator_hash"],
        "sources": info["sources"], "closed_forms": dict(info["closed_forms"]),
        "layout": "matrices row-major; deviations in the order listed",
        "functions": [{"name": f["full_name"], "summary": f["spec"].summary,
                       "inputs": [argument(a) for a in f["spec"].inputs],
                       "outputs": [argument(a) for a in f["spec"].outputs],
                       "ops": {"total": f["model"].ops.total, **vars(f["model"].ops)},
                       "sin_cos_pairs": f["model"].trig_pairs, "distinct_angles": f["model"].distinct_angles}
                      for f in context["functions"]],
    }
    return json.dumps(data, indent=2, sort_keys=False) + "\n"


def render_station(sd: StationDerivation, plans: Sequence = ()) -> dict[str, bytes]:
    """Every generated file of a station: path relative to `out_dir/<station>/` -> bytes.

    `plans`: the plans of this station (calibrator.plans_of) whose calibrators to render too
    (`calibrator/<plan>/`); plans that calibrator.unsupported rejects are left out.
    """
    environment = _environment()
    context = station_context(sd)

    def render(template: str, ctx: dict, **extra) -> str:
        return environment.get_template(template).render(**ctx, **extra)

    files: dict[str, bytes] = {"metadata.json": _metadata(context).encode()}
    for backend in BACKENDS:
        for path, content in backend.files(context, render).items():
            files[path] = content.encode("utf-8") if isinstance(content, str) else content
    for plan in plans:
        if unsupported(plan) is None:
            for path, content in calibrator_files(plan, {**context, "derivation": sd}, render).items():
                files[path] = content.encode("utf-8")
    return dict(sorted(files.items()))


def numpy_module_source(sd: StationDerivation) -> str:
    """The text of the station's generated numpy module (`python/<station>.py`), rendered in memory:
    what simulate and calibrate evaluate (reference.py), whether or not generated/ exists."""
    environment = _environment()
    context = station_context(sd)
    files = PythonBackend().files(context, lambda template, ctx, **extra:
                                  environment.get_template(template).render(**ctx, **extra))
    return files[f"{PythonBackend.folder}/{sd.station.name}.py"]


def resolve_stations(names: list, root: str | Path | None) -> list[Path]:
    """Station files from paths or station names (looked up below `root`); every station below `root`
    if none is named. Looking a name up loads the other stations; one that does not load is passed over,
    so a broken file does not stop work on an unrelated station."""
    if not names:
        return find_stations(root)
    found = []
    for name in names:
        path = Path(name)
        if path.is_file():
            found.append(path)
            continue
        if path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
            raise FixtureError(Location(str(name)), "file not found", "give an existing station file or a station name")
        if root is None:
            raise FixtureError(Location(str(name)), f"no station file {str(name)!r}",
                               "give a station file path: outside a workspace, names cannot be looked up")
        available, broken = {}, []
        for candidate in find_stations(root):
            try:
                available.setdefault(load_station(candidate).name, []).append(candidate)
            except FixtureError as error:
                broken.append(error)
        if str(name) not in available:
            unread = f"; {len(broken)} station file(s) do not load, e.g. {broken[0].format()}" if broken else ""
            raise FixtureError(Location(str(name)), f"no station file or station named {str(name)!r} below {root}"
                               + unread, f"give a station file or one of: {', '.join(sorted(available)) or '(none)'}")
        found.extend(available[str(name)])
    return found


# --- writing, atomically ------------------------------------------------------------------------

def write_station(out_dir: Path, station: str, files: dict[str, bytes]) -> None:
    """Write `out_dir/<station>/` as one set: an interruption leaves the previous files intact.

    All files go to a private temporary folder beside it first (fsynced), which then replaces the
    station folder by rename (atomic.replace_folder), which removes the leftovers of killed runs first.
    Hold `folder_lock(out_dir)` around it where other runs may write the same folder (generate does).
    """
    def fill(folder: Path) -> None:
        for relative, content in files.items():
            path = folder / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "wb") as handle:
                handle.write(content)
                handle.flush()
                os.fsync(handle.fileno())

    replace_folder(Path(out_dir) / station, fill)


def generate(stations: list[Path], out_dir: Path, plans_root: str | Path | None = None,
             skipped: list | None = None) -> list[tuple[str, int]]:
    """Render every station first (nothing is written if any fails), then write each one.

    With `plans_root`, every plan below it that names a station gets its calibrator too; with a
    `skipped` list, plans that do not load are collected there instead of stopping the run."""
    rendered = []
    for path in stations:
        station = load_station(path)
        sd = derive_station(station)
        plans = plans_of(station, plans_root, skipped) if plans_root is not None else []
        rendered.append((sd.station.name, render_station(sd, plans)))
    with folder_lock(out_dir):  # concurrent runs into one folder write one after the other
        for name, files in rendered:
            write_station(Path(out_dir), name, files)
    return [(name, len(files)) for name, files in rendered]


# --- checking -----------------------------------------------------------------------------------

@dataclass
class CheckResult:
    station: str
    verified: bool
    verify_text: str
    missing: list[str] = field(default_factory=list)
    extra: list[str] = field(default_factory=list)
    changed: dict[str, str] = field(default_factory=dict)  # path -> diff summary

    @property
    def fresh(self) -> bool:
        return not (self.missing or self.extra or self.changed)

    @property
    def ok(self) -> bool:
        return self.verified and self.fresh

    def text(self) -> str:
        if self.ok:
            return f"{self.station}: fresh, all properties hold"
        lines = [f"{self.station}: " + ", ".join(
            part for part in ("" if self.verified else "a property FAILS", "" if self.fresh else "STALE") if part)]
        if not self.verified:
            lines.append(self.verify_text)
        lines += [f"  missing: {p}" for p in self.missing]
        lines += [f"  not generated any more: {p}" for p in self.extra]
        for path, summary in self.changed.items():
            lines.append(f"  changed: {path}")
            lines += ["    " + line for line in summary.splitlines()]
        if not self.fresh:
            lines.append("  run `fixturegen generate` and commit generated/")
        return "\n".join(lines)


def _diff_summary(old: bytes, new: bytes, path: str, limit: int = 12) -> str:
    try:
        old_text, new_text = old.decode("utf-8"), new.decode("utf-8")
    except UnicodeDecodeError:
        return f"binary, {len(old)} bytes on disk, {len(new)} bytes generated"
    diff = list(difflib.unified_diff(old_text.splitlines(), new_text.splitlines(), f"{path} (on disk)",
                                     f"{path} (generated)", lineterm="", n=0))
    changed = sum(1 for line in diff[2:] if line[:1] in "+-" and not line.startswith(("+++", "---")))
    shown = diff[2:2 + limit]
    more = len(diff) - 2 - len(shown)
    return "\n".join([f"{changed} line(s) differ", *shown] + ([f"... {more} more diff line(s)"] if more > 0 else []))


def check_station(sd: StationDerivation, out_dir: Path, points: int = 100, plans: Sequence = ()) -> CheckResult:
    from ..derivation.verify import verify

    report = verify(sd, points=points)
    files = render_station(sd, plans)
    folder = Path(out_dir) / sd.station.name
    result = CheckResult(sd.station.name, report.holds, report.text())
    on_disk = {p.relative_to(folder).as_posix() for p in folder.rglob("*")
               if p.is_file() and "__pycache__" not in p.parts} if folder.is_dir() else set()
    result.missing = sorted(set(files) - on_disk)
    result.extra = sorted(on_disk - set(files))
    for path in sorted(set(files) & on_disk):
        old = (folder / path).read_bytes()
        if old != files[path]:
            result.changed[path] = _diff_summary(old, files[path], path)
    return result


def check(stations: list[Path], out_dir: Path, points: int = 100, plans_root: str | Path | None = None,
          skipped: list | None = None) -> tuple[bool, list[str]]:
    """Check every station (and the calibrators of its plans below `plans_root`)."""
    lines, ok = [], True
    for path in stations:
        station = load_station(path)
        plans = plans_of(station, plans_root, skipped) if plans_root is not None else []
        derivation = derive_station(station)
        with folder_lock(out_dir, shared=True):  # not while a generate swaps the folders
            result = check_station(derivation, out_dir, points, plans)
        ok &= result.ok
        lines.append(result.text())
    return ok, lines


def orphan_folders(out_dir: Path, stations: list[str]) -> list[str]:
    """Folders of `out_dir` that no station generates (a station renamed or removed)."""
    if not Path(out_dir).is_dir():
        return []
    return sorted(p.name for p in Path(out_dir).iterdir() if p.is_dir() and p.name not in stations
                  and not p.name.startswith("."))
