"""Outside baseline for `cargo bench`: the same equations and parameters as pamexo's wrist
model (see cvode_wrist.c for the list), integrated by SciPy's solve_ivp (LSODA), one call per
valve segment so that no step crosses a switch.

usage: python3 scipy_wrist.py <params.txt> <solution-out.txt>
prints: "median_seconds <s> steps <n> rhs <n>"

usage: python3 scipy_wrist.py --sweep <params1.txt> <params2.txt> ...
runs each once in this process, as a sweep would, with metrics only (the reached range of the
first angle), and prints: "total_seconds <s> runs <n> ranges <r1> <r2> ..."
"""
import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp


def read_params(path):
    tok = open(path).read().split()
    pos = 0

    def expect(key):
        nonlocal pos
        if tok[pos] != key:
            raise SystemExit(f"params: expected {key}, got {tok[pos]}")
        pos += 1

    def num():
        nonlocal pos
        pos += 1
        return float(tok[pos - 1])

    p = {}
    expect("dims"); p["nd"] = int(num()); p["nm"] = int(num())
    expect("gas"); p["R"] = num(); p["gamma"] = num()
    expect("env"); p["patm"] = num(); p["psup"] = num(); p["T"] = num()
    expect("poly"); p["kc"] = num(); p["kd"] = num(); p["kb"] = num()
    expect("reg"); p["rlin"] = num()
    p["joints"] = []
    for _ in range(p["nd"]):
        expect("joint"); p["joints"].append([num() for _ in range(4)])
    p["muscles"] = []
    for _ in range(p["nm"]):
        expect("muscle"); p["muscles"].append([num() for _ in range(16)])
    expect("switches"); ns = int(num())
    p["switches"] = []
    for _ in range(ns):
        t = num()
        p["switches"].append((t, [int(num()) for _ in range(p["nm"])]))
    expect("grid"); p["t_end"] = num(); p["dt"] = num()
    n = 2 * p["nd"] + p["nm"]
    expect("y0"); p["y0"] = [num() for _ in range(n)]
    expect("tol"); p["tol"] = [num() for _ in range(4)]
    expect("reps"); p["reps"] = int(num())
    return p


def make_rhs(p, valves):
    g, R, T = p["gamma"], p["R"], p["T"]
    bstar = (2 / (g + 1)) ** (g / (g - 1))
    ks = math.sqrt(g / R * (2 / (g + 1)) ** ((g + 1) / (g - 1)))
    ku = math.sqrt(2 * g / (R * (g - 1)))
    rlin = p["rlin"]
    sqrt_t = math.sqrt(T)

    def shape(r):
        if r <= bstar:
            return ks
        return ku * r ** (1 / g) * math.sqrt(max(1 - r ** ((g - 1) / g), 0.0))

    def flow(ca, pa, pb):
        sgn, pu, pd = (1.0, pa, pb) if pa >= pb else (-1.0, pb, pa)
        if pu <= 0:
            return 0.0
        r = pd / pu
        phi = shape(rlin) * (1 - r) / (1 - rlin) if (rlin > 0 and r > rlin) else shape(r)
        return sgn * ca / sqrt_t * pu * phi

    nd = p["nd"]
    muscles = []
    for m in p["muscles"]:
        L0, B, n, Vd, eps_m, a0, a1, count, cac, cad, sa, sb, sc, sd, se, sf = m
        c4 = 4 * math.pi * n * n
        vfloor = 1e-3 * L0 * (B * B - L0 * L0) / c4 + Vd
        muscles.append((L0, B, c4, Vd, L0 * (1 - eps_m), (a0, a1), count, cac, cad, sa, sb, sc, sd, se, sf, vfloor))
    joints = p["joints"]
    patm, psup = p["patm"], p["psup"]
    kc, kd, kb = p["kc"], p["kd"], p["kb"]

    def rhs(t, y):
        dy = np.empty_like(y)
        tau = [0.0, 0.0]
        for i, (L0, B, c4, Vd, Lm, arm, count, cac, cad, sa, sb, sc, sd, se, sf, vfloor) in enumerate(muscles):
            L, Ld = Lm, 0.0
            for k in range(nd):
                L -= arm[k] * y[2 * k]
                Ld -= arm[k] * y[2 * k + 1]
            P = y[2 * nd + i]
            V = L * (B * B - L * L) / c4 + Vd
            Vdot = (B * B - 3 * L * L) / c4 * Ld
            if V < vfloor:
                V, Vdot = vfloor, 0.0
            s = valves[i]
            md = flow(cac, psup, P) if s == 1 else (-flow(cad, P, patm) if s == -1 else 0.0)
            kk = kb if s == 0 else (kc if md > 0 else (kd if md < 0 else kb))
            dy[2 * nd + i] = kk * (R * T * md - P * Vdot) / V
            eps = (L0 - L) / L0
            pg = P - patm
            F = max((sa * pg + sb) * math.exp(sc * eps) + sd * pg * eps + se * pg + sf, 0.0)
            for k in range(nd):
                tau[k] += count * arm[k] * F
        for k, (I, Bv, Bj, kj) in enumerate(joints):
            dy[2 * k] = y[2 * k + 1]
            dy[2 * k + 1] = (tau[k] - (Bv + Bj) * y[2 * k + 1] - kj * y[2 * k]) / I
        return dy

    return rhs


