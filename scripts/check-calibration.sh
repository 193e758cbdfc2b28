#!/usr/bin/env bash
# Checks that the shipped calibration is the output of its documented command: runs
#   pamexo calibrate --out wrist-paper.toml --report wrist-paper-calibration.json
# in a temporary directory and compares both files byte for byte with the shipped ones
# (crates/pamexo-scenario/presets/wrist-paper.toml, data/wrist-paper-calibration.json).
#
#   scripts/check-calibration.sh           the full default budget (minutes; docs/reproduction.md)
#   scripts/check-calibration.sh --quick   the reduced budget that `cargo test` checks, against
#                                          crates/pamexo/tests/data/calibration-quick.*
#   add --write to replace the compared files with the fresh output instead of comparing
#
# RAYON_NUM_THREADS sets the worker threads; the files do not depend on it.
set -euo pipefail
cd "$(dirname "$0")/.."
quick=0 write=0
for a in "$@"; do
    case "$a" in
        --quick) quick=1 ;;
        --write) write=1 ;;
        *) echo "unknown argument $a (expected --quick, --write)" >&2; exit 2 ;;
    esac
done
cargo build --release --quiet -p pamexo
bin="$(realpath -m "${CARGO_TARGET_DIR:-target}")/release/pamexo"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ "$quick" = 1 ]; then
    # the same arguments as the test `the_reduced_budget_calibration_is_the_checked_in_one`
    (cd "$tmp" && "$bin" calibrate --samples 6 --generations 2 --polish 1 --max-iterations 2 \
        --out quick.toml --report quick.json >/dev/null)
    pairs=("$tmp/quick.toml crates/pamexo/tests/data/calibration-quick.toml"
           "$tmp/quick.json crates/pamexo/tests/data/calibration-quick.json")
else
    (cd "$tmp" && "$bin" calibrate --out wrist-paper.toml --report wrist-paper-calibration.json >/dev/null)
    pairs=("$tmp/wrist-paper.toml crates/pamexo-scenario/presets/wrist-paper.toml"
           "$tmp/wrist-paper-calibration.json data/wrist-paper-calibration.json")
fi
status=0
for p in "${pairs[@]}"; do
    read -r fresh shipped <<<"$p"
    if [ "$write" = 1 ]; then
        cp "$fresh" "$shipped"
        echo "wrote $shipped"
    elif cmp -s "$fresh" "$shipped"; then
        echo "same: $shipped"
    else
        echo "DIFFERS: $shipped (diff below)"
        diff "$shipped" "$fresh" | head -40 || true
        status=1
    fi
done
exit $status
