"""Expressions people type into files: angles with units, and matrix elements.

A small recursive-descent parser rather than `sympy.sympify`, for three reasons: it checks
dimensions (an angle needs a unit, `sin` needs an angle, a matrix element is a pure number), it
knows the column of every token for error messages, and it never evaluates arbitrary Python.

Grammar::

    expr    := term (("+" | "-") term)*
    term    := factor UNIT? (("*" | "/") factor UNIT?)*
    factor  := unary (("^" | "**") INTEGER)?
    unary   := ("+" | "-")* primary
    primary := NUMBER (UNIT NUMBER UNIT ...)? | "pi" | NAME | FUNC "(" expr ")" | "(" expr ")"

A unit applies to the product or quotient of pure numbers before it (`pi/4 rad`, `1/3 deg`), or to
the factor before it when an angle precedes (`alpha + 2*30 arcsec`). Units are the names of
`ANGLE_UNITS` (units.ANGLE_FACTORS) or the signs `°`, `'` and `"` (also `′`, `″`); a Unicode minus `−` is a minus.
Degrees-minutes-seconds are plain numbers with descending units: `89 deg 59 arcmin 30 arcsec`,
`89°59'30"`; a sign in front applies to the whole angle.

Numbers are kept exact (`90.268` is the rational 90268/1000), so `45 deg` is exactly pi/4.

Limits (docs/fixture-format.md, "Expression limits") are checked on the text before anything is
evaluated, so that hostile input ends in a clear error in milliseconds rather than a RecursionError
or a number with a billion digits.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Mapping

import sympy as sp

from ..errors import FixtureError, Location
from ..units import ACCELERATION_FACTORS, ANGLE_FACTORS, ANGLE_UNIT_SIGNS, LENGTH_FACTORS, valid_units


def _exact(factors: dict) -> dict[str, sp.Expr]:
    """units' exact factors (rational, power of pi) as sympy numbers."""
    return {name: sp.Rational(rational.numerator, rational.denominator) * sp.pi ** power
            for name, (rational, power) in factors.items()}


#: Exact factors to SI of the units files use: radians, metres, m/s^2.
ANGLE_UNITS: dict[str, sp.Expr] = _exact(ANGLE_FACTORS)
LENGTH_UNITS: dict[str, sp.Expr] = _exact(LENGTH_FACTORS)
ACCELERATION_UNITS: dict[str, sp.Expr] = _exact(ACCELERATION_FACTORS)

ANGLE, NUMBER = 1, 0  # dimensions: an angle, or a pure number

#: Functions allowed in expressions, with the dimension each argument needs.
FUNCTIONS: dict[str, tuple[Callable[[sp.Expr], sp.Expr], int]] = {
    "sin": (sp.sin, ANGLE),
    "cos": (sp.cos, ANGLE),
    "tan": (sp.tan, ANGLE),
    "sqrt": (sp.sqrt, NUMBER),
}

#: Named constants: pure numbers.
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "π": sp.pi}

# --- limits (checked before evaluating) ----------------------------------------------------------
#: Characters in one expression.
MAX_LENGTH = 1000
#: Nesting of parentheses and function calls, and signs in a row.
MAX_DEPTH = 50
#: Significant digits of one number.
MAX_DIGITS = 40
#: Decimal exponent of a number written with `e`: 1e-300 .. 1e300 (what a double holds).
MAX_EXPONENT = 300
#: Whole-number exponent of `^`.
MAX_POWER = 64
#: Size of any exact number the expression makes, in bits (about 1e-300 .. 1e300, as a double).
MAX_BITS = 997

#: Degrees-minutes-seconds: the units in the order they may follow one another, with the limit of
#: every part after the first (minutes and seconds are below 60).
DMS_ORDER = ("deg", "arcmin", "arcsec")

_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(
    rf"\s*(?:(?P<number>{_NUMBER})|(?P<name>[A-Za-z_][A-Za-z_0-9]*|π)"
    rf"|(?P<unit>[{''.join(ANGLE_UNIT_SIGNS)}])|(?P<op>\*\*|[-+*/^()]))"
)
_NUMBER_PARTS = re.compile(r"(?P<mantissa>\d+\.?\d*|\.\d+)(?:[eE](?P<exponent>[-+]?\d+))?")
_MINUS_SIGNS = str.maketrans({"\u2212": "-"})  # the typographic minus, one character for one


@dataclass(frozen=True)
class Token:
    kind: str  # "number", "name", "unit", "op" or "end"
    text: str
    column: int  # 0-based offset in the expression string

    @property
    def unit(self) -> str | None:
        """The angle unit this token names, if any (`°` is `deg`)."""
        if self.kind == "unit":
            return ANGLE_UNIT_SIGNS[self.text]
        return self.text if self.kind == "name" and self.text in ANGLE_UNITS else None


def _fail(location: Location, column: int, problem: str, valid: str) -> FixtureError:
    return FixtureError(location.shifted(column), problem, valid)


