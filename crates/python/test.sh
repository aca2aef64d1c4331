#!/usr/bin/env bash
# Builds the `lanekeep` Python package into a virtualenv and runs its pytest suite.
#
#   crates/python/test.sh [PYTEST ARGS...]
#
# The virtualenv is target/python-venv (or $LANEKEEP_PY_VENV): maturin, gymnasium, numpy
# and pytest from PyPI (requirements-test.txt), never the project's own dependencies.
# The tests compare the package against the `lanekeep` command line, built here too.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
venv=${LANEKEEP_PY_VENV:-$root/target/python-venv}
python=${PYTHON:-python3}

if [[ ! -x "$venv/bin/python" ]]; then
  echo "== $python -m venv $venv"
  "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements-test.txt"

echo "== cargo build --bin lanekeep"
(cd "$root" && cargo build --locked --quiet --bin lanekeep)

echo "== maturin develop (crates/python)"
(cd "$here" && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" maturin develop --locked --quiet)

echo "== pytest crates/python/tests"
cd "$root"
# Mesa's Vulkan device-select layer complains about XDG_RUNTIME_DIR on headless machines.
NODEVICE_SELECT=1 LANEKEEP_BIN="$root/target/debug/lanekeep" \
  "$venv/bin/python" -m pytest "$here/tests" -q -p no:cacheprovider "$@"
