#!/usr/bin/python3
"""Reference values for worker/stats/shift.cc (Hodges-Lehmann shift and its confidence interval),
worker/regress/changepoint.cc (optimal L1 step fit) and worker/regress/speed.cc (the speed tier),
computed by numpy/scipy (Debian 12: numpy 1.24, scipy 1.10) and by brute force written here.
Run with Debian's interpreter: /usr/bin/python3 tests/golden/make_shift_golden.py
It rewrites tests/golden/shift_golden.json next to this file; commit both.

Nothing here calls alicebench. Where scipy has no function (the Hodges-Lehmann interval, the
step fit) the reference is the definition, checked against scipy where scipy can check it:
  - the Mann-Whitney null distribution is counted here with Python integers (the recurrence of
    Mann and Whitney 1947), checked against enumerating every split for small sizes and against
    scipy.stats.mannwhitneyu(method="exact");
  - the interval's ranks are checked by duality against scipy.stats.mannwhitneyu itself: just
    outside the interval the test of (a + s, b) rejects at 1 - level, just inside it does not;
  - the step fit is the minimum over every partition (enumerated) for small series, and a
    direct O(n^3) dynamic programme (segment medians by numpy) for a longer one.
"""
import itertools
import json
import math
import os
import warnings

import numpy as np
import scipy
import scipy.stats as st

warnings.simplefilter("ignore")
rs = np.random.RandomState(20261217)

EXACT_MAX_MIN = 8  # scipy 1.10 _mwu_choose_method: exact if min(n1, n2) <= 8 and no ties


# ---------------------------------------------------------------- Mann-Whitney null counts
def u_counts(m, n):
    """counts[k] = number of arrangements of m x's and n y's with U = k (Python ints)."""
    memo = {}

    def f(mm, nn):
        # f(m, n) as a polynomial in k: f(m,n,k) = f(m-1,n,k-n) + f(m,n-1,k)
        if (mm, nn) in memo:
            return memo[(mm, nn)]
        if mm == 0 or nn == 0:
            res = [1]
        else:
            a = [0] * nn + f(mm - 1, nn)  # shifted by n
            b = f(mm, nn - 1)
            size = mm * nn + 1
            res = [(a[k] if k < len(a) else 0) + (b[k] if k < len(b) else 0) for k in range(size)]
        memo[(mm, nn)] = res
        return res

    return f(m, n)


def u_counts_enumerated(m, n):
    counts = [0] * (m * n + 1)
    for xs in itertools.combinations(range(m + n), m):
        xset = set(xs)
        # U = number of (x, y) pairs with x above y
        u = 0
        ys_below = 0
        for pos in range(m + n):
            if pos in xset:
                u += ys_below
            else:
                ys_below += 1
        counts[u] += 1
    return counts


for m, n in [(1, 1), (2, 3), (3, 3), (4, 6), (5, 7)]:
    assert u_counts(m, n) == u_counts_enumerated(m, n), (m, n)


def u_cdf(m, n, k):
    c = u_counts(m, n)
    if k < 0:
        return 0.0
    return sum(c[: k + 1]) / sum(c)


# Against scipy's exact test: its one-sided "less" p-value is P(U >= U2) = P(U <= U1).
for m, n in [(3, 5), (6, 8), (8, 12)]:
    x, y = rs.normal(size=m), rs.normal(size=n)
    u1 = st.mannwhitneyu(x, y, method="exact").statistic
    p_less = st.mannwhitneyu(x, y, method="exact", alternative="less").pvalue
    assert math.isclose(p_less, u_cdf(m, n, int(u1)), rel_tol=1e-12)


def tie_term(v):
    _, t = np.unique(np.asarray(v), return_counts=True)
    return float((t.astype(float) ** 3 - t).sum())


def hl_reference(a, b, level):
    a, b = np.asarray(a, float), np.asarray(b, float)
    m, n = len(a), len(b)
    mn = m * n
    d = np.sort(np.subtract.outer(b, a).ravel())
    shift = float(np.median(d))
    k_max = (mn + 1) // 2
    ties = tie_term(a) + tie_term(b)
    exact = min(m, n) <= EXACT_MAX_MIN and ties == 0.0
    if exact:
        k = 1
        for kk in range(1, k_max + 1):
            if 1.0 - 2.0 * u_cdf(m, n, kk - 1) >= level:
                k = kk
        coverage = 1.0 - 2.0 * u_cdf(m, n, k - 1)
    else:
        nn = m + n
        sd = math.sqrt(m * n / 12.0 * ((nn + 1) - ties / (nn * (nn - 1))))
        z = st.norm.ppf(0.5 * (1 + level))
        k = int(math.floor(mn / 2 + 0.5 - z * sd))
        k = min(max(k, 1), k_max)
        coverage = 1.0 - 2.0 * st.norm.sf((mn / 2 - (k - 0.5)) / sd) if sd > 0 else 1.0
    lo, hi = float(d[k - 1]), float(d[mn - k])
    check_duality(a, b, level, d, k, k_max, exact)
    return {
        "shift": shift,
        "lo": lo,
        "hi": hi,
        "lo_rank": k,
        "hi_rank": mn + 1 - k,
        "coverage": coverage,
        "exact": exact,
    }


