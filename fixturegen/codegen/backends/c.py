"""C99 backend: one `.c`/`.h` pair per station, float or double from one source (fg_real)."""

from __future__ import annotations

from dataclasses import dataclass

from ..printer import CodeModel
from ..spec import Argument, FunctionSpec
from .base import Statements


def c_parameter(argument: Argument, output: bool) -> str:
    if output:
        return f"fg_real {argument.name}[{argument.size}]"
    if argument.is_scalar:
        return f"const fg_real {argument.name}"
    return f"const fg_real {argument.name}[{argument.size}]"


@dataclass(frozen=True)
class CBackend:
    folder: str = "c"
    statements: Statements = Statements("FG_C({})", "FG_SIN", "FG_COS", "const fg_real {name} = {value};",
                                       explicit_precedence=True)

    def parameters(self, spec: FunctionSpec) -> str:
        return ", ".join([c_parameter(a, False) for a in spec.inputs] + [c_parameter(a, True) for a in spec.outputs])

    def body(self, model: CodeModel) -> list[str]:
        printer = self.statements.printer(model)
        lines = [f"(void){a.name}; /* unused here; every station's {model.spec.name} takes the same inputs */"
                 for a in model.unused_inputs]
        lines += [f"const fg_real {name} = {argument.name}[{i}];" for name, argument, i in model.unpack]
        lines += self.statements.core(model, printer)
        lines += [f"{argument.name}[{i}] = {printer.print(expression)};" for argument, i, expression in model.outputs]
        return lines

    def files(self, context, render) -> dict[str, str]:
        station = context["station"]
        for function in context["functions"]:
            function["parameters"] = self.parameters(function["spec"])
            function["body"] = self.body(function["model"])
        guard = f"FIXTUREGEN_{station.upper()}_H"
        return {
            f"{self.folder}/{station}.h": render("c/header.h.j2", context, guard=guard),
            f"{self.folder}/{station}.c": render("c/source.c.j2", context),
            f"{self.folder}/example_main.c": render("c/example_main.c.j2", context),
            f"{self.folder}/{station}.cmake": render("c/fragment.cmake.j2", context),
            f"{self.folder}/{station}.mk": render("c/fragment.mk.j2", context),
        }
