"""calibration.json (SI, with sigmas and input hashes) and the Markdown report with residual plots.

calibration.json, schema `fixturegen.calibration/1` (docs/calibration.md)::

    {"schema": "fixturegen.calibration/1",
     "units": {...},                       # the SI unit of every field
     "model": {"accelerometer_K": "none"|"scale"|"lower"|"symmetric"|"full", "accelerometer_K2": bool,
               "gyroscope_K": ..., "gyroscope_G": "none"|"diagonal"|"full"},
     "compensation": bool,                 # references with the fixture's measured deviations
     "accelerometer": {"bias": [3], "K": [3x3], "K2": [3]?, "sigma": {same keys}, "noise_density": [3],
                       "covariance": {"names": [...], "matrix": [[...]]}},
     "gyroscope":     {"bias": [3], "K": [3x3], "G": [3x3]?, "sigma": {...}, "noise_density": [3], "covariance": {...}},
     "hashes": {"station": sha256, "plan": sha256, "recording": sha256},
     "residuals": [{"test_id", "type", "axis", "n", "accelerometer_mean": [3], "gyroscope_mean": [3],
                    "accelerometer_rms": [3], "gyroscope_rms": [3]}],
     "joint": {...}?,                      # only with --estimate-deviations
     "station": name, "plan": name, "fixturegen_version": "0.1.0",
     "created": "2026-12-16T05:24:00Z",    # UTC; SOURCE_DATE_EPOCH when set (reproducible outputs)
     "device_id": "SN-0042" | null}        # calibrate --device-id

Its JSON Schema ships in the package (fixturegen/model/schema/calibration.json); every written file is
validated against it.

Unestimated entries (the upper triangle of a 6-term lower K, ...) are 0 with sigma 0; a symmetric K's
shared coefficient K_ij = K_ji appears in both places with its sigma. `ImuModel.from_dict` reads the
file directly.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from .estimator import AXES, NOISY_TEST_FACTOR, TRIADS, CalibrationResult
from .imu_model import DEG_PER_HOUR, G0, MICRO_G, PPM
from ..units import ARCSEC

SCHEMA = "fixturegen.calibration/1"

UNITS = {
    "accelerometer.bias": "m/s^2", "accelerometer.K": "1", "accelerometer.K2": "1/(m/s^2)",
    "accelerometer.noise_density": "m/s/sqrt(s)",
    "gyroscope.bias": "rad/s", "gyroscope.K": "1", "gyroscope.G": "rad/s per m/s^2",
    "gyroscope.noise_density": "rad/sqrt(s)", "residuals": "m/s^2 (accelerometer), rad/s (gyroscope)",
}


def provenance(station: str, plan: str, device_id: str | None = None) -> dict:
    """Where a calibration comes from: names, fixturegen's version, the creation time (UTC, seconds;
    from SOURCE_DATE_EPOCH when set, so that a rerun gives a byte-identical file) and the device id."""
    import datetime
    import os

    from .. import __version__

    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    moment = (datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc) if epoch.isdigit()
              else datetime.datetime.now(datetime.timezone.utc))
    return {"station": station, "plan": plan, "fixturegen_version": __version__,
            "created": moment.replace(microsecond=0).strftime("%Y-%m-%dT%H:%M:%SZ"), "device_id": device_id}


_K_WORDS = {"full": "full 9-term K (scale factors and misalignments)", "lower": "6-term lower-triangular K",
            "symmetric": "symmetric 6-term K", "scale": "scale factors only (diagonal K)", "none": None}
_G_WORDS = {True: "g-sensitivity G (9 terms)", "full": "g-sensitivity G (9 terms)",
            "diagonal": "diagonal g-sensitivity G", False: None, "none": None}


def model_in_words(model: dict) -> str:
    """The error model of `CalibrationModel.to_dict()` as an engineer reads it."""
    def triad(k_form, extra) -> str:
        parts = ["bias"] + [w for w in (_K_WORDS.get(k_form, f"K ({k_form})"), extra) if w]
        return " + ".join(parts)

    k2 = "quadratic K2 (f*f)" if model.get("accelerometer_K2") else None
    g = _G_WORDS.get(model.get("gyroscope_G"), f"G ({model.get('gyroscope_G')})")
    return (f"accelerometer: {triad(model.get('accelerometer_K'), k2)}; "
            f"gyroscope: {triad(model.get('gyroscope_K'), g)}")


def calibration_document(result: CalibrationResult, hashes: dict[str, str], compensation: bool,
                         joint=None, origin: dict | None = None) -> dict:
    """The calibration.json document; `origin` is `provenance(...)` (station, plan, version, created, device)."""
    values = result.imu_model().to_dict()
    sigmas, white_sigmas = result.sigma_model(), result.sigma_model(white=True)
    document = {"schema": SCHEMA, **(origin or provenance("", "")), "units": UNITS,
                "model": result.model.to_dict(), "compensation": compensation}
    for triad in TRIADS:
        solution = result.solutions[triad]
        document[triad] = {**values[triad], "sigma": sigmas[triad], "noise_density": solution.noise_density.tolist(),
                           "noise_source": solution.noise_source,
                           "sigma_scale": solution.sigma_scale.tolist(), "white_sigma": white_sigmas[triad],
                           "scatter": [{"group": g, "axis": AXES[a], "tests": n, "chi2": c, "dof": d, "scale": k}
                                       for g, a, n, c, d, k in solution.scatter],
                           "covariance": {"names": solution.names, "matrix": solution.covariance.tolist()}}
    document["hashes"] = dict(hashes)
    document["flags"] = [{"test": f.name, "triad": f.triad, "axis": AXES[f.axis], "noise_density": f.density,
                          "group_median": f.group_median} for f in result.flags]
    document["residuals"] = [{"test_id": r.test_id, "type": r.type, "axis": r.axis, "n": r.n, "use": list(r.use),
                              **{f"{t}_mean": r.mean[t].tolist() for t in TRIADS},
                              **{f"{t}_rms": r.rms[t].tolist() for t in TRIADS}} for r in result.residuals]
    if joint is not None:
        document["joint"] = {"parameter_names": joint.parameter_names, "parameters": joint.parameters.tolist(),
                             "sigma": joint.parameter_sigma.tolist(), "prior": joint.prior.tolist(),
                             "prior_sigma": joint.prior_sigma.tolist(), "units": "rad",
                             "prior_used": (None if getattr(joint, "prior_used", None) is None
                                            else [bool(u) for u in joint.prior_used]),
                             "coefficients": {t: joint.coefficients[t].tolist() for t in TRIADS},
                             "coefficient_sigma": {t: joint.coefficient_sigma[t].tolist() for t in TRIADS},
                             "sigma_scale": dict(getattr(joint, "sigma_scale", {})),
                             "held": dict(getattr(joint, "held", {}))}
    return document


def write_calibration_json(path: str | Path, result: CalibrationResult, hashes: dict[str, str], compensation: bool,
                           joint=None, origin: dict | None = None) -> dict:
    """Write calibration.json atomically, after checking it against its shipped JSON Schema."""
    document = calibration_document(result, hashes, compensation, joint, origin)
    validate_calibration(document)
    text = json.dumps(document, indent=2) + "\n"
    atomic_write(path, lambda temporary: temporary.write_text(text))
    return document


def calibration_schema() -> dict:
    from .. import resources

    return json.loads((resources.schema_dir() / "calibration.json").read_text(encoding="utf-8"))


@lru_cache(maxsize=1)
def _calibration_validator():
    import fastjsonschema

    return fastjsonschema.compile(calibration_schema())


def validate_calibration(document: dict) -> None:
    """Raise fastjsonschema.JsonSchemaValueException (a ValueError) when `document` is not a calibration.json
    of this schema. Every written file is checked; fastjsonschema compiles the schema to Python in 10 ms,
    where jsonschema's import and set-up take 50 ms of calibrate's time. Reading (apply.load_calibration) uses
    jsonschema, for its messages with the field's path; tests/test_workspace.py checks that both agree."""
    _calibration_validator()(document)


