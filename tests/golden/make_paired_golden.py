#!/usr/bin/python3
"""Reference values for worker/stats/paired.cc (one-sided Wilcoxon, TOST, Fisher's exact test, the
normal quantile and the trials-to-resolve estimate), computed by numpy and scipy (Debian 12:
numpy 1.24, scipy 1.10). Run with Debian's interpreter:
  /usr/bin/python3 tests/golden/make_paired_golden.py
It rewrites tests/golden/paired_golden.json next to this file; commit both.

Non-finite numbers are written as the strings "inf", "-inf", "nan" (JSON has no infinity).
Nothing here calls alicebench: every expected value comes from scipy.stats (wilcoxon,
fisher_exact, norm), and TOST and the trials estimate from their definitions on top of it.
"""
import json
import math
import os
import warnings

import numpy as np
import scipy
import scipy.stats as st

warnings.simplefilter("ignore")  # scipy warns about small samples / zeros; that is the point
rs = np.random.RandomState(20261217)


def enc(x):
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if math.isnan(x):
        return "nan"
    return x


def encl(v):
    return [enc(x) for x in v]


def method_of(d):
    d = np.asarray(d, dtype=float)
    return "exact" if (len(d) <= 50 and np.count_nonzero(d == 0) == 0) else "approx"


# ---------------------------------------------------------------- one-sided Wilcoxon
# scipy 1.10 takes a sample holding both +inf and -inf for one with a NaN (its NaN check sums
# the sample) and returns NaN. The signed-rank test sees only the signs of the values and the
# ranks of their magnitudes, so a sentinel of each sign above every finite magnitude gives scipy
# the same test: +-SENTINEL tie at the top rank exactly as +-inf do.
SENTINEL = 1e300


def sentinel(x):
    x = np.array(x, dtype=float)
    assert np.all(np.abs(x[np.isfinite(x)]) < 1e250)
    return np.where(np.isinf(x), np.sign(x) * SENTINEL, x)


def wilcoxon_one_sided_case(d, note):
    d = np.array(d, dtype=float)
    out = {"d": encl(d), "n": int(np.count_nonzero(d)), "method": method_of(d), "note": note}
    for alt in ("less", "greater"):
        # defaults otherwise: zero_method="wilcox", correction=False, method="auto"
        r = st.wilcoxon(sentinel(d), alternative=alt)
        if not (np.any(d == math.inf) and np.any(d == -math.inf)):  # a check on the check
            direct = st.wilcoxon(d, alternative=alt)
            assert (direct.statistic, direct.pvalue) == (r.statistic, r.pvalue)
        out[alt] = {"statistic": enc(r.statistic), "p_value": enc(r.pvalue)}
    return out


wil = []
wil.append(wilcoxon_one_sided_case([1.0, 2.0, 3.0, 4.0, 5.0], "all positive, n=5: greater 1/32"))
wil.append(wilcoxon_one_sided_case([-1.0, -2.0, -3.0, -4.0, -5.0, -6.0], "all negative, n=6"))
wil.append(wilcoxon_one_sided_case(rs.normal(0.3, 1, size=10), "exact, n=10"))
wil.append(wilcoxon_one_sided_case(rs.normal(-0.5, 1, size=20), "exact, n=20, shifted down"))
wil.append(wilcoxon_one_sided_case(rs.normal(0.2, 1, size=50), "exact, n=50 (largest exact)"))
wil.append(wilcoxon_one_sided_case(rs.normal(0.2, 1, size=51), "approx, n=51 (smallest approx)"))
wil.append(wilcoxon_one_sided_case([1.5, -1.5, 2.0, 3.0, -0.5, 2.0, 4.0, 1.5, -3.0, 2.5],
                                   "exact with ties, no zeros: r_plus truncated"))
wil.append(wilcoxon_one_sided_case([0.0, 1.0, 2.0, -1.0, 3.0, 0.0, 4.0, 5.0, -2.0, 6.0],
                                   "zeros: approx on the non-zero ones"))
wil.append(wilcoxon_one_sided_case(np.round(rs.normal(-0.1, 1, size=300), 1),
                                   "approx, n=300, ties and zeros"))
