"""The INS error models: forward (what the sensors output) and inverse (`apply`: calibrated outputs).

Accelerometer triad (SI: m/s^2)::

    forward:  f_meas = b_a + (I + K_a) f + K2_a * (f * f)          (* elementwise)
    inverse:  f = (I + K_a)^-1 (f_meas - b_a - K2_a * (f * f)), solved by fixed-point iteration
              (exact for K2_a = 0; for K2_a != 0 the iteration contracts by |K2_a| |f| ~ 1e-4 per step)

Gyro triad (SI: rad/s; G in rad/s per m/s^2)::

    forward:  w_meas = b_g + (I + K_g) w + G f
    inverse:  w = (I + K_g)^-1 (w_meas - b_g - G f)      with f the *true* specific force

K holds the scale-factor errors on its diagonal and misalignments off it (docs/calibration.md).
Noise is not part of the model here; the simulator adds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..units import ARCSEC, DEG

#: Engineering units used in reports (files store SI).
G0 = 9.80665  # standard gravity, m/s^2: the 'g' of micro-g, micro-g/g^2 and deg/h/g
MICRO_G = 9.80665e-6  # m/s^2
DEG_PER_HOUR = DEG / 3600.0  # rad/s
PPM = 1e-6
#: Fixed-point steps of the inverse of a K2 term (AccelerometerModel.apply): each gains ~4 digits.
K2_ITERATIONS = 4


def _vector(value, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,):
        raise ValueError(f"{name} must have 3 elements, got shape {array.shape}")
    return array


def _matrix(value, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3, 3):
        raise ValueError(f"{name} must be 3x3, got shape {array.shape}")
    return array


@dataclass
class AccelerometerModel:
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s^2
    K: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # dimensionless
    K2: np.ndarray | None = None  # 1/(m/s^2), quadratic (f*f) coefficient per axis

    def __post_init__(self):
        self.bias = _vector(self.bias, "accelerometer bias")
        self.K = _matrix(self.K, "accelerometer K")
        self.K2 = None if self.K2 is None else _vector(self.K2, "accelerometer K2")

    def forward(self, f: np.ndarray) -> np.ndarray:
        """Sensor output for true specific force `f` (..., 3)."""
        f = np.asarray(f, dtype=float)
        out = self.bias + f @ (np.eye(3) + self.K).T
        if self.K2 is not None:
            out = out + self.K2 * f * f
        return out

    def apply(self, f_meas: np.ndarray, iterations: int = K2_ITERATIONS) -> np.ndarray:
        """Calibrated specific force from raw outputs (..., 3): the inverse of `forward`."""
        f_meas = np.asarray(f_meas, dtype=float)
        inverse = np.linalg.inv(np.eye(3) + self.K)
        f = (f_meas - self.bias) @ inverse.T
        if self.K2 is not None:
            for _ in range(iterations):
                f = (f_meas - self.bias - self.K2 * f * f) @ inverse.T
        return f


@dataclass
class GyroModel:
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s
    K: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # dimensionless
    G: np.ndarray | None = None  # rad/s per m/s^2 (g-sensitivity)

    def __post_init__(self):
        self.bias = _vector(self.bias, "gyro bias")
        self.K = _matrix(self.K, "gyro K")
        self.G = None if self.G is None else _matrix(self.G, "gyro G")

    def forward(self, w: np.ndarray, f: np.ndarray | None = None) -> np.ndarray:
        """Sensor output for true angular rate `w` (..., 3) and specific force `f` (..., 3)."""
        out = self.bias + np.asarray(w, dtype=float) @ (np.eye(3) + self.K).T
        if self.G is not None:
            out = out + np.asarray(f, dtype=float) @ self.G.T
        return out

    def apply(self, w_meas: np.ndarray, f: np.ndarray | None = None) -> np.ndarray:
        """Calibrated angular rate from raw outputs; `f` is the (calibrated) specific force."""
        corrected = np.asarray(w_meas, dtype=float) - self.bias
        if self.G is not None:
            corrected = corrected - np.asarray(f, dtype=float) @ self.G.T
        return corrected @ np.linalg.inv(np.eye(3) + self.K).T


@dataclass
class ImuModel:
    """The error model of one INS: both triads."""

    accelerometer: AccelerometerModel = field(default_factory=AccelerometerModel)
    gyroscope: GyroModel = field(default_factory=GyroModel)

    def apply(self, f_meas: np.ndarray, w_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated (f, w) from raw accelerometer and gyro outputs, arrays of shape (..., 3)."""
        f = self.accelerometer.apply(f_meas)
        return f, self.gyroscope.apply(w_meas, f)

    def to_dict(self) -> dict:
        """SI values as nested lists (the layout of calibration.json without sigmas)."""
        acc = {"bias": self.accelerometer.bias.tolist(), "K": self.accelerometer.K.tolist()}
        if self.accelerometer.K2 is not None:
            acc["K2"] = self.accelerometer.K2.tolist()
        gyr = {"bias": self.gyroscope.bias.tolist(), "K": self.gyroscope.K.tolist()}
        if self.gyroscope.G is not None:
            gyr["G"] = self.gyroscope.G.tolist()
        return {"accelerometer": acc, "gyroscope": gyr}

    @classmethod
    def from_dict(cls, data: dict) -> "ImuModel":
        acc, gyr = data.get("accelerometer", {}), data.get("gyroscope", {})
        return cls(AccelerometerModel(acc.get("bias", np.zeros(3)), acc.get("K", np.zeros((3, 3))), acc.get("K2")),
                   GyroModel(gyr.get("bias", np.zeros(3)), gyr.get("K", np.zeros((3, 3))), gyr.get("G")))


__all__ = ["AccelerometerModel", "GyroModel", "ImuModel", "K2_ITERATIONS", "G0", "MICRO_G", "DEG_PER_HOUR", "PPM", "ARCSEC"]
