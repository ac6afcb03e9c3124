"""Lowering of a FunctionSpec to straight-line code, and printing of its expressions.

`lower` turns a FunctionSpec into a `CodeModel` that every backend prints the same way:

1. *Trig hoisting.* Every distinct angle gets one local and one sin/cos pair (only the half that
   is used is emitted). Angles are canonical: sympy writes `sin(-x)` as `-sin(x)` and `cos(-x)` as
   `cos(x)`, so gcc can fuse the pair into one `sincos` call (docs/codegen.md).
2. *CSE* over all outputs of the function together (values and Jacobian alike), with temporaries
   named t0, t1, ... in sympy's canonical order, so that output is the same on every machine.
3. *Printing* with the zeros already gone (sympy drops `x*0` and `x + 0`; strict IEEE rules would
   keep them in C), numeric factors folded into one exact literal with 17 significant digits, and
   integer powers written as products. Operations are counted as they are printed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from decimal import Decimal
from typing import Callable

import sympy as sp

from .spec import Argument, FunctionSpec

#: Names the lowering may create; an input with one of these names would clash.
TEMPORARY_PREFIX = "t"


@dataclass
class OpCount:
    add: int = 0
    mul: int = 0
    div: int = 0
    neg: int = 0
    sin: int = 0
    cos: int = 0

    @property
    def arithmetic(self) -> int:
        return self.add + self.mul + self.div + self.neg

    @property
    def total(self) -> int:
        return self.arithmetic + self.sin + self.cos

    def __iadd__(self, other: "OpCount") -> "OpCount":
        for name in ("add", "mul", "div", "neg", "sin", "cos"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        return self

    def text(self) -> str:
        return (f"{self.total} ({self.add} add, {self.mul} mul, {self.div} div, {self.neg} neg, "
                f"{self.sin} sin, {self.cos} cos)")


@dataclass(frozen=True)
class Trig:
    """One hoisted trig value: `name = function(angle)`."""

    name: str
    function: str  # "sin" or "cos"
    angle: str  # name of the angle local or input


@dataclass
class CodeModel:
    """A function as straight-line code: unpack inputs, angles, trig, temporaries, outputs."""

    spec: FunctionSpec
    unpack: list[tuple[str, Argument, int]]  # local name, vector input, element index
    unused_inputs: list[Argument]
    angles: list[tuple[str, sp.Expr]]  # compound angles that get a local: name, expression
    trig: list[Trig]
    temporaries: list[tuple[sp.Symbol, sp.Expr]]
    outputs: list[tuple[Argument, int, sp.Expr]]  # output argument, element index, expression
    distinct_angles: int = 0
    constants: dict = field(default_factory=dict)  # constant symbol -> exact value
    ops: OpCount = field(default_factory=OpCount)

    @property
    def trig_pairs(self) -> int:
        """Angles whose sin and cos are both used: one `sincos` each after gcc's fusion."""
        names = {}
        for trig in self.trig:
            names.setdefault(trig.angle, set()).add(trig.function)
        return sum(1 for functions in names.values() if len(functions) == 2)


@dataclass
class Hoisted:
    """The expressions with every sin/cos replaced by a symbol (stage 1 of `lower`)."""

    expressions: list[sp.Expr]
    angles: list[sp.Expr]  # distinct angles whose sin/cos are computed, sorted
    names: dict  # angle -> its local name (a symbol's own name, q0, q1, ... for compound angles)
    compound: list[tuple[str, sp.Expr]]  # (q0, alpha3 + pi/4), ...
    trig_symbols: dict  # symbol s_x / c_x -> Trig
    derived: list[tuple[sp.Symbol, sp.Expr]]  # sin/cos of offset angles, from their variable part's pair


def lower(spec: FunctionSpec) -> CodeModel:
    """Hoist trig, CSE and collect everything a backend prints, deterministically: the stages below,
    each a function of its own with unit tests (tests/test_printer_stages.py)."""
    # The straight-line form where the spec gives one: its bindings are CSE'd with the outputs.
    bindings = list(spec.bindings) if spec.structured else []
    outputs_form = list(spec.structured) if spec.structured else spec.output_expressions()
    hoisted = hoist_trig([value for _, value in bindings] + outputs_form, spec.split_offset_angles)
    constants = dict(spec.constants)
    expressions, derived = freeze_constants(hoisted.expressions, hoisted.derived, constants)
    temporaries, reduced, bound = common_subexpressions(expressions, [s for s, _ in bindings])
    folded, kept = fold_trivial(temporaries + bound, constants)
    temporaries, reduced = renumber(kept, folded, reduced)
    temporaries, reduced = prepend_offset_trig(derived, temporaries, reduced)
    temporaries, reduced = _fewer_negations(temporaries, reduced, constants)
    temporaries = _late(temporaries, {symbol for symbol, _ in derived})
    return collect(spec, hoisted, temporaries, reduced, constants)


