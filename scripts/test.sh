#!/usr/bin/env bash
# The full test suite: installs what the tests need, checks formatting and lints, runs all tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test
cargo fmt --check
cargo clippy --all-targets --locked -- -D warnings
cargo test --all-targets --locked
