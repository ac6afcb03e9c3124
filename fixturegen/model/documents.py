"""The YAML model: turntables, fixtures and stations, parsed with line numbers and validated.

Three kinds of document (docs/fixture-format.md): a *turntable* (chain C_N^T over `tilt` and `A`),
a *fixture* (chain T -> B over `index` and deviations, optional correction chain from B) and a
*station* (turntable + fixture + site + table azimuth). Structure is checked against the JSON
Schemas in `fixturegen/model/schema/`; meaning (units, symbols, names, references) is checked here.
Every error names the file, line, column and field, and what would be valid.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Union

import jsonschema
import referencing
import sympy as sp
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.scalarstring import DoubleQuotedScalarString, SingleQuotedScalarString

from .. import earth, resources
from ..hashing import source_hash
from ..workspace import documents_below, relative
from .bounded_yaml import read_yaml
from .rotation import Rotation
from ..errors import FixtureError, Location
from .expr import (ACCELERATION_UNITS, ANGLE_UNITS, CONSTANTS, FUNCTIONS, LENGTH_UNITS, parse_angle, parse_literal,
                   parse_number)
from .symbols import AZIMUTH, INDEX, RESERVED_NAMES, TILT
from ..units import valid_units

KINDS = ("turntable", "fixture", "station")
#: Most rotations in one chain (real fixtures use under ten; derivation time grows with each one).
MAX_CHAIN_ROTATIONS = 100
#: Most deviations of one fixture (the paper's have one or two).
MAX_DEVIATIONS = 200


# --- the documents ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Deviation:
    """A measured deviation angle of a fixture (radians, exact), with its 1-sigma uncertainty."""

    name: str
    symbol: sp.Symbol
    value: sp.Expr
    sigma: sp.Expr
    range: tuple[sp.Expr, sp.Expr]
    sign_convention: str
    description: str
    location: Location


@dataclass(frozen=True)
class Invariant:
    """A property a file declares about its matrices, checked by `fixturegen verify`."""

    name: str
    description: str
    matrix: str | None
    independent_of: tuple[str, ...] = ()
    equals: tuple[tuple[sp.Expr, ...], ...] | None = None
    zero: str | None = None
    at: dict[sp.Symbol, sp.Expr] = field(default_factory=dict)
    location: Location | None = None
    deviation: str | None = None  # with axis_in and axis: the deviation's first-order rotation axis
    axis_in: str | None = None
    axis: tuple[sp.Expr, ...] | None = None


class _Measured:
    """The measured values of a document's `deviations`, by symbol."""

    def measured(self) -> dict[sp.Symbol, sp.Expr]:
        return {d.symbol: d.value for d in self.deviations}


@dataclass(frozen=True)
class Turntable(_Measured):
    """A turntable: chain N -> T over `tilt`, `A` and the table's own deviations (axis errors)."""

    name: str
    description: str
    chain: tuple[Rotation, ...]
    path: Path
    sources: tuple[Path, ...]
    kind: str = "turntable"
    deviations: tuple[Deviation, ...] = ()
    invariants: tuple[Invariant, ...] = ()

    def symbols(self) -> dict[str, sp.Symbol]:
        """Names an expression in this file may use: `tilt`, `A` and the table's deviations."""
        return {"tilt": TILT, "A": AZIMUTH, **{d.name: d.symbol for d in self.deviations}}


@dataclass(frozen=True)
class Fixture(_Measured):
    name: str
    description: str
    chain: tuple[Rotation, ...]
    correction: tuple[Rotation, ...]
    deviations: tuple[Deviation, ...]
    invariants: tuple[Invariant, ...]
    path: Path
    sources: tuple[Path, ...]
    kind: str = "fixture"

    def symbols(self) -> dict[str, sp.Symbol]:
        """Names an expression in this file may use: `index` and the deviations."""
        return {"index": INDEX, **{d.name: d.symbol for d in self.deviations}}


