r"""The level-1 column written a second time, in FiPy, to be read (``--model fipy1d``).

This is the same mathematical model as :mod:`reduced.fv1d` — a laterally
constrained layer under the footprint, wetted on its top face — solved with
FiPy's generic machinery instead of hand-written compiled kernels. It serves
as an independent twin for the cross-model tests, the baseline the numba
kernels are timed against, and a readable statement of the equations.

The equation
------------
Unknown: the dry-referenced volume ratio ``J(Z, t)`` in the reference
thickness coordinate ``Z`` (0 = wetted top, ``H`` = bottom on the substrate).
Mass balance with the constrained-layer flux (docs/theory.md, "Constitutive law"):

.. math::

    \frac{\partial J}{\partial t}
      = \frac{\partial}{\partial Z}\Big( l_0^2\, D_\text{eff}(J)\,
        \frac{\partial J}{\partial Z} \Big),
    \qquad
    D_\text{eff} = \frac{c D}{R T}\,\frac{1}{\lambda^2}\frac{d\mu}{dc}

In FiPy's notation this is, word for word::

    TransientTerm(var=J) == DiffusionTerm(coeff=l0**2 * D_eff(J.faceValue), var=J)

``D_eff`` is :func:`hierarchy.constitutive.lateral_effective_diffusivity`.
Its value on a face is, by default, the secant of the Kirchhoff potential
``Phi = int D_eff dJ`` between the two sides of the face,
``(Phi(J_b) - Phi(J_a)) / (J_b - J_a)``, which makes FiPy's two-point flux the
exact Kirchhoff flux (the discretisation of fv1d); ``face_coefficient =
"interpolated"`` uses the textbook ``D_eff(J.faceValue)`` instead. The
coefficient is frozen during a linear solve and refreshed between *sweeps*
(Picard iteration) until the update stalls.

Boundary conditions
-------------------
* wet top, ``J(0, t) = J_s`` (lateral equilibrium at ``mu = 0``)::

      J.constrain(J_s, where=wet_faces)      # wet_faces = mesh.facesLeft while wet, else nowhere

* with a surface permeance ``k_s`` (docs/theory.md, "Surface permeance") the
  wet top is not constrained: the Robin face's inflow ``F(J_0)`` (the surface
  state solved with the top cell by :func:`reduced.compiled_law.robin_surface`,
  the function fv1d uses) enters the top cell as a source, linearised about
  each sweep (``ImplicitSourceTerm(dF/dJ_0 / h_0) + (F - dF/dJ_0 J_0) / h_0``),
  so the sweeps converge to the same Robin condition;
* dry top and bottom: FiPy's default, no flux; with ambient vapour (docs/theory.md,
  "Ambient vapour and evaporation") the dry top takes up ``J0 k_v (a - exp(mu_s/RT))``
  per area, its surface state solved with the top cell by
  :func:`reduced.compiled_law.vapour_surface` and entered as a linearised source
  like the Robin face's. The bottom never exchanges.

The exponential mobility law multiplies every face coefficient by the mean of
``exp(beta phi)`` of the face's two sides, as fv1d does.

The droplet train (docs/theory.md, "The droplet train as a boundary condition")
---------------------------------------
``puddle``: the puddle volume per footprint area ``q`` jumps by ``V_d / A`` at
each arrival; while ``q > 0`` the top is wet and

.. math::  \frac{dq}{dt} = -\frac{1}{J_0}\,\frac{d}{dt}\int_0^H (J - J_0)\,dZ ,

which this twin applies step by step from the change in the layer's content
(so its solvent balance holds by construction; the numba model's balance is
an independent check of its fluxes), less the evaporation ``k_v (1 - a)`` per
area over the step (also reported with continuous contact; none in a bath).
An exposure before the train starts the run at ``-exposure_before_train``
with the top dry. A step that would empty the puddle is
repeated with a step size found by bisection until ``|q|`` is below
``1e-9 V_d / A``; the top is then insulated until the next droplet.
``continuous``: wet from 0 to ``count * period``; ``bath``: wet all run.

Time stepping
-------------
Backward Euler (first order, L-stable): ``(J - J_old)/dt`` is FiPy's
``TransientTerm``. Steps restart at ``dt_first`` after each change of the top
boundary and grow geometrically by ``growth`` per step, land exactly on
droplet arrivals, output times and the end of contact: the events of
:meth:`hierarchy.schedule.TrainSchedule.event_times`, the schedule fv1d's
compiled loop walks (:meth:`reduced.fv1d.ColumnProblem.schedule`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from hierarchy import constitutive as law
from hierarchy.case import Case
from hierarchy.errors import SolverError
from hierarchy.results import RunOptions, RunResult

from . import fv1d
from .compiled_law import (
    AXIAL, C_CHI, C_D, C_G, C_L0, C_OMEGA, C_RT, SurfaceFace, permeance_coefficient,
    robin_surface, vapour_surface,
)
from . import fv1d_kernels as layout  # history column layout shared with fv1d (output plumbing only)

MODEL = "fipy1d"
DEFAULT_GROWTH = 1.05
FIRST_STEP_FRACTION = 1e-3  # of h0^2 / D, as in fv1d
SWEEP_TOLERANCE = 1e-7  # max |change of J| between sweeps
MAX_SWEEPS = 50


def solve_column(problem: fv1d.ColumnProblem, growth: float = DEFAULT_GROWTH,
                 face_coefficient: str = "secant") -> fv1d.ColumnSolution:
    """FiPy solution of a :class:`reduced.fv1d.ColumnProblem` (same mesh).

    ``face_coefficient``: ``"secant"`` (default; the Kirchhoff-exact face
    coefficient, the same spatial discretisation as fv1d) or ``"interpolated"``
    (textbook ``D_eff(J.faceValue)``, an independent spatial discretisation that
    converges to the same solution but needs much finer meshes at a wet surface,
    where ``D_eff(J_s)`` is 365 times smaller than in the dry layer).
    """
    column = TwinColumn(problem, face_coefficient)
    start = time.perf_counter()
    t = column.schedule.t_start
    column.record(t, layout.FLAG_START)
    if column.schedule.wet_from_start() and t >= 0:
        column.set_wet(True)
    column.events_at(t)
    events = column.schedule.event_times()
    if t < 0:
        events = np.unique(np.append(events, 0.0))  # the first droplet, or the contact's start
    for t_next in events:
        if not (t < t_next <= column.schedule.t_end):  # an event at t = 0 (taken above)
            continue
        t = column.march(t, t_next, growth)
        column.events_at(t)
    column.record(t, layout.FLAG_END)
    return column.solution(t, time.perf_counter() - start)


class TwinColumn:
    """The FiPy column of one problem: its equation (diffusion with the face coefficient of
    ``face_coefficient``, the wet top a constraint or, Robin or in vapour, a source in the
    top cell), the puddle and the records of a run (:func:`solve_column` marches it)."""

    def __init__(self, problem: fv1d.ColumnProblem, face_coefficient: str):
        import fipy  # noqa: PLC0415 (heavy; only this twin needs it)

        self.problem, self.face_coefficient = problem, face_coefficient
        self.law = tuple(float(problem.constants[k]) for k in (C_CHI, C_G, C_RT, C_OMEGA, C_L0, C_D))
        RT = self.law[2]
        self.beta = float(problem.mobility_exponent)
        self.K = permeance_coefficient(float(problem.J0), float(problem.surface_permeance), RT)
        self.J0, self.J_s = float(problem.J0), float(problem.J_wet)
        self.constants = options = problem.kernel_constants()  # the gas's terms as fv1d's kernels read them
        self.K_v, self.activity, self.evaporation = options.vapour, options.activity, options.evaporation
        self.grid = grid = fv1d.problem_mesh(problem)
        self.mesh = mesh = fipy.Grid1D(dx=grid.widths)
        self.J = J = fipy.CellVariable(mesh=mesh, value=self.J0 if problem.initial is None else problem.initial,
                                       hasOld=True)
        self.coeff = fipy.FaceVariable(mesh=mesh, value=0.0)
        self.equation = fipy.TransientTerm(var=J) == fipy.DiffusionTerm(coeff=self.coeff, var=J)
        self.robin = not math.isinf(self.K)
        self.vapour = self.K_v > 0.0
        if self.robin or self.vapour:
            # the Robin face (wet) or the top in vapour (dry) as a boundary source in the top cell,
            # linearised about the current sweep: F(J_0) ~ F* + dF/dJ_0 (J_0 - J_0*) (per cell width h_0)
            self.robin_implicit = fipy.CellVariable(mesh=mesh, value=0.0)
            self.robin_explicit = fipy.CellVariable(mesh=mesh, value=0.0)
            self.equation = (fipy.TransientTerm(var=J) == fipy.DiffusionTerm(coeff=self.coeff, var=J)
                             + fipy.ImplicitSourceTerm(coeff=self.robin_implicit, var=J) + self.robin_explicit)
        # the wet top is a constraint on the faces where ``wet_faces`` is true; toggling
        # the mask (not constrain/release: FiPy 4.0 keeps applying a released
        # constraint in an already-built DiffusionTerm) switches it on and off
        self.wet_faces = fipy.FaceVariable(mesh=mesh, value=False)
        J.constrain(self.J_s, where=self.wet_faces)  # drained only (a Robin top is a source, below)
        # direct solve, refined to round-off: FiPy's default stopping test (relative to
        # the initial residual) would leak ~1e-10 of the content per step
        self.solver = fipy.LinearLUSolver(tolerance=1e-12, iterations=10)
        cell_ids = mesh.faceCellIDs  # (2, faces) masked: the cells on either side of each face
        self.left = np.asarray(cell_ids[0].filled(0))
        self.right_missing = np.ma.getmaskarray(cell_ids[1])
        self.right = np.asarray(cell_ids[1].filled(0))
        self.surface_state = [self.J_s, self.J0]  # the last Robin and vapour surface states (each Newton's start)

        self.dt_first = problem.first_step or FIRST_STEP_FRACTION * grid.widths[0] ** 2 / self.law[5]
        self.schedule = problem.schedule()  # arrivals, end of continuous contact, output times (as fv1d's kernel)
        self.q_height = float(problem.droplet_height)
        self.q_tol = 1e-9 * max(self.q_height, 1e-300)
        self.rows, self.profiles = [], []
        self.q, self.inflow, self.wet = 0.0, 0.0, False
        self.uptake, self.evaporated = 0.0, 0.0  # per area: net from the vapour through the dry top, lost by the puddle
        self.landed = self.reported = 0  # droplets landed, output times reported
        self.sweeps = 0
        self.steps = 0
        self.dt = self.dt_first

    def refresh_surface(self):
        if not (self.robin or self.vapour):
            return
        l0 = self.law[4]
        widths = self.grid.widths
        implicit = np.zeros(widths.size)
        explicit = np.zeros(widths.size)
        top = float(self.J.value[0])
        transmissibility = l0 ** 2 / (0.5 * widths[0])
        F = None
        if self.wet and self.robin:
            self.surface_state[0], F, dF = robin_surface(top, self.J_s, transmissibility, self.K, l0, self.constants,
                                                         self.surface_state[0])
        elif not self.wet and self.vapour:
            self.surface_state[1], F, dF = vapour_surface(top, self.J_s, SurfaceFace(transmissibility, AXIAL, l0, l0),
                                                          self.K_v, self.activity, self.constants,
                                                          self.surface_state[1])
        if F is not None:
            implicit[0] = dF / widths[0]
            explicit[0] = (F - dF * top) / widths[0]
        self.robin_implicit.setValue(implicit)
        self.robin_explicit.setValue(explicit)

    def _face_sides(self):
        values = np.asarray(self.J.value)
        return values[self.left], np.where(self.right_missing, np.asarray(self.J.faceValue), values[self.right])

    def mobility_factor_on_faces(self):
        """Mean of exp(beta phi) of the two sides of each face (as fv1d; 1 for beta = 0)."""
        J_a, J_b = self._face_sides()
        return 0.5 * (law.mobility_factor(J_a, self.beta) + law.mobility_factor(J_b, self.beta))

    def refresh_coefficient(self):
        self.refresh_surface()
        chi, G, RT, omega, l0, D = self.law
        if self.face_coefficient == "interpolated":
            J_face = np.asarray(self.J.faceValue)
            self.coeff.setValue(l0 ** 2 * law.lateral_effective_diffusivity(J_face, chi, G, RT, omega, l0, D)
                                * law.mobility_factor(J_face, self.beta))
            return
        # "secant": D_f = (Phi(J_b) - Phi(J_a)) / (J_b - J_a) between the two sides of the
        # face (the constrained value on a wet boundary face), so that FiPy's flux
        # D_f (J_b - J_a) / d is exactly the Kirchhoff flux (Phi_b - Phi_a) / d
        J_a, J_b = self._face_sides()
        phi_a = law.lateral_kirchhoff_potential(J_a, chi, G, RT, omega, l0, D)
        phi_b = law.lateral_kirchhoff_potential(J_b, chi, G, RT, omega, l0, D)
        close = np.abs(J_b - J_a) < 1e-9
        safe = np.where(close, 1.0, J_b - J_a)
        tangent = law.lateral_effective_diffusivity(0.5 * (J_a + J_b), chi, G, RT, omega, l0, D)
        self.coeff.setValue(l0 ** 2 * np.where(close, tangent, (phi_b - phi_a) / safe)
                            * self.mobility_factor_on_faces())

    def content(self):  # absorbed volume per reference area = top displacement
        return float(np.sum(self.grid.widths * (np.asarray(self.J.value) - self.J0)) / self.J0)

    def take_step(self, dt):
        """One backward-Euler step with Picard sweeps, from J.old; returns success."""
        J = self.J
        J.setValue(J.old.value)
        for _ in range(MAX_SWEEPS):
            before = np.array(J.value)
            self.refresh_coefficient()
            self.equation.solve(var=J, dt=dt, solver=self.solver)
            self.sweeps += 1
            change = np.max(np.abs(np.asarray(J.value) - before))
            if not np.all(np.asarray(J.value) > 1.0):
                return False
            if change < SWEEP_TOLERANCE:
                return True
        return False

    def record(self, t, flag):
        values = np.asarray(self.J.value)
        self.rows.append([t, self.content(), self.q, 1.0 if self.wet else 0.0, self.inflow, values.min(), values.max(),
                          flag, self.uptake, self.evaporated])

    def set_wet(self, state):
        self.wet_faces.setValue(np.asarray(self.mesh.facesLeft) if (state and not self.robin) else False)
        self.wet = state

    def events_at(self, t):
        """The schedule's events at ``t``: the start of contact after an exposure, arrivals,
        the end of continuous contact, output times."""
        schedule, outputs = self.schedule, self.schedule.output_times
        if schedule.wet_from_start() and not self.wet and t >= 0 > schedule.t_start and schedule.contact_end > t:
            self.set_wet(True)
            self.dt = self.dt_first
            self.record(t, layout.FLAG_CONTACT_START)
        for _ in range(self.landed, schedule.arrivals_until(t)):
            if self.problem.mode == "puddle":
                if t > schedule.t_start:
                    self.record(t, layout.FLAG_BEFORE_ARRIVAL)
                self.q += self.q_height
                if not self.wet:
                    self.set_wet(True)
                    self.dt = self.dt_first
            self.record(t, layout.FLAG_ARRIVAL)
            self.landed += 1
        if self.wet and schedule.contact_end <= t:
            self.set_wet(False)
            self.dt = self.dt_first
            self.record(t, layout.FLAG_CONTACT_END)
        while self.reported < outputs.size and outputs[self.reported] <= t:
            self.profiles.append(np.array(self.J.value))
            self.record(t, layout.FLAG_OUTPUT)
            self.reported += 1

    def _empty_within(self, t, step, before):
        """Bisect the step size so that the puddle empties at the end of the step: ``(step, gained, lost)``."""
        lo, hi = 0.0, step
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            self.take_step(mid)
            gained = self.content() - before
            lost = self.evaporation * mid
            if abs(self.q - (gained + lost)) <= self.q_tol or hi - lo <= 1e-12 * abs(t + mid):
                break
            lo, hi = (mid, hi) if self.q - (gained + lost) > 0 else (lo, mid)
        return mid, gained, lost

    def march(self, t, t_next, growth):
        """Steps from ``t`` to the next event ``t_next`` (or to the puddle's emptying before it)."""
        J, mode = self.J, self.problem.mode
        while t < t_next:
            step = min(self.dt, self.problem.max_step, t_next - t)
            landing = t + 1.05 * step >= t_next
            if landing:
                step = t_next - t
            J.updateOld()
            before = self.content()
            if not self.take_step(step):
                J.setValue(J.old.value)
                self.dt = 0.25 * step
                if self.dt < 1e-14 * max(t, 1e-3):
                    raise SolverError(f"fipy twin: sweeps did not converge at t = {t:.6g} s", time_reached=t)
                continue
            gained = self.content() - before
            emptied = False
            lost = self.evaporation * step if self.wet else 0.0
            if mode == "puddle" and self.wet and self.q - (gained + lost) <= self.q_tol:
                step, gained, lost = self._empty_within(t, step, before)
                landing, emptied = False, True
            if self.wet:
                self.inflow += gained
                self.evaporated += lost
                if mode == "puddle":
                    self.q -= gained + lost
            elif self.vapour:
                self.uptake += gained
            t = t_next if landing else t + step
            self.steps += 1
            if emptied:
                self.set_wet(False)
                self.dt = self.dt_first
                self.record(t, layout.FLAG_EMPTIED)
            else:
                self.record(t, layout.FLAG_STEP)
                self.dt = max(self.dt, step * growth) if landing else step * growth
        return t

    def solution(self, t, wall) -> fv1d.ColumnSolution:
        grid = self.grid
        counters = np.zeros(layout.N_COUNTERS, dtype=np.int64)
        counters[layout.CNT_STEPS] = self.steps
        counters[layout.CNT_ROWS] = len(self.rows)
        counters[layout.CNT_NEWTON] = self.sweeps  # Picard sweeps, in the Newton slot
        return fv1d.ColumnSolution(
            problem=self.problem, mesh=grid, J=np.array(self.J.value), history=np.array(self.rows),
            profiles=np.array(self.profiles) if self.profiles else np.zeros((0, grid.widths.size)),
            counters=counters,
            state=np.array([t, self.q, self.inflow, self.dt, 0.0, self.uptake, self.evaporated]),  # ST_T .. ST_EVAPORATED
            status=layout.OK, wall_time_s=wall,
        )


def solve(case: Case, options: RunOptions | None = None, growth: float = DEFAULT_GROWTH,
             face_coefficient: str = "secant") -> RunResult:
    """Same contract as :func:`reduced.fv1d.solve` (same mesh and outputs)."""
    options = options if options is not None else RunOptions()
    case.require_modelled(MODEL, environment=True, exposure=True)

    problem = fv1d.problem_from_case(case)
    fv1d.check_diffusivity(problem)
    solution = solve_column(problem, growth, face_coefficient)
    result = fv1d.run_result(case, solution, compile_time=0.0, completed=True)
    result.model = MODEL
    result.model_note = "fipy twin of " + result.model_note
    result.diagnostics["time_scheme"] = f"backward Euler, steps growing by {growth} from each boundary change"
    result.diagnostics["space_scheme"] = f"FiPy cell-centred FV, {face_coefficient} face coefficient"
    result.diagnostics["picard_sweeps"] = result.diagnostics.pop("newton_iterations")
    for key in ("newton_failures", "rejected_steps", "line_search_halvings", "root_iterations"):
        result.diagnostics.pop(key, None)
    if options.progress is not None:
        options.progress(case.run.duration, case.run.duration)
    return result
