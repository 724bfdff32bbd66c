"""What tests/test_fipy_twin.py and tests/test_fipy_twin_model_forms.py share:
the column problem both solve with fv1d and the FiPy twin, and the check that
the twin's difference from fv1d is its first-order (backward-Euler) time error.

The twin steps grow geometrically by ``growth``; its time error is first order
in ``growth - 1`` while fv1d's TR-BDF2 error (~1e-5 here) is negligible, so
halving ``growth - 1`` (1.1 -> 1.05) halves the difference (ratio 2, allowed
1.5 .. 2.6 for the higher-order rest), and the Richardson extrapolation
``2 twin(1.05) - twin(1.1)`` to growth -> 1 lands on fv1d within 2e-3 (what is
left: fv1d's own time error at tolerance 2e-4 and the O(dt^2) rest).
"""

from __future__ import annotations

import numpy as np

from hierarchy.equilibrium import equilibrium_swelling
from reduced import fipy_twin, fv1d

GROWTHS = (1.1, 1.05)  # coarse, fine: growth - 1 halves


def column_problem(material, **kw) -> fv1d.ColumnProblem:
    """The 1 mm column of ``material`` (its model forms too), wetted at the lateral equilibrium."""
    return fv1d.ColumnProblem(constants=material.constants(), J0=material.reference_swelling,
                              J_wet=equilibrium_swelling(material, "lateral"), thickness=1e-3,
                              mobility_exponent=material.mobility_exponent, surface_permeance=material.surface_permeance,
                              **kw)


def assert_first_order_time_error(problem: fv1d.ColumnProblem) -> np.ndarray:
    """fv1d and the twin at both growths, compared at the problem's output times
    (the top displacement); returns the fine twin's relative difference."""
    reference = fv1d.solve_column(problem).at_outputs()
    twins = {g: fipy_twin.solve_column(problem, growth=g).at_outputs() for g in GROWTHS}
    coarse, fine = GROWTHS
    e_coarse, e_fine = twins[coarse] / reference - 1.0, twins[fine] / reference - 1.0
    assert np.all(1.5 < e_coarse / e_fine) and np.all(e_coarse / e_fine < 2.6), (e_coarse, e_fine)
    extrapolated = 2.0 * twins[fine] - twins[coarse]
    assert np.max(np.abs(extrapolated / reference - 1.0)) < 2e-3, extrapolated / reference - 1.0
    return e_fine