def check_limits(text: str, location: Location) -> None:
    """The expression limits, on the text alone: nesting, numbers, length. Linear time, in C loops."""
    signs = re.search(rf"[-+](?:\s*[-+]){{{MAX_DEPTH}}}", text)
    if signs:
        raise _fail(location, signs.end() - 1, "expression nested too deeply (signs in a row)",
                    f"at most {MAX_DEPTH} levels; write the expression more simply")
    parens = [m.start() for m in re.finditer(r"[()]", text)]
    depth = 0
    for column in parens:
        depth += 1 if text[column] == "(" else -1
        if depth > MAX_DEPTH:
            raise _fail(location, column, "expression nested too deeply (parentheses and function calls)",
                        f"at most {MAX_DEPTH} levels; write the expression more simply")
    if len(text) > MAX_LENGTH:
        long_number = re.search(rf"\d{{{MAX_DIGITS + 1},}}", text)  # the more helpful message, if it applies
        if long_number:
            check_number(re.compile(_NUMBER).match(text, long_number.start()).group(), location, long_number.start())
        raise _fail(location, 0, f"expression of {len(text)} characters is too long",
                    f"at most {MAX_LENGTH} characters")
    for match in re.finditer(_NUMBER, text):
        check_number(match.group(), location, match.start())


def check_number(text: str, location: Location, column: int = 0) -> None:
    """A number literal within MAX_DIGITS significant digits and exponent +-MAX_EXPONENT."""
    parts = _NUMBER_PARTS.fullmatch(text.lstrip("+-"))
    digits = parts["mantissa"].replace(".", "").lstrip("0")
    shown = text if len(text) <= 24 else f"{text[:10]}...{text[-10:]} ({len(text)} characters)"
    if len(digits) > MAX_DIGITS:
        raise _fail(location, column, f"number {shown} has {len(digits)} digits",
                    f"at most {MAX_DIGITS} significant digits")
    exponent = parts["exponent"]
    if exponent is not None and (len(exponent.lstrip("+-0")) > 4 or abs(int(exponent)) > MAX_EXPONENT):
        raise _fail(location, column, f"exponent of {shown} is out of range",
                    f"exponents from -{MAX_EXPONENT} to {MAX_EXPONENT} (e.g. 1.5e-6 rad)")


def parse_literal(text: str, location: Location) -> sp.Rational:
    """A plain number such as `9.79573` or `1.2e3`, exact, within the limits."""
    check_number(text, location)
    return sp.Rational(text)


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


def _too_large(value: sp.Expr) -> bool:
    """Whether an exact number in `value` lies outside about 1e-300 .. 1e300 (MAX_BITS)."""
    for number in value.atoms(sp.Rational):
        if number and abs(number.p.bit_length() - number.q.bit_length()) > MAX_BITS:
            return True
    return any(p.exp.is_Integer and abs(p.exp) > MAX_POWER for p in value.atoms(sp.Pow))


@dataclass
class Typed:
    """A parsed sub-expression with its dimension and the column where it starts."""

    value: sp.Expr
    dim: int
    column: int
    bare_number: bool = False  # a literal number without unit (for the "angle without unit" error)
    literal: str | None = None  # the number as written, when the node is one (signs allowed)
    negated: bool = False  # an odd number of minus signs before the literal


