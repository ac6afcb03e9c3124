"""Simulator: exact noise-free outputs, noise statistics, increments, Gauss-Markov, determinism, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import PLANS, STATIONS, TRUTHS, write
from fixturegen.cli.main import main
from fixturegen.errors import FixtureError
from fixturegen.model.plan import load_plan
from fixturegen.calibration.recording import read_recording
from fixturegen.calibration.segments import reference_models, segments
from fixturegen.calibration.simulate import (Simulator, gauss_markov, load_truth, quantise, simulate,
                                            true_reference_models)

DEG = math.pi / 180


@pytest.mark.parametrize("encoders", ["true", "false"])
@pytest.mark.parametrize("output", ["rates", "increments"])
def test_noise_free_simulation_is_the_error_model_of_the_references(small_plan_path, noise_free_truth, output,
                                                                    encoders):
    plan, truth = load_plan(small_plan_path), load_truth(noise_free_truth(output, encoders))
    rec = simulate(plan, truth, seed=1)
    assert rec.from_increments == (output == "increments") and rec.has_encoders == (encoders == "true")
    found = segments(plan, rec, true_reference_models(plan, truth))
    assert [s.test_id for s in found] == [1, 2, 3, 4, 5]
    for seg in found:
        f_meas = truth.imu.accelerometer.forward(seg.f_ref)
        w_meas = truth.imu.gyroscope.forward(seg.w_ref, seg.f_ref)
        # Increments: forward of the interval-mean reference differs from the mean of forward by
        # K2 * var(f) over the interval (K2 is quadratic): |K2| (g * rate * dt)^2 / 12 at most.
        spread = 9.8 * abs(seg.rate_rad_s) * plan.dt if rec.from_increments else 0.0
        atol = 2e-12 + np.abs(truth.imu.accelerometer.K2).max() * spread**2 / 12
        np.testing.assert_allclose(seg.acc, f_meas, rtol=0, atol=atol)
        np.testing.assert_allclose(seg.gyr, w_meas, rtol=0, atol=1e-15)


def test_compensation_matters_when_truth_differs(small_plan_path, noise_free_truth):
    plan, truth = load_plan(small_plan_path), load_truth(noise_free_truth())
    rec = simulate(plan, truth, seed=1)
    true_seg = segments(plan, rec, true_reference_models(plan, truth))[0]
    measured_seg = segments(plan, rec, reference_models(plan, "measured"))[0]
    nominal_seg = segments(plan, rec, reference_models(plan, "zero"))[0]
    # alpha2 true -0.25 deg vs measured -0.268 deg: ~3e-4 rad of cross-axis force, ~3e-3 m/s^2.
    gap_measured = np.abs(measured_seg.f_ref - true_seg.f_ref).max()
    gap_nominal = np.abs(nominal_seg.f_ref - true_seg.f_ref).max()
    assert 1e-3 < gap_measured < gap_nominal


def test_rate_references_follow_the_table(small_plan_path, noise_free_truth):
    plan, truth = load_plan(small_plan_path), load_truth(noise_free_truth())
    models = true_reference_models(plan, truth)
    rec = simulate(plan, truth, seed=1)
    seg = segments(plan, rec, models)[2]  # index turning at 90 deg/s, tilt 45 deg
    _, w_earth = models["default"].static(seg.tilt, seg.index)
    table = seg.w_ref - w_earth
    np.testing.assert_allclose(np.linalg.norm(table, axis=1), 90 * DEG, rtol=1e-12)
    # Over a whole turn the gravity perpendicular to the index axis averages out.
    axis = models["default"].rates(0.0, 0.0, 0.0, 1.0)[0]
    mean_f = seg.f_ref.mean(axis=0)
    np.testing.assert_allclose(mean_f - axis * (mean_f @ axis), 0.0, atol=1e-12)


def test_increments_integrate_to_the_rates(small_plan_path, noise_free_truth):
    plan = load_plan(small_plan_path)
    rates = simulate(plan, load_truth(noise_free_truth("rates")), seed=1)
    increments = simulate(plan, load_truth(noise_free_truth("increments")), seed=1)
    for test_id in (3, 4):  # whole turns: the sampled mean of the rates is their exact integral
        r, i = rates.rows_of(test_id), increments.rows_of(test_id)
        np.testing.assert_allclose(increments.dth[i].sum(axis=0), rates.gyr[r].mean(axis=0) * 4.0, rtol=0, atol=1e-13)
        np.testing.assert_allclose(increments.dv[i].sum(axis=0), rates.acc[r].mean(axis=0) * 4.0, rtol=0, atol=1e-12)
    # ... and the angle increments along the index axis add up to the turn, scaled by (1 + K).
    assert abs(increments.dth[increments.rows_of(3)].sum(axis=0)).max() > 2 * math.pi * 0.5


def test_quantisation_keeps_the_sum_within_one_quantum():
    rng = np.random.default_rng(3)
    raw = rng.normal(1e-4, 3e-5, (5000, 3))
    q = 1e-5
    out, residual = quantise(raw, q, np.zeros(3))
    counts = out / q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    error = np.cumsum(raw, axis=0) - np.cumsum(out, axis=0)
    assert np.abs(error).max() <= q / 2 + 1e-15
    np.testing.assert_allclose(residual, error[-1], atol=1e-15)


def _long_static_plan(tmp_path, seconds=300):
    return load_plan(write(tmp_path / "long.yaml", f"""
        kind: plan
        name: long_static
        station: {STATIONS / 'flat.yaml'}
        sample_rate: 200 Hz
        tests:
          - {{id: 1, type: static, tilt: 90 deg, index: 0 deg, duration: {seconds} s}}
        """))


@pytest.mark.parametrize("output", ["rates", "increments"])
def test_white_noise_has_the_stated_vrw_and_arw(tmp_path, output):
    plan = _long_static_plan(tmp_path)
    truth = load_truth(write(tmp_path / "noise.yaml", f"""
        kind: truth
        name: noise
        imu:
          output: {output}
          accelerometer: {{vrw: 0.03 m/s/sqrt(h)}}
          gyroscope: {{arw: 0.05 deg/sqrt(h)}}
        """))
    rec = simulate(plan, truth, seed=11)
    dt = plan.dt
    vrw, arw = 0.03 / 60, 0.05 * DEG / 60  # SI densities
    ideal_f, ideal_w = true_reference_models(plan, truth)["default"].static(rec.tilt, rec.index)
    acc_std = (rec.acc - ideal_f).std(axis=0)
    gyr_std = (rec.gyr - ideal_w).std(axis=0)
    # 60000 samples: the sample std has a relative standard error of 0.3 %.
    np.testing.assert_allclose(acc_std, vrw / math.sqrt(dt), rtol=0.02)
    np.testing.assert_allclose(gyr_std, arw / math.sqrt(dt), rtol=0.02)


def test_gauss_markov_has_its_variance_and_correlation_time():
    rng = np.random.default_rng(5)
    dt, tau, sigma = 0.01, 1.0, 2e-4  # 100 samples per correlation time
    state = rng.standard_normal(3) * sigma
    x, _ = gauss_markov(rng, 1_000_000, dt, sigma, tau, state)
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.05)
    lag = int(tau / dt)
    correlation = (x[:-lag] * x[lag:]).mean(axis=0) / x.var(axis=0)
    np.testing.assert_allclose(correlation, math.exp(-1), atol=0.03)
    # Blocks of 5 tau join seamlessly: the one-step correlation holds across a block edge.
    block = int(5 * tau / dt)
    before, after = x[block - 1:-1:block, 0], x[block::block, 0]
    assert abs(np.corrcoef(before, after)[0, 1] - math.exp(-dt / tau)) < 0.01


def test_gauss_markov_innovations_are_white_with_the_exact_variance():
    # An exact discretisation: b_k - phi b_(k-1) is white with variance sigma^2 (1 - phi^2), also across
    # the blocks of 5 tau (here 250 samples, so 1600 block edges among the 400,000 samples).
    rng = np.random.default_rng(8)
    dt, tau, sigma = 0.01, 0.5, 3e-4
    phi = math.exp(-dt / tau)
    x, state = gauss_markov(rng, 400_000, dt, sigma, tau, rng.standard_normal(3) * sigma)
    np.testing.assert_array_equal(state, x[-1])
    innovation = x[1:] - phi * x[:-1]
    # 4e5 samples: the sample variance has a relative standard error of 0.22 %, a correlation 0.0016.
    np.testing.assert_allclose(innovation.var(axis=0), sigma**2 * (1 - phi**2), rtol=0.01)
    white = (innovation[1:] * innovation[:-1]).mean(axis=0) / innovation.var(axis=0)
    assert np.abs(white).max() < 0.008
    lag1 = (x[1:] * x[:-1]).mean(axis=0) / x.var(axis=0)
    np.testing.assert_allclose(lag1, phi, atol=0.002)


def test_the_bias_wanders_on_over_the_transitions(tmp_path):
    # 300 static tests of 1 s, 10 s apart: from a test's last sample to the next one's first, the bias is
    # one Gauss-Markov step of 10 s + dt (the transition, then the first sample's own step).
    tests = "\n".join(f"  - {{id: {k + 1}, type: static, tilt: {k % 4 * 90} deg, index: 0 deg, duration: 1 s}}"
                      for k in range(300))
    plan = load_plan(write(tmp_path / "many.yaml", f"""
        kind: plan
        name: many_static
        station: {STATIONS / 'flat.yaml'}
        sample_rate: 200 Hz
        tests:
        """ + tests.replace("\n", "\n        ") + "\n"))
    truth = load_truth(write(tmp_path / "bias_only.yaml", """
        kind: truth
        name: bias_only
        imu:
          output: rates
          accelerometer: {bias_instability: {sigma: 1 mg, correlation_time: 20 s}}
        """))
    rec = simulate(plan, truth, seed=21)
    f_ref, _ = true_reference_models(plan, truth)["default"].static(rec.tilt, rec.index)
    bias = rec.acc - f_ref  # no other accelerometer error: the output is f + b
    sigma, tau, dt = 1e-3 * 9.80665, 20.0, plan.dt
    last = np.array([rec.rows_of(k)[-1] for k in range(1, 300)])
    phi = math.exp(-(10.0 + dt) / tau)
    gap = bias[last + 1] - phi * bias[last]
    # 897 innovations: their mean square has a relative standard error of 4.7 %. A transition left out
    # or taken twice would make it 0.25 or 1.45 times the variance of a 10 s step.
    np.testing.assert_allclose((gap**2).mean(), sigma**2 * (1 - phi**2), rtol=0.15)


def _full_noise_truth(tmp_path):
    return load_truth(write(tmp_path / "full_noise.yaml", """
        kind: truth
        name: full_noise
        imu:
          output: increments
          accelerometer:
            bias: [350 ug, -220 ug, 510 ug]
            vrw: 0.03 m/s/sqrt(h)
            bias_instability: {sigma: 15 ug, correlation_time: 300 s}
            quantisation: 0.05 mm/s
          gyroscope:
            bias: [2.5 deg/h, -1.2 deg/h, 3.8 deg/h]
            arw: 0.05 deg/sqrt(h)
            bias_instability: {sigma: 0.2 deg/h, correlation_time: 600 s}
            quantisation: 0.01 arcsec
        table: {encoders: true, angle_noise: 1 arcsec}
        """))


def test_a_simulator_gives_each_seed_the_recording_of_simulate(tmp_path, small_plan_path):
    plan, truth = load_plan(small_plan_path), _full_noise_truth(tmp_path)
    simulator = Simulator(plan, truth)
    fields = ("time", "test_id", "acc", "gyr", "tilt", "index", "dv", "dth")
    for seed in (3, 4, 3):  # seed 3 again: a recording leaves nothing behind in the simulator
        ours, alone = simulator.simulate(seed), simulate(plan, truth, seed)
        for name in fields:
            np.testing.assert_array_equal(getattr(ours, name), getattr(alone, name), err_msg=name)
        assert ours.first_time == alone.first_time and ours.source == alone.source
    assert not np.array_equal(simulator.simulate(5).acc, simulator.simulate(6).acc)


@pytest.mark.parametrize("output", ["rates", "increments"])
def test_static_outputs_are_the_error_model_at_every_sample(small_plan_path, noise_free_truth, output):
    # The simulator evaluates a static test at one point and broadcasts it; here the references of every
    # sample are evaluated one by one and the error model applied to all of them.
    plan, truth = load_plan(small_plan_path), load_truth(noise_free_truth(output))
    model = true_reference_models(plan, truth)["default"]
    rec = simulate(plan, truth, seed=1)
    dt = plan.dt
    for test in (t for t in plan.tests if not t.moves):
        rows = rec.rows_of(test.id)
        assert rows.size == plan.n_samples(test)
        per_sample = [model.static(tilt, index) for tilt, index in zip(rec.tilt[rows], rec.index[rows])]
        f = np.vstack([f for f, _ in per_sample])
        w = np.vstack([w for _, w in per_sample])
        acc, gyr = truth.imu.accelerometer.forward(f), truth.imu.gyroscope.forward(w, f)
        if output == "increments":  # each increment is rate * dt, read back as increment / dt
            acc, gyr = acc * dt / dt, gyr * dt / dt
        np.testing.assert_array_equal(rec.acc[rows], acc)
        np.testing.assert_array_equal(rec.gyr[rows], gyr)


def test_same_seed_same_files_and_another_seed_differs(tmp_path, small_plan_path):
    args = [str(small_plan_path), "--truth", str(TRUTHS / "industrial.yaml"), "--csv"]
    assert main(["simulate", *args, "--out", str(tmp_path / "a"), "--seed", "7"]) == 0
    assert main(["simulate", *args, "--out", str(tmp_path / "b"), "--seed", "7"]) == 0
    assert main(["simulate", *args, "--out", str(tmp_path / "c"), "--seed", "8"]) == 0
    for name in ("recording.npz", "recording.csv", "truth.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "recording.npz").read_bytes() != (tmp_path / "c" / "recording.npz").read_bytes()
    record = json.loads((tmp_path / "a" / "truth.json").read_text())
    assert record["seed"] == 7 and record["output"] == "rates"
    assert record["imu"]["gyroscope"]["bias"][0] == pytest.approx(2.5 * DEG / 3600)
    assert record["mountings"]["default"]["deviations_rad"]["alpha2"] == pytest.approx(-0.268 * DEG)
    plan = load_plan(small_plan_path)
    csv, npz = (read_recording(tmp_path / "a" / n, plan) for n in ("recording.csv", "recording.npz"))
    np.testing.assert_array_equal(csv.gyr, npz.gyr)


def test_bad_truth_writes_nothing(tmp_path, capsys):
    bad = write(tmp_path / "bad.yaml", """
        kind: truth
        name: bad
        imu:
          output: rates
          gyroscope: {bias: [1 deg/h, 2 deg/h, 3 deg/hour]}
        """)
    out = tmp_path / "out"
    assert main(["simulate", str(PLANS / "standard_flat.yaml"), "--truth", str(bad), "--out", str(out)]) == 2
    assert "bad.yaml:5:40: imu.gyroscope.bias[2]: unknown unit 'deg/hour' for bias[2]" in capsys.readouterr().err
    assert not out.exists()


# --- truth files: shipped, and bad input ------------------------------------------------------------

def test_shipped_truth_files_load_in_si():
    truth = load_truth(TRUTHS / "paper_special45.yaml")
    assert truth.deviations == {"alpha2": pytest.approx(-0.268 * DEG), "alpha3": pytest.approx(-0.012 * DEG)}
    flat = load_truth(TRUTHS / "paper_flat_azimuth.yaml")
    assert flat.deviations == {"alpha": pytest.approx(2 * DEG)} and flat.output == "increments"
    assert flat.gyroscope_noise.quantum == pytest.approx(0.01 * DEG / 3600)
    industrial = load_truth(TRUTHS / "industrial.yaml")
    assert industrial.accelerometer_noise.white == pytest.approx(0.03 / 60)
    assert industrial.imu.accelerometer.bias[0] == pytest.approx(350 * 9.80665e-6)
    assert industrial.imu.gyroscope.G[0, 0] == pytest.approx(0.6 * DEG / 3600 / 9.80665)


def _truth_error(tmp_path, body: str) -> FixtureError:
    path = write(tmp_path / "t.yaml", "kind: truth\nname: t\n" + body)
    with pytest.raises(FixtureError) as caught:
        load_truth(path)
    return caught.value


def test_truth_unknown_key(tmp_path):
    error = _truth_error(tmp_path, "imu:\n  output: rates\n  accelerometer: {biass: [1 ug, 1 ug, 1 ug]}\n")
    assert (error.location.line, error.problem) == (5, "unknown key 'biass'; did you mean 'bias'?")


def test_truth_bare_number(tmp_path):
    error = _truth_error(tmp_path, "imu:\n  output: rates\n  gyroscope: {arw: 0.05}\n")
    assert (error.location.line, error.problem) == (5, "arw without unit: '0.05'")


def test_truth_gyro_term_on_the_accelerometer(tmp_path):
    error = _truth_error(tmp_path, "imu:\n  output: rates\n  accelerometer: {arw: 0.05 deg/sqrt(h)}\n")
    assert (error.location.line, error.problem) == (5, "'arw' is not a accelerometer term")


def test_truth_quantisation_of_rates(tmp_path):
    error = _truth_error(tmp_path, "imu:\n  output: rates\n  accelerometer: {quantisation: 1 mm/s}\n")
    assert (error.location.line, error.problem) == (5, "quantisation applies to increments")


def test_truth_negative_correlation_time(tmp_path):
    error = _truth_error(tmp_path, "imu:\n  output: rates\n  accelerometer:\n    bias_instability: "
                                   "{sigma: 10 ug, correlation_time: -3 s}\n")
    assert (error.location.line, error.problem) == (6, "correlation time must be positive")


def test_truth_deviation_the_fixture_does_not_have(tmp_path):
    path = write(tmp_path / "t.yaml", "kind: truth\nname: t\nimu: {output: rates}\nstation:\n  deviations: {alpha: 1 deg}\n")
    with pytest.raises(FixtureError) as caught:
        simulate(load_plan(PLANS / "standard_special45.yaml"), load_truth(path), seed=0)
    assert caught.value.location.line == 5
    assert caught.value.problem == "fixture 'special45' (mounting 'default') has no deviation 'alpha'"


def test_segments_refuse_a_rate_test_shorter_than_its_turns(small_plan_path, noise_free_truth):
    plan, truth = load_plan(small_plan_path), load_truth(noise_free_truth())
    rec = simulate(plan, truth, seed=1)
    keep = ~((rec.test_id == 3) & (rec.time > rec.first_time[3] + 3.5 - 1e-9))  # 3.5 s of a 4 s turn
    for name in ("time", "test_id", "acc", "gyr", "tilt", "index"):
        setattr(rec, name, getattr(rec, name)[keep])
    with pytest.raises(FixtureError) as caught:
        segments(plan, rec, true_reference_models(plan, truth))
    assert caught.value.problem == "test 3 has 700 samples, its 1 whole turn(s) at 90 deg/s need 800"
