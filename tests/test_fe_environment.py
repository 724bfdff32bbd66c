"""Level 3 (fullfe) in an ambient vapour (docs/theory.md, "Ambient vapour and
evaporation"): the dry free facets exchange ``k_v (a - exp(mu/RT))`` per
current area (a Robin term, nonlinear in the surface mu), a puddle
evaporates ``k_v (1 - a)`` per current wet area, and the run may start at
``t = -exposure_before_train``.

* the Jacobian of the vapour term against finite differences;
* ``k_v = 0``: no term, today's arithmetic to the bit;
* a dry laterally constrained layer reaches the constrained equilibrium at
  ``mu = RT ln a``, uniform;
* the early uptake of a dry layer is linear in time with slope
  ``k_v (a - a0)`` per current area (``a0 = exp(mu0/RT)``, the as-made state);
* the solvent balance closes with evaporation and vapour uptake (puddle and
  continuous contact);
* a vapour drier than the as-made state dries the surface towards J = 1 without a failure.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

import fullfe
from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling

sys.path.insert(0, os.path.dirname(__file__))
from test_fe_forms import central_differences  # noqa: E402

CALIBRATED = 'material.preset="pdms33-hexane-calibrated"'


def _vapour(activity, k_v):
    return [f"environment.vapour_activity={activity}", f"environment.vapour_transfer_coefficient={k_v} m/s"]


def _layer(extra=(), duration="1 s", outputs=()):
    """A small laterally constrained layer (side roller), 0.3 mm thick, 1 mm radius."""
    out = "[" + ",".join(f"'{t}'" for t in outputs) + "]"
    return read_case("seed-cylinder", [
        CALIBRATED, "sample.side=roller", "sample.radius=1 mm", "sample.thickness=0.3 mm",
        "train.footprint_radius=1 mm", 'train.contact="puddle"', "train.count=1", "train.droplet_volume=1e-6 uL",
        "numerics.resolution=0.3", f"run.duration={duration}", f"run.output_times={out}", *extra,
    ])


def test_vapour_jacobian_matches_finite_differences():
    """The vapour term's mu-mu block (``Bi exp(m) (da/dA) N_i N_j``) and mu-u
    block (through the area element) against central differences."""
    from fullfe.boundary import dry_free_facets
    from fullfe.forms import Discretisation, VapourSurface
    from fullfe.mesh import build_mesh

    case = read_case("seed-cylinder", ["numerics.resolution=0.15"])
    disc = Discretisation(build_mesh(case, 0.5), case.material)
    term = VapourSurface(disc, dry_free_facets(disc, case), 0.7)
    x = np.zeros(disc.n)
    r, z = disc.u_location
    x[: disc.n_u] = np.where(disc.u_component == 0, r * (0.1 + 0.03 * np.cos(2 * z)), 0.15 * z + 0.02 * np.sin(3 * r))
    rm, zm = disc.m_location
    x[disc.n_u:] = -1.5 + 0.8 * np.cos(rm + 2 * zm)
    K = term.jacobian(x, 0.4).toarray()
    fd = central_differences(lambda v: term.residual(v, 0.4), x)
    nu = disc.n_u
    for name, cols in (("m-u", slice(0, nu)), ("m-m", slice(nu, None))):
        exact, approx = K[nu:, cols], fd[nu:, cols]
        assert np.max(np.abs(exact)) > 0, name
        # central differences: truncation ~eps^2, round-off ~1e-16 |R| / eps
        assert np.max(np.abs(exact - approx)) <= 1e-6 * np.max(np.abs(exact)), name
    assert np.max(np.abs(K[:nu])) == 0.0  # no force rows


def test_zero_transfer_coefficient_is_the_run_without_vapour_to_the_bit():
    """k_v = 0 with a vapour activity set: no term exists, the same arithmetic."""
    overrides = [CALIBRATED, "numerics.resolution=0.3", 'train.contact="puddle"', "run.duration=1 s",
                 "run.output_times=['1 s']"]
    a = fullfe.solve(read_case("seed-cylinder", overrides))
    b = fullfe.solve(read_case("seed-cylinder", [*overrides, *_vapour(0.7, 0.0)]))
    assert a.steps == b.steps
    for name in ("times", "center_displacement", "max_displacement", "absorbed_volume", "puddle_volume"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.all(b.evaporated_volume == 0.0) and np.all(b.vapour_uptake == 0.0)


def test_dry_constrained_layer_reaches_the_vapour_equilibrium():
    """The laterally constrained layer in a vapour of activity a = 0.5 tends to
    the constrained equilibrium at mu = RT ln a, uniform (the negligible
    droplet, 1e-6 uL on 3 mm^2, evaporates and is absorbed within a second)."""
    activity = 0.5
    case = _layer(_vapour(activity, 1e-5), duration="20000 s")
    res = fullfe.solve(case)
    m = case.material
    J_eq = equilibrium_swelling(m, "lateral", m.RT * math.log(activity))
    assert res.completed
    # measured: mean J within 1e-5 of J_eq, max - min below 1e-5 (20000 s ~ 70 diffusion times of the layer)
    assert res.final_mean_J == pytest.approx(J_eq, rel=1e-3)
    assert (res.final_max_J - res.final_min_J) / J_eq < 1e-3
    # all the uptake came through the top from the vapour
    assert res.vapour_uptake[-1] == pytest.approx(res.absorbed_volume[-1], rel=1e-3)
    assert res.mass_balance_error < 1e-6


def test_early_uptake_is_linear_with_slope_k_v_times_the_activity_difference():
    """Gas-side limited uptake (small k_v: the surface stays near J0): the
    vapour uptake during the exposure is k_v (a - a0) per current area, the
    top pi R^2 of the as-made (reference) state."""
    k_v, activity = 1e-9, 0.6
    case = _layer([*_vapour(activity, k_v), "environment.exposure_before_train=20 s"])
    res = fullfe.solve(case)
    m = case.material
    a0 = math.exp(m.reference_chemical_potential / m.RT)
    slope = k_v * (activity - a0) * math.pi * case.sample.radius ** 2
    assert res.times[0] == pytest.approx(-20.0)
    rows = np.nonzero((res.times <= 1e-9) & (res.times + 20.0 >= 1.0))[0]
    assert rows.size >= 3 and res.times[rows[-1]] == pytest.approx(0.0, abs=1e-9)
    for i in rows:
        # the surface's own rise lowers the drive by ~1e-4 here; measured within 1e-4
        assert res.vapour_uptake[i] == pytest.approx(slope * (res.times[i] + 20.0), rel=1e-3), res.times[i]
    assert res.mass_balance_error < 1e-6


@pytest.mark.parametrize("contact", ["puddle", "continuous"])
def test_solvent_balance_closes_with_evaporation_and_vapour_uptake(contact):
    """A puddle on part of the top (a = 2 mm of R = 5 mm) in a vapour of
    activity 0.3 after a 5 s exposure: absorbed + puddle + evaporated =
    dispensed + vapour uptake (puddle), absorbed = inflow + uptake
    (continuous), to the Newton tolerance."""
    case = read_case("seed-cylinder", [
        CALIBRATED, "sample.radius=5 mm", "sample.thickness=1 mm", "train.footprint_radius=2 mm",
        f'train.contact="{contact}"', "train.count=2", "train.period=3 s", "train.droplet_volume=0.05 uL",
        "numerics.resolution=0.3", "run.duration=6 s", "run.output_times=['6 s']",
        *_vapour(0.3, 2e-6), "environment.exposure_before_train=5 s",
    ])
    res = fullfe.solve(case)
    assert res.completed
    assert res.times[0] == pytest.approx(-5.0)
    assert res.evaporated_volume[-1] > 0.0
    assert np.all(np.diff(res.evaporated_volume) >= 0.0)
    # before the first droplet there is nothing to evaporate
    assert np.all(res.evaporated_volume[res.times <= 0.0] == 0.0)
    assert res.vapour_uptake[-1] > 0.0
    # the Newton tolerance (1e-8 on the corrections): measured 1e-10
    assert res.mass_balance_error < 1e-6
    # evaporation while wet: k_v (1 - a) times at least the footprint's area, at most its area doubled
    wet_time = float(np.sum(np.diff(res.times)[res.wet[:-1]]))  # a row's flag holds during the next step
    rate = 2e-6 * 0.7 * math.pi * 2e-3 ** 2
    assert rate * wet_time <= res.evaporated_volume[-1] * (1 + 1e-6) <= 2.0 * rate * wet_time
    if contact == "puddle":
        assert len(res.diagnostics["puddle_emptied_at_s"]) >= 1


def test_a_vapour_drier_than_the_as_made_state_dries_the_surface():
    """a = 0 < a0: the layer loses solvent (negative uptake), J stays above 1
    (the surface settles near J - 1 = (J0 - 1)/10 within the 500 s)."""
    case = _layer([*_vapour(0.0, 1e-6), "environment.exposure_before_train=500 s"], duration="1 s")
    res = fullfe.solve(case)
    assert res.completed
    assert res.vapour_uptake[-1] < 0.0
    assert res.final_min_J > 1.0
    assert res.final_min_J < case.material.reference_swelling
    assert res.mass_balance_error < 1e-6


@pytest.mark.parametrize("override, field", [
    ('train.wetted_area="spreading"', "train.wetted_area"),
    ('train.overflow="side-wall"', "train.overflow"),
])
def test_spreading_and_overflow_are_refused_by_name(override, field):
    """Not modelled at level 3: refused with the field named, never ignored."""
    from hierarchy.errors import InputError

    case = read_case("seed-cylinder", ['train.contact="puddle"', override])
    with pytest.raises(InputError) as error:
        fullfe.solve(case)
    assert error.value.field == field and "--model fe" in str(error.value)
