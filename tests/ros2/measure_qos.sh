#!/usr/bin/env bash
# What a ROS 2 publisher's QoS does when seamap falls behind, through rmw_zenoh's router
# as a robot runs it (docs/ros2.md, "When seamap falls behind"). A simulated tank pass
# is played as a bag by a node opened with rmw_zenoh's session configuration
# (tests/python/rmw_zenoh_node.py), once per QoS and pace, each into its own session of
# a seamap-server that is a client of the router. For each run it prints the messages
# published, the items seamap received, the samples seamap logged as lost (gaps in
# the publishers' sequence numbers) and how long publishing took.
#
# Usage: tests/ros2/measure_qos.sh [SCENE.toml]   (after `cargo build --workspace`)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=target/debug
python=${SEAMAP_PYTHON:-.venv/bin/python}
scene=${1:-deploy/scenes/tank_single_disk.toml}
work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; [ -n "${KEEP:-}" ] || rm -rf "$work"' EXIT

"$bin/seamap" sim --scene "$scene" --out "$work/pass.smrec" >/dev/null
"$python" tests/python/make_bag.py "$work/pass.smrec" "$work/pass.mcap" >"$work/bag.json"
messages=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["messages"])' "$work/bag.json")
masks=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["topics"]["/rov1/camera/mask"])' "$work/bag.json")
items=$((messages - masks))

port=$("$python" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
router=tcp/127.0.0.1:$port
sleep 1000000 | "$bin/rmw_zenohd" tests/ros2/rmw_zenoh/DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5 "$router" >/dev/null &
sleep 1
"$bin/seamap-server" --ephemeral --grpc-listen 127.0.0.1:0 --http-listen 127.0.0.1:0 \
  --zenoh-mode client --zenoh-connect "$router" --log warn >"$work/server.out" 2>"$work/server.log" &
until grep -q '^grpc listening on' "$work/server.out"; do sleep 0.2; done
grpc=http://$(sed -n 's/^grpc listening on //p' "$work/server.out")

export ZENOH_SESSION_CONFIG_URI=$PWD/tests/ros2/rmw_zenoh/DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5
printf '%-10s %-6s %9s %9s %9s %6s %9s\n' qos speed messages items received lost seconds
run=0
for case in "keep-last 1" "keep-last 4" "keep-last 0" "keep-all 0"; do
  set -- $case
  run=$((run + 1))
  session=qos-$run
  "$bin/seamap" --server "$grpc" session create --id "$session" >/dev/null
  "$bin/seamap" --server "$grpc" vehicle add --session "$session" --vehicle rov1 \
    --rig deploy/rigs/tank.toml --ros2 tests/ros2/binding.toml >/dev/null
  played=$("$python" tests/python/rmw_zenoh_node.py "$work/pass.mcap" "$router" --qos "$1" --speed "$2")
  seconds=$("$python" -c 'import json,sys; print(round(json.loads(sys.argv[1])["seconds"], 1))' "$played")
  # Received: until the count stops moving for 2 s.
  last=-1
  while :; do
    received=$("$bin/seamap" --server "$grpc" session show "$session" | sed -n 's/.*received=\([0-9]*\).*/\1/p' | head -1)
    [ "$received" = "$last" ] && break
    last=$received
    sleep 2
  done
  # The log's lines, their colour codes taken out.
  lost=$(sed 's/\x1b\[[0-9;]*m//g' "$work/server.log" | { grep "session=\"$session\"" || true; } \
    | sed -n 's/.* lost=\([0-9]*\).*/\1/p' | awk '{s+=$1} END {print s+0}')
  "$bin/seamap" --server "$grpc" session close "$session" >/dev/null
  printf '%-10s %-6s %9s %9s %9s %6s %9s\n' "$1" "${2/#0/max}" "$messages" "$items" "$received" "$lost" "$seconds"
done
