#!/usr/bin/env bash
# polylight against Mitsuba 3 on scenes/blocker.toml (Lambertian floor and
# blocker under a quad light, penumbra; no external data), in one command:
#
#   scripts/test_mitsuba.sh
#
# 1. the CLI (cargo build --release --locked -p polylight);
# 2. scripts/vs_mitsuba.py --agree, in its own pinned virtualenv
#    (${POLYLIGHT_CI_CACHE:-$HOME/.cache/polylight-ci}/mitsuba-venv, made once
#    from scripts/requirements-mitsuba.txt): the BSDF ports (every material
#    type; MERL only with ../shared/data) against `polylight brdf eval` and
#    the camera, then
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
skip_or() {
  if [ "$1" -eq 77 ]; then
    echo "SKIP: Mitsuba 3 comparison not run here (see the message above)"
    exit 0
  fi
  [ "$1" -eq 0 ] || exit "$1"
}
# Every material type with a Mitsuba port (GGX with Schlick and conductor
# Fresnel, two Ngan et al. fits, a MERL table), on the blocker's meshes.
sed -e "s|^file = \"|file = \"$PWD/scenes/|" scenes/blocker.toml > "$out/materials.toml"
cat >> "$out/materials.toml" <<'TOML'

[materials.ggx_schlick]
type = "ggx"
roughness = 0.3
specular = [0.9, 0.5, 0.2]

[materials.ggx_conductor]
type = "ggx"
roughness = 0.15
eta = [0.2, 0.9, 1.1]
k = [3.9, 2.4, 2.2]

[materials.fruitwood]
type = "fruitwood"

[materials.gold]
type = "ngan"
fit = "gold-metallic-paint"
TOML
# MERL tables (nearest lookup) when the shared data is there.
merl="$PWD/../shared/data/brdf/gold-metallic-paint.nbrdf.binary.gz"
if [ -f "$merl" ]; then
  printf '\n[materials.merl]\ntype = "merl"\nfile = "%s"\n' "$merl" >> "$out/materials.toml"
else
  echo "note: $merl absent: the MERL port is not checked"
fi
echo "== scripts/vs_mitsuba.py --checks-only (BSDF ports vs polylight brdf eval)"
status=0
python3 scripts/vs_mitsuba.py "$out/materials.toml" --checks-only -o "$out/checks" || status=$?
skip_or "$status"
echo "== scripts/vs_mitsuba.py scenes/blocker.toml --agree"
python3 scripts/vs_mitsuba.py scenes/blocker.toml --agree --ref-spp 1024 --agree-mi-spp 1024 -o "$out/agree" || status=$?
skip_or "$status"