def hoist_trig(expressions: list[sp.Expr], split_offsets: bool) -> Hoisted:
    """Stage 1: one symbol per sin and cos of each distinct angle (`s_x`, `c_x`; compound angles get
    locals q0, q1, ...). An angle with a constant offset (alpha3 + pi/4) gets its sin/cos from those of
    the variable part and exact constants: the variable part is often small (a deviation), glibc's
    sincos is cheaper there, and the variable part may be an angle of its own."""
    atoms = set()
    for expression in expressions:
        atoms |= expression.atoms(sp.sin, sp.cos)
    offsets = {}  # angle -> (variable part, constant part)
    for atom in list(atoms):
        variable, constant = _split_offset(atom.args[0])
        if constant != 0 and split_offsets:
            offsets[atom.args[0]] = (variable, constant)
            atoms |= sp.sin(variable).atoms(sp.sin) | sp.cos(variable).atoms(sp.cos)
    angles = sorted({atom.args[0] for atom in atoms} - set(offsets), key=sp.default_sort_key)
    for angle in angles:
        if angle.could_extract_minus_sign():  # sympy's canonical form never leaves one; be sure
            raise AssertionError(f"angle {angle} is not canonical: would print sin(-x)")
    compound = [(f"q{i}", a) for i, a in enumerate(a for a in angles if not isinstance(a, sp.Symbol))]
    names = {angle: name for name, angle in compound}
    names.update({angle: angle.name for angle in angles if isinstance(angle, sp.Symbol)})
    replacements, trig_symbols = {}, {}
    for angle in angles:
        for function in (sp.sin, sp.cos):
            symbol = sp.Symbol(f"{function.__name__[0]}_{names[angle]}", real=True)
            replacements[function(angle)] = symbol
            trig_symbols[symbol] = Trig(symbol.name, function.__name__, names[angle])
    derived = []  # (symbol, definition)
    for i, (angle, (variable, constant)) in enumerate(sorted(offsets.items(), key=lambda a: sp.default_sort_key(a[0]))):
        s_v, c_v = (sp.sympify(f(variable)).xreplace(replacements) for f in (sp.sin, sp.cos))
        s_c, c_c = sp.sin(constant), sp.cos(constant)
        for function, value in ((sp.sin, c_c * s_v + s_c * c_v), (sp.cos, c_c * c_v - s_c * s_v)):
            symbol = sp.Symbol(f"{function.__name__[0]}_q{len(compound) + i}", real=True)
            replacements[function(angle)] = symbol
            derived.append((symbol, sp.factor_terms(value)))
    return Hoisted([expression.xreplace(replacements) for expression in expressions], angles, names, compound,
                   trig_symbols, derived)


def freeze_constants(expressions: list[sp.Expr], derived: list, constants: dict) -> tuple[list, list]:
    """Stage 2: irrational constants (sqrt(2)/2) become symbols, so CSE treats them as atoms; their
    exact values go into `constants` (the printers write them as literals)."""
    frozen = _freeze_irrational(expressions + [value for _, value in derived], constants)
    return frozen[:len(expressions)], [(s, v) for (s, _), v in zip(derived, frozen[len(expressions):])]


def common_subexpressions(expressions: list[sp.Expr], bindings: list[sp.Symbol]) -> tuple[list, list, list]:
    """Stage 3: sympy's CSE in canonical order. The first `len(bindings)` expressions are the spec's
    bindings: they come back as (symbol, reduced value) definitions beside CSE's own temporaries."""
    temporaries, reduced = sp.cse(expressions, symbols=sp.numbered_symbols(TEMPORARY_PREFIX, real=True),
                                  order="canonical")
    return temporaries, reduced[len(bindings):], list(zip(bindings, reduced[:len(bindings)]))


