"""The symbols every derivation shares: test variables, site quantities and earth rate.

Deviation symbols are made per fixture from their names (model.py). All are real, so that sympy
may simplify conjugates and absolute values away.
"""

import sympy as sp

#: Outer (tilt) axis angle of the turntable, rad.
TILT = sp.Symbol("tilt", real=True)
#: Inner (index) axis angle, rad.
INDEX = sp.Symbol("index", real=True)
#: Table azimuth: from true North to the tilt axis, about Down, rad.
AZIMUTH = sp.Symbol("A", real=True)
#: Site geodetic latitude, rad.
LAT = sp.Symbol("lat", real=True)
#: Local gravity magnitude, m/s^2.
G = sp.Symbol("g", positive=True)
#: Table rates about the tilt and index axes, rad/s (rate tests).
TILT_RATE = sp.Symbol("tilt_rate", real=True)
INDEX_RATE = sp.Symbol("index_rate", real=True)

#: Names a deviation may not take.
RESERVED_NAMES = frozenset({"tilt", "index", "A", "lat", "g", "pi", "tilt_rate", "index_rate", "Omega"})
