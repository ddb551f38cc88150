#!/usr/bin/env bash
# Installs every Debian 12 package alicebench needs to build, test, benchmark and plot.
# Run as root on a fresh machine; safe to re-run (apt-get skips what is already there).
set -euo pipefail

packages=(
  # toolchain and build
  build-essential cmake ninja-build pkg-config git
  libabsl-dev
  # engine
  libeigen3-dev libtbb-dev librandom123-dev
  # schema, service, store
  libprotobuf-dev protobuf-compiler libgrpc-dev libgrpc++-dev protobuf-compiler-grpc
  libsqlite3-dev sqlite3
  # spec files and CLI
  libtomlplusplus-dev nlohmann-json3-dev libcli11-dev
  # SDP solvers for the robust baselines
  libsdpa-dev libsdp-dev
  # figures
  gnuplot-nox
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev clang libclang-rt-14-dev
  # the Debian package and its test (tests/deploy/): dpkg-shlibdeps, systemd-analyze, the YAML
  # check of the Kubernetes manifests; libopenblas0 is a runtime dependency of the package (the
  # binaries link libopenblas.so.0) that the -dev packages above do not pull in
  dpkg-dev systemd python3-yaml libopenblas0
  # the certificates of tests/e2e/security_test.cc, made at test time
  openssl
  # a single-node Slurm for tests/deploy/slurm_test.sh (remote workers placed by sbatch); ip
  # (iproute2) brings up loopback in its private network namespace
  slurm-wlm munge iproute2
  # independent references used by tests (Debian's python3, not any other on PATH)
  python3 python3-scipy python3-numpy python3-cvxopt python3-grpcio python3-protobuf
  python3-grpc-tools
)

export DEBIAN_FRONTEND=noninteractive
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps.sh: all ${#packages[@]} packages present" >&2
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps.sh: missing ${missing[*]}; run as root (it calls apt-get)" >&2
  exit 1
fi
echo "install-deps.sh: installing ${#missing[@]} packages: ${missing[*]}" >&2
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps.sh: done" >&2
