#!/usr/bin/env bash
# Mutation testing of the model files with cargo-mutants (docs/mutation-testing.md).
#
#   scripts/mutants.sh                                        # every file listed below (hours)
#   scripts/mutants.sh crates/measurements/src/odometer.rs    # one file
#   MUTANTS_OUT=/tmp/mut-odo scripts/mutants.sh crates/measurements/src/odometer.rs
#
# Needs `cargo install cargo-mutants`. Runs in place (the worktree's files are mutated and
# restored one at a time: do not edit, build or commit in the tree while it runs), one job.
# Build settings (what made the stop-22 measurement affordable on a loaded 2-core machine):
# the `release` profile, so that every dependency (nalgebra, serde, proptest, …) is reused from
# an ordinary `cargo build --release` / `cargo test --release -p <pkg>`, with the package that
# owns the mutated files alone overridden to opt-level 0, no debug info, incremental (a
# `measurements` mutant: ≈ 15 s build + 15 s tests instead of ≈ 90 s + 2 s at opt-level 1).
# Each mutant is tested by the tests of the package that owns the file (`cargo test --tests`:
# unit and integration tests, no doctests). Proptest failures of mutants are not persisted
# (no `proptest-regressions/` files appear in the tree).
# Results: $MUTANTS_OUT/mutants.out/ (outcomes.json, caught.txt, missed.txt, unviable.txt,
# timeout.txt); default ./mutants.out (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."

FILES=(
  crates/measurements/src/*.rs
  crates/measurements/src/decorators/*.rs
  crates/ins-models/src/process.rs
  crates/ins-models/src/mechanization.rs
  crates/ins-models/src/earth.rs
  crates/ins-models/src/rotation.rs
  crates/estimator-core/src/ekf.rs
  crates/estimator-core/src/filter.rs
  crates/estimator-core/src/filter/dynamic.rs
  crates/estimator-core/src/chi2.rs
  crates/estimator-core/src/sparse_predict.rs
)
if [ "$#" -gt 0 ]; then
  FILES=("$@")
fi

args=()
declare -A packages=()
for f in "${FILES[@]}"; do
  args+=(--file "$f")
  case "$f" in
    crates/*/src/*) dir=${f#crates/}; packages[${dir%%/*}]=1 ;;
    *) echo "mutants.sh: $f is not under crates/<package>/src" >&2; exit 2 ;;
  esac
done
for p in "${!packages[@]}"; do
  for kv in opt-level=0 debug=false incremental=true; do
    args+=("-C=--config=profile.release.package.$p.$kv")
  done
done

export PROPTEST_DISABLE_FAILURE_PERSISTENCE=1
exec nice -n 10 cargo mutants --workspace --in-place --no-shuffle --profile release \
  --timeout "${MUTANTS_TIMEOUT_S:-180}" --build-timeout 900 -o "${MUTANTS_OUT:-.}" \
  "${args[@]}" -- --tests
