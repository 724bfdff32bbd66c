"""The FiPy twin with the model forms of issue 15 (exponential mobility,
surface permeance) against fv1d (docs/theory.md)."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from hierarchy.case import read_case
from reduced import fipy_twin

sys.path.insert(0, os.path.dirname(__file__))
from fipy_twin_checks import assert_first_order_time_error, column_problem  # noqa: E402

OPTIONS = {
    "beta=3": {"mobility_law": "exponential", "mobility_exponent": 3.0},
    "k_s=2e-7": {"surface_permeance": 2e-7},
}


@pytest.mark.slow  # three FiPy runs to 10 s: ~1 min each on the shared 2-core machine
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_twin_agrees_with_fv1d_to_its_first_order_time_error(option):
    """Bath uptake at 1 s and 10 s. The twin is backward Euler (first order in
    time) on fv1d's mesh with fv1d's face factor and Robin face: its difference
    from fv1d halves with (growth - 1), and the Richardson extrapolation to
    growth -> 1 agrees with fv1d within 2e-3 (as for the Hong law in
    test_fipy_twin.py; what is left is fv1d's own time error at tolerance
    2e-4 and the O(dt^2) rest of the extrapolation)."""
    material = read_case("seed-disc").material.with_changes(**OPTIONS[option])
    assert_first_order_time_error(column_problem(material, mode="bath", t_end=10.0, output_times=np.array([1.0, 10.0])))


@pytest.mark.slow  # two FiPy runs (~90 s each on the shared machine)
def test_twin_beta_zero_is_todays_twin():
    """exp(0) = 1 and a drained face: the twin's arithmetic is unchanged."""
    material = read_case("seed-disc").material
    same = material.with_changes(mobility_law="exponential", mobility_exponent=0.0)
    a = fipy_twin.solve_column(column_problem(material, mode="bath", t_end=2.0, output_times=np.array([2.0])))
    b = fipy_twin.solve_column(column_problem(same, mode="bath", t_end=2.0, output_times=np.array([2.0])))
    assert np.array_equal(a.history[:, :7], b.history[:, :7])
