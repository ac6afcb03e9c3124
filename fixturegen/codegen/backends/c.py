"""C99 backend: one `.c`/`.h` pair per station holding both precisions by name:
`<station>_<function>` takes and computes in double, `<station>_<function>_f` in float (sinf/cosf,
F-suffixed literals, no promotion to double). No macro selects a precision, so two stations used in
different precisions link into one program without a conflict."""

from __future__ import annotations

from dataclasses import dataclass

from ..printer import CodeModel
from ..spec import Argument, FunctionSpec
from .base import Statements


@dataclass(frozen=True)
class Precision:
    """How one C floating type is written: its name, literal suffix, trig functions and name suffix."""

    type: str
    suffix: str  # of the function name: "" (double) or "_f" (float)
    statements: Statements


DOUBLE = Precision("double", "", Statements("{}", "sin", "cos", "const double {name} = {value};",
                                            explicit_precedence=True))
FLOAT = Precision("float", "_f", Statements("{}F", "sinf", "cosf", "const float {name} = {value};",
                                            explicit_precedence=True))
PRECISIONS = (DOUBLE, FLOAT)


def c_parameter(argument: Argument, output: bool, real: str) -> str:
    if output:
        return f"{real} {argument.name}[{argument.size}]"
    if argument.is_scalar:
        return f"const {real} {argument.name}"
    return f"const {real} {argument.name}[{argument.size}]"


def provenance(prefix: str, info: dict, *extra: tuple[str, str, str, str]) -> dict:
    """What templates/shared/provenance.*.j2 declare: the fixturegen version and the sources' SHA-256
    (and `extra` items, e.g. a plan's hash) as macros `<PREFIX>_<NAME>` and arrays `<prefix>_<name>`."""
    items = [("FIXTUREGEN_VERSION", "fixturegen_version", info["version"], "fixturegen that generated this code"),
             ("SOURCE_SHA256", "source_sha256", info["source_hash"],
              "SHA-256 over the station's sources' bytes, in the order listed above"), *extra]
    return {"prefix": prefix, "PREFIX": prefix.upper(), "entries": items}


@dataclass(frozen=True)
class CBackend:
    folder: str = "c"

    def parameters(self, spec: FunctionSpec, precision: Precision = DOUBLE) -> str:
        return ", ".join([c_parameter(a, False, precision.type) for a in spec.inputs]
                         + [c_parameter(a, True, precision.type) for a in spec.outputs])

    def body(self, model: CodeModel, precision: Precision = DOUBLE) -> list[str]:
        statements = precision.statements
        printer = statements.printer(model)
        lines = [f"const {precision.type} {name} = {argument.name}[{i}];" for name, argument, i in model.unpack]
        lines += statements.core(model, printer)
        # After the declarations: C90-style blocks (MISRA, older compilers) declare first.
        lines += [f"(void){a.name}; /* unused here; every station's {model.spec.name} takes the same inputs */"
                  for a in model.unused_inputs]
        lines += [f"{argument.name}[{i}] = {printer.print(expression)};" for argument, i, expression in model.outputs]
        return lines

    def variants(self, function: dict) -> list[dict]:
        """The double and the float definition of one function, for the templates."""
        return [{"name": function["full_name"] + p.suffix, "type": p.type,
                 "parameters": self.parameters(function["spec"], p), "body": self.body(function["model"], p)}
                for p in PRECISIONS]

    def files(self, context, render) -> dict[str, str]:
        station = context["station"]
        for function in context["functions"]:
            function["variants"] = self.variants(function)
        guard = f"FIXTUREGEN_{station.upper()}_H"
        context = {**context, "provenance": provenance(station, context["info"])}
        return {
            f"{self.folder}/{station}.h": render("c/header.h.j2", context, guard=guard),
            f"{self.folder}/{station}.c": render("c/source.c.j2", context),
            f"{self.folder}/example_main.c": render("c/example_main.c.j2", context),
            f"{self.folder}/{station}.cmake": render("c/fragment.cmake.j2", context),
            f"{self.folder}/{station}.mk": render("c/fragment.mk.j2", context),
        }
