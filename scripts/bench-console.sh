#!/usr/bin/env bash
# The console's bench in Chromium (crates/pamexo-console/benches/browser.py): operator_lost
# trips, the page's heartbeat gaps and the emergency stop as a therapist's page gets them, under
# busy processes and with watching tabs. Arguments go to the bench (--sessions, --hogs,
# --watchers; defaults 50, 2, 2). Uses the virtual environment of scripts/test-all.sh (.venv, or
# PAMEXO_VENV) and the release program (built here when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$(realpath -m "${PAMEXO_VENV:-.venv}")"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet "playwright>=1.40"
export PAMEXO_BIN="${PAMEXO_BIN:-${CARGO_TARGET_DIR:-target}/release/pamexo}"
if [ ! -x "$PAMEXO_BIN" ]; then
    cargo build --release -p pamexo
fi
exec "$venv/bin/python" crates/pamexo-console/benches/browser.py "$@"