# --- engineering units ---------------------------------------------------------------------------

def engineering(triad: str, name: str) -> tuple[float, str]:
    """(SI per engineering unit, unit) of a coefficient named as in CalibrationModel.parameter_names."""
    kind = name.split("_")[0]
    if kind == "bias":
        return (MICRO_G, "micro-g") if triad == "accelerometer" else (DEG_PER_HOUR, "deg/h")
    if kind == "K":
        i, j = name[-2], name[-1]
        return (PPM, "ppm") if i == j else (ARCSEC, "arcsec")  # small angles: 1 arcsec of misalignment
    if kind == "K2":
        return (MICRO_G / G0 ** 2, "micro-g/g^2")
    if kind == "G":
        return (DEG_PER_HOUR / G0, "deg/h/g")
    raise ValueError(name)


def coefficient_table(result: CalibrationResult) -> str:
    """The coefficients as a Markdown table in engineering units (report.md)."""
    header = "| triad | coefficient | estimate | 1-sigma | unit |"
    lines = [header, "|---|---|---:|---:|---|"]
    for triad in TRIADS:
        solution = result.solutions[triad]
        for name, value, sigma in zip(solution.names, solution.values, solution.sigma):
            factor, unit = engineering(triad, name)
            lines.append(f"| {triad} | {name} | {value / factor:.3f} | {sigma / factor:.3f} | {unit} |")
    return "\n".join(lines)