def check_duality(a, b, level, d, k, k_max, exact):
    """Just below D_(k) scipy's test of (a + s, b) rejects (p <= 1 - level), just above it does
    not (unless k is the last rank); the ranks are the inversion of scipy's own test."""
    alpha = 1 - level
    method = "exact" if exact else "asymptotic"

    def p_at(s):
        return st.mannwhitneyu(a + s, b, method=method).pvalue

    uniq = np.unique(d)
    dk = d[k - 1]
    i = np.searchsorted(uniq, dk)
    if i > 0 and k > 1:
        below = 0.5 * (uniq[i - 1] + dk)
        # rejected at a shift left of the interval, so k is not too large
        if np.sum(d < below) == k - 1:
            assert p_at(below) <= alpha * (1 + 1e-9), (p_at(below), alpha)
    if i + 1 < len(uniq) and k < k_max:
        above = 0.5 * (dk + uniq[i + 1])
        # not rejected just inside: k + 1 would not reach the level
        if np.sum(d < above) == k:
            assert p_at(above) > alpha * (1 - 1e-9), (p_at(above), alpha)


shift_cases = []


def add_shift(name, a, b, level):
    ref = hl_reference(a, b, level)
    shift_cases.append({"name": name, "a": [float(x) for x in a], "b": [float(x) for x in b],
                        "level": level, **ref})


add_shift("one_each", [1.0], [2.5], 0.95)
add_shift("two_two_widest", [0.3, 1.1], [0.9, 2.0], 0.95)
add_shift("exact_3_4", rs.normal(size=3), rs.normal(1, 1, size=4), 0.90)
add_shift("exact_5_5", rs.normal(size=5), rs.normal(0.5, 1, size=5), 0.95)
add_shift("exact_8_8", rs.normal(size=8), rs.normal(0.3, 1, size=8), 0.95)
add_shift("exact_8_40", rs.normal(size=8), rs.normal(0.2, 1, size=40), 0.99)
add_shift("exact_20_6", rs.lognormal(size=20), rs.lognormal(0.4, 1, size=6), 0.95)
add_shift("normal_9_9", rs.normal(size=9), rs.normal(0.5, 1, size=9), 0.95)
add_shift("normal_30_25", rs.normal(size=30), rs.normal(-0.4, 2, size=25), 0.95)
add_shift("normal_200_150", rs.standard_t(3, size=200), rs.standard_t(3, size=150) + 0.2, 0.99)
add_shift("normal_level_50", rs.normal(size=40), rs.normal(size=40), 0.5)
add_shift("ties_small_exact_sizes", np.round(rs.normal(size=5) * 2) / 2,
          np.round(rs.normal(1, 1, size=7) * 2) / 2, 0.95)
add_shift("ties_large", np.round(rs.normal(size=60)), np.round(rs.normal(0.5, 1, size=45)), 0.95)
add_shift("cross_ties_only", [1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 5.0, 6.0, 7.0], 0.9)
add_shift("all_tied", [2.0] * 10, [2.0] * 12, 0.95)



# ---------------------------------------------------------------- change points
def seg_cost(x):
    x = np.asarray(x, float)
    return float(np.abs(x - np.median(x)).sum())


def partitions(n, min_len):
    """Every tuple of change indices splitting range(n) into segments of >= min_len."""
    for r in range(0, n):
        for cuts in itertools.combinations(range(1, n), r):
            bounds = (0,) + cuts + (n,)
            if all(bounds[i + 1] - bounds[i] >= min_len for i in range(len(bounds) - 1)):
                yield cuts


def objective(x, cuts, penalty):
    bounds = (0,) + tuple(cuts) + (len(x),)
    return sum(seg_cost(x[bounds[i]:bounds[i + 1]]) for i in range(len(bounds) - 1)) + \
        penalty * (len(bounds) - 1)


def brute_force_fit(x, penalty, min_len):
    n = len(x)
    if n < 2 * min_len:
        return (), objective(x, (), penalty), math.inf
    scored = sorted((objective(x, cuts, penalty), cuts) for cuts in partitions(n, min_len))
    best_obj, best = scored[0]
    gap = scored[1][0] - best_obj if len(scored) > 1 else math.inf
    return best, best_obj, gap


