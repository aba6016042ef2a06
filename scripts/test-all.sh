#!/usr/bin/env bash
# The whole test suite, one command: the Rust workspace (release), then the Python package
# (scripts/test-python.sh: wheel into a virtual environment, pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --release
scripts/test-python.sh
