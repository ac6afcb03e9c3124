"""One small configuration object per target language: how to print a lowered function."""

from .c import CBackend
from .casadi import CasadiBackend
from .python import PythonBackend

BACKENDS = (CBackend(), PythonBackend(), CasadiBackend())

__all__ = ["BACKENDS", "CBackend", "CasadiBackend", "PythonBackend"]
