#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install, build, and run the paper's Experiment 1
# (experiments/alice_exp1.toml, 500 trials x T = 1000) end to end. Prints the median-regret
# table and writes curves.csv, curves.json, figure.png and the job's database alicebench.db to
# out/alice_exp1/ (or to $1).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
out=${1:-out/alice_exp1}
# Through the service, as every run is: a server in this process on a loopback port, with the
# job stored in $out/alicebench.db (fresh each time; `alicebench-server --db` on it serves the
# job's curves, trials and comparisons afterwards).
mkdir -p "$out"
rm -f "$out/alicebench.db" "$out/alicebench.db-wal" "$out/alicebench.db-shm"
build/release/client/alicebench run experiments/alice_exp1.toml --out "$out" --db "$out/alicebench.db"
