#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install, build, and run the paper's Experiment 1
# (experiments/alice_exp1.toml, 500 trials x T = 1000) end to end. Prints the median-regret
# table and writes curves.csv, curves.json and figure.png to out/alice_exp1/ (or to $1).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
out=${1:-out/alice_exp1}
build/release/client/alicebench run experiments/alice_exp1.toml --out "$out"
