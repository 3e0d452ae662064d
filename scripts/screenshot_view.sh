#!/usr/bin/env bash
# The README's screenshot of `oitrack view` on the demo recording:
#   scripts/screenshot_view.sh [OUT.png]      (default docs/img/oitrack_view_demo.png)
# Simulates the demo's recording (`oitrack demo`'s: 20 s of the rail experiment, seed 1),
# writes its view with `oitrack view --save`, and has rerun's own viewer draw it headless
# (rerun --headless, no X server) on Mesa's software Vulkan, lavapipe: see
# scripts/screenshot_view.py for the layout and the time of the shot. Under a minute.
# Needs the view extra (rerun-sdk, in `make venv`'s .venv) and, on Debian 12, the packages
# below, which it installs when run as root. PYTHON=… picks another interpreter.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=$(realpath -m "${1:-$here/docs/img/oitrack_view_demo.png}")
py=${PYTHON:-$here/.venv/bin/python}
"$here/scripts/sysdeps.sh" mesa-vulkan-drivers libvulkan1
# rerun.Viewer.spawn looks for the `rerun` CLI on PATH: the one installed beside the interpreter.
export PATH="$(dirname "$py"):$PATH"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
"$py" -m oitrack.cli simulate --scenario rail --duration 20 --seed 1 --imu-rate 250 --out "$tmp/demo" >/dev/null
"$py" -m oitrack.cli view --rig "$tmp/demo/rig.json" --input "$tmp/demo/stream.bin" --save "$tmp/demo.rrd"
mkdir -p "$(dirname "$out")"
"$py" "$here/scripts/screenshot_view.py" "$tmp/demo.rrd" "$out" --time 12 2> "$tmp/viewer.log" \
  || { cat "$tmp/viewer.log" >&2; exit 1; }
