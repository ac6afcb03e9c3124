"""numpy backend: vectorised functions that broadcast over arrays of inputs (no sympy at run time)."""

from __future__ import annotations

from dataclasses import dataclass

from ..printer import CodeModel
from ..spec import FunctionSpec
from .base import Statements


@dataclass(frozen=True)
class PythonBackend:
    folder: str = "python"
    statements: Statements = Statements("{}", "np.sin", "np.cos", "{name} = {value}")

    def parameters(self, spec: FunctionSpec) -> str:
        return ", ".join(a.name for a in spec.inputs)

    def body(self, model: CodeModel) -> list[str]:
        spec = model.spec
        printer = self.statements.printer(model)
        lines, shapes = [], []
        for a in spec.inputs:
            if a.is_scalar:
                lines.append(f"{a.name} = np.asarray({a.name}, dtype=np.float64)")
                shapes.append(f"{a.name}.shape")
            else:
                lines.append(f'{a.name} = _vector({a.name}, {a.size}, "{a.name}")')
                shapes.append(f"{a.name}.shape[:-1]")
        lines.append(f"shape = np.broadcast_shapes({', '.join(shapes)})")
        lines += [f"{name} = {argument.name}[..., {i}]" for name, argument, i in model.unpack]
        lines += self.statements.core(model, printer)
        # Elements first, so that each is written contiguously; the returned arrays are views with
        # the element axes last (np.moveaxis copies nothing).
        for a in spec.outputs:
            lines.append(f"{a.name} = np.empty({a.python_shape} + shape)")
        for a, i, expression in model.outputs:
            where = f"{i}" if a.shape[1] == 1 else f"{i // a.shape[1]}, {i % a.shape[1]}"
            lines.append(f"{a.name}[{where}] = {printer.print(expression)}")
        moved = []
        for a in spec.outputs:
            axes = "0, -1" if a.shape[1] == 1 else "(0, 1), (-2, -1)"
            moved.append(f"np.moveaxis({a.name}, {axes})")
        lines.append("return " + ", ".join(moved))
        return lines

    def files(self, context, render) -> dict[str, str]:
        for function in context["functions"]:
            function["python_parameters"] = self.parameters(function["spec"])
            function["body"] = self.body(function["model"])
        return {f"{self.folder}/{context['station']}.py": render("python/module.py.j2", context)}
