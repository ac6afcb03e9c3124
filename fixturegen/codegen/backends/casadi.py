"""CasADi backend: a module that builds `casadi.Function` (SX) objects, and their serialisation."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..printer import CodeModel
from ..spec import FunctionSpec
from .base import Statements


@dataclass(frozen=True)
class CasadiBackend:
    folder: str = "casadi"
    statements: Statements = Statements("{}", "ca.sin", "ca.cos", "{name} = {value}")

    def parameters(self, spec: FunctionSpec) -> str:
        return ", ".join(a.name for a in spec.inputs)

    def body(self, model: CodeModel) -> list[str]:
        printer = self.statements.printer(model)
        lines = [f"{name} = {argument.name}[{i}]" for name, argument, i in model.unpack]
        lines += self.statements.core(model, printer)
        elements: dict[str, list[str]] = {}
        for argument, _, expression in model.outputs:
            elements.setdefault(argument.name, []).append(printer.print(expression))
        for argument in model.spec.outputs:
            values = elements[argument.name]
            rows = [values[r * argument.shape[1]:(r + 1) * argument.shape[1]] for r in range(argument.shape[0])]
            text = ", ".join("ca.horzcat(" + ", ".join(f"ca.SX({v})" for v in row) + ")" for row in rows)
            lines.append(f"{argument.name} = ca.vertcat({text})")
        lines.append("return " + ", ".join(a.name for a in model.spec.outputs) + ("," if len(model.spec.outputs) == 1 else ""))
        return lines

    def files(self, context, render) -> dict[str, str | bytes]:
        station = context["station"]
        for function in context["functions"]:
            function["casadi_parameters"] = self.parameters(function["spec"])
            function["body"] = self.body(function["model"])
        source = render("casadi/module.py.j2", context)
        files: dict[str, str | bytes] = {f"{self.folder}/{station}_casadi.py": source}
        namespace: dict = {}
        exec(compile(source, f"{station}_casadi.py", "exec"), namespace)  # the module just rendered
        with tempfile.TemporaryDirectory() as folder:
            for name, function in namespace["functions"]().items():
                # Function.save's file format is the one Function.load reads (serialize()'s is not).
                path = Path(folder) / f"{name}.casadi"
                function.save(str(path))
                files[f"{self.folder}/{station}_{name}.casadi"] = path.read_bytes()
        return files