class _Parser:
    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol], location: Location):
        self.text = text.translate(_MINUS_SIGNS)
        self.symbols = symbols
        self.location = location
        check_limits(self.text, location)
        self.tokens = _tokenize(self.text, location)
        self.pos = 0

    # -- helpers -------------------------------------------------------------------------------
    def peek(self, ahead: int = 0) -> Token:
        return self.tokens[min(self.pos + ahead, len(self.tokens) - 1)]

    def take(self) -> Token:
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def fail(self, column: int, problem: str, valid: str) -> FixtureError:
        return _fail(self.location, column, problem, valid)

    def no_unit(self, node: Typed) -> FixtureError:
        example = f"{node.literal} deg" if node.literal and node.literal != "pi" else \
            "pi/4 rad" if node.literal else "45 deg"
        return self.fail(node.column, f"angle without unit in {self.text!r}",
                         f"give the number a unit ({valid_units('angle')}), e.g. '{example}'")

    def need(self, node: Typed, dim: int, what: str) -> None:
        if node.dim == dim:
            return
        if dim == ANGLE and node.dim == NUMBER:
            raise self.no_unit(node) if node.bare_number else self.fail(
                node.column, f"{what} needs an angle in {self.text!r}",
                "use an angle with a unit or a name; a unit after a product or quotient of numbers applies to "
                "all of it, e.g. 'pi/4 rad'")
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
        if _too_large(node.value):
            raise self.fail(0, f"a number in {self.text!r} is out of range",
                            f"numbers within about 1e-300 .. 1e300 and powers up to {MAX_POWER}")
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
        left = self.with_unit(self.factor())
        while self.peek().text in ("*", "/"):
            op = self.take()
            right = self.factor()
            if self.peek().unit is not None and left.dim == NUMBER:  # `pi/4 rad`: the unit of the whole
                left = self.with_unit(self.combine(left, op, right))
            else:
                left = self.combine(left, op, self.with_unit(right))
        return left

    def combine(self, left: Typed, op: Token, right: Typed) -> Typed:
        dim = left.dim + right.dim if op.text == "*" else left.dim - right.dim
        if dim not in (ANGLE, NUMBER):
            raise self.fail(op.column, f"{'product' if op.text == '*' else 'quotient'} of angles is "
                            f"not an angle in {self.text!r}", "multiply an angle only by pure numbers")
        value = left.value * right.value if op.text == "*" else left.value / right.value
        return Typed(value, dim, left.column)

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
            power = int(exponent.text)
            numbers = base.value.atoms(sp.Rational) if base.value.is_number else set()
            bits = max((max(n.p.bit_length(), n.q.bit_length()) for n in numbers), default=1)
            if power > MAX_POWER or bits * power > 4 * MAX_BITS:  # checked before the power is formed
                problem = f"power {exponent.text} is too large" if power > MAX_POWER else \
                    f"the power ^{exponent.text} makes a number beyond about 1e300"
                raise self.fail(exponent.column, f"{problem} in {self.text!r}",
                                f"whole exponents up to {MAX_POWER}, results within about 1e300")
            base = Typed(base.value ** power, NUMBER, base.column)
        return base

    def unary(self) -> Typed:
        signs = []
        while self.peek().text in ("+", "-"):  # a loop, not recursion: `- - - 45 deg` at any length
            signs.append(self.take())
        inner = self.primary()
        if not signs:
            return inner
        negated = sum(sign.text == "-" for sign in signs) % 2 == 1
        return Typed(-inner.value if negated else inner.value, inner.dim, signs[0].column, inner.bare_number,
                     inner.literal, negated != inner.negated)

    def with_unit(self, node: Typed) -> Typed:
        """`node UNIT`, with degrees-minutes-seconds after a plain number, or `node` when no unit follows."""
        token = self.peek()
        unit = token.unit
        if unit is None:
            if token.kind == "name":
                if token.text in self.symbols or token.text in FUNCTIONS or token.text in CONSTANTS:
                    raise self.fail(token.column, f"missing '*' before {token.text!r} in {self.text!r}",
                                    f"write e.g. 2*{token.text}")
                raise self.fail(token.column, f"unknown unit {token.text!r} in {self.text!r}",
                                f"valid angle units: {valid_units('angle')}")
            return node
        self.take()
        if node.dim != NUMBER:
            raise self.fail(token.column, f"unit {token.text!r} after an angle in {self.text!r}",
                            "give units to numbers only")
        value = node.value * ANGLE_UNITS[unit]
        if node.literal and node.literal not in CONSTANTS and unit in DMS_ORDER:
            value = self.dms_rest(value, unit, node.negated)
        return Typed(value, ANGLE, node.column)

    def dms_rest(self, value: sp.Expr, unit: str, negated: bool) -> sp.Expr:
        """The minutes and seconds after `89 deg`: `59 arcmin 30 arcsec`, `59'30"`."""
        while self.peek().kind == "number":
            number, unit_token = self.take(), self.peek()
            following = unit_token.unit
            if following is None:
                raise self.fail(number.column, f"number {number.text} after an angle has no unit in {self.text!r}",
                                "write degrees-minutes-seconds as '89 deg 59 arcmin 30 arcsec' or 89°59'30\"")
            if following not in DMS_ORDER or DMS_ORDER.index(following) <= DMS_ORDER.index(unit):
                raise self.fail(unit_token.column, f"{following} after {unit} in {self.text!r}",
                                "degrees-minutes-seconds go deg, then arcmin, then arcsec")
            self.take()
            part = sp.Rational(number.text)
            if part >= 60:
                raise self.fail(number.column, f"{number.text} {following} is not below 60 in {self.text!r}",
                                "minutes and seconds of an angle are below 60")
            value += (-part if negated else part) * ANGLE_UNITS[following]
            unit = following
        return value

    def primary(self) -> Typed:
        token = self.take()
        if token.kind == "number":
            return Typed(sp.Rational(token.text), NUMBER, token.column, bare_number=True, literal=token.text)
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
            if token.text in CONSTANTS:
                return Typed(CONSTANTS[token.text], NUMBER, token.column, bare_number=True, literal="pi")
            if token.text in ANGLE_UNITS:
                raise self.fail(token.column, f"unit {token.text!r} without a number in {self.text!r}",
                                f"write e.g. '1 {token.text}'")
            known = ", ".join(sorted(self.symbols)) or "none"
            raise self.fail(token.column, f"undefined symbol {token.text!r} in {self.text!r}",
                            f"defined here: {known}")
        if token.kind == "unit":
            raise self.fail(token.column, f"unit {token.text!r} without a number in {self.text!r}",
                            f"write e.g. '1{token.text}'")
        if token.text == "(":
            inner = self.expr()
            self.expect(")", "to close '('")
            return Typed(inner.value, inner.dim, token.column, inner.bare_number)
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