def fold_trivial(definitions: list, constants: dict) -> tuple[dict, list]:
    """Stage 4: a definition that is only a constant (sqrt(2)/2) is folded back into the literals that
    use it, and one that CSE made a plain symbol is an alias: (folded symbol -> value, kept definitions
    in dependency order)."""
    folded, kept = {}, []
    for symbol, expression in definitions:
        expression = expression.xreplace(folded)
        if expression.free_symbols <= set(constants) or expression.is_Symbol:
            folded[symbol] = expression
        else:
            kept.append((symbol, expression))
    return folded, _dependency_order(kept)


def renumber(kept: list, folded: dict, reduced: list) -> tuple[list, list]:
    """Stage 5: the kept temporaries numbered t0, t1, ... without gaps, in their order; the folded
    symbols substituted everywhere."""
    renumbered = {old: sp.Symbol(f"{TEMPORARY_PREFIX}{i}", real=True) for i, (old, _) in enumerate(kept)}

    def rename(expression):
        return expression.xreplace(folded).xreplace(renumbered)

    return [(renumbered[old], rename(value)) for old, value in kept], [rename(value) for value in reduced]


def prepend_offset_trig(derived: list, temporaries: list, reduced: list) -> tuple[list, list]:
    """Stage 6: the offset angles' sin/cos (they use only trig) first, those that are used; an output
    equal to a temporary's expression (sympy's cse can leave one) reads the temporary."""
    referenced = set().union(*[e.free_symbols for _, e in temporaries], *[e.free_symbols for e in reduced])
    temporaries = [(symbol, value) for symbol, value in derived if symbol in referenced] + temporaries
    known = {expression: symbol for symbol, expression in temporaries}
    return temporaries, [known.get(expression, expression) for expression in reduced]


def collect(spec: FunctionSpec, hoisted: Hoisted, temporaries: list, reduced: list, constants: dict) -> CodeModel:
    """Last stage: what the statements use -- trig in angle order (sin before cos), compound angles,
    vector elements to unpack, unused inputs, the outputs element by element -- and the op count."""
    used = set()
    for expression in [e for _, e in temporaries] + list(reduced):
        used |= expression.free_symbols
    trig = [hoisted.trig_symbols[s] for s in sorted(hoisted.trig_symbols, key=lambda s: s.name) if s in used]
    order = {hoisted.names[a]: i for i, a in enumerate(hoisted.angles)}
    trig.sort(key=lambda t: (order[t.angle], t.function != "sin"))
    used_angles = {t.angle for t in trig}
    inputs_used = set(used)
    for angle, name in hoisted.names.items():
        if name in used_angles:
            inputs_used |= angle.free_symbols
    compound = [(name, angle) for name, angle in hoisted.compound if name in used_angles]
    unpack, unused = [], []
    for argument in spec.inputs:
        if argument.element_names:
            for i, symbol in enumerate(argument.value):
                if symbol in inputs_used:
                    unpack.append((symbol.name, argument, i))
        if not any(symbol in inputs_used for symbol in argument.value):
            unused.append(argument)
    outputs = []
    flat = iter(reduced)
    for argument in spec.outputs:
        for i in range(argument.size):
            outputs.append((argument, i, next(flat)))
    model = CodeModel(spec, unpack, unused, compound, trig, list(temporaries), outputs, len(used_angles),
                      constants=constants)
    counter = ExpressionPrinter(lambda v: "0", constants)
    for _, angle in compound:
        counter.print(angle)
    for _, expression in temporaries:
        counter.print(expression)
    for _, _, expression in outputs:
        counter.print(expression)
    model.ops = counter.ops
    model.ops.sin = sum(t.function == "sin" for t in trig)
    model.ops.cos = sum(t.function == "cos" for t in trig)
    return model