def summary_text(result: CalibrationResult) -> str:
    """The coefficients as a terminal table in engineering units (what `fixturegen calibrate` prints)."""
    lines = [f"{'triad':<14}{'coefficient':<12}{'estimate':>12}{'1-sigma':>10}  unit"]
    for triad in TRIADS:
        solution = result.solutions[triad]
        for name, value, sigma in zip(solution.names, solution.values, solution.sigma):
            factor, unit = engineering(triad, name)
            lines.append(f"{triad:<14}{name:<12}{value / factor:>12.3f}{sigma / factor:>10.3f}  {unit}")
    mae = result.mean_absolute_error()
    lines.append("MAE of the test means: accelerometer " + ", ".join(f"{v / MICRO_G:.2f}" for v in mae["accelerometer"])
                 + " micro-g; gyro " + ", ".join(f"{v / DEG_PER_HOUR:.4f}" for v in mae["gyroscope"]) + " deg/h")
    return "\n".join(lines)


def mae_table(results: dict[str, CalibrationResult]) -> str:
    """The paper's Table 1: mean absolute error of the test means, per sensor, per variant."""
    lines = ["| | " + " | ".join(f"Acc. {a.upper()} (micro-g)" for a in AXES) + " | "
             + " | ".join(f"Gyro. {a.upper()} (deg/h)" for a in AXES) + " |",
             "|---|" + "---:|" * 6]
    for label, result in results.items():
        mae = result.mean_absolute_error()
        cells = [f"{v / MICRO_G:.3f}" for v in mae["accelerometer"]] + [f"{v / DEG_PER_HOUR:.4f}" for v in mae["gyroscope"]]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: What `plot_residuals` can write: SVG (default, no matplotlib), PNG (matplotlib) or no plots.
PLOT_KINDS = ("svg", "png", "none")


def check_plot_kind(kind: str) -> None:
    if kind not in PLOT_KINDS:
        raise ValueError(f"plots: {kind!r} is not one of {', '.join(PLOT_KINDS)}")


def _residual_series(result: CalibrationResult, triad: str) -> tuple[str, list]:
    """(unit, [(axis name, means, sigmas)]) of a triad's per-test mean residuals, in micro-g or deg/h."""
    factor, unit = (MICRO_G, "micro-g") if triad == "accelerometer" else (DEG_PER_HOUR, "deg/h")
    return unit, [(name, [float(r.mean[triad][k]) / factor for r in result.residuals],
                           [float(r.mean_sigma[triad][k]) / factor for r in result.residuals])
                          for k, name in enumerate(AXES)]


def _plot_words(triad: str, unit: str) -> dict[str, str]:
    return {"title": f"{triad}: per-test mean residual with white-noise 1-sigma",
            "x_label": "test id (shaded: rate tests)", "y_label": f"mean residual, measured - model ({unit})"}


