#!/usr/bin/env bash
# The test suite, from a fresh machine: venv, install, (Chromium and Node.js in CI), ruff, pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
if [ -f scripts/install_chromium.sh ] && { [ -n "${CI:-}" ] || [ "$(id -u)" = 0 ]; }; then
  bash scripts/install_chromium.sh || echo "warning: Chromium or Node.js could not be installed" >&2
fi
.venv/bin/ruff check .
.venv/bin/python -m pytest "$@"
