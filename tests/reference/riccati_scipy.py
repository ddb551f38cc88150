#!/usr/bin/env python3
"""Independent reference for worker/riccati: scipy.linalg's DARE and discrete Lyapunov solvers.

Reads a JSON list of problems {"kind": "dare", "A", "B", "Q", "R"} or {"kind": "dlyap", "A", "W"}
(matrices as nested lists) from argv[1]; writes the solutions {"P": ..., "K": ...} / {"X": ...}
to argv[2]. K uses alicebench's sign, u = K x: K = -(R + B'PB)^{-1} B'PA.
"""
import json
import sys

import numpy as np
import scipy.linalg


def main():
    with open(sys.argv[1]) as f:
        problems = json.load(f)
    out = []
    for p in problems:
        A = np.array(p["A"], dtype=float)
        if p["kind"] == "dare":
            B = np.array(p["B"], dtype=float)
            Q = np.array(p["Q"], dtype=float)
            R = np.array(p["R"], dtype=float)
            P = scipy.linalg.solve_discrete_are(A, B, Q, R)
            K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
            out.append({"P": P.tolist(), "K": K.tolist()})
        else:
            W = np.array(p["W"], dtype=float)
            X = scipy.linalg.solve_discrete_lyapunov(A, W)
            out.append({"X": X.tolist()})
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
