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
# formats; what a run learns goes to a scratch corpus under target/fuzz-corpus/, never
# into the repository. Before fuzzing, each target runs once on every input of
# fuzz/slow/TARGET/ (valid inputs that were once slow to load) with a 5 s timeout: a
# regression fails here for sure, not only when a fuzz run happens upon one. They are
# not seeds: mutating 100 km routes would spend the fuzzing budget on them.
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
# The targets build in the workspace's dev profile, on the dependencies the test build
# (`cargo test --workspace`) has already compiled, so CI compiles no dependency twice;
# only lanekeep's own crates are built again, at opt-level 3 and instrumented by
# instrument.sh (libFuzzer's coverage flags, as `cargo fuzz build --sanitizer none`
# passes them, all stable). Coverage guides the fuzzer through lanekeep's code; the
# dependencies' parsers (toml, serde_json, safetensors) run uninstrumented. cargo-fuzz
# need not be installed (`cargo fuzz run TARGET` builds its own copy with everything
# instrumented, for the host target). Debug assertions and overflow checks stay on, as
# in the tests.
overrides=()
for p in $(cargo tree --locked --quiet -p lanekeep-fuzz -e normal --prefix none -f '{p}' |
    sed -n 's/^\(lanekeep[a-z-]*\) .*/\1/p' | sort -u); do
  overrides+=(--config "profile.dev.package.$p.opt-level=3")
  overrides+=(--config "profile.dev.package.$p.debug=\"line-tables-only\"")
done
echo "== cargo build (fuzz targets: ${targets[*]})"
RUSTC_WRAPPER="$PWD/instrument.sh" cargo build --locked -p lanekeep-fuzz --bins "${overrides[@]}"
bin=../target/debug
scratch=../target/fuzz-corpus
# A target that needs files (the manifest's) writes them under the temporary folder: this
# one, emptied after each target, so no run leaves a folder behind in /tmp.
export TMPDIR="$PWD/$scratch/tmp"
status=0
for t in "${targets[@]}"; do
  rm -rf "$TMPDIR"
  mkdir -p "$scratch/$t" "artifacts/$t" "$TMPDIR"
  if [[ -d "slow/$t" ]]; then
    echo "== $t on the inputs that were once slow (slow/$t/)"
    if ! "$bin/$t" -timeout=5 -rss_limit_mb=2048 -malloc_limit_mb=1024 slow/"$t"/* \
        >"$scratch/$t.slow.log" 2>&1; then
      tail -20 "$scratch/$t.slow.log" >&2
      echo "fuzz target $t: an input of fuzz/slow/$t/ failed or took over 5 s" >&2
      status=1
    else
      grep -E "^Executed" "$scratch/$t.slow.log" || true
    fi
  fi
  echo "== fuzz $t for ${secs} s"
  log="$scratch/$t.log"
  # shellcheck disable=SC2086 # the seed folders are words
  if ! "$bin/$t" -artifact_prefix="artifacts/$t/" -max_total_time="$secs" -rss_limit_mb=2048 \
      -malloc_limit_mb=1024 -max_len=65536 -timeout=10 -print_final_stats=1 \
      "$scratch/$t" ${seeds[$t]} >"$log" 2>&1; then
    tail -40 "$log" >&2
    # Each run draws a fresh seed (a new path through the inputs every CI run); the seed
    # reruns this one, from the same corpus, with -seed=N.
    seed=$(grep -m1 -o 'Seed: [0-9]*' "$log" || echo "Seed: unknown")
    echo "fuzz target $t failed ($seed); the input is in fuzz/artifacts/$t/" >&2
    status=1
  elif ! grep -qE "^INFO: Loaded [0-9]+ modules +\([1-9][0-9]* inline 8-bit counters\)" "$log"; then
    # Without coverage counters libFuzzer still runs, blind, and exits 0: that is a failure
    # of the build (instrument.sh reached none of lanekeep's crates), not a pass.
    head -20 "$log" >&2
    echo "fuzz target $t has no coverage instrumentation (see fuzz/instrument.sh)" >&2
    status=1
  else
    grep -E "^INFO: Loaded [0-9]+ modules|^stat::(number_of_executed_units|peak_rss_mb)|^#[0-9]+ +DONE" "$log" || true
  fi
done
rm -rf "$TMPDIR"
exit "$status"
