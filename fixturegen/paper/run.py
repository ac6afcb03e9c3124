"""`fixturegen paper --out DIR [--quick] [--seed N]`: the paper's evaluation, regenerated (docs/evaluation.md).

`compute(quick, seed)` runs every simulation and returns the numbers (`PaperResults`); `write(results, out)`
writes report.md and the PNG figures into a temporary folder next to `out` and renames it into place, so a
failed run leaves nothing half-written. Deterministic for a seed: no dates or run times in the outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, resources
from ..atomic import replace_folder
from .evaluation import (analytic_values, calibrate_both, correction_rotation,
                         navigate_with_coefficients, schuler_tilt_position, self_aligned_states, shortened_plan,
                         table2_alignments)
from ..calibration.imu_model import DEG_PER_HOUR, MICRO_G, PPM
from ..derivation.metrics import matrix_metrics, vee
from ..derivation.metrics_report import plot_sweeps, sweep
from ..model.plan import load_plan
from ..calibration.simulate import load_truth, simulate, true_reference_models
from ..units import ARCMIN, ARCSEC, DEG
from ..navigation.vibration import STATIC, VibrationSpectrum, vibration_motion
from ..derivation.derive import derive_mounting

#: The shipped example files the evaluation runs on (package data, not the source tree).
FIXTURES = resources.examples_dir()
#: Sizes of the full run and of the CI run (`--quick`).
SIZES = {
    False: {"static_s": None, "rate_deg_s": None, "align_s": 300.0, "nav_s": 300.0, "nav_hz": 1000.0, "steps": 201},
    True: {"static_s": 10.0, "rate_deg_s": 90.0, "align_s": 30.0, "nav_s": 60.0, "nav_hz": 1000.0, "steps": 41},
}
SPECTRUM = VibrationSpectrum()
MILLI_G = 1e3 * MICRO_G
AZIMUTH_ERROR = 18.0 * ARCMIN
#: Paper values (Tables 1 and 2), as printed.
PAPER_TABLE1 = {"original": [0.396, 0.492, 0.304], "compensated": [0.389, 0.436, 0.289]}
PAPER_TABLE2 = {"original": [[-1.6737, -1.6221, -2.2543], [-1.6550, -1.6232, -2.2436], [-1.6660, -1.6499, -2.2415]],
                "compensated": [[-1.6748, -1.6232, -2.3182], [-1.6555, -1.6242, -2.3075], [-1.6665, -1.6509, -2.3055]]}
#: Table 2 alignment position on the flat station: tilt 0, index 90 deg puts body z nearly East.
ALIGN_TILT, ALIGN_INDEX = 0.0, 90.0 * DEG
#: Fig. 9 position on the special45 station.
NAV_TILT, NAV_INDEX = 0.0, 0.0


@dataclass
class PaperResults:
    quick: bool
    seed: int
    sizes: dict
    seeds: list = field(default_factory=list)  # (what, seed, command)
    fig6: dict = field(default_factory=dict)
    fig8: object = None
    table1: dict = field(default_factory=dict)
    table2: dict = field(default_factory=dict)
    fig9: dict = field(default_factory=dict)


def _rel(path: Path) -> str:
    """A shipped example file as `fixturegen init` lays it out (fixtures/plans/...): the same text
    whether the package is installed or run from a checkout."""
    try:
        return "fixtures/" + Path(path).relative_to(FIXTURES).as_posix()
    except ValueError:
        return str(path)


def _plan(path: Path, quick: bool):
    plan = load_plan(path)
    sizes = SIZES[quick]
    return shortened_plan(plan, sizes["static_s"], sizes["rate_deg_s"]) if quick else plan


def compute(quick: bool = False, seed: int = 1) -> PaperResults:
    """Every number of the report. Seeds: Table 1 recording `seed`, Fig. 9 calibration `seed + 1`,
    Table 2 alignments `seed + 10 ..`, vibration motion `seed + 20`, IMU noise of the static and vibration
    records `seed + 21`, `seed + 22`."""
    sizes = SIZES[quick]
    res = PaperResults(quick, seed, sizes)
    paper_cmd = f"fixturegen paper --out DIR{' --quick' if quick else ''} --seed {seed}"

    # Fig. 6: the correction matrix of special45 along each deviation.
    special_path, flat_path = FIXTURES / "plans" / "paper_special45.yaml", FIXTURES / "plans" / "standard_flat.yaml"
    special_full = load_plan(special_path)
    fd = derive_mounting(special_full).fixture
    res.fig6 = {"sweeps": [sweep(fd, s, -1.0 * DEG, 1.0 * DEG, sizes["steps"]) for s in fd.deviation_symbols],
                "measured": matrix_metrics(correction_rotation(special_full)),
                "deviations": {d.name: float(d.value) for d in fd.fixture.deviations}}

    # Fig. 8: analytic accelerometer X across the paper plan's static tests.
    res.fig8 = analytic_values(special_full)

    # Table 1: flat station, true alpha 2 deg (= measured), industrial INS.
    flat_truth_path = FIXTURES / "truth" / "paper_flat_azimuth.yaml"
    flat_truth = load_truth(flat_truth_path)
    flat = _plan(flat_path, quick)
    recording = simulate(flat, flat_truth, seed, progress=False)
    pair = calibrate_both(flat, recording)
    comp, unc = pair.gyro_mae_deg_h()
    c_bx = correction_rotation(load_plan(flat_path))
    phi = -vee(c_bx)  # C_B^X = I - [phi x]
    k_comp, k_unc = pair.compensated.imu_model().gyroscope.K, pair.uncompensated.imu_model().gyroscope.K
    predicted_k = (np.eye(3) + k_comp) @ c_bx - np.eye(3)  # the gauge: K_unc = (I + K) C_B^X - I
    res.table1 = {"pair": pair, "mae_compensated": comp, "mae_uncompensated": unc,
                  "accel_mae": pair.accel_mae_ug(), "phi": phi, "k_difference": k_unc - k_comp,
                  "k_gauge_error": k_unc - predicted_k, "tests": len(pair.compensated.residuals)}
    res.seeds.append(("Table 1 recording (standard_flat, paper_flat_azimuth)", seed,
                      paper_cmd if quick else f"fixturegen simulate {_rel(flat_path)} --truth {_rel(flat_truth_path)} "
                      f"--out /tmp/t1 --seed {seed} && fixturegen calibrate {_rel(flat_path)} /tmp/t1/recording.npz "
                      f"--G --out /tmp/t1cal"))

    # Table 2: alignments on the flat station with the compensated Table-1 coefficients.
    seeds = [seed + 10 + k for k in range(3)]
    flat_full = load_plan(flat_path)
    alignments = table2_alignments(flat_full, flat_truth, pair.compensated.imu_model(), seeds, ALIGN_TILT,
                                   ALIGN_INDEX, sizes["align_s"], AZIMUTH_ERROR)
    model = true_reference_models(flat_full, flat_truth)["default"]
    c_true = model.dcm(ALIGN_TILT, ALIGN_INDEX)[0]
    lat = model.latitude
    predicted = c_true @ (7.292115e-5 * math.cos(lat) * np.array([1.0 - math.cos(AZIMUTH_ERROR),
                                                                  math.sin(AZIMUTH_ERROR), 0.0]))
    # The same records (same seeds), calibrated with the uncompensated coefficients, for the self-alignment.
    uncomp_align = table2_alignments(flat_full, flat_truth, pair.uncompensated.imu_model(), seeds, ALIGN_TILT,
                                     ALIGN_INDEX, sizes["align_s"], AZIMUTH_ERROR)
    res.table2 = {"alignments": alignments, "uncompensated_coefficients": uncomp_align, "predicted": predicted,
                  "c_true": c_true, "lat": lat, "seeds": seeds}
    for k, s in enumerate(seeds):
        res.seeds.append((f"Table 2 alignment {k + 1} (flat, tilt 0, index 90 deg, {sizes['align_s']:g} s)", s,
                          paper_cmd))

    # Fig. 9: special45, paper plan; navigation at rest and under random vibration.
    special_truth_path = FIXTURES / "truth" / "paper_special45.yaml"
    special_truth = load_truth(special_truth_path)
    special = _plan(special_path, quick)
    pair9 = calibrate_both(special, simulate(special, special_truth, seed + 1, progress=False))
    res.seeds.append(("Fig. 9 calibration recording (paper_special45, paper_special45)", seed + 1,
                      paper_cmd if quick else f"fixturegen simulate {_rel(special_path)} --truth "
                      f"{_rel(special_truth_path)} --out /tmp/f9 --seed {seed + 1}"))
    true_model = true_reference_models(special_full, special_truth)["default"]
    c_rest = true_model.dcm(NAV_TILT, NAV_INDEX)[0]
    site = special_full.station.site
    coefficients = {"compensated": pair9.compensated.imu_model(), "uncompensated": pair9.uncompensated.imu_model(),
                    "true coefficients": special_truth.imu}
    records = {}
    for name, spectrum in (("static", STATIC), ("vibration", SPECTRUM)):
        records[name] = vibration_motion(spectrum, sizes["nav_s"], sizes["nav_hz"], c_rest, true_model.latitude,
                                         float(site.longitude), float(site.height), true_model.gravity, seed + 20)
    res.seeds.append(("Fig. 9 vibration motion (multisine phases)", seed + 20, paper_cmd))
    res.seeds.append(("Fig. 9 IMU noise, static record", seed + 21, paper_cmd))
    res.seeds.append(("Fig. 9 IMU noise, vibration record", seed + 22, paper_cmd))
    runs = {"static": navigate_with_coefficients(records["static"], special_truth, seed + 21, coefficients),
            "vibration": navigate_with_coefficients(records["vibration"], special_truth, seed + 22, coefficients)}
    aligned = self_aligned_states(records["static"], special_truth, seed + 21, coefficients)
    runs["vibration, self-aligned"] = navigate_with_coefficients(records["vibration"], special_truth, seed + 22,
                                                                 coefficients, {k: v[0] for k, v in aligned.items()})
    phi9 = -vee(correction_rotation(special_full))
    tilt_n = c_rest.T @ phi9
    time = runs["vibration"].errors["compensated"].time
    prediction = schuler_tilt_position(tilt_n, true_model.gravity, true_model.latitude, time)
    vib = records["vibration"]
    rms = {"velocity": (float(np.sqrt(np.mean(vib.velocity_ned[:-1] ** 2))), SPECTRUM.velocity_rms),
           "displacement": (float(np.sqrt(np.mean(vib.position_ned[:-1] ** 2))), SPECTRUM.displacement_rms),
           "angle": (float(np.sqrt(np.mean(vib.theta[:-1] ** 2))), SPECTRUM.angle_rms)}
    res.fig9 = {"runs": runs, "aligned": aligned, "prediction": prediction, "phi": phi9, "tilt_ned": tilt_n,
                "pair": pair9, "records": records, "spectrum": SPECTRUM, "rms": rms}
    return res


# --- figures ---------------------------------------------------------------------------------------

COLOURS = {"compensated": "tab:blue", "uncompensated": "tab:red", "true coefficients": "0.35"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "figure.titlesize": 12})
    return plt


def plot_fig8(values, path: Path) -> None:
    plt = _plt()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.5), constrained_layout=True)
    ids = np.array(values.test_ids)
    comp, nom = values.compensated[:, 0] / MILLI_G, values.nominal[:, 0] / MILLI_G
    for k, block in enumerate((ids <= 6, (ids >= 7) & (ids <= 12))):  # one line per tilt sweep
        top.plot(ids[block], comp[block], "o-", color=COLOURS["compensated"],
                 label="compensated (measured deviations)" if k == 0 else None)
        top.plot(ids[block], nom[block], "s--", color=COLOURS["uncompensated"],
                 label="uncompensated (nominal fixture)" if k == 0 else None)
    for k in (6, 12):
        top.annotate(f"test {k}: tilt 90 deg\ncompensated = 0 ({abs(comp[ids == k][0]):.0e} mg)",
                     (k, comp[ids == k][0]), xytext=(-10, 40), textcoords="offset points", ha="center", fontsize=8,
                     arrowprops={"arrowstyle": "->", "color": "0.4"})
    top.set_xticks(np.arange(1, 13))
    top.set_xlim(0.5, 12.5)
    top.set_ylim(-0.5, 5.5)
    top.set_ylabel("accelerometer X reference (mg)")
    top.set_title("Tests 1-12: tilt 0..90 deg in 18 deg steps at index 0 (1-6) and 180 deg (7-12)")
    top.legend(loc="upper center")
    top.grid(True, alpha=0.3)
    bottom.bar(ids, comp - nom, color=COLOURS["compensated"], alpha=0.8)
    bottom.set_xlabel("test number (paper_special45 plan, static tests)")
    bottom.set_ylabel("compensated - nominal (mg)")
    bottom.set_title("Difference over all static tests (13-18: index 90 / 270 deg, x axis near +-1 g)")
    bottom.set_xticks(ids)
    bottom.grid(True, alpha=0.3, axis="y")
    fig.suptitle("Fig. 8: analytical accelerometer X values with and without fixture compensation (special45)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _nav_lines(ax, run, component, scale=1.0, step=1):
    for label, errors in run.errors.items():
        e = errors.decimated(step)
        y = e.horizontal if component == "h" else e.position[:, component] if isinstance(component, int) else None
        ax.plot(e.time, y * scale, color=COLOURS[label], label=label, lw=1.4 if label != "true coefficients" else 1.0,
                ls="-" if label != "true coefficients" else ":")


def plot_fig9(results: PaperResults, path: Path, record_name: str, title: str) -> None:
    plt = _plt()
    fig9 = results.fig9
    run = fig9["runs"][record_name]
    step = max(1, run.record.n // 3000)
    prediction = fig9["prediction"][::step]
    time = run.errors["compensated"].time[::step]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3), constrained_layout=True)
    for ax, component, name in ((axes[0], 0, "north"), (axes[1], 1, "east")):
        _nav_lines(ax, run, component, step=step)
        ax.plot(time, prediction[:, component], "k--", lw=0.9, label="uncompensated, predicted (tilt + Schuler)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} position error (m)")
        ax.set_title(f"{name.capitalize()} position error")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    ax = axes[2]
    for label, errors in run.errors.items():
        e = errors.decimated(step)
        ax.semilogy(e.time[1:], np.maximum(e.horizontal[1:], 1e-6), color=COLOURS[label], label=label,
                    ls="-" if label != "true coefficients" else ":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("horizontal position error (m, log)")
    ax.set_title("Horizontal position error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_velocity(results: PaperResults, path: Path) -> None:
    plt = _plt()
    run = results.fig9["runs"]["vibration"]
    step = max(1, run.record.n // 3000)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for ax, component, name in ((axes[0], 0, "north"), (axes[1], 1, "east")):
        for label, errors in run.errors.items():
            e = errors.decimated(step)
            ax.plot(e.time, e.velocity[:, component], color=COLOURS[label], label=label,
                    ls="-" if label != "true coefficients" else ":")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} velocity error (m/s)")
        ax.set_title(f"{name.capitalize()} velocity error")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Velocity error during random vibration (special45, initial attitude = true case attitude)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- the report ------------------------------------------------------------------------------------

def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _vec(values, fmt="{:.4f}") -> list[str]:
    return [fmt.format(v) for v in values]


def report_text(res: PaperResults) -> str:
    sizes = res.sizes
    lines = [f"# The paper's evaluation, regenerated{' (quick, reduced sizes)' if res.quick else ''}", "",
             f"Made by `fixturegen paper --out DIR{' --quick' if res.quick else ''} --seed {res.seed}` "
             f"(fixturegen {__version__}). Every number below comes from that command; the same seed gives the "
             "same report. Paper: Abdoli & Taghavi, *Modification in calibration of strapdown INS due to "
             "compensation of inherent error in fixture manufacturing* (Test and Evaluation section).", ""]
    if res.quick:
        lines += [f"**Quick mode:** plans shortened (static tests {sizes['static_s']:g} s, rate tests at "
                  f"{sizes['rate_deg_s']:g} deg/s, one turn), alignments {sizes['align_s']:g} s, navigation "
                  f"{sizes['nav_s']:g} s. The full-size report is `fixturegen paper --out DIR --seed {res.seed}`.", ""]
    lines += ["## Simulations and seeds", "", _row(["simulation", "seed", "reproduce"]), _row(["---"] * 3)]
    lines += [_row([what, s, f"`{cmd}`"]) for what, s, cmd in res.seeds]
    lines += ["", "Calibration model everywhere: full 9-term K for both triads, gyro g-sensitivity G, no "
              "accelerometer K2 (`CalibrationModel(gyroscope_G=True)`, i.e. `fixturegen calibrate --G`). "
              "\"Compensated\": references with the fixture's measured deviations; \"uncompensated\": with zero "
              "deviations.", ""]

    # Fig. 6
    f6 = res.fig6
    m = f6["measured"]
    lines += ["## Fig. 6: the correction matrix of special45", "", "![Fig. 6](fig6.png)", "",
              f"At the measured deviations ({', '.join(f'{k} = {v / DEG:+.3f} deg' for k, v in f6['deviations'].items())}): "
              f"trace {m['trace']:.9f} (ideal 3), infinity-norm {m['inf_norm']:.9f} (ideal 1), rotation angle "
              f"{m['angle_arcsec']:.1f} arcsec.", "", _row(["sweep (others 0)", "trace at -1 / +1 deg",
                                                            "inf-norm at -1 / +1 deg", "angle at +-1 deg (arcsec)"]),
              _row(["---"] * 4)]
    for s in f6["sweeps"]:
        lines.append(_row([s["deviation"], f"{s['trace'][0]:.6f} / {s['trace'][-1]:.6f}",
                           f"{s['inf_norm'][0]:.6f} / {s['inf_norm'][-1]:.6f}",
                           f"{s['angle_arcsec'][0]:.1f} / {s['angle_arcsec'][-1]:.1f}"]))
    lines += ["", "As in the paper, the trace falls and the infinity-norm grows away from zero deviation, the "
              "norm faster than the trace (first order vs second order in the deviation); the rotation angle is "
              "linear in the deviation and the one to quote in arcsec. The trace and angle curves of alpha2 and alpha3 "
              "coincide: each deviation alone is one rotation by its own angle; the infinity-norm tells them apart "
              "because it depends on the rotation axis.", ""]

    # Fig. 8
    v = res.fig8
    lines += ["## Fig. 8: analytical accelerometer-X values across the paper plan's tests", "", "![Fig. 8](fig8.png)",
              "", _row(["test", "tilt (deg)", "index (deg)", "compensated (mg)", "nominal (mg)", "difference (mg)"]),
              _row(["---"] * 6)]
    for k, test_id in enumerate(v.test_ids):
        c, n = v.compensated[k, 0] / MILLI_G, v.nominal[k, 0] / MILLI_G
        lines.append(_row([test_id, f"{v.tilt[k] / DEG:g}", f"{v.index[k] / DEG:g}", f"{c:.6g}", f"{n:.6g}",
                           f"{c - n:+.4f}"]))
    six = [abs(v.compensated[v.test_ids.index(k), 0]) for k in (6, 12)]
    lines += ["", f"Tests 6 and 12 (tilt 90 deg): compensated X values {six[0]:.1e} and {six[1]:.1e} m/s^2, zero "
              "as the paper says (the X axis is horizontal at 90 deg tilt whatever the deviations). The nominal "
              "fixture puts X along the tilt axis at index 0 and 180 deg, so its X value is zero in all of tests "
              "1-12; the measured plate angle adds about 4.7 mg times cos(tilt). The paper's figure has no "
              "printed numbers to compare beyond this shape.", ""]

    # Table 1
    t1 = res.table1
    comp, unc = t1["mae_compensated"], t1["mae_uncompensated"]
    lines += ["## Table 1: MAE of the calibration tests, flat fixture, 2 deg azimuth deviation", "",
              f"Flat station, truth `paper_flat_azimuth` (true alpha = measured alpha = 2 deg), industrial-grade "
              f"INS (ARW 0.05 deg/sqrt(h), bias instability 0.2 deg/h), {t1['tests']} tests. MAE = mean over tests "
              "of |test-mean gyro residual| after calibration (deg/h).", "",
              _row(["", "Gyro X", "Gyro Y", "Gyro Z"]), _row(["---"] * 4),
              _row(["uncompensated (alpha = 0)", *_vec(unc)]), _row(["compensated (alpha = 2 deg)", *_vec(comp)]),
              _row(["difference", *_vec(unc - comp, "{:.1e}")]),
              _row(["paper, original", *_vec(PAPER_TABLE1["original"], "{:.3f}")]),
              _row(["paper, compensated", *_vec(PAPER_TABLE1["compensated"], "{:.3f}")]), ""]
    kd = t1["k_difference"]
    phi = t1["phi"]
    skew_arcsec = vee(kd) / ARCSEC
    lines += [f"**Differs from the paper.** Our MAE is identical with and without compensation (largest difference "
              f"{np.max(np.abs(unc - comp)):.1e} deg/h); the paper's compensated row is 0.007-0.056 deg/h smaller "
              "(2-11 %). Why: the deviation is a constant rotation of the body frame, `C_B^X = I - [phi x]` with "
              f"phi = [{', '.join(f'{p / DEG:+.4f}' for p in phi)}] deg (sin of the 2 deg), and a full 9-term K absorbs it exactly: "
              "K_uncompensated = (I + K) C_B^X - I, G_uncompensated = G C_B^X, residuals unchanged (the primer's "
              "gauge argument; the paper's own words, \"compensation does not always reduce the MAE, but "
              "actualizes it\"). What changes is the coefficients: the skew part of the gyro misalignment change "
              f"K_unc - K_comp is [{', '.join(f'{x:+.0f}' for x in skew_arcsec)}] arcsec (-phi = "
              f"[{', '.join(f'{-x / ARCSEC:+.0f}' for x in phi)}] arcsec), the scale factors move by "
              f"[{', '.join(f'{kd[i, i] / PPM:+.0f}' for i in range(3))}] ppm (the second-order cos(2 deg) - 1 "
              f"= {(math.cos(2 * DEG) - 1) / PPM:.0f} ppm); the gauge formula reproduces the uncompensated K to "
              f"{np.max(np.abs(t1['k_gauge_error'])):.1e}. The paper's small differences need an error model that "
              "cannot absorb the whole rotation or a different estimator; the paper does not say which. Our MAE "
              f"level ({min(comp):.2f}-{max(comp):.2f} deg/h) is the paper's order (0.29-0.49 deg/h): both are set by "
              "the gyro noise over one test (ARW / sqrt(test length)). The accelerometer MAE is also unchanged "
              f"({', '.join(_vec(t1['accel_mae'][0], '{:.1f}'))} micro-g), as the paper says.", ""]

    # Table 2
    t2 = res.table2
    pred = t2["predicted"] / DEG_PER_HOUR
    lines += ["## Table 2: alignment with an 18 arcmin azimuth deviation", "",
              f"Flat station at tilt 0, index 90 deg (body z points {np.degrees(np.arctan2(t2['c_true'][2, 1], t2['c_true'][2, 0])):.1f} deg "
              f"from North, horizontal), {sizes['align_s']:g} s static records calibrated with the compensated Table-1 "
              "coefficients. Each alignment reads the per-axis gyro bias left after calibration: mean calibrated "
              "output minus the earth rate of the table attitude. Compensated: that attitude with the true azimuth; "
              "original: the azimuth off by 18 arcmin (deg/h).", "",
              _row(["", "Align. No.", "Gyro X", "Gyro Y", "Gyro Z", "paper X", "paper Y", "paper Z"]), _row(["---"] * 8)]
    for k, a in enumerate(t2["alignments"]):
        for name, outcome, paper in (("Original", a.uncompensated, PAPER_TABLE2["original"][k]),
                                     ("Compensated", a.compensated, PAPER_TABLE2["compensated"][k])):
            lines.append(_row([name, k + 1, *_vec(outcome.gyro_residual / DEG_PER_HOUR), *_vec(paper)]))
    diffs = np.array([(a.uncompensated.gyro_residual - a.compensated.gyro_residual) / DEG_PER_HOUR
                      for a in t2["alignments"]])
    paper_diff = np.array(PAPER_TABLE2["original"]) - np.array(PAPER_TABLE2["compensated"])
    lines += ["", _row(["original - compensated", "", "Gyro X", "Gyro Y", "Gyro Z"]), _row(["---"] * 5),
              _row(["ours, every alignment", "", *_vec(diffs[0])]),
              _row(["predicted: C_N^B Omega cos(lat) [1 - cos d, sin d, 0]", "", *_vec(pred)]),
              _row(["paper (mean of 3)", "", *_vec(paper_diff.mean(axis=0))]), "",
              f"The azimuth error moves only the gyro references: by Omega cos(lat) sin(18') = "
              f"{7.292115e-5 * math.cos(t2['lat']) * math.sin(AZIMUTH_ERROR) / DEG_PER_HOUR:.4f} deg/h along East "
              "(and a negligible 1 - cos term along North), the same in every alignment; accelerometer "
              f"residuals do not change (largest change {max(np.max(np.abs(a.uncompensated.accel_residual - a.compensated.accel_residual)) for a in t2['alignments']):.1e} m/s^2). "
              "The paper's Z-axis shift (0.0639-0.0640 deg/h) is this effect with its Z axis pointing East; its X "
              "and Y shifts (0.0005-0.0011) say those axes were nearly North-South/vertical. Our X/Y shifts differ "
              "from the paper's because our body axes point elsewhere (the paper's table position is not given). "
              "The bias values themselves (ours: calibration residual plus the bias-instability state of each "
              "run; paper: about -1.6 to -2.3 deg/h, uncalibrated turn-on biases) are not comparable.", ""]
    lines += ["Self-alignment (fine alignment, no table attitude used) of the same records with the compensated "
              "and the uncompensated Table-1 coefficients: attitude error against the true case attitude "
              "(arcmin; e_D is the heading error). Heading from gyrocompassing with industrial gyros is only good "
              "to degrees (noise and residual east bias / (Omega cos lat)), tilt to arcsec; uncompensated "
              "coefficients resolve the outputs in the nominal frame B, off the case by the 2 deg fixture "
              "rotation, and the aligned attitude is B's.", "",
              _row(["Align. No.", "coefficients", "e_N", "e_E", "e_D (heading)", "heading 1-sigma"]), _row(["---"] * 6)]
    for k, (a, b) in enumerate(zip(t2["alignments"], t2["uncompensated_coefficients"])):
        for name, outcome in (("compensated", a.compensated), ("uncompensated", b.compensated)):
            lines.append(_row([k + 1, name, *_vec(outcome.attitude_error / ARCMIN, "{:+.2f}"),
                               f"{outcome.fine.misalignment_sigma[2] / ARCMIN:.1f}"]))
    lines.append("")

    # Fig. 9
    f9 = res.fig9
    spectrum = f9["spectrum"]
    nav_s = sizes["nav_s"]
    lines += ["## Fig. 9: navigation at rest and under random vibration", "", "![Fig. 9](fig9.png)", "",
              "![velocity](fig9_velocity.png)", "", "![static](fig9_static.png)", "",
              f"Special45 station, truth `paper_special45`, coefficients from a calibration on the paper_special45 "
              f"plan (seed {res.seed + 1}). The INS sits at tilt {NAV_TILT:g}, index {NAV_INDEX:g} deg and is "
              f"navigated for {nav_s:g} s at {sizes['nav_hz']:g} Hz (increments; height held, so the vertical "
              f"channel is not shown). Random vibration: {spectrum.describe()}. Realised as a multisine with one "
              f"tone per 1/T bin (random phases), so truth position, velocity and attitude are analytic. Generated "
              f"RMS per axis against the PSD's integrals: velocity {f9['rms']['velocity'][0] * 1e3:.2f} mm/s "
              f"(stated {f9['rms']['velocity'][1] * 1e3:.2f}), displacement {f9['rms']['displacement'][0] * 1e3:.4f} mm "
              f"(stated {f9['rms']['displacement'][1] * 1e3:.4f}), angle {f9['rms']['angle'][0] / ARCSEC:.2f} arcsec "
              f"(stated {f9['rms']['angle'][1] / ARCSEC:.2f}); mean displacement over the record "
              f"{np.max(np.abs(f9['records']['vibration'].position_ned[:-1].mean(axis=0))):.1e} m.", "",
              "**Initialisation (an assumption: the paper does not say).** The rows \"true initial state\" start "
              "from the true attitude of the INS case, as a reference on the case (vibration table, vehicle "
              "mounting) gives it. A calibration must deliver outputs in the case frame; compensated coefficients "
              "do, uncompensated ones deliver them in the fixture's nominal frame B, rotated from the case by "
              f"`C_B^X` (phi = [{', '.join(f'{p / ARCSEC:+.0f}' for p in f9['phi'])}] arcsec in body axes, a tilt of "
              f"[{', '.join(f'{p / ARCSEC:+.0f}' for p in f9['tilt_ned'])}] arcsec about N, E, D here). That tilt "
              "projects gravity into the horizontal channels and the position error follows "
              "g e (1 - cos w_s t) / w_s^2 (dashed line). The \"self-aligned\" rows start from a fine alignment "
              "of the static record with the same coefficients: the rotation is then absorbed by the alignment "
              "too, and compensation buys nothing (the gauge again).", "",
              _row(["record", "coefficients", f"north at {nav_s:g} s (m)", f"east at {nav_s:g} s (m)",
                    "horizontal (m)", "max horizontal (m)", f"velocity at {nav_s:g} s (m/s)"]), _row(["---"] * 7)]
    finals = {}
    for record_name, run in f9["runs"].items():
        for label, e in run.errors.items():
            finals[record_name, label] = e.horizontal[-1]
            lines.append(_row([record_name, label, f"{e.position[-1, 0]:+.2f}", f"{e.position[-1, 1]:+.2f}",
                               f"{e.horizontal[-1]:.2f}", f"{e.horizontal.max():.2f}",
                               f"{np.hypot(*e.velocity[-1, :2]):.4f}"]))
    pred = f9["prediction"][-1]
    improvement = finals["vibration", "uncompensated"] / finals["vibration", "compensated"]
    lines += ["", f"Predicted uncompensated error at {nav_s:g} s from the tilt alone: north {pred[0]:+.2f} m, east "
              f"{pred[1]:+.2f} m. **Improvement under vibration: {finals['vibration', 'uncompensated']:.1f} m -> "
              f"{finals['vibration', 'compensated']:.1f} m horizontal ({improvement:.0f} times smaller)**, growing "
              "with time as the paper's Fig. 9 shows (it prints no numbers). The compensated error is of the order "
              f"of navigation with the true coefficients ({finals['vibration', 'true coefficients']:.1f} m): what "
              "is left is calibration noise and the bias instability. Vibration changes little (uncompensated "
              f"{finals['static', 'uncompensated']:.1f} m at rest): the zero-mean vibration does not rectify through "
              "a linear error model, and the fixture rotation acts through gravity. "
              "Self-aligned, compensated and uncompensated coincide (difference "
              f"{np.max(np.abs(f9['runs']['vibration, self-aligned'].errors['compensated'].position - f9['runs']['vibration, self-aligned'].errors['uncompensated'].position)):.1e} m): "
              "what compensation buys in navigation is an INS whose outputs are in its own case frame, which "
              "matters as soon as its attitude comes from anywhere but its own alignment on the fixture.", "",
              "Self-alignment attitude errors against the true case attitude (arcmin, N, E, D): " +
              "; ".join(f"{k}: [{', '.join(f'{x / ARCMIN:+.1f}' for x in v[1])}]" for k, v in f9["aligned"].items()), ""]

    lines += ["## Where this differs from the paper, in one list", "",
              "- Table 1: no MAE difference with compensation (full K absorbs the rotation); the paper shows 2-11 %.",
              "- Table 2: the 18 arcmin effect is reproduced (0.064 deg/h on the East-pointing gyro); the absolute bias "
              "values are not (different INS; ours are calibrated).",
              "- Fig. 9: a large improvement, but only because the case attitude is taken as known; with "
              "self-alignment the improvement is zero. The paper does not say how it initialised.",
              "- Fig. 8 and Fig. 6: the same shapes; the paper prints no numbers.", ""]
    return "\n".join(lines)


def write(res: PaperResults, out: str | Path) -> list[Path]:
    """Write report.md and the figures into `out`, atomically (temporary folder, then rename)."""
    out = Path(out)

    def fill(tmp: Path) -> None:
        plot_sweeps(res.fig6["sweeps"], tmp / "fig6.png",
                    "Fig. 6: correction matrix $C_B^X$ of special45 along each deviation")
        plot_fig8(res.fig8, tmp / "fig8.png")
        plot_fig9(res, tmp / "fig9.png", "vibration",
                  "Fig. 9: position error over random vibration (special45, initial attitude = true case attitude)")
        plot_fig9(res, tmp / "fig9_static.png", "static",
                  "Position error at rest, no vibration (special45, initial attitude = true case attitude)")
        plot_velocity(res, tmp / "fig9_velocity.png")
        (tmp / "report.md").write_text(report_text(res) + "\n")

    replace_folder(out, fill)
    return sorted(out.iterdir())


def run(out: str | Path, quick: bool = False, seed: int = 1) -> list[Path]:
    return write(compute(quick, seed), out)


__all__ = ["compute", "write", "run", "PaperResults", "report_text", "SIZES", "SPECTRUM"]
