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
    AXIAL, C_CHI, C_D, C_G, C_L0, C_OMEGA, C_RT, permeance_coefficient,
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
    import fipy  # noqa: PLC0415 (heavy; only this twin needs it)

    chi, G, RT, omega, l0, D = (float(problem.constants[k]) for k in (C_CHI, C_G, C_RT, C_OMEGA, C_L0, C_D))
    beta = float(problem.mobility_exponent)
    K = permeance_coefficient(float(problem.J0), float(problem.surface_permeance), RT)
    J0, J_s = float(problem.J0), float(problem.J_wet)
    options = problem.kernel_constants()  # the gas's terms as fv1d's kernels read them
    K_v, activity, evaporation = options.vapour, options.activity, options.evaporation
    grid = fv1d.problem_mesh(problem)
    mesh = fipy.Grid1D(dx=grid.widths)
    J = fipy.CellVariable(mesh=mesh, value=J0 if problem.initial is None else problem.initial, hasOld=True)
    coeff = fipy.FaceVariable(mesh=mesh, value=0.0)
    equation = fipy.TransientTerm(var=J) == fipy.DiffusionTerm(coeff=coeff, var=J)
    robin = not math.isinf(K)
    vapour = K_v > 0.0
    if robin or vapour:
        # the Robin face (wet) or the top in vapour (dry) as a boundary source in the top cell,
        # linearised about the current sweep: F(J_0) ~ F* + dF/dJ_0 (J_0 - J_0*) (per cell width h_0)
        robin_implicit = fipy.CellVariable(mesh=mesh, value=0.0)
        robin_explicit = fipy.CellVariable(mesh=mesh, value=0.0)
        equation = (fipy.TransientTerm(var=J) == fipy.DiffusionTerm(coeff=coeff, var=J)
                    + fipy.ImplicitSourceTerm(coeff=robin_implicit, var=J) + robin_explicit)
    # the wet top is a constraint on the faces where ``wet_faces`` is true; toggling
    # the mask (not constrain/release: FiPy 4.0 keeps applying a released
    # constraint in an already-built DiffusionTerm) switches it on and off
    wet_faces = fipy.FaceVariable(mesh=mesh, value=False)
    J.constrain(J_s, where=wet_faces)  # drained only (a Robin top is a source, below)
    # direct solve, refined to round-off: FiPy's default stopping test (relative to
    # the initial residual) would leak ~1e-10 of the content per step
    solver = fipy.LinearLUSolver(tolerance=1e-12, iterations=10)

    cell_ids = mesh.faceCellIDs  # (2, faces) masked: the cells on either side of each face
    left = np.asarray(cell_ids[0].filled(0))
    right_missing = np.ma.getmaskarray(cell_ids[1])
    right = np.asarray(cell_ids[1].filled(0))

    surface_state = [J_s, J0]  # the last Robin and vapour surface states (each Newton's start)

    def refresh_surface():
        if not (robin or vapour):
            return
        implicit = np.zeros(grid.widths.size)
        explicit = np.zeros(grid.widths.size)
        top = float(J.value[0])
        transmissibility = l0 ** 2 / (0.5 * grid.widths[0])
        F = None
        if wet and robin:
            surface_state[0], F, dF = robin_surface(top, J_s, transmissibility, K, chi, G, RT, omega, l0, D, beta,
                                                    surface_state[0])
        elif not wet and vapour:
            surface_state[1], F, dF = vapour_surface(top, J_s, transmissibility, K_v, activity, AXIAL, l0, chi, G, RT,
                                                     omega, l0, D, beta, surface_state[1])
        if F is not None:
            implicit[0] = dF / grid.widths[0]
            explicit[0] = (F - dF * top) / grid.widths[0]
        robin_implicit.setValue(implicit)
        robin_explicit.setValue(explicit)

    def mobility_factor_on_faces():
        """Mean of exp(beta phi) of the two sides of each face (as fv1d; 1 for beta = 0)."""
        values = np.asarray(J.value)
        J_a = values[left]
        J_b = np.where(right_missing, np.asarray(J.faceValue), values[right])
        return 0.5 * (law.mobility_factor(J_a, beta) + law.mobility_factor(J_b, beta))

    def refresh_coefficient():
        refresh_surface()
        if face_coefficient == "interpolated":
            J_face = np.asarray(J.faceValue)
            coeff.setValue(l0 ** 2 * law.lateral_effective_diffusivity(J_face, chi, G, RT, omega, l0, D)
                           * law.mobility_factor(J_face, beta))
            return
        # "secant": D_f = (Phi(J_b) - Phi(J_a)) / (J_b - J_a) between the two sides of the
        # face (the constrained value on a wet boundary face), so that FiPy's flux
        # D_f (J_b - J_a) / d is exactly the Kirchhoff flux (Phi_b - Phi_a) / d
        values = np.asarray(J.value)
        J_a = values[left]
        J_b = np.where(right_missing, np.asarray(J.faceValue), values[right])
        phi_a = law.lateral_kirchhoff_potential(J_a, chi, G, RT, omega, l0, D)
        phi_b = law.lateral_kirchhoff_potential(J_b, chi, G, RT, omega, l0, D)
        close = np.abs(J_b - J_a) < 1e-9
        safe = np.where(close, 1.0, J_b - J_a)
        tangent = law.lateral_effective_diffusivity(0.5 * (J_a + J_b), chi, G, RT, omega, l0, D)
        coeff.setValue(l0 ** 2 * np.where(close, tangent, (phi_b - phi_a) / safe) * mobility_factor_on_faces())

    def content():  # absorbed volume per reference area = top displacement
        return float(np.sum(grid.widths * (np.asarray(J.value) - J0)) / J0)

    def take_step(dt):
        """One backward-Euler step with Picard sweeps, from J.old; returns success."""
        J.setValue(J.old.value)
        for _ in range(MAX_SWEEPS):
            before = np.array(J.value)
            refresh_coefficient()
            equation.solve(var=J, dt=dt, solver=solver)
            sweeps[0] += 1
            change = np.max(np.abs(np.asarray(J.value) - before))
            if not np.all(np.asarray(J.value) > 1.0):
                return False
            if change < SWEEP_TOLERANCE:
                return True
        return False

    dt_first = problem.first_step or FIRST_STEP_FRACTION * grid.widths[0] ** 2 / D
    schedule = problem.schedule()  # arrivals, end of continuous contact, output times (as fv1d's kernel)
    outputs = schedule.output_times
    q_height = float(problem.droplet_height)
    q_tol = 1e-9 * max(q_height, 1e-300)
    mode = problem.mode
    rows, profiles = [], []
    q, inflow, wet = 0.0, 0.0, False
    uptake, evaporated = 0.0, 0.0  # per area: net from the vapour through the dry top, lost by the puddle

    def record(t, flag):
        values = np.asarray(J.value)
        rows.append([t, content(), q, 1.0 if wet else 0.0, inflow, values.min(), values.max(), flag, uptake,
                     evaporated])

    def set_wet(state):
        nonlocal wet
        wet_faces.setValue(np.asarray(mesh.facesLeft) if (state and not robin) else False)
        wet = state

    landed = reported = 0  # droplets landed, output times reported

    def events_at(t):
        """The schedule's events at ``t``: the start of contact after an exposure, arrivals,
        the end of continuous contact, output times."""
        nonlocal landed, reported, q, dt
        if schedule.wet_from_start() and not wet and t >= 0 > schedule.t_start and schedule.contact_end > t:
            set_wet(True)
            dt = dt_first
            record(t, layout.FLAG_CONTACT_START)
        for _ in range(landed, schedule.arrivals_until(t)):
            if mode == "puddle":
                if t > schedule.t_start:
                    record(t, layout.FLAG_BEFORE_ARRIVAL)
                q += q_height
                if not wet:
                    set_wet(True)
                    dt = dt_first
            record(t, layout.FLAG_ARRIVAL)
            landed += 1
        if wet and schedule.contact_end <= t:
            set_wet(False)
            dt = dt_first
            record(t, layout.FLAG_CONTACT_END)
        while reported < outputs.size and outputs[reported] <= t:
            profiles.append(np.array(J.value))
            record(t, layout.FLAG_OUTPUT)
            reported += 1

    start = time.perf_counter()
    sweeps = [0]
    steps = 0
    t = schedule.t_start
    dt = dt_first
    record(t, layout.FLAG_START)
    if schedule.wet_from_start() and t >= 0:
        set_wet(True)
    events_at(t)
    events = schedule.event_times()
    if t < 0:
        events = np.unique(np.append(events, 0.0))  # the first droplet, or the contact's start
    for t_next in events:
        if not (t < t_next <= schedule.t_end):  # an event at t = 0 (taken above)
            continue
        while t < t_next:
            step = min(dt, problem.max_step, t_next - t)
            landing = t + 1.05 * step >= t_next
            if landing:
                step = t_next - t
            J.updateOld()
            before = content()
            if not take_step(step):
                J.setValue(J.old.value)
                dt = 0.25 * step
                if dt < 1e-14 * max(t, 1e-3):
                    raise SolverError(f"fipy twin: sweeps did not converge at t = {t:.6g} s", time_reached=t)
                continue
            gained = content() - before
            emptied = False
            lost = evaporation * step if wet else 0.0
            if mode == "puddle" and wet and q - (gained + lost) <= q_tol:
                # bisect the step size so that the puddle empties at the end of the step
                lo, hi = 0.0, step
                for _ in range(200):
                    mid = 0.5 * (lo + hi)
                    take_step(mid)
                    gained = content() - before
                    lost = evaporation * mid
                    if abs(q - (gained + lost)) <= q_tol or hi - lo <= 1e-12 * abs(t + mid):
                        break
                    lo, hi = (mid, hi) if q - (gained + lost) > 0 else (lo, mid)
                step, landing, emptied = mid, False, True
            if wet:
                inflow += gained
                evaporated += lost
                if mode == "puddle":
                    q -= gained + lost
            elif vapour:
                uptake += gained
            t = t_next if landing else t + step
            steps += 1
            if emptied:
                set_wet(False)
                dt = dt_first
                record(t, layout.FLAG_EMPTIED)
            else:
                record(t, layout.FLAG_STEP)
                dt = max(dt, step * growth) if landing else step * growth
        events_at(t)
    record(t, layout.FLAG_END)
    wall = time.perf_counter() - start
    counters = np.zeros(layout.N_COUNTERS, dtype=np.int64)
    counters[layout.CNT_STEPS] = steps
    counters[layout.CNT_ROWS] = len(rows)
    counters[layout.CNT_NEWTON] = sweeps[0]  # Picard sweeps, in the Newton slot
    return fv1d.ColumnSolution(
        problem=problem, mesh=grid, J=np.array(J.value), history=np.array(rows),
        profiles=np.array(profiles) if profiles else np.zeros((0, grid.widths.size)),
        counters=counters, state=np.array([t, q, inflow, dt, 0.0, uptake, evaporated]),  # layout.ST_T .. ST_EVAPORATED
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
