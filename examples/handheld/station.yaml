# A hand-held session described as an ideal station: the flat fixture's frames with its deviations,
# on a "table" whose axes stand for the two ways the hand holds the INS. The azimuth is unknown, so the
# earth rate (15 deg/h, far below a MEMS gyro's noise) is not modelled (docs/calibration.md, "Real data").
kind: station
name: handheld
description: Hand-held six-position session with one turn about each axis, no turntable.
turntable: ../../fixtures/turntables/two_axis.yaml
fixture: ../../fixtures/fixtures/flat.yaml
site:
  name: Office desk
  latitude: 48.1 deg
  height: 520 m
  earth_rate: false
azimuth:
  value: 0 deg
  sigma: 180 deg
  description: Unknown; the earth rate is switched off above.
