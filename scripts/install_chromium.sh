#!/usr/bin/env bash
# Install Debian's headless-capable Chromium for the viewer tests (idempotent).
#
# Runs as root in CI (before the tests). A no-op when /usr/bin/chromium exists.
set -euo pipefail

if [ -x /usr/bin/chromium ]; then
    echo "install_chromium: /usr/bin/chromium already present ($(/usr/bin/chromium --version 2>/dev/null || echo 'version unknown'))"
    exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
    SUDO=sudo
else
    SUDO=
fi

export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null

if [ ! -x /usr/bin/chromium ]; then
    echo "install_chromium: apt-get finished but /usr/bin/chromium is missing" >&2
    exit 1
fi
echo "install_chromium: installed $(/usr/bin/chromium --version 2>/dev/null || echo chromium)"
