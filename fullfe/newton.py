"""Newton's method with an admissibility line search and a reused factorisation.

The Jacobian is exact (``forms.Discretisation.assemble``), but forming and
factorising it costs ~20 residual evaluations on the seed meshes (measured
on seed-disc, 7980 dofs, 2026-12-14: factorisation 0.029 s with
``LU_OPTIONS``, 0.075 s with scipy's defaults; Jacobian 0.013 s, residual
0.002 s, triangular solves 0.001 s), so the factorisation is kept and reused — as
a chord (simplified Newton) iteration — within a step and across steps, and
refreshed at the current iterate as soon as the residual stops contracting
fast (ratio above ``REFRESH_RATIO``), a step is not a descent step, or the
step length ``dtau`` it was built for changed by more than ``DTAU_DRIFT``.
A fresh exact Jacobian gives the usual Newton iteration, so a hard step
degrades to full Newton, never to failure-by-staleness.

The line search first halves the step until ``J > 1`` (and positive in-plane
and hoop stretches) hold at every quadrature point — the free energy has a log
singularity at the dry state, so an iterate outside is meaningless — and then
backtracks until the next Newton correction is smaller than this one (natural
monotonicity test, Deuflhard). A residual-norm test is not used: it mixes
force rows and solvent rows of very different scales, and the exact Newton step
— which converges quadratically — often raises the force residual 100-fold in
its first iteration (measured on seed-disc), so it was backtracked needlessly.
Dirichlet data are condensed: only free dofs are solved for.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse.linalg as spla

if TYPE_CHECKING:
    import scipy.sparse as sp

    from .forms import Discretisation, WetSurface

MAX_ITERATIONS = 30  # chord iterations are cheap; a fresh Jacobian is taken long before
STEP_TOLERANCE = 1e-9  # max |update| in non-dimensional u and mu/RT
MAX_HALVINGS = 12
REFRESH_RATIO = 0.25  # residual contraction worse than this: refresh the factorisation
DTAU_DRIFT = 0.3  # relative change of the step length that invalidates the factorisation
# SuperLU: minimum-degree ordering of A + A^T with diagonal pivots preferred
# (a pivot is swapped only if it is < 1e-6 of its column's largest entry).
# Why diagonal pivots are safe: the u-mu couplings are skew up to a positive
# factor (K_um = -cof N / g, storage part of K_mu = -(g l0/(J0 dtau)) K_um^T), so
# after a diagonal similarity the symmetric part is the mechanical tangent
# (SPD while the drained tangent is stable) and the diffusion block (SPD), plus
# the small mobility-derivative terms. scipy's default (COLAMD, threshold 1.0)
# pivots across the coupling: 2.4x the fill and 2.6x the time on seed-disc
# (docs/parts/fe.md). A zero pivot falls back to the default.
LU_OPTIONS = {"permc_spec": "MMD_AT_PLUS_A", "diag_pivot_thresh": 1e-6, "options": {"SymmetricMode": True}}


@dataclass
class NewtonStats:
    iterations: int = 0
    last_update_location: int | None = None  # dof of the largest update when it failed
    converged: bool = False
    reason: str = ""


@dataclass
class Timers:
    assembly_s: float = 0.0
    solve_s: float = 0.0
    newton_iterations: int = 0
    factorizations: int = 0


class Factorization:
    """The last LU of the condensed Jacobian and what it was built for."""

    def __init__(self) -> None:
        self.lu: spla.SuperLU | None = None
        self.free: np.ndarray | None = None
        self.dtau: float | None = None

    def usable(self, free: np.ndarray, dtau: float) -> bool:
        return (self.lu is not None and self.free is free
                and abs(dtau / self.dtau - 1.0) <= DTAU_DRIFT)

    def drop(self) -> None:
        self.lu = None


def _factorize(A: sp.csc_matrix) -> spla.SuperLU:
    try:
        return spla.splu(A, **LU_OPTIONS)
    except RuntimeError:  # a zero diagonal pivot: scipy's default partial pivoting
        return spla.splu(A)


def solve(disc: Discretisation, x_start: np.ndarray, J_old: np.ndarray, dtau: float, free: np.ndarray, timers: Timers,
          F_old: np.ndarray | None = None, viscosity: float = 0.0, factor: Factorization | None = None,
          surface: tuple[WetSurface, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray | None, NewtonStats]:
    """Solve ``R(x) = 0`` on the free dofs from ``x_start`` (Dirichlet values
    already set in ``x_start``; ``surface``: the Robin data of a flux-limited
    wet surface, passed to ``disc.assemble``). ``factor`` (a :class:`Factorization`) carries
    the LU between calls; ``free`` must be the same array object for reuse.
    Returns (x, R at x, stats)."""
    stats = NewtonStats()
    factor = factor if factor is not None else Factorization()
    x = x_start.copy()
    if not disc.admissible(x):
        stats.reason = "start outside J > 1"
        return x, None, stats

    def residual(state: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        R, _ = disc.assemble(state, J_old, dtau, jacobian=False, F_old=F_old, viscosity=viscosity,
                             surface=surface)
        timers.assembly_s += time.perf_counter() - t0
        return R

    def refactor(state: np.ndarray) -> bool:
        t0 = time.perf_counter()
        _, K = disc.assemble(state, J_old, dtau, F_old=F_old, viscosity=viscosity, surface=surface)
        timers.assembly_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        try:
            factor.lu = _factorize(K[free][:, free].tocsc())
        except RuntimeError as error:  # singular factor
            factor.lu = None
            stats.reason = f"linear solve failed: {error}"
            return False
        finally:
            timers.solve_s += time.perf_counter() - t0
        factor.free, factor.dtau = free, dtau
        timers.factorizations += 1
        return True

    def direction(R: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        d = factor.lu.solve(-R[free])
        timers.solve_s += time.perf_counter() - t0
        return d

    R = residual(x)
    fresh = False
    if not factor.usable(free, dtau):
        if not refactor(x):
            return x, None, stats
        fresh = True
    delta_f = direction(R)
    while stats.iterations < MAX_ITERATIONS:
        if not np.all(np.isfinite(delta_f)):
            if fresh or not refactor(x):
                stats.reason = stats.reason or "non-finite Newton update"
                break
            fresh, delta_f = True, direction(R)
            continue
        stats.iterations += 1
        timers.newton_iterations += 1
        size = float(np.linalg.norm(delta_f))
        alpha, accepted = 1.0, False
        for _ in range(MAX_HALVINGS):
            trial = x.copy()
            trial[free] += alpha * delta_f
            if disc.admissible(trial):
                R_trial = residual(trial)
                next_f = direction(R_trial)
                # natural monotonicity (Deuflhard): the next (simplified) Newton
                # correction must shrink; affine invariant, unlike a residual
                # norm that mixes force and solvent-flux rows of different scales
                theta = float(np.linalg.norm(next_f)) / size if size > 0 else 0.0
                small = alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE
                if theta <= 1.0 - 0.25 * alpha or small:
                    accepted = True
                    break
                if not fresh:
                    break  # a stale chord direction: refresh rather than backtrack
            alpha *= 0.5
        if not accepted:
            if not fresh:
                if not refactor(x):
                    break
                fresh, delta_f = True, direction(R)
                continue
            stats.reason = "line search failed"
            stats.last_update_location = int(free[np.argmax(np.abs(delta_f))])
            break
        converged = alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE
        x, R = trial, R_trial
        if converged:
            stats.converged = True
            return x, R, stats
        if theta > REFRESH_RATIO or alpha < 1.0:
            if not refactor(x):
                break
            fresh, delta_f = True, direction(R)
        else:
            fresh, delta_f = False, next_f
    else:
        stats.reason = f"no convergence in {MAX_ITERATIONS} iterations"
        stats.last_update_location = int(free[np.argmax(np.abs(delta_f))]) if delta_f.size else None
    factor.drop()  # a failed solve: the next attempt (smaller step) starts from a fresh Jacobian
    return x, None, stats
