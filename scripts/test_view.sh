#!/usr/bin/env sh
# The viewer's browser test: Debian Chromium (installed with apt-get if
# missing; without it the browser part is skipped with a notice, exit 0),
# npm ci of web/ (pinned by web/package-lock.json, cache
# ~/.cache/polylight-ci/npm), vite build, the release binary, then
# web/tests/browser.mjs (canvas vs `polylight render`, light drag moves the
# shadow, Shift-drag and orbit with mouse events settle on the render; a
# two-light scene keeps both lights when a mouse drag moves one,
# reconnects after a server restart, refuses a foreign binary version).
# Screenshots: out/test_view/. The server's Rust tests are
# `cargo test -p polylight-view`.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
chromium=${CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$chromium" ]; then
    echo "notice: $chromium is missing; trying apt-get install -y chromium"
    sudo_cmd=""
    if [ "$(id -u)" != 0 ]; then
        if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo_cmd="sudo -n"; fi
    fi
    if [ "$(id -u)" = 0 ] || [ -n "$sudo_cmd" ]; then
        $sudo_cmd apt-get update -qq >/dev/null 2>&1 || true
        DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq chromium >/dev/null 2>&1 || true
    fi
    if [ ! -x "$chromium" ]; then
        echo "notice: Chromium could not be installed (no root/sudo or no apt); SKIPPING the viewer's browser test"
        exit 0
    fi
fi
command -v npm >/dev/null 2>&1 || { echo "notice: npm is missing; SKIPPING the viewer's browser test"; exit 0; }
(cd web && npm ci --cache "${HOME}/.cache/polylight-ci/npm" --no-audit --no-fund --loglevel=error && npm run build --silent)
cargo build --release --locked -p polylight
CHROMIUM="$chromium" node web/tests/browser.mjs
