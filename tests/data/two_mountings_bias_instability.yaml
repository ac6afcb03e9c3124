# Test truth for tests/test_mountings.py: fixtures/truth/two_mountings_special45.yaml (the special45 fixture
# at alpha2 -0.300 deg, alpha3 -0.020 deg, not as measured) with the bias instability of
# fixtures/truth/paper_special45.yaml, so that the test means scatter beyond white noise.
kind: truth
name: two_mountings_bias_instability
description: >
  Special45 fixture with deviations other than the measured ones, two mountings, industrial-grade INS with
  bias instability (15 micro-g / 300 s, 0.2 deg/h / 600 s).
imu:
  output: rates
  accelerometer:
    bias: [350 ug, -220 ug, 510 ug]
    K:
      - [150 ppm, 40 arcsec, -25 arcsec]
      - [-30 arcsec, -120 ppm, 60 arcsec]
      - [20 arcsec, -45 arcsec, 210 ppm]
    vrw: 0.03 m/s/sqrt(h)
    bias_instability: {sigma: 15 ug, correlation_time: 300 s}
  gyroscope:
    bias: [2.5 deg/h, -1.2 deg/h, 3.8 deg/h]
    K:
      - [180 ppm, 35 arcsec, -50 arcsec]
      - [-20 arcsec, -90 ppm, 70 arcsec]
      - [45 arcsec, -30 arcsec, 260 ppm]
    G:
      - [0.6 deg/h/g, 0.1 deg/h/g, -0.2 deg/h/g]
      - [-0.15 deg/h/g, 0.4 deg/h/g, 0.05 deg/h/g]
      - [0.2 deg/h/g, -0.1 deg/h/g, 0.8 deg/h/g]
    arw: 0.05 deg/sqrt(h)
    bias_instability: {sigma: 0.2 deg/h, correlation_time: 600 s}
station:
  azimuth: 12.5 deg
  deviations:
    alpha2: -0.300 deg
    alpha3: -0.020 deg
table:
  encoders: true
  angle_noise: 1 arcsec
