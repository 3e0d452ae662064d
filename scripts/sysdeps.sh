#!/usr/bin/env bash
# Installs the Debian 12 packages the C++ build and the firmware need, or says how to.
#   scripts/sysdeps.sh [PACKAGE...]   (packages given: those instead; scripts/screenshot_view.sh)
set -euo pipefail
pkgs=(clang libeigen3-dev libopencv-calib3d-dev libopencv-imgcodecs-dev libgtest-dev
      libbenchmark-dev nlohmann-json3-dev libopenigtlink-dev pkg-config
      gcc-avr avr-libc binutils-avr simavr libsimavr-dev)   # the last line: firmware/ and its HIL
[ $# -gt 0 ] && pkgs=("$@")
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ]; then
  echo "oitrack: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  echo "oitrack: missing system packages; run:" >&2
  echo "  sudo apt-get install -y ${missing[*]}" >&2
  exit 1
fi