wil.append(wilcoxon_one_sided_case(rs.normal(0.05, 1, size=1500), "approx, n=1500"))
wil.append(wilcoxon_one_sided_case([1.0, -2.0, math.inf, 4.0, 5.0], "+inf ranks largest"))
wil.append(wilcoxon_one_sided_case([-math.inf, -1.0, 2.0, -3.0, -math.inf, 0.5, -2.5],
                                   "-inf ranks largest, on the negative side"))
wil.append(wilcoxon_one_sided_case([math.inf, -1.0, 2.0, -math.inf, 3.0, -math.inf, 0.5],
                                   "+inf and -inf together tie at the top rank"))
wil.append(wilcoxon_one_sided_case([1.0, -2.0, -3.0, 4.0], "centre of the distribution"))
wil.append(wilcoxon_one_sided_case(list(rs.normal(2, 1, size=60)) + [math.inf] * 5,
                                   "approx with +inf"))
wil.append(wilcoxon_one_sided_case([0.25] * 40, "40 equal positive: exact, every rank tied"))
wil.append(wilcoxon_one_sided_case([0.0] * 30 + [0.5, -0.25, 1.0], "mostly zeros: approx, n=3"))
for c in wil:
    assert (c["method"] == "exact") == (len(c["d"]) <= 50 and 0.0 not in c["d"])


# ---------------------------------------------------------------- TOST
def tost_case(d, margin, note):
    d = np.array(d, dtype=float)
    lower = st.wilcoxon(sentinel(d + margin), alternative="greater")
    upper = st.wilcoxon(sentinel(d - margin), alternative="less")
    return {"d": encl(d), "margin": margin, "lower_p": enc(lower.pvalue),
            "upper_p": enc(upper.pvalue), "p_value": enc(max(lower.pvalue, upper.pvalue)),
            "lower_method": method_of(d + margin), "upper_method": method_of(d - margin),
            "note": note}


tost = []
tost.append(tost_case(rs.normal(0.0, 0.1, size=20), 0.5, "exact, well inside the margin"))
tost.append(tost_case(rs.normal(0.4, 0.3, size=20), 0.5, "exact, near the upper margin"))
tost.append(tost_case(rs.normal(-0.2, 1.0, size=12), 0.5, "exact, too noisy"))
tost.append(tost_case(rs.normal(0.0, 1.0, size=200), 0.3, "approx, n=200"))
tost.append(tost_case([0.0] * 37 + [0.8, -1.1, 0.3], 0.5, "mostly identical pairs"))
tost.append(tost_case([0.5, -0.5, 0.25, 0.0, 1.0, -0.75, 0.5, 0.125], 0.5,
                      "d = -margin and d = +margin exactly: zeros after the shift"))
tost.append(tost_case(list(rs.normal(0.0, 0.1, size=30)) + [math.inf, -math.inf], 0.5,
                      "infinite differences (a trial failed on one side only)"))
tost.append(tost_case(np.round(rs.normal(0.1, 0.4, size=80), 1), 0.25, "approx, ties and zeros"))


# ---------------------------------------------------------------- Fisher's exact test
def fisher_case(table, note):
    r = st.fisher_exact(table)  # alternative="two-sided"
    return {"table": table, "statistic": enc(r.statistic), "p_value": enc(r.pvalue), "note": note}


