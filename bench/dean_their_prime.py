#!/usr/bin/env python3
"""Their notebook's shared prime as explicit draws in a copy of experiments/dean2018.toml.

Dean et al.'s notebook (regret_comparison.ipynb) runs every trial after the same prime rollout,
drawn by numpy.random.RandomState(prime_seed = 45727): at each of the 100 steps one N(0, I_m)
vector for the excitation, then one N(0, I_n) vector for the process noise. This regenerates
those draws with numpy's legacy generator and writes the spec with them under [protocol.prime]
(excitation_draws / noise_draws), so that our prime replays theirs exactly:

    /usr/bin/python3 bench/dean_their_prime.py experiments/dean2018.toml /tmp/their_prime.toml
    build/bench/dean_bench --spec /tmp/their_prime.toml --quantiles
"""
import sys

import numpy as np


def main():
    src, dst = sys.argv[1], sys.argv[2]
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 45727
    length, n, m = 100, 3, 3
    rng = np.random.RandomState(seed)
    g = np.zeros((length, m))
    h = np.zeros((length, n))
    for s in range(length):
        g[s] = rng.normal(size=m)  # their prime(): excitation * rng.normal(size=(p,))
        h[s] = rng.normal(size=n)  # then sigma_w * rng.normal(size=(n,))

    def rows(M):
        return "[" + ",\n  ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in M) + "]"

    lines = open(src).read().split("\n")
    at = lines.index("[protocol.prime]") + 1
    block = [f"# numpy.random.RandomState({seed}): their notebook's prime draws",
             "excitation_draws = " + rows(g), "noise_draws = " + rows(h)]
    with open(dst, "w") as f:
        f.write("\n".join(lines[:at] + block + lines[at:]))


if __name__ == "__main__":
    main()
