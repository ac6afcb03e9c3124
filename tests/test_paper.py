"""`fixturegen paper --quick` builds, its numbers hold against independent checks, and writes are atomic."""

import math
import re

import numpy as np
import pytest

import wgs84

from fixturegen.paper import run as paper
from fixturegen.calibration.imu_model import DEG_PER_HOUR
from fixturegen.units import ARCMIN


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
    assert names == ["fig6.png", "fig8.png", "fig9.png", "fig9_static.png", "fig9_velocity.png", "report.md"]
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
    for _, seed, _ in results.seeds:
        assert re.search(rf"\| {seed} \|", text)
    assert "0.01 g^2/Hz flat 20-200 Hz" in text


def test_fig8_numbers(results):
    v = results.fig8
    for test in (6, 12):
        assert abs(v.compensated[v.test_ids.index(test), 0]) < 1e-12


def test_table1_numbers_identical_by_the_gauge(results):
    t1 = results.table1
    assert t1["mae_uncompensated"] == pytest.approx(t1["mae_compensated"], rel=1e-9)
    assert np.max(np.abs(t1["k_gauge_error"])) < 1e-10
    # The skew part of the K change is -phi, phi the 2 deg rotation: checked through vee independently.
    kd = t1["k_difference"]
    skew = 0.5 * np.array([kd[2, 1] - kd[1, 2], kd[0, 2] - kd[2, 0], kd[1, 0] - kd[0, 1]])
    assert skew == pytest.approx(-t1["phi"], abs=2e-5)  # up to K (C - I) ~ 300 ppm x 0.035


def test_table2_shift_is_omega_cos_lat_sin_18_arcmin(results):
    t2 = results.table2
    d = 18 * ARCMIN
    horizontal = wgs84.OMEGA_IE * math.cos(t2["lat"])
    expected = t2["c_true"] @ np.array([horizontal * (1 - math.cos(d)), horizontal * math.sin(d), 0.0])
    for a in t2["alignments"]:
        assert a.uncompensated.gyro_residual - a.compensated.gyro_residual == pytest.approx(expected, abs=1e-15)
    # Body z points East within 15 deg at this table position, so gyro Z carries most of the 0.064 deg/h.
    assert expected[2] / DEG_PER_HOUR == pytest.approx(0.0640 * math.cos(math.radians(14.5)), abs=1e-3)


def test_fig9_improvement_and_prediction(results):
    f9 = results.fig9
    vib = f9["runs"]["vibration"].errors
    unc, comp = vib["uncompensated"].horizontal[-1], vib["compensated"].horizontal[-1]
    assert unc == pytest.approx(np.hypot(*f9["prediction"][-1]), rel=0.05)
    assert comp < 0.1 * unc
    aligned = f9["runs"]["vibration, self-aligned"].errors
    assert np.max(np.abs(aligned["compensated"].position - aligned["uncompensated"].position)) < 1e-6


def test_failed_write_leaves_nothing(results, tmp_path, monkeypatch):
    out = tmp_path / "report"

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(paper, "plot_fig8", broken)
    with pytest.raises(RuntimeError):
        paper.write(results, out)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_rewrite_replaces_an_existing_report(results, tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    paper.write(results, out)
    assert not (out / "stale.txt").exists() and (out / "report.md").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["report"]
