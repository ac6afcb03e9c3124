"""`fixturegen apply`: calibrated outputs from raw ones, by the inverse of the documented error model.

Forward (docs/calibration.md), what the INS outputs for true specific force f and angular rate w:

    f_meas = b_a + (I + K_a) f + K2_a (f*f)          w_meas = b_g + (I + K_g) w + G f

Inverse, what `apply` computes (ImuModel.apply): f = (I + K_a)^-1 (f_meas - b_a - K2_a (f*f)), by fixed-point
iteration when K2 is present (it contracts by |2 K2 f|, ~1e-4), then w = (I + K_g)^-1 (w_meas - b_g - G f)
with the calibrated f. Increments (dv, dth) are calibrated as rates over their sample interval and
written back as increments: the output has the input's columns, in CSV or NPZ by the output's suffix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path


from ..atomic import check_folder_name
from ..errors import FixtureError, Location
from .imu_model import ImuModel
from .recording import Recording, read_recording, write_recording


@dataclass(frozen=True)
class Calibration:
    """A calibration.json: the error model and the file's provenance."""

    model: ImuModel
    document: dict
    path: str

    @property
    def device_id(self) -> str | None:
        return self.document.get("device_id")


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration.json against its schema (fixturegen/model/schema/calibration.json)."""
    import jsonschema

    from .report import calibration_schema

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise FixtureError(Location(str(path)), f"cannot read the calibration file ({error})",
                           "give the calibration.json that `fixturegen calibrate` wrote") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise FixtureError(Location(str(path), error.lineno, error.colno), f"not valid JSON: {error.msg}",
                           "give the calibration.json that `fixturegen calibrate` wrote") from None
    errors = sorted(jsonschema.Draft202012Validator(calibration_schema()).iter_errors(document),
                    key=lambda e: list(map(str, e.absolute_path)))
    if errors:
        error = errors[0]
        field = ".".join(map(str, error.absolute_path)) or "(top level)"
        raise FixtureError(Location(str(path), field=field), error.message,
                           "a calibration.json of schema fixturegen.calibration/1 (docs/calibration.md)")
    return Calibration(ImuModel.from_dict(document), document, str(path))


def apply_calibration(calibration: Calibration | ImuModel, recording: Recording) -> Recording:
    """The recording with calibrated accelerometer and gyro outputs (everything else as it was)."""
    model = calibration.model if isinstance(calibration, Calibration) else calibration
    f, w = model.apply(recording.acc, recording.gyr)
    out = replace(recording, acc=f, gyr=w, exclusions=list(recording.exclusions))
    if recording.from_increments:
        out = replace(out, dv=f * recording.dt, dth=w * recording.dt)
    return out


def apply_file(calibration_path: str | Path, recording_path: str | Path, out_path: str | Path) -> Recording:
    """`fixturegen apply`: read, calibrate and write (atomically; CSV or NPZ by `out_path`'s suffix)."""
    out_path = Path(out_path)
    if out_path.suffix.lower() not in (".csv", ".npz"):
        raise FixtureError(Location("--out"), f"{out_path}: unknown output format {out_path.suffix or '(none)'!r}",
                           "name the output file .csv or .npz")
    if out_path.is_dir():
        raise FixtureError(Location("--out"), f"{out_path} is a folder", "give a file name ending in .csv or .npz")
    check_folder_name(out_path.parent, valid="give the output file a path in folders (missing ones are created)")
    if out_path.exists() and Path(recording_path).exists() and out_path.samefile(recording_path):
        # The raw recording is what every later calibration needs: never replaced by its calibrated copy.
        raise FixtureError(Location("--out"), f"{out_path} is the input recording",
                           "give a new file name for the calibrated outputs (e.g. recording_calibrated.npz)")
    calibration = load_calibration(calibration_path)
    recording = read_recording(recording_path)
    applied = apply_calibration(calibration, recording)
    write_recording(out_path, applied)
    return applied


__all__ = ["Calibration", "apply_calibration", "apply_file", "load_calibration"]