@dataclass(frozen=True)
class Site:
    name: str
    description: str
    latitude: sp.Expr  # rad, exact
    longitude: sp.Expr | None
    height: sp.Expr  # m
    g_measured: sp.Expr | None  # m/s^2
    #: False: calibration references leave the earth rate out (the site's azimuth is unknown; docs/calibration.md).
    earth_rate: bool = True

    @property
    def g(self) -> float:
        """Local gravity: the measured value when given, else WGS-84 normal gravity (conventions.md)."""
        if self.g_measured is not None:
            return float(self.g_measured)
        return float(earth.normal_gravity(float(self.latitude), float(self.height)))


@dataclass(frozen=True)
class Station(_Measured):
    name: str
    description: str
    turntable: Turntable
    fixture: Fixture
    site: Site
    azimuth: sp.Expr
    azimuth_sigma: sp.Expr
    invariants: tuple[Invariant, ...]
    path: Path
    sources: tuple[Path, ...]
    kind: str = "station"
    base: tuple[Rotation, ...] = ()  # N -> the turntable's base: site-level errors such as the table's level
    own_deviations: tuple[Deviation, ...] = ()  # the deviations the station file declares

    @property
    def deviations(self) -> tuple[Deviation, ...]:
        """Every deviation of the station, in the order of the generated functions' arguments:
        the turntable's, the station's own, then the fixture's."""
        return self.turntable.deviations + self.own_deviations + self.fixture.deviations

    def symbols(self) -> dict[str, sp.Symbol]:
        return {"tilt": TILT, "A": AZIMUTH, "index": INDEX, **{d.name: d.symbol for d in self.deviations}}

    def source_hash(self) -> str:
        return source_hash(self.sources)

    @property
    def models_earth_rate(self) -> bool:
        """Whether calibration references include the earth rate: not when the site says `earth_rate: false`,
        nor when the azimuth is unknown (sigma of EARTH_RATE_AZIMUTH_SIGMA or more: the earth rate's horizontal
        part could point anywhere)."""
        return self.earth_rate_omission is None

    @property
    def earth_rate_omission(self) -> str | None:
        """Why calibration references leave out the earth rate, in words for a report; None when they include it."""
        if not self.site.earth_rate:
            return "the station's site says `earth_rate: false`"
        if float(self.azimuth_sigma) >= EARTH_RATE_AZIMUTH_SIGMA:
            return (f"the station's azimuth sigma ({math.degrees(float(self.azimuth_sigma)):.3g} deg) leaves its "
                    "direction unknown")
        return None


#: An azimuth this uncertain (rad, 30 deg) leaves the earth rate's horizontal direction unknown.
EARTH_RATE_AZIMUTH_SIGMA = math.pi / 6

Document = Union[Turntable, Fixture, Station]


# --- reading YAML with positions ----------------------------------------------------------------

class _Node:
    """A YAML mapping with its file, for locating fields and values in error messages."""

    def __init__(self, data: CommentedMap, path: Path, field_path: str = ""):
        self.data = data
        self.path = path
        self.field_path = field_path

    def field_name(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.field_path}[{key}]"
        return f"{self.field_path}.{key}" if self.field_path else key

    def key_location(self, key: str) -> Location:
        line, column = self.data.lc.key(key)
        return Location(self.path, line + 1, column + 1, self.field_name(key))

    def value_location(self, key: str | int) -> Location:
        if isinstance(self.data, CommentedSeq):
            line, column = self.data.lc.item(key)
        else:
            line, column = self.data.lc.value(key)
        value = self.data[key]
        quoted = isinstance(value, (DoubleQuotedScalarString, SingleQuotedScalarString))
        return Location(self.path, line + 1, column + 1 + int(quoted), self.field_name(key))

    def here(self) -> Location:
        return Location(self.path, self.data.lc.line + 1, self.data.lc.col + 1, self.field_path)

    def child(self, key: str | int) -> "_Node":
        return _Node(self.data[key], self.path, self.field_name(key))

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)


def _read_yaml(path: Path, referenced_from: Location | None, kinds: tuple[str, ...] = KINDS,
               valid: str | None = None) -> CommentedMap:
    """The file's YAML mapping; `valid`: what the file should start with (default: its kind and name)."""
    data = read_yaml(path, referenced_from)
    if not isinstance(data, CommentedMap):
        raise FixtureError(Location(path, 1, 1), "the file is not a YAML mapping",
                           valid or f"start with 'kind: {'|'.join(kinds)}' and 'name: ...'")
    return data


