"""`fixturegen paper --out DIR [--quick] [--seed N]`: the paper's evaluation, regenerated (docs/evaluation.md).

`compute(quick, seed, progress)` runs every simulation and returns the numbers (`PaperResults`);
`document(results)` is every number of the report as JSON (results.json, model/schema/paper_results.json), and
`report_text(document)` renders report.md from that alone; `write(results, out)` writes both and the PNG
figures into a temporary folder next to `out` and renames it into place, so a failed run leaves nothing
half-written. Deterministic for a seed: no dates or run times in the outputs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, earth, resources
from ..calibration.estimator import CalibrationModel
from ..calibration.imu_model import DEG_PER_HOUR, G0, MICRO_G, PPM
from ..calibration.segments import reference_models
from ..calibration.simulate import Simulator, load_truth, simulate, true_reference_models
from ..derivation.derive import derive_mounting
from ..atomic import check_folder_name, refuse_foreign_files, replace_folder
from ..figures import Margins, new_figure, save_png
from ..derivation.metrics import matrix_metrics, vee
from ..derivation.metrics_report import plot_sweeps, sweep
from ..model.plan import load_plan
from ..navigation.vibration import STATIC, VibrationSpectrum, imu_increments, vibration_motion
from ..units import ARCMIN, ARCSEC, DEG
from .evaluation import (EVALUATION_MODEL, analytic_values, axis_toward_index, azimuth_references,
                         calibrate_models, coefficient_change, correction_rotation, navigate_with_coefficients,
                         schuler_tilt_position, self_aligned_states, shortened_plan, table2_alignments)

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
#: Table 2 alignment position on the flat station: tilt 0, the index that points body z East.
ALIGN_TILT, EAST_AXIS = 0.0, 2
#: Fig. 9 position on the special45 station.
NAV_TILT, NAV_INDEX = 0.0, 0.0


#: Table 1 as variants: the plans (the paper's table tilts 0..90 deg only; standard_flat also 180, 270).
TABLE1_PLANS = {"paper_flat_tilt_0_90": FIXTURES / "plans" / "paper_flat_tilt_0_90.yaml",
                "standard_flat": FIXTURES / "plans" / "standard_flat.yaml"}
#: The error models a user can pick (`fixturegen calibrate --accelerometer-K/--gyroscope-K/--G-form`), the
#: same K form for both triads; all estimate the gyro g-sensitivity G, whose change the paper reports.
TABLE1_MODELS = {
    "full K, full G": CalibrationModel(gyroscope_G="full"),
    "lower K, full G": CalibrationModel(accelerometer_K="lower", gyroscope_K="lower", gyroscope_G="full"),
    "symmetric K, full G": CalibrationModel(accelerometer_K="symmetric", gyroscope_K="symmetric", gyroscope_G="full"),
    "full K, diagonal G": CalibrationModel(gyroscope_G="diagonal"),
    "scale factors only, full G": CalibrationModel(accelerometer_K="scale", gyroscope_K="scale", gyroscope_G="full"),
}
#: The two readings of the paper's "2 deg azimuth deviation": the truth, and what compensation corrects.
READINGS = {
    "fixture_alpha": {"truth": FIXTURES / "truth" / "paper_flat_azimuth.yaml",
                      "what": "fixture azimuth deviation alpha of Eq. (5): true alpha 2 deg; compensated = "
                              "references with the measured alpha (2 deg), original = alpha 0"},
    "table_azimuth": {"truth": FIXTURES / "truth" / "paper_flat_table_azimuth.yaml",
                      "what": "table azimuth A off by 2 deg (a rotation about Down), fixture perfect: true A 14.5 "
                              "deg; compensated = references with A 14.5 deg, original = the station's 12.5 deg"},
}
#: The paper's Table 1 pattern, as tests on a variant (means over the seeds): small MAE changes, the
#: compensated MAE lower on the whole (the paper: 1.8, 11.4, 4.9 %), "no effect on estimation of
#: accelerometer's parameters", and "compensation of azimuth angle mostly changes the acceleration terms
#: in gyroscope's error model" (G moves by more of its sigmas than K does).
PATTERN = {"gyro_mae_reduction_percent_max": 25.0, "gyro_mae_reduction_percent_mean_min": 0.5,
           "accel_mae_change_percent_max": 0.1, "accel_change_sigmas_max": 1.0}
PATTERN_TESTS = ("small gyro MAE changes (every axis within 25 %, compensated lower by > 0.5 % on average)",
                 "accelerometer untouched (MAE within 0.1 %, bias and K within 1 sigma)",
                 "gyro change mostly in the g-terms (G moves by more sigmas than K)")
#: Seeds per Table 1 variant (the spread of the MAE change).
TABLE1_SEEDS = {False: 8, True: 3}
#: Fig. 9: the truth has accelerometer K2, so the calibration estimates K2 as well.
FIG9_MODEL = CalibrationModel(accelerometer_K2=True, gyroscope_G="full")
NO_K2 = "compensated, K2 not estimated"


@dataclass
class PaperResults:
    quick: bool
    seed: int
    sizes: dict
    seeds: list = field(default_factory=list)  # (what, seeds, command)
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


class _Plans:
    """The run's plans, each file loaded once: Table 1, Table 2 and Fig. 9 share them (a plan is not
    changed by its users, and its derivations are cached on it, so sharing also derives each once)."""

    def __init__(self, quick: bool):
        self.quick = quick
        self._full: dict[Path, object] = {}
        self._evaluated: dict[Path, object] = {}

    def full(self, path: Path):
        """The plan as the file gives it."""
        if path not in self._full:
            self._full[path] = load_plan(path)
        return self._full[path]

    def evaluated(self, path: Path):
        """The plan the evaluation runs: the file's, shortened in quick runs (evaluation.shortened_plan)."""
        if path not in self._evaluated:
            sizes = SIZES[self.quick]
            plan = self.full(path)
            self._evaluated[path] = shortened_plan(plan, sizes["static_s"], sizes["rate_deg_s"]) if self.quick else plan
        return self._evaluated[path]


class _Steps:
    """Progress of the long steps on the console (tqdm; by default only on a terminal)."""

    def __init__(self, total: int, progress: bool | None):
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="step", desc="paper", leave=False, mininterval=0,
                        disable=None if progress is None else not progress)

    def __call__(self, what: str, n: int = 1):
        self.bar.set_postfix_str(what, refresh=False)
        self.bar.update(n)

    def close(self):
        self.bar.close()


def table1_variants(quick: bool, seeds: list[int], steps=None, plans: _Plans | None = None) -> tuple[list[dict], dict]:
    """Every (reading, plan, model): MAE with and without compensation per seed and the coefficient
    change. Also returns the first seed's full-K pair of the fixture reading on standard_flat (the gauge)."""
    plans = plans or _Plans(quick)
    variants, gauge_pairs = [], {}
    for reading, spec in READINGS.items():
        truth = load_truth(spec["truth"])
        for plan_name, path in TABLE1_PLANS.items():
            plan = plans.evaluated(path)
            if reading == "fixture_alpha":
                compensated, original = reference_models(plan, "measured"), reference_models(plan, "zero")
            else:
                compensated, original = azimuth_references(plan, truth.azimuth), reference_models(plan, "zero")
            per_model = {name: [] for name in TABLE1_MODELS}
            simulator = Simulator(plan, truth)  # the noise-free outputs once for all seeds
            for s in seeds:
                recording = simulator.simulate(s, progress=False)
                for name, pair in calibrate_models(plan, recording, TABLE1_MODELS, compensated, original).items():
                    per_model[name].append(pair)
                if steps:
                    steps(f"Table 1 {reading} {plan_name} seed {s}")
            for name, pairs in per_model.items():
                variants.append(_variant(reading, plan_name, spec, name, seeds, pairs, len(plan.tests)))
            gauge_pairs[reading, plan_name] = per_model["full K, full G"][0]
    return variants, gauge_pairs


def _model_dict(model: CalibrationModel) -> dict:
    return dataclasses.asdict(model)


