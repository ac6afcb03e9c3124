"""numpy backend: vectorised functions that broadcast over arrays of inputs (no sympy at run time).

What the generated code does differently from printing the expressions as they are (measured on
special45's `reference` over 1e6 elements, docs/codegen.md):

* *Chunks.* The inputs are broadcast and flattened once (views where numpy can; an input with one
  value stays 0-d, so what depends only on such inputs costs nothing per element), then evaluated
  `_CHUNK` elements at a time: every temporary stays in cache and numpy's allocator reuses the same
  blocks, instead of each temporary being a fresh 8 MB array (page faults, a pass through memory).
  A strided input (a column of `deviations`) is read once per chunk by the first operation on it.
* *One tan per angle.* sin and cos of an angle come from the tangent of its half:
  `u = tan(x/2)`, `e = 2/(1 + u^2)`, `sin x = u e`, `cos x = e - 1` (at most 3.3e-16 from
  np.sin/np.cos). numpy vectorises float64 `tan` but not `sin`/`cos` (2.4 ms against 6-17 ms each
  per 1e6 here), and one call replaces two.
* *Outputs in place.* The last operation of each output writes into the output row with `out=`;
  outputs are (elements, n) buffers, returned as views with the element axes last.
* *Signs.* A negated product puts its sign on an input factor (`t*(-g)`: free where g is a scalar)
  or into a sum it multiplies (`-g*(a - b)` -> `g*(b - a)`), never on a whole array by itself when
  that can be avoided; exact in IEEE arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..printer import _ATOM, _MUL, CodeModel, ExpressionPrinter, digits17, split_powers
from ..spec import FunctionSpec
from .base import Statements

#: Elements per chunk: about 20 live temporaries of 64 KB stay in a 2 MB L2 cache.
CHUNK = 8192


class NumpyPrinter(ExpressionPrinter):
    """ExpressionPrinter with numpy's sign placement (module docstring) and `out=` for the last operation."""

    def __init__(self, constants: dict, inputs: set):
        super().__init__(lambda text: text, constants)
        self.inputs = inputs

    def _negations(self, expression: sp.Expr) -> int:
        counter = ExpressionPrinter(lambda text: text, self.constants)
        counter.print(expression)
        return counter.ops.neg

    def _factors(self, e: sp.Expr) -> tuple[list[str], list[str]]:
        """Printed factors of a product, numerator and denominator, the sign already placed."""
        factors = sp.Mul.make_args(e)
        constant = sp.Mul(*[f.xreplace(self.constants) for f in factors if self._is_constant(f)])
        variables = [f for f in factors if not self._is_constant(f)]
        negative = bool(constant.is_negative)
        if negative:
            constant = -constant
        if negative and constant == 1:
            # A sum factor that prints with no more negations when negated takes the sign.
            for k, factor in enumerate(variables):
                if factor.is_Add and self._negations(-factor) <= self._negations(factor):
                    variables[k], negative = sp.expand(-factor, deep=False, mul=False), False
                    break
        numerator, denominator = split_powers(variables)
        parts = [] if constant == 1 else [("-" if negative else "") + digits17(constant)]
        if parts:
            negative = False  # on the literal: Python folds -1.5 into the constant
        signed = None
        if negative:  # on an input factor (often a scalar), else on the first
            signed = next((k for k, base in enumerate(numerator) if base in self.inputs), 0)
            self.ops.neg += 1
        for k, base in enumerate(numerator):
            body, prec = self._print(base)
            body = body if prec >= _MUL else f"({body})"
            parts.append(body if k != signed else f"-{body}" if k == 0 else f"(-{body})")
        if not parts:
            parts = ["1.0"]
        below = []
        for base in denominator:
            body, prec = self._print(base)
            below.append(body if prec >= _ATOM else f"({body})")
        self.ops.mul += len(parts) - 1 + max(0, len(below) - 1)
        self.ops.div += 1 if below else 0
        return parts, below

    def _mul(self, e: sp.Expr) -> tuple[str, int]:
        factors = sp.Mul.make_args(e)
        if not [f for f in factors if not self._is_constant(f)]:
            return self._print(sp.Mul(*[f.xreplace(self.constants) for f in factors]))
        parts, below = self._factors(e)
        text = "*".join(parts)
        if below:
            text += "/" + (below[0] if len(below) == 1 else "(" + "*".join(below) + ")")
        if len(parts) == 1 and not below:
            return text, _MUL if text.startswith("-") else _ATOM
        return text, _MUL

    def print_into(self, expression: sp.Expr, target: str) -> str:
        """A statement that stores `expression` in `target`, the last operation writing there directly."""
        e = sp.sympify(expression)
        if e.free_symbols and self._is_constant(e):
            e = e.xreplace(self.constants)
        if e.is_Add:
            terms = list(e.as_ordered_terms())
            ordered = [t for t in terms if not t.could_extract_minus_sign()] + \
                      [t for t in terms if t.could_extract_minus_sign()]
            last = ordered[-1]
            minus = last.could_extract_minus_sign()
            head = self.print(sp.Add(*ordered[:-1]))
            body, _ = self._print(-last if minus else last)
            self.ops.add += 1
            return f"np.{'subtract' if minus else 'add'}({head}, {body}, out={target})"
        if e.is_Mul or e.is_Pow:
            parts, below = self._factors(e)
            if below:
                numerator = _argument("*".join(parts))
                denominator = _argument(below[0] if len(below) == 1 else "*".join(below))
                return f"np.divide({numerator}, {denominator}, out={target})"
            if len(parts) > 1:
                return f"np.multiply({_argument('*'.join(parts[:-1]))}, {_argument(parts[-1])}, out={target})"
            if parts[0].startswith("-"):
                return f"np.negative({parts[0][1:]}, out={target})"
        return f"{target} = {self.print(e)}"


