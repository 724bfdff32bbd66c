"""The [environment] table, the wetted-area law and overflow keys, and the experiment presets:
parsing, limits, one-line errors, and models refusing a term they do not implement."""

from __future__ import annotations

import math

import pytest

from hierarchy.case import Environment, case_warnings, read_case
from hierarchy.errors import InputError
from hierarchy.presets import CASE_KINDS, CASE_PRESETS
from hierarchy.schedule import train_schedule

VAPOUR = ["environment.vapour_activity=0.6", 'environment.vapour_transfer_coefficient="2 um/s"',
          'environment.exposure_before_train="5 min"']


def test_environment_parses_with_units_and_defaults_to_no_exchange():
    assert read_case("seed-disc").environment == Environment(0.0, 0.0, 0.0)
    assert not read_case("seed-disc").environment.active
    env = read_case("seed-disc", VAPOUR).environment
    assert (env.vapour_activity, env.vapour_transfer_coefficient, env.exposure_before_train) == (0.6, 2e-6, 300.0)
    assert env.active
    assert env.evaporation_rate == pytest.approx(2e-6 * 0.4, rel=1e-15)
    case = read_case("seed-disc", VAPOUR)
    assert case.to_dict()["environment"] == {"vapour_activity": 0.6, "vapour_transfer_coefficient": 2e-6,
                                             "exposure_before_train": 300.0}
    assert train_schedule(case).t_start == -300.0
    assert train_schedule(read_case("seed-disc")).t_start == 0.0


def test_environment_from_python_replace_is_validated():
    case = read_case("seed-disc").replace(**{"environment.vapour_activity": 0.9,
                                            "environment.vapour_transfer_coefficient": "1e-6 m/s"})
    assert case.environment.vapour_activity == 0.9 and case.environment.vapour_transfer_coefficient == 1e-6
    with pytest.raises(InputError, match="environment.vapour_activity"):
        case.replace(**{"environment.vapour_activity": 1.2})


@pytest.mark.parametrize("override, field", [
    ("environment.vapour_activity=-0.1", "environment.vapour_activity"),
    ("environment.vapour_activity=1.01", "environment.vapour_activity"),
    ('environment.vapour_transfer_coefficient="-1 m/s"', "environment.vapour_transfer_coefficient"),
    ('environment.vapour_transfer_coefficient="1 m/s"', "environment.vapour_transfer_coefficient"),
    ('environment.vapour_transfer_coefficient="1 kPa"', "environment.vapour_transfer_coefficient"),
    ('environment.exposure_before_train="-1 s"', "environment.exposure_before_train"),
    ("environment.humidity=0.5", "environment.humidity"),
    ("train.wetted_area=everywhere", "train.wetted_area"),
    ("train.overflow=floor", "train.overflow"),
    ('train.puddle_thickness="0 mm"', "train.puddle_thickness"),
])
def test_bad_environment_and_train_keys_name_the_field(override, field):
    with pytest.raises(InputError) as error:
        read_case("seed-disc", [override])
    assert error.value.field == field


def test_spreading_and_overflow_need_a_puddle_and_a_pinned_free_edge():
    with pytest.raises(InputError, match="train.wetted_area"):
        read_case("seed-disc", ["train.wetted_area=spreading"])  # continuous contact
    case = read_case("seed-disc", ["train.contact=puddle", "train.wetted_area=spreading"])
    # default h: one droplet covers the footprint
    assert case.train.spreading_thickness == pytest.approx(1e-8 / (math.pi * 0.005 ** 2), rel=1e-14)
    assert case.train.wetted_radius(1e-8, case.sample.radius) == pytest.approx(0.005, rel=1e-14)
    assert case.train.wetted_radius(1e-6, case.sample.radius) == case.sample.radius  # capped by the sample
    assert case.train.wetted_radius(0.0, case.sample.radius) == 0.0
    # a puddle smaller than one droplet keeps the footprint (the impact's spreading); larger ones spread
    assert case.train.wetted_radius(0.25e-8, case.sample.radius) == pytest.approx(0.005, rel=1e-14)
    assert case.train.wetted_radius(4e-8, case.sample.radius) == pytest.approx(0.010, rel=1e-12)
    with pytest.raises(InputError, match="train.overflow"):  # a 5 mm footprint on a 12.5 mm disc is not pinned
        read_case("seed-disc", ["train.contact=puddle", "train.overflow=side-wall"])
    with pytest.raises(InputError, match="train.overflow"):
        read_case("phadnis-cylinder", ["train.overflow=side-wall", "sample.side=roller"])
    cylinder = read_case("phadnis-cylinder", ["train.overflow=side-wall"])
    # a hemisphere on the 5 mm top: 262 uL
    assert cylinder.overflow_capacity == pytest.approx(2.0 / 3.0 * math.pi * 0.005 ** 3, rel=1e-14)
    assert read_case("phadnis-cylinder").overflow_capacity == math.inf


def test_vapour_keys_without_a_transfer_coefficient_warn():
    warnings = case_warnings(read_case("seed-disc", ['environment.exposure_before_train="5 min"']))
    assert any("vapour_transfer_coefficient = 0" in w for w in warnings)
    assert not any("vapour" in w for w in case_warnings(read_case("seed-disc")))


def test_experiment_presets_are_the_methods_section():
    film = read_case("phadnis-film")
    assert film.sample.bottom == "bonded"
    assert (film.sample.thickness, film.sample.radius) == pytest.approx((0.9e-3, 12.5e-3), rel=1e-14)  # unit round-off
    assert (film.train.count, film.train.period, film.train.contact) == (28, 15.0, "puddle")
    cylinder = read_case("phadnis-cylinder")
    assert cylinder.sample.side == "free"
    assert (cylinder.sample.radius, cylinder.sample.thickness) == pytest.approx((5e-3, 12.5e-3), rel=1e-14)
    assert (cylinder.train.count, cylinder.train.period, cylinder.train.contact) == (34, 17.6, "puddle")
    assert cylinder.train.footprint_radius == cylinder.sample.radius
    # the paper's FE idealisation stays as it was
    assert read_case("seed-disc").sample.bottom == "roller"
    assert set(CASE_KINDS) == set(CASE_PRESETS)
    assert CASE_KINDS["phadnis-film"] == "experiment as done" and CASE_KINDS["seed-disc"] == "paper's FE model"


def test_require_modelled_refuses_each_unsupported_term():
    case = read_case("phadnis-cylinder", VAPOUR + ["train.wetted_area=spreading", "train.overflow=side-wall"])
    with pytest.raises(InputError) as error:
        case.require_modelled("m")
    assert error.value.field == "environment.vapour_transfer_coefficient"
    with pytest.raises(InputError) as error:
        case.require_modelled("m", environment=True)
    assert error.value.field == "environment.exposure_before_train"
    with pytest.raises(InputError) as error:
        case.require_modelled("m", environment=True, exposure=True)
    assert error.value.field == "train.wetted_area"
    with pytest.raises(InputError) as error:
        case.require_modelled("m", environment=True, exposure=True, spreading=True)
    assert error.value.field == "train.overflow"
    case.require_modelled("m", environment=True, exposure=True, spreading=True, overflow=True)
    # one droplet no thicker than the layer never spreads beyond the footprint: every model takes it
    single = read_case("phadnis-film", ["train.wetted_area=spreading", "train.count=1"])
    assert not single.train.spreads
    single.require_modelled("m")
    assert read_case("phadnis-film", ["train.wetted_area=spreading"]).train.spreads
    read_case("seed-disc").require_modelled("m")  # nothing used, nothing refused
