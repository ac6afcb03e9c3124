"""One quadrature rule for the mean of a reference over a sample interval (increments of a turning
table): the estimator's segments, the simulator, the observability bins and the generated
calibrators all use these nodes, so their references agree to the last bit."""

import math

import numpy as np

#: 3-point Gauss-Legendre nodes on [0, 1] and weights (summing to 1): exact to ~1e-17 relative for the
#: interval means of a constant-rate test.
GL_NODES = 0.5 + 0.5 * np.array([-math.sqrt(3 / 5), 0.0, math.sqrt(3 / 5)])
GL_WEIGHTS = np.array([5 / 18, 8 / 18, 5 / 18])
