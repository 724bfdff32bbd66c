"""Time integration of the coupled u–mu problem with the droplet train.

Structure: :class:`Integrator` walks the events of
:func:`hierarchy.schedule.train_schedule` (arrivals, end of continuous
contact, output times, train end, run end); each pass of :meth:`Integrator.run`
is *attempt* (one Newton solve of a step, :meth:`Integrator._attempt`), *step
control* (error estimate, reject or accept, the next step, the puddle's
emptying instant) and *accept* (commit the state, then the events at the new
time and the row of the time series). The state is typed
(:class:`fullfe.state.IntegratorState`); the case's fixed discretisation is
:class:`fullfe.problem.FEProblem`.

TR-BDF2 (:meth:`Integrator._attempt`; docs/parts/fe.md, "Solver"): a
trapezoidal stage to ``t + gamma dt`` and a BDF2 stage to ``t + dt`` with one
iteration matrix. The sum of the solvent rows of a stage is its change of
absorbed volume over ``k`` minus its boundary rates, so the step's inflow, the
stages' combination of the Dirichlet reaction and the facet integrals, is
exactly the change of the absorbed volume and the balance closes to the
Newton tolerance, as it did with backward Euler (fe model 6 and before).

Adaptive steps: the embedded local-error estimate of TR-BDF2 (Bank et al.
1985) on the storage of the free mu dofs, in an L1 norm against the absorbed
volume (at least 1% of a droplet) and ``rtol = numerics.time_tolerance``;
``dt`` is scaled by ``0.9 err^(-1/3)`` within [0.2, 2] (a growth below
``KEEP_BAND`` keeps it); a step with ``err > REJECT_ERROR`` is redone. Steps
land on every droplet arrival, output time, end of the wet period and end of
each wetting ramp, the gap to the next split into equal steps; a wetting ramp
is crossed in ``RAMP_STEPS`` equal steps. A Newton failure cuts the step by 4
and retries; after ``MAX_CUTS`` consecutive cuts the run stops:
:class:`IntegratorFailure`, which ``fullfe.solve`` turns into a SolverError
with the partial RunResult of the last good state attached.

Puddle: the volume ``q`` jumps by ``V_d`` at each arrival; while ``q > 0``
the footprint is held at ``mu = 0`` (drained) or carries the Robin flux
(finite surface permeance) and ``q`` decreases by the inflow (the reaction,
or the Robin flux integral, of the stages) and the evaporation (ambient
vapour). If a step would drive ``q`` below zero, the emptying instant is
located by regula falsi on the step length (each trial a TR-BDF2 step) to
``|q| <= 1e-9 V_d``; the footprint is insulated from then until the next
arrival.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import SolverError
from hierarchy.results import RunOptions
from hierarchy.schedule import train_schedule

from . import boundary
from .newton import Factorization, NewtonStats, solve_stage
from .output import drained_stability
from .problem import FEProblem
from .state import IntegratorState, Row, StepState, checkpoint, restore


class IntegratorFailure(SolverError):
    """The integrator gave up (raised by :meth:`Integrator.run`); ``fullfe.solve``
    turns it into a :class:`SolverError` carrying the partial result (so the
    integrator does not depend on the result module)."""


MAX_CUTS = 8
DEFAULT_TIME_TOLERANCE = 1e-3  # TR-BDF2; the accuracy study in docs/parts/fe.md
REJECT_ERROR = 1.5  # a step whose error estimate exceeds this many tolerances is redone
GROWTH_MAX = 2.0  # the largest growth of the step from one step to the next
KEEP_BAND = 1.3  # a proposed growth below this keeps the step (and its LU: fullfe.newton.DTAU_DRIFT)
EMPTY_TOLERANCE = 1e-9  # of V_d, puddle emptying instant
MAX_EMPTY_ITERATIONS = 40
LOOP_RTOL = 1e-12  # relative round-off under which the run has reached its end or the ramp its end
# after a Newton failure on dt, the steps stay below this fraction of it, a limit that grows by
# CAP_RELAX with every accepted step: the controller's growth (up to 2x per step) otherwise took
# them straight back to the failing length (seed-cylinder, published, to 60 s: 25 failures in
# 95 steps, 442 LUs; with the limit 84 steps, 306 LUs)
CAP_AFTER_FAILURE = 0.5
CAP_RELAX = 1.2
RAMP_STEPS = 8  # equal steps across a wetting ramp (Integrator._in_ramp)
# the first step after a wetting is this fraction of the ramp's equal steps: the boundary mu jumps
# from the dry value to the ramp's, and from the dry state the first stage failed (seed-cylinder) or
# took 10 factorisations (seed-disc); to 1 s, calibrated, continuous: seed-cylinder 149 -> 114 LUs,
# seed-disc 37 -> 32 (1/16 of the step: 135 and 36)
FIRST_RAMP_DIVISOR = 4
HIT_RTOL = 1e-9  # an accepted step "is at" an instant within this (relative, at least 1 s absolute scale)

# TR-BDF2 (gamma = 2 - sqrt 2; the constants of reduced.trbdf2, levels 1 and 2): a
# trapezoidal stage to t + gamma dt, a BDF2 stage through t, t + gamma dt, t + dt;
# both stages have the iteration matrix of the step k = gamma dt / 2 = BDF_C dt
GAMMA = 2.0 - math.sqrt(2.0)
ERROR_CONSTANT = (-3.0 * GAMMA ** 2 + 4.0 * GAMMA - 2.0) / (12.0 * (2.0 - GAMMA))
BDF_A = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF_B = -((1.0 - GAMMA) ** 2) / (GAMMA * (2.0 - GAMMA))
BDF_C = (1.0 - GAMMA) / (2.0 - GAMMA)


class StepOutcome(NamedTuple):
    """A converged TR-BDF2 step (not yet accepted)."""

    x: np.ndarray
    J_q: np.ndarray
    inflow: float  # m^3 through the wet surface during the step
    vapour: float  # m^3 taken up through the dry surfaces from the vapour (negative: drying)
    evaporated: float  # m^3 evaporated from the puddle (or the held-wet surface)
    error: float  # the embedded local error estimate per unit tolerance
    stage: tuple[float, np.ndarray]  # (t + gamma dt, x there): a point for the next predictors


class Integrator:
    """TR-BDF2 with adaptive steps over the train's schedule
    (:func:`hierarchy.schedule.train_schedule`): :meth:`run` repeats
    *attempt* (the two stage solves of a step), *step control* (error estimate,
    reject or accept, the next step) and *accept* (commit the state, then the
    events at the new time: arrivals, end of contact, train end, outputs)."""

    def __init__(self, problem: FEProblem, options: RunOptions):
        self.p = problem
        self.options = options
        self.case = problem.case
        self.schedule = train_schedule(self.case)
        num = self.case.numerics
        self.rtol = float(num.time_tolerance) if num.time_tolerance is not None else DEFAULT_TIME_TOLERANCE
        self.dt_max = (float(num.max_time_step) if num.max_time_step is not None
                       else (self.schedule.t_end - self.schedule.t_start) / 8.0)
        self.factor = Factorization()  # LU reused across Newton iterations and steps
        self.state: IntegratorState | None = None
        self._last_failure: NewtonStats | None = None  # the last Newton failure's statistics (where it stalled)
        self._consecutive_cuts = 0
        self._last_checkpoint = time.perf_counter()

    # ------------------------------------------------------------ state
    def fresh_state(self) -> IntegratorState:
        """The reference state at the run's start (``t_start = -exposure_before_train``,
        0 without an exposure), wet from t = 0 for continuous and bath contact,
        the first droplet landed then."""
        p = self.p
        x = p.initial_state()
        t_start = float(self.schedule.t_start)
        self.state = IntegratorState(step=StepState(t=t_start, x=x, J_q=p.disc.volume_ratio(x), dt=self._ramp_step()))
        self._contact_starts()
        self._land_droplets()
        self._record_row()
        return self.state

    def _contact_starts(self) -> None:
        """Continuous and bath contact wet the surface from the first droplet's arrival at t = 0."""
        if self.schedule.wet_from_start() and not self.state.train.wet and self._at(0.0) \
                and not self.state.train.arrived:
            self._wet(True)

    def checkpoint(self) -> dict:
        """The state as a versioned plain dictionary (:func:`fullfe.state.checkpoint`)."""
        return checkpoint(self.state, self.case.to_dict())

    def restore(self, saved) -> bool:
        """Continue from a checkpoint of this case and mesh (False: another
        case, start afresh); raises :class:`hierarchy.errors.CheckpointError`
        for a checkpoint of another format version."""
        state = restore(saved, self.case.to_dict(), self.p.disc.n)
        if state is None:
            return False
        self.state = state
        return True

    # ------------------------------------------------------------ the loop
    def run(self) -> IntegratorState:
        """Step to the end of the run; raises :class:`IntegratorFailure` after
        ``MAX_CUTS`` consecutive Newton failures (the state is the last good one)."""
        s = self.state
        t_end = self.schedule.t_end
        loop_start, loop_before = time.perf_counter(), s.counters.loop_s
        self._last_checkpoint = loop_start
        while s.step.t < t_end * (1.0 - LOOP_RTOL):
            # attempt
            dt = self._step_length()
            outcome = self._attempt(dt)
            if outcome is None:
                self._cut(dt)
                if self._consecutive_cuts > MAX_CUTS:
                    self._fail(f"Newton failed {MAX_CUTS} times in a row ({self._last_failure.reason}) "
                               f"at t = {s.step.t:.6g} s with dt = {dt:.3g} s")
                continue
            # step control (inside a wetting ramp: the ramp's own steps, see _in_ramp)
            err = 0.0 if self._in_ramp(s.step.t + dt) else outcome.error
            if self._rejected(dt, err):
                continue
            emptied = self._empties_puddle(outcome)
            if emptied:
                located = self._locate_emptying(dt, outcome)
                if located is None:
                    self._cut(dt)
                    continue
                dt, outcome = located
            self._consecutive_cuts = 0
            s.step.dt_cap *= CAP_RELAX
            s.step.dt = self._ramp_step() if self._in_ramp(s.step.t + dt) else self._next_step(dt, s.step.dt, err)
            # accept
            self._accept(dt, outcome, emptied)
            self._after_accept(loop_before + time.perf_counter() - loop_start)
        s.counters.loop_s = loop_before + time.perf_counter() - loop_start
        return s

    # ------------------------------------------------------------ attempt
    def _step_length(self) -> float:
        """The step to try: the controller's, up to the next event (the
        schedule's, or the end of the wetting ramp); a step within 5% of the
        event is stretched onto it."""
        s = self.state
        t = s.step.t
        t_event = self.schedule.next_event(t)
        if s.train.wet:
            t_ramp_end = s.train.wet_since + self.p.ramp_s
            if t_ramp_end > t * (1.0 + LOOP_RTOL):
                t_event = min(t_event, t_ramp_end)
        gap = t_event - t
        dt = min(s.step.dt, self.dt_max, s.step.dt_cap)
        if gap <= 1.05 * dt:
            return gap
        # equal steps up to the event: no sliver at its end, and one iteration matrix for all of them
        return gap / math.ceil(gap / dt)

    def _in_ramp(self, t: float) -> bool:
        """Does a step ending at ``t`` end inside (or at the end of) the current wetting ramp?

        The ramp is a regularisation of the wetting step (docs/theory.md,
        "Numerical hazards"), whose details do not matter after it: it is
        crossed in ``RAMP_STEPS`` equal steps, not under the error control,
        which resolved it with ~30 steps (measured on seed-disc, 32 of the
        69 steps to 30 s); the equal steps moved the outputs of a 90 s
        seed-disc run by 2e-6 relative (76 -> 51 steps; docs/parts/fe.md)."""
        train = self.state.train
        if not train.wet or self.p.ramp_s <= 0:
            return False
        return t <= (train.wet_since + self.p.ramp_s) * (1.0 + LOOP_RTOL) + LOOP_RTOL

    def _ramp_step(self) -> float:
        return self.p.ramp_s / RAMP_STEPS

    def _boundary_values(self, t: float) -> np.ndarray:
        """The prescribed ``mu/RT`` on the wet dofs at ``t`` (the wetting ramp)."""
        train = self.state.train
        frac = boundary.ramp_fraction(t - train.wet_since, self.p.ramp_s)
        return boundary.ramped_potential(train.J_start, self.p.J_wet, frac, self.case.material)

    def _surfaces(self, t: float) -> list:
        """The facet terms at ``t``: the flux-limited wet surface with its
        ramped external potential, the dry free facets in the vapour."""
        p, train = self.p, self.state.train
        terms = []
        if train.wet and p.wet_surface is not None:
            m_ext = np.zeros(p.disc.n_m)
            m_ext[p.wet_dofs - p.disc.n_u] = self._boundary_values(t)  # the ramped external potential
            terms.append((p.wet_surface, m_ext))
        if p.vapour_dry is not None:
            terms.append((p.vapour_dry, p.vapour_activity))
        if p.vapour_wettable is not None and not train.wet:
            terms.append((p.vapour_wettable, p.vapour_activity))
        return terms

    def _vapour_rate(self, x: np.ndarray, surfaces: list) -> float:
        """Non-dimensional uptake rate through the dry facets from the vapour."""
        return sum(term.inflow_rate(x, data) for term, data in surfaces
                   if term is self.p.vapour_dry or term is self.p.vapour_wettable)

    def _evaporation_rate(self, x: np.ndarray) -> float:
        """Evaporation from the wet surface (m^3/s): ``k_v (1 - a)`` times its
        current area, while a puddle sits on it or contact is continuous (a
        bath has no free surface)."""
        p = self.p
        if (p.vapour_wettable is None or p.evaporation_rate <= 0.0 or not self.state.train.wet
                or self.schedule.mode == "bath"):
            return 0.0
        return p.evaporation_rate * p.vapour_wettable.area(x) * p.L ** 2

    def _wet_rate(self, x: np.ndarray, R: np.ndarray | None, surfaces: list) -> float:
        """Non-dimensional inflow rate through the wet surface: the Robin
        integral, plus the reaction at the wet Dirichlet dofs (``R`` the
        converged residual of a stage, which holds that stage's rate terms)."""
        p = self.p
        rate = sum(term.inflow_rate(x, data) for term, data in surfaces if term is p.wet_surface)
        if R is not None and self.state.train.wet and p.wet_surface is None:
            rate += float(np.sum(R[p.wet_dofs]))
        return rate

    def _predict(self, t: float, points: list[tuple[float, np.ndarray]]) -> np.ndarray:
        """Newton's first iterate at ``t``: the Lagrange extrapolation through
        the last (up to three) states since the boundary conditions last
        changed, of lower degree if that leaves ``J > 1``. The mu dofs are
        extrapolated as the activity ``exp(mu/RT)``: ahead of a sorption front
        ``mu`` rises like ``ln(J - 1)`` while ``J`` and the activity rise
        smoothly, so that a polynomial in ``mu`` overshoots there (measured:
        predictor errors of 1e-2 in ``mu/RT`` at the front, 6-14 Newton
        iterations per stage)."""
        n_u = self.p.disc.n_u
        for k in range(min(len(points), 3), 0, -1):
            pts = points[-k:]
            u = np.zeros(n_u)
            a = np.zeros(pts[-1][1].size - n_u)
            for i, (ti, xi) in enumerate(pts):
                weight = 1.0
                for j, (tj, _) in enumerate(pts):
                    if j != i:
                        weight *= (t - tj) / (ti - tj)
                u += weight * xi[:n_u]
                a += weight * np.exp(xi[n_u:])
            # where the extrapolated activity is not positive, the smallest of the points' halved
            floor = 0.5 * np.exp(np.min([xi[n_u:] for _, xi in pts], axis=0))
            x = np.concatenate([u, np.log(np.maximum(a, floor))])
            if k == 1 or self.p.disc.admissible(x):
                return x
        return points[-1][1].copy()

    def _stage(self, x0: np.ndarray, t: float, J_base: np.ndarray, dtau: float, F_base: np.ndarray | None,
               surfaces: list, extra: np.ndarray | None):
        """One Newton solve of a stage ending at ``t`` from the first iterate
        ``x0`` (the wet Dirichlet values are set here). Returns (x, R) or None."""
        p, wet = self.p, self.state.train.wet
        x0 = x0.copy()
        if wet and p.wet_surface is None:
            x0[p.wet_dofs] = self._boundary_values(t)
        free = p.free_wet if wet else p.free_dry
        # the viscous regularisation: t_v over twice the stage's k (the stage's length for the trapezoid)
        visc = p.viscous_s / (2.0 * dtau * p.T) if p.viscous_s > 0 else 0.0
        x, R, stats = solve_stage(p.disc, x0, J_base, dtau, free, self.state.counters.timers, F_old=F_base,
                                  viscosity=visc, factor=self.factor, surface=surfaces, extra=extra)
        if R is None:
            self._last_failure = stats
            return None
        return x, R

    def _attempt(self, dt: float) -> StepOutcome | None:
        """One TR-BDF2 step of length dt (s) from the current state (None if
        Newton failed; its statistics in ``_last_failure``).

        Stage 1 (trapezoid to ``t_g = t + gamma dt``):
        ``(S(x_g) - S(x_n))/k + f(x_g) + f(x_n) = 0``; stage 2 (BDF2):
        ``(S(x_1) - BDF_A S(x_g) - BDF_B S(x_n))/k + f(x_1) = 0``, both with
        ``k = gamma dt / 2``; ``S`` the storage, ``f`` every other term of the
        solvent rows, the mechanics at the stage's time. Every sum of the
        solvent rows telescopes: the stage's change of absorbed volume is
        ``k`` times its boundary rates (the Dirichlet reaction and the facet
        integrals), which are what the inflow and the vapour uptake add up."""
        p, step = self.p, self.state.step
        d = p.disc
        t_n, x_n, J_n = step.t, step.x, step.J_q
        k = 0.5 * GAMMA * dt
        dtau = k / p.T
        surf_n = self._surfaces(t_n)
        # the flux terms at the start (the trapezoid's explicit half), solvent rows only
        c, _ = d.assemble(x_n, J_n, math.inf, jacobian=False, surface=surf_n)
        c[: d.n_u] = 0.0
        F_n = d.deformation(x_n) if p.viscous_s > 0 else None
        points = [*step.history, (t_n, x_n)]
        # stage 1
        t_g = t_n + GAMMA * dt
        surf_g = self._surfaces(t_g)
        got = self._stage(self._predict(t_g, points), t_g, J_n, dtau, F_n, surf_g, c)
        if got is None:
            return None
        x_g, R_g = got
        J_g = d.volume_ratio(x_g)
        # stage 2
        t_1 = t_n + dt
        surf_1 = self._surfaces(t_1)
        F_base = BDF_A * d.deformation(x_g) + BDF_B * F_n if F_n is not None else None
        got = self._stage(self._predict(t_1, [*points, (t_g, x_g)]), t_1, BDF_A * J_g + BDF_B * J_n, dtau,
                          F_base, surf_1, None)
        if got is None:
            return None
        x_1, R_1 = got
        J_1 = d.volume_ratio(x_1)
        # the boundary volumes of the two stages, combined as the stages combine the storage
        w1 = dtau * (self._wet_rate(x_g, R_g, surf_g) + self._wet_rate(x_n, None, surf_n))
        w2 = (BDF_A - 1.0) * w1 + dtau * self._wet_rate(x_1, R_1, surf_1)
        v1 = dtau * (self._vapour_rate(x_g, surf_g) + self._vapour_rate(x_n, surf_n))
        v2 = (BDF_A - 1.0) * v1 + dtau * self._vapour_rate(x_1, surf_1)
        # the evaporated volume: the same stages applied to dE/dt = rate
        e1 = k * (self._evaporation_rate(x_g) + self._evaporation_rate(x_n))
        e2 = (BDF_A - 1.0) * e1 + k * self._evaporation_rate(x_1)
        # embedded error estimate (Bank et al. 1985) on the storage of the free mu dofs,
        # with the stage derivatives of the storage taken from the stage equations
        S_n, S_g, S_1 = d.storage(J_n), d.storage(J_g), d.storage(J_1)
        f_n = -c[d.n_u:]
        f_g = (S_g - S_n) / dtau - f_n
        f_1 = (S_1 - BDF_A * S_g - BDF_B * S_n) / dtau
        est = 2.0 * ERROR_CONSTANT * (dt / p.T) * (f_n / GAMMA - f_g / (GAMMA * (1.0 - GAMMA)) + f_1 / (1.0 - GAMMA))
        if self.state.train.wet and p.wet_surface is None:
            est[p.wet_dofs - d.n_u] = 0.0  # prescribed mu: the storage there is not integrated
        floor = 0.01 * self.schedule.droplet_volume / p.V
        error = float(np.sum(np.abs(est))) / (self.rtol * max(abs(d.absorbed_volume(J_1)), floor))
        return StepOutcome(x_1, J_1, (w1 + w2) * p.V, (v1 + v2) * p.V, e1 + e2, error, (t_g, x_g))

    def _cut(self, dt: float) -> None:
        """A failed attempt: retry with a quarter of the step."""
        self._consecutive_cuts += 1
        self.state.counters.cuts += 1
        self.state.step.dt = dt / 4.0
        self.state.step.dt_cap = CAP_AFTER_FAILURE * dt

    # ------------------------------------------------------------ step control
    def _rejected(self, dt: float, err: float) -> bool:
        """Redo the step with a smaller one when the error estimate is too
        large (not below a millionth of the ramp: round-off)."""
        if not (err > REJECT_ERROR and dt > 1e-6 * self.p.ramp_s):
            return False
        self.state.counters.rejected += 1
        self.state.step.dt = dt * max(0.2, 0.9 * err ** (-1.0 / 3.0))
        return True

    @staticmethod
    def _next_step(dt: float, dt_proposed: float, err: float) -> float:
        """The controller's next step after accepting ``dt`` with error ``err``:
        ``0.9 err^(-1/3)`` times it (TR-BDF2's local error is third order),
        within [0.2, GROWTH_MAX], from the proposed step when ``dt`` was clipped
        to an event; a growth below ``KEEP_BAND`` keeps the step, so that the
        LU of its iteration matrix stays valid."""
        clipped = dt < 0.999 * dt_proposed
        base = dt_proposed if clipped else dt
        factor = min(GROWTH_MAX, max(0.2, 0.9 * max(err, 1e-12) ** (-1.0 / 3.0)))
        if 1.0 <= factor < KEEP_BAND:
            factor = 1.0
        return base * factor

    def _empties_puddle(self, outcome: StepOutcome) -> bool:
        train = self.state.train
        return self.schedule.mode == "puddle" and train.wet and outcome.inflow + outcome.evaporated > train.puddle

    def _locate_emptying(self, dt_full: float, outcome_full: StepOutcome) -> tuple[float, StepOutcome] | None:
        """Regula falsi on the step length for puddle - inflow(dt) = 0."""
        q = self.state.train.puddle
        lo, g_lo = 0.0, q
        hi, g_hi = dt_full, q - outcome_full.inflow - outcome_full.evaporated
        best = (hi, outcome_full)
        for _ in range(MAX_EMPTY_ITERATIONS):
            dt = hi - g_hi * (hi - lo) / (g_hi - g_lo)
            dt = min(max(dt, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
            outcome = self._attempt(dt)
            if outcome is None:
                return None
            g = q - outcome.inflow - outcome.evaporated
            best = (dt, outcome)
            if abs(g) <= EMPTY_TOLERANCE * self.schedule.droplet_volume:
                return best
            if g > 0:
                lo, g_lo = dt, g
            else:
                hi, g_hi = dt, g
        return best

    # ------------------------------------------------------------ accept
    def _accept(self, dt: float, outcome: StepOutcome, emptied: bool) -> None:
        """Commit the step: the solution, the inflow (taken from the puddle),
        the history of the error estimate; an emptied puddle dries the surface."""
        s = self.state
        step, train = s.step, s.train
        step.history = [(step.t, step.x), outcome.stage]  # the predictors' points before the new state
        step.t += dt
        step.x, step.J_q = outcome.x, outcome.J_q
        train.inflow += outcome.inflow
        train.vapour += outcome.vapour
        train.evaporated += outcome.evaporated
        if train.wet and self.schedule.mode == "puddle":
            train.puddle -= outcome.inflow + outcome.evaporated
        s.counters.steps += 1
        if emptied:
            train.emptied_at.append(step.t)
            if abs(train.puddle) <= EMPTY_TOLERANCE * self.schedule.droplet_volume:
                train.puddle = 0.0
            self._wet(False)

    def _after_accept(self, loop_s: float) -> None:
        """The events at the accepted step's time, its row, progress, checkpoints."""
        s = self.state
        self._events_at_step()
        row = s.record.rows[-1]
        self.options.report("fe", s.step.t, self.schedule.t_end, {
            "center_displacement_m": row.center_displacement, "max_displacement_m": row.max_displacement,
            "absorbed_volume_m3": row.absorbed_volume, "puddle_volume_m3": row.puddle_volume,
            "evaporated_volume_m3": row.evaporated_volume, "vapour_uptake_m3": row.vapour_uptake})
        s.counters.loop_s = loop_s
        now = time.perf_counter()
        if self.options.save_checkpoint is not None and now - self._last_checkpoint >= self.options.checkpoint_interval_s:
            self.options.save_checkpoint(self.checkpoint())
            self._last_checkpoint = now

    def _at(self, target: float) -> bool:
        """Is the current time the instant ``target`` (a finite time, s)?"""
        return math.isfinite(target) and abs(self.state.step.t - target) <= HIT_RTOL * max(1.0, target)

    def _events_at_step(self) -> None:
        s = self.state
        record = s.record
        if s.train.wet and self._at(self.schedule.contact_end):  # continuous contact ends
            self._wet(False)
        self._contact_starts()  # after an exposure before the train
        self._land_droplets()
        train_end = self.schedule.sampled_train_end
        if record.train_end_max is None and s.step.t >= train_end * (1 - LOOP_RTOL):
            x = s.step.x
            record.train_end_max = self.p.surface.max_displacement(x)
            record.shape_profile = (self.p.surface.top_surface(x), self.p.surface.side_wall(x))
            self._sample_spread()
            self._check_stability("train end")
        self._record_row()  # a row at every accepted step (arrivals and output times included)
        for t_out in self.schedule.profile_times.tolist():  # the user's output times and the end: profiles and fields
            if self._at(t_out) and t_out not in record.profiles:
                record.profiles[t_out] = self.p.surface.profile(s.step.x)
                record.fields.append(self.p.fields.field(s.step.t, s.step.x, s.step.J_q, self.case.material.RT))
                if not self._at(train_end):
                    self._check_stability(f"output {t_out:g} s")
                if self.options.save_checkpoint is not None:
                    self.options.save_checkpoint(self.checkpoint())

    # ------------------------------------------------------------ the train
    def _wet(self, on: bool) -> None:
        """The surface becomes wet (the ramp starts from its current mu) or dry."""
        s = self.state
        train = s.train
        if on and not train.wet:
            train.wet = True
            train.wet_since = s.step.t
            m = self.case.material
            # where the ramp starts, in J: the constrained layer's equilibrium at each dof's mu
            mu_start = np.minimum(s.step.x[self.p.wet_dofs], 0.0) * m.RT
            train.J_start = np.array([equilibrium_swelling(m, "lateral", mu) for mu in mu_start])
            s.step.history = []
            s.step.dt = self._ramp_step() / FIRST_RAMP_DIVISOR
        elif not on and train.wet:
            train.wet = False
            s.step.history = []
            # the insulated surface relaxes in a boundary layer as thin as the wetted one: restart
            # the steps as after wetting (the controller's step of the wet period failed 4 times in
            # a row on seed-disc, published, puddle, ~100 LUs at the first emptying)
            s.step.dt = min(s.step.dt, self._ramp_step())

    def _land_droplets(self) -> None:
        """The droplets the schedule lands by now; the spread is sampled before
        each arrival after the first (for hierarchy.regime)."""
        train = self.state.train
        landed = self.schedule.arrivals_until(self.state.step.t)
        while train.arrived < landed:
            if train.arrived > 0:
                self._sample_spread()
            train.arrived += 1
            if self.schedule.mode == "puddle":
                train.puddle += self.schedule.droplet_volume
                self._wet(True)

    def _sample_spread(self) -> None:
        """The spread max J - min J of the swelling (for hierarchy.regime)."""
        J = self.state.step.J_q
        self.state.record.spreads.append(float(J.max()) - float(J.min()))

    def _puddle_volume(self) -> float:
        """The puddle (m^3); for continuous and bath contact dispensed - absorbed."""
        train = self.state.train
        if self.schedule.mode == "puddle":
            return train.puddle
        return self.schedule.droplet_volume * train.arrived - self._absorbed()

    def _absorbed(self) -> float:
        return self.p.disc.absorbed_volume(self.state.step.J_q) * self.p.V

    def _record_row(self) -> None:
        s = self.state
        x = s.step.x
        sur = self.p.surface
        s.record.rows.append(Row(s.step.t, sur.center_displacement(x), sur.max_displacement(x), self._absorbed(),
                                 self._puddle_volume(), bool(s.train.wet), s.train.evaporated, s.train.vapour))
        s.record.crease.append(self.p.crease.evaluate(x))

    # ------------------------------------------------------------ diagnostics
    def _check_stability(self, label: str) -> None:
        s = self.state
        # the softest mode's location only for the first instability (the one reported)
        negatives, where = drained_stability(self.p.disc, s.step.x, self.p.fixed_u,
                                             locate=s.record.instability is None)
        s.record.stability_checks.append({"time_s": s.step.t, "label": label, "negative_eigenvalues": negatives})
        if negatives and s.record.instability is None:
            L = self.p.L
            s.record.instability = {
                "time_s": s.step.t,
                "kind": "drained mechanical tangent not positive definite (creasing / buckling possible)",
                "negative_eigenvalues": negatives,
                "r_m": None if where is None else where[0] * L,
                "z_m": None if where is None else where[1] * L,
            }

    def _fail(self, message: str) -> None:
        """Record where Newton stalled and raise :class:`IntegratorFailure`."""
        s = self.state
        stats = self._last_failure
        info = {"time_s": s.step.t, "kind": "Newton stall", "reason": message}
        if stats is not None and stats.last_update_location is not None:
            dof = stats.last_update_location
            d = self.p.disc
            loc = d.u_location[:, dof] if dof < d.n_u else d.m_location[:, dof - d.n_u]
            info["r_m"], info["z_m"] = float(loc[0]) * self.p.L, float(loc[1]) * self.p.L
        if s.record.instability is None:
            s.record.instability = info
        raise IntegratorFailure(f"fe: {message}", time_reached=s.step.t)
