"""Outside baseline for `cargo bench --bench identify`: the same clamped Sarosi fit (Eq. 3, P in
bar gauge, eps in percent) from the same start points, by SciPy's least_squares(method="lm"),
with the same analytic Jacobian and tolerances.

Residual of point i: law - F where F > 0; max(law, 0) - F where F = 0 (as pamexo).

usage: python3 scipy_fit.py <problem.txt>   (lines: "tol <ftol> <xtol> <gtol>", "reps <n>",
"point <P bar> <eps %> <F N>", "start <a> <b> <c> <d> <e> <f>")
prints: "median_seconds <s> best_cost <c> nfev <n>"
"""
import sys
import time

import numpy as np
from scipy.optimize import least_squares


def main():
    pts, starts, tol, reps = [], [], None, 3
    for line in open(sys.argv[1]):
        w = line.split()
        if not w:
            continue
        if w[0] == "point":
            pts.append([float(v) for v in w[1:]])
        elif w[0] == "start":
            starts.append([float(v) for v in w[1:]])
        elif w[0] == "tol":
            tol = [float(v) for v in w[1:]]
        elif w[0] == "reps":
            reps = int(w[1])
    pts = np.array(pts)
    P, E, F = pts[:, 0], pts[:, 1], pts[:, 2]
    pulling = F > 0

    def law(x):
        a, b, c, d, e, f = x
        return (a * P + b) * np.exp(c * E) + d * P * E + e * P + f

    def fun(x):
        m = law(x)
        return np.where(pulling | (m > 0), m, 0.0) - F

    def jac(x):
        a, b, c, d, e, f = x
        ex = np.exp(c * E)
        j = np.column_stack([P * ex, ex, (a * P + b) * E * ex, P * E, P, np.ones_like(P)])
        active = pulling | (law(x) > 0)
        j[~active] = 0.0
        return j

    times, best, nfev = [], None, 0
    for _ in range(reps):
        t0 = time.perf_counter()
        best, nfev = None, 0
        for x0 in starts:
            r = least_squares(fun, x0, jac=jac, method="lm", ftol=tol[0], xtol=tol[1], gtol=tol[2])
            nfev += r.nfev
            if best is None or r.cost < best:
                best = r.cost
        times.append(time.perf_counter() - t0)
    times.sort()
    print(f"median_seconds {times[len(times) // 2]:.9g} best_cost {best:.12g} nfev {nfev}")


if __name__ == "__main__":
    main()
