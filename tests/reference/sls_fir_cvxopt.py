#!/usr/bin/env python3
"""Independent reference for the FIR system-level synthesis SDP of worker/solvers/sls_synthesis.h.

A direct transcription of Dean et al. 2018's program (their python/sls.py, sls_synth), solved
with cvxopt's cone LP solver (cvxopt.solvers.conelp). Nothing here uses the C++ formulation:
no elimination of the achievability constraints, no whitening, the Gram matrix of the full size
n(F+1) with the zero tap H_0 kept, every equality as an equality, the Frobenius norm as a
second-order cone.

    minimise   h
    s.t.       Phi_x[1] = I,  Phi_x[k+1] = A Phi_x[k] + B Phi_u[k] (k < F),
               A Phi_x[F] + B Phi_u[F] = 0
               || [Q^1/2 Phi_x[1]; ...; Q^1/2 Phi_x[F]; R^1/2 Phi_u[1]; ...] ||_F <= h
               Hbar = [0; mx Phi_x[1]', mu Phi_u[1]'; ...; mx Phi_x[F]', mu Phi_u[F]']
               sum_t G_{t,t} = gamma^2 I,  sum_t G_{t,t+k} = 0 (k = 1..F)
               [[G, Hbar], [Hbar', I]] >= 0
    mx = eps_A / sqrt(alpha), mu = eps_B / sqrt(1 - alpha).

Usage: sls_fir_cvxopt.py in.json out.json
in.json:  {"instances": [{"id", "A" (rows), "B", "Q", "R", "eps_A", "eps_B", "F", "gamma",
           "alpha"}]}
out.json: {"results": [{"id", "status", "h2" (h^2), "gap", "primal_infeasibility"}]}

It made tests/reference/sls_fir_cvxopt.json (read by tests/worker/controllers/dean/sls_test.cc) from
tests/reference/sls_fir_cvxopt_in.json; it takes about a minute per instance.
"""
import json
import sys

import numpy as np
import scipy.linalg
import cvxopt
import cvxopt.solvers


