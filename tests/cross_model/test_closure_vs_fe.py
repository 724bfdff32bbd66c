"""The level-2 closure against level 3's mechanics, with level 3's own swelling field.

The closure (reduced.fv2d_elastic) predicts lateral stretches from a swelling
field. Feeding it the ``J`` field of a level-3 run isolates the closure from
the diffusion: the hoop strain it returns is compared with the hoop strain
``ln(1 + u_r/r)`` of the large-deformation FE at the same points. This is the
check the closure was chosen by (docs/parts/fv2d.md, section 2). Default suite:
a short, coarse FE run (a few seconds).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from hierarchy.case import read_case
from reduced import fv2d, fv2d_reference as reference

fullfe = pytest.importorskip("fullfe")


def _grid_field(field, values):
    """Values at the FE's tensor-grid vertices as a (r, z) interpolator."""
    r, z = field.points[:, 0], field.points[:, 1]
    rs, zs = np.unique(r), np.unique(z)
    table = np.full((rs.size, zs.size), np.nan)
    table[np.searchsorted(rs, r), np.searchsorted(zs, z)] = values
    assert np.isfinite(table).all()
    return RegularGridInterpolator((rs, zs), table)


@pytest.mark.parametrize("name, limits", [
    # (case, (lowest, highest) ratio closure/FE of the skin hoop strain). Measured (FE resolution
    # 0.35, 90 s, calibrated): seed-cylinder 0.89-1.02, case-vi 0.92-0.99 with the large-strain
    # correction of the closure; the linear response alone gave 0.76-0.93 and 0.71-0.82 (it
    # under-predicts the relaxation of a thin, strongly swollen skin), the depth-window closure
    # used before 2026-12-14 0.3 on seed-cylinder. The coarse FE field interpolated onto the
    # level-2 grid adds a few per cent, hence the bounds.
    ("seed-cylinder", (0.85, 1.10)),
    pytest.param("case-vi", (0.85, 1.10), marks=pytest.mark.slow),
])
def test_closure_hoop_strain_matches_fe_on_fe_swelling_field(name, limits):
    overrides = ['material.preset="pdms33-hexane-calibrated"', "numerics.resolution=0.35",
                 "run.duration=90 s", 'run.output_times=["90 s"]']
    case = read_case(name, overrides)
    fe = fullfe.solve(case)
    field = fe.fields[-1]
    assert field.time == pytest.approx(90.0)
    problem = fv2d.problem_from_case(read_case(name, ['material.preset="pdms33-hexane-calibrated"']))
    grid = fv2d.make_grid(problem)
    H = problem.thickness
    J_at = _grid_field(field, field.point_data["J"])
    ur_at = _grid_field(field, field.point_data["displacement"][:, 0])
    rc, Zc = np.meshgrid(grid.rc, grid.Zc, indexing="ij")
    points = np.column_stack([rc.ravel(), (H - Zc).ravel()])
    J = np.empty(grid.cells)
    J[grid.kmap.ravel()] = J_at(points)
    l0 = float(problem.constants[4])
    _, a_theta, _, _ = reference.closure(J, grid, problem.side == "free", float(problem.J0), l0)
    hoop_closure = np.log(a_theta[grid.kmap] / l0)
    hoop_fe = np.log1p(ur_at(points).reshape(rc.shape) / rc)
    # the wet skin: cells at least half-way swollen towards the surface value
    eps = np.log(J[grid.kmap] / problem.J0) / 3.0
    skin = eps > 0.5 * eps.max()
    ratio = hoop_closure[skin] / hoop_fe[skin]
    low, high = limits
    assert low < ratio.min() and ratio.max() < high, (ratio.min(), ratio.max())
