"""Level 3: scikit-fem coupled axisymmetric large-deformation u–mu solver (``--model fe``).

``solve(case, options) -> RunResult``; see docs/parts/fe.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hierarchy.errors import SolverError
from hierarchy.results import RunOptions, StopRequested

if TYPE_CHECKING:
    from hierarchy.case import Case
    from hierarchy.results import RunResult

__all__ = ["solve"]


def solve(case: Case, options: RunOptions | None = None) -> RunResult:
    """Run the case with the full FE model and return a :class:`RunResult`.

    Raises :class:`~hierarchy.errors.InputError` for a material whose
    diffusion problem is ill-posed on the swelling range (spinodal) and
    :class:`~hierarchy.errors.SolverError` (partial result in ``.state``) when
    Newton fails ``MAX_CUTS`` times in a row; with ``options.resume``, a
    checkpoint of another format version is refused
    (:class:`~hierarchy.errors.CheckpointError`, an InputError).
    """
    from hierarchy.equilibrium import equilibrium_swelling
    from hierarchy.sorption import check_positive_diffusivity

    from .problem import FEProblem
    from .result import build_result
    from .solver import Integrator, IntegratorFailure

    case.require_modelled("fe", environment=True, exposure=True)
    options = options if options is not None else RunOptions()
    m = case.material
    check_positive_diffusivity(m, m.reference_swelling, equilibrium_swelling(m, "lateral"))
    problem = FEProblem(case)
    integrator = Integrator(problem, options)
    restored = False
    if options.resume and options.load_checkpoint is not None:
        saved = options.load_checkpoint()
        if saved is not None:
            restored = integrator.restore(saved)
    if not restored:
        integrator.fresh_state()
    try:
        integrator.run()
    except IntegratorFailure as failure:
        partial = build_result(problem, integrator, completed=False)
        raise SolverError(str(failure), time_reached=failure.time_reached, state=partial) from None
    except StopRequested:  # at a report, after an accepted step: a state to continue from
        if options.save_checkpoint is not None:
            options.save_checkpoint(integrator.checkpoint())
        result = build_result(problem, integrator, completed=False)
        result.diagnostics["stopped_by_callback_s"] = float(integrator.state.step.t)
        return result
    return build_result(problem, integrator)
