#!/usr/bin/env bash
# Every test of pamexo: the Rust workspace (cargo test), the Python package (pytest, with a
# local two-CPU Ray cluster), the FMU under FMPy, the therapist's console end to end in
# headless Chromium (Playwright for Python, driving Debian's chromium), and the notebooks in
# examples/ (nbmake).
# The Python side goes into the virtual environment .venv (created when missing; override
# with PAMEXO_VENV), where the package is built from source by maturin.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$(realpath -m "${PAMEXO_VENV:-.venv}")"

echo "== Rust tests"
cargo test --workspace --release "$@"
# the program and the FMU's binary, for the FMPy checks
cargo build --release -p pamexo -p pamexo-fmu "$@"

echo "== Python package (build and install into $venv)"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "./crates/pamexo-py[test,ray,notebooks]" "fmpy>=0.3.20" "playwright>=1.40"

echo "== Python tests"
"$venv/bin/python" -m pytest -q crates/pamexo-py/tests

echo "== the FMU under FMPy"
PAMEXO_BIN="$(realpath -m "${CARGO_TARGET_DIR:-target}")/release/pamexo" "$venv/bin/python" -m pytest -q crates/pamexo-fmu/tests

echo "== the console in Chromium (Playwright; screenshots in target/console-screenshots)"
PAMEXO_BIN="$(realpath -m "${CARGO_TARGET_DIR:-target}")/release/pamexo" "$venv/bin/python" -m pytest -q crates/pamexo/tests/console

echo "== notebooks"
(cd examples && "$venv/bin/python" -m pytest -q --nbmake ./*.ipynb)
echo "all tests passed"
