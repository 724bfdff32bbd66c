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
from hierarchy.case import read_case

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name, shape", [("seed-cylinder", "mushroom"), ("seed-disc", "mesa")])
def test_seed_case_shape_and_balance(name, shape):
    case = read_case(name, ["numerics.resolution=0.5"])
    res = fullfe.solve(case)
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
    a = fullfe.solve(read_case("seed-cylinder", base))
    ramp = a.diagnostics["wet_ramp_time_s"]
    b = fullfe.solve(read_case("seed-cylinder", [*base, f"numerics.wet_ramp_time={ramp / 2} s"]))
    # a linear ramp delays the uptake by ~ramp/2: expected change ramp/(8 t) = 0.12% at 60 s
    # for the 0.59 s ramp used until 2026-12-18, measured +0.28% (the smallest mesh size
    # scales with sqrt(D t_ramp), so halving the ramp also refines the mesh at the top);
    # the default is now 1/20 of that
    assert b.absorbed_volume[-1] == pytest.approx(a.absorbed_volume[-1], rel=5e-3)


@pytest.mark.parametrize("name", ["seed-disc", "seed-cylinder"])
def test_wetting_ramp_does_not_bias_the_first_droplet_absorption_time(name):
    """The first-droplet absorption time is a fitted observation: halving the
    default ramp must change it by < 0.5% (the issue's criterion). Measured
    2026-12-18, calibrated, resolution 0.5: -0.013% (seed-cylinder) with the
    0.029 s default (-0.14% for seed-disc with beta = 3); -0.46% (seed-disc) /
    -0.53% with the 0.59 s ramp used before (docs/parts/fe.md)."""
    from fullfe.boundary import ramp_time

    base = ['material.preset="pdms33-hexane-calibrated"', "numerics.resolution=0.5", 'train.contact="puddle"',
            "train.count=1", "run.duration=40 s", "run.output_times=[]"]
    ramp = ramp_time(read_case(name, base))
    times = [fullfe.solve(read_case(name, [*base, f"numerics.wet_ramp_time={r!r} s"]))
             .diagnostics["puddle_emptied_at_s"][0] for r in (ramp, ramp / 2)]
    assert times[1] == pytest.approx(times[0], rel=5e-3)


def test_puddle_mode_balance_and_emptying():
    # measured: first droplet gone at 8.52 s, balance 3.4e-11, regime matched
    case = read_case("seed-disc", ["numerics.resolution=0.5", 'train.contact="puddle"', "train.count=3",
                                   "run.duration=45 s", "run.output_times=['15 s','45 s']"])
    res = fullfe.solve(case)
    emptied = res.diagnostics["puddle_emptied_at_s"]
    assert emptied and 0.0 < emptied[0] < case.train.period
    assert res.mass_balance_error < 1e-6
    at_second = abs(res.times - case.train.period).argmin()
    # the puddle was empty just before the second arrival: it holds exactly one droplet
    assert res.puddle_volume[at_second] == pytest.approx(case.train.droplet_volume, rel=1e-6)
    assert res.temporal_regime == "matched"


def _published_column(res):
    from fullfe.boundary import ramp_time

    overrides = ["sample.side=roller", f"numerics.resolution={res}", "run.duration=600 s",
                 "run.output_times=['1 s','10 s','60 s','600 s']"]
    ramp = ramp_time(read_case("seed-cylinder", overrides))
    return read_case("seed-cylinder", [*overrides, f"numerics.wet_ramp_time={ramp!r} s"])


def test_published_column_follows_level1_until_its_skin_instability_grows():
    """The issue's column for the published material (lateral J_s = 3.84, above
    the constrained-layer wrinkling threshold ~3.4). The drained tangent of the
    homogeneous state is indefinite at the wet top (reported as `instability`),
    so round-off grows into an r-dependent mode. Measured 2026-12-14, default
    resolution: +0.9% at 1 s and -0.2% at 10 s against level 1 (the
    symmetric branch); at 60 s +4.3% in displacement and +6.2% in uptake, at
    600 s +9.4% and +25% (the departed state: it no longer is the 1-D problem).
    For the calibrated material (J_s = 2.39) the column stays within 1% (the
    default suite). ~4 min."""
    from hierarchy.results import RunOptions
    from reduced import fv1d

    case = _published_column(1)
    fe = fullfe.solve(case)
    ref = fv1d.solve(case, RunOptions())
    for t in (1.0, 10.0):
        i, j = abs(fe.times - t).argmin(), abs(ref.times - t).argmin()
        assert fe.max_displacement[i] == pytest.approx(ref.center_displacement[j], rel=0.01), t
        assert fe.center_displacement[i] == pytest.approx(ref.center_displacement[j], rel=0.01), t
    assert fe.mass_balance_error < 1e-6
    assert fe.instability is not None and fe.instability["negative_eigenvalues"] > 0
    assert fe.instability["time_s"] <= 10.0


def test_published_disc_runs_without_viscosity_and_viscosity_changes_little(monkeypatch):
    """With the triangle mesh the published seed-disc stalled at ~1 s without
    the viscous regularisation (element-scale skin buckling); on Q2/Q1 it runs.
    Measured 2026-12-14 at resolution 0.5, 60 s: absorbed volume and max
    displacement within 0.01% of the regularised run."""
    import fullfe.problem

    case = read_case("seed-disc", ["numerics.resolution=0.5", "run.duration=60 s", "run.output_times=['60 s']"])
    regularised = fullfe.solve(case)
    monkeypatch.setattr(fullfe.problem, "VISCOUS_FRACTION", 0.0)
    plain = fullfe.solve(case)
    assert plain.completed and plain.diagnostics["viscous_time_s"] == 0.0
    assert plain.absorbed_volume[-1] == pytest.approx(regularised.absorbed_volume[-1], rel=2e-3)
    assert plain.max_displacement[-1] == pytest.approx(regularised.max_displacement[-1], rel=2e-3)
