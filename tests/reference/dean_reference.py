#!/usr/bin/env python3
"""Independent reference for the Dean et al. 2018 baselines (worker/estimation, ofu, nominal).

Written from SPEC.md section 4 with numpy/scipy only (no alicebench code). Reads a JSON list of
problems from argv[1] and writes one result per problem to argv[2]. Matrices are nested lists.

  {"kind": "ridge", "X", "U", "Xn", "reg"}            ridge least squares of [A B]
      -> {"theta", "V", "logdet", "sigma_hat"}
  {"kind": "dare", "A", "B", "Q", "R"}                 -> {"P", "K"}   (u = K x)
  {"kind": "tracep_fd", "A", "B", "Q", "R", "h"}       central differences of tr P(theta)
      -> {"grad"}
  {"kind": "project", "M", "c", "V", "eps"}            argmin ||theta - M||_F over the ellipsoid
      tr((theta - c) V (theta - c)') <= eps, by SLSQP (a general NLP solver)  -> {"theta"}
  {"kind": "ofu_pgd", "theta_hat", "V", "eps", "Q", "R", "step", "max_iters", "rel_tol"}
      projected gradient on tr P as their ofu_pgd describes it, with scipy's DARE and
      Lyapunov solvers and brentq for the projection  -> {"theta", "iterations"}
"""
import json
import sys

import numpy as np
import scipy.linalg
import scipy.optimize


def dare(A, B, Q, R):
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return P, K


def trace_p(theta, n, Q, R):
    return np.trace(dare(theta[:, :n], theta[:, n:], Q, R)[0])


def grad_per_entry(theta, n, Q, R):
    A, B = theta[:, :n], theta[:, n:]
    P, K = dare(A, B, Q, R)
    Ac = A + B @ K
    IK = np.vstack((np.eye(n), K))
    g = np.zeros_like(theta)
    for i in range(theta.shape[0]):
        for j in range(theta.shape[1]):
            U = np.zeros_like(theta)
            U[i, j] = 1.0
            T = Ac.T @ P @ U @ IK
            T = T + T.T
            # D = Ac' D Ac + T
            D = scipy.linalg.solve_discrete_lyapunov(Ac.T, T)
            g[i, j] = np.trace(D)
    return g


def project_brentq(M, c, V, eps):
    D = M - c
    if np.trace(D @ V @ D.T) <= eps:
        return M
    w, Qv = np.linalg.eigh(V)
    t = np.sum((D @ Qv) ** 2, axis=0)

    def f(lam):
        return eps - np.sum(w * t / (1 + lam * w) ** 2)

    hi = 1.0
    while f(hi) <= 0:
        hi *= 2
    lam = scipy.optimize.brentq(f, 0, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    return c + (D @ Qv) @ np.diag(1 / (1 + lam * w)) @ Qv.T


def ofu_pgd(p):
    theta_hat = np.array(p["theta_hat"], dtype=float)
    V = np.array(p["V"], dtype=float)
    eps = float(p["eps"])
    Q = np.array(p["Q"], dtype=float)
    R = np.array(p["R"], dtype=float)
    n = theta_hat.shape[0]
    cur = theta_hat.copy()
    f_cur = trace_p(cur, n, Q, R)
    it = 0
    for it in range(int(p["max_iters"])):
        nxt = project_brentq(cur - p["step"] * grad_per_entry(cur, n, Q, R), theta_hat, V, eps)
        f_next = trace_p(nxt, n, Q, R)
        if abs((f_cur - f_next) / f_cur) <= p["rel_tol"]:
            break
        cur, f_cur = nxt, f_next
    else:
        it = int(p["max_iters"])
    return {"theta": cur.tolist(), "iterations": it}


def main():
    with open(sys.argv[1]) as f:
        problems = json.load(f)
    out = []
    for p in problems:
        kind = p["kind"]
        if kind == "ridge":
            X = np.array(p["X"], dtype=float)
            U = np.array(p["U"], dtype=float)
            Y = np.array(p["Xn"], dtype=float)
            Z = np.hstack((X, U))
            d = Z.shape[1]
            V = Z.T @ Z + p["reg"] * np.eye(d)
            theta = np.linalg.solve(V, Z.T @ Y).T
            E = Y - Z @ theta.T
            sigma_hat = E.T @ E / max(1, Z.shape[0] - d)
            out.append({"theta": theta.tolist(), "V": V.tolist(),
                        "logdet": float(np.linalg.slogdet(V)[1]),
                        "sigma_hat": sigma_hat.tolist()})
        elif kind == "dare":
            P, K = dare(*(np.array(p[k], dtype=float) for k in ("A", "B", "Q", "R")))
            out.append({"P": P.tolist(), "K": K.tolist()})
        elif kind == "tracep_fd":
            A = np.array(p["A"], dtype=float)
            B = np.array(p["B"], dtype=float)
            Q = np.array(p["Q"], dtype=float)
            R = np.array(p["R"], dtype=float)
            n = A.shape[0]
            theta = np.hstack((A, B))
            h = p["h"]
            g = np.zeros_like(theta)
            for i in range(theta.shape[0]):
                for j in range(theta.shape[1]):
                    E = np.zeros_like(theta)
                    E[i, j] = h
                    g[i, j] = (trace_p(theta + E, n, Q, R) - trace_p(theta - E, n, Q, R)) / (2 * h)
            out.append({"grad": g.tolist()})
        elif kind == "project":
            M = np.array(p["M"], dtype=float)
            c = np.array(p["c"], dtype=float)
            V = np.array(p["V"], dtype=float)
            eps = float(p["eps"])
            shape = M.shape

            def obj(v):
                return np.sum((v.reshape(shape) - M) ** 2)

            def jac(v):
                return 2 * (v.reshape(shape) - M).ravel()

            def con(v):
                D = v.reshape(shape) - c
                return eps - np.trace(D @ V @ D.T)

            def con_jac(v):
                D = v.reshape(shape) - c
                return (-2 * D @ V).ravel()

            res = scipy.optimize.minimize(
                obj, c.ravel(), jac=jac, method="SLSQP",
                constraints=[{"type": "ineq", "fun": con, "jac": con_jac}],
                options={"ftol": 1e-15, "maxiter": 1000})
            out.append({"theta": res.x.reshape(shape).tolist(), "success": bool(res.success)})
        elif kind == "ofu_pgd":
            out.append(ofu_pgd(p))
        else:
            raise ValueError(kind)
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