@lru_cache(maxsize=None)
def _validator(kind: str) -> jsonschema.Draft202012Validator:
    registered = []
    for schema_file in sorted(resources.schema_dir().glob("*.json")):
        schema = json.loads(schema_file.read_text())
        registered.append((schema["$id"], referencing.Resource.from_contents(schema)))
    registry = referencing.Registry().with_resources(registered)
    schema = json.loads((resources.schema_dir() / f"{kind}.json").read_text())
    return jsonschema.Draft202012Validator(schema, registry=registry)


def _schema_error(error: jsonschema.ValidationError, root: _Node) -> FixtureError:
    """Turn a JSON-Schema error into `file:line:col: field: problem; what would be valid`."""
    node, keys = root, list(error.absolute_path)
    for key in keys[:-1]:
        node = node.child(key)
    last = keys[-1] if keys else None
    target = node.child(last) if last is not None and isinstance(node.data[last], (CommentedMap, CommentedSeq)) \
        else None
    where = (target.here() if target is not None else node.value_location(last)) if last is not None else node.here()
    schema, validator = error.schema, error.validator
    if validator == "additionalProperties":
        container = target or node
        allowed = sorted(schema.get("properties", {}))
        unknown = [k for k in container.data if k not in allowed]
        return _unknown_key(container, unknown[0], allowed)
    if validator == "required":
        container = target or node
        # Without `properties` (a branch of a oneOf) every given key may be valid: none is taken for a typo.
        allowed = schema.get("properties") or list(container.data)
        return _missing_keys(container, schema.get("required", []), allowed, others=bool(schema.get("properties")))
    if "propertyNames" in error.relative_schema_path:
        container = target or node
        bad = [k for k in container.data if k not in ("x", "y", "z")]
        location = container.key_location(bad[0]) if bad else container.here()
        return FixtureError(location, f"unknown axis {bad[0] if bad else error.instance!r}",
                            "valid axes: x, y, z (write '- z: index')")
    if validator == "minItems" and error.instance == []:
        return FixtureError(where, "empty list", "list at least one rotation, e.g. '- z: index'"
                            if keys and keys[-1] in ("chain", "correction") else "give at least one item")
    if validator in ("minProperties", "maxProperties") and "rotation" in json.dumps(schema.get("description", "")):
        return FixtureError(where, "a rotation needs exactly one axis", "write one list item per rotation: '- x: tilt'")
    if validator == "const":
        return FixtureError(where, f"{error.instance!r} is not valid here", f"expected {schema['const']!r}")
    if validator == "enum":
        return FixtureError(where, f"{error.instance!r} is not valid here",
                            f"valid: {', '.join(map(str, schema['enum']))}")
    if validator == "type":
        wanted = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        return FixtureError(where, f"expected {' or '.join(wanted)}, got {_yaml_type(error.instance)}",
                            schema.get("description", f"give a {wanted[0]}"))
    if validator == "pattern":
        return FixtureError(where, f"{error.instance!r} is not a valid name", schema.get("description", ""))
    if validator == "oneOf" and "invariants" not in keys and error.context:
        # One of several forms (e.g. a column map's `tests:`): a mistyped key first (no form fits it), else
        # the error of the form that came closest.
        container, allowed = target or node, schema.get("properties")
        unknown = [k for k in container.data if k not in allowed] if allowed and isinstance(container.data, dict) else []
        if unknown:
            return _unknown_key(container, unknown[0], list(allowed))
        return _schema_error(jsonschema.exceptions.best_match(error.context), root)
    if validator == "oneOf":
        return FixtureError(where, "an invariant needs exactly one check",
                            "give 'matrix' with 'independent_of' or with 'equals', or give 'zero' (with 'at'), "
                            "or 'deviation' with 'axis_in' and 'axis'")
    return FixtureError(where, error.message, schema.get("description", ""))


