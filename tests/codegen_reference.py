"""Independent evaluation for the code-generation tests: products of elementary rotation matrices of
the files' own chains (not the canonical chain, not the closed form), in numpy, vectorised.

Derivatives (Jacobian, rate axes) by complex step, which is exact to rounding: f'(x) = Im f(x + ih)/h.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from fixturegen.derivation.derive import OMEGA, StationDerivation
from fixturegen.model.symbols import AZIMUTH, G, INDEX, LAT, TILT

STEP = 1e-30


def _elementary(axis: str, q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    one, zero = np.ones_like(q), np.zeros_like(q)
    rows = {"x": [[one, zero, zero], [zero, c, s], [zero, -s, c]],
            "y": [[c, zero, -s], [zero, one, zero], [s, zero, c]],
            "z": [[c, s, zero], [-s, c, zero], [zero, zero, one]]}[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


class Reference:
    """Evaluates a station's chains at arrays of inputs (real or complex)."""

    def __init__(self, sd: StationDerivation):
        self.sd = sd
        self.symbols = [TILT, INDEX, AZIMUTH, LAT, G, *sd.deviation_symbols]
        fixture = sd.station.fixture
        self.full = list(sd.station.turntable.chain) + list(fixture.chain) + list(fixture.correction)
        zero = {d.symbol: 0 for d in fixture.deviations}
        self.actual = list(fixture.chain) + list(fixture.correction)
        self.nominal = [r.subs(zero) for r in fixture.chain]
        self._angles = {}

    def _angle(self, expression, values):
        key = sp.srepr(expression)
        if key not in self._angles:
            self._angles[key] = sp.lambdify(self.symbols, expression, "numpy")
        return np.broadcast_to(self._angles[key](*values) + 0 * values[0], values[0].shape)

    def product(self, chain, values) -> np.ndarray:
        result = np.broadcast_to(np.eye(3), values[0].shape + (3, 3)).astype(values[0].dtype)
        for rotation in chain:
            result = _elementary(rotation.axis, self._angle(rotation.angle, values)) @ result
        return result

    def columns(self, point: np.ndarray) -> list[np.ndarray]:
        """Inputs as a list of arrays, one per symbol, from an (N, n_inputs) array."""
        return [point[:, i] for i in range(point.shape[1])]

    def correction(self, point):
        v = self.columns(point)
        return self.product(self.actual, v) @ np.swapaxes(self.product(self.nominal, v), -1, -2)

    def dcm(self, point):
        return self.product(self.full, self.columns(point))

    def reference(self, point):
        v = self.columns(point)
        c = self.product(self.full, v)
        lat, g = v[3], v[4]
        f = -g[:, None] * c[..., :, 2]
        w_n = float(OMEGA) * np.stack([np.cos(lat), np.zeros_like(lat), -np.sin(lat)], axis=-1)
        w = np.einsum("nij,nj->ni", c, w_n)
        return f, w

    def reference_jacobian(self, point):
        n_dev = len(self.sd.deviation_symbols)
        jf, jw = np.zeros(point.shape[:1] + (3, n_dev)), np.zeros(point.shape[:1] + (3, n_dev))
        for k in range(n_dev):
            shifted = point.astype(complex)
            shifted[:, 5 + k] += 1j * STEP
            f, w = self.reference(shifted)
            jf[..., k], jw[..., k] = f.imag / STEP, w.imag / STEP
        f, w = self.reference(point)
        return f, w, jf, jw

    def rate_axes(self, point):
        """omega from [omega x] = -dC/dq C^T for each table axis (passive DCM, conventions.md)."""
        c = self.dcm(point)
        result = []
        for column in (0, 1):  # tilt, index
            shifted = point.astype(complex)
            shifted[:, column] += 1j * STEP
            dc = self.dcm(shifted).imag / STEP
            s = -dc @ np.swapaxes(c, -1, -2)
            result.append(np.stack([s[:, 2, 1], s[:, 0, 2], s[:, 1, 0]], axis=-1))
        return tuple(result)


def random_inputs(sd: StationDerivation, count: int, seed: int = 7) -> np.ndarray:
    """(count, 5 + n_dev) inputs: full turns of the table and site ranges; deviations half within
    their declared range and half far outside it (the closed form is exact everywhere)."""
    rng = np.random.default_rng(seed)
    columns = [rng.uniform(-np.pi, np.pi, count), rng.uniform(-np.pi, np.pi, count),
               rng.uniform(-np.pi, np.pi, count), rng.uniform(-np.pi / 2, np.pi / 2, count),
               rng.uniform(9.78, 9.84, count)]
    for deviation in sd.station.fixture.deviations:
        lo, hi = float(deviation.range[0]), float(deviation.range[1])
        inside = rng.uniform(lo, hi, count)
        wide = rng.uniform(-1.0, 1.0, count)
        columns.append(np.where(np.arange(count) % 2 == 0, inside, wide))
    return np.stack(columns, axis=1)
