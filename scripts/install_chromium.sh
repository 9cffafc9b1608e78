#!/usr/bin/env bash
# Install what the viewer tests need from Debian (idempotent):
#   - chromium (+ fonts-dejavu-core): renders the HTML view headless;
#   - nodejs: syntax-checks the viewer's JavaScript (tests/test_viewer.py).
#
# Runs as root in CI (before the tests; scripts/run_tests.sh calls it). A no-op
# when /usr/bin/chromium and a `node` are already there (any Node.js will do).
set -euo pipefail

have_chromium() { [ -x /usr/bin/chromium ]; }
have_node() { command -v node >/dev/null 2>&1; }

packages=()
have_chromium || packages+=(chromium fonts-dejavu-core)
have_node || packages+=(nodejs)

if [ "${#packages[@]}" -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        SUDO=sudo
    else
        SUDO=
    fi
    export DEBIAN_FRONTEND=noninteractive
    echo "install_chromium: apt-get install ${packages[*]}"
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq --no-install-recommends "${packages[@]}" >/dev/null
fi

status=0
if have_chromium; then
    echo "install_chromium: $(/usr/bin/chromium --version 2>/dev/null || echo 'chromium, version unknown') at /usr/bin/chromium"
else
    echo "install_chromium: /usr/bin/chromium is missing after apt-get" >&2
    status=1
fi
if have_node; then
    echo "install_chromium: node $(node --version 2>/dev/null || echo 'version unknown') at $(command -v node)"
else
    echo "install_chromium: node is missing after apt-get (Debian package nodejs)" >&2
    status=1
fi
exit "$status"