def _variant(reading, plan_name, spec, model_name, seeds, pairs, plan_tests) -> dict:
    gyro = np.array([p.gyro_mae_deg_h() for p in pairs])  # (seeds, 2 = compensated/original, 3)
    accel = np.array([p.accel_mae_ug() for p in pairs])
    reduction = 100.0 * (gyro[:, 1] - gyro[:, 0]) / gyro[:, 1]  # (seeds, 3), positive: compensated lower
    accel_change = 100.0 * np.abs(accel[:, 1] - accel[:, 0]) / accel[:, 1]
    changes = [coefficient_change(p) for p in pairs]
    scale = {"accelerometer": {"bias": MICRO_G, "K": ARCSEC, "K2": MICRO_G / G0**2},
             "gyroscope": {"bias": DEG_PER_HOUR, "K": ARCSEC, "G": DEG_PER_HOUR / G0}}
    units = {"bias": {"accelerometer": "ug", "gyroscope": "deg/h"}, "K": "arcsec (1 arcsec = 4.85 ppm)",
             "K2": "ug/g^2", "G": "deg/h/g"}
    coefficient = {}
    for triad, groups in scale.items():
        coefficient[triad] = {}
        for group, unit in groups.items():
            first = changes[0][triad][group]["change"] / unit
            coefficient[triad][group] = {
                "change_first_seed": first.tolist(),
                "max_abs_change": float(np.max([np.max(np.abs(c[triad][group]["change"])) for c in changes]) / unit),
                "max_sigmas": float(np.max([np.max(c[triad][group]["sigmas"]) for c in changes])),
                "unit": units[group][triad] if group == "bias" else units[group]}
    mean_reduction = reduction.mean(axis=0)
    accel_sigmas = max(coefficient["accelerometer"][g]["max_sigmas"] for g in ("bias", "K"))
    gyro_change = coefficient["gyroscope"]
    tests = dict(zip(PATTERN_TESTS, (
        bool(np.all(np.abs(mean_reduction) <= PATTERN["gyro_mae_reduction_percent_max"])
             and mean_reduction.mean() > PATTERN["gyro_mae_reduction_percent_mean_min"]),
        bool(accel_change.max() <= PATTERN["accel_mae_change_percent_max"]
             and accel_sigmas <= PATTERN["accel_change_sigmas_max"]),
        bool(gyro_change["G"]["max_sigmas"] > gyro_change["K"]["max_sigmas"]))))
    return {"reading": reading, "plan": plan_name, "truth": _rel(spec["truth"]), "model": model_name,
            "calibration_model": _model_dict(pairs[0].model), "plan_tests": plan_tests, "seeds": list(seeds),
            "gyro_mae_deg_h": {"original": gyro[:, 1].tolist(), "compensated": gyro[:, 0].tolist()},
            "accel_mae_ug": {"original": accel[:, 1].tolist(), "compensated": accel[:, 0].tolist()},
            "gyro_mae_reduction_percent": {"per_seed": reduction.tolist(), "mean": mean_reduction.tolist(),
                                           "std": reduction.std(axis=0, ddof=1).tolist() if len(seeds) > 1
                                           else [0.0] * 3},
            "accel_mae_change_percent_max": float(accel_change.max()),
            "coefficient_change": coefficient, "paper_pattern": tests,
            "matches_paper": all(tests.values())}
def compute(quick: bool = False, seed: int = 1, progress: bool | None = False) -> PaperResults:
    """Every number of the report. Seeds: Table 1 recordings `seed, seed + 30, seed + 31, ..`, Fig. 9
    calibration `seed + 1`, Table 2 alignments `seed + 10 ..`, vibration motion `seed + 20`, IMU noise of
    the static and vibration records `seed + 21`, `seed + 22`. `progress`: a tqdm bar over the long steps
    (None: on a terminal only)."""
    sizes = SIZES[quick]
    res = PaperResults(quick, seed, sizes)
    paper_cmd = f"fixturegen paper --out DIR{' --quick' if quick else ''} --seed {seed}"
    table1_seeds = [seed] + [seed + 30 + k for k in range(TABLE1_SEEDS[quick] - 1)]
    navigations = 3 + 2 * (len(FIG9_COEFFICIENTS) + 1)
    steps = _Steps(len(READINGS) * len(TABLE1_PLANS) * len(table1_seeds) + 4 + navigations, progress)
    try:
        _compute(res, paper_cmd, table1_seeds, steps)
    finally:
        steps.close()
    return res


#: The coefficient sets of Fig. 9 (label -> where they come from); NO_K2 only for the vibration record.
FIG9_COEFFICIENTS = ("compensated", "uncompensated", "true coefficients", NO_K2)


