"""RunResult from the integrator's state (complete or partial)."""

from __future__ import annotations

import numpy as np

from hierarchy.regime import droplet_quantum
from hierarchy.regime import simulated_regime as regime_rule
from hierarchy.results import RunResult
from hierarchy.shape import classify_shape

from .solver import EMPTY_TOLERANCE

MODEL_NOTE = (
    "level 3: scikit-fem axisymmetric u-mu (Taylor-Hood Q2/Q1), large deformation, Newton with exact "
    "Jacobian, backward Euler with adaptive steps; reference frame = stress-free pre-swollen state J0"
)


def simulated_regime(case, state) -> tuple[str, dict]:
    """The rule of :mod:`hierarchy.regime` on the whole sample (quantum
    ``V_d J0 / V_ref``); for continuous and bath contact the reported puddle,
    dispensed - absorbed, plays ``q`` (empty within EMPTY_TOLERANCE droplets)."""
    train = case.train
    train_end = min(train.end_time, case.run.duration)
    arrivals = [t for t in train.arrival_times if t <= case.run.duration]
    if train.contact == "puddle":
        emptied = state["puddle_emptied_at"]
    else:
        emptied = [row[0] for row in state["rows"] if row[4] <= EMPTY_TOLERANCE * train.droplet_volume]
    spreads = list(state["spread_before_arrival"])[: len(arrivals)]
    spreads += [float("nan")] * (len(arrivals) - len(spreads))  # a partial run: unknown = not uniform
    quantum = droplet_quantum(train.droplet_volume, case.material.reference_swelling, case.sample.reference_volume)
    return regime_rule(arrivals, train_end, emptied, spreads, quantum)


def build_result(problem, integrator, completed=True) -> RunResult:
    s = integrator.state
    case = problem.case
    times = np.array([r[0] for r in s["rows"]], dtype=float)
    col = lambda k: np.array([r[k] for r in s["rows"]], dtype=float)  # noqa: E731
    J = s["J_q"]
    d = problem.disc
    mean_J = d.volume_integral(J) / d.volume_integral(np.ones_like(J))
    if s["shape_profile"] is not None:
        (tr, tz), (sr, sz) = s["shape_profile"]
    else:
        (tr, tz), (sr, sz) = problem.surface.top_surface(s["x"]), problem.surface.side_wall(s["x"])
    shape = classify_shape(tr, tz, sr, sz, case.sample.radius, case.sample.thickness)
    loop = s["loop_s"]
    regime, regime_details = simulated_regime(case, s)
    diagnostics = {
        "dofs": int(d.n), "displacement_dofs": int(d.n_u), "mu_dofs": int(d.n_m),
        "elements": int(problem.section.mesh.t.shape[1]),
        "mesh_r_points": int(problem.section.r_points.size), "mesh_z_points": int(problem.section.z_points.size),
        "steps": int(s["steps"]), "rejected_steps": int(s["rejected"]), "newton_cuts": int(s["cuts_total"]),
        "newton_iterations": int(s["newton_iterations"]),
        "factorizations": int(s.get("factorizations", 0)),
        "assembly_s": float(s["assembly_s"]), "linear_solve_s": float(s["solve_s"]),
        "rest_s": float(loop - s["assembly_s"] - s["solve_s"]),
        "setup_s": float(problem.setup_s),
        "inflow_volume_m3": float(s["inflow"]),
        "wet_ramp_time_s": float(problem.ramp_s),
        "viscous_time_s": float(problem.viscous_s),
        "time_tolerance": float(integrator.rtol),
        "puddle_emptied_at_s": list(map(float, s["puddle_emptied_at"])),
        "stability_checks": s["stability_checks"],
        "regime": regime_details,
    }
    train_end = s["train_end_max"] if s["train_end_max"] is not None else problem.surface.max_displacement(s["x"])
    return RunResult(
        model="fe",
        model_note=MODEL_NOTE,
        case=case,
        times=times,
        center_displacement=col(1),
        max_displacement=col(2),
        absorbed_volume=col(3),
        puddle_volume=col(4),
        wet=np.array([bool(r[5]) for r in s["rows"]]),
        profiles=dict(s["profiles"]),
        final_mean_J=float(mean_J),
        final_min_J=float(J.min()),
        final_max_J=float(J.max()),
        train_end_max_displacement=float(train_end),
        temporal_regime=regime,
        shape=shape,
        wall_time_s=float(loop + problem.setup_s),
        compile_time_s=0.0,
        steps=int(s["steps"]),
        fields=list(s["fields"]),
        instability=s["instability"],
        diagnostics=diagnostics,
        completed=completed,
    )
