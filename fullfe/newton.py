"""Newton's method with the exact Jacobian and an admissibility line search.

The line search first halves the step until ``J > 1`` (and positive in-plane
and hoop stretches) hold at every quadrature point — the free energy has a log
singularity at the dry state, so an iterate outside is meaningless — and then
backtracks while the Euclidean residual norm does not decrease (Armijo-like with the
Jacobian of the next iteration reused, so an accepted step costs no extra
assembly). Dirichlet data are condensed: only free dofs are solved for.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

MAX_ITERATIONS = 14
STEP_TOLERANCE = 1e-9  # max |update| in non-dimensional u and mu/RT
MAX_HALVINGS = 12


@dataclass
class NewtonStats:
    iterations: int = 0
    assembly_s: float = 0.0
    solve_s: float = 0.0
    last_update_location: int | None = None  # dof of the largest update when it failed
    converged: bool = False
    reason: str = ""


@dataclass
class Timers:
    assembly_s: float = 0.0
    solve_s: float = 0.0
    newton_iterations: int = 0
    failed_solves: int = 0
    extra: dict = field(default_factory=dict)


def _norm(R, free):
    # Euclidean: the exact-Jacobian Newton direction is a descent direction
    # for ||R||_2 (not for the max norm, where the line search can stall)
    return float(np.linalg.norm(R[free])) if free.size else 0.0


def solve(disc, x_start, J_old, dtau, free, timers: Timers, F_old=None, viscosity=0.0):
    """Solve ``R(x) = 0`` on the free dofs from ``x_start`` (Dirichlet values
    already set in ``x_start``). Returns (x, R at x, stats)."""
    stats = NewtonStats()
    x = x_start.copy()
    if not disc.admissible(x):
        stats.reason = "start outside J > 1"
        return x, None, stats
    t0 = time.perf_counter()
    R, K = disc.assemble(x, J_old, dtau, F_old=F_old, viscosity=viscosity)
    timers.assembly_s += time.perf_counter() - t0
    norm = _norm(R, free)
    for it in range(MAX_ITERATIONS):
        t0 = time.perf_counter()
        try:
            Kff = K[free][:, free].tocsc()
            delta_f = spla.spsolve(Kff, -R[free])
        except RuntimeError as error:  # singular factor
            stats.reason = f"linear solve failed: {error}"
            break
        timers.solve_s += time.perf_counter() - t0
        if not np.all(np.isfinite(delta_f)):
            stats.reason = "non-finite Newton update"
            break
        delta = np.zeros_like(x)
        delta[free] = delta_f
        stats.iterations += 1
        timers.newton_iterations += 1
        alpha = 1.0
        accepted = False
        for _ in range(MAX_HALVINGS):
            trial = x + alpha * delta
            if disc.admissible(trial):
                t0 = time.perf_counter()
                R_trial, K_trial = disc.assemble(trial, J_old, dtau, F_old=F_old, viscosity=viscosity)
                timers.assembly_s += time.perf_counter() - t0
                norm_trial = _norm(R_trial, free)
                if norm_trial <= (1.0 - 1e-4 * alpha) * norm or alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE:
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            stats.reason = "line search failed"
            stats.last_update_location = int(free[np.argmax(np.abs(delta_f))])
            break
        x, R, K, norm = trial, R_trial, K_trial, norm_trial
        if alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE:
            stats.converged = True
            return x, R, stats
    else:
        stats.reason = f"no convergence in {MAX_ITERATIONS} iterations"
        stats.last_update_location = int(free[np.argmax(np.abs(delta_f))])
    timers.failed_solves += 1
    return x, None, stats