_MISSING_KEY_HINTS = {"value": "give the measured value with a unit, e.g. 'value: 0.268 deg'",
                      "sigma": "give the 1-sigma uncertainty with a unit, e.g. 'sigma: 5 arcsec'",
                      "sign_convention": "say in words which way is positive"}


def _missing_keys(container: _Node, required, allowed, hints: dict[str, str] | None = None,
                  others: bool = False) -> FixtureError:
    """Every `required` key the mapping lacks, in that order, each with the key of the mapping that is not in
    `allowed` and was probably mistyped for it: `missing key 'sample_rate' -- did you mean the key 'sample_rat'
    at line 12?`. All of them in one message, so that a second missing key does not hide the typo of the first.
    `hints`: what to write for a missing key without a typo (default: _MISSING_KEY_HINTS, else 'add KEY:').
    `others`: also name the mapping's other keys not in `allowed` (`unknown key 'descripton' at line 7 -- did
    you mean 'description'?`), which the missing keys' error, standing first, would hide."""
    unknown = [k for k in container.data if k not in allowed]
    problems, valid = [], []
    for missing in (k for k in required if k not in container.data):
        typo = next((k for k in unknown if difflib.get_close_matches(str(k), [missing], n=1, cutoff=0.6)), None)
        if typo is None:
            problems.append(f"missing key {missing!r}")
            valid.append({**_MISSING_KEY_HINTS, **(hints or {})}.get(missing, f"add '{missing}:'"))
            continue
        unknown.remove(typo)
        problems.append(f"missing key {missing!r} -- did you mean the key {typo!r} at line "
                        f"{container.key_location(typo).line}?")
        valid.append(f"rename '{typo}:' to '{missing}:'")
    if others and unknown:
        absent = [k for k in allowed if k not in container.data]  # a key already given is not what was meant
        for key in unknown:
            close = difflib.get_close_matches(str(key), absent, n=1, cutoff=0.6)
            problems.append(f"unknown key {key!r} at line {container.key_location(key).line}"
                            + (f" -- did you mean {close[0]!r}?" if close else ""))
        valid.append(f"valid keys here: {', '.join(sorted(allowed))}")
    return FixtureError(container.here(), "; ".join(problems), "; ".join(valid))


def _unknown_key(container: _Node, key: Any, allowed: list[str]) -> FixtureError:
    """`unknown key 'valeu'; did you mean 'value'?` when a valid key is close, else the valid keys."""
    absent = [k for k in allowed if k not in container.data]  # a key already given is not what was meant
    close = difflib.get_close_matches(str(key), absent, n=1, cutoff=0.6)
    if close:
        return FixtureError(container.key_location(key), f"unknown key {key!r}; did you mean {close[0]!r}?",
                            f"valid keys here: {', '.join(allowed)}")
    return FixtureError(container.key_location(key), f"unknown key {key!r}", f"valid keys here: {', '.join(allowed)}")


def _yaml_type(value: Any) -> str:
    """The JSON-Schema word for a loaded YAML value (not ruamel's class names such as ScalarFloat)."""
    if isinstance(value, bool):
        return "boolean"
    if value is None:
        return "null"
    for kind, word in ((int, "integer"), (float, "number"), (str, "string"), (dict, "object"), (list, "array")):
        if isinstance(value, kind):
            return word
    return type(value).__name__


def _validate(kind: str, root: _Node) -> None:
    errors = list(_validator(kind).iter_errors(root.data))
    if not errors:
        return
    # Report the error that stands first in the file, deepest first where two share a place.
    found = [_schema_error(e, root) for e in errors]
    found.sort(key=lambda e: (e.location.line, e.location.column) if e.location else (0, 0))
    raise found[0]


# --- meaning -----------------------------------------------------------------------------------

def _chain(node: _Node, key: str, symbols: dict[str, sp.Symbol]) -> tuple[Rotation, ...]:
    chain_node = node.child(key)
    _check_count(chain_node, MAX_CHAIN_ROTATIONS, "rotations", "describe the fixture with fewer elementary rotations")
    rotations = []
    for i in range(len(chain_node.data)):
        item = chain_node.child(i)
        (axis, text), = item.data.items()
        location = item.value_location(axis)
        rotations.append(Rotation(axis, parse_angle(text, symbols, location), location))
    return tuple(rotations)


