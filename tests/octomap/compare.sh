#!/usr/bin/env bash
# Times seamap's backends and the real OctoMap library on one KFC1 file, in one run:
#   bash tests/octomap/compare.sh FILE.kfc
# (make one with `cargo run --release -p seamap-client -- fuse --kfc FILE.kfc`). Needs
# Debian's liboctomap-dev and g++ (tests/run-all.sh installs them).
set -euo pipefail
cd "$(dirname "$0")/../.."
file=${1:?usage: compare.sh FILE.kfc}
mkdir -p target/octomap-tools
g++ -O2 -std=c++17 -o target/octomap-tools/kfc_octomap tests/octomap/kfc_octomap.cpp -loctomap -loctomath
cargo build --release -q -p seamap-client
for backend in gpc gp logodds; do
  printf '%-8s ' "$backend"; ./target/release/seamap map "$file" --backend "$backend"
done
printf '%-8s ' octomap; ./target/octomap-tools/kfc_octomap "$file"
