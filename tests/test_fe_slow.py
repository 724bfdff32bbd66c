"""Level 3 (fullfe): the long checks (``pytest -m slow tests/test_fe_slow.py``).

Seed cases with the published material and continuous contact (the paper's
FE setting): seed-cylinder forms a mushroom, seed-disc a mesa; the solvent
balance closes; the run is stable by the drained-tangent check at the output
times. Resolution 0.5 (measured 22 s and 82 s on 2 shared cores); the default
resolution is run by benchmarks/bench_fe.py.
"""

from __future__ import annotations

import pytest

import fullfe
from hierarchy.case import load_case

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name, shape", [("seed-cylinder", "mushroom"), ("seed-disc", "mesa")])
def test_seed_case_shape_and_balance(name, shape):
    case = load_case(name, ["numerics.resolution=0.5"])
    res = fullfe.simulate(case)
    assert res.completed
    assert res.shape == shape
    assert res.mass_balance_error < 1e-6
    assert sorted(res.profiles) == sorted(case.run.output_times)
    # swelling grows monotonically at the output times while the top is wet
    maxima = [res.max_displacement[abs(res.times - t).argmin()] for t in case.run.output_times]
    assert all(b > a for a, b in zip(maxima, maxima[1:]))
    assert res.final_min_J > 1.0 and res.final_max_J < 9.71  # below the free-swelling J_eq


def test_wetting_ramp_halved_changes_late_uptake_little():
    base = ['material.preset="pdms33-hexane-calibrated"', "sample.side=roller", "numerics.resolution=0.5",
            "run.duration=60 s", "run.output_times=['60 s']"]
    a = fullfe.simulate(load_case("seed-cylinder", base))
    ramp = a.diagnostics["wet_ramp_time_s"]
    b = fullfe.simulate(load_case("seed-cylinder", [*base, f"numerics.wet_ramp_time={ramp / 2} s"]))
    # a linear ramp delays the uptake by ~ramp/2: expected change ramp/(8 t) = 0.12% at 60 s;
    # measured +0.28% (the smallest mesh size scales with sqrt(D t_ramp), so halving
    # the ramp also refines the mesh at the top)
    assert b.absorbed_volume[-1] == pytest.approx(a.absorbed_volume[-1], rel=5e-3)


def test_puddle_mode_balance_and_emptying():
    # measured: first droplet gone at 8.52 s, balance 3.4e-11, regime matched
    case = load_case("seed-disc", ["numerics.resolution=0.5", 'train.contact="puddle"', "train.count=3",
                                   "run.duration=45 s", "run.output_times=['15 s','45 s']"])
    res = fullfe.simulate(case)
    emptied = res.diagnostics["puddle_emptied_at_s"]
    assert emptied and 0.0 < emptied[0] < case.train.period
    assert res.mass_balance_error < 1e-6
    at_second = abs(res.times - case.train.period).argmin()
    # the puddle was empty just before the second arrival: it holds exactly one droplet
    assert res.puddle_volume[at_second] == pytest.approx(case.train.droplet_volume, rel=1e-6)
    assert res.temporal_regime == "matched"
