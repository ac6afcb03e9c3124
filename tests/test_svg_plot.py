"""The SVG residual plots: every marker and error bar sits where the chart's own tick labels say its
value is (read back from the SVG as a user reads the axes), the output is byte-identical across runs
and hash seeds, valid XML without scripts, and degenerate data (all zero, one test) still draws."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from fixturegen.calibration.svg_plot import Series, error_bar_chart, nice_ticks

SVG = "{http://www.w3.org/2000/svg}"


def parse(text: str) -> ET.Element:
    root = ET.fromstring(text.encode("utf-8"))
    assert root.tag == SVG + "svg"
    return root


def group(root: ET.Element, name: str) -> ET.Element:
    found = [g for g in root.iter(SVG + "g") if g.get("class") == name]
    assert len(found) == 1, name
    return found[0]


def axis_map(root: ET.Element, name: str, coordinate: str) -> tuple[float, float]:
    """(value at pixel 0, value per pixel) of an axis, fitted to its tick labels' positions; every
    label must lie on that line (a straight, labelled axis)."""
    texts = list(group(root, name).iter(SVG + "text"))
    pixels = np.array([float(t.get(coordinate)) for t in texts])
    values = np.array([float(t.text) for t in texts])
    slope, intercept = np.polyfit(pixels, values, 1)
    np.testing.assert_allclose(intercept + slope * pixels, values, atol=0.006 * abs(slope))  # 0.005 px rounding
    return intercept, slope


def markers(root: ET.Element) -> list[list[dict]]:
    """Per series, per point: marker centre and error-bar ends (pixels)."""
    out = []
    for series in (g for g in root.iter(SVG + "g") if g.get("class") == "series"):
        points = []
        for point in series.findall(SVG + "g"):
            circle, bar = point.find(SVG + "circle"), point.find(SVG + "line")
            points.append({"x": float(circle.get("cx")), "y": float(circle.get("cy")),
                           "bar": (float(bar.get("y1")), float(bar.get("y2"))), "bar_x": float(bar.get("x1"))})
        out.append(points)
    return out


def chart(values, sigmas, categories=None, shaded=(), offsets=(-0.2, 0.0, 0.2)):
    values, sigmas = np.asarray(values, float), np.asarray(sigmas, float)
    categories = list(range(1, len(values) + 1)) if categories is None else categories
    series = [Series(f"accelerometer {a}", values[:, k].tolist(), sigmas[:, k].tolist(), offsets[k])
              for k, a in enumerate("xyz"[: values.shape[1]])]
    return error_bar_chart(categories, series, title="accelerometer: per-test mean residual",
                           x_label="test id", y_label="mean residual (micro-g)", shaded=shaded, unit="micro-g")


@pytest.fixture
def residuals():
    """24 tests, three axes: test means of tens of micro-g with sigmas of a few (as the shipped plans)."""
    rng = np.random.default_rng(15)
    return rng.normal(0, 20, (24, 3)), rng.uniform(1, 8, (24, 3))


def test_markers_sit_where_the_tick_labels_say(residuals):
    values, sigmas = residuals
    root = parse(chart(values, sigmas))
    y0, per_y_pixel = axis_map(root, "y-ticks", "y")
    x0, per_x_pixel = axis_map(root, "x-ticks", "x")
    assert per_y_pixel < 0 < per_x_pixel  # up is larger, as on paper
    drawn = markers(root)
    assert [len(s) for s in drawn] == [24, 24, 24]
    # Coordinates have two decimals: 0.005 px of rounding, a fraction of a micro-g here.
    tolerance = 0.006 * abs(per_y_pixel)
    for k, (offset, series) in enumerate(zip((-0.2, 0.0, 0.2), drawn)):
        read = np.array([y0 + per_y_pixel * p["y"] for p in series])
        np.testing.assert_allclose(read, values[:, k], atol=tolerance)
        np.testing.assert_allclose([x0 + per_x_pixel * p["x"] for p in series], np.arange(1, 25) + offset,
                                   atol=0.006 * per_x_pixel)
    # The lowest marker on the page is the largest residual, the highest the most negative.
    everything = [(p["y"], test, k) for k, series in enumerate(drawn) for test, p in enumerate(series)]
    _, test, k = min(everything)
    assert values[test, k] == values.max()
    _, test, k = max(everything)
    assert values[test, k] == values.min()


def test_error_bars_span_one_sigma_either_side(residuals):
    values, sigmas = residuals
    root = parse(chart(values, sigmas))
    y0, per_y_pixel = axis_map(root, "y-ticks", "y")
    tolerance = 0.012 * abs(per_y_pixel)
    for k, series in enumerate(markers(root)):
        for test, p in enumerate(series):
            top, bottom = sorted(y0 + per_y_pixel * np.array(p["bar"]))
            assert top == pytest.approx(values[test, k] - sigmas[test, k], abs=tolerance)
            assert bottom == pytest.approx(values[test, k] + sigmas[test, k], abs=tolerance)
            assert p["bar_x"] == p["x"]
    # Doubling every sigma doubles every bar's length in pixels (the value axis may be rescaled).
    doubled = parse(chart(values, 2 * sigmas))
    _, per_pixel_doubled = axis_map(doubled, "y-ticks", "y")
    lengths = [abs(b - a) * abs(per_y_pixel) for s in markers(root) for a, b in [p["bar"] for p in s]]
    lengths_doubled = [abs(b - a) * abs(per_pixel_doubled) for s in markers(doubled) for a, b in [p["bar"] for p in s]]
    np.testing.assert_allclose(lengths_doubled, 2 * np.array(lengths), atol=2 * tolerance)


def test_ticks_are_round_numbers_that_cover_the_data(residuals):
    values, sigmas = residuals
    root = parse(chart(values, sigmas))
    labels = [float(t.text) for t in group(root, "y-ticks").iter(SVG + "text")]
    steps = np.diff(labels)
    np.testing.assert_allclose(steps, steps[0])
    mantissa = steps[0] / 10 ** np.floor(np.log10(steps[0]))
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9
    assert 4 <= len(labels) - 1 <= 12
    assert labels[0] <= (values - sigmas).min() and labels[-1] >= (values + sigmas).max()
    # Every test id is labelled when 24 of them fit the width.
    assert [t.text for t in group(root, "x-ticks").iter(SVG + "text")] == [str(i) for i in range(1, 25)]


@pytest.mark.parametrize("low, high, step, ticks", [
    (0.0, 10.0, 2.0, [0, 2, 4, 6, 8, 10]),
    (-0.013, 0.021, 0.01, [-0.02, -0.01, 0.0, 0.01, 0.02, 0.03]),
    (-43.0, 35.0, 20.0, [-60, -40, -20, 0, 20, 40]),
    (0.0, 1e-7, 2e-8, [0, 2e-8, 4e-8, 6e-8, 8e-8, 1e-7]),
])
def test_nice_ticks_known_ranges(low, high, step, ticks):
    got_step, got, _ = nice_ticks(low, high)
    assert got_step == pytest.approx(step)
    np.testing.assert_allclose(got, ticks, atol=1e-12 * step)


def test_nice_ticks_property_at_many_random_ranges():
    rng = np.random.default_rng(7)
    for _ in range(2000):
        scale = 10.0 ** rng.uniform(-9, 9)
        low, high = sorted(rng.normal(0, scale, 2))
        step, ticks, decimals = nice_ticks(low, high)
        assert ticks[0] <= low and ticks[-1] >= high
        assert ticks[1] > low - 1e-9 * step and ticks[-2] < high + 1e-9 * step  # one tick beyond, no more
        assert 3 <= len(ticks) - 1 <= 14
        labels = [f"{t:.{decimals}f}" for t in ticks]
        assert len(set(labels)) == len(labels)  # enough decimals to tell ticks apart


def test_rate_tests_are_shaded_as_one_band_per_run(residuals):
    values, sigmas = residuals
    root = parse(chart(values, sigmas, shaded=[13, 14, 15, 16, 20]))
    x0, per_x_pixel = axis_map(root, "x-ticks", "x")
    bands = [(x0 + per_x_pixel * float(r.get("x")), per_x_pixel * float(r.get("width")))
             for r in group(root, "shaded").iter(SVG + "rect")]
    np.testing.assert_allclose(bands, [(12.5, 4.0), (19.5, 1.0)], atol=0.01)


def test_zero_line_at_zero(residuals):
    values, sigmas = residuals
    root = parse(chart(values, sigmas))
    y0, per_y_pixel = axis_map(root, "y-ticks", "y")
    zero = next(line for line in root.iter(SVG + "line") if line.get("class") == "zero")
    assert y0 + per_y_pixel * float(zero.get("y1")) == pytest.approx(0.0, abs=0.006 * abs(per_y_pixel))


@pytest.mark.parametrize("values, sigmas, categories", [
    (np.zeros((20, 3)), np.zeros((20, 3)), None),  # all-zero residuals: a degenerate value range
    ([[3.0, -2.0, 0.5]], [[1.0, 1.0, 1.0]], [7]),  # a single test: one category wide
    ([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [1]),
    ([[1e-9, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [1]),
])
def test_degenerate_data_draws_a_readable_chart(values, sigmas, categories):
    text = chart(values, sigmas, categories)
    root = parse(text)
    y0, per_y_pixel = axis_map(root, "y-ticks", "y")
    assert np.isfinite(per_y_pixel) and per_y_pixel < 0
    read = [y0 + per_y_pixel * p["y"] for s in markers(root) for p in s]
    np.testing.assert_allclose(read, np.ravel(values), atol=0.006 * abs(per_y_pixel))
    assert "nan" not in text.lower() and "inf" not in text.lower()


def test_plain_svg_without_scripts_or_links(residuals):
    values, sigmas = residuals
    text = chart(values, sigmas)
    root = parse(text)
    assert root.get("viewBox") == "0 0 900 400" and text.startswith('<?xml version="1.0" encoding="UTF-8"?>')
    tags = {element.tag.removeprefix(SVG) for element in root.iter()}
    assert tags <= {"svg", "title", "rect", "g", "line", "path", "circle", "text"}
    attributes = {name for element in root.iter() for name in element.attrib}
    assert not [a for a in attributes if a.startswith("on") or "href" in a]


def test_labels_are_escaped():
    text = error_bar_chart([1, 2], [Series("a <b> & c", [1.0, 2.0], [0.1, 0.1])], title="x < y & z",
                           x_label="<", y_label="&")
    root = parse(text)
    assert [t.text for t in root.iter(SVG + "text") if t.get("class") == "title"] == ["x < y & z"]


def test_mismatched_series_are_refused():
    with pytest.raises(ValueError, match=r"series 'x': 2 values and 2 sigmas for 3 categories"):
        error_bar_chart([1, 2, 3], [Series("x", [1.0, 2.0], [0.1, 0.1])], title="", x_label="", y_label="")
    with pytest.raises(ValueError, match="at least one category"):
        error_bar_chart([], [], title="", x_label="", y_label="")


RENDER = """
import sys
import numpy as np
from fixturegen.calibration.svg_plot import Series, error_bar_chart
rng = np.random.default_rng(15)
values, sigmas = rng.normal(0, 20, (24, 3)), rng.uniform(1, 8, (24, 3))
series = [Series(f"s{k}", values[:, k].tolist(), sigmas[:, k].tolist(), (k - 1) * 0.2) for k in range(3)]
sys.stdout.buffer.write(error_bar_chart(list(range(1, 25)), series, "t", "x", "y", shaded=[3, 9, 4]).encode())
"""


def test_byte_identical_across_runs_and_hash_seeds():
    rendered = []
    for seed in ("0", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        rendered.append(subprocess.run([sys.executable, "-c", RENDER], env=env, capture_output=True, check=True).stdout)
    assert rendered[0] == rendered[1]
    rng = np.random.default_rng(15)
    values, sigmas = rng.normal(0, 20, (24, 3)), rng.uniform(1, 8, (24, 3))
    series = [Series(f"s{k}", values[:, k].tolist(), sigmas[:, k].tolist(), (k - 1) * 0.2) for k in range(3)]
    assert error_bar_chart(list(range(1, 25)), series, "t", "x", "y", shaded=[3, 9, 4]).encode() == rendered[0]
    # No uuid, date or random id in it.
    assert not re.search(rb"[0-9a-f]{8}-[0-9a-f]{4}-|id=", rendered[0])


# --- the residual plots of a calibration -----------------------------------------------------------

MICRO_G = 9.80665e-6  # m/s^2: 1e-6 standard gravity
DEG_PER_HOUR = np.pi / 180 / 3600  # rad/s


@pytest.fixture(scope="module")
def calibration_result():
    from fixturegen.calibration.estimator import CalibrationModel, calibrate

    from .synthetic import INDUSTRIAL_NOISE, plan_for, simulate_segments, station_functions, typical_truth

    segments = simulate_segments(station_functions("flat"), plan_for("flat", dwell=20.0, rate_deg_s=20.0, turns=1),
                                 typical_truth(), INDUSTRIAL_NOISE, 50.0, np.random.default_rng(6))
    return calibrate(segments, CalibrationModel())


def test_residual_plots_show_each_tests_mean_in_engineering_units(calibration_result, tmp_path):
    from fixturegen.calibration.report import plot_residuals

    result = calibration_result
    paths = plot_residuals(result, tmp_path)
    assert [p.name for p in paths] == ["residuals_accelerometer.svg", "residuals_gyroscope.svg"]
    tests = [r.test_id for r in result.residuals]
    rate = [r.test_id for r in result.residuals if r.type == "rate"]
    assert rate and len(rate) < len(tests)
    for path, (triad, unit) in zip(paths, [("accelerometer", MICRO_G), ("gyroscope", DEG_PER_HOUR)]):
        root = parse(path.read_text(encoding="utf-8"))
        y0, per_y_pixel = axis_map(root, "y-ticks", "y")
        x0, per_x_pixel = axis_map(root, "x-ticks", "x")
        for k, series in enumerate(markers(root)):
            want = np.array([r.mean[triad][k] for r in result.residuals]) / unit
            sigma = np.array([r.mean_sigma[triad][k] for r in result.residuals]) / unit
            np.testing.assert_allclose([y0 + per_y_pixel * p["y"] for p in series], want, atol=0.006 * abs(per_y_pixel))
            lengths = [abs(p["bar"][1] - p["bar"][0]) * abs(per_y_pixel) for p in series]
            np.testing.assert_allclose(lengths, 2 * sigma, atol=0.012 * abs(per_y_pixel))
            np.testing.assert_allclose([x0 + per_x_pixel * p["x"] for p in series], np.array(tests) + (k - 1) * 0.2,
                                       atol=0.006 * per_x_pixel)
        shaded = [(x0 + per_x_pixel * float(r.get("x")), per_x_pixel * float(r.get("width")))
                  for r in group(root, "shaded").iter(SVG + "rect")]
        assert sum(width for _, width in shaded) == pytest.approx(len(rate), abs=0.01)
        assert all(any(start - 0.01 <= t - 0.5 and t + 0.5 <= start + width + 0.01 for start, width in shaded)
                   for t in rate)
        titles = [t.text for t in root.iter(SVG + "text") if t.get("class") in ("title", "y-label")]
        assert titles == [f"mean residual, measured - model ({'micro-g' if triad == 'accelerometer' else 'deg/h'})",
                          f"{triad}: per-test mean residual with white-noise 1-sigma"]


def test_residual_plots_as_png_or_none(calibration_result, tmp_path):
    from fixturegen.calibration.report import plot_residuals, write_report

    paths = plot_residuals(calibration_result, tmp_path, kind="png")
    assert [p.name for p in paths] == ["residuals_accelerometer.png", "residuals_gyroscope.png"]
    assert all(p.read_bytes().startswith(b"\x89PNG\r\n\x1a\n") for p in paths)
    assert plot_residuals(calibration_result, tmp_path / "none", kind="none") == []
    hashes = {"station": "a" * 64, "plan": "b" * 64, "recording": "c" * 64}
    text = write_report(tmp_path / "none", calibration_result, hashes, compensation=True, plots="none").read_text()
    assert "![" not in text and sorted(p.name for p in (tmp_path / "none").iterdir()) == ["report.md"]
    with pytest.raises(ValueError, match=r"plots: 'jpeg' is not one of svg, png, none"):
        plot_residuals(calibration_result, tmp_path, kind="jpeg")


@pytest.fixture(scope="module")
def flat_recording(tmp_path_factory):
    from fixturegen.model.plan import load_plan
    from fixturegen.calibration.simulate import load_truth, run

    from .test_limits import STANDARD_FLAT, TRUTHS

    out = tmp_path_factory.mktemp("sim")
    run(load_plan(STANDARD_FLAT), load_truth(TRUTHS / "industrial.yaml"), 0, out)
    return STANDARD_FLAT, out / "recording.npz"


def test_cli_plots_option(run_cli, flat_recording, tmp_path, capsys):
    plan, recording = flat_recording
    out = tmp_path / "out"
    expected = {"svg": ["residuals_accelerometer.svg", "residuals_gyroscope.svg"],
                "png": ["residuals_accelerometer.png", "residuals_gyroscope.png"], "none": []}
    for option in ("png", "none", None):  # each run replaces the previous run's folder as a whole
        status, _, err = run_cli("calibrate", plan, recording, "--out", out, *(["--plots", option] if option else []))
        assert status == 0, err
        plots = expected[option or "svg"]
        assert sorted(p.name for p in out.iterdir()) == sorted(["calibration.json", "report.md"] + plots)
        report = (out / "report.md").read_text()
        assert [line for line in report.splitlines() if line.startswith("![")] == [
            f"![{Path(name).stem}]({name})" for name in plots]
    with pytest.raises(SystemExit) as exit_status:  # argparse's own refusal, before anything runs
        run_cli("calibrate", plan, recording, "--out", tmp_path / "bad", "--plots", "jpg")
    assert exit_status.value.code == 2
    assert "--plots: invalid choice: 'jpg' (choose from 'svg', 'png', 'none')" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_cli_choices_are_the_reports():
    from fixturegen.calibration.report import PLOT_KINDS
    from fixturegen.cli.main import _parser

    calibrate = _parser()._subparsers._group_actions[0].choices["calibrate"]
    action = next(a for a in calibrate._actions if a.dest == "plots")
    assert tuple(action.choices) == PLOT_KINDS and action.default == "svg"


def test_calibrate_with_svg_plots_does_not_import_matplotlib(flat_recording, tmp_path):
    from .test_startup import modules_loaded_by

    plan, recording = flat_recording
    loaded = modules_loaded_by("calibrate", str(plan), str(recording), "--out", str(tmp_path / "svg"))
    assert (tmp_path / "svg" / "residuals_gyroscope.svg").is_file() and "matplotlib" not in loaded
    loaded = modules_loaded_by("calibrate", str(plan), str(recording), "--out", str(tmp_path / "png"), "--plots", "png")
    assert (tmp_path / "png" / "residuals_gyroscope.png").is_file() and "matplotlib" in loaded


def test_many_tests_get_thinned_round_labels():
    values = np.linspace(-5, 5, 150)[:, None] * np.ones(3)
    root = parse(chart(values, np.ones((150, 3))))
    labels = [(float(t.get("x")), int(t.text)) for t in group(root, "x-ticks").iter(SVG + "text")]
    ids = [i for _, i in labels]
    step = ids[1] - ids[0]
    assert step in (2, 5, 10, 20) and all(i % step == 0 for i in ids) and ids == list(range(step, 151, step))
    gaps = np.diff([x for x, _ in labels])
    assert gaps.min() >= 3 * 7  # three digits of an 11 px font fit between neighbours
    assert len(list(group(root, "x-ticks").iter(SVG + "line"))) == 150  # a tick mark at every test


def test_python_api_takes_the_plots_choice(flat_recording, tmp_path):
    import fixturegen as fg

    plan, recording = flat_recording
    run = fg.calibrate(plan, recording)
    with pytest.raises(ValueError, match=r"plots: 'bmp' is not one of svg, png, none"):
        fg.write_calibration(run, tmp_path / "bad", plots="bmp")
    assert not (tmp_path / "bad").exists()
    fg.write_calibration(run, tmp_path / "none", plots="none")
    assert sorted(p.name for p in (tmp_path / "none").iterdir()) == ["calibration.json", "report.md"]
    fg.write_calibration(run, tmp_path / "svg")
    assert "![residuals_accelerometer](residuals_accelerometer.svg)" in (tmp_path / "svg" / "report.md").read_text()
