"""One rule for the temporal regime a run showed (hierarchy.regime), used by
levels 1, 2 and 3 alike."""

import math

import pytest

from hierarchy.case import read_case
from hierarchy.regime import UNIFORM_FRACTION, droplet_quantum, simulated_regime


def test_rule_on_constructed_histories():
    arrivals, end, quantum = [0.0, 10.0, 20.0], 30.0, 0.01
    uniform = [0.5 * UNIFORM_FRACTION * quantum] * 3
    assert simulated_regime(arrivals, end, [], uniform, quantum)[0] == "flooding"
    # emptied only after the train: still flooding during it
    assert simulated_regime(arrivals, end, [31.0], uniform, quantum)[0] == "flooding"
    regime, details = simulated_regime(arrivals, end, [4.0, 14.0, 24.0], uniform, quantum)
    assert regime == "quantized" and details["droplets_absorbed_before_next"] == 3
    assert details["max_spread_before_next_over_quantum"] == pytest.approx(0.5 * UNIFORM_FRACTION)
    # one droplet not absorbed before the next: matched
    assert simulated_regime(arrivals, end, [4.0, 24.0], uniform, quantum)[0] == "matched"
    # absorbed every time but not uniform once: matched; an unknown spread is not uniform either
    spread = uniform[:1] + [2 * UNIFORM_FRACTION * quantum] + uniform[2:]
    assert simulated_regime(arrivals, end, [4.0, 14.0, 24.0], spread, quantum)[0] == "matched"
    assert simulated_regime(arrivals, end, [4.0, 14.0, 24.0], uniform[:2] + [math.nan], quantum)[0] == "matched"
    with pytest.raises(ValueError):
        simulated_regime(arrivals, end, [], uniform[:2], quantum)


def test_quantum_is_one_droplet_over_the_domain():
    # 10 uL over a 1 cm^3 domain at J0 = 1.003
    assert droplet_quantum(10e-9, 1.003, 1e-6) == pytest.approx(1.003e-2, rel=1e-15)


QUANTIZED = [  # tutorial 3: a thin column, whole top wet, roller side (the column is the sample)
    "sample.radius=5 mm", "sample.thickness=0.2 mm", "sample.side=roller", "train.footprint_radius=5 mm",
    "train.droplet_volume=1.5 uL", "train.period=2 min", "train.count=3", "train.contact=puddle",
    "run.duration=6 min", "run.output_times=[]",
]
FLOODING = ["train.contact=puddle", "train.period=3 s", "train.count=5", "run.duration=15 s", "run.output_times=[]"]
MATCHED = ["train.contact=puddle", "train.count=3", "run.duration=60 s", "run.output_times=[]"]


@pytest.mark.parametrize("name,overrides", [("quantized", QUANTIZED), ("flooding", FLOODING), ("matched", MATCHED)])
def test_three_models_see_the_same_regime(name, overrides):
    """The same case through levels 1, 2 and 3 (coarse FE: the regime is a
    property of the puddle and the spread, both far from the thresholds here)."""
    from fullfe import solve as fe
    from reduced import fv1d, fv2d

    case = read_case("seed-disc", overrides)
    coarse = read_case("seed-disc", [*overrides, "numerics.resolution=0.5"])
    regimes = {"fv1d": fv1d.solve(case).temporal_regime, "fv2d": fv2d.solve(case).temporal_regime,
               "fe": fe(coarse).temporal_regime}
    assert regimes == {"fv1d": name, "fv2d": name, "fe": name}
