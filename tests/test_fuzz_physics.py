"""Property-based runs over the physics, not the parsers: material, geometry,
contact and model-form values inside the documented limits (docs/interface.md,
"Limits and warnings"), through every level. Each run ends in a result, in bad
input (``InputError``, exit 2: e.g. a spinodal material, a Robin face at level 2's
free side in a bath) or in a solver failure (``SolverError``, exit 3), never in
another exception (a traceback, exit 1).

The default suite runs a small, coarse, short subset on levels 1-2 (the
constrained-column crash of level 2 among its explicit examples); the slow suite
many more, and the FE and the FiPy twin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from dropswell.run.runner import MODELS, build_summary
from hierarchy.case import read_case
from hierarchy.errors import InputError, SolverError

SETTINGS = settings(deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def physics(draw, resolution=(0.25, 0.5), max_count=3, max_period=60.0):
    """``--set`` overrides of a case inside the documented limits (usual ranges), short and coarse."""
    radius = draw(log_uniform(1e-3, 2e-2))
    period = draw(log_uniform(2.0, max_period))
    count = draw(st.integers(1, max_count))
    law = draw(st.sampled_from(["hong", "exponential"]))
    overrides = [
        f"material.preset={draw(st.sampled_from(['pdms33-hexane', 'pdms33-hexane-calibrated']))}",
        f"sample.radius={radius!r}",
        f"sample.thickness={draw(log_uniform(2e-4, 5e-3))!r}",
        f"sample.bottom={draw(st.sampled_from(['roller', 'bonded']))}",
        f"sample.side={draw(st.sampled_from(['free', 'roller']))}",
        f"train.droplet_volume={draw(log_uniform(1e-9, 3e-8))!r}",
        f"train.period={period!r}",
        f"train.count={count}",
        f"train.footprint_radius={radius * draw(st.sampled_from([1.0, 0.9, 0.5, 0.3]))!r}",
        f"train.contact={draw(st.sampled_from(['puddle', 'continuous', 'bath']))}",
        f"run.duration={min(count * period * draw(st.floats(1.0, 2.0)), 180.0)!r}",
        "run.output_times=[]",
        f"numerics.resolution={draw(st.floats(*resolution))!r}",
        f"material.mobility_law={law}",
        f"material.mobility_exponent={draw(st.floats(0.0, 8.0)) if law == 'exponential' else 0.0!r}",
    ]
    if draw(st.booleans()):
        overrides.append(f"material.shear_modulus={draw(log_uniform(1e3, 1e7))!r}")
    if draw(st.booleans()):
        overrides.append(f"material.chi={draw(st.floats(-0.5, 1.2))!r}")
    if draw(st.booleans()):
        overrides.append(f"material.diffusivity={draw(log_uniform(1e-11, 1e-7))!r}")
    if draw(st.booleans()):
        overrides.append(f"material.surface_permeance={draw(log_uniform(1e-7, 1e-3))!r}")
    return overrides


def check_run(model: str, overrides) -> str:
    """Run ``seed-disc`` with ``overrides``; which of the three ends it had."""
    try:
        case = read_case("seed-disc", overrides)
    except InputError:  # a combination the case refuses (e.g. duration rule and limits): bad input, exit 2
        return "input"
    try:
        result = MODELS[model](case)
    except InputError as error:
        assert str(error) and "\n" not in str(error)
        return "input"
    except SolverError as error:  # the last good state is kept for the files
        assert error.state is None or hasattr(error.state, "times")
        return "solver"
    summary = build_summary(result)  # what `dropswell run` writes: it must build too
    assert summary["end_time_s"] == pytest.approx(case.run.duration, rel=1e-9)
    assert np.all(np.isfinite(result.absorbed_volume)) and np.all(np.isfinite(result.max_displacement))
    return "result"


# the level-2 crash of the constrained column (tests/test_fv2d.py), as the fuzzer's first examples
CRASH = ["material.preset=pdms33-hexane-calibrated", "sample.radius=5 mm", "sample.thickness=1 mm",
         "sample.side=roller", "train.footprint_radius=5 mm", "train.contact=continuous", "train.period=17.6 s",
         "train.count=34", "run.duration=10 min", "run.output_times=[]", "numerics.resolution=0.5",
         "material.mobility_law=exponential"]


@settings(SETTINGS, max_examples=6)
@given(model=st.sampled_from(["fv1d", "fv2d"]), overrides=physics())
@example(model="fv2d", overrides=CRASH + ["material.mobility_exponent=4"])
def test_levels_1_and_2_end_in_a_result_bad_input_or_a_solver_failure(model, overrides):
    assert check_run(model, overrides) in ("result", "input", "solver")


@pytest.mark.slow
@settings(SETTINGS, max_examples=150)
@given(model=st.sampled_from(["fv1d", "fv2d"]), overrides=physics(resolution=(0.25, 1.0), max_count=8,
                                                                  max_period=120.0))
def test_levels_1_and_2_physics_slow(model, overrides):
    assert check_run(model, overrides) in ("result", "input", "solver")


@pytest.mark.slow
@settings(SETTINGS, max_examples=20)
@given(overrides=physics(resolution=(0.15, 0.3), max_count=2, max_period=20.0))
def test_the_fe_physics_slow(overrides):
    assert check_run("fe", overrides) in ("result", "input", "solver")


@pytest.mark.slow
@settings(SETTINGS, max_examples=15)
@given(overrides=physics(resolution=(0.25, 0.5), max_count=2, max_period=20.0))
def test_the_fipy_twin_physics_slow(overrides):
    assert check_run("fipy1d", overrides) in ("result", "input", "solver")
