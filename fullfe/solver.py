"""Time integration of the coupled u–mu problem with the droplet train.

Backward Euler (the only scheme whose discrete solvent balance telescopes
exactly: the sum of the mass-equation residuals over all dofs is the change of
absorbed volume, so the reaction at the wet Dirichlet dofs *is* the inflow and
the balance closes to the Newton tolerance).

Adaptive steps: the local error of backward Euler is estimated from the
difference between the solution and a linear extrapolation of the last two
accepted states, on the absorbed volume and on the top's largest and axial
displacement (``err = |y - y_pred| dt/(dt + dt_prev) / (rtol max(|y|, floor))``);
``dt`` is scaled by ``0.9 err^-1/2`` within [0.3, 2]; a step with ``err > 3`` is
redone. Steps land on every droplet arrival, output time, end of the wet
period and end of each wetting ramp; after each wetting they restart at
``ramp/8``. A Newton failure cuts the step by 4 and retries; after
``MAX_CUTS`` consecutive cuts the run stops with SolverError (the partial
RunResult of the last good state attached).

Puddle: the volume ``q`` jumps by ``V_d`` at each arrival; while ``q > 0``
the footprint is held at ``mu = 0`` (drained) or carries the Robin flux
(finite surface permeance) and ``q`` decreases by the inflow (the reaction,
or the Robin flux integral at the end of the step). If a step would drive ``q`` below zero, the emptying instant is
located by regula falsi on the step length (each trial a Newton solve) to
``|q| <= 1e-9 V_d``; the footprint is insulated from then until the next
arrival.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import SolverError

from . import boundary
from .forms import Discretisation, WetSurface
from .mesh import build_mesh
from .newton import Factorization, Timers, solve
from .output import FieldSampler, SurfaceSampler, drained_stability


class IntegratorFailure(SolverError):
    """The integrator gave up (raised by :meth:`Integrator.run`); ``fullfe.simulate``
    turns it into a :class:`SolverError` carrying the partial result (so the
    integrator does not depend on the result module)."""

MAX_CUTS = 8
# Regularisation (docs/theory.md, "Numerical hazards": "a small viscosity"): a damping stress
# (t_v/dt) G (F - F_old)/l0 added to the mechanics, t_v = VISCOUS_FRACTION R_d^2/D
# (0.05 s for the 10 uL droplet; in diffusion units so scale invariance holds).
# Without it the laterally compressed wet skin of the published material
# buckles at the element scale within ~1 s and Newton stalls; its effect on
# the outputs is measured in docs/parts/fe.md. Set to 0 to switch it off.
VISCOUS_FRACTION = 1.7e-4
DEFAULT_TIME_TOLERANCE = 1e-3  # backward Euler; the column study in docs/parts/fe.md
REJECT_ERROR = 3.0
EMPTY_TOLERANCE = 1e-9  # of V_d, puddle emptying instant
MAX_EMPTY_ITERATIONS = 40


class Problem:
    """Everything fixed for a case: mesh, bases, dof sets, scales."""

    def __init__(self, case):
        self.case = case
        m = case.material
        self.ramp_s = boundary.ramp_time(case)
        self.section = build_mesh(case, self.ramp_s)
        self.disc = Discretisation(self.section, m)
        self.L = self.section.length_scale
        self.T = self.L ** 2 / m.diffusivity  # time scale, s
        self.V = self.L ** 3  # volume scale, m^3
        self.m0 = m.reference_chemical_potential / m.RT
        self.J_wet = equilibrium_swelling(m, "lateral")  # the ramp's end value (mu = 0)
        self.fixed_u = boundary.displacement_dirichlet(self.disc, case)
        self.wet_dofs = boundary.wet_mu_dofs(self.disc, case)
        n = self.disc.n
        all_dofs = np.arange(n)
        self.free_dry = np.setdiff1d(all_dofs, self.fixed_u)
        # flux-limited surface (finite k_s): a Robin term on the wet facets, no Dirichlet mu;
        # its own free array so that the LU of the dry system is not reused while wet
        self.wet_surface = None
        if m.drained_surface:
            self.free_wet = np.setdiff1d(self.free_dry, self.wet_dofs)
        else:
            biot = m.surface_permeance * self.L / m.diffusivity
            self.wet_surface = WetSurface(self.disc, boundary.wet_facets(self.disc, case), biot)
            self.free_wet = self.free_dry.copy()
        self.viscous_s = VISCOUS_FRACTION * case.train.droplet_radius ** 2 / m.diffusivity
        self.surface = SurfaceSampler(self.disc)
        self.fields = FieldSampler(self.disc)

    def initial_state(self):
        x = np.zeros(self.disc.n)
        x[self.disc.n_u:] = self.m0
        return x


def _events(case):
    train, run = case.train, case.run
    times = set(run.output_times) | {run.duration}
    times |= {t for t in train.arrival_times if t < run.duration}
    if train.end_time < run.duration:
        times.add(train.end_time)  # wet period ends (continuous); regime and shape sampled (all)
    return sorted(times)


class Integrator:
    def __init__(self, problem: Problem, options):
        self.p = problem
        self.options = options
        case = problem.case
        self.case = case
        num = case.numerics
        self.rtol = float(num.time_tolerance) if num.time_tolerance is not None else DEFAULT_TIME_TOLERANCE
        self.dt_max = float(num.max_time_step) if num.max_time_step is not None else case.run.duration / 8.0
        self.events = _events(case)
        self.timers = Timers()
        self.factor = Factorization()  # LU reused across Newton iterations and steps
        self.state = None
        self._last_failure = None  # the last Newton failure's statistics (where it stalled)

    # ------------------------------------------------------------ state
    def fresh_state(self):
        p, case = self.p, self.case
        x = p.initial_state()
        J_q = p.disc.volume_ratio(x)
        s = {
            "t": 0.0, "x": x, "J_q": J_q, "dt": p.ramp_s / 8.0,
            "history": [],  # (t, y) of accepted states since the last wetting, for the error estimate
            "wet": False, "wet_since": 0.0, "J_start": None,
            "puddle": 0.0, "dispensed": 0.0, "inflow": 0.0,
            "next_arrival": 0, "event_index": 0, "steps": 0, "rejected": 0, "cuts_total": 0,
            "rows": [], "profiles": {}, "fields": [], "spread_before_arrival": [],
            "train_end_max": None, "instability": None, "stability_checks": [],
            "newton_iterations": 0, "factorizations": 0, "assembly_s": 0.0, "solve_s": 0.0, "loop_s": 0.0,
            "shape_profile": None, "puddle_emptied_at": [],
        }
        self.state = s
        contact = case.train.contact
        if contact in ("continuous", "bath"):
            self._wet(True)
        self._arrivals_at(0.0)
        self._record_row()
        return s

    # --------------------------------------------------------- helpers
    def _wet(self, on):
        s = self.state
        if on and not s["wet"]:
            s["wet"] = True
            s["wet_since"] = s["t"]
            m = self.case.material
            # where the ramp starts, in J: the constrained layer's equilibrium at each dof's mu
            mu_start = np.minimum(s["x"][self.p.wet_dofs], 0.0) * m.RT
            s["J_start"] = np.array([equilibrium_swelling(m, "lateral", mu) for mu in mu_start])
            s["history"] = []
            s["dt"] = self.p.ramp_s / 8.0
        elif not on and s["wet"]:
            s["wet"] = False
            s["history"] = []

    def _boundary_values(self, t):
        s = self.state
        frac = boundary.ramp_fraction(t - s["wet_since"], self.p.ramp_s)
        return boundary.ramped_potential(s["J_start"], self.p.J_wet, frac, self.case.material)

    def _regime_sample(self):
        """Before each arrival k >= 1 and at the end of the train: the spread
        max J - min J of the swelling (for hierarchy.regime)."""
        J = self.state["J_q"]
        self.state["spread_before_arrival"].append(float(J.max()) - float(J.min()))

    def _arrivals_at(self, t):
        """Droplets landing at time t (within round-off)."""
        s, train = self.state, self.case.train
        while s["next_arrival"] < train.count and train.arrival_times[s["next_arrival"]] <= t * (1 + 1e-12) + 1e-12:
            k = s["next_arrival"]
            if k > 0:
                self._regime_sample()
            s["dispensed"] += train.droplet_volume
            s["next_arrival"] += 1
            if train.contact == "puddle":
                s["puddle"] += train.droplet_volume
                self._wet(True)

    def _puddle_volume(self):
        s = self.state
        if self.case.train.contact == "puddle":
            return s["puddle"]
        return s["dispensed"] - self._absorbed()

    def _absorbed(self):
        return self.p.disc.absorbed_volume(self.state["J_q"]) * self.p.V

    def _y(self, x, J_q):
        d, sur = self.p.disc, self.p.surface
        return np.array([
            d.absorbed_volume(J_q),
            float(np.max(x[sur.top[2]])),
            float(x[sur.axis_top_dof_z]),
        ])

    def _record_row(self):
        s = self.state
        x = s["x"]
        sur = self.p.surface
        s["rows"].append((
            s["t"], sur.center_displacement(x), sur.max_displacement(x), self._absorbed(),
            self._puddle_volume(), bool(s["wet"]),
        ))

    # ------------------------------------------------------------ a step
    def _attempt(self, dt):
        """One backward-Euler step of length dt (s) from the current state.
        Returns (x, J_q, inflow volume in m^3) or None if Newton failed."""
        p, s = self.p, self.state
        x0 = s["x"].copy()
        t_new = s["t"] + dt
        surface = None
        if s["wet"] and p.wet_surface is not None:
            m_ext = np.zeros(p.disc.n_m)
            m_ext[p.wet_dofs - p.disc.n_u] = self._boundary_values(t_new)  # the ramped external potential
            surface = (p.wet_surface, m_ext)
            free = p.free_wet
        elif s["wet"]:
            x0[p.wet_dofs] = self._boundary_values(t_new)
            free = p.free_wet
        else:
            free = p.free_dry
        visc = p.viscous_s / dt if p.viscous_s > 0 else 0.0
        F_old = p.disc.deformation(s["x"]) if visc > 0 else None
        x, R, stats = solve(p.disc, x0, s["J_q"], dt / p.T, free, self.timers, F_old=F_old, viscosity=visc,
                            factor=self.factor, surface=surface)
        if R is None:
            self._last_failure = stats
            return None
        if surface is not None:
            inflow = p.wet_surface.inflow_rate(x, surface[1]) * (dt / p.T) * p.V
        elif s["wet"]:
            inflow = float(np.sum(R[p.wet_dofs])) * (dt / p.T) * p.V
        else:
            inflow = 0.0
        return x, p.disc.volume_ratio(x), inflow

    def _error(self, dt, x, J_q):
        s = self.state
        h = s["history"]
        if len(h) < 2:
            return None
        (t1, y1), (t2, y2) = h[-2], h[-1]
        dt_prev = t2 - t1
        y = self._y(x, J_q)
        pred = y2 + (y2 - y1) * dt / dt_prev
        floors = np.array([0.01 * self.case.train.droplet_volume / self.p.V, 1e-3, 1e-3])
        scale = self.rtol * np.maximum(np.abs(y), floors)
        return float(np.max(np.abs(y - pred) / scale) * dt / (dt + dt_prev))

    def _locate_emptying(self, dt_full, result_full):
        """Regula falsi on the step length for puddle - inflow(dt) = 0."""
        s = self.state
        q = s["puddle"]
        lo, g_lo = 0.0, q
        hi, g_hi, res_hi = dt_full, q - result_full[2], result_full
        best = (hi, res_hi)
        for _ in range(MAX_EMPTY_ITERATIONS):
            dt = hi - g_hi * (hi - lo) / (g_hi - g_lo)
            dt = min(max(dt, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
            res = self._attempt(dt)
            if res is None:
                return None
            g = q - res[2]
            best = (dt, res)
            if abs(g) <= EMPTY_TOLERANCE * self.case.train.droplet_volume:
                return best
            if g > 0:
                lo, g_lo = dt, g
            else:
                hi, g_hi = dt, g
        return best

    def _accept(self, dt, result):
        s = self.state
        x, J_q, inflow = result
        s["t"] += dt
        s["x"], s["J_q"] = x, J_q
        s["inflow"] += inflow
        if s["wet"] and self.case.train.contact == "puddle":
            s["puddle"] -= inflow
        s["steps"] += 1
        s["history"] = (s["history"] + [(s["t"], self._y(x, J_q))])[-2:]

    # ------------------------------------------------------------ the loop
    def run(self):
        s = self.state
        case, p = self.case, self.p
        t_end = case.run.duration
        last_checkpoint = time.perf_counter()
        loop_start = time.perf_counter()
        loop_before = s["loop_s"]
        timers = self.timers
        timers.assembly_s, timers.solve_s, timers.newton_iterations = s["assembly_s"], s["solve_s"], s["newton_iterations"]
        timers.factorizations = s.get("factorizations", 0)
        cuts = 0
        while s["t"] < t_end * (1.0 - 1e-12):
            while self.events[s["event_index"]] <= s["t"] * (1.0 + 1e-12):
                s["event_index"] += 1
            t_event = self.events[s["event_index"]]
            if s["wet"]:
                t_ramp_end = s["wet_since"] + p.ramp_s
                if t_ramp_end > s["t"] * (1.0 + 1e-12):
                    t_event = min(t_event, t_ramp_end)
            gap = t_event - s["t"]
            dt = min(s["dt"], self.dt_max, gap)
            if gap - dt < 0.05 * dt:
                dt = gap
            result = self._attempt(dt)
            if result is None:
                cuts += 1
                s["cuts_total"] += 1
                if cuts > MAX_CUTS:
                    self._fail(f"Newton failed {MAX_CUTS} times in a row ({self._last_failure.reason}) "
                               f"at t = {s['t']:.6g} s with dt = {dt:.3g} s")
                s["dt"] = dt / 4.0
                continue
            err = self._error(dt, result[0], result[1])
            if err is not None and err > REJECT_ERROR and dt > 1e-6 * p.ramp_s:
                s["rejected"] += 1
                s["dt"] = dt * max(0.3, 0.9 / math.sqrt(err))
                continue
            emptied = False
            if case.train.contact == "puddle" and s["wet"] and result[2] > s["puddle"]:
                located = self._locate_emptying(dt, result)
                if located is None:
                    cuts += 1
                    s["cuts_total"] += 1
                    s["dt"] = dt / 4.0
                    continue
                dt, result = located
                emptied = True
            cuts = 0
            dt_proposed = s["dt"]
            clipped = dt < 0.999 * dt_proposed
            self._accept(dt, result)
            base = dt_proposed if clipped else dt
            if err is None:
                s["dt"] = base if clipped else 2.0 * dt
            else:
                s["dt"] = base * min(2.0, max(0.3, 0.9 / math.sqrt(max(err, 1e-12))))
            if emptied:
                s["puddle_emptied_at"].append(s["t"])
                s["puddle"] = 0.0 if abs(s["puddle"]) <= EMPTY_TOLERANCE * case.train.droplet_volume else s["puddle"]
                self._wet(False)
            self._after_step()
            t_row, center, top_max, absorbed, puddle, _ = s["rows"][-1]
            self.options.report("fe", s["t"], t_end, {
                "center_displacement_m": center, "max_displacement_m": top_max,
                "absorbed_volume_m3": absorbed, "puddle_volume_m3": puddle} if t_row == s["t"] else None)
            s["loop_s"] = loop_before + time.perf_counter() - loop_start
            s["assembly_s"], s["solve_s"], s["newton_iterations"] = timers.assembly_s, timers.solve_s, timers.newton_iterations
            s["factorizations"] = timers.factorizations
            now = time.perf_counter()
            if self.options.save_checkpoint is not None and now - last_checkpoint >= self.options.checkpoint_interval_s:
                self.options.save_checkpoint(self.checkpoint())
                last_checkpoint = now
        s["loop_s"] = loop_before + time.perf_counter() - loop_start
        return s

    def _after_step(self):
        s, case = self.state, self.case
        t = s["t"]
        hit = lambda target: abs(t - target) <= 1e-9 * max(1.0, target)  # noqa: E731
        if case.train.contact == "continuous" and hit(case.train.end_time) and s["wet"]:
            self._wet(False)
        self._arrivals_at(t)
        train_end = min(case.train.end_time, case.run.duration)
        if s["train_end_max"] is None and t >= train_end * (1 - 1e-12):
            s["train_end_max"] = self.p.surface.max_displacement(s["x"])
            s["shape_profile"] = (self.p.surface.top_surface(s["x"]), self.p.surface.side_wall(s["x"]))
            self._regime_sample()
            self._check_stability("train end")
        self._record_row()  # a row at every accepted step (arrivals and output times included)
        for t_out in case.run.output_times:
            if hit(t_out) and t_out not in s["profiles"]:
                s["profiles"][t_out] = self.p.surface.profile(s["x"])
                s["fields"].append(self.p.fields.field(t, s["x"], s["J_q"], case.material.RT))
                if not hit(train_end):
                    self._check_stability(f"output {t_out:g} s")
                if self.options.save_checkpoint is not None:
                    self.options.save_checkpoint(self.checkpoint())

    def _check_stability(self, label):
        s = self.state
        negatives, where = drained_stability(self.p.disc, s["x"], self.p.fixed_u)
        s["stability_checks"].append({"time_s": s["t"], "label": label, "negative_eigenvalues": negatives})
        if negatives and s["instability"] is None:
            L = self.p.L
            s["instability"] = {
                "time_s": s["t"],
                "kind": "drained mechanical tangent not positive definite (creasing / buckling possible)",
                "negative_eigenvalues": negatives,
                "r_m": None if where is None else where[0] * L,
                "z_m": None if where is None else where[1] * L,
            }

    def _fail(self, message):
        s = self.state
        stats = self._last_failure
        info = {"time_s": s["t"], "kind": "Newton stall", "reason": message}
        if stats is not None and stats.last_update_location is not None:
            dof = stats.last_update_location
            d = self.p.disc
            loc = d.u_location[:, dof] if dof < d.n_u else d.m_location[:, dof - d.n_u]
            info["r_m"], info["z_m"] = float(loc[0]) * self.p.L, float(loc[1]) * self.p.L
        if s["instability"] is None:
            s["instability"] = info
        raise IntegratorFailure(f"fe: {message}", time_reached=s["t"])

    # --------------------------------------------------------- checkpoints
    def checkpoint(self):
        # a deep copy: the caller may keep the object while the run goes on
        return copy.deepcopy({"format": "fullfe-2", "case": self.case.to_dict(), "state": self.state})

    def restore(self, saved):
        if not isinstance(saved, dict) or saved.get("format") != "fullfe-2":
            return False
        if saved.get("case") != self.case.to_dict():
            return False
        self.state = saved["state"]
        if self.state["x"].shape != (self.p.disc.n,):
            self.state = None
            return False
        return True