def _fewer_negations(temporaries, outputs, constants):
    """Flip the sign of temporaries (t = -value, uses see -t) while that prints fewer negations.

    Exact in IEEE arithmetic (negation, `a - b = -(b - a)`, `x*(-t) = -(x*t)`), so the results are
    the same bits; only the unary minus instructions go. The count is a sum over expressions, and a
    flip changes only the temporary itself and the expressions that use it: those are recounted, not
    everything (a flip stays the same set of symbols, so who uses whom is fixed).
    """
    def negations(expression):
        counter = ExpressionPrinter(lambda v: "0", constants)
        counter.print(expression)
        return counter.ops.neg

    temps, outs = list(temporaries), list(outputs)
    temp_counts = [negations(e) for _, e in temps]
    out_counts = [negations(e) for e in outs]
    temp_users, out_users = {}, {}
    for i, (_, expression) in enumerate(temps):
        for symbol in expression.free_symbols:
            temp_users.setdefault(symbol, []).append(i)
    for i, expression in enumerate(outs):
        for symbol in expression.free_symbols:
            out_users.setdefault(symbol, []).append(i)
    best = sum(temp_counts) + sum(out_counts)
    improved = True
    while improved and best:
        improved = False
        for k, (symbol, _) in enumerate(temporaries):
            flip = {symbol: -symbol}
            new_temps = {k: -temps[k][1], **{i: temps[i][1].xreplace(flip) for i in temp_users.get(symbol, ())}}
            new_outs = {i: outs[i].xreplace(flip) for i in out_users.get(symbol, ())}
            counts_t = {i: negations(e) for i, e in new_temps.items()}
            counts_o = {i: negations(e) for i, e in new_outs.items()}
            count = (best - sum(temp_counts[i] for i in counts_t) + sum(counts_t.values())
                     - sum(out_counts[i] for i in counts_o) + sum(counts_o.values()))
            if count < best:
                for i, e in new_temps.items():
                    temps[i], temp_counts[i] = (temps[i][0], e), counts_t[i]
                for i, e in new_outs.items():
                    outs[i], out_counts[i] = e, counts_o[i]
                best, improved = count, True
    return temps, outs


def _late(temporaries, late):
    """The `late` temporaries (sin/cos of offset angles) moved to just before their first use;
    measured: gcc -O2 keeps fewer values across the sincos calls then (callgrind, special45
    `reference`: 186 -> 167 instructions outside libm)."""
    moved = [(s, e) for s, e in temporaries if s in late]
    ordered = [(s, e) for s, e in temporaries if s not in late]
    for symbol, expression in moved:
        at = next((k for k, (_, e) in enumerate(ordered) if symbol in e.free_symbols), len(ordered))
        ordered.insert(at, (symbol, expression))
    return ordered


def _dependency_order(definitions: list[tuple[sp.Symbol, sp.Expr]]) -> list[tuple[sp.Symbol, sp.Expr]]:
    """Definitions (CSE's temporaries, then the spec's bindings) in an order where each comes after
    what it uses: repeatedly the first whose symbols are all defined. Deterministic."""
    pending, done, ordered = list(definitions), set(), []
    defined = {symbol for symbol, _ in definitions}
    while pending:
        for k, (symbol, expression) in enumerate(pending):
            if (expression.free_symbols & defined) <= done:
                ordered.append(pending.pop(k))
                done.add(symbol)
                break
        else:
            raise AssertionError("cyclic definitions")
    return ordered


