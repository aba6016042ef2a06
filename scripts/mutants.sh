#!/usr/bin/env bash
# Mutation testing of the model files with cargo-mutants (docs/mutation-testing.md).
#
#   scripts/mutants.sh                       # every file listed below
#   scripts/mutants.sh crates/measurements/src/odometer.rs   # one file
#
# Needs `cargo install cargo-mutants`. Runs in place (the worktree's files are mutated and
# restored one at a time: do not edit or commit while it runs), one job, at the lowest CPU
# priority, with the `mutants` cargo profile (opt-level 1 for the workspace crates). Each
# mutant is tested by the tests of the package that owns the file (`cargo test --tests`,
# doctests left out for speed). Results: mutants.out/ (outcomes.json, caught.txt, missed.txt,
# unviable.txt, timeout.txt).
set -euo pipefail
cd "$(dirname "$0")/.."

FILES=(
  crates/measurements/src/*.rs
  crates/ins-models/src/process.rs
  crates/ins-models/src/mechanization.rs
  crates/ins-models/src/earth.rs
  crates/ins-models/src/rotation.rs
  crates/estimator-core/src/ekf.rs
  crates/estimator-core/src/filter.rs
  crates/estimator-core/src/chi2.rs
  crates/estimator-core/src/sparse_predict.rs
)
if [ "$#" -gt 0 ]; then
  FILES=("$@")
fi

args=()
for f in "${FILES[@]}"; do
  args+=(--file "$f")
done

exec nice -n 19 cargo mutants --workspace --in-place --profile mutants --no-shuffle \
  "${args[@]}" -- --tests
