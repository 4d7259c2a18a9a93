#!/usr/bin/env bash
# Render the rerun screenshots of the docs from the sample run, headless:
# the solve recording (README) and the evaluation recording (docs/evaluation.md).
# Needs Debian's xvfb and mesa-vulkan-drivers (apt-get install xvfb mesa-vulkan-drivers)
# and markercl installed (the `rerun` viewer comes with rerun-sdk).
#
#   scripts/make_screenshot.sh [OUT.png [OUT_EVAL.png]]
#
# The pointer of a fresh Xvfb screen sits at its centre; the screen is made taller than the
# window so that it rests outside the viewer instead of opening a hover tooltip.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/img/rerun_sample.png}"
out_eval="${2:-docs/img/rerun_evaluate.png}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
markercl solve data/sample --out "$tmp/poses.csv" --rrd "$tmp/sample.rrd" --quiet
markercl evaluate "$tmp/poses.csv" data/sample/mocap.csv --body-b RigB --out "$tmp/eval" --no-plots \
  --rrd "$tmp/eval.rrd" > /dev/null
xvfb-run -a -s "-screen 0 3200x3400x24" \
  rerun "$tmp/sample.rrd" --screenshot-to "$tmp/shot.png" --window-size 1600x900 > "$tmp/rerun.log" 2>&1
xvfb-run -a -s "-screen 0 3200x3400x24" \
  rerun "$tmp/eval.rrd" --screenshot-to "$tmp/shot_eval.png" --window-size 1600x900 > "$tmp/rerun_eval.log" 2>&1
python3 - "$tmp/shot.png" "$out" "$tmp/shot_eval.png" "$out_eval" <<'PY'
import sys
import cv2
for src, dst in zip(sys.argv[1::2], sys.argv[2::2]):
    img = cv2.imread(src)
    # the viewer renders at 2x; halve it for the docs
    img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    cv2.imwrite(dst, img)
    print(f"wrote {dst} ({img.shape[1]}x{img.shape[0]})")
PY
