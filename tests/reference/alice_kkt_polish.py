#!/usr/bin/env python3
"""Polished reference for Alice's per-step problem, Eq. (9) [k], FROBENIUS lambda norm:

    min_K  f(K) = eta/2 c + eta tr(Z' B K) + (eta + beta)/2 tr(K' B'B K S)
                  + lambda ||B K - B K_prev||_F
    s.t.   ||z + B K x|| <= radius          (when "constrained")

for ill-conditioned S and large ||x|| (issue 10, test (b)). cvxopt alone stops 1e-8 .. 1e-5
away from the optimum of such problems, so its answer (alice_socp_cvxopt.solve, on a rescaled
copy of the instance) is only the starting point of Newton's method on the problem's KKT
system, written here from Eq. (9) in K coordinates and evaluated in long double (numpy's
80-bit longdouble: 64-bit mantissa, eps 1.1e-19; mpmath is not installed). Nothing here uses
the C++ solver's method (no range(B) reduction, no eigen-coordinates, no secular equation).

KKT system, with k = vec(K) (row-major), Delta = B K - B K_prev, w = z + B K x:
    grad f(K) + nu B'w x' = 0
    (||w||^2 - radius^2) / 2 = 0        (only when the constraint is active: nu > 0)
grad f(K) = eta B'Z + (eta + beta) B'B K S + lambda B'Delta / ||Delta||_F. The active set is
decided, not guessed: the unconstrained KKT point is polished first; if it violates the
constraint, the constraint is active (the problem is convex) and the system with nu is
polished, and nu >= 0 is checked.

Null directions of S. The C++ solver documents (docs/alice-solver.md R2) that an eigenvalue of
S at or below the bound on S's rounding, gamma_k tr(S) + 4 n eps ||S||_F (k = s_terms), is
read as 0, and that Z v = 0 there (exact data has Z v = 0 when S v = 0). The reference solves
that problem: such eigen-directions (numpy's eigh) are removed from S and from Z, in long
double. Our K and the reference's are both evaluated on it.

Usage: alice_kkt_polish.py in.json out.json
in.json: {"instances": [alice_socp_cvxopt.py's fields, plus "s_terms" and "K_ours" (m x n)]}
out.json: {"results": [{"id", "status" ("ok" | reason), "K" (m x n), "active", "nu",
           "objective_ref", "objective_diff" (f(K_ours) - f(K_ref), long double),
           "constraint_ref", "constraint_ours", "kkt_residual", "iterations", "null_dims",
           "s_max", "s_min" (least eigenvalue kept), "cvxopt_tol", "cvxopt_distance"}]}
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import alice_socp_cvxopt as cvxopt_reference  # noqa: E402

LD = np.longdouble
EPS = float(np.finfo(float).eps)
EPS_LD = np.finfo(LD).eps

# docs/alice-solver.md R2: Jacobi's eigenvalue error is bounded by 4 n eps ||S||_F.
JACOBI_EIGEN_ERROR_FACTOR = 4.0
# Newton: quadratic convergence needs 3-6 steps from cvxopt's point; at the rounding floor the
# residual wanders by factors of ~100, so a few steps without a new best end the iteration.
# Far from the solution (cvxopt's residual on the constraint can be 1e-3) the first steps may
# raise the residual before the quadratic phase: stalls count only below FLOOR_REGION.
MAX_NEWTON = 40
STALL_STEPS = 4
FLOOR_REGION = 1e-12
# Complete-pivoting elimination: with lambda = 0 and a null direction of S the KKT matrix is
# singular (the minimiser is not unique) but the system is consistent; pivots below this
# fraction of the largest (after equilibration) are taken as 0 and their unknowns' steps set
# to 0. Kept eigenvalues are >= 1e-14 s_max in the test's instances, null ones are exact 0
# plus long-double rounding (~1e-19 s_max): 1e-16 separates them. Applied only when
# the problem has null directions and lambda = 0 (elsewhere the matrix is nonsingular).
SINGULAR_PIVOT_REL = 1e-16


def ld_matrix(rows, r, c):
    return np.array(rows, dtype=LD).reshape(r, c)


def solve_ld(A, b, truncate):
    """A x = b in long double, Gaussian elimination with complete pivoting, after scaling rows
    and columns by powers of 2 (exact). With `truncate`, pivots below SINGULAR_PIVOT_REL of the
    largest end the elimination and the remaining unknowns are 0 (a solution of a consistent
    singular system)."""
    A = A.astype(LD).copy()
    b = b.astype(LD).copy()
    n = A.shape[0]
    rs = np.array([LD(2.0) ** -np.round(np.log2(float(max(np.max(np.abs(A[i])), 1e-300))))
                   for i in range(n)], dtype=LD)
    A *= rs[:, None]
    b *= rs
    cs = np.array([LD(2.0) ** -np.round(np.log2(float(max(np.max(np.abs(A[:, j])), 1e-300))))
                   for j in range(n)], dtype=LD)
    A *= cs[None, :]
    perm = np.arange(n)
    amax = np.max(np.abs(A))
    rank = n
    for k in range(n):
        sub = np.abs(A[k:, k:])
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        i += k
        j += k
        if truncate and sub[i - k, j - k] <= SINGULAR_PIVOT_REL * amax:
            rank = k
            break
        A[[k, i]] = A[[i, k]]
        b[[k, i]] = b[[i, k]]
        A[:, [k, j]] = A[:, [j, k]]
        perm[[k, j]] = perm[[j, k]]
        piv = A[k, k]
        f = A[k + 1:, k] / piv
        A[k + 1:, k:] -= f[:, None] * A[k, k:][None, :]
        b[k + 1:] -= f * b[k]
    y = np.zeros(n, dtype=LD)
    for k in range(rank - 1, -1, -1):
        y[k] = (b[k] - A[k, k + 1:rank] @ y[k + 1:rank]) / A[k, k]
    x = np.zeros(n, dtype=LD)
    x[perm] = y
    return x * cs


class Problem:
    def __init__(self, inst):
        n, m = inst["n"], inst["m"]
        self.n, self.m = n, m
        self.B = ld_matrix(inst["B"], n, m)
        S = ld_matrix(inst["S"], n, n)
        Z = ld_matrix(inst["Z"], n, n)
        self.Kp = ld_matrix(inst["K_prev"], m, n)
        self.z = np.array(inst["z"], dtype=LD)
        self.x = np.array(inst["x"], dtype=LD)
        self.c = LD(inst["c"])
        self.eta, self.beta, self.lam = LD(inst["eta"]), LD(inst["beta"]), LD(inst["lambda"])
        self.constrained = bool(inst["constrained"])
        self.radius = LD(inst["radius"])
        # The rank rule of docs R2 (gamma_k tr S + Jacobi's error), applied to numpy's
        # eigenvalues of the double S.
        S64 = np.array(inst["S"], dtype=float).reshape(n, n)
        S64 = 0.5 * (S64 + S64.T)
        k = max(int(inst.get("s_terms", 0)), 0)
        ku = 0.5 * EPS * k
        gamma_k = ku / (1.0 - ku) if ku < 1.0 else float("inf")
        tol = (gamma_k * max(0.0, float(np.trace(S64))) +
               JACOBI_EIGEN_ERROR_FACTOR * n * EPS * float(np.linalg.norm(S64)))
        evals, evecs = np.linalg.eigh(S64)
        null = evals <= tol
        self.null_dims = int(np.sum(null))
        kept = evals[~null]
        self.s_max = float(kept.max()) if kept.size else 0.0
        self.s_min = float(kept.min()) if kept.size else 0.0
        S = LD(0.5) * (S + S.T)
        if self.null_dims:
            Vn = evecs[:, null].astype(LD)
            Vr = evecs[:, ~null].astype(LD)
            # S restricted to its kept eigen-directions, Z with its null-direction part removed.
            S = Vr @ np.diag(kept.astype(LD)) @ Vr.T if kept.size else np.zeros((n, n), LD)
            Z = Z - (Z @ Vn) @ Vn.T
        self.S, self.Z = S, Z
        # vec conventions (row-major k = vec(K)): vec(B K x) = kron(B, x') k,
        # vec(B K) = kron(B, I) k, vec(B'B K S) = kron(B'B, S) k.
        self.Mx = np.kron(self.B, self.x.reshape(1, n))
        self.T = np.kron(self.B, np.eye(n, dtype=LD))
        self.Hq = (self.eta + self.beta) * np.kron(self.B.T @ self.B, self.S)
        self.gq = self.eta * (self.B.T @ self.Z).reshape(-1)
        self.dp = (self.B @ self.Kp).reshape(-1)

    def parts(self, K):
        Y = self.B @ K
        lin = self.eta * np.sum(self.Z * Y)
        quad = (self.eta + self.beta) / 2 * np.sum((Y @ self.S) * Y)
        nd = np.sqrt(np.sum((Y - self.B @ self.Kp) ** 2))
        return lin, quad, nd

    def objective(self, K):
        lin, quad, nd = self.parts(K)
        return self.eta * self.c / 2 + lin + quad + self.lam * nd

    def xhat(self, K):
        return self.z + self.B @ K @ self.x

    def residual(self, u, active):
        """KKT residual E(u) and its Jacobian, u = (vec K[, nu])."""
        nk = self.m * self.n
        k = u[:nk]
        delta = self.T @ k - self.dp
        nd = np.sqrt(delta @ delta)
        E = self.Hq @ k + self.gq
        J = self.Hq.copy()
        if self.lam > 0:
            E = E + self.lam * (self.T.T @ delta) / nd
            P = np.eye(delta.size, dtype=LD) / nd - np.outer(delta, delta) / nd ** 3
            J = J + self.lam * self.T.T @ P @ self.T
        if not active:
            return E, J
        nu = u[nk]
        w = self.z + self.Mx @ k
        E = E + nu * (self.Mx.T @ w)
        J = J + nu * (self.Mx.T @ self.Mx)
        Ef = np.concatenate([E, [(w @ w - self.radius ** 2) / 2]])
        Jf = np.zeros((nk + 1, nk + 1), dtype=LD)
        Jf[:nk, :nk] = J
        Jf[:nk, nk] = self.Mx.T @ w
        Jf[nk, :nk] = self.Mx.T @ w
        return Ef, Jf

    def scales(self, u, active):
        """The size of each equation's terms (the residual is measured against them)."""
        nk = self.m * self.n
        k = u[:nk]
        st = (np.abs(self.Hq) @ np.abs(k) + np.abs(self.gq) +
              self.lam * np.sqrt(np.sum(self.T.T ** 2, axis=1)))
        if not active:
            return st
        w = self.z + self.Mx @ k
        st = st + np.abs(u[nk]) * (np.abs(self.Mx.T) @ np.abs(w))
        zx = np.abs(self.z) + np.abs(self.Mx) @ np.abs(k)
        return np.concatenate([st, [(zx @ zx + self.radius ** 2) / 2]])

    def polish(self, u0, active):
        """Full Newton steps (the first can increase the residual when cvxopt's point is far
        along a weak direction of S; a monotone line search then stalls); the best iterate is
        kept, and the iteration ends after STALL_STEPS steps without a new best once the residual
        is below FLOOR_REGION (its rounding floor), or at MAX_NEWTON."""
        truncate = self.null_dims > 0 and self.lam == 0
        u = u0.astype(LD).copy()
        best_u, best_r = u, np.inf
        stall = 0
        it = 0
        for it in range(1, MAX_NEWTON + 1):
            E, J = self.residual(u, active)
            r = np.max(np.abs(E) / self.scales(u, active))
            if not np.isfinite(r):
                break
            if r < best_r:
                best_u, best_r, stall = u, r, 0
            elif best_r <= FLOOR_REGION:
                stall += 1
                if stall >= STALL_STEPS:
                    break
            if r == 0:
                break
            u = u + solve_ld(J, -E, truncate)
        return best_u, float(best_r), it


