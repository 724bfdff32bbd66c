"""Level 3 (fullfe) with the model forms of docs/theory.md: the exponential
mobility law (``material.mobility_exponent`` beta) and the flux-limited wetted
surface (``material.surface_permeance`` k_s, a Robin term).

The constrained column here is R = 5 mm, 1 mm thick, side roller, the whole
top wet, continuous contact, calibrated material; its 1-D reference is the
method-of-lines solve of tests/fe_column_reference.py (the level-1 equation
with the hierarchy's D_eff and mobility factor, converged: 200 -> 400 nodes
changes it by < 2e-5 relative at 1-60 s). The fast tests run at resolution
0.5; the 600 s comparisons at the default resolution and the refinement
study are slow-marked.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
from scipy.integrate import quad

import fullfe
from fullfe.boundary import ramp_time
from hierarchy.case import read_case

sys.path.insert(0, os.path.dirname(__file__))
from fe_column_reference import column_reference  # noqa: E402

BETA3 = ('material.mobility_law="exponential"', "material.mobility_exponent=3")
PERMEANCE = ("material.surface_permeance=2e-7 m/s",)


def _column(extra=(), resolution=0.5, duration="60 s", outputs=("1 s", "10 s", "60 s")):
    out = "[" + ",".join(f"'{t}'" for t in outputs) + "]"
    return read_case("seed-cylinder", [
        'material.preset="pdms33-hexane-calibrated"', "sample.side=roller", "sample.radius=5 mm",
        "sample.thickness=1 mm", "train.footprint_radius=5 mm", f"numerics.resolution={resolution}",
        f"run.duration={duration}", f"run.output_times={out}", *extra,
    ])


def _at(result, t):
    i = int(np.argmin(np.abs(result.times - t)))
    assert abs(result.times[i] - t) < 1e-9 * max(1.0, t)
    return i


def test_zero_beta_and_infinite_permeance_reproduce_the_default_run_to_round_off():
    """beta = 0 (exponential law) with k_s = inf is today's model: the same
    steps and the same outputs (the code takes the Hong branch and the
    Dirichlet surface; only round-off could differ, and none does)."""
    a = fullfe.solve(_column(duration="4 s", outputs=("2 s", "4 s")))
    b = fullfe.solve(_column(('material.mobility_law="exponential"', "material.mobility_exponent=0",
                                 'material.surface_permeance="inf"'), duration="4 s", outputs=("2 s", "4 s")))
    assert a.steps == b.steps
    for name in ("center_displacement", "max_displacement", "absorbed_volume"):
        assert np.allclose(getattr(a, name), getattr(b, name), rtol=1e-14, atol=0), name


@pytest.fixture(scope="module")
def permeance_run():
    case = _column(PERMEANCE)
    return case, fullfe.solve(case)


def test_flux_limited_column_balance_and_level1(permeance_run):
    case, res = permeance_run
    # the inflow is the Robin flux integral at the end of each backward-Euler
    # step, so the balance telescopes: measured 6e-10 (Newton stops at a 1e-9 correction)
    assert res.mass_balance_error < 1e-6
    assert res.completed and res.instability is None
    u, absorbed = column_reference(case, [10.0, 60.0], nodes=200, growth=1.02)
    for k, t in enumerate((10.0, 60.0)):
        i = _at(res, t)
        # the 1.5%; measured at resolution 0.5: -0.2% at 10 s, -0.5% at 60 s
        assert res.center_displacement[i] == pytest.approx(u[k], rel=0.015), t
        assert res.absorbed_volume[i] == pytest.approx(absorbed[k], rel=0.015), t
        assert res.max_displacement[i] == pytest.approx(res.center_displacement[i], rel=1e-9)  # flat top


def test_early_uptake_with_small_permeance_is_surface_limited():
    """Small k_s: the surface stays near mu0, the inflow per reference area
    is k_s (mu_ext - mu0)/RT, i.e. lam0^2 k_s (mu_ext - mu0)/RT per dry area,
    and the uptake is its time integral; mu_ext follows the wetting ramp
    (J-linear from J0 to the wet J, fullfe.boundary), so 't' is the integral
    of the ramped (mu_ext - mu0)/(-mu0)."""
    k_s = 1e-10  # m/s; the surface mu rises by ~1e-4 of |mu0| in 10 s (J - 1 grows by ~0.1%)
    case = _column((f"material.surface_permeance={k_s} m/s",), duration="10 s", outputs=("1 s", "10 s"))
    res = fullfe.solve(case)
    m = case.material
    m0 = m.reference_chemical_potential / m.RT
    ramp = ramp_time(case)
    from hierarchy.equilibrium import equilibrium_swelling

    J_wet = equilibrium_swelling(m, "lateral")

    def drive(s):
        J = m.reference_swelling + (J_wet - m.reference_swelling) * min(s / ramp, 1.0)
        return m.lateral_chemical_potential(J) / m.RT - m0

    dry_area = math.pi * case.sample.radius ** 2 / m.reference_stretch ** 2
    for t in (1.0, 10.0):
        integral = quad(drive, 0.0, min(t, ramp), limit=200)[0] + max(t - ramp, 0.0) * (-m0)
        expected = m.reference_stretch ** 2 * k_s * integral * dry_area
        # the 1%; measured +0.07% at 1 s and -0.09% at 10 s (17 steps; with the
        # 0.146 s ramp +0.48% at 1 s: backward Euler applies the end-of-step drive over
        # the ramp's few steps, and the step control's floor, 1% of a droplet, ignores
        # this tiny uptake)
        assert res.absorbed_volume[_at(res, t)] == pytest.approx(expected, rel=0.01), t
    assert res.mass_balance_error < 1e-6  # measured 2e-11


def test_flux_limited_puddle_empties_and_balances():
    """Puddle on part of the top (a = 2 mm of R = 5 mm): the Robin inflow
    drains the puddle; the emptying instant is located, the footprint is
    insulated afterwards and the droplet's volume is all in the sample."""
    case = read_case("seed-cylinder", [
        'material.preset="pdms33-hexane-calibrated"', "sample.radius=5 mm", "sample.thickness=1 mm",
        "train.footprint_radius=2 mm", 'train.contact="puddle"', "train.count=1", "train.droplet_volume=0.05 uL",
        "material.surface_permeance=1e-6 m/s", "numerics.resolution=0.35", "run.duration=20 s",
        "run.output_times=['20 s']",
    ])
    res = fullfe.solve(case)
    emptied = res.diagnostics["puddle_emptied_at_s"]
    assert len(emptied) == 1 and 0 < emptied[0] < 20.0
    # regula falsi to 1e-9 V_d on the puddle; Newton to 1e-9
    assert res.mass_balance_error < 1e-6
    assert res.absorbed_volume[-1] == pytest.approx(case.train.droplet_volume, rel=1e-6)
    assert not res.wet[-1]


