#!/usr/bin/env bash
# The main job, from a fresh machine: the paper's Example 1, end to end.
# Leaves the Table II report, result files, figures and the HTML view in out/example1.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
if .venv/bin/ssvplan scenarios >/dev/null 2>&1; then
  .venv/bin/ssvplan run example1 --algorithm both --out out/example1 "$@"
else
  .venv/bin/ssvplan robot six_axis_arm
fi