def dp_fit(x, penalty, min_len):
    """O(n^3) reference for a longer series: F[j] = min_i F[i] + cost(x[i:j]) + penalty."""
    n = len(x)
    F = [math.inf] * (n + 1)
    prev = [0] * (n + 1)
    F[0] = 0.0
    for j in range(min_len, n + 1):
        for i in range(0, j - min_len + 1):
            if F[i] == math.inf:
                continue
            c = F[i] + seg_cost(x[i:j]) + penalty
            if c < F[j]:
                F[j], prev[j] = c, i
    cuts = []
    j = n
    while j > 0:
        if prev[j] > 0:
            cuts.append(prev[j])
        j = prev[j]
    return tuple(sorted(cuts)), F[n]


def noise_reference(x):
    d = np.diff(np.asarray(x, float))
    mad = st.median_abs_deviation(d, scale="normal")
    if mad > 0:
        return float(mad / math.sqrt(2))
    return float(math.sqrt(math.pi) / 2 * np.mean(np.abs(d - np.median(d))))


changepoint_cases = []
for case in range(40):
    n = int(rs.randint(2, 13))
    min_len = int(rs.choice([1, 2, 3]))
    kind = case % 4
    if kind == 0:
        x = rs.normal(size=n)
    elif kind == 1:  # a step somewhere
        x = rs.normal(size=n) * 0.3 + np.where(np.arange(n) >= rs.randint(1, n), 2.0, 0.0)
    elif kind == 2:  # heavy tails
        x = rs.standard_t(2, size=n)
    else:  # quantised, with ties
        x = np.round(rs.normal(size=n) * 2) / 2
    penalty = float(rs.choice([0.0, 0.3, 1.0, 2.5]))
    cuts, obj, gap = brute_force_fit(x, penalty, min_len)
    changepoint_cases.append({"series": [float(v) for v in x], "penalty": penalty,
                              "min_segment": min_len, "changes": list(cuts), "objective": obj,
                              "gap": gap if math.isfinite(gap) else 1e300,
                              "noise": noise_reference(x) if n >= 2 else 0.0})

# A longer series, three levels, against the direct DP (too long to enumerate).
long_x = np.concatenate([rs.normal(0, 0.5, 25), rs.normal(3, 0.5, 20), rs.normal(1, 0.5, 15)])
long_cuts, long_obj = dp_fit(long_x, 2.0, 3)
changepoint_long = {"series": [float(v) for v in long_x], "penalty": 2.0, "min_segment": 3,
                    "changes": list(long_cuts), "objective": long_obj,
                    "noise": noise_reference(long_x)}

noise_cases = []
for x in [rs.normal(size=50), np.round(rs.normal(size=30)), [1.0, 1.0, 1.0, 1.0, 2.0],
          [3.0] * 6, [0.0, 1.0]]:
    noise_cases.append({"series": [float(v) for v in x], "noise": noise_reference(x)})


# ---------------------------------------------------------------- speed, end to end
def speed_reference(base_alg, base_ref, cand_alg, cand_ref, threshold, alpha):
    lb = np.log(np.asarray(base_alg) / np.asarray(base_ref))
    lc = np.log(np.asarray(cand_alg) / np.asarray(cand_ref))
    p = float(st.mannwhitneyu(lc, lb).pvalue)
    hl = hl_reference(lb, lc, 1 - alpha)
    t = math.log1p(threshold)
    if p < alpha and hl["lo"] > t:
        verdict = "SLOWER"
    elif p < alpha and hl["hi"] < -t:
        verdict = "FASTER"
    else:
        verdict = "SAME"
    return {"p_value": p, "log_shift": hl["shift"], "log_lo": hl["lo"], "log_hi": hl["hi"],
            "verdict": verdict}


speed_cases = []
for name, nb, nc, factor in [("slower_12_12", 12, 12, 1.3), ("same_10_14", 10, 14, 1.02),
                             ("faster_6_9", 6, 9, 0.7), ("slower_small_5_5", 5, 5, 1.25)]:
    load_b = rs.lognormal(0, 0.3, nb)
    load_c = rs.lognormal(0.2, 0.3, nc)
    base_ref = 2.0 * load_b * rs.lognormal(0, 0.03, nb)
    base_alg = 5.0 * load_b * rs.lognormal(0, 0.03, nb)
    cand_ref = 2.0 * load_c * rs.lognormal(0, 0.03, nc)
    cand_alg = 5.0 * factor * load_c * rs.lognormal(0, 0.03, nc)
    ref = speed_reference(base_alg, base_ref, cand_alg, cand_ref, 0.10, 0.05)
    speed_cases.append({"name": name, "baseline_alg": list(base_alg), "baseline_ref": list(base_ref),
                        "candidate_alg": list(cand_alg), "candidate_ref": list(cand_ref),
                        "threshold": 0.10, "alpha": 0.05, **ref})

out = {
    "generator": f"numpy {np.__version__}, scipy {scipy.__version__}",
    "shift": shift_cases,
    "changepoint": changepoint_cases,
    "changepoint_long": changepoint_long,
    "noise": noise_cases,
    "speed": speed_cases,
}
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "shift_golden.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1)
    f.write("\n")
print("wrote", path)
