"""One calibration from a plan and a recording, as `fixturegen calibrate` runs it and the Python API
offers it: the estimate with the chosen references, the other variant for the paper's Table 1
comparison, the identifiability of the fixture's deviations and, optionally, their joint estimate.

    run = calibrate_plan(plan, recording, CalibrationModel(), compensation=True)
    write_outputs(run, "cal", device_id="SN-0042")     # calibration.json, report.md, SVG plots
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import replace_folder
from .estimator import CalibrationError, CalibrationModel, CalibrationResult, NoiseDensities, calibrate
from ..errors import FixtureError, Location
from ..hashing import file_hash
from ..model.plan import Plan
from .recording import Recording


@dataclass
class CalibrationRun:
    plan: Plan
    recording: Recording
    model: CalibrationModel
    compensation: bool
    tests: list  # segments of the chosen variant
    result: CalibrationResult
    comparison: CalibrationResult  # the other variant (with / without compensation)
    identifiability: object | None
    joint: object | None
    hashes: dict


def noise_of(result: CalibrationResult) -> NoiseDensities:
    return NoiseDensities(result.solutions["accelerometer"].noise_density, result.solutions["gyroscope"].noise_density)


def recording_hash(recording: Recording) -> str:
    """SHA-256 of the recording's file, or of its columns' bytes when it was built from arrays."""
    if recording.source and Path(recording.source).is_file():
        return file_hash(recording.source)
    digest = hashlib.sha256()
    for name, values in recording.columns().items():
        digest.update(name.encode() + b"\0" + np.ascontiguousarray(values).tobytes())
    return digest.hexdigest()


def calibrate_plan(plan: Plan, recording: Recording, model: CalibrationModel | None = None, compensation: bool = True,
                   estimate_deviations: bool = False, deviation_priors: bool = True,
                   progress: bool | None = None, force: bool = False, weighting: str = "tests") -> CalibrationRun:
    """Calibrate `recording` against `plan`'s references, with the fixture's measured deviations
    (`compensation=True`) or with none; the other variant is run too, for the Table 1 comparison.

    `estimate_deviations`: also estimate the deviations and the table azimuth (Gauss-Newton, CasADi),
    with the station file's measurements as priors, or from the data alone (`deviation_priors=False`;
    the azimuth keeps its prior), which needs them observable. A coefficient the plan does not determine is
    refused (FixtureError naming it, exit 2 in the CLI) unless `force`. `weighting`: estimator.WEIGHTINGS."""
    from .observability import PlanFunctions, analyse, bins_from_segments
    from .segments import reference_models, turns_between, variant_segments

    model = model or CalibrationModel()
    kind, other = ("measured", "zero") if compensation else ("zero", "measured")
    # The other variant's references are a constant turn of these when only fixture deviations differ
    # (segments.constant_turn): turned inside the accumulation, not evaluated again.
    tests, other_tests, turns = variant_segments(plan, recording, reference_models(plan, kind),
                                                 reference_models(plan, other), turns_between(plan, kind, other))
    variants = [(compensation, tests, None), (not compensation, other_tests, turns)]
    runs = {}
    for compensated, tests, turned in variants:
        try:
            runs[compensated] = (tests, calibrate(tests, model, progress=progress, force=force, weighting=weighting,
                                                  reference_turns=turned))
        except CalibrationError as error:
            rank = "not observable" in str(error) or "no test excites" in str(error)  # forcing cannot help
            raise FixtureError(Location(str(plan.path), field="model"), str(error),
                               "estimate fewer coefficients (the plan's model: section, --accelerometer-K, "
                               "--gyroscope-K, --G-form)" + ("" if rank else ", or --force")) from None
    tests, result = runs[compensation]
    hashes = {"station": plan.station.source_hash(), "plan": file_hash(plan.path), "recording": recording_hash(recording)}
    identifiability = joint = None
    if all(t.tilt is not None and t.index is not None for t in tests):
        functions = PlanFunctions.from_plan(plan)  # every mounting the plan's tests use, one parameter vector
        identifiability = analyse(functions, bins_from_segments(tests), model, noise_of(result),
                                  functions.parameters(compensated=compensation))
        if estimate_deviations:
            joint = _joint_estimate(plan, tests, functions, identifiability, model, result, deviation_priors)
    elif estimate_deviations:
        raise FixtureError(Location(recording.source or "recording"), "estimating deviations needs the table "
                           "angles per sample", "segments with `tilt` and `index` arrays")
    return CalibrationRun(plan, recording, model, compensation, tests, result, runs[not compensation][1],
                          identifiability, joint, hashes)


def _joint_estimate(plan, tests, functions, identifiability, model, result, deviation_priors: bool):
    from .observability import estimate_jointly

    priors = True
    if not deviation_priors:
        hidden = [f.name for f in identifiability.findings[:-1] if not np.isfinite(f.joint_sigma)]
        if hidden:
            raise FixtureError(Location(str(plan.path)), f"--no-deviation-priors: {', '.join(hidden)} cannot be "
                               "estimated from this plan and model (see the identifiability report)",
                               "keep the station's measurements as priors, or use a plan with mountings "
                               "or a lower-triangular K that observes them")
        priors = [functions.parameter_names[-1]]  # the azimuth keeps its measurement
    return estimate_jointly(tests, functions, model, noise_of(result), start=result, use_priors=priors)


#: What `write_outputs` puts in a calibrate output folder (and all that such a folder may hold): the
#: residual plots are SVG (`plots="svg"`, the default), PNG or none.
OUTPUT_FILES = ("calibration.json", "report.md", "residuals_accelerometer.svg", "residuals_gyroscope.svg",
                "residuals_accelerometer.png", "residuals_gyroscope.png")


def recording_notes(recording: Recording) -> tuple[str, ...]:
    """What reading left out of the recording, one line each: rows excluded (non-finite values) and tests
    of the plan that are missing (--allow-missing-tests). The report carries them; the CLI prints them."""
    notes = tuple(f"on reading, {exclusion}" for exclusion in recording.exclusions)
    if recording.missing_tests:
        from .recording import missing_tests_note

        them = "them" if len(recording.missing_tests) > 1 else "it"
        notes += (f"{missing_tests_note(recording.missing_tests)}; calibrated without {them} (--allow-missing-tests)",)
    return notes


def write_outputs(run: CalibrationRun, out: str | Path, device_id: str | None = None,
                  plots: str = "svg") -> tuple[Path, Path]:
    """calibration.json (validated against its schema, with provenance) and report.md with its plots
    (`plots`: "svg", "png" (matplotlib) or "none"), into `out` as one set (atomic.replace_folder): a run
    killed at any moment leaves the previous run's folder whole, never a mix of the two runs. Returns the
    final paths of calibration.json and report.md."""
    from .report import check_plot_kind, provenance, write_calibration_json, write_report

    check_plot_kind(plots)  # before any file is written

    out = Path(out)
    origin = provenance(run.plan.station.name, run.plan.name, device_id)
    why = run.plan.station.earth_rate_omission
    notes = () if why is None else (
        f"{why}: the references leave out the earth rate (15.04 deg/h; its component along each gyro axis goes "
        "into that gyro's bias, and a gyro K cannot use it).",)
    notes += recording_notes(run.recording)

    def fill(folder: Path) -> None:
        write_calibration_json(folder / "calibration.json", run.result, run.hashes, run.compensation, run.joint,
                               origin)
        write_report(folder, run.result, run.hashes, run.compensation, comparison=run.comparison,
                     identifiability=run.identifiability, joint=run.joint,
                     title=f"Calibration: {run.plan.station.name}", notes=notes, plots=plots)

    replace_folder(out, fill, only=OUTPUT_FILES)
    return out / "calibration.json", out / "report.md"
