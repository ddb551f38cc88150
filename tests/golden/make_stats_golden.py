#!/usr/bin/python3
"""Reference values for worker/stats/stats.cc, computed by numpy and scipy (Debian 12: numpy 1.24,
scipy 1.10). Run with Debian's interpreter: /usr/bin/python3 tests/golden/make_stats_golden.py
It rewrites tests/golden/stats_golden.json next to this file; commit both.

Non-finite numbers are written as the strings "inf", "-inf" (JSON has no infinity).
Nothing here calls alicebench: every expected value comes from numpy/scipy, or (for the
binomial median CI, the exact bootstrap distribution and Benjamini-Hochberg, which scipy 1.10
does not provide) from a brute-force definition built on scipy.stats.binom.
"""
import json
import math
import os
import warnings

import numpy as np
import scipy
import scipy.stats as st

warnings.simplefilter("ignore")  # scipy warns about small samples / zeros; that is the point
rs = np.random.RandomState(20240611)


def enc(x):
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if math.isnan(x):
        return "nan"
    return x


def encl(v):
    return [enc(x) for x in v]


# ---------------------------------------------------------------- quantiles (type 7)
# numpy's 'linear' gives NaN when it interpolates into +inf (inf * 0, inf - inf); alicebench
# ranks +inf last instead. Reference: numpy on the data with every +inf replaced by a sentinel
# far above the finite values; a result that moved towards the sentinel is +inf.
SENTINEL = 1e300
PS = [0.0, 0.01, 0.1, 0.25, 1 / 3, 0.5, 0.6, 0.75, 0.9, 0.95, 0.99, 1.0]


def quantile_ref(values, p):
    v = np.array(values, dtype=float)
    has_inf = np.isinf(v).any()
    v = np.where(np.isinf(v), SENTINEL, v)
    q = float(np.quantile(v, p, method="linear"))
    if has_inf and q > 1e250:
        return math.inf
    return q


quantile_cases = []
for values in [
    [3.0],
    [2.0, 1.0],
    list(rs.normal(size=7)),
    list(rs.normal(size=100)),
    list(np.round(rs.normal(size=40), 1)),  # ties
    list(rs.standard_cauchy(size=501)),
    [1.0, 2.0, math.inf],
    [5.0, math.inf, 1.0, math.inf, -3.0, 0.5],
    list(rs.normal(size=20)) + [math.inf] * 5,
    list(rs.normal(size=10)) + [math.inf] * 10,
    [math.inf] * 4,
]:
    quantile_cases.append({
        "values": encl(values),
        "p": PS,
        "expected": encl([quantile_ref(values, p) for p in PS]),
    })
# The finite cases also straight from numpy (no sentinel), as a check on the check.
for c in quantile_cases:
    vals = [float(x) for x in c["values"]]
    if all(math.isfinite(x) for x in vals):
        assert c["expected"] == encl(np.quantile(vals, PS, method="linear"))