def _numeric_angle(node: _Node, key: str | int, what: str) -> sp.Expr:
    """A plain angle value with a unit (no symbols): deviation values, sigmas, latitude."""
    location = node.value_location(key)
    text = node.data[key]
    if isinstance(text, str) and re.search(r"[A-Za-z_]", text):
        words = [w for w in re.findall(r"[A-Za-z_][A-Za-z_0-9]*", text) if w not in ANGLE_UNITS and w not in CONSTANTS]
        if words:
            problem = (f"{what} {text!r} has the unit {words[0]!r}, not an angle unit" if len(words) == 1
                       and re.fullmatch(r"\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*[A-Za-z_][A-Za-z_0-9/^]*\s*", text)
                       else f"{what} {text!r} is not a number")
            raise FixtureError(location, problem,
                               f"write a number with an angle unit ({valid_units('angle')}), e.g. '0.268 deg'")
    return parse_angle(text, {}, location)


def _quantity(node: _Node, key: str, units: dict[str, sp.Expr], kind: str, example: str) -> sp.Expr:
    return parse_quantity(str(node.data[key]), units, kind, example, node.value_location(key))


def parse_quantity(text: str, units: dict[str, sp.Expr], kind: str, example: str, location: Location) -> sp.Expr:
    """A number with a unit of `kind` (`1200 m`, `9.7965 m/s^2`), exact, in SI."""
    text = text.strip()
    match = re.fullmatch(r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)", text)
    if not match:
        raise FixtureError(location, f"{text!r} is not a number with a unit", f"e.g. {example!r}")
    number, unit = match.groups()
    if not unit:
        raise FixtureError(location, f"{kind} without unit: {text!r}", f"valid units: {valid_units(kind)}")
    if unit not in units:
        raise FixtureError(location, f"unknown unit {unit!r}", f"valid {kind} units: {valid_units(kind)}")
    return parse_literal(number, location) * units[unit]


def _check_name(node: _Node, key: str, seen: dict[str, Location], what: str) -> str:
    name = node.data[key]
    location = node.value_location(key)
    if name in RESERVED_NAMES or name in ANGLE_UNITS or name in FUNCTIONS:
        raise FixtureError(location, f"{what} name {name!r} is reserved",
                           f"choose a name other than {', '.join(sorted(RESERVED_NAMES | set(ANGLE_UNITS) | set(FUNCTIONS)))}")
    if name in seen:
        raise FixtureError(location, f"duplicate {what} name {name!r} (first at line {seen[name].line})",
                           f"give every {what} its own name")
    seen[name] = location
    return name


def _check_count(node: _Node, limit: int, what: str, valid: str) -> None:
    """A list of at most `limit` items (docs/fixture-format.md, limits): bounded derivation time."""
    if len(node.data) > limit:
        raise FixtureError(node.here(), f"{len(node.data)} {what}, more than the limit of {limit}",
                           f"{valid} (docs/fixture-format.md, limits)")


def _deviations(root: _Node) -> tuple[Deviation, ...]:
    if "deviations" not in root.data:
        return ()
    seen: dict[str, Location] = {}
    deviations = []
    node = root.child("deviations")
    _check_count(node, MAX_DEVIATIONS, "deviations", "model the largest deviations only")
    for i in range(len(node.data)):
        item = node.child(i)
        name = _check_name(item, "name", seen, "deviation")
        value = _numeric_angle(item, "value", f"deviation {name!r} value")
        sigma = _numeric_angle(item, "sigma", f"deviation {name!r} sigma")
        if sigma < 0:
            raise FixtureError(item.value_location("sigma"), "negative uncertainty", "give sigma >= 0")
        if "range" in item.data:
            ranges = item.child("range")
            lo, hi = (_numeric_angle(ranges, k, f"deviation {name!r} range") for k in (0, 1))
            if not lo < hi:
                raise FixtureError(ranges.here(), "range must be [low, high] with low < high", "e.g. [-1 deg, 1 deg]")
        else:  # the measured value and three sigma either side of zero
            half = abs(value) + 3 * sigma
            lo, hi = (-half, half) if half != 0 else (-sp.pi / 180, sp.pi / 180)
        deviations.append(Deviation(name, sp.Symbol(name, real=True), value, sigma, (lo, hi),
                                    str(item.get("sign_convention")), str(item.get("description", "")),
                                    item.here()))
    return tuple(deviations)


