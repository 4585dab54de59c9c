#!/usr/bin/env python3
"""Outside reference for the planner's potential solve: pyamg on the same grid.

    cargo run --release -p visuomotor -- bench-plan --dump out/bench-plan
    pip install pyamg          # scipy comes with it
    python3 tools/pyamg_reference.py out/bench-plan

Reads the 512 x 512 problem that `visuomotor bench-plan --dump` wrote (cell
kinds, start, goal, tolerance) and solves the same 5-point Laplace problem
(psi = 1 on the goal, 0 on walls and beyond the border) with pyamg's
smoothed-aggregation AMG. It tightens pyamg's own tolerance until the
planner's criterion holds: the residual relative to psi, checked on cells
with psi >= psi(start) / 10. So both stop at the same accuracy. It prints
one JSON line with setup and solve times (median of 5) beside the Rust
full-multigrid time from the same bench run.
"""
import json
import sys
import time

import numpy as np
import pyamg
import scipy.sparse as sp


def focused_residual(psi, free, start, w, h):
    p = np.pad(psi, 1)
    mean = 0.25 * (p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:])
    floor = 0.1 * psi[int(start[1]), int(start[0])]
    sel = free & (psi >= floor) & (psi > 0)
    return float(np.max(np.abs(mean[sel] - psi[sel]) / psi[sel]))


def main(d):
    meta = json.load(open(f"{d}/problem.json"))
    w, h = meta["width"], meta["height"]
    kind = np.fromfile(f"{d}/kind.u8", dtype=np.uint8).reshape(h, w)
    free = kind == 0
    idx = -np.ones((h, w), dtype=np.int64)
    idx[free] = np.arange(free.sum())
    n = int(free.sum())
    rows, cols, vals = [], [], []
    b = np.zeros(n)
    ys, xs = np.nonzero(free)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        yy, xx = ys + dy, xs + dx
        inside = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
        nb_kind = np.full(len(ys), 1, dtype=np.uint8)
        nb_kind[inside] = kind[yy[inside], xx[inside]]
        i = idx[ys, xs]
        f = nb_kind == 0
        rows.append(i[f]); cols.append(idx[yy[f], xx[f]]); vals.append(-np.ones(f.sum()))
        b[i[nb_kind == 2]] += 1.0  # goal neighbours carry psi = 1
    rows.append(np.arange(n)); cols.append(np.arange(n)); vals.append(4.0 * np.ones(n))
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))

    def solve(tol):
        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric")
        t1 = time.perf_counter()
        x = ml.solve(b, tol=tol, accel="cg", maxiter=500)
        t2 = time.perf_counter()
        psi = np.zeros((h, w)); psi[kind == 2] = 1.0; psi[free] = x
        return psi, t1 - t0, t2 - t1

    tol, target = 1e-2, meta["relative_tolerance"]
    while True:
        psi, _, _ = solve(tol)
        r = focused_residual(psi, free, meta["start_px"], w, h)
        if r <= target or tol < 1e-14:
            break
        tol /= 3
    setups, solves = [], []
    for _ in range(5):
        _, s, t = solve(tol)
        setups.append(s * 1e3); solves.append(t * 1e3)
    print(json.dumps({
        "solver": "pyamg smoothed aggregation + CG",
        "pyamg_version": pyamg.__version__,
        "unknowns": n,
        "pyamg_tol_needed": tol,
        "focused_relative_residual": r,
        "setup_ms_median": float(np.median(setups)),
        "solve_ms_median": float(np.median(solves)),
        "total_ms_median": float(np.median(np.array(setups) + np.array(solves))),
        "rust_full_multigrid_ms": meta["full_multigrid_ms"],
    }))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: pyamg_reference.py DIR  (written by: visuomotor bench-plan --dump DIR)")
    main(sys.argv[1])
