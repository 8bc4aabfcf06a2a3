#!/usr/bin/env bash
# The whole test suite, on a fresh machine with only the Rust toolchain, Python 3 and gcc.
# Installs what the tests need (Debian's OctoMap library and tools; Open3D, grpcio-tools,
# grpcurl, the Zenoh binding, onnx and the ONNX Runtime, rosbags and mcap for ROS 2 bags,
# Playwright to drive Debian's Chromium for the viewer, in a venv the project ignores),
# then checks formatting and
# lints, builds, and runs every test.
# CI (.ci/run) calls exactly this. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== test dependencies"
need_apt=()
command -v convert_octree >/dev/null || need_apt+=(octomap-tools)
[ -f /usr/include/octomap/octomap.h ] || need_apt+=(liboctomap-dev)
command -v g++ >/dev/null || need_apt+=(g++)
ldconfig -p | grep -q 'libusb-1.0.so.0 ' || need_apt+=(libusb-1.0-0) # Open3D loads it
command -v chromium >/dev/null || need_apt+=(chromium) # the viewer's test, headless
if [ ${#need_apt[@]} -gt 0 ]; then
  SUDO=$([ "$(id -u)" -eq 0 ] && echo "" || echo sudo)
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
# Installed again whenever the requirements change (the venv keeps the list it has).
if ! cmp -s tests/python/requirements.txt .venv/requirements.installed; then
  .venv/bin/pip install -q -r tests/python/requirements.txt
  cp tests/python/requirements.txt .venv/requirements.installed
fi
export SEAMAP_PYTHON="$PWD/.venv/bin/python"
# ONNX Runtime for server-side segmentation, from the pinned PyPI wheel (its
# libonnxruntime.so, loaded at run time by the server and the tests).
ORT_DYLIB_PATH="$(.venv/bin/python -c 'import onnxruntime, pathlib; print(next((pathlib.Path(onnxruntime.__file__).parent / "capi").glob("libonnxruntime.so.*")))')"
export ORT_DYLIB_PATH

# A clean build gains nothing from incremental caches, and they would double its size on
# disk (several GiB), which a shared build machine may not have.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

echo "== rustfmt"
cargo fmt --all -- --check

echo "== clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== build"
cargo build --workspace --locked

echo "== tests"
cargo test --workspace --locked
