#!/usr/bin/env python3
"""Kolmogorov-Smirnov test of samples against a scipy distribution (independent reference for
worker/rng). argv: samples-file (one number per line), distribution name ("norm" or "t"),
then its shape arguments. Prints the two-sided p-value."""
import sys

import numpy as np
import scipy.stats


def main():
    x = np.loadtxt(sys.argv[1])
    args = tuple(float(a) for a in sys.argv[3:])
    print(scipy.stats.kstest(x, sys.argv[2], args=args).pvalue)


if __name__ == "__main__":
    main()
