#!/usr/bin/env bash
# Every test suite of the repository, in one command (the README's test
# command; .ci/run calls it after the format, lint and doc checks).
#
#   scripts/test.sh            all suites
#
# Rust: the whole workspace (unit, integration and doc tests). Tests that need
# the Stanford data (or MERL files) print a notice and skip when it is absent.
# Python: the bindings' tests (scripts/test_python.sh: a cached virtualenv with
# pinned packages, `pip install .`, pytest python/tests).
# Mitsuba 3: polylight against an independent renderer on the blocker scene
# (scripts/test_mitsuba.sh; skips with a notice when Mitsuba or libLLVM 19
# cannot be installed).
# Browser: the viewer in headless Chromium (scripts/test_view.sh: apt-get
# install chromium when missing, npm ci of web/, vite build, the page against
# `polylight render`); the viewer server's own tests are in the Rust suite.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== docs/results.md is generated from docs/results.json"
python3 scripts/results.py --check
echo "== Rust: cargo test --workspace"
cargo test --workspace --locked
scripts/test_python.sh
scripts/test_mitsuba.sh
scripts/test_view.sh
