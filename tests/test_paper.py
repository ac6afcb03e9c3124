"""`fixturegen paper --quick` builds, its numbers hold against independent checks, and writes are atomic."""

import copy
import io
import json
import math

import jsonschema
import numpy as np
import pytest

import wgs84

from fixturegen import resources
from fixturegen.paper import run as paper
from fixturegen.calibration.imu_model import DEG_PER_HOUR
from fixturegen.units import ARCMIN

SCHEMA = json.loads((resources.schema_dir() / "paper_results.json").read_text())  # as shipped


@pytest.fixture(scope="module")
def results():
    return paper.compute(quick=True, seed=1)


@pytest.fixture(scope="module")
def written(results, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "report"
    paper.write(results, out)
    return out


@pytest.mark.slow
def test_cli_quick_report_builds(run_cli, tmp_path):
    status, out, _ = run_cli("paper", "--out", tmp_path / "r", "--quick", "--seed", "2")
    assert status == 0
    names = sorted(p.name for p in (tmp_path / "r").iterdir())
    assert names == ["fig6.png", "fig8.png", "fig9.png", "fig9_static.png", "fig9_velocity.png", "report.md",
                     "results.json"]
    text = (tmp_path / "r" / "report.md").read_text()
    assert "`fixturegen paper --out DIR --quick --seed 2`" in text
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no temporary folder left behind


@pytest.mark.slow
def test_report_has_every_section_seed_and_figure(written, results):
    text = (written / "report.md").read_text()
    for heading in ("Fig. 6", "Fig. 8", "Table 1", "Table 2", "Fig. 9", "Simulations and seeds"):
        assert f"## {heading}" in text
    for image in ("fig6.png", "fig8.png", "fig9.png"):
        assert f"({image})" in text
        assert (written / image).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for what, seeds, _ in results.seeds:
        assert f"| {what} | {', '.join(str(s) for s in seeds)} |" in text
    assert "0.01 g^2/Hz flat 20-200 Hz" in text


def test_fig8_numbers(results):
    v = results.fig8
    for test in (6, 12):
        assert abs(v.compensated[v.test_ids.index(test), 0]) < 1e-12


@pytest.fixture(scope="module")
def doc(results):
    """The results document as a reader of results.json gets it."""
    return json.loads(json.dumps(paper.document(results)))


def test_results_json_follows_its_schema_and_the_schema_bites(doc):
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    jsonschema.validate(doc, SCHEMA)
    broken = copy.deepcopy(doc)
    del broken["table1"]["variants"][0]["gyro_mae_deg_h"]
    with pytest.raises(jsonschema.ValidationError, match="gyro_mae_deg_h"):
        jsonschema.validate(broken, SCHEMA)
    broken = copy.deepcopy(doc)
    broken["table2"]["predicted_shift_deg_h"] = [0.064]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, SCHEMA)


@pytest.mark.slow
def test_written_results_json_is_the_document(results, doc, written):
    assert json.loads((written / "results.json").read_text()) == doc
    assert (written / "results.json").read_text() == json.dumps(paper.document(results), indent=1,
                                                                ensure_ascii=False) + "\n"  # same bytes again


@pytest.mark.slow
def test_report_is_rendered_from_the_document(doc, written):
    assert paper.report_text(doc) + "\n" == (written / "report.md").read_text()
    edited = copy.deepcopy(doc)
    edited["table2"]["alignments"][1]["original_deg_h"][2] = -9.8765
    edited["table1"]["variants"][-1]["gyro_mae_reduction_percent"]["mean"][0] = 77.7
    edited["fig9"]["runs"][0]["final_horizontal_m"] = 4321.0
    text = paper.report_text(edited)
    assert "| Original | 2 |" in text and "-9.8765" in text
    assert "+77.7 ±" in text and "| 4321.00 |" in text


def test_table1_has_every_reading_plan_and_model(doc):
    t1 = doc["table1"]
    keys = [(v["reading"], v["plan"], v["model"]) for v in t1["variants"]]
    assert sorted(keys) == sorted((r, p, m) for r in ("fixture_alpha", "table_azimuth")
                                  for p in ("paper_flat_tilt_0_90", "standard_flat")
                                  for m in ("full K, full G", "lower K, full G", "symmetric K, full G",
                                            "full K, diagonal G", "scale factors only, full G"))
    assert {v["model"]: v["calibration_model"] for v in t1["variants"]}["scale factors only, full G"] == {
        "accelerometer_K": "scale", "accelerometer_K2": False, "gyroscope_K": "scale", "gyroscope_G": "full"}
    for v in t1["variants"]:
        assert len(v["seeds"]) == len(v["gyro_mae_deg_h"]["original"]) == len(t1["seeds"]) >= 3


