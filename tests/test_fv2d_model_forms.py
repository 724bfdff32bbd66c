"""Model forms of issue 15 at level 2 (fv2d): exponential mobility and surface
permeance. The laterally constrained column (roller side, whole top wet) is
where level 2's closure is exact (a_r = a_theta = l0), so there it must
reproduce level 1 step for step with either option (docs/theory.md)."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

from hierarchy.case import read_case
from reduced import fv2d, fv2d_kernels as kernels

sys.path.insert(0, os.path.dirname(__file__))
from fv2d_checks import level1_and_level2  # noqa: E402

COLUMN = ['material.preset="pdms33-hexane-calibrated"', 'sample.side="roller"', "sample.radius=5 mm",
          "sample.thickness=1 mm", "train.footprint_radius=5 mm", 'train.contact="puddle"', "train.period=20 s",
          "train.count=5", "run.duration=200 s", 'run.output_times=["50 s", "150 s"]']
OPTIONS = {
    "beta=3": ['material.mobility_law="exponential"', "material.mobility_exponent=3"],
    "k_s=2e-7": ["material.surface_permeance=2e-7 m/s"],
}


@pytest.mark.slow  # two 200 s puddle runs per option (level 1 and level 2)
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_constrained_column_with_model_forms_reproduces_level1_step_for_step(option):
    """Same integrator, same axial mesh, closure a = l0 exactly, the same face
    factor and Robin face: the same number of steps and the same field to the
    Newton tolerance (1e-10 per iterate; measured <= 1e-12)."""
    case = read_case("seed-disc", COLUMN + OPTIONS[option])
    s1, s2 = level1_and_level2(case)
    assert s2.counters[kernels.CNT_STEPS] == s1.counters[0]
    J2 = s2.J[s2.grid.kmap]
    assert np.abs(J2 - s1.J[None, :]).max() < 1e-9
    area = math.pi * case.sample.radius ** 2
    assert s2.history[-1, kernels.COL_V] == pytest.approx(s1.history[-1, 1] * area, rel=1e-9)


@pytest.mark.slow  # two level-2 runs
def test_default_law_is_unchanged_by_the_new_paths():
    """beta = 0 and k_s = inf take exactly today's arithmetic (face factor 1.0,
    drained face): the exponential law with beta = 0 gives the identical
    history, bit for bit."""
    case = read_case("seed-disc", COLUMN)
    same = read_case("seed-disc", COLUMN + ['material.mobility_law="exponential"', "material.mobility_exponent=0"])
    p, q = fv2d.problem_from_case(case), fv2d.problem_from_case(same)
    for problem in (p, q):
        problem.base_inner = 3
    a, b = fv2d.run_problem(p), fv2d.run_problem(q)
    assert np.array_equal(a.history, b.history)


def test_free_side_bath_with_permeance_is_an_input_error():
    from hierarchy.errors import InputError

    case = read_case("seed-disc", ['train.contact="bath"', 'sample.side="free"', "material.surface_permeance=1e-7",
                                   "run.duration=1 s", "run.output_times=[]"])
    with pytest.raises(InputError):
        fv2d.run_problem(fv2d.problem_from_case(case))


@pytest.mark.slow  # four level-2 puddle runs
@pytest.mark.parametrize("preset", ["seed-disc", "seed-cylinder"])
def test_level2_step_wetting_first_droplet_time_is_unbiased(preset):
    """Level 2 wets by a step (its default, no ramp). A ramp of the physical
    spreading time (level 0's t_s, 9 ms for 10 uL of hexane) moves the first
    puddle's emptying by about t_s / 2, far below 0.5% of the first-droplet
    time (7.8 s seed-cylinder, 14.6 s seed-disc). (The FE's default ramp
    2e-3 R_d^2 / D = 0.59 s, applied here and halved, moves it by 0.54% for
    seed-cylinder: over the 0.5% asked; see docs/theory.md.)"""
    from hierarchy.classify import spreading_time

    base = ['train.contact="puddle"', "train.count=1", 'run.duration="60 s"', "run.output_times=[]"]
    t_s = spreading_time(read_case(preset, base))
    times = []
    for ramp in ([], [f"numerics.wet_ramp_time={t_s}"]):
        result = fv2d.solve(read_case(preset, base + ramp))
        wet = np.asarray(result.wet, dtype=bool)
        drop = np.nonzero(wet[:-1] & ~wet[1:])[0]
        assert drop.size == 1
        times.append(float(result.times[drop[0] + 1]))
    assert abs(times[1] / times[0] - 1.0) < 5e-3, times