def plot_residuals(result: CalibrationResult, directory: Path, stem: str = "residuals",
                   kind: str = "svg") -> list[Path]:
    """One plot per triad (`{stem}_{triad}.svg` or `.png`; none for kind "none"): per-test mean residual
    per sensor axis, x, y, z side by side per test, with the white-noise 1-sigma; rate tests shaded."""
    check_plot_kind(kind)
    if kind == "png":
        return _plot_residuals_png(result, directory, stem)
    if kind == "none":
        return []
    from .svg_plot import Series, error_bar_chart

    paths = []
    tests = [r.test_id for r in result.residuals]
    rate = [r.test_id for r in result.residuals if r.type == "rate"]
    for triad in TRIADS:
        unit, axes = _residual_series(result, triad)
        series = [Series(f"{triad} {name}", means, sigmas, offset=(k - 1) * 0.2)
                  for k, (name, means, sigmas) in enumerate(axes)]
        text = error_bar_chart(tests, series, shaded=rate, unit=unit, **_plot_words(triad, unit))
        path = directory / f"{stem}_{triad}.svg"
        atomic_write(path, lambda temporary: temporary.write_bytes(text.encode("utf-8")))
        paths.append(path)
    return paths


def _plot_residuals_png(result: CalibrationResult, directory: Path, stem: str) -> list[Path]:
    """The residual plots of `plot_residuals` drawn by matplotlib (imported here: ~0.3 s of CPU)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    tests = np.array([r.test_id for r in result.residuals])
    for triad in TRIADS:
        unit, axes = _residual_series(result, triad)
        words = _plot_words(triad, unit)
        figure, axis = plt.subplots(figsize=(9, 4))
        for k, (name, mean, sigma) in enumerate(axes):
            axis.errorbar(tests + (k - 1) * 0.2, mean, yerr=sigma, fmt="o", ms=3, capsize=2,
                          label=f"{triad} {name}")
        rate = [r.test_id for r in result.residuals if r.type == "rate"]
        for test_id in rate:
            axis.axvspan(test_id - 0.5, test_id + 0.5, color="0.92", zorder=0)
        axis.axhline(0.0, color="0.5", lw=0.8)
        axis.set_xlabel(words["x_label"])
        axis.set_ylabel(words["y_label"])
        axis.set_title(words["title"])
        axis.legend(loc="best", fontsize=8)
        # Fixed margins that fit these labels: tight_layout would measure every text (a third of the plot's cost).
        figure.subplots_adjust(left=0.085, right=0.985, bottom=0.12, top=0.92)
        path = directory / f"{stem}_{triad}.png"
        atomic_write(path, lambda temporary: figure.savefig(temporary, dpi=110, format="png"))
        plt.close(figure)
        paths.append(path)
    return paths


def _scatter_note(result) -> str:
    """Say where the test means scatter more than white noise explains, and what was done about it."""
    scaled = [f"{t} {AXES[a]} ({group} tests) x{scale:.2f}" for t in TRIADS
              for group, a, _, _, _, scale in result.solutions[t].scatter if scale > 1.0]
    groups = sorted({g for t in TRIADS for g, *_ in result.solutions[t].scatter})
    tested = f"tested per group of tests ({', '.join(groups)}) and sensor axis, chi-square at 99 %"
    if not scaled:
        return (f"The test means scatter as white noise predicts ({tested}): the sigmas are the "
                "white-noise (Cramer-Rao) sigmas of the model.")
    return (f"The test means scatter more than white noise predicts ({tested}; bias instability "
            "or unmodelled errors), so the sigmas are scaled by the Birge ratio sqrt(chi^2/dof) of these groups: "
            + ", ".join(scaled) + ". Longer dwells do not reduce this part.")


def _weights_note(result) -> str:
    """Which tests each triad has, how they were weighted, and the tests flagged as far noisier than their group."""
    counts = []
    for t in TRIADS:
        users = [s for s in result.statistics if t in s.use]
        kinds = [s.type for s in users]
        counts.append(f"{t} {len(users)} tests (" + ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds))
                      + ")")
    text = "Tests per triad: " + "; ".join(counts) + "."
    if any(s.use != TRIADS for s in result.statistics):
        text += (" Tests that do not use a triad (plan `use:`) are not fitted for it; their residuals for it are "
                 "shown for information.")
    if any(result.solutions[t].noise_source == "residual per test" for t in TRIADS):
        text += (" Each test is weighted by its own white-noise level per sensor axis (its samples' scatter about "
                 "its mean; pooled over a plan `group:`; turn tests take the median of the others).")
    if result.flags:
        text += (" **Tests whose noise is far beyond their group's** (more than "
                 f"{NOISY_TEST_FACTOR:g}x the group median; weighted down by their own level, check them): "
                 + "; ".join(str(f) for f in result.flags) + ".")
    return text


def write_report(directory: str | Path, result: CalibrationResult, hashes: dict[str, str], compensation: bool,
                 comparison: CalibrationResult | None = None, identifiability=None, joint=None,
                 title: str = "Calibration report", notes: tuple[str, ...] = (), plots: str = "svg") -> Path:
    """report.md with the coefficient table, the MAE table, residual plots (`plots`: PLOT_KINDS) and the
    identifiability text."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    plot_paths = plot_residuals(result, directory, kind=plots)
    label = "Compensated" if compensation else "Original (uncompensated)"
    variants = {label: result}
    if comparison is not None:
        variants["Original (uncompensated)" if compensation else "Compensated"] = comparison
    rms = result.residual_rms()
    lines = [f"# {title}", "",
             f"References {'with' if compensation else 'without'} the fixture's measured deviations. "
             f"Model: {model_in_words(result.model.to_dict())}.", "",
             "Inputs: " + ", ".join(f"{k} `{v[:16]}...`" for k, v in hashes.items()), "",
             *[line for note in notes for line in (f"**Note:** {note}", "")],
             "## Coefficients", "", coefficient_table(result), "",
             "Noise densities behind the weights ("
             + ", ".join(f"{t}: {result.solutions[t].noise_source}" for t in TRIADS) + "): accelerometer VRW "
             + ", ".join(f"{v * 60:.4f}" for v in result.solutions["accelerometer"].noise_density)
             + " m/s/sqrt(h); gyro ARW "
             + ", ".join(f"{v / (np.pi / 180) * 60:.4f}" for v in result.solutions["gyroscope"].noise_density)
             + " deg/sqrt(h).", "", _weights_note(result), "", _scatter_note(result), "",
             "## Mean absolute error of the test means (the paper's Table 1)", "", mae_table(variants), "",
             "Residual RMS over all samples: accelerometer "
             + ", ".join(f"{v / MICRO_G:.1f}" for v in rms["accelerometer"]) + " micro-g; gyro "
             + ", ".join(f"{v / DEG_PER_HOUR:.3f}" for v in rms["gyroscope"]) + " deg/h.", "",
             "## Residuals per test", ""]
    lines += [f"![{p.stem}]({p.name})" for p in plot_paths]
    lines += ["", "| test | type | axis | n | " + " | ".join(f"acc {a} (micro-g)" for a in AXES) + " | "
              + " | ".join(f"gyro {a} (deg/h)" for a in AXES) + " |", "|---|---|---|---:|" + "---:|" * 6]
    for r in result.residuals:
        cells = [f"{v / MICRO_G:+.2f}" for v in r.mean["accelerometer"]] + [f"{v / DEG_PER_HOUR:+.4f}"
                                                                          for v in r.mean["gyroscope"]]
        lines.append(f"| {r.test_id} | {r.type} | {r.axis or ''} | {r.n} | " + " | ".join(cells) + " |")
    if identifiability is not None:
        lines += ["", "## Identifiability", "", identifiability.text()]
    if joint is not None:
        lines += ["", "## Joint estimation of deviations and azimuth", "", joint.text()]
    path = directory / "report.md"
    text = "\n".join(lines) + "\n"
    atomic_write(path, lambda temporary: temporary.write_text(text))
    return path

