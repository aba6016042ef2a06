#!/usr/bin/env bash
# The Python package's tests: builds the wheel of crates/navfuse-py (maturin, abi3) into a
# virtual environment and runs pytest on it.
#
#   VENV   the virtual environment (default: .venv of the repository; created if missing)
#
# The wheel is built with the workspace's release profile into the workspace's target folder,
# with the features the workspace tests switch on in shared dependencies
# (`workspace-features`): after `cargo test --workspace --release` only pyo3 and navfuse-py
# are compiled.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${VENV:-.venv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
if ! "$PY" -c "import maturin, numpy, pandas, pytest" 2>/dev/null; then
    "$PY" -m pip install --quiet --disable-pip-version-check "maturin>=1.8,<2" numpy pandas pytest
fi
export PATH="$PWD/$VENV/bin:$PATH"
MATURIN_PEP517_ARGS="--features workspace-features" \
    "$PY" -m pip install --quiet --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps \
    ./crates/navfuse-py
NAVFUSE_BIN="$PWD/target/release/navfuse" "$PY" -m pytest -q crates/navfuse-py/tests