def solve(inst):
    A = np.array(inst["A"], float)
    B = np.array(inst["B"], float)
    Q = np.array(inst["Q"], float)
    R = np.array(inst["R"], float)
    n, p = B.shape
    F = int(inst["F"])
    gamma, alpha = float(inst["gamma"]), float(inst["alpha"])
    mx = inst["eps_A"] / np.sqrt(alpha)
    mu = inst["eps_B"] / np.sqrt(1.0 - alpha)
    Qh = np.real(scipy.linalg.sqrtm(Q))
    Rh = np.real(scipy.linalg.sqrtm(R))

    # Variable layout: Phi_x[k](i, j) -> ix(k, i, j); Phi_u[k](i, j) -> iu(k, i, j); the Gram
    # matrix's lower triangle G(r, c), r >= c -> ig(r, c); then h.
    g = n * (F + 1)
    def ix(k, i, j):
        return (k * n + i) * n + j
    off_u = n * n * F
    def iu(k, i, j):
        return off_u + (k * p + i) * n + j
    off_g = off_u + p * n * F
    gidx = {}
    for r in range(g):
        for c in range(r + 1):
            gidx[(r, c)] = off_g + len(gidx)
    def ig(r, c):
        return gidx[(max(r, c), min(r, c))]
    ih = off_g + len(gidx)
    nv = ih + 1

    # Equalities A_eq x = b_eq.
    rows, cols, vals, b_eq = [], [], [], []
    def eq(terms, rhs):
        r = len(b_eq)
        for c, v in terms:
            rows.append(r); cols.append(c); vals.append(float(v))
        b_eq.append(float(rhs))
    for i in range(n):
        for j in range(n):
            eq([(ix(0, i, j), 1.0)], 1.0 if i == j else 0.0)
    for k in range(F):
        for i in range(n):
            for j in range(n):
                terms = [(ix(k, l, j), (-1.0 if k < F - 1 else 1.0) * A[i, l]) for l in range(n)]
                terms += [(iu(k, l, j), (-1.0 if k < F - 1 else 1.0) * B[i, l]) for l in range(p)]
                if k < F - 1:
                    terms.append((ix(k + 1, i, j), 1.0))
                eq(terms, 0.0)
    for k in range(F + 1):
        for a in range(n):
            for b in range(n):
                if k == 0 and b < a:
                    continue
                terms = [(ig(n * t + a, n * (t + k) + b), 1.0) for t in range(F + 1 - k)]
                eq(terms, gamma ** 2 if (k == 0 and a == b) else 0.0)

    # Cones: h - G x in K. The second-order cone (h; vec stack), then the 45 x 45 LMI.
    Gr, Gc, Gv, hv = [], [], [], []
    def grow(r, terms):
        for c, v in terms:
            Gr.append(r); Gc.append(c); Gv.append(float(-v))
    r0 = 0
    grow(r0, [(ih, 1.0)]); hv.append(0.0); r0 += 1
    for k in range(F):
        for i in range(n):
            for j in range(n):
                grow(r0, [(ix(k, l, j), Qh[i, l]) for l in range(n)]); hv.append(0.0); r0 += 1
    for k in range(F):
        for i in range(p):
            for j in range(n):
                grow(r0, [(iu(k, l, j), Rh[i, l]) for l in range(p)]); hv.append(0.0); r0 += 1
    qdim = r0
    size = g + n + p
    def entry(r, c):
        """Terms and constant of M(r, c) of [[G, Hbar], [Hbar', I]]."""
        if r < g and c < g:
            return [(ig(r, c), 1.0)], 0.0
        if r >= g and c >= g:
            return [], 1.0 if r == c else 0.0
        if r >= g:
            r, c = c, r
        k, a, b = r // n, r % n, c - g  # Hbar block row k (k = 0 is the zero tap), row a
        if k == 0:
            return [], 0.0
        if b < n:
            return [(ix(k - 1, b, a), mx)], 0.0
        return [(iu(k - 1, b - n, a), mu)], 0.0
    for c in range(size):
        for r in range(size):
            terms, const = entry(r, c)
            grow(r0, [(t, v) for t, v in terms if v != 0.0])
            hv.append(const)
            r0 += 1

    c_obj = cvxopt.matrix(0.0, (nv, 1))
    c_obj[ih] = 1.0
    Gm = cvxopt.spmatrix(Gv, Gr, Gc, (r0, nv))
    hm = cvxopt.matrix(hv, (r0, 1))
    Am = cvxopt.spmatrix(vals, rows, cols, (len(b_eq), nv))
    bm = cvxopt.matrix(b_eq, (len(b_eq), 1))
    dims = {"l": 0, "q": [qdim], "s": [size]}
    cvxopt.solvers.options["show_progress"] = False
    # Tighter than cvxopt's defaults (1e-7, 1e-6, 1e-7), as tight as it goes on this problem
    # without breaking down in its scaling update.
    cvxopt.solvers.options["abstol"] = float(inst.get("abstol", 1e-8))
    cvxopt.solvers.options["reltol"] = float(inst.get("reltol", 1e-8))
    cvxopt.solvers.options["feastol"] = float(inst.get("feastol", 1e-8))
    cvxopt.solvers.options["maxiters"] = 100
    sol = cvxopt.solvers.conelp(c_obj, Gm, hm, dims, Am, bm)
    out = {"id": inst["id"], "status": sol["status"]}
    if sol["x"] is not None:
        h = sol["x"][ih]
        out["h2"] = h * h
        out["gap"] = sol["gap"]
        out["primal_infeasibility"] = sol["primal infeasibility"]
    return out


def main():
    with open(sys.argv[1]) as f:
        data = json.load(f)
    results = [solve(inst) for inst in data["instances"]]
    with open(sys.argv[2], "w") as f:
        json.dump({"results": results}, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
