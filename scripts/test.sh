#!/usr/bin/env bash
# The full test suite: installs what the tests need (Mesa lavapipe, the MakeHuman data, the glTF
# validator, pycocotools, libtorch), checks formatting and lints with and without the `train`
# feature, and runs every test with it.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test
scripts/setup-torch.sh
cargo fmt --all --check
# Without `train` the libtorch crate is left out: everything else must build and lint on its own.
cargo clippy --workspace --exclude dihgen-train --all-targets --locked -- -D warnings
cargo clippy --workspace --all-targets --locked --features train -- -D warnings
cargo test --workspace --all-targets --locked --features train
