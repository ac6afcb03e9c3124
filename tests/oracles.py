"""Test oracles: the naive reference solution of the estimator, every sample's regression row stacked into
one numpy `lstsq` per triad (same weights). Used to check the sufficient-statistics path of
fixturegen.calibration.estimator and, in benchmarks/bench_calibrate.py, as an accuracy cross-check."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from fixturegen.calibration.estimator import TRIADS, CalibrationModel, NoiseDensities, SegmentLike, regressors


def stacked_lstsq(segments: Iterable[SegmentLike], model: CalibrationModel = CalibrationModel(),
                  noise: NoiseDensities | None = None) -> dict[str, np.ndarray]:
    """The naive reference solution: every sample's regression row stacked, numpy `lstsq`, per triad.

    Used to check the sufficient-statistics path and as the benchmark's baseline; same weights.
    """
    segments = list(segments)
    out = {}
    for triad in TRIADS:
        rows, targets, rates = [], [], []
        for segment in segments:
            f, w = np.asarray(segment.f_ref, float), np.asarray(segment.w_ref, float)
            measured = np.asarray(segment.acc if triad == "accelerometer" else segment.gyr, float)
            rows.append(regressors(triad, f, w))
            targets.append(measured - (f if triad == "accelerometer" else w))
            time = np.asarray(segment.time, float)
            n = time.shape[0]
            rate = (n - 1) / (time[-1] - time[0])
            rates.append(np.full(n, rate))
        z, e, rate = np.vstack(rows), np.vstack(targets), np.concatenate(rates)
        if model.k_form(triad) == "symmetric":  # coefficients shared by sensor axes: one stacked system
            out[triad] = stacked_coupled(z, e, rate, model, triad, noise)
            continue
        theta = np.zeros((3, 7))
        for axis in range(3):
            columns = model.columns(triad, axis)
            weight = 1.0 / rate if noise is None else 1.0 / (noise.density(triad)[axis] ** 2 * rate)
            root = np.sqrt(weight)[:, None]
            values, *_ = np.linalg.lstsq(z[:, columns] * root, e[:, axis] * root[:, 0], rcond=None)
            theta[axis, columns] = values
        out[triad] = np.array([theta[i, j] for i, j in model.parameter_entries(triad)])
    return out


def stacked_coupled(z: np.ndarray, e: np.ndarray, rate: np.ndarray, model: CalibrationModel, triad: str,
                     noise: NoiseDensities | None) -> np.ndarray:
    """stacked_lstsq of a triad whose coefficients couple sensor axes: all three axes' rows, times the basis."""
    basis = model.basis(triad)
    design, target = [], []
    for axis in range(3):  # sensor axis i's rows see only row i of Theta: rows 7 i .. 7 i + 6 of B
        weight = 1.0 / rate if noise is None else 1.0 / (noise.density(triad)[axis] ** 2 * rate)
        root = np.sqrt(weight)[:, None]
        design.append((z * root) @ basis[7 * axis:7 * axis + 7])
        target.append(e[:, axis] * root[:, 0])
    values, *_ = np.linalg.lstsq(np.vstack(design), np.concatenate(target), rcond=None)
    return values