# ---------------------------------------------------------------- binomial median CI
def median_ci_ref(values, level):
    """Largest j with P(j <= B <= n - j) >= level, B ~ Binomial(n, 1/2), by brute force over
    every j; the widest interval when none reaches the level."""
    x = np.sort(np.array(values, dtype=float))
    n = len(x)
    best = None
    for j in range(1, (n + 1) // 2 + 1):
        cov = float(st.binom.cdf(n - j, n, 0.5) - st.binom.cdf(j - 1, n, 0.5))
        if cov >= level:
            best = (j, cov)
    if best is None:
        best = (1, float(st.binom.cdf(n - 1, n, 0.5) - st.binom.cdf(0, n, 0.5)))
    j, cov = best
    return x[j - 1], x[n - j], cov, j


ci_cases = []
for values, level in [
    (list(rs.normal(size=5)), 0.95),   # too few for 95%: the widest interval, coverage 15/16
    (list(rs.normal(size=6)), 0.95),
    (list(rs.normal(size=9)), 0.95),
    (list(rs.normal(size=10)), 0.9),
    (list(rs.normal(size=50)), 0.95),
    (list(rs.normal(size=51)), 0.99),
    (list(rs.exponential(size=500)), 0.95),
    (list(rs.normal(size=1000)), 0.95),
    (list(rs.normal(size=30)) + [math.inf] * 12, 0.95),
    (list(rs.normal(size=20)) + [math.inf] * 20, 0.95),
]:
    lo, hi, cov, j = median_ci_ref(values, level)
    ci_cases.append({"values": encl(values), "level": level, "lo": enc(lo), "hi": enc(hi),
                     "attained": cov, "j": j})


# ---------------------------------------------------------------- exact bootstrap of the median
# For odd n and distinct values, the median of a resample is an order statistic x_(k) and
# P(median <= x_(k)) = P(Binomial(n, k/n) >= (n+1)/2). The C++ Monte Carlo percentile CI is
# checked against this exact distribution.
boot_cases = []
for n, level in [(11, 0.95), (25, 0.9), (101, 0.95)]:
    values = list(rs.normal(size=n))
    x = np.sort(values)
    cdf = [float(st.binom.sf((n + 1) // 2 - 1, n, k / n)) for k in range(1, n + 1)]
    boot_cases.append({"values": encl(values), "level": level, "sorted": encl(x), "cdf": cdf})


# ---------------------------------------------------------------- Wilcoxon signed-rank
def wilcoxon_case(d, note):
    d = np.array(d, dtype=float)
    r = st.wilcoxon(d)  # defaults: zero_method="wilcox", correction=False, method="auto"
    n_used = int(np.count_nonzero(d))
    method = "exact" if (len(d) <= 50 and np.count_nonzero(d == 0) == 0) else "approx"
    return {"d": encl(d), "statistic": enc(r.statistic), "p_value": enc(r.pvalue),
            "n": n_used, "method": method, "note": note}


wil = []
wil.append(wilcoxon_case([1.0, 2.0, 3.0, 4.0, 5.0], "all positive, n=5: p = 2/32"))
wil.append(wilcoxon_case(rs.normal(0.3, 1, size=10), "exact, n=10"))
wil.append(wilcoxon_case(rs.normal(0.5, 1, size=20), "exact, n=20"))
wil.append(wilcoxon_case(rs.normal(0.2, 1, size=50), "exact, n=50 (largest exact)"))
wil.append(wilcoxon_case(rs.normal(0.2, 1, size=51), "approx, n=51 (smallest approx)"))
wil.append(wilcoxon_case(np.round(rs.normal(0.4, 1, size=30), 0), "rounded: ties and zeros, so approx"))
wil.append(wilcoxon_case([1.5, -1.5, 2.0, 3.0, -0.5, 2.0, 4.0, 1.5, -3.0, 2.5],
                         "exact with ties, no zeros: r_plus is truncated"))
wil.append(wilcoxon_case([0.0, 1.0, 2.0, -1.0, 3.0, 0.0, 4.0, 5.0, -2.0, 6.0, 7.0, 8.0],
                         "zeros: approx on the non-zero ones"))
wil.append(wilcoxon_case(np.round(rs.normal(0.1, 1, size=300), 1), "approx, n=300, ties and zeros"))
wil.append(wilcoxon_case(rs.normal(0, 1, size=2000), "approx, n=2000"))
wil.append(wilcoxon_case([1.0, -2.0, math.inf, 4.0, 5.0], "+inf difference ranks largest"))
wil.append(wilcoxon_case([1.0, -2.0, -3.0, 4.0], "centre: r_plus = 5 of 10, p = 1"))
wil.append(wilcoxon_case([1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0, -8.0], "exact, r_plus = 16 of 36"))
wil.append(wilcoxon_case(list(rs.normal(2, 1, size=60)) + [math.inf] * 5, "approx with +inf"))
for c in wil:
    assert (c["method"] == "exact") == (len(c["d"]) <= 50 and 0.0 not in c["d"])


# ---------------------------------------------------------------- Mann-Whitney U
def mwu_case(a, b, note):
    a = np.array(a, dtype=float)
    b = np.array(b, dtype=float)
    r = st.mannwhitneyu(a, b)  # defaults: use_continuity=True, alternative="two-sided", "auto"
    xy = np.concatenate([a, b])
    ties = len(np.unique(xy)) != len(xy)
    method = "asymptotic" if ((len(a) > 8 and len(b) > 8) or ties) else "exact"
    return {"a": encl(a), "b": encl(b), "statistic": enc(r.statistic), "p_value": enc(r.pvalue),
            "method": method, "note": note}


mw = []
mw.append(mwu_case([19, 22, 16, 29, 24], [20, 11, 17, 12], "scipy's docs example: p = 1/9"))
mw.append(mwu_case(rs.normal(size=5), rs.normal(0.5, 1, size=7), "exact 5 x 7"))
mw.append(mwu_case(rs.normal(size=8), rs.normal(0.8, 1, size=30), "exact 8 x 30"))
mw.append(mwu_case(rs.normal(1, 1, size=40), rs.normal(size=3), "exact 40 x 3"))
mw.append(mwu_case(rs.normal(size=2), rs.normal(size=200), "exact 2 x 200"))
mw.append(mwu_case(rs.normal(size=9), rs.normal(1, 1, size=9), "asymptotic 9 x 9"))
mw.append(mwu_case([1, 2, 2, 3, 5], [2, 4, 6, 6], "small with ties: asymptotic"))
mw.append(mwu_case(np.round(rs.normal(size=200), 1), np.round(rs.normal(0.2, 1, size=300), 1),
                   "asymptotic 200 x 300 with ties"))
mw.append(mwu_case([1.0, 2.0, math.inf], [1.5, math.inf, 3.0], "+inf ties: asymptotic"))
mw.append(mwu_case([1.0, 1.0, 1.0], [1.0, 1.0], "all tied: p = 1"))
mw.append(mwu_case(rs.normal(size=6), rs.normal(3, 1, size=6), "exact, far apart"))
mw.append(mwu_case(list(rs.normal(size=50)) + [math.inf] * 3, rs.normal(size=40),
                   "asymptotic with +inf"))


# ---------------------------------------------------------------- Benjamini-Hochberg
def bh_ref(p):
    """q_i = min over j with p_j >= p_i of min(1, m p_j / rank_j), ranks 1..m by ascending p
    (ties take the largest rank of their group, the step-up rule); O(m^2) brute force."""
    p = np.array(p, dtype=float)
    m = len(p)
    rank_of = {}
    for k, v in enumerate(np.sort(p), start=1):
        rank_of[v] = k  # the largest rank among equal p-values
    q = []
    for pi in p:
        q.append(min(min(1.0, m * pj / rank_of[pj]) for pj in p if pj >= pi))
    return q


bh = []
for p in [
    [0.01],
    [0.01, 0.04, 0.03, 0.005],
    [0.5, 0.5, 0.5],
    [0.001, 0.008, 0.039, 0.041, 0.042, 0.06, 0.074, 0.205, 0.212, 0.216, 0.222, 0.251,
     0.269, 0.275, 0.34, 0.341, 0.384, 0.569, 0.594, 0.696, 0.762, 0.94, 0.942, 0.975, 0.986],
    list(rs.uniform(size=200) ** 3),
    [0.02, 0.02, 0.9, 0.0, 1.0],
]:
    bh.append({"p": encl(p), "q": encl(bh_ref(p))})

out = {
    "generator": "tests/golden/make_stats_golden.py",
    "numpy": np.__version__,
    "scipy": scipy.__version__,
    "quantile": quantile_cases,
    "median_ci_binomial": ci_cases,
    "bootstrap_median_exact": boot_cases,
    "wilcoxon": wil,
    "mannwhitneyu": mw,
    "benjamini_hochberg": bh,
}
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "stats_golden.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1, allow_nan=False)
    f.write("\n")
print("wrote", path)
