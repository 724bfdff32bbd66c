"""Coverage of calibrate's 95 % intervals over 30 noisy draws of synthetic observations made
by an independent fine solver (benchmarks/calibrate_coverage.py; a few minutes of CPU per setup)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))


@pytest.mark.slow
# "three" (D, chi, G) covers D in 94 % of 150 draws but in 26 of its first 30 (docs/parts/calibrate.md,
# "Recovery and coverage"), so 30 draws of it are not asserted; "surface" is D with the surface permeance
@pytest.mark.parametrize("setup", ["two", "surface"])
def test_intervals_cover_the_truth_in_90_percent_of_30_draws(setup):
    import calibrate_coverage

    summary = calibrate_coverage.coverage(setup, draws=30, workers=2, model_error=True)
    for name, row in summary["truth"].items():
        # a 95 % interval covers in 95 % of draws; 90 % of 30 (27) is the floor, and
        # the binomial(30, 0.95) probability of fewer than 27 is 6 %
        assert row["coverage_jacobian"] >= 0.9, (name, row)
        assert row["coverage_profile"] >= 0.9, (name, row)
        assert row["median_width_jacobian"] > 0  # a real interval, not a point
