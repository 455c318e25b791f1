"""Compiled (numba) bookkeeping of the filter's solve-and-check loop (`SafetyFilter.step`).

Each pass of the loop builds the rows' lower bounds, checks the solver's answer, and after the
exact check of the step sorts the pairs that broke invariance into pairs to add as rows and
rows to tighten by their measured error. As numpy calls (set differences, searches, masks)
this cost ~100 us a pass in Python dispatch; here it is one call each.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def lower_bounds(
    h: np.ndarray, active: np.ndarray, gamma: float, tighten: np.ndarray
) -> np.ndarray:
    """The rows' right-hand sides: -gamma h of a pair outside, -h (its whole depth) of a pair
    already inside, plus its second-order correction `tighten` (per pair; empty: none)."""
    m = active.shape[0]
    out = np.empty(m)
    for r in range(m):
        v = h[active[r]]
        out[r] = -v if v < 0.0 else -gamma * v
        if tighten.shape[0] > 0:
            out[r] += tighten[active[r]]
    return out


@njit(cache=True)
def clip_checked(
    x: np.ndarray, A: np.ndarray, lower: np.ndarray, lb: np.ndarray, ub: np.ndarray, tol: float
) -> tuple[np.ndarray, bool]:
    """A solver's answer clipped to the joint bounds, and whether it is usable: finite, within
    `tol` of every bound before clipping and of every row after."""
    n = x.shape[0]
    out = np.empty(n)
    for j in range(n):
        if not (x[j] >= lb[j] - tol and x[j] <= ub[j] + tol):  # NaN fails too
            return out, False
        out[j] = min(max(x[j], lb[j]), ub[j])
    for r in range(A.shape[0]):
        s = 0.0
        for j in range(n):
            s += A[r, j] * out[j]
        if not s >= lower[r] - tol:
            return out, False
    return out, True


@njit(cache=True)
def sort_violations(
    h: np.ndarray,
    h_end: np.ndarray,
    h_mid: np.ndarray,
    mid_tol: float,
    use_mid: bool,
    dq: np.ndarray,
    A: np.ndarray,
    active: np.ndarray,
):
    """The pairs that break invariance after the step dq, sorted into what the loop does next.

    A pair is bad when h_end < min(h, 0), or (use_mid) h_mid < min(h, 0) - mid_tol. Returns
    (number of bad pairs, bad pairs that are not rows (flat, sorted), the bad rows (indices
    into `active`), each bad row's error e [m]): e = h + A dq - h_end, the linear
    prediction's overshoot at the end (counted only if the end is bad), and with use_mid also
    twice the midpoint's, 2 (h + A dq / 2 - h_mid) (a row lifted by e lifts the midpoint by
    ~e / 2); the larger of the two."""
    n, m = h.shape[0], active.shape[0]
    new = np.empty(n, dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    err = np.empty(m)
    n_bad, n_new, n_rows, r = 0, 0, 0, 0
    for p in range(n):
        floor = min(h[p], 0.0)
        end_bad = h_end[p] < floor
        if not (end_bad or (use_mid and h_mid[p] < floor - mid_tol)):
            continue
        n_bad += 1
        while r < m and active[r] < p:
            r += 1
        if r == m or active[r] != p:
            new[n_new] = p
            n_new += 1
            continue
        s = 0.0
        for j in range(dq.shape[0]):
            s += A[r, j] * dq[j]
        e = h[p] + s - h_end[p] if end_bad else 0.0
        if use_mid:
            e = max(e, 2.0 * (h[p] + 0.5 * s - h_mid[p]))
        rows[n_rows], err[n_rows] = r, e
        n_rows += 1
    return n_bad, new[:n_new], rows[:n_rows], err[:n_rows]


@njit(cache=True)
def merge(active: np.ndarray, new: np.ndarray) -> np.ndarray:
    """The sorted union of two sorted, disjoint index arrays."""
    out = np.empty(active.shape[0] + new.shape[0], dtype=np.int64)
    i, j = 0, 0
    for k in range(out.shape[0]):
        if j == new.shape[0] or (i < active.shape[0] and active[i] < new[j]):
            out[k] = active[i]
            i += 1
        else:
            out[k] = new[j]
            j += 1
    return out
