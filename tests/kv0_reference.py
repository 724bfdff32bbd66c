"""The runs whose results without ambient vapour (``k_v = 0``) are stored in
tests/data/kv0_reference.npz, written from the code before the vapour terms
existed (main at 27250a7) by ``PYTHONPATH=<a checkout of 27250a7> python
tests/kv0_reference.py`` and read by tests/test_vapour_levels.py to show that
``k_v = 0`` is the old arithmetic."""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data" / "kv0_reference.npz"
SHORT = ['run.duration="2 min"', 'run.output_times=["1 min"]']
# the exponential-mobility, flux-limited-surface material the references were made with (a preset then)
FITTED = ['material.diffusivity="4.68e-9 m^2/s"', "material.chi=0.6607", 'material.mobility_law="exponential"',
          "material.mobility_exponent=6.2", 'material.surface_permeance="4.92e-5 m/s"']
# (key, model, preset, overrides): every contact mode, both supports, the model forms (the
# Robin surface and the exponential mobility), level 2 at a coarse resolution
RUNS = [
    ("fv1d-seed-disc", "fv1d", "seed-disc", []),
    ("fv1d-seed-disc-puddle", "fv1d", "seed-disc", ['train.contact="puddle"']),
    ("fv1d-seed-cylinder", "fv1d", "seed-cylinder", []),
    ("fv1d-phadnis-film", "fv1d", "phadnis-film", []),
    ("fv1d-phadnis-cylinder", "fv1d", "phadnis-cylinder", []),
    ("fv1d-fitted-puddle", "fv1d", "seed-disc", FITTED + ['train.contact="puddle"']),
    ("fv1d-bath", "fv1d", "seed-disc", ['train.contact="bath"'] + SHORT),
    ("fv2d-seed-disc-puddle", "fv2d", "seed-disc", ['train.contact="puddle"', "numerics.resolution=0.5"] + SHORT),
    ("fv2d-phadnis-film", "fv2d", "phadnis-film", ["numerics.resolution=0.5"] + SHORT),
    ("fv2d-seed-cylinder", "fv2d", "seed-cylinder", ["numerics.resolution=0.5"] + SHORT),
    ("fv2d-fitted-puddle", "fv2d", "seed-disc", FITTED + ['train.contact="puddle"', "numerics.resolution=0.5"]
     + SHORT),
    ("fv2d-bath-free-side", "fv2d", "case-ii", ['train.contact="bath"', "numerics.resolution=0.5",
                                                 'run.duration="30 s"', 'run.output_times=["10 s"]']),
    ("fipy1d-seed-disc-puddle", "fipy1d", "seed-disc", ['train.contact="puddle"', 'run.duration="3 s"',
                                                        'run.output_times=["1 s"]', "numerics.resolution=0.5"]),
]
SERIES = ("times", "center_displacement", "max_displacement", "absorbed_volume", "puddle_volume")


def simulate(model: str, preset: str, overrides: list):
    from hierarchy.case import read_case  # noqa: PLC0415
    from reduced import fipy_twin, fv1d, fv2d  # noqa: PLC0415

    run = {"fv1d": fv1d.solve, "fv2d": fv2d.solve, "fipy1d": fipy_twin.solve}[model]
    return run(read_case(preset, overrides))


def main() -> None:
    arrays = {}
    for key, model, preset, overrides in RUNS:
        result = simulate(model, preset, overrides)
        for name in SERIES:
            arrays[f"{key}/{name}"] = np.asarray(getattr(result, name), dtype=np.float64)
        arrays[f"{key}/steps"] = np.array([result.steps])
        print(key, result.steps, len(result.times))
    np.savez_compressed(DATA, **arrays)


if __name__ == "__main__":
    main()
