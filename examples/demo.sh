#!/usr/bin/env bash
# The main job of fixturegen, end to end, on the shipped files (README: quick start).
# derive + verify every file, sweep the correction metrics (the paper's Fig. 6), generate the code
# (and prove generated/ fresh), simulate a turntable test of an industrial-grade INS on the
# special45 fixture with the paper's measured deviations, and calibrate it with and without
# fixture compensation, then apply the calibration to the recording. Everything it writes goes to demo-out/ (and generated/, which it leaves
# byte-identical when nothing changed).
set -euo pipefail
bin=${1:-.venv/bin}
out=demo-out
rm -rf "$out" && mkdir -p "$out"
fg() { echo "+ fixturegen $*" >&2; "$bin/fixturegen" "$@"; }

fg verify | grep -v '\[ok  \]'
fg eval fixtures/stations/special45.yaml --set tilt=90deg --set index=0deg --json > "$out/eval.json"
fg compare fixtures/fixtures/special45.yaml --matrix examples/paper/eq8_as_printed.yaml || true
fg metrics fixtures/stations/special45.yaml --sweep alpha2=-1deg:1deg --sweep alpha3=-1deg:1deg --plot "$out/fig6.png"
fg generate
fg check
fg simulate fixtures/plans/standard_special45.yaml --truth fixtures/truth/paper_special45.yaml --out "$out/sim" --seed 1
fg calibrate fixtures/plans/standard_special45.yaml "$out/sim/recording.npz" --G --out "$out/compensated" --device-id DEMO-0001
fg calibrate fixtures/plans/standard_special45.yaml "$out/sim/recording.npz" --G --no-compensation --out "$out/uncompensated"
fg apply "$out/compensated/calibration.json" "$out/sim/recording.npz" --out "$out/calibrated.npz"
echo
echo "demo done: see $out/ (fig6.png, compensated/report.md, uncompensated/report.md) and generated/"