fisher = []
for table, note in [
    ([[8, 2], [1, 5]], "scipy's docs example: p = 0.0349"),
    ([[6, 2], [1, 4]], "scipy's docs hypergeom table"),
    ([[3, 7], [7, 3]], "mirror images equally probable: the tolerance keeps both"),
    ([[10, 10], [10, 10]], "the mode: p = 1"),
    ([[5, 5], [4, 6]], "next to the mode"),
    ([[0, 40], [10, 30]], "zero cell: odds ratio 0"),
    ([[10, 30], [0, 40]], "zero cell: odds ratio inf"),
    ([[0, 0], [3, 4]], "zero row: p = 1, odds ratio nan"),
    ([[0, 5], [0, 7]], "zero column: p = 1, odds ratio nan"),
    ([[0, 500], [0, 500]], "no failures on either side"),
    ([[1, 0], [0, 1]], "smallest non-trivial"),
    ([[20, 480], [0, 500]], "large counts, one side never fails"),
    ([[3, 497], [12, 488]], "large counts, few failures"),
    ([[100, 400], [130, 370]], "large counts, moderate"),
    ([[1000, 2000], [1100, 1900]], "larger counts"),
    ([[250, 250], [250, 250]], "large mode: p = 1"),
    ([[7, 493], [1, 499]], "rare failures"),
    ([[0, 1000], [25, 975]], "zero cell, large"),
    ([[4000, 6000], [4150, 5850]], "very large counts"),
    ([[2, 3], [3, 2]], "mirror images, small"),
]:
    fisher.append(fisher_case(table, note))
# Tables with another table of exactly the same probability on the other side of the mode
# (unequal rows, so not a mirror image): whichever of the two rounds higher, scipy's 1e-14
# tolerance counts both as "as extreme".
for table in [[[0, 6], [15, 24]], [[2, 4], [28, 11]], [[1, 6], [8, 6]], [[2, 5], [10, 4]],
              [[1, 8], [6, 6]], [[4, 5], [10, 2]], [[1, 10], [13, 7]], [[0, 12], [14, 5]],
              [[7, 3], [65, 11]], [[1, 11], [16, 3]]]:
    fisher.append(fisher_case(table, "an equally probable table across the mode"))
# Random tables, equal row sums among them (every table has its mirror image, equally probable).
for rows in [(5, 5), (10, 10), (40, 40), (40, 40), (500, 500), (500, 500), (100, 300),
             (1000, 1000)]:
    a = int(rs.randint(0, rows[0] + 1))
    c = int(rs.randint(0, min(rows[1], 2 * a + 5) + 1))
    fisher.append(fisher_case([[a, rows[0] - a], [c, rows[1] - c]],
                              "random, rows %d and %d" % rows))


# ---------------------------------------------------------------- normal quantile
quantile_ps = [1e-300, 1e-100, 1e-20, 1e-10, 1e-5, 0.001, 0.01, 0.02424, 0.02425, 0.025, 0.05,
               0.1, 0.25, 0.3, 0.5, 0.6, 0.75, 0.9, 0.95, 0.975, 0.97576, 0.999, 0.999999]
normal_quantile = [{"p": p, "x": enc(st.norm.ppf(p))} for p in quantile_ps]


# ---------------------------------------------------------------- trials to reach a p-value
def trials_ref(n, p, target):
    if p <= target:
        return float(n)
    if p >= 0.5:
        return math.inf
    return n * (st.norm.isf(target) / st.norm.isf(p)) ** 2


trials = []
for n, p, target in [(10, 0.2, 0.025), (40, 0.06, 0.05), (40, 0.3, 0.05), (500, 0.049, 0.05),
                     (500, 0.0001, 0.05), (8, 0.4999, 0.05), (8, 0.5, 0.05), (8, 0.7, 0.05),
                     (100, 0.01, 0.001), (25, 0.12, 0.0025)]:
    # The relative condition number of Phi^-1 at p, p / (|z| phi(z)): how much the rounding of
    # p itself (1 ulp) moves z relatively. It is large near p = 1/2 (z -> 0) for any
    # implementation; the C++ test scales its tolerance by it.
    z = st.norm.isf(p)
    cond = p / (abs(z) * st.norm.pdf(z)) if 0 < p < 0.5 else 1.0
    trials.append({"n": n, "p": p, "target": target, "expected": enc(trials_ref(n, p, target)),
                   "condition": max(1.0, cond)})


out = {
    "generator": "tests/golden/make_paired_golden.py",
    "numpy": np.__version__,
    "scipy": scipy.__version__,
    "wilcoxon_one_sided": wil,
    "tost": tost,
    "fisher_exact": fisher,
    "normal_quantile": normal_quantile,
    "trials_to_reach": trials,
}
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "paired_golden.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1, allow_nan=False)
    f.write("\n")
print("wrote", path)