def _compute(res: PaperResults, paper_cmd: str, table1_seeds: list[int], steps) -> None:
    quick, seed, sizes = res.quick, res.seed, res.sizes
    # Fig. 6: the correction matrix of special45 along each deviation.
    special_path, flat_path = FIXTURES / "plans" / "paper_special45.yaml", TABLE1_PLANS["standard_flat"]
    plans = _Plans(quick)
    special_full = plans.full(special_path)
    fd = derive_mounting(special_full).fixture
    res.fig6 = {"sweeps": [sweep(fd, s, -1.0 * DEG, 1.0 * DEG, sizes["steps"]) for s in fd.deviation_symbols],
                "measured": matrix_metrics(correction_rotation(special_full)),
                "deviations": {d.name: float(d.value) for d in fd.fixture.deviations}}

    # Fig. 8: analytic accelerometer X across the paper plan's static tests.
    res.fig8 = analytic_values(special_full)
    steps("Fig. 6, Fig. 8")

    # Table 1: both readings of the 2 deg deviation, both plans, every error model, several seeds.
    variants, gauge_pairs = table1_variants(quick, table1_seeds, steps, plans)
    pair = gauge_pairs["fixture_alpha", "standard_flat"]
    c_bx = correction_rotation(plans.full(flat_path))
    phi = -vee(c_bx)  # C_B^X = I - [phi x]
    k_comp, k_unc = pair.compensated.imu_model().gyroscope.K, pair.uncompensated.imu_model().gyroscope.K
    predicted_k = (np.eye(3) + k_comp) @ c_bx - np.eye(3)  # the gauge: K_unc = (I + K) C_B^X - I
    comp, unc = pair.gyro_mae_deg_h()
    res.table1 = {"variants": variants, "seeds": table1_seeds, "pair": pair, "mae_compensated": comp,
                  "mae_uncompensated": unc, "accel_mae": pair.accel_mae_ug(), "phi": phi,
                  "k_difference": k_unc - k_comp, "k_gauge_error": k_unc - predicted_k,
                  "tests": len(pair.compensated.residuals)}
    for reading, spec in READINGS.items():
        for plan_name, path in TABLE1_PLANS.items():
            command = paper_cmd if quick else (
                f"fixturegen simulate {_rel(path)} --truth {_rel(spec['truth'])} --out /tmp/t1 --seed S && "
                f"fixturegen calibrate {_rel(path)} /tmp/t1/recording.npz --G --out /tmp/t1cal")
            res.seeds.append((f"Table 1 recordings ({plan_name}, {Path(spec['truth']).stem})", table1_seeds, command))

    # Table 2: alignments on the flat station with the compensated Table-1 coefficients, at the index that
    # points body z East (from the station's measured azimuth and alpha), tilt 0.
    flat_truth = load_truth(READINGS["fixture_alpha"]["truth"])
    seeds = [seed + 10 + k for k in range(3)]
    flat_full = plans.full(flat_path)
    align_index = axis_toward_index(reference_models(flat_full)["default"], ALIGN_TILT, EAST_AXIS)
    alignments = table2_alignments(flat_full, flat_truth, pair.compensated.imu_model(), seeds, ALIGN_TILT,
                                   align_index, sizes["align_s"], AZIMUTH_ERROR)
    model = true_reference_models(flat_full, flat_truth)["default"]
    c_true = model.dcm(ALIGN_TILT, align_index)[0]
    lat = model.latitude
    predicted = c_true @ (earth.OMEGA_IE * math.cos(lat) * np.array([1.0 - math.cos(AZIMUTH_ERROR),
                                                                     math.sin(AZIMUTH_ERROR), 0.0]))
    # The same records (same seeds), calibrated with the uncompensated coefficients, for the self-alignment.
    uncomp_align = table2_alignments(flat_full, flat_truth, pair.uncompensated.imu_model(), seeds, ALIGN_TILT,
                                     align_index, sizes["align_s"], AZIMUTH_ERROR)
    res.table2 = {"alignments": alignments, "uncompensated_coefficients": uncomp_align, "predicted": predicted,
                  "c_true": c_true, "lat": lat, "seeds": seeds, "index": align_index, "tilt": ALIGN_TILT}
    res.seeds.append((f"Table 2 alignments 1-3 (flat, tilt 0, index {align_index / DEG:.2f} deg, "
                      f"{sizes['align_s']:g} s)", seeds, paper_cmd))
    steps("Table 2 alignments")

    # Fig. 9: special45, paper plan, a truth with K2; navigation at rest and under random vibration.
    special_truth_path = FIXTURES / "truth" / "paper_special45_k2.yaml"
    special_truth = load_truth(special_truth_path)
    special = plans.evaluated(special_path)
    models9 = {"with K2": FIG9_MODEL, "without K2": EVALUATION_MODEL}
    pairs9 = calibrate_models(special, simulate(special, special_truth, seed + 1, progress=False), models9,
                              reference_models(special, "measured"), reference_models(special, "zero"))
    pair9 = pairs9["with K2"]
    res.seeds.append(("Fig. 9 calibration recording (paper_special45, paper_special45_k2)", [seed + 1],
                      paper_cmd if quick else f"fixturegen simulate {_rel(special_path)} --truth "
                      f"{_rel(special_truth_path)} --out /tmp/f9 --seed {seed + 1}"))
    steps("Fig. 9 calibration")
    true_model = true_reference_models(special_full, special_truth)["default"]
    c_rest = true_model.dcm(NAV_TILT, NAV_INDEX)[0]
    site = special_full.station.site
    coefficients = {"compensated": pair9.compensated.imu_model(), "uncompensated": pair9.uncompensated.imu_model(),
                    "true coefficients": special_truth.imu}
    vibrated = {**coefficients, NO_K2: pairs9["without K2"].compensated.imu_model()}
    records = {}
    for name, spectrum in (("static", STATIC), ("vibration", SPECTRUM)):
        records[name] = vibration_motion(spectrum, sizes["nav_s"], sizes["nav_hz"], c_rest, true_model.latitude,
                                         float(site.longitude), float(site.height), true_model.gravity, seed + 20)
    res.seeds.append(("Fig. 9 vibration motion (multisine phases)", [seed + 20], paper_cmd))
    res.seeds.append(("Fig. 9 IMU noise, static record", [seed + 21], paper_cmd))
    res.seeds.append(("Fig. 9 IMU noise, vibration record", [seed + 22], paper_cmd))
    steps("Fig. 9 records")
    raw = {"static": imu_increments(records["static"], special_truth, seed + 21),  # each is used twice
           "vibration": imu_increments(records["vibration"], special_truth, seed + 22)}
    runs = {"static": navigate_with_coefficients(records["static"], special_truth, seed + 21, coefficients,
                                                 raw=raw["static"])}
    steps("Fig. 9 navigation at rest", 3)
    runs["vibration"] = navigate_with_coefficients(records["vibration"], special_truth, seed + 22, vibrated,
                                                   raw=raw["vibration"])
    steps("Fig. 9 navigation under vibration", len(vibrated))
    aligned = self_aligned_states(records["static"], special_truth, seed + 21, vibrated, raw=raw["static"])
    runs["vibration, self-aligned"] = navigate_with_coefficients(records["vibration"], special_truth, seed + 22,
                                                                 vibrated, {k: v[0] for k, v in aligned.items()},
                                                                 raw=raw["vibration"])
    steps("Fig. 9 navigation, self-aligned", len(vibrated))
    phi9 = -vee(correction_rotation(special_full))
    tilt_n = c_rest.T @ phi9
    time = runs["vibration"].errors["compensated"].time
    prediction = schuler_tilt_position(tilt_n, true_model.gravity, true_model.latitude, time)
    vib = records["vibration"]
    rms = {"velocity": (float(np.sqrt(np.mean(vib.velocity_ned[:-1] ** 2))), SPECTRUM.velocity_rms),
           "displacement": (float(np.sqrt(np.mean(vib.position_ned[:-1] ** 2))), SPECTRUM.displacement_rms),
           "angle": (float(np.sqrt(np.mean(vib.theta[:-1] ** 2))), SPECTRUM.angle_rms)}
    # Rectification: E[f_i^2] of the vibration, the same on every body axis for an isotropic PSD.
    rectification = special_truth.imu.accelerometer.K2 * SPECTRUM.accel_rms_m_s2 ** 2
    # Its position error: a bias a_N acts as the tilt (a_E / g, -a_N / g) through the Schuler loop.
    a_ned = c_rest.T @ rectification
    rectified = schuler_tilt_position(np.array([a_ned[1], -a_ned[0], 0.0]) / true_model.gravity,
                                      true_model.gravity, true_model.latitude, time)[-1]
    res.fig9 = {"runs": runs, "aligned": aligned, "prediction": prediction, "phi": phi9, "tilt_ned": tilt_n,
                "pair": pair9, "records": records, "spectrum": SPECTRUM, "rms": rms, "rectification": rectification,
                "rectification_position": rectified,
                "k2": {"true": special_truth.imu.accelerometer.K2,
                       "compensated": pair9.compensated.imu_model().accelerometer.K2,
                       "sigma": np.array(pair9.compensated.sigma_model()["accelerometer"]["K2"])}}


# --- figures ---------------------------------------------------------------------------------------

COLOURS = {"compensated": "tab:blue", "uncompensated": "tab:red", "true coefficients": "0.35",
           "compensated, K2 not estimated": "tab:orange"}
#: matplotlib's defaults but for titles one step smaller; set while a figure is built and drawn
#: (tick labels are made at the draw), not for the whole process. axes.titley fixed at the top of the axes,
#: where matplotlib would put it anyway (no ticks above), spares it measuring the axes for it at each draw.
STYLE = {"font.size": 10, "axes.titlesize": 11, "figure.titlesize": 12, "axes.titley": 1.0}
#: Margins (inches) chosen for each figure's labels: tick labels of up to 6 characters and an axis label
#: on the left of each panel, the x label below, a title above and the figure's title on top.
FIG8_MARGINS = Margins(left=0.75, right=0.2, bottom=0.55, top=0.6, between_rows=0.6)
FIG9_MARGINS = Margins(left=0.85, right=0.15, bottom=0.55, top=0.6, between_columns=0.85, between_rows=0.75)
VELOCITY_MARGINS = Margins(left=0.75, right=0.15, bottom=0.55, top=0.65, between_columns=0.75)


def _draw(build, path: Path, *args) -> None:
    """Build the figure in the paper's style and write it as PNG."""
    import matplotlib

    with matplotlib.rc_context(STYLE):
        save_png(build(*args), path)


def plot_fig8(values, path: Path) -> None:
    _draw(fig8_figure, path, values)