def _argument(text: str) -> str:
    """A factor's text as a call argument: without the parentheses that enclose all of it."""
    if text.startswith("(") and text.endswith(")"):
        depth = 0
        for k, character in enumerate(text):
            depth += {"(": 1, ")": -1}.get(character, 0)
            if depth == 0 and k < len(text) - 1:
                return text
        return text[1:-1]
    return text


def _flat_name(name: str) -> str:
    return f"{name}_"


@dataclass(frozen=True)
class PythonBackend:
    folder: str = "python"
    statements: Statements = Statements("{}", "np.sin", "np.cos", "{name} = {value}")

    def parameters(self, spec: FunctionSpec) -> str:
        return ", ".join(a.name for a in spec.inputs)

    def body(self, model: CodeModel) -> list[str]:
        spec = model.spec
        printer = NumpyPrinter(model.constants, set(spec.input_symbols()))
        lines, shapes = [], []
        for a in spec.inputs:
            if a.is_scalar:
                lines.append(f"{a.name} = np.asarray({a.name}, dtype=np.float64)")
                shapes.append(f"{a.name}.shape")
            else:
                lines.append(f'{a.name} = _vector({a.name}, {a.size}, "{a.name}")')
                shapes.append(f"{a.name}.shape[:-1]")
        lines.append(f"shape = np.broadcast_shapes({', '.join(shapes)})")
        lines.append("_n = int(np.prod(shape))")
        unused = {a.name for a in model.unused_inputs}
        flat = []  # (local name, expression of the whole input)
        for a in spec.inputs:
            if a.is_scalar and a.name not in unused:
                flat.append((a.name, a.name))
        flat += [(name, f"{argument.name}[..., {i}]") for name, argument, i in model.unpack]
        # Each used input flattened over the broadcast shape, or 0-d where it has one value.
        lines += [f"{_flat_name(name)} = _flat({value}, shape)" for name, value in flat]
        for a in spec.outputs:
            lines.append(f"{a.name} = np.empty(({a.size}, _n))")
        lines.append("for _start in range(0, _n, _CHUNK):")
        inner = ["_part = slice(_start, _start + _CHUNK)"]
        inner += [f"{name} = {_flat_name(name)}[_part] if {_flat_name(name)}.ndim else {_flat_name(name)}"
                  for name, _ in flat]
        inner += self.core(model, printer)
        for a, i, expression in model.outputs:
            inner.append(printer.print_into(expression, f"{a.name}[{i}, _part]"))
        lines += ["    " + line for line in inner]
        moved = []
        for a in spec.outputs:
            axes = "0, -1" if a.shape[1] == 1 else "(0, 1), (-2, -1)"
            moved.append(f"np.moveaxis({a.name}.reshape({a.python_shape} + shape), {axes})")
        lines.append("return " + ", ".join(moved))
        return lines

    def core(self, model: CodeModel, printer: NumpyPrinter) -> list[str]:
        """Angles, trig (one np.tan of the half angle per angle) and temporaries, in dependency order."""
        lines = [f"{name} = {printer.print(angle)}" for name, angle in model.angles]
        functions: dict[str, dict[str, str]] = {}
        for trig in model.trig:
            functions.setdefault(trig.angle, {})[trig.function] = trig.name
        for angle, names in functions.items():  # model.trig's order: angles sorted, sin before cos
            lines.append(f"_u = np.tan(0.5*{angle})")
            lines.append("_e = 2.0/(1.0 + _u*_u)")
            if "sin" in names:
                lines.append(f"{names['sin']} = _u*_e")
            if "cos" in names:
                lines.append(f"{names['cos']} = _e - 1.0")
        for symbol, expression in model.temporaries:
            lines.append(f"{symbol.name} = {printer.print(expression)}")
        return lines

    def files(self, context, render) -> dict[str, str]:
        for function in context["functions"]:
            function["python_parameters"] = self.parameters(function["spec"])
            function["body"] = self.body(function["model"])
        return {f"{self.folder}/{context['station']}.py": render("python/module.py.j2", context, chunk=CHUNK)}
