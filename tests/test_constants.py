"""Physical constants against published values, typed here (not taken from the code under test):
a changed digit in the earth rate or the gravity model fails a physics test, not only `check`."""

from __future__ import annotations

import numpy as np
import pytest

import wgs84
from conftest import STATIONS
import fixturegen as fg
from fixturegen import earth
from fixturegen.calibration.estimator import regressors

WGS84_OMEGA = wgs84.OMEGA_IE
GAMMA_EQUATOR, GAMMA_POLE = wgs84.GAMMA_EQUATOR, wgs84.GAMMA_POLE
#: The standard free-air gradient of normal gravity, 0.3086 mGal/m.
FREE_AIR = 0.3086e-5


@pytest.mark.parametrize("latitude_deg, expected", [(0.0, GAMMA_EQUATOR), (90.0, GAMMA_POLE), (-90.0, GAMMA_POLE)])
def test_normal_gravity_on_the_ellipsoid_is_the_published_wgs84_value(latitude_deg, expected):
    assert earth.normal_gravity(np.radians(latitude_deg), 0.0) == pytest.approx(expected, abs=2e-10)
    assert earth.normal_gravity(np.radians(latitude_deg)) == earth.normal_gravity(np.radians(latitude_deg), 0.0)


@pytest.mark.parametrize("latitude_deg", [15.0, 35.7, 45.0, -60.0])
def test_normal_gravity_between_follows_the_international_gravity_formula(latitude_deg):
    """The 1980 series form, gamma_e (1 + 0.0053024 sin^2 phi - 0.0000058 sin^2 2 phi), agrees with the
    closed Somigliana formula to about 1e-6 m/s^2 (its published truncation)."""
    phi = np.radians(latitude_deg)
    series = GAMMA_EQUATOR * (1 + 0.0053024 * np.sin(phi) ** 2 - 0.0000058 * np.sin(2 * phi) ** 2)
    assert earth.normal_gravity(phi, 0.0) == pytest.approx(series, abs=2e-6)


def test_normal_gravity_falls_with_height_by_the_free_air_gradient():
    drop = earth.normal_gravity(np.radians(45.0), 0.0) - earth.normal_gravity(np.radians(45.0), 1000.0)
    assert drop == pytest.approx(FREE_AIR * 1000.0, rel=2e-3)


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_reference_earth_rate_and_gravity_have_the_published_magnitudes(station):
    """A rotation keeps lengths: |w_B| is the earth rate and |f_B| the site's g at every table angle,
    whatever the DCM; the flat station uses WGS-84 normal gravity at its latitude and height."""
    document = fg.load(STATIONS / f"{station}.yaml")
    site_g = {"flat": None, "special45": 9.79573}[station]  # special45.yaml: "g: 9.79573 m/s^2"
    for tilt, index in ((0, 0), (37, 110), (90, 270), (181, -33)):
        values = fg.evaluate(document, tilt=f"{tilt} deg", index=f"{index} deg")
        assert np.linalg.norm(values["w_B"]) == pytest.approx(WGS84_OMEGA, rel=1e-12)
        g = np.linalg.norm(values["f_B"])
        if site_g is None:
            # flat.yaml: latitude 35.7 deg, height 1200 m, no measured g: the WGS-84 formula (tests/wgs84.py).
            assert g == pytest.approx(wgs84.normal_gravity(np.radians(35.7), 1200.0), rel=1e-10)
        else:
            assert g == pytest.approx(site_g, rel=1e-12)


def test_accelerometer_regressor_is_f_times_f_with_negative_components():
    """K2 multiplies f_i^2 (docs/calibration.md), not f_i |f_i|: negative inputs tell the two apart."""
    f = np.array([[-9.8, 2.0, -0.5], [3.0, -4.0, 0.25]])
    w = np.array([[0.1, -0.2, 0.3], [-0.4, 0.5, -0.6]])
    z = regressors("accelerometer", f, w)
    np.testing.assert_allclose(z, np.hstack([np.ones((2, 1)), f, [[96.04, 4.0, 0.25], [9.0, 16.0, 0.0625]]]), rtol=1e-15)
    z = regressors("gyroscope", f, w)
    np.testing.assert_array_equal(z, np.hstack([np.ones((2, 1)), w, f]))
