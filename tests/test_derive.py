"""The derived matrices against the paper's equations and an independent numeric evaluation."""

import random

import numpy as np
import pytest
import sympy as sp

from rotations import rx, ry, rz
import wgs84
from conftest import FIXTURES
from fixturegen.derivation.chain import Rotation, product, simplify_chain
from fixturegen.derivation.derive import derive
from fixturegen.model.documents import load
from fixturegen.model.symbols import INDEX, TILT

DEG = np.pi / 180


def flat():
    return derive(load(FIXTURES / "stations" / "flat.yaml"))


def special45():
    return derive(load(FIXTURES / "stations" / "special45.yaml"))


def test_flat_reproduces_paper_eq3_exactly():
    i = INDEX
    eq3 = sp.Matrix([[0, 0, -1], [-sp.sin(i), sp.cos(i), 0], [sp.cos(i), sp.sin(i), 0]])
    assert flat().fixture.C_T_B == eq3


def test_flat_reproduces_paper_eq5_exactly():
    i, a = INDEX, sp.Symbol("alpha", real=True)
    eq5 = sp.Matrix([[0, 0, -1], [-sp.sin(i + a), sp.cos(i + a), 0], [sp.cos(i + a), sp.sin(i + a), 0]])
    assert flat().fixture.C_T_X == eq5


def test_flat_correction_is_a_turn_about_body_x():
    a = sp.Symbol("alpha", real=True)
    assert flat().fixture.C_B_X == sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])


def test_special45_correction_transpose_is_corrected_paper_eq8():
    a2, a3 = sp.symbols("alpha2 alpha3", real=True)
    c2, s2, c3, s3, h = sp.cos(a2), sp.sin(a2), sp.cos(a3), sp.sin(a3), sp.sqrt(2) / 2
    phi, omega = 1 + c2, 1 - c2  # Eq. (9)
    eq8 = sp.Matrix([[c2, h * s2 * (c3 - s3), -h * s2 * (s3 + c3)],
                     [-h * s2, (c3 * phi + s3 * omega) / 2, (-s3 * phi + c3 * omega) / 2],
                     [h * s2, (c3 * omega + s3 * phi) / 2, (-s3 * omega + c3 * phi) / 2]])
    difference = (special45().fixture.C_B_X.T - eq8).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
    assert difference == sp.zeros(3, 3)


def random_inputs(rng, deviation_names, n):
    for _ in range(n):
        yield {"tilt": rng.uniform(-np.pi, np.pi), "index": rng.uniform(-np.pi, np.pi),
               "A": rng.uniform(-np.pi, np.pi), "lat": rng.uniform(-1.5, 1.5), "g": rng.uniform(9.78, 9.83),
               **{name: rng.uniform(-0.02, 0.02) for name in deviation_names}}


def numeric(derivation, expr):
    symbols = derivation.inputs
    return sp.lambdify(symbols, expr, modules="numpy")


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_full_dcm_and_references_match_independent_products(station):
    sd = flat() if station == "flat" else special45()
    names = [s.name for s in sd.deviation_symbols]
    c_n_x, f_b, w_b = numeric(sd, sd.C_N_X), numeric(sd, sd.f_B), numeric(sd, sd.w_B)
    rng = random.Random(7)
    worst = 0.0
    for v in random_inputs(rng, names, 1000):
        c_n_t = rx(v["tilt"]) @ rz(v["A"])
        if station == "flat":
            c_t_x = ry(90 * DEG) @ rz(v["index"] + v["alpha"])
        else:  # nominal Rx(-45) Rz(index), then the correction chain x -45, z -alpha2, x 45, x alpha3
            c_t_b = rx(-45 * DEG) @ rz(v["index"])
            c_t_x = rx(v["alpha3"]) @ rx(45 * DEG) @ rz(-v["alpha2"]) @ rx(-45 * DEG) @ c_t_b
        expected = c_t_x @ c_n_t
        args = [v[s.name] for s in sd.inputs]
        g_n = np.array([0, 0, v["g"]])
        w_n = wgs84.OMEGA_IE * np.array([np.cos(v["lat"]), 0, -np.sin(v["lat"])])
        worst = max(worst, np.abs(np.array(c_n_x(*args)) - expected).max(),
                    np.abs(np.array(f_b(*args)).ravel() + expected @ g_n).max() / 10,
                    np.abs(np.array(w_b(*args)).ravel() - expected @ w_n).max() / wgs84.OMEGA_IE)
    assert worst < 1e-14


