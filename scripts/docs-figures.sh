#!/usr/bin/env bash
# Regenerates the pictures in docs/figures/ (docs/figures.md): one figure of each kind, from the
# release build and headless Chromium (Debian's `chromium`; PAMEXO_CHROMIUM names another).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p pamexo
bin="$(realpath target/release/pamexo)"
browser="${PAMEXO_CHROMIUM:-chromium}"
out="$(realpath docs/figures)"
mkdir -p "$out"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
shot() { # page#hash, picture, width, height
    "$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
        --user-data-dir="$work/profile" --virtual-time-budget=5000 \
        --window-size="$3,$4" --screenshot="$2" "file://$work/$1" 2>/dev/null
}
"$bin" simulate wrist-paper --out a.csv --plot sim >/dev/null 2>&1
"$bin" simulate wrist-paper --set valves.discharge_effective_area_mm2=0.5 --out b.csv >/dev/null 2>&1
"$bin" plot b.csv --compare a.csv --out cmp >/dev/null
"$bin" session example --out s >/dev/null 2>&1 || true
"$bin" plan --out plans.json >/dev/null 2>&1
"$bin" sweep "$OLDPWD/examples/sweeps/wrist-stiffness-grid.toml" --out sw.csv --report sw >/dev/null 2>&1
"$bin" reproduce --out rep --no-evidence >/dev/null 2>&1
cp sim/angles.png "$out/trace-angles.png"
cp sim/valves.png "$out/trace-valves.png"
cp cmp/pressures.png "$out/compare-pressures.png"
cp sw/influence-max-p-fe-ext-bar-abs.png "$out/sweep-influence.png"
cp rep/fig19.png "$out/reproduction-fig19.png"
shot "sim/index.html#t=0.8&only=wrist" "$out/wrist.png" 1000 400
shot "s/report.html#t=12.1" "$out/session-report.png" 1200 1900
shot "plans.html#t=0.6" "$out/plan.png" 1200 1500
ls -la "$out"
