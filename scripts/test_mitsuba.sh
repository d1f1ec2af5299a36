#!/usr/bin/env bash
# polylight against Mitsuba 3 on scenes/blocker.toml (Lambertian floor and
# blocker under a quad light, penumbra; no external data), in one command:
#
#   scripts/test_mitsuba.sh
#
# 1. the CLI (cargo build --release --locked -p polylight);
# 2. scripts/vs_mitsuba.py --agree, in its own pinned virtualenv
#    (${POLYLIGHT_CI_CACHE:-$HOME/.cache/polylight-ci}/mitsuba-venv, made once
#    from scripts/requirements-mitsuba.txt): the BSDF and camera checks, then
#    polylight's reference (1024 spp) and Mitsuba (1024 spp), two seeds each,
#    box filter, one thread; passes when their relative RMSE is at most
#    AGREE_FACTOR (1.5) × √(σ_pl² + σ_mi²), the noise of the two means.
#
# Skips (prints a notice, exits 0) when Mitsuba cannot be installed or
# libLLVM 19 is missing (apt-get install libllvm19). About 15 s once built.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo build --release --locked -p polylight"
cargo build --release --locked -p polylight
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "== scripts/vs_mitsuba.py scenes/blocker.toml --agree"
status=0
python3 scripts/vs_mitsuba.py scenes/blocker.toml --agree --ref-spp 1024 --agree-mi-spp 1024 -o "$out" || status=$?
if [ "$status" -eq 77 ]; then
  echo "SKIP: Mitsuba 3 comparison not run here (see the message above)"
  exit 0
fi
exit "$status"