def cvxopt_start(inst, prob):
    """cvxopt's K for the problem read as above, on a copy scaled to O(1): the objective
    divided by s_max, the constraint's z, x, radius by ||x|| (the same K is optimal)."""
    n = prob.n
    fs = prob.s_max if prob.s_max > 0 else 1.0
    sx = float(np.linalg.norm(np.array(inst["x"], dtype=float))) or 1.0
    scaled = dict(inst)
    scaled.update({
        "S": (prob.S.astype(float) / fs).tolist(),
        "Z": (prob.Z.astype(float) / fs).tolist(),
        "c": inst["c"] / fs,
        "lambda": inst["lambda"] / fs,
        "z": (np.array(inst["z"], dtype=float) / sx).tolist(),
        "x": (np.array(inst["x"], dtype=float) / sx).tolist(),
        "radius": inst["radius"] / sx,
        "norm": "frobenius",
    })
    r = cvxopt_reference.solve(scaled)
    return np.array(r["K"], dtype=float).reshape(prob.m, n), r


def solve(inst):
    prob = Problem(inst)
    n, m = prob.n, prob.m
    out = {"id": inst["id"], "null_dims": prob.null_dims, "s_max": prob.s_max,
           "s_min": prob.s_min}
    K0, r0 = cvxopt_start(inst, prob)
    out["cvxopt_tol"] = r0.get("tol")
    if r0.get("infeasible"):
        out["status"] = "infeasible (not a case of this test)"
        return out
    if prob.lam > 0 and np.linalg.norm(prob.B @ (K0 - prob.Kp.astype(float))) <= \
            1e-6 * (1.0 + np.linalg.norm(prob.B @ prob.Kp.astype(float))):
        out["status"] = "zero step (lambda term not differentiable at the optimum)"
        return out
    k0 = K0.reshape(-1).astype(LD)
    u, res, its = prob.polish(k0, False)
    active = False
    nu = 0.0
    if prob.constrained:
        K = u.reshape(m, n)
        w = prob.xhat(K)
        if np.sqrt(w @ w) > prob.radius:
            active = True
            # nu's start: least squares on the stationarity at cvxopt's K.
            E, _ = prob.residual(k0, False)
            g = prob.Mx.T @ (prob.z + prob.Mx @ k0)
            nu0 = max(LD(0), -(g @ E) / (g @ g))
            u, res, its2 = prob.polish(np.concatenate([k0, [nu0]]), True)
            its += its2
            nu = float(u[-1])
    K = u[:m * n].reshape(m, n)
    Ko = ld_matrix(inst["K_ours"], m, n)
    w_ref, w_our = prob.xhat(K), prob.xhat(Ko)
    # nu >= 0, up to rounding: with lambda = 0 and a free direction (x has a component in
    # null(S)) the constraint costs nothing, and nu = 0 is polished to a rounding-sized value,
    # whose term in the stationarity is below 1e-12 of the terms' size.
    nu_term = -nu * float(np.max(np.abs(prob.Mx.T @ w_ref)))
    nu_ok = nu >= 0 or nu_term <= 1e-12 * float(np.max(prob.scales(u, active)[:m * n]))
    out.update({
        "status": "ok" if nu_ok else "negative multiplier",
        "K": K.astype(float).tolist(),
        "active": active,
        "nu": nu,
        "objective_ref": float(prob.objective(K)),
        "objective_diff": float(prob.objective(Ko) - prob.objective(K)),
        "constraint_ref": float(np.sqrt(w_ref @ w_ref)),
        "constraint_ours": float(np.sqrt(w_our @ w_our)),
        "kkt_residual": res,
        "iterations": its,
        "cvxopt_distance": float(np.linalg.norm(K0 - K.astype(float)) /
                                 max(1e-300, float(np.linalg.norm(K.astype(float))))),
    })
    return out


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: alice_kkt_polish.py in.json out.json")
    with open(sys.argv[1]) as f:
        data = json.load(f)
    results = [solve(inst) for inst in data["instances"]]
    with open(sys.argv[2], "w") as f:
        json.dump({"results": results}, f)


if __name__ == "__main__":
    main()