def run(p):
    nd, nm = p["nd"], p["nm"]
    n = 2 * nd + nm
    rtol, aa, aw, ap = p["tol"]
    atol = np.array([aa, aw] * nd + [ap] * nm)
    rows = int(math.floor(p["t_end"] / p["dt"] * (1 + 1e-12))) + 1
    grid = np.arange(rows) * p["dt"]
    out = np.empty((rows, n))
    y = np.array(p["y0"], dtype=float)
    sw = p["switches"]
    nfev = 0
    row = 0
    for s, (ta, valves) in enumerate(sw):
        if ta >= p["t_end"] and s > 0:
            break
        tb = min(sw[s + 1][0], p["t_end"]) if s + 1 < len(sw) else p["t_end"]
        last = tb >= p["t_end"]
        slack = 1e-12 * max(abs(tb), 1)
        sel = (grid >= ta - slack) & ((grid <= tb + slack) if last else (grid < tb - slack))
        idx = np.nonzero(sel)[0]
        if tb > ta:
            t_out = np.clip(grid[idx], ta, tb)
            ends_on_grid = len(t_out) > 0 and t_out[-1] >= tb
            t_eval = t_out if ends_on_grid else np.concatenate([t_out, [tb]])
            sol = solve_ivp(make_rhs(p, valves), (ta, tb), y, method="LSODA", t_eval=t_eval, rtol=rtol, atol=atol)
            if not sol.success:
                raise SystemExit(f"LSODA failed at segment {s}: {sol.message}")
            out[idx] = sol.y[:, : len(idx)].T
            y = sol.y[:, -1].copy()
            nfev += sol.nfev

        else:
            out[idx] = y
        row += len(idx)
        if last:
            break
    return out, nfev


def sweep(paths):
    params = [read_params(path) for path in paths]
    t0 = time.perf_counter()
    ranges = []
    for p in params:
        out, _ = run(p)
        theta = np.degrees(out[:, 0])  # the first angle (state slot 0), degrees
        ranges.append(theta.max() - theta.min())
    total = time.perf_counter() - t0
    print(f"total_seconds {total:.9g} runs {len(params)} ranges " + " ".join(f"{r:.17g}" for r in ranges))


def main():
    if sys.argv[1] == "--sweep":
        return sweep(sys.argv[2:])
    p = read_params(sys.argv[1])
    times = []
    for _ in range(p["reps"]):
        t0 = time.perf_counter()
        out, nfev = run(p)
        times.append(time.perf_counter() - t0)
    times.sort()
    np.savetxt(sys.argv[2], out, fmt="%.17g")
    # LSODA does not report its step count through solve_ivp
    print(f"median_seconds {times[len(times) // 2]:.9g} steps na rhs {nfev}")


if __name__ == "__main__":
    main()