def fig8_figure(values):
    fig, ((top,), (bottom,)) = new_figure(9, 6.5, FIG8_MARGINS, rows=2)
    ids = np.array(values.test_ids)
    comp, nom = values.compensated[:, 0] / MILLI_G, values.nominal[:, 0] / MILLI_G
    for k, block in enumerate((ids <= 6, (ids >= 7) & (ids <= 12))):  # one line per tilt sweep
        top.plot(ids[block], comp[block], "o-", color=COLOURS["compensated"],
                 label="compensated (measured deviations)" if k == 0 else None)
        top.plot(ids[block], nom[block], "s--", color=COLOURS["uncompensated"],
                 label="uncompensated (nominal fixture)" if k == 0 else None)
    for k in (6, 12):
        # one line, in the free band between the curve and the zero line (nothing to cross, nothing cut off)
        top.annotate(f"test {k} (tilt 90 deg): compensated = 0 ({abs(comp[ids == k][0]):.0e} mg)",
                     (k, comp[ids == k][0]), xytext=(-30, 8), textcoords="offset points", ha="right", va="bottom",
                     fontsize=8, arrowprops={"arrowstyle": "->", "color": "0.4"})
    top.set_xticks(np.arange(1, 13))
    top.set_xlim(0.5, 12.5)
    top.set_ylim(-0.5, 6.2)  # room for the legend above the curves
    top.set_ylabel("accelerometer X reference (mg)")
    top.set_title("Tests 1-12: tilt 0..90 deg in 18 deg steps at index 0 (1-6) and 180 deg (7-12)")
    top.legend(loc="upper center", ncol=2)
    top.grid(True, alpha=0.3)
    bottom.bar(ids, comp - nom, color=COLOURS["compensated"], alpha=0.8)
    bottom.set_xlabel("test number (paper_special45 plan, static tests)")
    bottom.set_ylabel("compensated - nominal (mg)")
    bottom.set_title("Difference over all static tests (13-18: index 90 / 270 deg, x axis near +-1 g)")
    bottom.set_xticks(ids)
    bottom.grid(True, alpha=0.3, axis="y")
    fig.suptitle("Fig. 8: analytical accelerometer X values with and without fixture compensation (special45)")
    return fig


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _decade_label(value: float, _position=None) -> str:
    """A log axis' label 10^k as plain text with superscript digits (matplotlib's labels are mathtext, which
    parses each label at every draw: ~8 % of the figures' CPU); other values as %g."""
    exponent = round(math.log10(value)) if value > 0 else None
    if exponent is None or not math.isclose(value, 10.0 ** exponent, rel_tol=1e-9):
        return f"{value:g}"
    return "10" + str(exponent).translate(_SUPERSCRIPT)


def _style(label: str, dashed: bool) -> dict:
    """Line style per coefficient set; `dashed` draws "uncompensated" dashed where it lies on "compensated"."""
    if label == "true coefficients":
        return {"color": COLOURS[label], "lw": 1.0, "ls": ":"}
    return {"color": COLOURS[label], "lw": 1.4, "ls": "--" if dashed and label == "uncompensated" else "-"}


def _nav_lines(ax, run, component, step=1, dashed=False):
    for label, errors in run.errors.items():
        e = errors.decimated(step)
        ax.plot(e.time, e.position[:, component], label=label, **_style(label, dashed))


ROW_TITLES = {"vibration": "initial attitude = true case attitude",
              "vibration, self-aligned": "initial attitude from a self-alignment (static record)",
              "static": "initial attitude = true case attitude"}


def plot_fig9(results: PaperResults, path: Path, record_names: list[str], title: str) -> None:
    """One row per run (north, east, horizontal position error); the tilt prediction where the
    initial attitude is the true case attitude."""
    _draw(fig9_figure, path, results, record_names, title)


