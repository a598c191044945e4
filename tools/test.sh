#!/usr/bin/env bash
# The whole test suite, from a fresh clone: formatting and lints, the Rust tests
# (release profile: the FE tests are ~100x slower unoptimised), the FMU packaged and
# checked by real importers (fmpy, fmutool) in a Python venv this script sets up.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export CARGO_TERM_COLOR=never
step() { printf '\n== %s\n' "$*"; }

step "cargo fmt --check"
cargo fmt --check
step "cargo clippy -- -D warnings"
cargo clippy --release --all-targets -- -D warnings
step "cargo test --release"
cargo test --release
step "package the FMU"
cargo build --release
target/release/myofem fmu --out target/fmu
step "Python venv (fmpy, fmu-manipulation-toolbox, pythonfmu, dask, matplotlib, meshio)"
bash tools/venv.sh
step "pytest tests/python"
# The FMU-vs-native paper comparison runs on mesh level 0 here (the agreement it checks
# does not depend on the mesh); `tools/paper.sh` runs the default level.
MYOFEM_PAPER_TEST_LEVEL="${MYOFEM_PAPER_TEST_LEVEL:-0}" .venv/bin/python -m pytest -q tests/python
