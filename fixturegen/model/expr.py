"""Expressions people type into files: angles with units, and matrix elements.

A small recursive-descent parser rather than `sympy.sympify`, for three reasons: it checks
dimensions (an angle needs a unit, `sin` needs an angle, a matrix element is a pure number), it
knows the column of every token for error messages, and it never evaluates arbitrary Python.

Grammar::

    expr    := term (("+" | "-") term)*
    term    := factor (("*" | "/") factor)*
    factor  := unary (("^" | "**") INTEGER)?
    unary   := ("+" | "-") unary | primary
    primary := NUMBER UNIT? | NAME | FUNC "(" expr ")" | "(" expr ")" UNIT?

Numbers are kept exact (`90.268` is the rational 90268/1000), so `45 deg` is exactly pi/4.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Mapping

import sympy as sp

from ..errors import FixtureError, Location
from ..units import ANGLE_UNITS, valid_units

ANGLE, NUMBER = 1, 0  # dimensions: an angle, or a pure number

#: Functions allowed in expressions, with the dimension each argument needs.
FUNCTIONS: dict[str, tuple[Callable[[sp.Expr], sp.Expr], int]] = {
    "sin": (sp.sin, ANGLE),
    "cos": (sp.cos, ANGLE),
    "tan": (sp.tan, ANGLE),
    "sqrt": (sp.sqrt, NUMBER),
}

_TOKEN = re.compile(
    r"\s*(?:(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^()]))"
)


@dataclass(frozen=True)
class Token:
    kind: str  # "number", "name", "op" or "end"
    text: str
    column: int  # 0-based offset in the expression string


def _tokenize(text: str, location: Location) -> list[Token]:
    tokens, pos = [], 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        match = _TOKEN.match(text, pos)
        if match is None:
            bad = pos + len(text[pos:]) - len(text[pos:].lstrip())
            raise FixtureError(location.shifted(bad), f"unexpected character {text[bad]!r} in {text!r}",
                               "write numbers with units, names, + - * / ^ and parentheses")
        kind = match.lastgroup
        tokens.append(Token(kind, match.group(kind), match.start(kind)))
        pos = match.end()
    tokens.append(Token("end", "", len(text)))
    return tokens


@dataclass
class Typed:
    """A parsed sub-expression with its dimension and the column where it starts."""

    value: sp.Expr
    dim: int
    column: int
    bare_number: bool = False  # a literal number without unit (for the "angle without unit" error)


class _Parser:
    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol], location: Location):
        self.text = text
        self.symbols = symbols
        self.location = location
        self.tokens = _tokenize(text, location)
        self.pos = 0

    # -- helpers -------------------------------------------------------------------------------
    def peek(self) -> Token:
        return self.tokens[self.pos]

    def take(self) -> Token:
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def fail(self, column: int, problem: str, valid: str) -> FixtureError:
        return FixtureError(self.location.shifted(column), problem, valid)

    def no_unit(self, node: Typed) -> FixtureError:
        return self.fail(node.column, f"angle without unit in {self.text!r}",
                         f"give the number a unit ({valid_units('angle')}), e.g. '45 deg'")

    def need(self, node: Typed, dim: int, what: str) -> None:
        if node.dim == dim:
            return
        if dim == ANGLE and node.dim == NUMBER:
            raise self.no_unit(node) if node.bare_number else self.fail(
                node.column, f"{what} needs an angle in {self.text!r}", "use an angle with a unit or a name")
        raise self.fail(node.column, f"{what} needs a pure number, got an angle in {self.text!r}",
                        "angles go inside sin, cos or tan")

    # -- grammar -------------------------------------------------------------------------------
    def parse(self, want: int) -> sp.Expr:
        node = self.expr()
        end = self.peek()
        if end.kind != "end":
            raise self.fail(end.column, f"unexpected {end.text!r} in {self.text!r}",
                            "join terms with + - * /")
        self.need(node, want, "this field")
        return node.value

    def expr(self) -> Typed:
        left = self.term()
        while self.peek().text in ("+", "-"):
            op = self.take()
            right = self.term()
            if left.dim != right.dim:
                number = left if left.dim == NUMBER else right
                if number.bare_number:
                    raise self.no_unit(number)
                raise self.fail(op.column, f"cannot add an angle and a pure number in {self.text!r}",
                                "give every term of a sum the same kind")
            value = left.value + right.value if op.text == "+" else left.value - right.value
            left = Typed(value, left.dim, left.column)
        return left

    def term(self) -> Typed:
        left = self.factor()
        while self.peek().text in ("*", "/"):
            op = self.take()
            right = self.factor()
            dim = left.dim + right.dim if op.text == "*" else left.dim - right.dim
            if dim not in (ANGLE, NUMBER):
                raise self.fail(op.column, f"{'product' if op.text == '*' else 'quotient'} of angles is "
                                f"not an angle in {self.text!r}", "multiply an angle only by pure numbers")
            value = left.value * right.value if op.text == "*" else left.value / right.value
            left = Typed(value, dim, left.column)
        return left

    def factor(self) -> Typed:
        base = self.unary()
        if self.peek().text in ("^", "**"):
            op = self.take()
            exponent = self.take()
            if exponent.kind != "number" or not exponent.text.isdigit():
                raise self.fail(exponent.column, f"exponent must be a whole number in {self.text!r}",
                                "e.g. sin(a)^2")
            if base.dim != NUMBER:
                raise self.fail(op.column, f"power of an angle in {self.text!r}", "raise only pure numbers")
            base = Typed(base.value ** int(exponent.text), NUMBER, base.column)
        return base

    def unary(self) -> Typed:
        if self.peek().text in ("+", "-"):
            op = self.take()
            inner = self.unary()
            return Typed(-inner.value if op.text == "-" else inner.value, inner.dim, op.column,
                         inner.bare_number)
        return self.primary()

    def unit_after(self, node: Typed) -> Typed:
        token = self.peek()
        if token.kind != "name" or token.text in self.symbols or token.text in FUNCTIONS:
            if token.kind == "name":
                raise self.fail(token.column, f"missing '*' before {token.text!r} in {self.text!r}",
                                f"write e.g. 2*{token.text}")
            return node
        self.take()
        if token.text not in ANGLE_UNITS:
            raise self.fail(token.column, f"unknown unit {token.text!r} in {self.text!r}",
                            f"valid angle units: {valid_units('angle')}")
        if node.dim != NUMBER:
            raise self.fail(token.column, f"unit {token.text!r} after an angle in {self.text!r}",
                            "give units to numbers only")
        return Typed(node.value * ANGLE_UNITS[token.text], ANGLE, node.column)

    def primary(self) -> Typed:
        token = self.take()
        if token.kind == "number":
            return self.unit_after(Typed(sp.Rational(token.text), NUMBER, token.column, bare_number=True))
        if token.kind == "name":
            if token.text in FUNCTIONS:
                func, arg_dim = FUNCTIONS[token.text]
                self.expect("(", f"after {token.text}")
                arg = self.expr()
                self.expect(")", f"to close {token.text}(")
                self.need(arg, arg_dim, f"{token.text}()")
                return Typed(func(arg.value), NUMBER, token.column)
            if token.text in self.symbols:
                return Typed(self.symbols[token.text], ANGLE, token.column)
            if token.text in ANGLE_UNITS:
                raise self.fail(token.column, f"unit {token.text!r} without a number in {self.text!r}",
                                f"write e.g. '1 {token.text}'")
            known = ", ".join(sorted(self.symbols)) or "none"
            raise self.fail(token.column, f"undefined symbol {token.text!r} in {self.text!r}",
                            f"defined here: {known}")
        if token.text == "(":
            inner = self.expr()
            self.expect(")", "to close '('")
            return self.unit_after(Typed(inner.value, inner.dim, token.column, inner.bare_number))
        what = "end of expression" if token.kind == "end" else repr(token.text)
        raise self.fail(token.column, f"unexpected {what} in {self.text!r}",
                        "an angle such as '45 deg', a name, or a parenthesised expression")

    def expect(self, text: str, why: str) -> None:
        token = self.take()
        if token.text != text:
            raise self.fail(token.column, f"expected {text!r} {why} in {self.text!r}", "check the parentheses")


def _as_text(value: object, location: Location, what: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise FixtureError(location, f"{what} must be a string such as '45 deg', got {type(value).__name__}",
                           "write an angle with a unit")
    return str(value)


def parse_angle(value: object, symbols: Mapping[str, sp.Symbol], location: Location) -> sp.Expr:
    """An angle expression (radians, exact) over the given symbols; needs units on numbers."""
    return _Parser(_as_text(value, location, "an angle"), symbols, location).parse(ANGLE)


def parse_number(value: object, symbols: Mapping[str, sp.Symbol], location: Location) -> sp.Expr:
    """A dimensionless expression such as a matrix element: `sqrt(2)/2*sin(alpha2)`, `cos(45 deg)`."""
    return _Parser(_as_text(value, location, "a matrix element"), symbols, location).parse(NUMBER)