def _split_offset(angle: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """`x + c` -> (x, c) for a constant c that is not a multiple of pi/2 (sympy folds those into
    the function: sin(x + pi/2) is cos(x)); (angle, 0) otherwise."""
    if not angle.is_Add:
        return angle, sp.Integer(0)
    constant = sp.Add(*[a for a in angle.args if a.is_number])
    variable = angle - constant
    if constant == 0 or variable == 0:
        return angle, sp.Integer(0)
    return variable, constant


def _freeze_irrational(expressions: list[sp.Expr], constants: dict) -> list[sp.Expr]:
    """Stand irrational constants (sqrt(2), pi) in for symbols, so that CSE does not make
    temporaries of constants; the printer folds them with the other numbers of their product."""
    found = set()
    for expression in expressions:
        for node in sp.preorder_traversal(expression):
            if node.is_number and not node.is_Rational and (node.is_Pow or node.is_NumberSymbol):
                found.add(node)
    mapping = {}
    for i, node in enumerate(sorted(found, key=sp.default_sort_key)):
        symbol = sp.Symbol(f"_K{i}", positive=True)
        mapping[node] = symbol
        constants[symbol] = node
    return [expression.xreplace(mapping) for expression in expressions]


def digits17(value: sp.Expr) -> str:
    """An exact constant with 17 significant digits (round-trips any double), machine independent."""
    if value.is_Integer or (value.is_Float and value == int(value)):
        return f"{int(value)}.0"
    text = f"{Decimal(str(sp.N(value, 40))):.16e}"
    mantissa, exponent = text.split("e")
    return f"{mantissa}e{int(exponent)}"


_ATOM, _MUL, _ADD = 3, 2, 1


def split_powers(factors) -> tuple[list, list]:
    """The factors of a product as (numerator, denominator) lists, whole powers written out as
    repeated factors: `x**2 / y` gives ([x, x], [y])."""
    numerator, denominator = [], []
    for factor in factors:
        base, exponent = factor.as_base_exp()
        if not exponent.is_Integer:
            raise NotImplementedError(f"cannot print non-integer power {factor}")
        (numerator if exponent > 0 else denominator).extend([base] * abs(int(exponent)))
    return numerator, denominator


class ExpressionPrinter:
    """Prints sympy expressions of +, -, *, /, integer powers, symbols and constants.

    `literal(text)` wraps a positive constant's digits (C float: `...F`); `constants` maps symbols
    that stand for exact constants to their values. Functions never reach the printer (trig is
    hoisted into symbols); anything else (sqrt of a variable, abs, ...) is an error, not a silent
    fallback.
    """

    def __init__(self, literal: Callable[[str], str], constants: dict | None = None,
                 name: Callable[[sp.Symbol], str] = lambda s: s.name, explicit_precedence: bool = False):
        self.literal = literal
        #: Parenthesise products inside sums (MISRA C 2012 rule 12.1); the parse tree is unchanged.
        self.explicit_precedence = explicit_precedence
        self.constants = constants or {}
        self.name = name
        self.ops = OpCount()

    def _is_constant(self, e: sp.Expr) -> bool:
        return e.is_number or not (e.free_symbols - set(self.constants))

    def print(self, expression: sp.Expr) -> str:
        return self._print(sp.sympify(expression))[0]

    def _print(self, e: sp.Expr) -> tuple[str, int]:
        if e.free_symbols and self._is_constant(e):
            return self._print(e.xreplace(self.constants))
        if e.is_Symbol:
            return self.name(e), _ATOM
        if e.is_number:
            if e.is_negative:
                self.ops.neg += 1
                return "-" + self.literal(digits17(-e)), _MUL
            return self.literal(digits17(e)), _ATOM
        if e.is_Add:
            return self._add(e)
        if e.is_Mul or e.is_Pow:
            return self._mul(e)
        raise NotImplementedError(f"cannot print {type(e).__name__}: {e}")

    def _add(self, e: sp.Expr) -> tuple[str, int]:
        terms = list(e.as_ordered_terms())
        positive = [t for t in terms if not t.could_extract_minus_sign()]
        negative = [t for t in terms if t.could_extract_minus_sign()]
        ordered = positive + negative  # start with a positive term where there is one
        text = ""
        for i, term in enumerate(ordered):
            minus = term.could_extract_minus_sign()
            body, prec = self._print(-term if minus else term)
            if self.explicit_precedence and prec == _MUL:
                body, prec = f"({body})", _ATOM
            if i == 0:
                if minus:
                    self.ops.neg += 1
                    text = "-" + (body if prec >= _MUL else f"({body})")
                else:
                    text = body
            else:
                self.ops.add += 1
                text += (" - " if minus else " + ") + (body if prec > _ADD else f"({body})")
        return text, _ADD

    def _mul(self, e: sp.Expr) -> tuple[str, int]:
        factors = sp.Mul.make_args(e)
        constant = sp.Mul(*[f.xreplace(self.constants) for f in factors if self._is_constant(f)])
        variables = [f for f in factors if not self._is_constant(f)]
        if not variables:
            return self._print(constant)
        numerator, denominator = split_powers(variables)
        sign = ""
        if constant.is_negative:
            sign, constant = "-", -constant
        parts = [] if constant == 1 else [self.literal(digits17(constant))]
        for base in numerator:
            body, prec = self._print(base)
            parts.append(body if prec >= _MUL else f"({body})")
        if not parts:
            parts = [self.literal("1.0")]
        self.ops.mul += len(parts) - 1
        text = "*".join(parts)
        if denominator:
            pieces = []
            for base in denominator:
                body, prec = self._print(base)
                pieces.append(body if prec >= _ATOM else f"({body})")
            self.ops.div += 1
            self.ops.mul += len(pieces) - 1
            below = pieces[0] if len(pieces) == 1 else "(" + "*".join(pieces) + ")"
            text = f"{text}/{below}"
        if sign:
            self.ops.neg += 1
            if self.explicit_precedence and (len(parts) > 1 or denominator):
                text = f"({text})"
            return sign + text, _MUL
        return text, _MUL if len(parts) > 1 or denominator else _ATOM
