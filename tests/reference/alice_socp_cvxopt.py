#!/usr/bin/env python3
"""Independent reference for Alice's per-step problem, Eq. (9) [k] of the paper.

    min_K  J(K) + lambda ||B K - B K_prev||
    J(K) = eta/2 c + eta tr(Z' B K) + (eta + beta)/2 tr(K' B'B K S)
    s.t.   ||z + B K x|| <= radius          (when "constrained")

solved with cvxopt's general cone QP solver (cvxopt.solvers.coneqp): the lambda term as a
second-order cone (FROBENIUS) or a linear matrix inequality [[t I, D], [D', t I]] >= 0
(SPECTRAL, the operator norm), the constraint as a second-order cone. Nothing here uses the
C++ solver's method (no eigen-coordinates, no secular equation, no barrier).

When no K meets the constraint, the closest-to-feasible problem is solved the same way: stage 1
(cvxopt.solvers.conelp) finds v1 = min_K ||z + B K x||; stage 2 minimises the objective over
the K with B K x = -P z (P the projector onto range(B), from scipy's orth), the exact set of
minimisers of stage 1.

The minimum-norm K is selected by the parametrisation K = Qr W C': Qr = orth(B') (the part of
K in null(B) changes nothing) and, when lambda = 0, C = orth([S, x]) (directions of null(S)
orthogonal to x change nothing). cvxopt needs this anyway: coneqp requires
rank([P; A; G]) = number of variables.

Usage: alice_socp_cvxopt.py in.json out.json
in.json: {"instances": [{"id", "B" (n x m, row lists), "S", "Z", "c", "eta", "beta", "lambda",
          "norm" ("frobenius" | "spectral"), "K_prev" (m x n), "constrained", "z", "x",
          "radius"}]}
out.json: {"results": [{"id", "K", "objective", "infeasible", "min_violation",
           "constraint_value", "status", "gap", "primal_infeasibility"}]}
"""
import json
import sys

import numpy as np
import scipy.linalg
from cvxopt import matrix, solvers

# cvxopt's stopping tolerances, far below the defaults (1e-7 / 1e-6 / 1e-7): these problems
# are tiny and well scaled, so the interior-point method gets close to double precision; it
# stops with status 'unknown' when it cannot improve, which still leaves an accurate iterate.
# Degenerate instances (optimum at a cone's apex) can make the tightest setting fail on a
# square root of a rounding-negative number; then the next level is tried. The level used is
# reported ("tol"), and the C++ test scales its tolerances by it.
TOLERANCE_LEVELS = (1e-13, 1e-10, 1e-8)


def run_cvxopt(fn, *args, **kwargs):
    last_error = None
    for tol in TOLERANCE_LEVELS:
        solvers.options.update({"show_progress": False, "abstol": tol, "reltol": tol,
                                "feastol": tol, "maxiters": 200, "refinement": 3})
        try:
            sol = fn(*args, **kwargs)
        except (ValueError, ArithmeticError) as err:
            last_error = err
            continue
        if sol["x"] is not None:
            return sol, tol
    raise RuntimeError("cvxopt failed at every tolerance level: %s" % last_error)


# Rank decisions (orth): singular values below max(shape) * eps * s_max are zero, the numpy
# convention; the C++ solver uses its own decisions, this script only needs a valid basis.
ORTH_RCOND = None


def vec(M):
    return np.asarray(M, dtype=float).reshape(-1, order="F")


def cvx(M):
    return matrix(np.asarray(M, dtype=float))


def range_basis(M):
    if M.size == 0 or not np.any(M):
        return np.zeros((M.shape[0], 0))
    return scipy.linalg.orth(M, rcond=ORTH_RCOND)


def norm_value(D, norm):
    if D.size == 0:
        return 0.0
    return float(np.linalg.norm(D, 2)) if norm == "spectral" else float(np.linalg.norm(D))


def build(inst):
    B = np.array(inst["B"], dtype=float).reshape(inst["n"], inst["m"])
    n, m = B.shape
    S = np.array(inst["S"], dtype=float).reshape(n, n)
    Z = np.array(inst["Z"], dtype=float).reshape(n, n)
    Kp = np.array(inst["K_prev"], dtype=float).reshape(m, n)
    z = np.array(inst["z"], dtype=float)
    x = np.array(inst["x"], dtype=float)
    return B, S, Z, Kp, z, x


def objective(inst, B, S, Z, Kp, K):
    eta, beta, lam = inst["eta"], inst["beta"], inst["lambda"]
    J = (0.5 * eta * inst["c"] + eta * np.trace(Z.T @ B @ K) +
         0.5 * (eta + beta) * np.trace(K.T @ B.T @ B @ K @ S))
    return float(J + lam * norm_value(B @ K - B @ Kp, inst["norm"]))


