#!/usr/bin/env bash
# Checks that the packages built on their own after `cargo test --workspace` (the
# `lanekeep` binary, built by crates/python/test.sh, the Python module, built by
# maturin, and the fuzz targets, built by fuzz/run.sh) resolve every dependency with the
# features the workspace's test build has.
# Where one does not, cargo rebuilds that dependency and everything above it (candle,
# wgpu: minutes on 2 cores). The fix is a feature-parity entry in the package's
# [dependencies]; this script names what differs.
set -euo pipefail
cd "$(dirname "$0")/.."
features() {
  cargo tree --locked --quiet --prefix none -f '{p} [{f}]' "$@" | sed 's/ (\*)$//' | sort -u
}
workspace=$(features --workspace -e normal,build,dev)
status=0
for p in lanekeep lanekeep-python lanekeep-fuzz; do
  differs=$(comm -13 <(printf '%s\n' "$workspace") <(features -p "$p" -e normal,build))
  if [[ -n "$differs" ]]; then
    echo "$p built alone resolves these dependencies with other features than the workspace's test build (add them to its [dependencies] with the workspace's features):" >&2
    sed 's/^/  /' <<<"$differs" >&2
    status=1
  fi
done
exit "$status"
