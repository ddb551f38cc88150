#!/usr/bin/env bash
# The test command, from a fresh Debian 12 machine: install, build, run the whole suite (ctest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
ctest --test-dir build/release --output-on-failure -j "$(nproc)" --timeout 900
