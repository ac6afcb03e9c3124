"""Reading the YAML files people write (plans, truth files) with positions, for every document kind.

The turntable/fixture/station loader in `model.py` owns the machinery (ruamel round-trip loading with
line numbers, JSON-Schema validation, `file:line:col` errors); this module gives it a public name for
the other document kinds and adds what they need beyond angles: quantities with units of time,
frequency, rate and the engineering units of sensor errors.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

from ruamel.yaml.comments import CommentedMap

from ..errors import FixtureError, Location
from .documents import _display, _missing_keys, _Node, _numeric_angle, _read_yaml, _validate

Node = _Node
numeric_angle = _numeric_angle
validate = _validate
display_path = _display

_NUMBER_UNIT = re.compile(r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*")


def read_document(path: str | Path, kind: str, referenced_from: Location | None = None) -> Node:
    """Load a YAML file of the given kind and validate it against `schema/<kind>.json`."""
    path = Path(path)
    data = _read_yaml(path, referenced_from, (kind,))
    root = Node(data, _display(path))
    if "kind" not in data:  # no kind yet, so any key may be its typo
        raise _missing_keys(root, ["kind"], (), {"kind": f"start the file with 'kind: {kind}'"})
    if data.get("kind") != kind:
        found = data.get("kind")
        raise FixtureError(root.value_location("kind"), f"this is a {found!r} file, not a {kind} file" if found
                           else "missing key 'kind'", f"start the file with 'kind: {kind}'")
    _validate(kind, root)
    return root


def quantity(node: Node, key: str | int, units: Mapping[str, float], what: str, example: str) -> float:
    """A number with a unit from `units` (name -> factor to SI), as an SI float.

    Bare numbers are errors, as for angles (conventions.md): a duration of `60` could be seconds or
    minutes, a noise density of `0.03` any of four units.
    """
    location = node.value_location(key)
    value = node.data[key]
    text = str(value).strip()
    match = _NUMBER_UNIT.fullmatch(text)
    if isinstance(value, bool) or not match:
        raise FixtureError(location, f"{what} {text!r} is not a number with a unit", f"e.g. {example!r}")
    number, unit = match.groups()
    names = ", ".join(units)
    if not unit:
        raise FixtureError(location, f"{what} without unit: {text!r}", f"valid units: {names}")
    if unit not in units:
        raise FixtureError(location, f"unknown unit {unit!r} for {what}", f"valid units: {names}")
    return float(number) * units[unit]


def quantity_vector(node: Node, key: str, units: Mapping[str, float], what: str, example: str) -> list[float]:
    """Three quantities written as a YAML list, e.g. `[300 ug, -150 ug, 80 ug]`."""
    items = node.child(key)
    return [quantity(items, i, units, f"{what}[{i}]", example) for i in range(len(items.data))]


def quantity_matrix(node: Node, key: str, units: Mapping[str, float], what: str, example: str) -> list[list[float]]:
    """A 3x3 matrix of quantities, written as three rows of three."""
    rows = node.child(key)
    return [[quantity(rows.child(r), c, units, f"{what}[{r}][{c}]", example) for c in range(3)] for r in range(3)]


__all__ = ["Node", "CommentedMap", "read_document", "quantity", "quantity_vector", "quantity_matrix",
           "numeric_angle", "validate", "display_path"]
