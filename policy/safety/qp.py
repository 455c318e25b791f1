"""Small dense QPs behind one interface: DAQP (dual active set) and OSQP (ADMM).

Both solve

    min_x  1/2 x^T H x + f^T x   s.t.  lower_A <= A x,   lb <= x <= ub

with n = 7 variables and m <= `max_rows` inequality rows. OSQP is set up once with a dense
sparsity pattern of `max_rows` rows and updated in place each step (unused rows get infinite
bounds), warm-started from its previous solution; DAQP takes the dense arrays directly. Which
is faster is measured by `studio.bench.filter` (DAQP is the default: an active-set method on 7
variables is exact and finishes in a few pivots).
"""

from __future__ import annotations

import time
from enum import Enum
from typing import NamedTuple, Protocol

import numpy as np

from policy.safety.errors import SafetyConfigError

INF = 1e30


class QpStatus(str, Enum):
    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    FAILED = "failed"


class QpSolution(NamedTuple):
    x: np.ndarray | None
    status: QpStatus
    solve_time_us: float


class QpSolver(Protocol):
    name: str

    def solve(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        lower_A: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
    ) -> QpSolution: ...


class DaqpSolver:
    name = "daqp"

    def __init__(self, n: int = 7, max_rows: int = 128) -> None:
        import daqp  # noqa: F401  (fail in the constructor if missing)

        self._daqp = daqp
        self.n = n
        self.max_rows = max_rows
        self._sense = np.zeros(n + max_rows, dtype=np.int32)
        self._upper = np.full(n + max_rows, INF)

    def solve(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        lower_A: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
    ) -> QpSolution:
        m = len(A)
        upper = self._upper[: self.n + m].copy()
        upper[: self.n] = ub
        lower = np.concatenate((lb, lower_A))
        t0 = time.perf_counter()
        x, _, exitflag, _ = self._daqp.solve(H, f, A, upper, lower, self._sense[: self.n + m])
        dt_us = (time.perf_counter() - t0) * 1e6
        if exitflag == 1:
            return QpSolution(np.asarray(x, dtype=float), QpStatus.OPTIMAL, dt_us)
        if exitflag == -1:
            return QpSolution(None, QpStatus.INFEASIBLE, dt_us)
        return QpSolution(None, QpStatus.FAILED, dt_us)


class OsqpSolver:
    name = "osqp"

    def __init__(self, n: int = 7, max_rows: int = 128) -> None:
        import osqp
        import scipy.sparse as sp

        self.n, self.max_rows = n, max_rows
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC: column-major
        self._P_rows, self._P_cols = rows[order], cols[order]
        P = sp.csc_matrix((np.ones(len(rows)), (self._P_rows, self._P_cols)), shape=(n, n))
        nA = n + max_rows
        A = sp.csc_matrix(
            (np.ones(nA * n), np.tile(np.arange(nA), n), np.arange(0, nA * n + 1, nA)),
            shape=(nA, n),
        )
        self._A_full = np.zeros((nA, n))
        self._A_full[:n] = np.eye(n)
        self._lower = np.full(nA, -np.inf)
        self._upper = np.full(nA, np.inf)
        self._osqp = osqp
        self._prob = osqp.OSQP()
        self._prob.setup(
            P,
            np.zeros(n),
            A,
            self._lower,
            self._upper,
            verbose=False,
            eps_abs=1e-8,
            eps_rel=1e-8,
            polishing=True,
            warm_starting=True,
            max_iter=4000,
        )
        self._solved = {osqp.SolverStatus.OSQP_SOLVED}
        self._infeasible = {
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        }

    def solve(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        lower_A: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
    ) -> QpSolution:
        n, m = self.n, len(A)
        if m > self.max_rows:
            raise SafetyConfigError(f"OSQP set up for {self.max_rows} rows, got {m}")
        self._A_full[n : n + m] = A
        self._A_full[n + m :] = 0.0
        self._lower[:n], self._upper[:n] = lb, ub
        self._lower[n : n + m] = lower_A
        self._lower[n + m :] = -np.inf
        t0 = time.perf_counter()
        self._prob.update(
            Px=H[self._P_rows, self._P_cols],
            Ax=self._A_full.ravel(order="F"),
            q=f,
            l=self._lower,
            u=self._upper,
        )
        res = self._prob.solve(raise_error=False)
        dt_us = (time.perf_counter() - t0) * 1e6
        status = res.info.status_val
        if status in self._solved and res.x is not None and np.all(np.isfinite(res.x)):
            return QpSolution(np.array(res.x, dtype=float), QpStatus.OPTIMAL, dt_us)
        if status in self._infeasible:
            return QpSolution(None, QpStatus.INFEASIBLE, dt_us)
        return QpSolution(None, QpStatus.FAILED, dt_us)


SOLVERS: dict[str, type[DaqpSolver] | type[OsqpSolver]] = {"daqp": DaqpSolver, "osqp": OsqpSolver}


def make_solver(name: str, *, n: int = 7, max_rows: int = 128) -> QpSolver:
    try:
        cls = SOLVERS[name]
    except KeyError:
        raise SafetyConfigError(
            f"Unknown QP solver {name!r}; available: {sorted(SOLVERS)}"
        ) from None
    return cls(n=n, max_rows=max_rows)
