#!/usr/bin/env bash
# The full test suite: installs what the tests need (Mesa lavapipe, the MakeHuman data, the glTF
# validator, pycocotools, libtorch), checks formatting and lints with and without the `train`
# feature, and runs every test with it.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test
scripts/setup-torch.sh
cargo fmt --check
cargo clippy --all-targets --locked -- -D warnings
cargo clippy --all-targets --locked --features train -- -D warnings
cargo test --all-targets --locked --features train