def fig9_figure(results: PaperResults, record_names: list[str], title: str):
    fig9 = results.fig9
    fig, rows = new_figure(14, 4.3 * len(record_names), FIG9_MARGINS, rows=len(record_names), columns=3)
    for axes, record_name in zip(rows, record_names):
        run = fig9["runs"][record_name]
        step = max(1, run.record.n // 3000)
        time = run.errors["compensated"].time[::step]
        self_aligned = "self-aligned" in record_name  # compensated and uncompensated coincide there
        for ax, component, name in ((axes[0], 0, "north"), (axes[1], 1, "east")):
            _nav_lines(ax, run, component, step=step, dashed=self_aligned)
            if not self_aligned:
                ax.plot(time, fig9["prediction"][::step, component], "k--", lw=0.9,
                        label="uncompensated, predicted (tilt + Schuler)")
            ax.set_xlabel("time (s)")
            ax.set_ylabel(f"{name} position error (m)")
            ax.set_title(f"{name.capitalize()}: {ROW_TITLES[record_name]}", fontsize=9)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8, loc="lower left")
        ax = axes[2]
        for label, errors in run.errors.items():
            e = errors.decimated(step)
            ax.semilogy(e.time[1:], np.maximum(e.horizontal[1:], 1e-6), label=label, **_style(label, self_aligned))
        ax.set_xlabel("time (s)")
        ax.set_ylabel("horizontal position error (m, log)")
        ax.set_title(f"Horizontal: {ROW_TITLES[record_name]}", fontsize=9)
        ax.minorticks_off()  # decades only: 8 minor ticks a decade over 8 decades were ~6 % of the figures' CPU
        ax.yaxis.set_major_formatter(_decade_label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    return fig


def plot_velocity(results: PaperResults, path: Path) -> None:
    _draw(velocity_figure, path, results)


def velocity_figure(results: PaperResults):
    run = results.fig9["runs"]["vibration"]
    step = max(1, run.record.n // 3000)
    fig, (axes,) = new_figure(11, 4, VELOCITY_MARGINS, columns=2)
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
    return fig


# --- results.json --------------------------------------------------------------------------------

SCHEMA_ID = "fixturegen-paper-results/1"


def _clean(value):
    """JSON-ready: arrays to lists, floats to 12 significant digits (the same text on any machine)."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(f"{float(value):.12g}") + 0.0  # + 0.0: no "-0.0"
    return value


def _run_row(record: str, initialisation: str, label: str, e) -> dict:
    return {"record": record, "initialisation": initialisation, "coefficients": label,
            "final_north_m": e.position[-1, 0], "final_east_m": e.position[-1, 1],
            "final_horizontal_m": e.horizontal[-1], "max_horizontal_m": e.horizontal.max(),
            "final_velocity_m_s": float(np.hypot(*e.velocity[-1, :2]))}


def document(res: PaperResults) -> dict:
    """Every number of the report, machine-readable (model/schema/paper_results.json); the report is rendered
    from this document alone."""
    sizes = res.sizes
    f6, v = res.fig6, res.fig8
    fig6 = {"deviations_deg": {k: x / DEG for k, x in f6["deviations"].items()}, "measured": f6["measured"],
            "sweeps": f6["sweeps"]}
    fig8 = {"plan": "paper_special45",
            "tests": [{"id": t, "tilt_deg": v.tilt[k] / DEG, "index_deg": v.index[k] / DEG,
                       "compensated_mg": v.compensated[k] / MILLI_G, "nominal_mg": v.nominal[k] / MILLI_G}
                      for k, t in enumerate(v.test_ids)]}
    t1 = res.table1
    kd = t1["k_difference"]
    table1 = {"paper": PAPER_TABLE1, "readings": {k: r["what"] for k, r in READINGS.items()},
              "plans": list(TABLE1_PLANS), "models": {k: _model_dict(m) for k, m in TABLE1_MODELS.items()},
              "seeds": t1["seeds"], "pattern_tests": list(PATTERN_TESTS), "pattern_thresholds": PATTERN,
              "variants": t1["variants"],
              "gauge": {"reading": "fixture_alpha", "plan": "standard_flat", "model": "full K, full G",
                        "seed": t1["seeds"][0], "tests": t1["tests"], "phi_deg": t1["phi"] / DEG,
                        "gyro_mae_compensated_deg_h": t1["mae_compensated"],
                        "gyro_mae_uncompensated_deg_h": t1["mae_uncompensated"],
                        "accel_mae_compensated_ug": t1["accel_mae"][0],
                        "k_difference_skew_arcsec": vee(kd) / ARCSEC,
                        "k_difference_scale_ppm": np.diag(kd) / PPM,
                        "k_gauge_error_max": float(np.max(np.abs(t1["k_gauge_error"])))}}
    t2 = res.table2
    alignments = []
    for k, (a, b) in enumerate(zip(t2["alignments"], t2["uncompensated_coefficients"])):
        alignments.append({
            "number": k + 1, "seed": a.seed,
            "original_deg_h": a.uncompensated.gyro_residual / DEG_PER_HOUR,
            "compensated_deg_h": a.compensated.gyro_residual / DEG_PER_HOUR,
            "shift_deg_h": (a.uncompensated.gyro_residual - a.compensated.gyro_residual) / DEG_PER_HOUR,
            "accel_change_max_m_s2": float(np.max(np.abs(a.uncompensated.accel_residual - a.compensated.accel_residual))),
            "self_alignment": [{"coefficients": name, "attitude_error_arcmin": o.attitude_error / ARCMIN,
                                "heading_sigma_arcmin": o.fine.misalignment_sigma[2] / ARCMIN}
                               for name, o in (("compensated", a.compensated), ("uncompensated", b.compensated))]})
    c = t2["c_true"]
    headings = np.degrees(np.arctan2(c[:, 1], c[:, 0])) % 360.0
    table2 = {"station": "flat", "tilt_deg": t2["tilt"] / DEG, "index_deg": t2["index"] / DEG,
              "east_axis": "xyz"[EAST_AXIS], "body_axes_ned": c, "body_axes_heading_deg": headings,
              "azimuth_error_arcmin": AZIMUTH_ERROR / ARCMIN, "align_s": sizes["align_s"],
              "latitude_deg": t2["lat"] / DEG,
              "east_shift_deg_h": earth.OMEGA_IE * math.cos(t2["lat"]) * math.sin(AZIMUTH_ERROR) / DEG_PER_HOUR,
              "predicted_shift_deg_h": t2["predicted"] / DEG_PER_HOUR, "alignments": alignments,
              "paper": PAPER_TABLE2,
              "paper_shift_mean_deg_h": (np.array(PAPER_TABLE2["original"]) - np.array(PAPER_TABLE2["compensated"])).mean(axis=0)}
    f9 = res.fig9
    runs = []
    for record_name, run in f9["runs"].items():
        record, _, init = record_name.partition(", ")
        for label, e in run.errors.items():
            runs.append(_run_row(record, init or "true attitude", label, e))
    sa = f9["runs"]["vibration, self-aligned"].errors
    spectrum = f9["spectrum"]
    fig9 = {"station": "special45", "truth": "paper_special45_k2", "calibration_model": _model_dict(FIG9_MODEL),
            "calibration_seed": res.seed + 1, "tilt_deg": NAV_TILT, "index_deg": NAV_INDEX,
            "nav_s": sizes["nav_s"], "nav_hz": sizes["nav_hz"], "spectrum": spectrum.to_dict(),
            "spectrum_text": spectrum.describe(),
            "rms": {k: {"generated": g, "stated": st} for k, (g, st) in f9["rms"].items()},
            "mean_displacement_max_m": float(np.max(np.abs(f9["records"]["vibration"].position_ned[:-1].mean(axis=0)))),
            "phi_arcsec": f9["phi"] / ARCSEC, "tilt_ned_arcsec": f9["tilt_ned"] / ARCSEC,
            "predicted_uncompensated_m": f9["prediction"][-1],
            "rectification_ug": f9["rectification"] / MICRO_G,
            "rectification_left_ug": (f9["k2"]["true"] - f9["k2"]["compensated"]) * SPECTRUM.accel_rms_m_s2 ** 2 / MICRO_G,
            "rectification_position_m": float(np.hypot(*f9["rectification_position"])),
            "k2_ug_g2": {k: x * G0**2 / MICRO_G for k, x in f9["k2"].items()},
            "self_aligned_difference_m": float(np.max(np.abs(sa["compensated"].position - sa["uncompensated"].position))),
            "self_alignment_error_arcmin": {k: x[1] / ARCMIN for k, x in f9["aligned"].items()},
            "runs": runs}
    return _clean({"schema": SCHEMA_ID, "fixturegen": __version__,
                   "command": f"fixturegen paper --out DIR{' --quick' if res.quick else ''} --seed {res.seed}",
                   "quick": res.quick, "seed": res.seed, "sizes": sizes,
                   "seeds": [{"what": w, "seeds": list(ss), "command": cmd} for w, ss, cmd in res.seeds],
                   "fig6": fig6, "fig8": fig8, "table1": table1, "table2": table2, "fig9": fig9})


# --- the report ------------------------------------------------------------------------------------

def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _vec(values, fmt="{:.4f}") -> list[str]:
    return [fmt.format(v) for v in values]


def _pm(mean, std) -> str:
    return f"{mean:+.1f} ± {std:.1f}"


def _change_cell(group: dict, fmt: str) -> str:
    return f"{fmt.format(group['max_abs_change'])} ({group['max_sigmas']:.1f} σ)"


def _verdict(table1: dict) -> dict:
    """Which variants show the paper's pattern, by reading."""
    matches = [v for v in table1["variants"] if v["matches_paper"]]
    by_reading = {r: [v for v in matches if v["reading"] == r] for r in table1["readings"]}
    return {"matches": matches, "by_reading": by_reading,
            "total": {r: sum(v["reading"] == r for v in table1["variants"]) for r in table1["readings"]}}


def report_text(doc: dict) -> str:
    """report.md, rendered from the results document (`document`) alone."""
    sizes, quick, seed = doc["sizes"], doc["quick"], doc["seed"]
    lines = [f"# The paper's evaluation, regenerated{' (quick, reduced sizes)' if quick else ''}", "",
             f"Made by `{doc['command']}` (fixturegen {doc['fixturegen']}). Every number below comes from that "
             "command and is in `results.json` beside this report (schema `fixturegen/model/schema/paper_results.json`); "
             "the same seed gives the same report. Paper: Abdoli & Taghavi, *Modification in calibration of "
             "strapdown INS due to compensation of inherent error in fixture manufacturing* (Test and Evaluation "
             "section).", ""]
    if quick:
        lines += [f"**Quick mode:** plans shortened (static tests {sizes['static_s']:g} s, rate tests at "
                  f"{sizes['rate_deg_s']:g} deg/s, one turn), alignments {sizes['align_s']:g} s, navigation "
                  f"{sizes['nav_s']:g} s, {len(doc['table1']['seeds'])} seeds per Table 1 variant. The full-size "
                  f"report is `fixturegen paper --out DIR --seed {seed}`.", ""]
    lines += ["## Simulations and seeds", "", _row(["simulation", "seed", "reproduce"]), _row(["---"] * 3)]
    lines += [_row([r["what"], ", ".join(str(x) for x in r["seeds"]), f"`{r['command']}`"]) for r in doc["seeds"]]
    lines += ["", "\"Compensated\": references with the fixture's measured deviations (or, in Table 1's second "
              "reading, the true table azimuth); \"uncompensated\" or \"original\": without. Calibration model: "
              "full 9-term K for both triads and gyro g-sensitivity G (`fixturegen calibrate --G`) unless a table "
              "says otherwise; Fig. 9 adds the accelerometer K2 (`--K2 --G`).", ""]

    # Fig. 6
    f6 = doc["fig6"]
    m = f6["measured"]
    lines += ["## Fig. 6: the correction matrix of special45", "", "![Fig. 6](fig6.png)", "",
              f"At the measured deviations ({', '.join(f'{k} = {v:+.3f} deg' for k, v in f6['deviations_deg'].items())}): "
              f"trace {m['trace']:.9f} (ideal 3), infinity-norm {m['inf_norm']:.9f} (ideal 1), rotation angle "
              f"{m['angle_arcsec']:.1f} arcsec.", "", _row(["sweep (others 0)", "trace at -1 / +1 deg",
                                                            "inf-norm at -1 / +1 deg", "angle at +-1 deg (arcsec)"]),
              _row(["---"] * 4)]
    for sw in f6["sweeps"]:
        lines.append(_row([sw["deviation"], f"{sw['trace'][0]:.6f} / {sw['trace'][-1]:.6f}",
                           f"{sw['inf_norm'][0]:.6f} / {sw['inf_norm'][-1]:.6f}",
                           f"{sw['angle_arcsec'][0]:.1f} / {sw['angle_arcsec'][-1]:.1f}"]))
    lines += ["", "As in the paper, the trace falls and the infinity-norm grows away from zero deviation, the "
              "norm faster than the trace (first order vs second order in the deviation); the rotation angle is "
              "linear in the deviation and the one to quote in arcsec. The trace and angle curves of alpha2 and alpha3 "
              "coincide: each deviation alone is one rotation by its own angle; the infinity-norm tells them apart "
              "because it depends on the rotation axis.", ""]

    # Fig. 8
    tests8 = doc["fig8"]["tests"]
    lines += ["## Fig. 8: analytical accelerometer-X values across the paper plan's tests", "", "![Fig. 8](fig8.png)",
              "", _row(["test", "tilt (deg)", "index (deg)", "compensated (mg)", "nominal (mg)", "difference (mg)"]),
              _row(["---"] * 6)]
    for t in tests8:
        c, n = t["compensated_mg"][0], t["nominal_mg"][0]
        lines.append(_row([t["id"], f"{t['tilt_deg']:g}", f"{t['index_deg']:g}", f"{c:.6g}", f"{n:.6g}",
                           f"{c - n:+.4f}"]))
    six = [abs(t["compensated_mg"][0]) * MILLI_G for t in tests8 if t["id"] in (6, 12)]
    lines += ["", f"Tests 6 and 12 (tilt 90 deg): compensated X values {six[0]:.1e} and {six[1]:.1e} m/s^2, zero "
              "as the paper says (the X axis is horizontal at 90 deg tilt whatever the deviations). The nominal "
              "fixture puts X along the tilt axis at index 0 and 180 deg, so its X value is zero in all of tests "
              "1-12; the measured plate angle adds about 4.7 mg times cos(tilt). The paper's figure has no "
              "printed numbers to compare beyond this shape.", ""]
    lines += _table1_lines(doc["table1"], quick)
    lines += _table2_lines(doc["table2"])
    lines += _fig9_lines(doc["fig9"])
    verdict = _verdict(doc["table1"])
    favoured = max(verdict["by_reading"], key=lambda r: len(verdict["by_reading"][r]))
    lines += ["## Where this differs from the paper, in one list", "",
              f"- Table 1: of the {len(doc['table1']['variants'])} variants, "
              f"{len(verdict['matches'])} show the paper's pattern, "
              + ", ".join(f"{len(verdict['by_reading'][r])} of {verdict['total'][r]} in the {r} reading"
                          for r in verdict["by_reading"])
              + f". The evidence favours the {favoured} reading. Not reproduced: the paper's exact MAE values "
              "(an unknown INS and plan; ours scatter between seeds by as much as the paper's differences).",
              f"- Table 2: the 18 arcmin effect is reproduced on the East-pointing gyro "
              f"{doc['table2']['east_axis'].upper()} ({doc['table2']['predicted_shift_deg_h']['xyz'.index(doc['table2']['east_axis'])]:.4f} "
              "deg/h, the paper 0.0639-0.0640); the absolute bias values are not (the paper does not say what its "
              "INS or its bias values are).",
              "- Fig. 9: a large improvement when the case attitude is known; with self-alignment the improvement "
              "is zero. The paper does not say how it initialised.",
              "- Fig. 8 and Fig. 6: the same shapes; the paper prints no numbers.", ""]
    return "\n".join(lines)


def _table1_lines(t1: dict, quick: bool) -> list[str]:
    n_seeds = len(t1["seeds"])
    paper = t1["paper"]
    paper_reduction = [100.0 * (o - c) / o for o, c in zip(paper["original"], paper["compensated"])]
    lines = ["## Table 1: MAE of the calibration tests, 2 deg azimuth deviation", "",
             "MAE = mean over tests of |test-mean gyro residual| after calibration (deg/h), as the paper's Table 1. "
             "The paper's \"2 deg deviation in azimuth angle\" has two readings, both run here with the same "
             "industrial-grade INS (ARW 0.05 deg/sqrt(h), bias instability 0.2 deg/h) and the same recordings' seeds:", ""]
    for name, what in t1["readings"].items():
        lines.append(f"- `{name}`: {what}.")
    lines += ["", "Plans: `paper_flat_tilt_0_90` (the paper's table tilts 0-90 deg only: tilt 0/45/90 deg, quarter-turn "
              "tilt sweeps) and `standard_flat` (also tilt 180 and 270 deg, whole turns of both axes). Each variant is "
              f"calibrated from {n_seeds} recordings (seeds {', '.join(str(x) for x in t1['seeds'])}); the MAE "
              "reduction is (original - compensated) / original, mean ± standard deviation over the seeds.", "",
              "### The paper's rows and ours (full K, full G, mean over seeds)", "",
              _row(["", "Gyro X", "Gyro Y", "Gyro Z", "reduction X / Y / Z (%)"]), _row(["---"] * 5),
              _row(["paper, original", *_vec(paper["original"], "{:.3f}"), ""]),
              _row(["paper, compensated", *_vec(paper["compensated"], "{:.3f}"),
                    " / ".join(f"{x:+.1f}" for x in paper_reduction)])]
    for v in t1["variants"]:
        if v["model"] != "full K, full G":
            continue
        orig = np.mean(v["gyro_mae_deg_h"]["original"], axis=0)
        comp = np.mean(v["gyro_mae_deg_h"]["compensated"], axis=0)
        red = v["gyro_mae_reduction_percent"]
        lines += [_row([f"{v['reading']}, {v['plan']}, original", *_vec(orig, "{:.3f}"), ""]),
                  _row([f"{v['reading']}, {v['plan']}, compensated", *_vec(comp, "{:.3f}"),
                        " / ".join(_pm(a, b) for a, b in zip(red["mean"], red["std"]))])]
    lines += ["", "### Every variant", "",
              "The pattern the paper describes, tested on each variant: (1) " + "; (2) ".join(t1["pattern_tests"][:2])
              + "; (3) " + t1["pattern_tests"][2] + ". Coefficient changes are uncompensated minus compensated, the "
              "largest over the seeds, with the largest in units of the compensated estimate's 1-sigma. K changes in "
              "arcsec (1 arcsec = 4.85 ppm), gyro G in deg/h/g.", "",
              _row(["reading", "plan", "model", "gyro MAE reduction X / Y / Z (%)", "accel MAE change (%)",
                    "accel bias (ug)", "accel K (arcsec)", "gyro bias (deg/h)", "gyro K (arcsec)", "gyro G (deg/h/g)",
                    "pattern (1, 2, 3)"]), _row(["---"] * 11)]
    for v in t1["variants"]:
        red = v["gyro_mae_reduction_percent"]
        cc = v["coefficient_change"]
        marks = ", ".join("yes" if ok else "no" for ok in v["paper_pattern"].values())
        lines.append(_row([v["reading"], v["plan"], v["model"],
                           " / ".join(_pm(a, b) for a, b in zip(red["mean"], red["std"])),
                           f"{v['accel_mae_change_percent_max']:.2g}",
                           _change_cell(cc["accelerometer"]["bias"], "{:.2g}"), _change_cell(cc["accelerometer"]["K"], "{:.3g}"),
                           _change_cell(cc["gyroscope"]["bias"], "{:.2g}"), _change_cell(cc["gyroscope"]["K"], "{:.3g}"),
                           _change_cell(cc["gyroscope"]["G"], "{:.2g}"),
                           f"**{marks}**" if v["matches_paper"] else marks]))
    verdict = _verdict(t1)
    matched = verdict["by_reading"]
    lines += ["", "### What is reproduced", ""]
    for reading, found in matched.items():
        names = "; ".join(f"{v['plan']} / {v['model']}" for v in found) or "none"
        lines.append(f"- `{reading}`: {len(found)} of {verdict['total'][reading]} variants show the pattern ({names}).")
    g = t1["gauge"]
    fixture_full = [v for v in t1["variants"] if v["reading"] == "fixture_alpha" and v["model"] == "full K, full G"]
    az_full = [v for v in t1["variants"] if v["reading"] == "table_azimuth" and v["model"] == "full K, full G"]
    az_k = max(v["coefficient_change"]["gyroscope"]["K"]["max_abs_change"] for v in az_full)
    az_acc = max(max(v["coefficient_change"]["accelerometer"][k]["max_abs_change"] for k in ("bias", "K"))
                 for v in az_full)
    az_g = max(v["coefficient_change"]["gyroscope"]["G"]["max_abs_change"] for v in az_full)
    az_b = max(v["coefficient_change"]["gyroscope"]["bias"]["max_abs_change"] for v in az_full)
    per_seed = [x for v in az_full for row in v["gyro_mae_reduction_percent"]["per_seed"] for x in row]
    az_up, az_all = sum(x < 0 for x in per_seed), len(per_seed)
    az_spread = max(x for v in az_full for x in v["gyro_mae_reduction_percent"]["std"])
    diagonal_g = max(abs(x) for v in t1["variants"] if v["reading"] == "fixture_alpha" and v["model"] == "full K, diagonal G"
                     for x in v["gyro_mae_reduction_percent"]["mean"])
    lines += ["",
              "**The fixture reading (`fixture_alpha`) does not give the paper's pattern under any model.** A full K "
              "absorbs the constant body rotation `C_B^X = I - [phi x]` exactly (phi = "
              f"[{', '.join(f'{p:+.4f}' for p in g['phi_deg'])}] deg): K_uncompensated = (I + K) C_B^X - I, "
              "G_uncompensated = G C_B^X, residuals unchanged (the calibration primer's gauge; largest MAE change "
              f"{max(abs(x) for v in fixture_full for x in v['gyro_mae_reduction_percent']['mean']):.1e} %). What "
              f"changes is the coefficients, the accelerometer's as well as the gyro's: on standard_flat, seed {g['seed']}, the skew "
              f"part of the gyro K change is [{', '.join(f'{x:+.0f}' for x in g['k_difference_skew_arcsec'])}] arcsec, the "
              f"scale factors move by [{', '.join(f'{x:+.0f}' for x in g['k_difference_scale_ppm'])}] ppm (cos(2 deg) - 1 "
              f"= {(math.cos(2 * DEG) - 1) / PPM:.0f} ppm), the gauge formula reproduces the uncompensated K to "
              f"{g['k_gauge_error_max']:.1e}, and the accelerometer K moves by the same 2 deg, contradicting \"no effect "
              "on estimation of accelerometer's parameters\". A model that cannot absorb the rotation (lower, "
              "symmetric or scale-factor K) turns it into residuals on the axes it cannot rotate: MAE differences of "
              "tens of times the noise, in the accelerometer too. A diagonal G changes the MAE by at most "
              f"{diagonal_g:.1f} % (mean over seeds), not the paper's 2-11 %.", "",
              "**The table-azimuth reading (`table_azimuth`) fits all three statements.** An error of A is a rotation "
              "about Down: gravity cannot see it, so the accelerometer MAE and coefficients do not change at all "
              f"(largest change {az_acc:.1e}); a body-frame K cannot absorb it, since it moves the earth rate "
              "differently in each position, so the gyro MAE changes by a few percent and not always downwards "
              f"({az_up} of {az_all} seed-axis values go up with compensation; the paper: compensation \"does not "
              "always reduce the MAE, but actualizes it\"); the gyro K does "
              f"not move (largest change {az_k:.1e} arcsec) while the gyro bias (up to {az_b:.2f} deg/h) and the "
              f"acceleration terms G (up to {az_g:.2f} deg/h/g) do (\"mostly changes the acceleration terms\"). The "
              "evidence favours this reading: the paper's Table 1 is most likely a table-azimuth error, not the "
              "fixture deviation alpha of its Eq. (5). Not reproduced: the paper's values themselves; our MAE level "
              f"({min(g['gyro_mae_compensated_deg_h']):.2f}-{max(g['gyro_mae_compensated_deg_h']):.2f} deg/h on "
              "standard_flat) is the paper's order (0.29-0.49 deg/h), set by the gyro noise over one test, and the "
              f"reduction scatters between seeds by up to {az_spread:.0f} percentage points (standard deviation), as "
              "much as its mean.", ""]
    return lines


def _table2_lines(t2: dict) -> list[str]:
    axes = np.array(t2["body_axes_ned"])
    names = ["North", "East", "Down"]

    def where(row):
        k = int(np.argmax(np.abs(row)))
        return f"{'+' if row[k] > 0 else '-'}{names[k]}"

    pointing = ", ".join(f"{'xyz'[i]} {where(axes[i])}" for i in range(3))
    lines = ["## Table 2: alignment with an 18 arcmin azimuth deviation", "",
             f"Flat station at tilt {t2['tilt_deg']:g}, index {t2['index_deg']:.3f} deg: the index at which body "
             f"{t2['east_axis']} points East, computed from the station's measured azimuth and alpha (body axes: "
             f"{pointing}; body {t2['east_axis']} heading "
             f"{t2['body_axes_heading_deg']['xyz'.index(t2['east_axis'])]:.4f} deg). "
             f"{t2['align_s']:g} s static records, calibrated with the compensated Table-1 coefficients. Each "
             "alignment reads the per-axis gyro bias left after calibration: mean calibrated output minus the earth "
             "rate of the table attitude. Compensated: that attitude with the true azimuth; original: the azimuth "
             f"off by {t2['azimuth_error_arcmin']:g} arcmin (deg/h).", "",
             _row(["", "Align. No.", "Gyro X", "Gyro Y", "Gyro Z", "paper X", "paper Y", "paper Z"]), _row(["---"] * 8)]
    for k, a in enumerate(t2["alignments"]):
        lines.append(_row(["Original", a["number"], *_vec(a["original_deg_h"]), *_vec(t2["paper"]["original"][k])]))
        lines.append(_row(["Compensated", a["number"], *_vec(a["compensated_deg_h"]),
                           *_vec(t2["paper"]["compensated"][k])]))
    east = "xyz".index(t2["east_axis"])
    lines += ["", _row(["original - compensated", "", "Gyro X", "Gyro Y", "Gyro Z"]), _row(["---"] * 5)]
    lines += [_row([f"ours, alignment {a['number']}", "", *_vec(a["shift_deg_h"])]) for a in t2["alignments"]]
    lines += [_row(["predicted: C_N^B Omega cos(lat) [1 - cos d, sin d, 0]", "", *_vec(t2["predicted_shift_deg_h"])]),
              _row(["paper (mean of 3)", "", *_vec(t2["paper_shift_mean_deg_h"])]), "",
              f"The azimuth error moves only the gyro references, by Omega cos(lat) sin(18') = "
              f"{t2['east_shift_deg_h']:.4f} deg/h along East (and a 1 - cos term along North, "
              f"{abs(t2['predicted_shift_deg_h'][int(np.argmax(np.abs(axes[:, 0])))]):.1e} deg/h), the same in every "
              "alignment; accelerometer residuals do not change (largest change "
              f"{max(a['accel_change_max_m_s2'] for a in t2['alignments']):.1e} m/s^2). With body "
              f"{t2['east_axis']} East the whole shift is on gyro {t2['east_axis'].upper()} "
              f"({t2['predicted_shift_deg_h'][east]:.4f} deg/h), as the paper's Z-axis shift (0.0639-0.0640 deg/h). "
              "The paper's X and Y shifts (0.0005-0.0011 deg/h) are larger than the 1 - cos term: its X and Y axes "
              "were about 0.5-1 deg from North-South and vertical, or its records differ in more than the azimuth "
              "(the paper gives neither its table position nor its bias model). The bias values themselves (ours: "
              "calibration residual plus the bias-instability state of each run; the paper: -1.6 to -2.3 deg/h, "
              "which the paper does not explain) are not comparable.", "",
              "Self-alignment (fine alignment, no table attitude used) of the same records with the compensated "
              "and the uncompensated Table-1 coefficients: attitude error against the true case attitude "
              "(arcmin; e_D is the heading error). Heading from gyrocompassing with industrial gyros is only good "
              "to degrees (noise and residual east bias / (Omega cos lat)), tilt to arcsec; uncompensated "
              "coefficients resolve the outputs in the nominal frame B, off the case by the 2 deg fixture "
              "rotation, and the aligned attitude is B's.", "",
              _row(["Align. No.", "coefficients", "e_N", "e_E", "e_D (heading)", "heading 1-sigma"]), _row(["---"] * 6)]
    for a in t2["alignments"]:
        for o in a["self_alignment"]:
            lines.append(_row([a["number"], o["coefficients"], *_vec(o["attitude_error_arcmin"], "{:+.2f}"),
                               f"{o['heading_sigma_arcmin']:.1f}"]))
    lines.append("")
    return lines


def _fig9_lines(f9: dict) -> list[str]:
    nav_s = f9["nav_s"]
    rms = f9["rms"]
    k2 = f9["k2_ug_g2"]
    lines = ["## Fig. 9: navigation at rest and under random vibration", "", "![Fig. 9](fig9.png)", "",
             "![velocity](fig9_velocity.png)", "", "![static](fig9_static.png)", "",
             f"Special45 station, truth `{f9['truth']}` (the paper_special45 INS plus an accelerometer K2 of "
             f"[{', '.join(f'{x:+.0f}' for x in k2['true'])}] ug/g^2), coefficients from a calibration on the "
             f"paper_special45 plan (seed {f9['calibration_seed']}) with K2 and G (estimated K2 "
             f"[{', '.join(f'{x:+.1f}' for x in k2['compensated'])}] ± [{', '.join(f'{x:.1f}' for x in k2['sigma'])}] "
             f"ug/g^2). The INS sits at tilt {f9['tilt_deg']:g}, index {f9['index_deg']:g} deg and is "
             f"navigated for {nav_s:g} s at {f9['nav_hz']:g} Hz (increments; height held, so the vertical "
             f"channel is not shown). Random vibration: {f9['spectrum_text']}. Realised as a multisine with one "
             f"tone per 1/T bin (random phases), so truth position, velocity and attitude are analytic. Generated "
             f"RMS per axis against the PSD's integrals: velocity {rms['velocity']['generated'] * 1e3:.2f} mm/s "
             f"(stated {rms['velocity']['stated'] * 1e3:.2f}), displacement {rms['displacement']['generated'] * 1e3:.4f} mm "
             f"(stated {rms['displacement']['stated'] * 1e3:.4f}), angle {rms['angle']['generated'] / ARCSEC:.2f} arcsec "
             f"(stated {rms['angle']['stated'] / ARCSEC:.2f}); mean displacement over the record "
             f"{f9['mean_displacement_max_m']:.1e} m.", "",
             "**Vibration rectifies through K2.** The vibration adds E[f_i^2] = (accel RMS)^2 on every body axis, so "
             f"an accelerometer with K2 reads [{', '.join(f'{x:+.1f}' for x in f9['rectification_ug'])}] ug more "
             "under vibration than at rest: a bias that a calibration without K2 cannot remove (the row "
             f"\"{NO_K2}\") and one with K2 removes up to its K2 error: "
             f"[{', '.join(f'{x:+.1f}' for x in f9['rectification_left_ug'])}] ug left with the estimated K2. The "
             f"whole rectification, uncorrected, moves the position by {f9['rectification_position_m']:.2f} m in "
             f"{nav_s:g} s (through the Schuler loop).", "",
             "**Initialisation (an assumption: the paper does not say), both drawn in Fig. 9.** \"true attitude\" "
             "starts from the true attitude of the INS case, as a reference on the case (vibration table, vehicle "
             "mounting) gives it. A calibration must deliver outputs in the case frame; compensated coefficients "
             "do, uncompensated ones deliver them in the fixture's nominal frame B, rotated from the case by "
             f"`C_B^X` (phi = [{', '.join(f'{p:+.0f}' for p in f9['phi_arcsec'])}] arcsec in body axes, a tilt of "
             f"[{', '.join(f'{p:+.0f}' for p in f9['tilt_ned_arcsec'])}] arcsec about N, E, D here). That tilt "
             "projects gravity into the horizontal channels and the position error follows "
             "g e (1 - cos w_s t) / w_s^2 (dashed line). \"self-aligned\" starts from a fine alignment "
             "of the static record with the same coefficients: the rotation is then absorbed by the alignment "
             "too, and compensation buys nothing (the gauge again).", "",
             _row(["record", "initialisation", "coefficients", f"north at {nav_s:g} s (m)", f"east at {nav_s:g} s (m)",
                   "horizontal (m)", "max horizontal (m)", f"velocity at {nav_s:g} s (m/s)"]), _row(["---"] * 8)]
    finals = {}
    for r in f9["runs"]:
        finals[r["record"], r["initialisation"], r["coefficients"]] = r["final_horizontal_m"]
        lines.append(_row([r["record"], r["initialisation"], r["coefficients"], f"{r['final_north_m']:+.2f}",
                           f"{r['final_east_m']:+.2f}", f"{r['final_horizontal_m']:.2f}",
                           f"{r['max_horizontal_m']:.2f}", f"{r['final_velocity_m_s']:.4f}"]))
    pred = f9["predicted_uncompensated_m"]
    vib = {k[2]: v for k, v in finals.items() if k[:2] == ("vibration", "true attitude")}
    improvement = vib["uncompensated"] / vib["compensated"]
    lines += ["", f"Predicted uncompensated error at {nav_s:g} s from the tilt alone: north {pred[0]:+.2f} m, east "
              f"{pred[1]:+.2f} m. **Improvement under vibration from the true attitude: {vib['uncompensated']:.1f} m -> "
              f"{vib['compensated']:.1f} m horizontal ({improvement:.0f} times smaller)**, growing "
              "with time as the paper's Fig. 9 shows (it prints no numbers). The compensated error is of the order "
              f"of navigation with the true coefficients ({vib['true coefficients']:.1f} m): what is left is "
              f"calibration noise and the bias instability. Without K2 in the calibration: {vib[NO_K2]:.1f} m. At rest "
              f"the uncompensated error is {finals['static', 'true attitude', 'uncompensated']:.1f} m: the fixture "
              "rotation acts through gravity, whether the INS vibrates or not. Self-aligned, compensated and "
              f"uncompensated coincide (difference {f9['self_aligned_difference_m']:.1e} m): what compensation buys in "
              "navigation is an INS whose outputs are in its own case frame, which matters as soon as its attitude "
              "comes from anywhere but its own alignment on the fixture.", "",
              "Self-alignment attitude errors against the true case attitude (arcmin, N, E, D): " +
              "; ".join(f"{k}: [{', '.join(f'{x:+.1f}' for x in v)}]" for k, v in f9["self_alignment_error_arcmin"].items()), ""]
    return lines


#: What `write` puts into its folder: a folder holding anything else is refused (atomic.refuse_foreign_files).
OUTPUT_FILES = ("fig6.png", "fig8.png", "fig9.png", "fig9_static.png", "fig9_velocity.png", "report.md", "results.json")


def write(res: PaperResults, out: str | Path) -> list[Path]:
    """Write report.md, results.json and the figures into `out`, atomically (temporary folder, then rename).
    `out` is new, empty, or the folder of an earlier run (OUTPUT_FILES): anything else in it is refused."""
    out = Path(out)

    def fill(tmp: Path) -> None:
        plot_sweeps(res.fig6["sweeps"], tmp / "fig6.png",
                    "Fig. 6: correction matrix $C_B^X$ of special45 along each deviation")
        plot_fig8(res.fig8, tmp / "fig8.png")
        plot_fig9(res, tmp / "fig9.png", ["vibration", "vibration, self-aligned"],
                  "Fig. 9: position error over random vibration (special45, truth with K2)")
        plot_fig9(res, tmp / "fig9_static.png", ["static"],
                  "Position error at rest, no vibration (special45, initial attitude = true case attitude)")
        plot_velocity(res, tmp / "fig9_velocity.png")
        doc = document(res)
        (tmp / "results.json").write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
        (tmp / "report.md").write_text(report_text(doc) + "\n")

    replace_folder(out, fill, only=OUTPUT_FILES)
    return sorted(out.iterdir())


def run(out: str | Path, quick: bool = False, seed: int = 1, progress: bool | None = None) -> list[Path]:
    check_folder_name(Path(out))  # before the long computation: a refusal comes at once
    refuse_foreign_files(out, OUTPUT_FILES)
    return write(compute(quick, seed, progress), out)


__all__ = ["compute", "write", "run", "document", "PaperResults", "report_text", "table1_variants", "SIZES",
           "SPECTRUM", "TABLE1_MODELS", "TABLE1_PLANS", "READINGS", "SCHEMA_ID", "OUTPUT_FILES"]
