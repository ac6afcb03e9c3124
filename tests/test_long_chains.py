"""Long chains (issue 12): a station of 12 rotations with one deviation each, generated and evaluated
factor by factor, against an independent numpy model written here (elementary matrices multiplied in
the file's order, finite differences for the Jacobian and the table-rate axes)."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from rotations import rx, ry, rz
from conftest import FIXTURES, write
from fixturegen.codegen import render_station
from fixturegen.derivation.derive import derive_station
from fixturegen.model.documents import load_station

NOMINALS_DEG = [0, 90, -30, 60, 90, 15, -45, 120, 90, 30, -60, 75]  # the first is the index rotation
AXES = "zxyzxyzxyzxy"
OMEGA = 7.292115e-5


def chain_files(folder, n: int = 12):
    lines = ["kind: fixture", f"name: chain{n}", "chain:"]
    lines += [f"  - {AXES[k]}: {'index + ' if k == 0 else f'{NOMINALS_DEG[k]} deg + '}delta{k + 1}" for k in range(n)]
    lines.append("deviations:")
    for k in range(n):
        lines += [f"  - name: delta{k + 1}", f"    value: {5 * (k + 1)} arcsec", "    sigma: 2 arcsec",
                  "    sign_convention: positive about the rotation's own axis"]
    write(folder / f"chain{n}.yaml", "\n".join(lines) + "\n")
    return write(folder / f"station{n}.yaml", f"""
        kind: station
        name: chain{n}
        turntable: {FIXTURES / 'turntables' / 'two_axis.yaml'}
        fixture: chain{n}.yaml
        site: {{name: lab, latitude: 35.7 deg, height: 1200 m}}
        azimuth: {{value: 12.5 deg, sigma: 5 arcsec}}
        """)


def passive(axis: str, q: float) -> np.ndarray:
    return {"x": rx, "y": ry, "z": rz}[axis](q)


def model_dcm(tilt, index, azimuth, deltas, n=12):
    """C_N^X: the turntable (z: A, x: tilt), then the fixture's rotations, each applied on the left."""
    c = passive("x", tilt) @ passive("z", azimuth)
    for k in range(n):
        angle = (index if k == 0 else np.radians(NOMINALS_DEG[k])) + deltas[k]
        c = passive(AXES[k], angle) @ c
    return c


def model_reference(tilt, index, azimuth, lat, g, deltas):
    c = model_dcm(tilt, index, azimuth, deltas)
    return -g * c[:, 2], OMEGA * c @ np.array([np.cos(lat), 0.0, -np.sin(lat)])


@pytest.fixture(scope="module")
def long_station(tmp_path_factory):
    folder = tmp_path_factory.mktemp("chain")
    sd = derive_station(load_station(chain_files(folder)))
    files = render_station(sd)
    path = folder / "chain12.py"
    path.write_bytes(files["python/chain12.py"])
    spec = importlib.util.spec_from_file_location("gen_chain12", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return folder, sd, files, module


def test_generated_functions_of_a_long_chain_match_the_independent_model(long_station):
    _, sd, files, module = long_station
    rng = np.random.default_rng(5)
    for _ in range(20):
        tilt, index, azimuth = rng.uniform(-np.pi, np.pi, 3)
        lat, g = rng.uniform(-1.5, 1.5), rng.uniform(9.78, 9.83)
        deltas = rng.uniform(-1e-3, 1e-3, 12)
        c = model_dcm(tilt, index, azimuth, deltas)
        assert np.abs(module.dcm(tilt, index, azimuth, deltas) - c).max() < 1e-14
        f, w = module.reference(tilt, index, azimuth, lat, g, deltas)
        f_model, w_model = model_reference(tilt, index, azimuth, lat, g, deltas)
        assert np.abs(f - f_model).max() < 1e-13 and np.abs(w - w_model).max() < 1e-18
        nominal = model_dcm(0.0, index, 0.0, np.zeros(12)) @ passive("z", 0.0)  # C_N^B at tilt = A = 0
        actual = model_dcm(0.0, index, 0.0, deltas)
        assert np.abs(module.correction(deltas) - actual @ nominal.T).max() < 1e-14
        f_j, w_j, df, dw = module.reference_jacobian(tilt, index, azimuth, lat, g, deltas)
        assert np.abs(f_j - f_model).max() < 1e-13
        step = 1e-6
        for j in range(12):
            up, down = deltas.copy(), deltas.copy()
            up[j] += step
            down[j] -= step
            (fu, wu), (fd, wd) = model_reference(tilt, index, azimuth, lat, g, up), \
                model_reference(tilt, index, azimuth, lat, g, down)
            assert np.abs(df[:, j] - (fu - fd) / (2 * step)).max() < 1e-8
            assert np.abs(dw[:, j] - (wu - wd) / (2 * step)).max() < 1e-13
        u_tilt, u_index = module.rate_axes(tilt, index, deltas)
        for variable, u in ((0, u_tilt), (1, u_index)):
            shift = np.zeros(2)
            shift[variable] = step
            later = model_dcm(tilt + shift[0], index + shift[1], azimuth, deltas)
            earlier = model_dcm(tilt - shift[0], index - shift[1], azimuth, deltas)
            # Passive: dC/dt = -[u x] C, so [u x] = -(dC/dt) C^T.
            omega = -((later - earlier) / (2 * step)) @ c.T
            assert np.abs(u - [omega[2, 1], omega[0, 2], omega[1, 0]]).max() < 1e-8
    metadata = json.loads(files["metadata.json"])
    assert [f["name"] for f in metadata["functions"]] == [f"chain12_{n}" for n in
                                                          ("correction", "dcm", "reference", "rate_axes",
                                                           "reference_jacobian")]


def test_eval_and_metrics_of_a_long_chain_match_the_independent_model(long_station, run_cli):
    folder, _, _, _ = long_station
    station = folder / "station12.yaml"
    status, out, err = run_cli("eval", station, "--set", "tilt=30deg", "--set", "index=-20deg", "--json")
    assert status == 0, err
    data = json.loads(out)
    deltas = np.radians(np.arange(1, 13) * 5 / 3600)
    c = model_dcm(np.radians(30), np.radians(-20), np.radians(12.5), deltas)
    assert np.abs(np.array(data["C_N_X"]) - c).max() < 1e-14
    f, _ = model_reference(np.radians(30), np.radians(-20), np.radians(12.5), np.radians(35.7), data["g"], deltas)
    assert np.abs(np.array(data["f_B"]) - f).max() < 1e-13
    status, out, err = run_cli("metrics", station, "--json")
    assert status == 0, err
    data = json.loads(out)
    # J column k: the axis of rotation k in the body frame, i.e. the later rotations applied to e_k.
    for k in range(12):
        later = np.eye(3)
        for m in range(k + 1, 12):
            later = passive(AXES[m], np.radians(NOMINALS_DEG[m])) @ later
        axis = later[:, "xyz".index(AXES[k])]
        assert np.abs(np.array(data["first_order"]["J"][f"delta{k + 1}"]) - axis).max() < 1e-14
        assert np.abs(np.array(data["axes"][f"delta{k + 1}"]["B"]) - axis).max() < 1e-14
    assert data["axes"]["delta1"]["T"] == pytest.approx([0.0, 0.0, 1.0], abs=1e-15)  # about z of T: index
    assert "sensitivity_form" in data
