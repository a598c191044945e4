#!/usr/bin/env bash
# The main job: build and package MyoFEM.fmu, then run the paper's three tibialis
# anterior experiments through the FMU with fmpy on the built-in default model.
# Results: a table on stdout, results/paper/paper_fmu.json and PNG plots.
# Extra arguments go to examples/paper_fmu.py (e.g. --solver broyden, --level 0).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release
target/release/myofem fmu --out target/fmu >/dev/null
bash tools/venv.sh
.venv/bin/python examples/paper_fmu.py --fmu target/fmu/MyoFEM.fmu --out results/paper "$@"
