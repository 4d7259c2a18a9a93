#!/usr/bin/env bash
# Render the README's rerun screenshot from the sample run, headless.
# Needs Debian's xvfb and mesa-vulkan-drivers (apt-get install xvfb mesa-vulkan-drivers)
# and markercl installed (the `rerun` viewer comes with rerun-sdk).
#
#   scripts/make_screenshot.sh [OUT.png]
#
# The pointer of a fresh Xvfb screen sits at its centre; the screen is made taller than the
# window so that it rests outside the viewer instead of opening a hover tooltip.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/img/rerun_sample.png}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
markercl solve data/sample --out "$tmp/poses.csv" --rrd "$tmp/sample.rrd" --quiet
xvfb-run -a -s "-screen 0 3200x3400x24" \
  rerun "$tmp/sample.rrd" --screenshot-to "$tmp/shot.png" --window-size 1600x900 > "$tmp/rerun.log" 2>&1
python3 - "$tmp/shot.png" "$out" <<'PY'
import sys
import cv2
img = cv2.imread(sys.argv[1])
# the viewer renders at 2x; halve it for the docs
img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
cv2.imwrite(sys.argv[2], img)
print(f"wrote {sys.argv[2]} ({img.shape[1]}x{img.shape[0]})")
PY
