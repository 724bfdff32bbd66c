"""Sourced admissibility (dropswell/calibration/admissibility.py, docs/data/pdms-hexane-literature.toml):
the file parses and every entry is sourced and evaluable; the presets against it, checked
against closed forms computed here independently of the module; malformed files refused
naming the entry and the field; the priors usable as calibration observations; the
generated table of docs/parts/calibrate.md current."""

import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from dropswell.calibration import admissibility as ad
from hierarchy import presets
from hierarchy.case import Environment, build_material, read_case
from hierarchy.constitutive import GAS_CONSTANT, free_chemical_potential
from hierarchy.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

CEILING = "hexane-self-diffusion-ceiling"


@pytest.fixture(scope="module")
def literature():
    return ad.load_literature()


@pytest.fixture(scope="module")
def materials():
    return {name: build_material({"preset": name}) for name in presets.MATERIAL_PRESETS}


def _raw():
    return tomllib.loads(ad.DEFAULT_FILE.read_text(encoding="utf-8"))


def _free_J(m):
    """Free-swelling equilibrium by a bracketing root of mu(J) = 0 on the constitutive law
    itself (independent of hierarchy.equilibrium's solver)."""
    return brentq(lambda J: free_chemical_potential(J, m.chi, m.shear_modulus, m.RT, m.molar_volume),
                  1.0 + 1e-9, 1e3, xtol=1e-14, rtol=1e-14)


def test_the_file_parses_and_every_entry_is_sourced_and_known(literature):
    names = [e.name for e in literature.entries]
    assert len(names) == len(set(names)) >= 6
    for entry in literature.entries:
        assert entry.quantity in ad.QUANTITIES
        assert entry.checked in ad.CHECKED
        # a quoted source names a year and an author or a database, and the note says how
        assert len(entry.source) > 60 and any(str(y) in entry.source for y in range(1950, 2030)), entry.name
        assert len(entry.note) > 60, entry.name
    # the bounds the issue asked for are there
    by_quantity = {e.quantity for e in literature.entries}
    assert {"mobility_max", "material.shear_modulus", "material.chi", "J_eq_free",
            "environment.vapour_transfer_coefficient"} <= by_quantity
    assert [e.name for e in literature.priors] == ["sylgard-33-shear-modulus-prior"]


def test_every_entry_is_evaluable(literature, materials):
    environment = Environment(vapour_activity=0.5, vapour_transfer_coefficient=2e-6)
    for m in materials.values():
        for check in ad.evaluate(m, environment, literature):
            assert check.applicable and not math.isnan(check.value), check.name
            if check.kind == "prior":  # evidence, not a test
                assert check.passed is None and math.isfinite(check.z)
            else:
                assert isinstance(check.passed, bool) and check.z is None


def test_presets_against_the_bounds(literature, materials):
    """Every preset fails the self-diffusion ceiling and only that (no vapour modelled)."""
    for name, m in materials.items():
        assert ad.admissible(m, literature=literature) == (False, [CEILING]), name
    ceiling = literature[CEILING].upper
    assert ceiling == pytest.approx(4.21e-9, rel=1e-12)
    checks = {name: {c.name: c for c in ad.evaluate(m, literature=literature)} for name, m in materials.items()}
    # the published D itself exceeds the ceiling (Hong law: mobility_max is D)
    assert checks["pdms33-hexane"][CEILING].value == pytest.approx(6.1e-9, rel=1e-12)
    assert checks["pdms33-hexane"][CEILING].value / ceiling == pytest.approx(1.449, abs=1e-3)
    # an exponential-mobility set (the one once shipped as a fitted preset): D exp(beta phi_eq) with
    # J_eq from an independent root, to the root's tolerance
    fitted = read_case("seed-disc", ['material.diffusivity="4.68e-9 m^2/s"', "material.chi=0.6607",
                                     'material.mobility_law="exponential"', "material.mobility_exponent=6.2"]).material
    J = _free_J(fitted)
    expected = 4.68e-9 * np.exp(6.2 * (1.0 - 1.0 / J))
    value = {c.name: c for c in ad.evaluate(fitted, literature=literature)}[CEILING].value
    assert value == pytest.approx(expected, rel=1e-9)
    assert 2.0e-7 < expected < 2.6e-7  # the issue's ~2e-7 m^2/s
    assert expected / ceiling == pytest.approx(56.0, abs=0.5)
    # J_eq bounds: published 9.71 and calibrated 2.71 both above the 10:1 value 2.46
    assert checks["pdms33-hexane"]["swelling-not-below-10to1"].value == pytest.approx(_free_J(materials["pdms33-hexane"]), rel=1e-9)
    assert checks["pdms33-hexane-calibrated"]["swelling-not-below-10to1"].value == pytest.approx(2.71, rel=1e-6)
    # a Hong-law material at the ceiling passes it, 1 % above fails (the tolerance is relative 1e-9)
    at = materials["pdms33-hexane-calibrated"].with_changes(diffusivity=ceiling)
    assert ad.admissible(at, literature=literature) == (True, [])
    assert ad.admissible(at.with_changes(diffusivity=1.01 * ceiling), literature=literature) == (False, [CEILING])


