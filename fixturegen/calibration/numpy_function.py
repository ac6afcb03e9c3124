"""numpy functions that sympy's `lambdify` writes, kept as their source text.

A `NumpyFunction` runs exactly the code lambdify generated, in the namespace lambdify gives it
(numpy's and numpy.linalg's names, `I = 1j`), so its numbers are lambdify's. Unlike lambdify's function
it pickles (as its source and byte code) and runs without importing sympy: what the compiled plans of
calibration (compiled.py) keep between runs.
"""

from __future__ import annotations

import itertools
import marshal
import sys
from typing import Any

#: What lambdify's "numpy" module set puts in the namespace of the code it generates (sympy's
#: utilities/lambdify.py, MODULES["numpy"]: `import numpy; from numpy import *; from numpy.linalg import *`,
#: then I = 1j; heaviside is numpy's own name). Taken from the modules' attributes rather than by `import *`, which would
#: load numpy's lazy submodules (f2py, testing: a tenth of a second) that generated code never uses.
_NAMESPACE: dict[str, Any] = {}
_NAMES = itertools.count()


def _namespace() -> dict[str, Any]:
    if not _NAMESPACE:
        import numpy
        import numpy.linalg

        _NAMESPACE.update({k: v for k, v in vars(numpy).items() if not k.startswith("__")})
        _NAMESPACE.update({k: v for k, v in vars(numpy.linalg).items() if not k.startswith("_")})
        _NAMESPACE.update(numpy=numpy, I=1j)
    return _NAMESPACE


def byte_code(source: str, filename: str, marshalled: tuple[str, bytes] | None = None):
    """The code object of `source`: from `marshalled` = (cache tag, marshal.dumps(code)) when it was made by
    this Python (sys.implementation.cache_tag), else compiled. What pickles carry so that a process which
    loads a compiled plan does not compile its functions again (~13 ms for a station)."""
    if marshalled is not None and marshalled[0] == sys.implementation.cache_tag:
        return marshal.loads(marshalled[1])
    return compile(source, filename, "exec")


def marshalled(code) -> tuple[str, bytes]:
    """(cache tag, bytes) of a code object, for byte_code."""
    return sys.implementation.cache_tag, marshal.dumps(code)


class NumpyFunction:
    """A lambdified function of fixturegen's own expressions, callable, picklable as its source."""

    def __init__(self, source: str, name: str = "_lambdifygenerated", code: tuple[str, bytes] | None = None):
        self.source = source
        self.name = name
        self._function = None
        self._code = byte_code(source, f"<fixturegen lambdified {next(_NAMES)}>", code)

    @classmethod
    def lambdify(cls, arguments, expressions, cse: bool = True) -> "NumpyFunction":
        """sympy.lambdify(arguments, expressions, modules="numpy", cse=cse), kept as its source."""
        import inspect

        import sympy as sp

        function = sp.lambdify(arguments, expressions, modules="numpy", cse=cse)
        return cls(inspect.getsource(function), function.__name__)

    def _compiled(self):
        if self._function is None:
            namespace = dict(_namespace())
            # Our own generated code (from the derivation, or a cache entry fixturegen wrote); a file name of
            # its own per function, so that tracebacks and profiles tell them apart.
            exec(self._code, namespace)  # noqa: S102
            self._function = namespace[self.name]
        return self._function

    def __call__(self, *arguments):
        return self._compiled()(*arguments)

    def __getstate__(self) -> dict:
        return {"source": self.source, "name": self.name, "code": marshalled(self._code)}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["source"], state["name"], state.get("code"))


__all__ = ["NumpyFunction"]