def test_table1_fixture_reading_full_k_is_the_gauge(results, doc):
    t1 = results.table1
    assert t1["mae_uncompensated"] == pytest.approx(t1["mae_compensated"], rel=1e-9)
    assert np.max(np.abs(t1["k_gauge_error"])) < 1e-10
    # The skew part of the K change is -phi, phi the 2 deg rotation: checked through vee independently.
    kd = t1["k_difference"]
    skew = 0.5 * np.array([kd[2, 1] - kd[1, 2], kd[0, 2] - kd[2, 0], kd[1, 0] - kd[0, 1]])
    assert skew == pytest.approx(-t1["phi"], abs=2e-5)  # up to K (C - I) ~ 300 ppm x 0.035
    for v in doc["table1"]["variants"]:
        if v["reading"] == "fixture_alpha" and v["model"] == "full K, full G":
            assert np.max(np.abs(v["gyro_mae_reduction_percent"]["per_seed"])) < 1e-6
            # the accelerometer K absorbs the same 2 deg rotation: 7200 arcsec
            assert v["coefficient_change"]["accelerometer"]["K"]["max_abs_change"] == pytest.approx(7200, rel=2e-3)


def test_table1_table_azimuth_leaves_the_accelerometer_alone(doc):
    """A rotation about Down: gravity, hence every accelerometer reference, is unchanged."""
    for v in doc["table1"]["variants"]:
        if v["reading"] == "table_azimuth":
            assert v["accel_mae_ug"]["original"] == v["accel_mae_ug"]["compensated"]
            for group in v["coefficient_change"]["accelerometer"].values():
                assert group["max_abs_change"] == 0.0


def test_table1_verdict_favours_the_table_azimuth(doc):
    matches = {(v["reading"], v["model"]) for v in doc["table1"]["variants"] if v["matches_paper"]}
    assert not any(reading == "fixture_alpha" for reading, _ in matches)
    assert ("table_azimuth", "full K, full G") in matches
    text = paper.report_text(doc)
    assert "The evidence favours the table_azimuth reading." in text


def test_table2_body_z_points_east_and_carries_the_whole_shift(results, doc):
    t2 = results.table2
    body_z = t2["c_true"][2]
    assert body_z == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)  # N, E, D: East
    # flat station: azimuth 12.5 deg + alpha 2 deg = 14.5 deg at index 0, so index 90 - 14.5 deg
    assert doc["table2"]["index_deg"] == pytest.approx(75.5, abs=1e-6)
    d = 18 * ARCMIN
    east = 7.292115e-5 * math.cos(math.radians(35.7)) * math.sin(d) / DEG_PER_HOUR
    assert east == pytest.approx(0.0640, abs=5e-5)  # the paper's Z shift 0.0639-0.0640
    for a in t2["alignments"]:
        shift = (a.uncompensated.gyro_residual - a.compensated.gyro_residual) / DEG_PER_HOUR
        assert shift[2] == pytest.approx(east, rel=1e-9)
        assert np.max(np.abs(shift[:2])) < 2e-4  # only the 1 - cos(18') term along North
    assert "uncalibrated turn-on" not in paper.report_text(doc)


def test_table2_shift_is_omega_cos_lat_sin_18_arcmin(results):
    t2 = results.table2
    d = 18 * ARCMIN
    horizontal = wgs84.OMEGA_IE * math.cos(t2["lat"])
    expected = t2["c_true"] @ np.array([horizontal * (1 - math.cos(d)), horizontal * math.sin(d), 0.0])
    for a in t2["alignments"]:
        assert a.uncompensated.gyro_residual - a.compensated.gyro_residual == pytest.approx(expected, abs=1e-15)


def test_fig9_improvement_and_prediction(results, doc):
    f9 = results.fig9
    vib = f9["runs"]["vibration"].errors
    unc, comp = vib["uncompensated"].horizontal[-1], vib["compensated"].horizontal[-1]
    assert unc == pytest.approx(np.hypot(*f9["prediction"][-1]), rel=0.05)
    assert comp < 0.1 * unc
    # Self-aligned, the rotation is absorbed again (up to the K2 terms, which do not rotate with it).
    aligned = f9["runs"]["vibration, self-aligned"].errors
    assert np.max(np.abs(aligned["compensated"].position - aligned["uncompensated"].position)) < 1e-3 * unc
    starts = {(r["record"], r["initialisation"]) for r in doc["fig9"]["runs"]}
    assert starts == {("static", "true attitude"), ("vibration", "true attitude"), ("vibration", "self-aligned")}


def test_fig9_truth_rectifies_through_k2(results, doc):
    """K2_i E[f_i^2], E[f_i^2] = 0.01 g^2/Hz x 180 Hz on every axis, K2 = [25, -18, 12] ug/g^2."""
    f9 = doc["fig9"]
    assert f9["k2_ug_g2"]["true"] == pytest.approx([25.0, -18.0, 12.0])
    assert f9["rectification_ug"] == pytest.approx([25.0 * 1.8, -18.0 * 1.8, 12.0 * 1.8], rel=1e-3)
    assert f9["calibration_model"]["accelerometer_K2"] is True
    # Its position error over the run, small-angle Schuler: |a_horizontal| t^2 / 2 (w_s t = 0.07 here).
    a_ned = results.fig9["records"]["static"].c_n_rest.T @ (np.array(f9["rectification_ug"]) * 9.80665e-6)
    t = f9["nav_s"]
    assert f9["rectification_position_m"] == pytest.approx(np.hypot(a_ned[0], a_ned[1]) * t**2 / 2, rel=2e-3)
    assert paper.NO_K2 in {r["coefficients"] for r in f9["runs"]}