def test_the_ceiling_follows_the_temperature(literature, materials):
    """Arrhenius with the file's 9 kJ/mol from 25 C: 3.957e-9 m^2/s at 20 C."""
    m20 = materials["pdms33-hexane-calibrated"].with_changes(temperature=293.15, diffusivity=4.0e-9)
    check = {c.name: c for c in ad.evaluate(m20, literature=literature)}[CEILING]
    expected = 4.21e-9 * math.exp(-9000.0 / GAS_CONSTANT * (1 / 293.15 - 1 / 298.15))
    assert check.upper == pytest.approx(expected, rel=1e-12)
    assert check.upper == pytest.approx(3.957e-9, rel=1e-3)
    assert check.passed is False  # 4.0e-9 is below the 25 C ceiling, above the 20 C one


def test_vapour_entries_apply_only_with_vapour(literature, materials):
    m = materials["pdms33-hexane-calibrated"]
    for environment in (None, Environment()):
        checks = {c.name: c for c in ad.evaluate(m, environment, literature)}
        assert checks["vapour-transfer-still-air"].applicable is False
        assert checks["vapour-transfer-still-air"].passed is None
    # the still-air k_v of a 5 mm puddle is inside the sourced range
    dry = Environment(vapour_activity=0.0, vapour_transfer_coefficient=2e-6)
    assert ad.admissible(m.with_changes(diffusivity=3e-9), dry, literature) == (True, [])
    # a transfer coefficient 3x above the judged upper end fails
    fast = Environment(vapour_activity=0.5, vapour_transfer_coefficient=3e-5)
    assert "vapour-transfer-still-air" in ad.admissible(m.with_changes(diffusivity=3e-9), fast, literature)[1]


def test_the_numbers_follow_from_the_quoted_sources(literature):
    """The file's derived numbers recomputed from the quoted raw values."""
    def k_v(radius, T, density):
        p_sat = 10 ** (4.00091 - 1171.17 / (T - 273.15 + 224.408)) * 1e5  # Antoine, bar and C
        D_g = 7.32e-6 * (T / 298.15) ** 1.75  # Lugg 1968 at 25 C, T^1.75
        return 4 * D_g / (math.pi * radius) * p_sat / (GAS_CONSTANT * T) * 0.08618 / density
    vapour = literature["vapour-transfer-still-air"]
    assert k_v(5e-3, 298.15, 655.0) == pytest.approx(2.0e-6, rel=2e-3)  # docs/theory.md's 2.0e-6
    # the low end: the 25 x 25 mm slide as a disc of the same area, at 20 C (hexane 0.6594 g/cm^3);
    # the file keeps 2 digits (5.6e-7): half a unit of the last digit is 0.9 %
    assert vapour.lower == pytest.approx(k_v(25e-3 / math.sqrt(math.pi), 293.15, 659.4), rel=9e-3)
    assert vapour.upper == pytest.approx(5 * k_v(5e-3, 298.15, 655.0), rel=2e-3)
    # the box: k_v (1 - a) <= V / (2 min pi r^2)
    assert 10e-9 / (120 * math.pi * 25e-6) == pytest.approx(1.061e-6, rel=1e-3)
    # Lee et al.'s length ratio 1.35 cubed; Wang et al.'s E = 0.57 MPa as G = E/3
    assert literature["swelling-not-below-10to1"].lower == pytest.approx(1.35 ** 3, rel=2e-3)
    assert literature["sylgard-33-shear-modulus-range"].upper == pytest.approx(0.57e6 / 3, rel=1e-12)
    prior = literature["sylgard-33-shear-modulus-prior"]
    assert (prior.value - prior.sigma, prior.value + prior.sigma) == pytest.approx((75e3, 190e3), rel=1e-12)


def test_priors_become_calibration_observations(literature):
    from dropswell.calibration.forward import Forward, parse_vary

    observations = ad.prior_observations(literature, "seed-disc")
    assert [(o.model, o.quantity) for o in observations] == [("prior", "material.shear_modulus")]
    obs = observations[0]
    assert obs.value[0] == pytest.approx(132.5e3, rel=1e-12) and obs.sigma[0] == pytest.approx(57.5e3, rel=1e-12)
    # through the calibration engine: the residual at G = 75 kPa is -1 sigma, no forward run needed
    parameters = parse_vary("material.shear_modulus")
    forward = Forward(observations, parameters)
    residual = forward.residuals([np.array([math.log(75e3)])])[0]
    assert residual == pytest.approx([-1.0], rel=1e-9)
    # a prior on a quantity that is not a calibration parameter is refused, naming the entry
    raw = _raw()
    raw["literature"].append({**raw["literature"][0], "name": "mobility-prior", "kind": "prior",
                              "value": "3e-9 m^2/s", "sigma": "1e-9 m^2/s"})
    del raw["literature"][-1]["activation_energy"]
    with pytest.raises(InputError, match=r"literature 'mobility-prior'\.quantity"):
        ad.prior_observations(ad.parse_literature(raw))


