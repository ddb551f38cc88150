#!/usr/bin/env bash
# Installs the Debian packages alicebench needs and builds it (Release) in build/release.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
