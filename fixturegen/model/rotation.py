"""One elementary passive rotation, as a chain in a YAML file lists it (docs/conventions.md):
the model's building block, which derivation/chain.py composes and simplifies."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import sympy as sp

from ..attitude import elementary_from
from ..errors import Location


@dataclass(frozen=True)
class Rotation:
    """One elementary passive rotation of the frame about a coordinate axis by an angle (rad)."""

    axis: str
    angle: sp.Expr
    location: Location | None = field(default=None, compare=False)

    def matrix(self) -> sp.Matrix:
        return elementary(self.axis, self.angle)

    def inverse(self) -> "Rotation":
        return replace(self, angle=-self.angle)

    def subs(self, values: dict) -> "Rotation":
        return replace(self, angle=sp.sympify(self.angle).subs(values))

    def __str__(self) -> str:
        return f"R{self.axis}({sp.sstr(self.angle)})"


def elementary(axis: str, angle: sp.Expr) -> sp.Matrix:
    """The passive rotation matrix about `axis` by `angle` (sympy, exact)."""
    c, s = sp.cos(angle), sp.sin(angle)
    return elementary_from(axis, c, s, sp.Matrix)