_OUTPUT_ELEMENT = re.compile(r"^(?P<name>f_B|w_B|C_[A-Z]_[A-Z])\[(?P<i>[0-2])\](?:\[(?P<j>[0-2])\])?$")


def _is_output_element(name: str, two_indices: bool, matrices: tuple[str, ...]) -> bool:
    """`f_B[i]`, `w_B[i]` (stations only) or `M[i][j]` with M a matrix derived for this kind of file."""
    if name in ("f_B", "w_B"):
        return not two_indices and "C_N_X" in matrices
    return two_indices and name in matrices


def _invariants(root: _Node, symbols: dict[str, sp.Symbol], matrices: tuple[str, ...]) -> tuple[Invariant, ...]:
    if "invariants" not in root.data:
        return ()
    node = root.child("invariants")
    seen: dict[str, Location] = {}
    result = []
    for i in range(len(node.data)):
        item = node.child(i)
        name = str(item.data["name"])
        if name in seen:
            raise FixtureError(item.value_location("name"), f"duplicate invariant name {name!r}",
                               "give every invariant its own name")
        seen[name] = item.value_location("name")
        matrix = item.get("matrix")
        if matrix is not None and matrix not in matrices:
            raise FixtureError(item.value_location("matrix"), f"matrix {matrix!r} is not derived for this file",
                               f"valid here: {', '.join(matrices)}")
        independent = tuple(item.get("independent_of") or ())
        for j, var in enumerate(independent):
            if var not in symbols and var not in ("tilt", "A", "lat", "g"):
                raise FixtureError(item.child("independent_of").value_location(j), f"undefined symbol {var!r}",
                                   f"defined here: {', '.join(sorted(symbols))}")
        equals = None
        if "equals" in item.data:
            rows = item.child("equals")
            equals = tuple(tuple(parse_number(rows.child(r).data[c], symbols, rows.child(r).value_location(c))
                                 for c in range(3)) for r in range(3))
        zero = item.get("zero")
        if zero is not None:
            match = _OUTPUT_ELEMENT.match(str(zero))
            if not match or not _is_output_element(match["name"], match["j"] is not None, matrices):
                outputs = "f_B[i], w_B[i] or " if "C_N_X" in matrices else ""
                raise FixtureError(item.value_location("zero"), f"{zero!r} is not an output element here",
                                   f"write {outputs}M[i][j] with M one of {', '.join(matrices)}, i, j in 0..2")
        deviation = item.get("deviation")
        axis = None
        if deviation is not None:
            if deviation not in symbols or deviation in ("index", "tilt", "A"):
                names = [n for n in symbols if n not in ("index", "tilt", "A")]
                raise FixtureError(item.value_location("deviation"), f"{deviation!r} is not a deviation here",
                                   f"deviations here: {', '.join(names) or 'none'}")
            allowed = ["B", "T"] if "C_T_B" in matrices else ["T"]  # a turntable file has no body frame
            if item.data["axis_in"] not in allowed:
                raise FixtureError(item.value_location("axis_in"), f"frame {item.data['axis_in']!r} is not "
                                   "derived for this file", f"valid here: {', '.join(allowed)}")
            elements = item.child("axis")
            axis = tuple(parse_number(elements.data[k], symbols, elements.value_location(k)) for k in range(3))
        at = {}
        if "at" in item.data:
            at_node = item.child("at")
            for var in at_node.data:
                if var not in symbols:
                    raise FixtureError(at_node.key_location(var), f"undefined symbol {var!r}",
                                       f"defined here: {', '.join(sorted(symbols))}")
                at[symbols[var]] = parse_angle(at_node.data[var], {}, at_node.value_location(var))
        result.append(Invariant(name, str(item.get("description", "")), matrix, independent, equals,
                                zero, at, item.here(), deviation, item.get("axis_in"), axis))
    return tuple(result)


