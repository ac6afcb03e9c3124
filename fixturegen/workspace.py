"""A workspace: a folder with a `fixturegen.toml` at its root, the engineer's own repository.

    # fixturegen.toml
    [workspace]
    fixtures = "fixtures"     # turntables, fixtures, stations, plans, truth files (default fixtures/)
    generated = "generated"   # where `fixturegen generate` writes and `check` compares (default generated/)

Commands find it from the current folder upwards, or take `--workspace DIR`. Paths in the file are
relative to the folder that holds it; paths on the command line stay relative to the current folder.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from .errors import FixtureError, Location

FILENAME = "fixturegen.toml"
#: The keys of [workspace] and their defaults.
DEFAULTS = {"fixtures": "fixtures", "generated": "generated"}
#: Kinds of YAML document, by the folder role that `verify`, `generate` and `check` look for.
_KIND = re.compile(r"^kind:\s*['\"]?(\w+)['\"]?\s*(#.*)?$", re.MULTILINE)

TEMPLATE = '''# fixturegen workspace (https://pypi.org/project/fixturegen/). Paths are relative to this file.
[workspace]
# Turntables, fixtures, stations, plans and truth files.
fixtures = "fixtures"
# Where `fixturegen generate` writes the C, numpy and CasADi code; `fixturegen check` proves it fresh.
generated = "generated"
'''


@dataclass(frozen=True)
class Workspace:
    root: Path
    fixtures: Path
    generated: Path

    def documents(self, *kinds: str) -> list[Path]:
        """YAML files below the fixtures folder whose `kind:` is one of `kinds`, sorted by path."""
        return documents_below(self.fixtures, kinds)


#: How much of a file documents_below reads for its `kind:` line: a YAML file's size limit
#: (model.bounded_yaml.MAX_YAML_BYTES), so that a huge file under the root costs no more than that.
_KIND_SEARCH_BYTES = 1_000_000


def documents_below(root: Path, kinds) -> list[Path]:
    """YAML files below `root` whose top-level `kind:` line names one of `kinds`, sorted by path.

    Only the `kind:` line is read, so that a broken file elsewhere does not stop the search; a file
    that cannot be read as text is not a document of any kind."""
    found = []
    for path in sorted(Path(root).rglob("*.yaml")):
        if not path.is_file():  # a FIFO or device named *.yaml would block or never end
            continue
        try:
            with open(path, "rb") as handle:  # bounded: a larger file is refused when it is loaded
                text = handle.read(_KIND_SEARCH_BYTES).decode("utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        match = _KIND.search(text)
        if match and match.group(1) in kinds:
            found.append(path)
    return found


def load_workspace(root: str | Path) -> Workspace:
    """The workspace whose `fixturegen.toml` is in folder `root`."""
    root = Path(root)
    config = root / FILENAME
    if not config.is_file():
        problem = f"no {FILENAME} in this folder" if root.is_dir() else "no such folder"
        raise FixtureError(Location(str(root)), problem,
                           "give the root folder of a workspace (`fixturegen init DIR` makes one)")
    if sys.version_info >= (3, 11):  # imported here: the CLI's parser reads this module's names at every start
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(config.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise FixtureError(Location(str(config)), f"not UTF-8 text ({error.reason})", "save it as UTF-8") from None
    except tomllib.TOMLDecodeError as error:
        place = re.search(r"\(at line (\d+), column (\d+)\)", str(error))
        line, column = (int(place.group(1)), int(place.group(2))) if place else (0, 0)
        problem = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(error))
        raise FixtureError(Location(str(config), line, column), f"not valid TOML: {problem}",
                           "see https://toml.io; e.g. fixtures = \"fixtures\"") from None
    unknown = sorted(set(data) - {"workspace"})
    if unknown:
        raise FixtureError(Location(str(config), field=unknown[0]), f"unknown table or key {unknown[0]!r}",
                           "the file has one table, [workspace]")
    table = data.get("workspace", {})
    if not isinstance(table, dict):
        raise FixtureError(Location(str(config), field="workspace"), "is not a table", "write it as [workspace]")
    for key, value in table.items():
        if key not in DEFAULTS:
            raise FixtureError(Location(str(config), field=f"workspace.{key}"), f"unknown key {key!r}",
                               f"valid keys: {', '.join(DEFAULTS)}")
        if not isinstance(value, str) or not value.strip():
            raise FixtureError(Location(str(config), field=f"workspace.{key}"), f"{value!r} is not a folder path",
                               f'a path relative to {FILENAME}, e.g. {key} = "{DEFAULTS[key]}"')
    folders = {key: root / table.get(key, default) for key, default in DEFAULTS.items()}
    return Workspace(root, folders["fixtures"], folders["generated"])


def find_workspace(start: str | Path | None = None) -> Workspace | None:
    """The workspace that holds `start` (default: the current folder), searching upwards; None outside one."""
    here = Path(start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / FILENAME).is_file():
            return load_workspace(folder)
    return None


def relative(path: Path) -> Path:
    """`path` as the user would type it: relative to the current folder where it lies below it."""
    try:
        return Path(path).resolve().relative_to(Path.cwd())
    except ValueError:
        return Path(path)


# --- fixturegen init -------------------------------------------------------------------------------

#: The shipped example files of each example, relative to the examples folder (the repository's
#: fixtures/): a station with its turntable and fixture, the plans that name it, their truth files.
EXAMPLES = {
    "flat": ("turntables/two_axis.yaml", "fixtures/flat.yaml", "stations/flat.yaml", "plans/standard_flat.yaml",
             "plans/paper_flat_tilt_0_90.yaml", "truth/industrial.yaml", "truth/paper_flat_azimuth.yaml",
             "truth/paper_flat_table_azimuth.yaml"),
    "special45": ("turntables/two_axis.yaml", "fixtures/special45.yaml", "stations/special45.yaml",
                  "plans/paper_special45.yaml", "plans/standard_special45.yaml",
                  "plans/two_mountings_special45.yaml", "truth/paper_special45.yaml", "truth/paper_special45_k2.yaml",
                  "truth/two_mountings_special45.yaml"),
    "flat_nonorthogonal": ("turntables/two_axis_nonorthogonal.yaml", "fixtures/flat.yaml",
                           "stations/flat_nonorthogonal.yaml"),
}
EXAMPLE_CHOICES = (*EXAMPLES, "all")


def example_files(example: str) -> list[str]:
    """The example files of `example` ('flat', 'special45' or 'all'), relative paths in sorted order."""
    names = list(EXAMPLES) if example == "all" else [example]
    return sorted({path for name in names for path in EXAMPLES[name]})


#: The workspace guide's name in a folder that has a README.md of its own.
GUIDE_BESIDE_README = "FIXTUREGEN.md"


def init_workspace(target: str | Path, example: str = "all") -> list[Path]:
    """Write a workspace into `target`: fixturegen.toml, the example files under fixtures/, a README on
    what to edit first and a CI example. Returns the files written.

    `target` is a new folder, or an existing one (the engineer's repository, `.` included) that holds
    none of these files: init never overwrites, and refuses naming the files that are in the way; a
    README.md of the folder's own is kept, and the guide written as GUIDE_BESIDE_README instead. A new
    folder is filled privately and renamed into place (atomic.replace_folder); into an existing one the
    files are written as one set (atomic.write_files_as_one). An error leaves nothing behind."""
    import jinja2

    from . import __version__, resources
    from .atomic import replace_folder, write_files_as_one

    target = Path(target)
    if example not in EXAMPLE_CHOICES:
        raise FixtureError(Location("--example"), f"unknown example {example!r}",
                           f"valid: {', '.join(EXAMPLE_CHOICES)}")
    if target.exists() and not target.is_dir():
        raise FixtureError(Location(str(target)), "is a file; fixturegen init writes into a folder",
                           "give a new folder name, or an existing folder")
    files = {"fixturegen.toml": TEMPLATE}
    for relative in example_files(example):
        files[f"fixtures/{relative}"] = (resources.examples_dir() / relative).read_text(encoding="utf-8")
    environment = jinja2.Environment(loader=jinja2.FileSystemLoader(str(resources.templates_dir() / "workspace")),
                                     keep_trailing_newline=True, undefined=jinja2.StrictUndefined)
    context = {"version": __version__, "examples": list(EXAMPLES) if example == "all" else [example]}
    for name, template in (("README.md", "README.md.j2"), ("ci/fixturegen-check.sh", "ci.sh.j2"),
                           (".github/workflows/fixturegen.yml", "github-workflow.yml.j2")):
        files[name] = environment.get_template(template).render(**context)

    def write_into(folder: Path) -> None:
        write_files_as_one({folder / relative: text for relative, text in files.items()})
        (folder / "ci" / "fixturegen-check.sh").chmod(0o755)

    if not target.exists():
        replace_folder(target, write_into, option="DIR")
    else:
        if os.path.lexists(target / "README.md"):  # a repository's own README stays; the guide goes beside it
            files[GUIDE_BESIDE_README] = files.pop("README.md")
        in_the_way = sorted(relative for relative in files if os.path.lexists(target / relative))
        if in_the_way:
            shown = ", ".join(in_the_way[:5]) + (f", ... ({len(in_the_way)} files)" if len(in_the_way) > 5 else "")
            raise FixtureError(Location(str(target)), f"already holds {shown}; fixturegen init does not overwrite",
                               "move them away first, or give a new folder name")
        write_into(target)
    return [target / relative for relative in sorted(files)]
