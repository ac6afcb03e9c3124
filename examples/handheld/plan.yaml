# Six static positions (each accelerometer axis up and down) and one hand turn about each body axis.
# The turns serve the gyros only: the hand's motion is in their specific force.
kind: plan
name: handheld
station: station.yaml
sample_rate: 102.4 Hz
model:
  accelerometer_K: full
  gyroscope_K: full
tests:
  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 10 s, description: x down}
  - {id: 2, type: static, tilt: 180 deg, index: 0 deg, duration: 10 s, description: x up}
  - {id: 3, type: static, tilt: 90 deg, index: 0 deg, duration: 10 s}
  - {id: 4, type: static, tilt: 270 deg, index: 0 deg, duration: 10 s}
  - {id: 5, type: static, tilt: 90 deg, index: 90 deg, duration: 10 s}
  - {id: 6, type: static, tilt: 270 deg, index: 90 deg, duration: 10 s}
  - {id: 7, type: turn, axis: index, turns: 1, tilt: 90 deg, duration: 10 s, use: [gyroscope], description: turn about x}
  - {id: 8, type: turn, axis: tilt, turns: 1, index: 0 deg, duration: 10 s, use: [gyroscope], description: turn about z}
  - {id: 9, type: turn, axis: tilt, turns: 1, index: 90 deg, duration: 10 s, use: [gyroscope], description: turn about y}
