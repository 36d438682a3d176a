#!/usr/bin/env bash
# The main job: the Table 3.1 scenarios (free motion and wall contact, 10 s each) run by the
# real node suite, recorded to bags, then analysed: metrics and the Fig. 3.3c picture.
set -euo pipefail
OUT=${1:-out}
rm -rf "$OUT/bags" "$OUT/report"
mkdir -p "$OUT/bags"
for scenario in free contact_wall; do
  echo "== robot-2r-sim --scenario $scenario --duration 10 --display"
  robot-2r-sim --scenario "$scenario" --duration 10 --bag "$OUT/bags/$scenario" --display
  echo
done
echo "== robot-2r-analyze"
robot-2r-analyze "$OUT/bags/free" "$OUT/bags/contact_wall" --out "$OUT/report" --gif
echo
echo "bags:    $OUT/bags/free  $OUT/bags/contact_wall"
echo "report:  $OUT/report (metrics.json, fig3_3c.png, tracking, torques, contact, arm animation)"