def solve(inst):
    B, S, Z, Kp, z, x = build(inst)
    n, m = B.shape
    eta, beta, lam, norm = inst["eta"], inst["beta"], inst["lambda"], inst["norm"]
    constrained = bool(inst["constrained"])
    radius = float(inst["radius"])
    x_zero = not np.any(x)

    Qr = range_basis(B.T)  # m x r
    Qb = range_basis(B)    # n x r
    r = Qr.shape[1]
    if lam > 0:
        C = np.eye(n)
    else:
        cols = [S] + ([x.reshape(n, 1)] if constrained and not x_zero else [])
        C = range_basis(np.hstack(cols))
    k = C.shape[1]
    T = np.kron(C, Qr)  # vec(K) = T vec(W), K = Qr W C'
    nw = r * k
    result = {"id": inst["id"]}

    min_violation = None
    infeasible = False
    if constrained:
        if x_zero or nw == 0:
            min_violation = float(np.linalg.norm(z))
        else:
            # Stage 1: v1 = min ||z + B K x||. For x != 0, {B K x : K} = range(B) =
            # {B Qr y : y in R^r}, so the variables are (y, tau): a linear cone program.
            By = B @ Qr
            c1 = np.zeros(r + 1)
            c1[-1] = 1.0
            G1 = np.zeros((n + 1, r + 1))
            G1[0, -1] = -1.0
            G1[1:, :r] = -By
            h1 = np.concatenate([[0.0], z])
            sol1, tol1 = run_cvxopt(solvers.conelp, cvx(c1), cvx(G1), cvx(h1),
                                    {"l": 0, "q": [n + 1], "s": []})
            result["stage1_tol"] = tol1
            y1 = np.array(sol1["x"]).ravel()[:r]
            min_violation = float(np.linalg.norm(z + By @ y1))
        infeasible = min_violation > radius
    result["min_violation"] = min_violation
    result["infeasible"] = infeasible

    if nw == 0:
        K = np.zeros((m, n))
        result.update({"K": K.tolist(), "objective": objective(inst, B, S, Z, Kp, K),
                       "status": "trivial", "tol": 0.0, "gap": 0.0, "primal_infeasibility": 0.0,
                       "constraint_value": float(np.linalg.norm(z + B @ K @ x))})
        return result

    nv = nw + (1 if lam > 0 else 0)
    P = np.zeros((nv, nv))
    q = np.zeros(nv)
    P[:nw, :nw] = (eta + beta) * T.T @ np.kron(S, B.T @ B) @ T
    P = 0.5 * (P + P.T)
    q[:nw] = eta * T.T @ vec(B.T @ Z)
    # cvxopt orders G's rows as the 'l', then every 'q', then every 's' cone.
    q_blocks, s_blocks = [], []
    dims = {"l": 0, "q": [], "s": []}
    BT = np.kron(np.eye(n), B) @ T  # vec(B K) = (I kron B) vec K
    if lam > 0:
        q[-1] = lam
        if norm == "frobenius":
            # [t; vec(B K - B K_prev)] in the second-order cone of dimension n^2 + 1.
            Gq = np.zeros((n * n + 1, nv))
            Gq[0, -1] = -1.0
            Gq[1:, :nw] = -BT
            hq = np.concatenate([[0.0], -vec(B @ Kp)])
            q_blocks.append((Gq, hq))
            dims["q"].append(n * n + 1)
        else:
            # [[t I, D], [D', t I]] >= 0, D = B K - B K_prev (an LMI of order 2n, column-major).
            Gs = np.zeros((4 * n * n, nv))
            for i in range(nw):
                Di = (BT[:, i]).reshape(n, n, order="F")
                Mi = np.block([[np.zeros((n, n)), Di], [Di.T, np.zeros((n, n))]])
                Gs[:, i] = -vec(Mi)
            Gs[:, -1] = -vec(np.eye(2 * n))
            D0 = -B @ Kp
            hs = vec(np.block([[np.zeros((n, n)), D0], [D0.T, np.zeros((n, n))]]))
            s_blocks.append((Gs, hs))
            dims["s"].append(2 * n)
    A = None
    b = None
    if constrained and not x_zero:
        Ax = np.kron(x.reshape(1, n), B) @ T
        if infeasible:
            # Stage 2: B K x = -P z, written as Qb' B K x = -Qb' z (full row rank).
            A = np.zeros((Qb.shape[1], nv))
            A[:, :nw] = Qb.T @ Ax
            b = -Qb.T @ z
        else:
            Gc = np.zeros((n + 1, nv))
            Gc[1:, :nw] = -Ax
            hc = np.concatenate([[radius], z])
            q_blocks.append((Gc, hc))
            dims["q"].append(n + 1)
    kwargs = {}
    blocks = q_blocks + s_blocks
    if blocks:
        kwargs["G"] = cvx(np.vstack([Gb for Gb, _ in blocks]))
        kwargs["h"] = cvx(np.concatenate([hb for _, hb in blocks]))
        kwargs["dims"] = dims
    if A is not None:
        kwargs["A"] = cvx(A)
        kwargs["b"] = cvx(b)
    sol, tol = run_cvxopt(solvers.coneqp, cvx(P), cvx(q), **kwargs)
    w = np.array(sol["x"]).ravel()[:nw]
    K = Qr @ w.reshape(r, k, order="F") @ C.T
    result.update({
        "K": K.tolist(),
        "objective": objective(inst, B, S, Z, Kp, K),
        "status": sol["status"],
        "tol": tol,
        "gap": float(sol["gap"]) if sol.get("gap") is not None else None,
        "primal_infeasibility": (float(sol["primal infeasibility"])
                                 if sol.get("primal infeasibility") is not None else None),
        "constraint_value": float(np.linalg.norm(z + B @ K @ x)),
    })
    return result


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: alice_socp_cvxopt.py in.json out.json")
    with open(sys.argv[1]) as f:
        data = json.load(f)
    results = [solve(inst) for inst in data["instances"]]
    with open(sys.argv[2], "w") as f:
        json.dump({"results": results}, f)


if __name__ == "__main__":
    main()
