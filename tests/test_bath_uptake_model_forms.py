"""Bath uptake (the fit-diffusivity geometries) with the model forms of issue
15: exponential mobility and surface permeance (docs/theory.md)."""

from __future__ import annotations

import pytest

from hierarchy.case import read_case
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
    material = read_case("seed-disc", OPTIONS[option]).material
    solution = bu.simulate_uptake(material, geometry, 1e-3, 30.0, cells=20)
    assert solution.mass_balance_error < 1e-10
    assert solution.absorbed_volume[-1] > 0


# the bonded film against fv1d with both options: tests/test_bath_uptake.py::test_bonded_film_matches_fv1d_bath
