"""Evaluation pieces against independent checks: Fig. 8 zeros, the Table-2 heading effect computed by hand,
the Table-1 gauge, and the navigation improvement predicted from the fixture tilt."""

import math

import numpy as np
import pytest

import wgs84
from conftest import PLANS, TRUTHS
from fixturegen.calibration.estimator import CalibrationModel
from fixturegen.paper.evaluation import (analytic_values, calibrate_both, correction_rotation, navigate_with_coefficients,
                                   schuler_tilt_position, self_aligned_states, shortened_plan, table2_alignments)
from fixturegen.calibration.imu_model import DEG_PER_HOUR
from fixturegen.derivation.metrics import vee
from fixturegen.model.plan import load_plan
from fixturegen.calibration.simulate import load_truth, simulate, true_reference_models
from fixturegen.units import ARCMIN, DEG
from fixturegen.navigation.vibration import VibrationSpectrum, vibration_motion


@pytest.fixture(scope="module")
def flat():
    plan = load_plan(PLANS / "standard_flat.yaml")
    truth = load_truth(TRUTHS / "paper_flat_azimuth.yaml")
    short = shortened_plan(plan, 5.0)
    return plan, truth, short, calibrate_both(short, simulate(short, truth, 3, progress=False))


def test_fig8_compensated_x_is_zero_at_90_deg_tilt_and_every_value_has_magnitude_g():
    plan = load_plan(PLANS / "paper_special45.yaml")
    values = analytic_values(plan)
    for test in (6, 12):
        assert abs(values.compensated[values.test_ids.index(test), 0]) < 1e-12
    g = plan.station.site.g
    assert np.linalg.norm(values.compensated, axis=1) == pytest.approx(g, rel=1e-14)
    assert np.linalg.norm(values.nominal, axis=1) == pytest.approx(g, rel=1e-14)
    # The deviations do matter elsewhere: ~4.7 mg at tilt 0 (g sin of the ~0.27 deg tilt of x).
    first = values.test_ids.index(1)
    assert abs(values.compensated[first, 0] - values.nominal[first, 0]) > 4e-2


def test_shortened_plan_keeps_whole_turns_and_sweep_travel():
    plan = load_plan(PLANS / "paper_special45.yaml")
    short = shortened_plan(plan, 2.0, 90.0)
    for test, original in zip(short.tests, plan.tests):
        if test.type == "rate":
            travel = abs(test.rate_rad_s) * test.duration_s
            expected = 2 * math.pi if original.turns else abs(original.rate_rad_s) * original.duration_s
            assert travel == pytest.approx(expected, rel=1e-12)
            assert short.n_samples(test) == pytest.approx(test.duration_s * short.sample_rate_hz, abs=1e-9)


def test_table1_gauge_full_k_absorbs_the_azimuth_deviation(flat):
    plan, _, _, pair = flat
    comp, unc = pair.gyro_mae_deg_h()
    assert unc == pytest.approx(comp, rel=1e-9)
    assert np.all(comp > 0.05)  # a real, noise-limited MAE, not zeros
    c_bx = correction_rotation(plan)
    # Independent: a 2 deg rotation about body x (the flat fixture's alpha turns about the index axis).
    phi = -vee(c_bx)
    assert np.linalg.norm(phi) == pytest.approx(math.sin(2 * DEG), rel=1e-12)
    k_comp = pair.compensated.imu_model().gyroscope.K
    k_unc = pair.uncompensated.imu_model().gyroscope.K
    assert k_unc == pytest.approx((np.eye(3) + k_comp) @ c_bx - np.eye(3), abs=1e-10)


def test_table1_mae_recomputed_from_the_raw_samples(flat):
    from fixturegen.calibration.segments import reference_models, segments

    _, truth, short, pair = flat
    recording = simulate(short, truth, 3, progress=False)
    model = pair.compensated.imu_model()
    means = []
    for seg in segments(short, recording, reference_models(short, "measured")):
        predicted = model.gyroscope.forward(seg.w_ref, seg.f_ref)
        means.append(np.abs((seg.gyr - predicted).mean(axis=0)))
    assert np.mean(means, axis=0) / DEG_PER_HOUR == pytest.approx(pair.gyro_mae_deg_h()[0], rel=1e-9)


