#!/usr/bin/env bash
# The whole test suite, as CI runs it: set-up with what the tests need besides the main job's
# (Blender and the glTF validator; idempotent, seconds when done), formatting, lints, then every
# test. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

bash scripts/setup.sh --tests
echo "test.sh: cargo fmt --check"
cargo fmt --check
echo "test.sh: cargo clippy --all-targets -- -D warnings"
cargo clippy --locked --all-targets -- -D warnings
echo "test.sh: cargo test"
cargo test --locked
echo "test.sh: python tests of the data scripts"
for t in scripts/tests/test_*.py; do
  .local/venv/bin/python "$t"
done
