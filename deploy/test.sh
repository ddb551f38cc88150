#!/usr/bin/env bash
# The test command, from a fresh Debian 12 machine: install, build, run the whole suite (ctest),
# build, install and purge the Debian package (tests/deploy/package_test.sh), run remote workers
# under a single-node Slurm started for the purpose (tests/deploy/slurm_test.sh), then the
# concurrent parts (the tests labelled `concurrent` in tests/CMakeLists.txt) again under
# ThreadSanitizer, built in build/tsan (only the targets those tests need).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
ctest --test-dir build/release --output-on-failure -j "$(nproc)" --timeout 900
bash tests/deploy/package_test.sh build/release  # the Debian package: dpkg -i, checks, purge
bash tests/deploy/slurm_test.sh . build/release  # workers placed by a single-node Slurm
cmake --preset tsan >/dev/null
cmake --build --preset tsan -j "$(nproc)" --target concurrent_tests
ctest --preset tsan-concurrent -j "$(nproc)" --timeout 900
