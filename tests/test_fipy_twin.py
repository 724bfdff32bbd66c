"""The numba column (reduced.fv1d) against its FiPy twin (reduced.fipy_twin).

Both use the same mesh. With the default secant face coefficient the spatial
discretisations coincide, so the difference is the twin's backward-Euler time
error: first order in (growth - 1) for steps growing geometrically by
``growth`` (fv1d's TR-BDF2 error is ~1e-5 here, negligible). The tests
measure that first-order behaviour and check that the extrapolation to
growth -> 1 lands on fv1d. The textbook face interpolation ``D_eff(J_face)``
is a different spatial scheme that converges to the same answer only on much
finer meshes at a wet surface; a slow test shows it converging.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from hierarchy.case import read_case
from reduced import fipy_twin, fv1d, fv1d_kernels as kernels

sys.path.insert(0, os.path.dirname(__file__))
from fipy_twin_checks import GROWTHS, assert_first_order_time_error, column_problem  # noqa: E402


@pytest.fixture(scope="module")
def material():
    return read_case("seed-disc").material


def _empty_time(solution):
    return solution.times[np.nonzero(solution.flags & kernels.FLAG_EMPTIED)[0][0]]


def test_bath_uptake_agrees_with_first_order_time_error(material):
    # first order: halving (growth - 1) halves the difference, and the Richardson
    # extrapolation to growth -> 1 removes it (tests/fipy_twin_checks.py)
    e_fine = assert_first_order_time_error(
        column_problem(material, mode="bath", t_end=10.0, output_times=np.array([1.0, 10.0])))
    assert np.max(np.abs(e_fine)) < 1e-2


def test_puddle_emptying_and_balance_agree(material):
    problem = column_problem(material, mode="puddle", t_end=1.0, arrivals=np.array([0.0, 0.5]),
                             droplet_height=1e-5, output_times=np.array([0.5, 1.0]))
    reference = fv1d.solve_column(problem)
    twins = {g: fipy_twin.solve_column(problem, growth=g) for g in GROWTHS}
    t_ref = _empty_time(reference)
    t_twin = {g: _empty_time(s) for g, s in twins.items()}
    e_coarse, e_fine = t_twin[1.1] / t_ref - 1.0, t_twin[1.05] / t_ref - 1.0
    assert 1.5 < e_coarse / e_fine < 2.6, (e_coarse, e_fine)
    assert abs((2.0 * t_twin[1.05] - t_twin[1.1]) / t_ref - 1.0) < 2e-3
    for solution in (reference, *twins.values()):
        history = solution.history
        dispensed = 2 * problem.droplet_height
        balance = history[-1, kernels.COL_V] + history[-1, kernels.COL_Q] - dispensed
        assert abs(balance) < 1e-9 * dispensed
    # both puddles empty twice, both end at the same content (all absorbed)
    assert np.sum((twins[1.05].flags & kernels.FLAG_EMPTIED) != 0) == 2
    assert np.sum((reference.flags & kernels.FLAG_EMPTIED) != 0) == 2


def test_twin_simulate_returns_a_complete_result():
    case = read_case("seed-disc", ['train.contact="puddle"', "train.count=2", 'train.period="20 s"',
                                   'run.duration="40 s"', 'run.output_times=["20 s"]', "numerics.resolution=0.5"])
    twin = fipy_twin.solve(case, growth=1.1)
    fast = fv1d.solve(case)
    assert twin.model == "fipy1d" and "fipy twin" in twin.model_note
    assert set(twin.profiles) == set(fast.profiles)
    assert twin.temporal_regime == fast.temporal_regime
    assert twin.mass_balance_error < 1e-9
    # growth 1.1: first-order time error of ~1-2% (see the tests above)
    assert abs(twin.center_displacement[-1] / fast.center_displacement[-1] - 1.0) < 3e-2


def test_fv1d_import_does_not_pull_fipy():
    import subprocess

    out = subprocess.run([sys.executable, "-c", "import sys, reduced.fv1d; print('fipy' in sys.modules)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.slow
def test_interpolated_face_coefficient_converges_towards_fv1d(material):
    """Textbook D_eff(J_face): large error on the base mesh, shrinking with refinement."""
    errors = []
    for resolution in (1, 2, 4):
        problem = column_problem(material, mode="bath", t_end=10.0, output_times=np.array([10.0]),
                                 resolution=resolution)
        reference = fv1d.solve_column(problem).at_outputs()[0]
        twin = fipy_twin.solve_column(problem, growth=1.05, face_coefficient="interpolated").at_outputs()[0]
        secant = fipy_twin.solve_column(problem, growth=1.05).at_outputs()[0]
        errors.append(abs(twin - secant) / reference)  # spatial part of the difference
    assert errors[0] > errors[1] > errors[2]
