"""The Python API: the main jobs of fixturegen as functions (re-exported by `import fixturegen`).

Every function takes paths or loaded objects, and raises `fixturegen.FixtureError` on bad input with
the file, line and field. A walk-through: docs/api.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

PathLike = str | Path


def load(path: PathLike):
    """Load and check a turntable, fixture or station file (its references too)."""
    from .model.documents import load as load_document

    return load_document(path)


def derive(document):
    """Closed-form matrices of a fixture, turntable or station (document or path): C_T_B, C_B_X, C_N_X,
    f_B, w_B, ... as SymPy expressions."""
    from .derivation.derive import derive as derive_document

    return derive_document(load(document) if isinstance(document, (str, Path)) else document)


def verify(document, points: int = 100):
    """Derive and verify: proper rotation, identity at zero deviations, the file's invariants.
    `report.holds` says whether all hold; `report.text()` lists each property."""
    from .derivation.verify import verify as verify_derivation

    return verify_derivation(derive(document), points=points)


def evaluate(document, **inputs) -> dict:
    """Matrices, correction metrics and (for a station) f_B, w_B at the measured deviations, with
    keyword inputs overriding: radians as numbers, or texts with a unit, e.g. tilt="90 deg", index=0.0."""
    from .derivation.evaluate import evaluate as evaluate_document

    return evaluate_document(load(document) if isinstance(document, (str, Path)) else document, inputs)


def load_plan(path: PathLike):
    """Load and check a test plan (its station and mountings too)."""
    from .model.plan import load_plan as load

    return load(path)


def load_truth(path: PathLike):
    """Load and check a truth file: the simulated INS's error model, deviations and table noise."""
    from .calibration.simulate import load_truth as load

    return load(path)


def simulate(plan, truth, seed: int = 0):
    """A simulated recording of `plan` (Plan or path) for the INS and deviations of `truth` (Truth or path)."""
    from .calibration.simulate import simulate as simulate_plan

    plan = load_plan(plan) if isinstance(plan, (str, Path)) else plan
    truth = load_truth(truth) if isinstance(truth, (str, Path)) else truth
    return simulate_plan(plan, truth, seed)


def read_recording(path: PathLike, plan=None, allow_missing_tests: bool = False):
    """Read and check a CSV or NPZ recording (with a plan: its tests, sample rate and static durations
    too; every planned test must be there unless `allow_missing_tests`, then `.missing_tests` lists them)."""
    from .calibration.recording import read_recording as read

    return read(path, plan=load_plan(plan) if isinstance(plan, (str, Path)) else plan,
                allow_missing_tests=allow_missing_tests)


def recording_from_arrays(columns: Mapping[str, np.ndarray], plan=None, allow_missing_tests: bool = False):
    """A recording from numpy arrays named as the file columns (time_s, test_id, acc_x, ..., gyr_z), with
    every check of read_recording."""
    from .calibration.recording import recording_from_arrays as from_arrays

    return from_arrays(columns, plan=load_plan(plan) if isinstance(plan, (str, Path)) else plan,
                       allow_missing_tests=allow_missing_tests)


def write_recording(path: PathLike, recording) -> None:
    """Write a recording as CSV or NPZ (by suffix), atomically."""
    from .calibration.recording import write_recording as write

    write(path, recording)


def calibrate(plan, recording, model=None, compensation: bool = True, estimate_deviations: bool = False):
    """Estimate the INS error model from a recording of `plan`: a CalibrationRun with `.result`
    (coefficients, sigmas, residuals), `.comparison` (the other compensation variant),
    `.identifiability` and `.joint`. `model` is a CalibrationModel (default: full K, no K2, no G)."""
    from .calibration.compiled import load_plan_for_calibration
    from .calibration.run import calibrate_plan

    if isinstance(plan, (str, Path)):  # the joint estimate needs the derivation; the rest runs compiled
        plan = load_plan(plan) if estimate_deviations else load_plan_for_calibration(plan)
    recording = read_recording(recording, plan) if isinstance(recording, (str, Path)) else recording
    return calibrate_plan(plan, recording, model, compensation, estimate_deviations)


def write_calibration(run, out: PathLike, device_id: str | None = None, plots: str = "svg") -> Path:
    """Write calibration.json (with provenance, validated against its schema) and report.md into `out`,
    with its residual plots as `plots`: "svg" (default), "png" (matplotlib) or "none"."""
    from .calibration.run import write_outputs

    return write_outputs(run, out, device_id, plots)[0]


def load_calibration(path: PathLike):
    """Read and check a calibration.json: `.model` is the ImuModel, `.document` the whole file."""
    from .calibration.apply import load_calibration as load

    return load(path)


def apply(calibration, recording):
    """Calibrated outputs: `recording` (Recording or path) with acc and gyr through the inverse error
    model of `calibration` (calibration.json path, Calibration or ImuModel)."""
    from .calibration.apply import apply_calibration

    calibration = load_calibration(calibration) if isinstance(calibration, (str, Path)) else calibration
    recording = read_recording(recording) if isinstance(recording, (str, Path)) else recording
    return apply_calibration(calibration, recording)


def init_workspace(directory: PathLike, example: str = "all") -> list[Path]:
    """Write a new workspace (fixturegen.toml, example fixtures, README, CI example) into a new folder."""
    from .workspace import init_workspace as init

    return init(directory, example)
