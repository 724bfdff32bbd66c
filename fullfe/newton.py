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

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse.linalg as spla

if TYPE_CHECKING:
    import scipy.sparse as sp

    from .forms import Discretisation

ANDERSON_DEPTH = 4  # steps remembered by the Anderson acceleration of the chord iteration
MAX_ITERATIONS = 30  # chord iterations are cheap; a fresh Jacobian is taken long before
STEP_TOLERANCE = 1e-8  # max |update| in non-dimensional u and mu/RT
MAX_HALVINGS = 12
REFRESH_RATIO = 0.5  # residual contraction worse than this: refresh the factorisation
DTAU_DRIFT = 0.6  # relative change of the step length that invalidates the factorisation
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


def _norm(v: np.ndarray) -> float:
    """The Euclidean norm without BLAS: numpy's ``norm`` and ``dot`` call
    OpenBLAS, whose threads on a busy machine made one 13k-vector norm cost
    16 ms (measured 2026-12-23 at load 6: einsum 9 us); the chord loop takes
    two per iteration."""
    return math.sqrt(float(np.einsum("i,i->", v, v)))


def _anderson(f: np.ndarray, memory: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The Anderson-accelerated update of the fixed-point iteration ``x <- x + f(x)``
    (``f`` the chord correction) from the last steps' changes of ``x`` and of
    ``f``: ``f - (dX + dF) g`` with ``g`` the least-squares fit of ``f`` by
    ``dF`` (Walker & Ni 2011; for a linear problem the same iterates as GMRES
    preconditioned by the chord's LU)."""
    if not memory:
        return f
    dX = np.stack([m[0] for m in memory])
    dF = np.stack([m[1] for m in memory])
    # normal equations by einsum (no BLAS, see _norm), regularised against a near-dependent history
    gram = np.einsum("ik,jk->ij", dF, dF)
    gram[np.diag_indices_from(gram)] *= 1.0 + 1e-10
    g = np.linalg.solve(gram, np.einsum("ik,k->i", dF, f))
    return f - np.einsum("i,ik->k", g, dX + dF)


def _factorize(A: sp.csc_matrix) -> spla.SuperLU:
    try:
        return spla.splu(A, **LU_OPTIONS)
    except RuntimeError:  # a zero diagonal pivot: scipy's default partial pivoting
        return spla.splu(A)


@dataclass
class _Trial:
    """The outcome of a line search along ``delta_f``."""

    accepted: bool
    alpha: float = 1.0
    x: np.ndarray | None = None
    R: np.ndarray | None = None
    next_f: np.ndarray | None = None  # the (simplified) Newton correction at ``x``
    theta: float = 0.0  # its contraction against the correction the search started from


class _Stage:
    """The residual, the factorisation and the corrections of one stage's
    equations, with the work counted in ``timers``."""

    def __init__(self, disc: Discretisation, J_old: np.ndarray, dtau: float, free: np.ndarray, timers: Timers,
                 factor: Factorization, stats: NewtonStats, assembly: dict):
        self.disc, self.J_old, self.dtau, self.free = disc, J_old, dtau, free
        self.timers, self.factor, self.stats = timers, factor, stats
        self.assembly = assembly  # the keyword arguments of disc.assemble: F_old, viscosity, surface, extra
        self.condenser = disc.condenser(free)

    def residual(self, state: np.ndarray, check: bool = False) -> np.ndarray | None:
        """The residual at ``state`` (None when ``check`` and it is outside J > 1)."""
        t0 = time.perf_counter()
        R, _ = self.disc.assemble(state, self.J_old, self.dtau, jacobian=False, check=check, **self.assembly)
        self.timers.assembly_s += time.perf_counter() - t0
        return R

    def refactor(self, state: np.ndarray) -> bool:
        """The exact Jacobian at ``state`` factorised (False, with the reason in the stats, if singular)."""
        t0 = time.perf_counter()
        _, K = self.disc.assemble(state, self.J_old, self.dtau, **self.assembly)
        self.timers.assembly_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        try:
            # the transpose, in CSC, of the condensed CSR: solved with trans="T"
            self.factor.lu = _factorize(self.condenser.transposed_csc(K))
        except RuntimeError as error:  # singular factor
            self.factor.lu = None
            self.stats.reason = f"linear solve failed: {error}"
            return False
        finally:
            self.timers.solve_s += time.perf_counter() - t0
        self.factor.free, self.factor.dtau = self.free, self.dtau
        self.timers.factorizations += 1
        return True

    def direction(self, R: np.ndarray) -> np.ndarray:
        """The chord (or, on a fresh factorisation, Newton) correction for the residual ``R``."""
        t0 = time.perf_counter()
        d = self.factor.lu.solve(-R[self.free], trans="T")
        self.timers.solve_s += time.perf_counter() - t0
        return d

    def line_search(self, x: np.ndarray, delta_f: np.ndarray, size: float, backtrack: bool) -> _Trial:
        """Halve the step along ``delta_f`` until the iterate is admissible and
        the next correction is smaller than this one (``size``: the norm of the
        plain correction); ``backtrack`` False: give up at the first
        admissible trial that fails the test (a stale or accelerated
        direction is refreshed or restarted rather than backtracked)."""
        alpha = 1.0
        for _ in range(MAX_HALVINGS):
            trial = x.copy()
            trial[self.free] += alpha * delta_f
            R_trial = self.residual(trial, check=True)
            if R_trial is not None:
                next_f = self.direction(R_trial)
                # natural monotonicity (Deuflhard): the next (simplified) Newton
                # correction must shrink; affine invariant, unlike a residual
                # norm that mixes force and solvent-flux rows of different scales
                theta = _norm(next_f) / size if size > 0 else 0.0
                small = alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE
                if theta <= 1.0 - 0.25 * alpha or small:
                    return _Trial(True, alpha, trial, R_trial, next_f, theta)
                if not backtrack:
                    break
            alpha *= 0.5
        return _Trial(False)


def solve_stage(disc: Discretisation, x_start: np.ndarray, J_old: np.ndarray, dtau: float, free: np.ndarray,
                timers: Timers, F_old: np.ndarray | None = None, viscosity: float = 0.0,
                factor: Factorization | None = None, surface=None,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None, NewtonStats]:
    """Solve a stage's equations ``R(x) = 0`` on the free dofs from ``x_start``
    (Dirichlet values already set in ``x_start``; ``surface``: the facet
    terms, ``extra``: a constant vector, both passed to ``disc.assemble``).
    ``factor`` (a :class:`Factorization`) carries the LU between calls;
    ``free`` must be the same array object for reuse. Returns (x, R at x, stats)."""
    stats = NewtonStats()
    factor = factor if factor is not None else Factorization()
    x = x_start.copy()
    if not disc.admissible(x):
        stats.reason = "start outside J > 1"
        return x, None, stats
    stage = _Stage(disc, J_old, dtau, free, timers, factor, stats,
                   {"F_old": F_old, "viscosity": viscosity, "surface": surface, "extra": extra})

    R = stage.residual(x)
    fresh = False
    if not factor.usable(free, dtau):
        if not stage.refactor(x):
            return x, None, stats
        fresh = True
    f = stage.direction(R)  # the chord (or Newton) correction at x
    delta_f = f
    memory: list[tuple[np.ndarray, np.ndarray]] = []  # Anderson: (change of x, change of f) of the last steps
    while stats.iterations < MAX_ITERATIONS:
        if not np.all(np.isfinite(delta_f)):
            if fresh or not stage.refactor(x):
                stats.reason = stats.reason or "non-finite Newton update"
                break
            fresh, f, memory = True, stage.direction(R), []
            delta_f = f
            continue
        stats.iterations += 1
        timers.newton_iterations += 1
        trial = stage.line_search(x, delta_f, _norm(f), backtrack=fresh and not memory)
        if not trial.accepted:
            if memory:  # the accelerated step failed: restart from the plain correction
                memory, delta_f = [], f
                continue
            if not fresh:
                if not stage.refactor(x):
                    break
                fresh, f = True, stage.direction(R)
                delta_f = f
                continue
            stats.reason = "line search failed"
            stats.last_update_location = int(free[np.argmax(np.abs(delta_f))])
            break
        alpha, next_f, theta = trial.alpha, trial.next_f, trial.theta
        # converged when this update or, after a full contracting step, the next
        # one (the chord's estimate of the error left) is below the tolerance
        remaining = np.max(np.abs(next_f)) if next_f.size else 0.0
        converged = (alpha * np.max(np.abs(delta_f)) < STEP_TOLERANCE
                     or (alpha == 1.0 and theta < 1.0 and remaining < STEP_TOLERANCE))
        if alpha == 1.0:
            memory = [*memory, (alpha * delta_f, next_f - f)][-ANDERSON_DEPTH:]
        else:
            memory = []
        x, R = trial.x, trial.R
        if converged:
            stats.converged = True
            return x, R, stats
        if theta > REFRESH_RATIO or alpha < 1.0:
            if not stage.refactor(x):
                break
            fresh, f, memory = True, stage.direction(R), []
            delta_f = f
        else:
            fresh, f = False, next_f
            delta_f = _anderson(f, memory)
    else:
        stats.reason = f"no convergence in {MAX_ITERATIONS} iterations"
        stats.last_update_location = int(free[np.argmax(np.abs(delta_f))]) if delta_f.size else None
    factor.drop()  # a failed solve: the next attempt (smaller step) starts from a fresh Jacobian
    return x, None, stats
