#!/usr/bin/env bash
# The Python bindings' tests (python/tests), in one command:
#
#   scripts/test_python.sh            [extra pytest arguments]
#
# 1. a virtualenv in ${POLYLIGHT_CI_CACHE:-$HOME/.cache/polylight-ci}/venv,
#    made once and reused, with the exact pins of python/requirements-test.txt;
# 2. the CLI the tests compare against (cargo build --release --locked -p polylight);
# 3. the bindings: clippy with their feature on (the workspace lint builds them
#    without it), then `pip install .` (maturin, release, into the venv);
# 4. pytest python/tests.
#
# Needs python3 (≥ 3.10 for the pinned dask, with venv) and cargo; exits non-zero on any failure.
# Set PYTHON to choose the interpreter, CARGO_BUILD_JOBS to limit the build.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
cache="${POLYLIGHT_CI_CACHE:-$HOME/.cache/polylight-ci}"
venv="$cache/venv"
python="${PYTHON:-python3}"

echo "== Python: virtualenv $venv"
if ! "$venv/bin/python" -c 'import sys; assert sys.version_info >= (3, 10)' 2>/dev/null; then
  rm -rf "$venv"
  mkdir -p "$cache"
  "$python" -m venv "$venv"
fi
# maturin runs from the venv (pip install --no-build-isolation below).
export PATH="$venv/bin:$PATH"
pip_install() { "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@"; }
pip_install -r python/requirements-test.txt
"$venv/bin/python" --version

echo "== cargo build --release --locked -p polylight (the CLI the tests compare against)"
cargo build --release --locked -p polylight

echo "== cargo clippy -p polylight-py --features python"
cargo clippy -p polylight-py --features python --all-targets --locked -- -D warnings

echo "== pip install . (the polylight package: maturin, release)"
# No build isolation: the pinned maturin of the venv builds it, nothing else is fetched.
pip_install --no-build-isolation --no-deps --force-reinstall .

echo "== pytest python/tests"
cd "$root/python/tests"
POLYLIGHT_CLI="$root/target/release/polylight" "$venv/bin/python" -m pytest -q -p no:cacheprovider "$@" .
