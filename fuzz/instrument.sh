#!/usr/bin/env bash
# RUSTC_WRAPPER for fuzz/run.sh: adds libFuzzer's coverage instrumentation (the flags
# `cargo fuzz build --sanitizer none` passes: SanitizerCoverage with inline 8-bit
# counters, the PC table, compare tracing and stack depth, and `--cfg fuzzing`) to
# lanekeep's own crates only, and runs every other rustc call unchanged.
#
# Only a lanekeep crate compiled at opt-level 3 in the dev profile is instrumented: run.sh
# asks for that level for exactly the lanekeep packages, which gives their units their own
# hashes, so these builds never replace the test build's artefacts (opt-level 1), while
# every dependency (candle, wgpu, rapier) is the test build's own, reused as it is.
# Build scripts are never instrumented (they would need libFuzzer to link).
set -euo pipefail
rustc=$1
shift
instrument=0
if [[ ${CARGO_PKG_NAME:-} == lanekeep* && ${CARGO_CRATE_NAME:-} != build_script_* ]]; then
  prev=
  for a in "$@"; do
    if [[ $prev == -C && $a == opt-level=3 ]] || [[ $a == -Copt-level=3 ]]; then
      instrument=1
    fi
    prev=$a
  done
fi
if ((instrument)); then
  exec "$rustc" "$@" -Cpasses=sancov-module \
    -Cllvm-args=-sanitizer-coverage-level=4 \
    -Cllvm-args=-sanitizer-coverage-inline-8bit-counters \
    -Cllvm-args=-sanitizer-coverage-pc-table \
    -Cllvm-args=-sanitizer-coverage-trace-compares \
    -Cllvm-args=-sanitizer-coverage-stack-depth \
    --cfg fuzzing
fi
exec "$rustc" "$@"
