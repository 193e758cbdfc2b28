#!/usr/bin/env bash
# Every test of pamexo: the Rust workspace (cargo test), the Python package (pytest, with a
# local two-CPU Ray cluster), the FMU under FMPy, the therapist's console end to end in
# headless Chromium (Playwright for Python, driving Debian's chromium), and the notebooks in
# examples/ (nbmake).
#
# Two tiers. The default one is what CI runs. `--full` (or PAMEXO_FULL=1) adds the slow
# campaigns (the exhaustive and randomised fault campaigns, the full fault-domain and
# double-fault campaigns; docs/therapy.md, "What the tests show").
#
# Everything is built once, in the release profile, into one target folder: the libraries,
# programs, tests and examples in one cargo invocation (so the tests, the program and the
# FMU's library share every artifact), and the Python extension by maturin into
# the same folder. The Python side goes into the virtual environment .venv (created when
# missing; override with PAMEXO_VENV).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
source scripts/stage.sh
full="${PAMEXO_FULL:-}"
args=()
for a in "$@"; do
    if [ "$a" = "--full" ]; then full=1; else args+=("$a"); fi
done
venv="$(realpath -m "${PAMEXO_VENV:-.venv}")"
target="$(realpath -m "${CARGO_TARGET_DIR:-target}")"
export CARGO_TARGET_DIR="$target"
ignored=()
if [ -n "$full" ]; then
    export PAMEXO_FULL=1
    ignored=(--include-ignored)
fi

# not the benches: `cargo test` never runs them, and clippy (--all-targets) has checked that they
# compile; `cargo bench` builds them in this same profile when asked
stage "Rust build (release: libraries, programs, tests, examples)" \
    cargo build --workspace --release --lib --bins --tests --examples "${args[@]}"
stage "Rust tests${full:+ (full tier)}" \
    cargo test --workspace --release "${args[@]}" -- "${ignored[@]}"

py_install() {
    if [ ! -x "$venv/bin/python" ]; then
        python3 -m venv "$venv"
    fi
    "$venv/bin/python" -m pip install --quiet --upgrade pip
    # maturin builds the extension into the same target folder and profile as above
    "$venv/bin/python" -m pip install --quiet "./crates/pamexo-py[test,ray,notebooks]" "fmpy>=0.3.20" "playwright>=1.40"
}
stage "Python package (build into $target, install into $venv)" py_install
stage "Python tests" "$venv/bin/python" -m pytest -q crates/pamexo-py/tests
export PAMEXO_BIN="$target/release/pamexo"
stage "the FMU under FMPy" "$venv/bin/python" -m pytest -q crates/pamexo-fmu/tests
stage "the console in Chromium (Playwright; screenshots in target/console-screenshots)" \
    "$venv/bin/python" -m pytest -q crates/pamexo-console/tests/browser
notebooks() { (cd examples && "$venv/bin/python" -m pytest -q --nbmake ./*.ipynb); }
stage "notebooks" notebooks
echo "all tests passed"
