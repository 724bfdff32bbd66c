"""Bath uptake (the fit-diffusivity geometries) with the model forms of issue
15: exponential mobility and surface permeance (docs/theory.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hierarchy.case import load_case
from reduced import bath_uptake as bu

OPTIONS = {
    "beta=3": ['material.mobility_law="exponential"', "material.mobility_exponent=3"],
    "k_s=2e-7": ["material.surface_permeance=2e-7 m/s"],
}


@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("geometry", ["free-sheet", "bonded-film", "sphere", "long-cylinder"])
def test_mass_balance_with_model_forms(geometry, option):
    """absorbed = time integral of the (Robin) inflow, as for the Hong law (1e-10:
    the inflow is integrated with the storage term's own formula)."""
    material = load_case("seed-disc", OPTIONS[option]).material
    solution = bu.simulate_uptake(material, geometry, 1e-3, 30.0, cells=20)
    assert solution.mass_balance_error < 1e-10
    assert solution.absorbed_volume[-1] > 0


@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_bonded_film_with_model_forms_matches_fv1d_bath(option):
    """The bonded film is fv1d's constrained layer (two implementations: BDF2 with
    a dense FD Newton on a Kirchhoff-mean mobility, TR-BDF2 on Kirchhoff
    differences; both with the face-mean factor and a Robin face): within 0.5%
    from 10 s to 5 min (the Hong-law test asserts 0.1%; the Robin face
    adds the two codes' different surface-state solves on different meshes)."""
    from reduced import fv1d

    case = load_case("seed-disc", ['train.contact="bath"', 'run.duration="5 min"',
                                   'run.output_times=["10 s", "1 min", "5 min"]', *OPTIONS[option]])
    reference = fv1d.simulate(case)
    area = math.pi * case.sample.radius ** 2
    mine = bu.simulate_uptake(case.material, "bonded-film", case.sample.thickness, case.run.duration, area=area,
                              output_times=case.run.output_times)
    for t in case.run.output_times:
        i = int(np.argmin(abs(reference.times - t)))
        j = int(np.argmin(abs(mine.times - t)))
        assert mine.absorbed_volume[j] == pytest.approx(reference.absorbed_volume[i], rel=5e-3)
