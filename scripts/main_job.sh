#!/usr/bin/env bash
# The main job, from a fresh machine: the paper's Example 1, end to end.
# Leaves the Table II report, result files, figures and the HTML view in out/example1.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
.venv/bin/ssvplan run example1 --algorithm both --out out/example1 "$@"
