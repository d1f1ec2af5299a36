#!/usr/bin/env sh
# `polylight view` on a fresh machine: fetch the dragon (the default scene's
# mesh, as scripts/paper.sh does), install the page's pinned npm packages
# (npm ci: web/package-lock.json), build the page (vite, into web/dist), build
# polylight in release mode and start the viewer. Extra arguments go to
# `polylight view` (e.g. a scene file, --port 8001, --brdf-dir DIR, --no-open).
# A missing or stale visibility cache is built by the server (progress in the
# page), the same file `polylight precompute` writes.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
scene_given=no
for a in "$@"; do
    case "$a" in
        -*) ;;
        *) scene_given=yes ;;
    esac
done
if [ "$scene_given" = no ]; then
    sh scripts/fetch_assets.sh
fi
command -v npm >/dev/null 2>&1 || { echo "error: npm is needed to build the page (web/)" >&2; exit 1; }
(cd web && npm ci --cache "${HOME}/.cache/polylight-ci/npm" --no-audit --no-fund --loglevel=error && npm run build --silent)
cargo build --release --locked -p polylight
exec target/release/polylight view --web-dir web/dist "$@"
