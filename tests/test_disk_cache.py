"""hierarchy.disk_cache: level-0 numbers and unit conversions kept between processes."""

import json

import pytest

from hierarchy import disk_cache, equilibrium, sorption, units
from hierarchy.errors import InputError
from hierarchy.presets import material_preset


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(tmp_path))
    equilibrium._equilibrium_swelling.cache_clear()
    sorption._cached_numbers.cache_clear()
    yield tmp_path
    equilibrium._equilibrium_swelling.cache_clear()
    sorption._cached_numbers.cache_clear()


def _material():
    from hierarchy.case import build_material

    return build_material(material_preset("pdms33-hexane"))


def test_stored_numbers_are_the_computed_ones_bit_for_bit(cache_dir):
    m = _material()
    computed = (equilibrium.equilibrium_swelling(m, "free"), sorption.sorptivity(m))
    assert len(list((cache_dir / "level0").glob("*.json"))) == 3  # free, lateral (inside the solve), similarity
    equilibrium._equilibrium_swelling.cache_clear()  # a new process: only the files are left
    sorption._cached_numbers.cache_clear()
    read = (equilibrium.equilibrium_swelling(m, "free"), sorption.sorptivity(m))
    assert read == computed  # exact: JSON holds repr(float)
    assert type(read[1]) is type(computed[1])  # numpy float as before
    # the full solution (profile arrays, not cached on disk) gives the same S
    assert sorption.similarity_solution(m).sorptivity == computed[1]


@pytest.mark.parametrize("damage", ["garbage", "foreign"])
def test_a_damaged_or_foreign_file_is_a_miss(cache_dir, damage):
    m = _material()
    good = equilibrium.equilibrium_swelling(m, "lateral")
    for path in (cache_dir / "level0").glob("*.json"):
        if damage == "garbage":
            path.write_text("{not json")
        else:  # a valid file of another key under this name, with a wrong number
            path.write_text(json.dumps({"key": "another key", "value": 2.0}))
    equilibrium._equilibrium_swelling.cache_clear()
    assert equilibrium.equilibrium_swelling(m, "lateral") == good  # recomputed, not the stored 2.0


def test_another_material_or_potential_is_another_key(cache_dir):
    m = _material()
    J = equilibrium.equilibrium_swelling(m, "free")
    stiffer = m.with_changes(shear_modulus=2 * m.shear_modulus)
    # a stiffer network swells less: a cached value of the first material would fail this
    assert equilibrium.equilibrium_swelling(stiffer, "free") < J
    assert equilibrium.equilibrium_swelling(m, "free", -100.0) < J


def test_an_empty_cache_variable_disables_the_disk(monkeypatch, tmp_path):
    monkeypatch.setenv(disk_cache.CACHE_ENV, "")
    assert disk_cache.directory("level0") is None
    assert disk_cache.memoize("level0", "k", lambda: 1.5) == 1.5  # computed, nothing written


def test_unit_conversions_are_read_back_exactly_and_errors_are_never_stored(cache_dir):
    texts = {"12.5 mm": "length", "10 uL": "volume", "0.655 g/cm^3": "density", "17.9 mN/m": "surface_tension",
             "6.1e-9 m^2/s": "diffusivity", "86.18 g/mol": "molar_mass", "25 degC": "temperature"}
    first = {t: units.parse_quantity(t, d, "f") for t, d in texts.items()}
    assert len(list((cache_dir / "units").glob("*.json"))) == len(texts)
    # pint itself, for the same texts: the cached numbers are pint's numbers
    assert {t: units._convert(t, float(t.split()[0]), t.split(maxsplit=1)[1], d, "f") for t, d in texts.items()} == first
    assert {t: units.parse_quantity(t, d, "f") for t, d in texts.items()} == first  # from the files
    assert first["25 degC"] == pytest.approx(298.15, abs=1e-9)  # an offset unit goes through pint's conversion
    with pytest.raises(InputError):
        units.parse_quantity("3 kg", "length", "sample.thickness")
    with pytest.raises(InputError):  # again: the error was not stored as a value
        units.parse_quantity("3 kg", "length", "sample.thickness")
    assert len(list((cache_dir / "units").glob("*.json"))) == len(texts)


def test_no_source_no_disk_cache(cache_dir):
    """Without the computing module's source the code is unknown: nothing is stored or read."""
    assert disk_cache.code_digest(("hierarchy.no_such_module",), ()) is None
    assert disk_cache.make_key(None, "x") is None
    assert disk_cache.memoize("level0", None, lambda: 2.5) == 2.5
    assert not (cache_dir / "level0").exists()
