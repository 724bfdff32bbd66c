"""The FiPy twin with the model forms of issue 15 (exponential mobility,
surface permeance) against fv1d (docs/theory.md)."""

from __future__ import annotations

import numpy as np
import pytest

from hierarchy.case import load_case
from hierarchy.equilibrium import equilibrium_swelling
from reduced import fipy_twin, fv1d

OPTIONS = {
    "beta=3": {"mobility_law": "exponential", "mobility_exponent": 3.0},
    "k_s=2e-7": {"surface_permeance": 2e-7},
}


def _problem(material, **kw):
    return fv1d.ColumnProblem(constants=material.constants(), J0=material.reference_swelling,
                              J_wet=equilibrium_swelling(material, "lateral"), thickness=1e-3,
                              mobility_beta=material.mobility_beta, surface_permeance=material.surface_permeance,
                              **kw)


@pytest.mark.slow  # three FiPy runs to 10 s: ~1 min each on the shared 2-core machine
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_twin_agrees_with_fv1d_to_its_first_order_time_error(option):
    """Bath uptake at 1 s and 10 s. The twin is backward Euler (first order in
    time) on fv1d's mesh with fv1d's face factor and Robin face: its difference
    from fv1d halves with (growth - 1), and the Richardson extrapolation to
    growth -> 1 agrees with fv1d within 2e-3 (as for the Hong law in
    test_fipy_twin.py; what is left is fv1d's own time error at tolerance
    2e-4 and the O(dt^2) rest of the extrapolation)."""
    material = load_case("seed-disc").material.with_changes(**OPTIONS[option])
    problem = _problem(material, mode="bath", t_end=10.0, output_times=np.array([1.0, 10.0]))
    reference = fv1d.solve_column(problem).at_outputs()
    twins = {g: fipy_twin.solve_column(problem, growth=g).at_outputs() for g in (1.1, 1.05)}
    e_coarse, e_fine = twins[1.1] / reference - 1.0, twins[1.05] / reference - 1.0
    assert np.all(1.5 < e_coarse / e_fine) and np.all(e_coarse / e_fine < 2.6), (e_coarse, e_fine)
    extrapolated = 2.0 * twins[1.05] - twins[1.1]
    assert np.max(np.abs(extrapolated / reference - 1.0)) < 2e-3, extrapolated / reference - 1.0


@pytest.mark.slow  # two FiPy runs (~90 s each on the shared machine)
def test_twin_beta_zero_is_todays_twin():
    """exp(0) = 1 and a drained face: the twin's arithmetic is unchanged."""
    material = load_case("seed-disc").material
    same = material.with_changes(mobility_law="exponential", mobility_exponent=0.0)
    a = fipy_twin.solve_column(_problem(material, mode="bath", t_end=2.0, output_times=np.array([2.0])))
    b = fipy_twin.solve_column(_problem(same, mode="bath", t_end=2.0, output_times=np.array([2.0])))
    assert np.array_equal(a.history[:, :7], b.history[:, :7])