def test_special45_x_accelerometer_zero_at_90_deg_tilt_for_any_deviation():
    sd = special45()
    fx = sd.f_B[0].subs({TILT: sp.pi / 2, INDEX: 0})
    assert sp.simplify(fx) == 0


def test_rate_axes_are_unit_table_axes_in_the_body():
    sd = special45()
    rng = random.Random(3)
    names = [s.name for s in sd.deviation_symbols]
    u_tilt, u_index = numeric(sd, sd.rate_axes["tilt"]), numeric(sd, sd.rate_axes["index"])
    c_n_x = numeric(sd, sd.C_N_X)
    for v in random_inputs(rng, names, 50):
        args = [v[s.name] for s in sd.inputs]
        # The tilt axis is x of the azimuth frame, fixed in N: its direction in the body.
        tilt_axis_n = rz(v["A"]).T @ np.array([1.0, 0, 0])
        assert np.allclose(np.array(u_tilt(*args)).ravel(), np.array(c_n_x(*args)) @ tilt_axis_n, atol=1e-14)
        # The index axis is z of T.
        c_t_x = np.array(c_n_x(*args)) @ (rx(v["tilt"]) @ rz(v["A"])).T
        assert np.allclose(np.array(u_index(*args)).ravel(), c_t_x @ np.array([0, 0, 1.0]), atol=1e-14)


def test_rate_axes_match_numeric_derivative_of_the_dcm():
    """[w x] = -dC/dt C^T for a passive DCM: the angular velocity per unit rate, by finite differences."""
    sd = flat()
    c = numeric(sd, sd.C_N_X)
    u = numeric(sd, sd.rate_axes["tilt"])
    args = [0.3, -1.1, 0.2, 0.6, 9.8, 0.01]
    h = 1e-6
    plus, minus = list(args), list(args)
    plus[0] += h
    minus[0] -= h
    dc = (np.array(c(*plus)) - np.array(c(*minus))) / (2 * h)
    skew = -dc @ np.array(c(*args)).T
    w = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    assert np.allclose(w, np.array(u(*args)).ravel(), atol=1e-9)


def test_station_gravity_is_measured_or_normal():
    assert special45().station.site.g == pytest.approx(9.79573, abs=0)
    site = flat().station.site
    assert site.g == pytest.approx(wgs84.normal_gravity(35.7 * DEG, 1200.0), abs=1e-12)


@pytest.mark.parametrize("n", range(2, 13))
def test_chain_simplification_is_exact_and_never_longer(n):
    """Random chains with quarter turns, 45 deg turns and symbolic angles: the canonical form has
    no more factors and the same product (checked at random points)."""
    rng = random.Random(n)
    symbols = sp.symbols(f"q0:{n}", real=True)
    chain = []
    for k in range(n):
        constant = rng.choice([0, 45, 90, -90, 180, 30]) * sp.pi / 180
        angle = constant + (symbols[k] if rng.random() < 0.7 else 0) + (symbols[k - 1] if k and rng.random() < 0.2 else 0)
        chain.append(Rotation(rng.choice("xyz"), angle))
    simple = simplify_chain(chain)
    assert len(simple.rotations) <= n
    naive, closed = product(chain), simple.matrix()
    f, g = sp.lambdify(symbols, naive), sp.lambdify(symbols, closed)
    for _ in range(20):
        point = [rng.uniform(-3, 3) for _ in symbols]
        assert np.abs(np.array(f(*point), dtype=float) - np.array(g(*point), dtype=float)).max() < 1e-13


def test_chain_merges_across_quarter_turns():
    a, b = sp.symbols("a b", real=True)
    # Ry(90) Rz(a) Ry(-90) is a turn about x; with Rx(b) after it the two merge into one angle.
    chain = [Rotation("y", -sp.pi / 2), Rotation("z", a), Rotation("y", sp.pi / 2), Rotation("x", b)]
    simple = simplify_chain(chain)
    assert len(simple.rotations) == 1 and simple.rotations[0].axis == "x"
    assert sp.expand(simple.rotations[0].angle - (b - a)) == 0


def test_inverse_pairs_cancel():
    a = sp.Symbol("a", real=True)
    chain = [Rotation("x", sp.pi / 4), Rotation("z", a), Rotation("z", -a), Rotation("x", -sp.pi / 4)]
    assert simplify_chain(chain).is_identity
