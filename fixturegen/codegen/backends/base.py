"""What the backends share: printing a CodeModel's statements in a given syntax."""

from __future__ import annotations

from dataclasses import dataclass

from ..printer import CodeModel, ExpressionPrinter


@dataclass(frozen=True)
class Statements:
    """How one language writes the pieces of a straight-line function."""

    literal: str  # format of a constant's digits, e.g. "{}F" (C float)
    sin: str
    cos: str
    local: str  # format of a local: "{name}" and "{value}"
    explicit_precedence: bool = False

    def printer(self, model: CodeModel) -> ExpressionPrinter:
        return ExpressionPrinter(self.literal.format, model.constants,
                                 explicit_precedence=self.explicit_precedence)

    def core(self, model: CodeModel, printer: ExpressionPrinter) -> list[str]:
        """Angles, hoisted trig and temporaries, in dependency order."""
        lines = []
        for name, angle in model.angles:
            lines.append(self.local.format(name=name, value=printer.print(angle)))
        for trig in model.trig:
            function = self.sin if trig.function == "sin" else self.cos
            lines.append(self.local.format(name=trig.name, value=f"{function}({trig.angle})"))
        for symbol, expression in model.temporaries:
            lines.append(self.local.format(name=symbol.name, value=printer.print(expression)))
        return lines
