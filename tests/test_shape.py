"""The shape rule on synthetic profiles whose class follows from their formula
(docs/theory.md, "Shape classes"), and the cap criterion for the regime map."""

from __future__ import annotations

import numpy as np
import pytest

from hierarchy import shape
from hierarchy.shape import (
    cap_footprint_limit,
    cap_region,
    classify_shape,
    shape_measures,
)

MM = 1e-3


def _wide_sample(profile, R=12.5 * MM, H=12.5 * MM):
    """Top u(r) on a wide thick sample with a straight side wall."""
    r = np.linspace(0.0, R, 400)
    side_z = np.linspace(H, 0.0, 30)
    return r, H + profile(r), np.full_like(side_z, R), side_z, R, H


@pytest.mark.parametrize("n, expected", [(2, "cap"), (4, "mesa"), (8, "mesa")])
def test_power_law_tops_split_at_zero_axis_curvature(n, expected):
    # u = u0 (1 - (r/w)^n) inside w: flatness = 0.1^(1/n) exactly (0.32, 0.56, 0.75),
    # compared with MESA_PLATEAU = 0.5; the node spacing (0.03 mm) moves it by < 0.01
    w, u0 = 4 * MM, 0.5 * MM
    parts = _wide_sample(lambda r: u0 * np.clip(1 - (r / w) ** n, 0.0, None))
    m = shape_measures(*parts)
    assert m.flatness == pytest.approx(0.1 ** (1 / n), abs=0.01)
    assert classify_shape(*parts) == expected


def test_gaussian_bump_is_a_cap():
    # curved at the axis: flatness sqrt(-ln 0.95 / ln 2) = 0.27
    parts = _wide_sample(lambda r: 0.4 * MM * np.exp(-(r / (3 * MM)) ** 2))
    assert shape_measures(*parts).flatness == pytest.approx(0.27, abs=0.01)
    assert classify_shape(*parts) == "cap"


def _film(bulge, R=5 * MM, H=0.09 * MM, u0=0.075 * MM, rim_drop=0.17):
    """Fully wetted film: flat top u0 except a drop of ``rim_drop`` u0 within 3 H of
    the edge; side wall leaning out by ``bulge`` at the top (as the FE film at 150 s)."""
    r = np.linspace(0.0, R, 300)
    u = u0 * (1 - rim_drop * np.clip((r - (R - 3 * H)) / (3 * H), 0.0, None))
    side_z = np.linspace(H + u[-1], 0.0, 16)
    return r, H + u, R + bulge * side_z / side_z[0], side_z, R, H


def test_fully_wetted_film_is_uniform_although_its_rim_bulges_by_a_third_of_u_max():
    # bulge 0.024 mm = 0.32 u_max (the old rule's mushroom, > 0.25 u_max) but only
    # 0.27 of the 0.09 mm thickness, below UNIFORM_BULGE = 0.5
    parts = _film(bulge=0.024 * MM)
    m = shape_measures(*parts)
    assert m.bulge / m.u_max > shape.MUSHROOM_BULGE and m.bulge / m.thickness < shape.UNIFORM_BULGE
    assert classify_shape(*parts) == "uniform"
    # the same film whose side leans out by a whole thickness has an overhang: not uniform
    assert classify_shape(*_film(bulge=0.09 * MM)) == "mushroom"


def test_narrow_domed_top_on_a_bulging_stem_is_a_mushroom():
    # swollen across the width (u falls to half only at the rim) and the side bulges
    # near the top by 0.5 u_max: a mushroom; the same top without the bulge is a
    # flat-topped localised swelling (mesa)
    R, H, u0 = 5 * MM, 12.5 * MM, 0.5 * MM
    r = np.linspace(0.0, R, 200)
    top_z = H + u0 * (1 - 0.45 * (r / R) ** 4)
    side_z = np.linspace(top_z[-1], 0.0, 40)
    bulging = R + 0.5 * u0 * np.clip((side_z - 0.8 * H) / (0.2 * H), 0.0, None)
    assert classify_shape(r, top_z, bulging, side_z, R, H) == "mushroom"
    assert classify_shape(r, top_z, np.full_like(side_z, R), side_z, R, H) == "mesa"


def test_cap_criterion_for_the_regime_map():
    D, t = 6.1e-9, 450.0  # published material, end of the 30-droplet train
    limit = cap_footprint_limit(D, t)
    assert limit == pytest.approx(shape.CAP_FOOTPRINT_RATIO * np.sqrt(D * t), rel=1e-12)
    # the paper's 5 mm footprint on case vi is above the limit (2.8 mm): no cap at the train end
    assert limit == pytest.approx(2.8 * MM, abs=0.1 * MM)
    got = cap_region(np.array([1, 2, 5, 1]) * MM, D, t, np.array(["vi", "vi", "vi", "v"]))
    np.testing.assert_array_equal(got, [True, True, False, False])
