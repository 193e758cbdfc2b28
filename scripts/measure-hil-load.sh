#!/usr/bin/env bash
# Sessions over loopback Modbus/TCP against the device simulator, counted by how they end, in
# three conditions: a quiet machine, two CPU-bound processes beside them, and 0.1 ms of latency
# per answer. The figures of docs/hardware.md ("On a loaded host") come from this script.
#
#   scripts/measure-hil-load.sh [SESSIONS] [DEVICE]      (default 20, the example device)
#
# Needs a release build (cargo build --release -p pamexo). Only 127.0.0.1 is used.
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-20}"
device="${2:-example}"
bin="$PWD/target/release/pamexo"
work="$(mktemp -d)"
trap 'rm -rf "$work"; kill $(jobs -p) 2>/dev/null || true' EXIT
# the hardware tests' short protocol
cp crates/pamexo/tests/data/short-session.toml "$work/short.toml"

# one session against a fresh simulator; prints "EXIT TRIP_KIND"
one() {
    local extra=("$@") port=$((20000 + RANDOM % 20000))
    "$bin" device-sim --protocol "$work/short.toml" --device "$device" --listen "127.0.0.1:$port" --duration 30 "${extra[@]}" 2>"$work/sim.log" &
    local sim=$!
    for _ in $(seq 50); do grep -q "listening on" "$work/sim.log" 2>/dev/null && break; sleep 0.05; done
    rm -rf "$work/o"
    local code=0
    "$bin" session "$work/short.toml" --device "$device" --address "127.0.0.1:$port" --out "$work/o" >/dev/null 2>&1 || code=$?
    kill "$sim" 2>/dev/null || true
    wait "$sim" 2>/dev/null || true
    local kind="none"
    if [ -f "$work/o/summary.json" ]; then
        kind=$(python3 -c 'import json,sys; t=json.load(open(sys.argv[1])).get("trip"); print(t["kind"] if t else "none")' "$work/o/summary.json")
    fi
    echo "$code $kind"
}

# N sessions; prints the tally of "exit trip" pairs
tally() {
    local label="$1"
    shift
    for _ in $(seq "$n"); do one "$@"; done | sort | uniq -c | awk -v l="$label" '{printf "%s: %d x exit %s, trip %s\n", l, $1, $2, $3}'
}

tally "quiet"
hog() { while :; do :; done; }
hog & h1=$!
hog & h2=$!
tally "two CPU hogs"
kill "$h1" "$h2"
tally "0.1 ms latency" --latency-ms 0.1
