"""fixturegen: derive, verify and generate code for fixture compensation in INS turntable calibration.

Conventions (frames, DCMs, units): docs/conventions.md.
"""

__version__ = "0.1.0"