@pytest.mark.slow
@pytest.mark.parametrize("extra", [BETA3, PERMEANCE], ids=["beta3", "ks2e-7"])
def test_column_against_fv1d_and_the_converged_1d_reference_to_600_s(extra):
    """The issue's column check: fe within 1.5% of level 1 (reduced.fv1d with
    the same wetting ramp written into the case) from 1 s to 600 s, and of
    the converged method-of-lines reference of the same equation (400 nodes),
    at the default resolution. Measured 2026-12-18 (docs/parts/fe.md): fe vs
    the reference -0.61 to -0.66% (beta = 3) and -0.41 to -0.80% (k_s), the
    time error of backward Euler at time_tolerance 1e-3."""
    from reduced import fv1d

    from hierarchy.results import RunOptions

    times = [1.0, 10.0, 60.0, 600.0]
    outputs = ("1 s", "10 s", "60 s", "600 s")
    ramp = ramp_time(_column(extra))
    case = _column((*extra, f"numerics.wet_ramp_time={ramp!r} s"), resolution=1.0, duration="600 s",
                   outputs=outputs)
    res = fullfe.solve(case)
    level1 = fv1d.solve(case, RunOptions())
    u, absorbed = column_reference(case, times)
    assert res.mass_balance_error < 1e-6
    for k, t in enumerate(times):
        i, j = _at(res, t), _at(level1, t)
        assert res.center_displacement[i] == pytest.approx(level1.center_displacement[j], rel=0.015), t
        assert res.absorbed_volume[i] == pytest.approx(level1.absorbed_volume[j], rel=0.015), t
        assert res.center_displacement[i] == pytest.approx(u[k], rel=0.015), t
        assert res.absorbed_volume[i] == pytest.approx(absorbed[k], rel=0.015), t
