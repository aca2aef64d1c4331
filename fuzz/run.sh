#!/usr/bin/env bash
# Runs every cargo-fuzz target for SECONDS each (default 30): the track, config, sweep,
# dataset manifest and checkpoint parsers. A panic, an abort, a leak of the RSS limit or a
# single allocation above the malloc limit is a failure; libFuzzer leaves the input that caused
# it in fuzz/artifacts/TARGET/ and this script exits non-zero.
#
#   fuzz/run.sh            # 30 s per target (what CI runs)
#   fuzz/run.sh 600        # longer, when hunting
#
# Seeds: the repository's own tracks and presets, and fuzz/seeds/TARGET/ for the binary
# formats; what a run learns goes to a scratch corpus under fuzz/target/, never into the
# repository.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-30}
targets=(track config sweep manifest checkpoint)
declare -A seeds=(
  [track]="../tracks ../tracks/extrapolation ../tests/fixtures"
  [config]="../assets/experiments"
  [sweep]="../assets/sweeps"
  [manifest]="seeds/manifest"
  [checkpoint]="seeds/checkpoint"
)
# The build `cargo fuzz build --sanitizer none --release` makes, without installing
# cargo-fuzz (compiling it from source was minutes of every CI run): libFuzzer's
# coverage instrumentation (SanitizerCoverage: inline 8-bit counters, the PC table,
# compare tracing, stack depth) and `--cfg fuzzing`, all stable flags. The explicit
# host target keeps them off build scripts and proc macros, as cargo-fuzz does.
triple=$(rustc -vV | sed -n 's/^host: //p')
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares -Cllvm-args=-sanitizer-coverage-stack-depth \
--cfg fuzzing"
echo "== cargo build (fuzz targets: ${targets[*]})"
cargo build --release --locked --target "$triple" --bins
bin=target/$triple/release
scratch=target/corpus
status=0
for t in "${targets[@]}"; do
  mkdir -p "$scratch/$t" "artifacts/$t"
  echo "== fuzz $t for ${secs} s"
  log="$scratch/$t.log"
  # shellcheck disable=SC2086 # the seed folders are words
  if ! "$bin/$t" -artifact_prefix="artifacts/$t/" -max_total_time="$secs" -rss_limit_mb=2048 \
      -malloc_limit_mb=1024 -max_len=65536 -timeout=10 -print_final_stats=1 \
      "$scratch/$t" ${seeds[$t]} >"$log" 2>&1; then
    tail -40 "$log" >&2
    echo "fuzz target $t failed; the input is in fuzz/artifacts/$t/" >&2
    status=1
  else
    grep -E "^stat::(number_of_executed_units|peak_rss_mb)|^#[0-9]+ +DONE" "$log" || true
  fi
done
exit "$status"