def test_progress_bar_names_the_step(capsys):
    steps = paper._Steps(2, True)
    steps("Table 1 fixture_alpha")
    steps.close()
    assert "Table 1 fixture_alpha" in capsys.readouterr().err


def test_failed_write_leaves_nothing(results, tmp_path, monkeypatch):
    out = tmp_path / "report"

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(paper, "plot_fig8", broken)
    with pytest.raises(RuntimeError):
        paper.write(results, out)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_rewrite_replaces_an_earlier_report(results, tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "report.md").write_text("old")
    (out / "fig8.png").write_text("old")
    paper.write(results, out)
    assert (out / "report.md").read_text().startswith("#") and (out / "fig8.png").read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


def test_a_folder_with_the_users_own_files_is_refused_before_the_run(run_cli, tmp_path, monkeypatch):
    # The whole folder is swapped for the new one: a user's files in it would go with it.
    out = tmp_path / "results"
    (out / "sub").mkdir(parents=True)
    (out / "thesis.tex").write_text("mine")
    monkeypatch.setattr(paper, "compute", lambda *args, **kwargs: pytest.fail("computed before refusing"))
    status, _, err = run_cli("paper", "--quick", "--out", out)
    assert status == 2
    assert err.strip() == (f"fixturegen: --out: {out} holds files this command did not write: sub, thesis.tex; give a "
                           "new or empty folder for --out, or the folder of an earlier run (it is replaced as a whole)")
    assert sorted(p.name for p in out.iterdir()) == ["sub", "thesis.tex"] and (out / "thesis.tex").read_text() == "mine"


#: Each figure's size in pixels: its inches (run.py, metrics_report.py) at 120 dpi, as report.md shows them.
FIGURE_PIXELS = {"fig6.png": (13 * 120, 4 * 120), "fig8.png": (9 * 120, round(6.5 * 120)),
                 "fig9.png": (14 * 120, round(2 * 4.3 * 120)), "fig9_static.png": (14 * 120, round(4.3 * 120)),
                 "fig9_velocity.png": (11 * 120, 4 * 120)}


def paper_figures(results):
    """name -> a call that builds that figure of `results` as `paper.write` does (its style included)."""
    from fixturegen.derivation.metrics_report import sweeps_figure

    return {"fig6": lambda: sweeps_figure(results.fig6["sweeps"], "Fig. 6: correction matrix $C_B^X$ of special45"),
            "fig8": lambda: paper.fig8_figure(results.fig8),
            "fig9": lambda: paper.fig9_figure(results, ["vibration", "vibration, self-aligned"], "Fig. 9: position"),
            "fig9_static": lambda: paper.fig9_figure(results, ["static"], "Position error at rest, no vibration "
                                                                          "(special45, initial attitude = true case)"),
            "fig9_velocity": lambda: paper.velocity_figure(results)}


def test_figures_fit_their_margins_nothing_cut_off_or_overlapping(results):
    """Measured by matplotlib's tight boxes (tick labels, legends and annotations included): every axes and the
    figure title inside the figure and clear of each other; so the fixed margins need no second layout."""
    import matplotlib

    from fixturegen.figures import layout_problems

    for name, build in paper_figures(results).items():
        with matplotlib.rc_context(paper.STYLE if name != "fig6" else {}):
            figure = build()
            figure.savefig(io.BytesIO(), format="png")
            renderer = figure.canvas.get_renderer()
            edge = figure.bbox
            boxes = [axes.get_tightbbox(renderer) for axes in figure.axes]
            boxes += [text.get_window_extent(renderer) for text in figure.texts]
        assert len(boxes) == len(figure.axes) + 1, name  # the figure title
        for box in boxes:
            assert edge.x0 <= box.x0 and box.x1 <= edge.x1 and edge.y0 <= box.y0 and box.y1 <= edge.y1, name
        for k, box in enumerate(boxes):
            for other in boxes[k + 1:]:
                assert min(box.x1, other.x1) <= max(box.x0, other.x0) or min(box.y1, other.y1) <= max(box.y0, other.y0), \
                    name
        assert layout_problems(figure) == [], name


@pytest.mark.slow
def test_written_figures_keep_their_size_and_reach_no_edge(written):
    from PIL import Image

    from .test_figures import white_border

    for name, size in FIGURE_PIXELS.items():
        png = (written / name).read_bytes()
        assert Image.open(written / name).size == size, name
        assert white_border(png), name


def test_log_axis_labels_are_powers_of_ten_in_superscript():
    assert [paper._decade_label(v) for v in (1e-5, 1e-1, 1.0, 10.0, 1e3)] == ["10⁻⁵", "10⁻¹", "10⁰", "10¹", "10³"]
    assert [paper._decade_label(v) for v in (2.5, 0.03)] == ["2.5", "0.03"]  # not a decade: as written
