"""Cross-model consistency: level 2 (fv2d) against level 3 (fe).

Everything here runs the FE model, so it is all ``@pytest.mark.slow`` (run with
``python -m pytest tests/cross_model -m slow``); the full table over the case
presets, both materials and both contact modes is written by
``python benchmarks/cross_model.py`` (docs/parts/cross-model-table.md).

Tolerances: where both models solve the same equations (the constrained
column, the final uniform state) the differences are discretisation errors and
the tolerances are those of the models' own convergence tests; for the case
presets the issue-5 targets are asserted (absorbed volume 5%, max displacement
15%, the same shape class) — a failure there is a measured limit of the
closure, reported in the table, not a tolerance to widen.
"""

from __future__ import annotations

import numpy as np
import pytest

from hierarchy.case import read_case
from hierarchy.classify import quantized_swelling

fullfe = pytest.importorskip("fullfe")
from reduced import fv2d  # noqa: E402

pytestmark = pytest.mark.slow


def _at(result, times, values):
    return np.interp(times, result.times, values)


def test_constrained_column_fe_equals_fv2d():
    """Roller side, whole top wet (the exact level-1 geometry): the 1-D
    constrained solution solves the full equations, so fe and fv2d should agree
    to discretisation error (asserted 2%). Calibrated material: with the
    published one (J_s = 3.84 above the wrinkling threshold ~3.4) the
    homogeneous skin is unstable and the FE departs from it after ~10 s
    (tests/test_fe_slow.py); until 2026-12-14 the P2/P1 triangles folded the
    column over its rim (+26% uptake at 120 s)."""
    from fullfe.boundary import ramp_time

    overrides = ['material.preset="pdms33-hexane-calibrated"',
                 'sample.side="roller"', "sample.radius=2 mm", "train.footprint_radius=2 mm", 'train.contact="continuous"',
                 "train.count=4", "run.duration=120 s", 'run.output_times=["30 s", "60 s", "120 s"]']
    ramp = ramp_time(read_case("seed-disc", overrides))
    case = read_case("seed-disc", [*overrides, f"numerics.wet_ramp_time={ramp!r} s"])
    fe = fullfe.solve(case)
    f2 = fv2d.solve(case)
    times = np.array(case.run.output_times)
    for name in ("absorbed_volume", "max_displacement"):
        a = _at(f2, times, getattr(f2, name))
        b = _at(fe, times, getattr(fe, name))
        assert np.max(np.abs(a - b) / np.abs(b)) < 0.02, (name, a, b)


def test_final_uniform_state_is_quantized_in_both():
    """Small droplets, long period: both models relax to J_n, uniform to 1%."""
    case = read_case("seed-disc", overrides=[
        "sample.radius=2 mm", "sample.thickness=0.5 mm", "train.footprint_radius=1 mm",
        "train.droplet_volume=0.05 uL", 'train.contact="puddle"', "train.period=1500 s", "train.count=3",
        "run.duration=12000 s", 'run.output_times=["1000 s"]'])
    J0 = case.material.reference_swelling
    Jn = float(quantized_swelling(case, 3))
    for result in (fullfe.solve(case), fv2d.solve(case)):
        assert result.mass_balance_error < 1e-9, (result.model, result.mass_balance_error)
        assert result.final_mean_J == pytest.approx(Jn, rel=1e-6), result.model
        assert result.final_max_J - result.final_min_J < 0.01 * (Jn - J0), result.model


# Issue-5 targets: absorbed volume 5%, max displacement 15%, the same shape; met by every preset with
# both materials (docs/parts/cross-model-table.md, fe resolution 0.5: absorbed <= 2.1%, max u <= 5.2%).


@pytest.mark.parametrize("material", ["pdms33-hexane-calibrated", "pdms33-hexane"])
@pytest.mark.parametrize("name", ["seed-cylinder", "seed-disc", "case-ii", "case-iii", "case-iv", "case-v", "case-vi"])
def test_case_preset_targets(name, material):
    """fv2d against fe (resolution 0.5, as the generated table), continuous contact."""
    case = read_case(name, [f'material.preset="{material}"'])
    fe = fullfe.solve(read_case(name, [f'material.preset="{material}"', "numerics.resolution=0.5"]))
    f2 = fv2d.solve(case)
    times = np.array(sorted(set(case.run.output_times) | {case.run.duration}))
    absorbed = np.abs(_at(f2, times, f2.absorbed_volume) / _at(fe, times, fe.absorbed_volume) - 1)
    umax = np.abs(_at(f2, times, f2.max_displacement) / _at(fe, times, fe.max_displacement) - 1)
    assert absorbed.max() < 0.05, absorbed
    assert umax.max() < 0.15, umax
    assert f2.shape == fe.shape
