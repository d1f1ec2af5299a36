#!/usr/bin/env bash
# Fuzz every file reader for a fixed budget each (docs/fuzzing.md).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     # default: 30 s for each target
#
# Targets: the file readers ply obj merl exr; the scene TOML (scene); the
# cache container and payloads (cache, bspvt, brdfsh); spherical polygons
# (polygon) and the CLI's vertex lists for them (vertices), lights (light)
# and the viewer's client messages (view).
#
# Builds the cargo-fuzz targets in fuzz/ (nightly, libFuzzer + AddressSanitizer)
# and runs them one at a time, each as one libFuzzer process (one job, one
# worker: libFuzzer's `-jobs=1 -workers=1` would only add a supervising
# parent and move the log to ./fuzz-0.log), starting from the checked-in
# seeds in fuzz/corpus/<target>/ (never modified: new inputs go to the
# git-ignored fuzz/corpus-work/<target>/). Exits non-zero if any target
# finds a crash, hang (>10 s), memory blow-up (>2048 MB RSS, or one
# allocation >512 MB) or leak; the input is saved under fuzz/artifacts/<target>/.
# If the nightly toolchain or cargo-fuzz cannot be installed it prints a
# notice and exits 0 (fuzzing is then skipped, not failed). FUZZ_TARGET_DIR
# moves the build products (CI keeps them in its cache). FUZZ_SEED fixes
# libFuzzer's random seed (CI sets it, so its short run mutates the same
# way every time and a new finding there reproduces; unset, every run
# explores differently, which is what long local runs are for).
set -euo pipefail

secs=${1:-30}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(ply obj merl exr scene cache bspvt brdfsh polygon light view vertices)
root=$(cd "$(dirname "$0")/.." && pwd)
export CARGO_BUILD_JOBS=${CARGO_BUILD_JOBS:-1}

skip() {
  echo "notice: $1; skipping fuzzing (scripts/fuzz.sh)"
  exit 0
}

if ! cargo +nightly --version >/dev/null 2>&1; then
  command -v rustup >/dev/null 2>&1 || skip "no rustup to install the nightly toolchain"
  rustup toolchain install nightly --profile minimal >/dev/null 2>&1 || skip "the nightly toolchain cannot be installed"
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  cargo install --locked cargo-fuzz >/dev/null 2>&1 || skip "cargo-fuzz cannot be installed"
fi

cd "$root"
tdir=()
[ -z "${FUZZ_TARGET_DIR:-}" ] || tdir=(--target-dir "$FUZZ_TARGET_DIR")
seed=()
[ -z "${FUZZ_SEED:-}" ] || seed=(-seed="$FUZZ_SEED")
cargo +nightly fuzz build "${tdir[@]}"

# Per-target options: a dictionary where one helps, and a maximum input
# length that fits the seeds (the MERL seed is a 51 KB gzip; the cache and
# BSPVT seeds are a few KB; polygon/light inputs are 24 bytes a vertex).
opts_for() {
  case "$1" in
    ply) echo "-dict=fuzz/dict/ply.dict -max_len=16384" ;;
    obj) echo "-dict=fuzz/dict/obj.dict -max_len=16384" ;;
    merl) echo "-max_len=65536" ;;
    exr) echo "-dict=fuzz/dict/exr.dict -max_len=65536" ;;
    scene) echo "-dict=fuzz/dict/scene.dict -max_len=16384" ;;
    cache) echo "-dict=fuzz/dict/cache.dict -max_len=32768" ;;
    bspvt) echo "-dict=fuzz/dict/bspvt.dict -max_len=32768" ;;
    brdfsh) echo "-max_len=8192" ;;
    polygon) echo "-max_len=4096" ;;
    light) echo "-max_len=8192" ;;
    view) echo "-dict=fuzz/dict/view.dict -max_len=8192" ;;
    vertices) echo "-dict=fuzz/dict/vertices.dict -max_len=4096" ;;
    *) echo "unknown fuzz target $1" >&2; exit 2 ;;
  esac
}

failed=()
for t in "${targets[@]}"; do
  work="fuzz/corpus-work/$t"
  mkdir -p "$work" "fuzz/artifacts/$t"
  echo "== fuzz $t for ${secs}s"
  # shellcheck disable=SC2046
  if ! cargo +nightly fuzz run "${tdir[@]}" "$t" "$work" "fuzz/corpus/$t" -- \
    $(opts_for "$t") "${seed[@]}" -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 \
    -print_final_stats=1 2>"fuzz/artifacts/$t/log.txt"; then
    failed+=("$t")
    tail -n 40 "fuzz/artifacts/$t/log.txt"
  else
    grep -E '^(#[0-9]+.*DONE|stat::number_of_executed_units|stat::peak_rss_mb)' "fuzz/artifacts/$t/log.txt" || true
  fi
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzzing found problems in: ${failed[*]} (inputs under fuzz/artifacts/)" >&2
  exit 1
fi
echo "fuzzing: ${#targets[@]} targets, ${secs}s each, no crash"