def test_table2_heading_effect_is_earth_rate_times_sin_18_arcmin_on_the_east_axis(flat):
    plan, truth, _, pair = flat
    tilt, index, d = 0.0, 90 * DEG, 18 * ARCMIN
    alignments = table2_alignments(plan, truth, pair.compensated.imu_model(), [21, 22], tilt, index, 5.0, d)
    c_n_b = true_reference_models(plan, truth)["default"].dcm(tilt, index)[0]
    lat = float(plan.station.site.latitude)
    horizontal = wgs84.OMEGA_IE * math.cos(lat)
    expected_ned = np.array([horizontal * (1 - math.cos(d)), horizontal * math.sin(d), 0.0])
    expected = c_n_b @ expected_ned
    assert horizontal * math.sin(d) / DEG_PER_HOUR == pytest.approx(0.0640, abs=5e-5)
    for a in alignments:
        shift = a.uncompensated.gyro_residual - a.compensated.gyro_residual
        assert shift == pytest.approx(expected, abs=1e-15)
        assert np.array_equal(a.uncompensated.accel_residual, a.compensated.accel_residual)
    # Different alignments read different biases (their own noise and bias-instability state).
    assert not np.allclose(alignments[0].compensated.gyro_residual, alignments[1].compensated.gyro_residual)


@pytest.fixture(scope="module")
def special():
    plan = load_plan(PLANS / "paper_special45.yaml")
    truth = load_truth(TRUTHS / "paper_special45.yaml")
    short = shortened_plan(plan, 5.0)
    pair = calibrate_both(short, simulate(short, truth, 4, progress=False), CalibrationModel(gyroscope_G=True))
    model = true_reference_models(plan, truth)["default"]
    site = plan.station.site
    records = {name: vibration_motion(spectrum, 40.0, 1000.0, model.dcm(0.0, 0.0)[0], model.latitude,
                                      float(site.longitude), float(site.height), model.gravity, 30)
               for name, spectrum in (("static", VibrationSpectrum(0.0, (20, 200), 0.0, (20, 200))),
                                      ("vibration", VibrationSpectrum()))}
    coefficients = {"compensated": pair.compensated.imu_model(), "uncompensated": pair.uncompensated.imu_model()}
    return plan, truth, model, records, coefficients


def test_navigation_compensated_beats_uncompensated_by_the_predicted_tilt_error(special):
    plan, truth, model, records, coefficients = special
    run = navigate_with_coefficients(records["vibration"], truth, 31, coefficients)
    comp, unc = run.errors["compensated"], run.errors["uncompensated"]
    # Prediction from the fixture rotation alone: uncompensated outputs are in B, tilted from the case by
    # C_B^X; at rest the tilt e puts g e into the horizontal channels (Schuler-shaped growth).
    tilt = model.dcm(0.0, 0.0)[0].T @ (-vee(correction_rotation(plan)))
    predicted = schuler_tilt_position(tilt, model.gravity, model.latitude, unc.time)
    assert np.linalg.norm(tilt[:2]) > 4e-3  # most of the 0.27 deg rotation is a tilt here: ~37 m in 40 s
    assert unc.horizontal[-1] == pytest.approx(np.hypot(*predicted[-1]), rel=0.05)
    # Compensated: what is left is calibration noise and bias instability. With 5 s static tests the
    # bias estimate is good to ~30 micro-g (~0.3 m in 40 s) and gyro drift adds g eps t^3 / 6 ~ 0.1 m:
    # far below 10 % of the uncompensated error.
    assert comp.horizontal[-1] < 0.1 * unc.horizontal[-1]


def test_self_aligned_navigation_does_not_see_the_compensation(special):
    _, truth, _, records, coefficients = special
    aligned = self_aligned_states(records["static"], truth, 32, coefficients)
    run = navigate_with_coefficients(records["vibration"], truth, 31, coefficients,
                                     {k: v[0] for k, v in aligned.items()})
    assert np.max(np.abs(run.errors["compensated"].position - run.errors["uncompensated"].position)) < 1e-6
    # ... while the aligned attitudes differ by the fixture rotation (the gauge moved into the attitude).
    difference = aligned["uncompensated"][1] - aligned["compensated"][1]
    assert np.linalg.norm(difference) == pytest.approx(0.268 * DEG, rel=0.05)