FIXTURE_MATRICES = ("C_T_B", "C_B_T", "C_T_X", "C_X_T", "C_B_X", "C_X_B")
STATION_MATRICES = FIXTURE_MATRICES + ("C_N_T", "C_T_N", "C_N_X", "C_X_N")


TURNTABLE_MATRICES = ("C_N_T", "C_T_N")


def _load_turntable(root: _Node, path: Path, sources: tuple[Path, ...]) -> Turntable:
    deviations = _deviations(root)
    symbols = {"tilt": TILT, "A": AZIMUTH, **{d.name: d.symbol for d in deviations}}
    chain = _chain(root, "chain", symbols)
    invariants = _invariants(root, symbols, TURNTABLE_MATRICES)
    return Turntable(root.data["name"], str(root.get("description", "")), chain, path, sources,
                     deviations=deviations, invariants=invariants)


def deviation_name_clash(*owners: Turntable | Fixture | Station) -> tuple[Deviation, str, Deviation, str] | None:
    """The first deviation whose name an earlier owner's deviation already has, as (deviation, its owner, the
    earlier deviation, its owner), owners written like "fixture 'flat'"; None when every name is distinct. A
    station's own deviations count as the station's (`own_deviations`), not the turntable's and fixture's."""
    seen: dict[str, tuple[Deviation, str]] = {}
    for owner in owners:
        label = f"{owner.kind} {owner.name!r}"
        for deviation in (owner.own_deviations if owner.kind == "station" else owner.deviations):
            if deviation.name in seen:
                return (deviation, label) + seen[deviation.name]
            seen[deviation.name] = (deviation, label)
    return None


def _unique_names(turntable: Turntable, station: Station, fixture: Fixture) -> None:
    """A deviation name means one angle in a station: the turntable's, the station's and the fixture's
    deviations must have different names (one symbol each in the derivation)."""
    clash = deviation_name_clash(turntable, station, fixture)
    if clash is not None:
        deviation, owner, first, first_owner = clash
        raise FixtureError(deviation.location, f"deviation {deviation.name!r} of {owner} has the name of a deviation "
                           f"of {first_owner} (at {first.location}): one name cannot stand for two angles",
                           f"rename one of them in its file ({deviation.location.path} or {first.location.path}); "
                           "the turntable's, the station's and the fixture's deviations need distinct names")


def _check_deviations_used(deviations: tuple[Deviation, ...], rotations: tuple[Rotation, ...]) -> None:
    """A deviation no rotation uses is a mistake (a typo in a chain, a forgotten rotation): its value
    would be reported and calibrated against but change nothing."""
    used = set().union(*(r.angle.free_symbols for r in rotations)) if rotations else set()
    for deviation in deviations:
        if deviation.symbol not in used:
            raise FixtureError(deviation.location, f"deviation {deviation.name!r} is used by no rotation",
                               f"use it in a chain or correction angle (e.g. 'z: index + {deviation.name}') "
                               "or remove it")


def _load_fixture(root: _Node, path: Path, sources: tuple[Path, ...]) -> Fixture:
    deviations = _deviations(root)
    symbols = {"index": INDEX, **{d.name: d.symbol for d in deviations}}
    chain = _chain(root, "chain", symbols)
    correction = _chain(root, "correction", symbols) if "correction" in root.data else ()
    _check_deviations_used(deviations, chain + correction)
    invariants = _invariants(root, {**symbols, "tilt": TILT, "A": AZIMUTH}, FIXTURE_MATRICES)
    return Fixture(root.data["name"], str(root.get("description", "")), chain, correction, deviations,
                   invariants, path, sources)


def _reference(root: _Node, key: str, kind: str, stack: tuple[Path, ...]) -> Document:
    location = root.value_location(key)
    target = (root.path.parent / str(root.data[key])).resolve()
    if target in stack:
        cycle = " -> ".join(p.name for p in stack + (target,))
        raise FixtureError(location, f"circular reference: {cycle}", f"refer to a {kind} file, not back up the chain")
    document = _load(target, location, stack)
    if document.kind != kind:
        raise FixtureError(location, f"{root.data[key]!r} is a {document.kind} file", f"refer to a {kind} file")
    return document


