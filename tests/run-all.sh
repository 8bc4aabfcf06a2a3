#!/usr/bin/env bash
# The whole test suite, on a fresh machine with only the Rust toolchain, Python 3 and gcc.
# CI (.ci/run) calls exactly this. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== rustfmt"
rustup component add rustfmt clippy >/dev/null 2>&1 || true
cargo fmt --all -- --check

echo "== clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== build"
cargo build --workspace --locked

echo "== tests"
cargo test --workspace --locked