def _first(raw, **changes):
    entry = dict(raw["literature"][0])
    for key, value in changes.items():
        if value is None:
            entry.pop(key, None)
        else:
            entry[key] = value
    raw["literature"][0] = entry
    return raw


@pytest.mark.parametrize("changes, field", [
    ({"quantity": "material.stiffness"}, "literature 'hexane-self-diffusion-ceiling'.quantity"),
    ({"kind": "bound"}, "literature 'hexane-self-diffusion-ceiling'.kind"),
    ({"source": None}, "literature 'hexane-self-diffusion-ceiling'.source"),
    ({"source": "  "}, "literature 'hexane-self-diffusion-ceiling'.source"),
    ({"note": None}, "literature 'hexane-self-diffusion-ceiling'.note"),
    ({"value": None}, "literature 'hexane-self-diffusion-ceiling'.value"),
    ({"value": "4.21e-9 m/s"}, "literature 'hexane-self-diffusion-ceiling'.value"),
    ({"unit": "kPa"}, "literature 'hexane-self-diffusion-ceiling'.unit"),
    ({"checked": "yes"}, "literature 'hexane-self-diffusion-ceiling'.checked"),
    ({"colour": "red"}, "literature 'hexane-self-diffusion-ceiling'.colour"),
    ({"temperature": None}, "literature 'hexane-self-diffusion-ceiling'.temperature"),
    ({"activation_energy": "9 kPa"}, "literature 'hexane-self-diffusion-ceiling'.activation_energy"),
    ({"name": ""}, "literature[0].name"),
])
def test_malformed_entries_name_the_field(changes, field):
    with pytest.raises(InputError) as error:
        ad.parse_literature(_first(_raw(), **changes))
    assert error.value.field == field


def test_malformed_files_name_the_field(tmp_path):
    raw = _raw()
    g = next(e for e in raw["literature"] if e["name"] == "sylgard-33-shear-modulus-range")
    g["low"], g["high"] = "200 kPa", "190 kPa"
    with pytest.raises(InputError) as error:
        ad.parse_literature(raw)
    assert error.value.field == "literature 'sylgard-33-shear-modulus-range'.high"
    raw = _raw()
    next(e for e in raw["literature"] if e["kind"] == "prior")["sigma"] = "0 kPa"
    with pytest.raises(InputError, match=r"literature 'sylgard-33-shear-modulus-prior'\.sigma"):
        ad.parse_literature(raw)
    raw = _raw()
    raw["literature"][1]["name"] = raw["literature"][0]["name"]
    with pytest.raises(InputError, match=r"\.name: .*a name used once"):
        ad.parse_literature(raw)
    raw = _raw()
    raw["bounds"] = []
    with pytest.raises(InputError, match=r"^bounds: "):
        ad.parse_literature(raw)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[literature]\nname = 1\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"^LITERATURE\.toml: .*valid TOML"):
        ad.load_literature(bad)
    with pytest.raises(InputError, match=r"^LITERATURE\.toml: .*a readable UTF-8 file"):
        ad.load_literature(tmp_path / "missing.toml")
    # the message is one line: field, value, what was expected
    raw = _first(_raw(), kind="bound")
    with pytest.raises(InputError) as error:
        ad.parse_literature(raw)
    assert str(error.value) == ("literature 'hexane-self-diffusion-ceiling'.kind: got bound; expected one of: "
                                "upper_bound, lower_bound, range, prior")


def test_the_generated_table_of_the_docs_is_current():
    from admissibility_table import regenerated

    page = (ROOT / "docs" / "parts" / "calibrate.md").read_text(encoding="utf-8")
    assert regenerated(page) == page, "run: python benchmarks/admissibility_table.py"


def test_bounds_become_one_sided_calibration_observations(literature):
    from dropswell.calibration.forward import bound_residual

    observations = {o.name: o for o in ad.bound_observations(literature)}
    ceiling = observations["bound hexane-self-diffusion-ceiling"]
    assert (ceiling.model, ceiling.quantity, ceiling.kind) == ("level0", "mobility_max", "upper_bound")
    # at the case's 25 C: the ceiling itself, imposed with a 5 % sigma
    assert ceiling.value[0] == pytest.approx(4.21e-9, rel=1e-9)
    assert ceiling.sigma[0] == pytest.approx(0.05 * 4.21e-9, rel=1e-9)
    g_low, g_high = observations["bound sylgard-33-shear-modulus-range (low)"], observations[
        "bound sylgard-33-shear-modulus-range (high)"]
    assert (g_low.kind, g_high.kind, g_low.model) == ("lower_bound", "upper_bound", "prior")
    # a violation of 10 % of the ceiling costs 2 sigma; inside it costs nothing
    assert bound_residual("upper_bound", np.array([1.1 * 4.21e-9]), ceiling.value, ceiling.sigma)[0] == pytest.approx(
        2.0, rel=1e-9)
    assert bound_residual("upper_bound", np.array([4e-9]), ceiling.value, ceiling.sigma)[0] == 0.0
    # environment bounds apply only with a modelled vapour: not imposed on every fit
    assert not any(o.quantity.startswith("environment.") for o in observations.values())