def _load_station(root: _Node, path: Path, stack: tuple[Path, ...]) -> Station:
    turntable = _reference(root, "turntable", "turntable", stack)
    fixture = _reference(root, "fixture", "fixture", stack)
    site_node = root.child("site")
    latitude = _numeric_angle(site_node, "latitude", "latitude")
    if not -sp.pi / 2 <= latitude <= sp.pi / 2:
        raise FixtureError(site_node.value_location("latitude"), "latitude out of range", "between -90 deg and 90 deg")
    longitude = _numeric_angle(site_node, "longitude", "longitude") if "longitude" in site_node.data else None
    height = _quantity(site_node, "height", LENGTH_UNITS, "length", "1200 m")
    g = _quantity(site_node, "g", ACCELERATION_UNITS, "acceleration", "9.7965 m/s^2") if "g" in site_node.data \
        else None
    if g is not None and not 9.7 < g < 9.9:
        raise FixtureError(site_node.value_location("g"), f"gravity {float(g)} m/s^2 is not a value on earth",
                           "give local gravity in m/s^2, between 9.7 and 9.9")
    site = Site(str(site_node.data["name"]), str(site_node.get("description", "")), latitude, longitude, height, g,
                bool(site_node.get("earth_rate", True)))
    azimuth_node = root.child("azimuth")
    azimuth = _numeric_angle(azimuth_node, "value", "azimuth")
    azimuth_sigma = _numeric_angle(azimuth_node, "sigma", "azimuth sigma")
    own = _deviations(root)
    base = _chain(root, "base", {d.name: d.symbol for d in own}) if "base" in root.data else ()
    station = Station(root.data["name"], str(root.get("description", "")), turntable, fixture, site, azimuth,
                      azimuth_sigma, (), path, (path,) + turntable.sources + fixture.sources, base=base,
                      own_deviations=own)
    _unique_names(turntable, station, fixture)
    invariants = _invariants(root, station.symbols(), STATION_MATRICES)
    return dataclasses.replace(station, invariants=invariants)


def _load(path: Path, referenced_from: Location | None, stack: tuple[Path, ...]) -> Document:
    path = Path(path).resolve() if referenced_from is not None else Path(path)
    data = _read_yaml(path, referenced_from)
    root = _Node(data, _display(path))
    kind = data.get("kind")
    if kind not in KINDS:
        location = root.value_location("kind") if "kind" in data else root.here()
        if kind in ("plan", "truth"):  # real files, read by other commands
            use = ("give it to 'fixturegen simulate' or 'fixturegen calibrate'" if kind == "plan"
                   else "give it to 'fixturegen simulate --truth'")
            raise FixtureError(location, f"a {kind} file is not a turntable, fixture or station",
                               f"{use}; verify its station file")
        if "kind" not in data:  # no kind yet, so any key may be its typo
            raise _missing_keys(root, ["kind"], (), {"kind": f"valid kinds: {', '.join(KINDS)}"})
        raise FixtureError(location, f"unknown document kind {kind!r}" if kind else "missing key 'kind'",
                           f"valid kinds: {', '.join(KINDS)}")
    _validate(kind, root)
    sources = (path,)
    if kind == "turntable":
        return _load_turntable(root, path, sources)
    if kind == "fixture":
        return _load_fixture(root, path, sources)
    return _load_station(root, path, stack + (Path(path).resolve(),))


def _display(path: Path) -> Path:
    """The path as the user would type it: relative to the working directory when inside it."""
    return relative(path)


def load(path: str | Path) -> Document:
    """Load and check a turntable, fixture or station file. Raises FixtureError on bad input."""
    return _load(Path(path), None, ())


def load_station(path: str | Path) -> Station:
    document = load(path)
    if document.kind != "station":
        raise FixtureError(Location(path), f"this is a {document.kind} file", "give a station file")
    return document


def find_stations(root: str | Path) -> list[Path]:
    """Every station file below `root`, sorted by path so that runs are deterministic."""
    return documents_below(Path(root), ("station",))
