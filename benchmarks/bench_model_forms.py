"""Cost of the model forms (docs/theory.md): fv1d and fv2d with the exponential
mobility law (beta = 3) and with a surface permeance (k_s = 2e-7 m/s) against
the default law, side by side in one process (timings on a shared machine are
noisy: the ratios are what counts; the issue asks for <= 1.5x).

    python benchmarks/bench_model_forms.py [--repeats 3] [--models fv1d,fv2d] [--cases seed-disc,seed-cylinder]
                                           [--contact continuous] [--resolution 1]

Prints one line per (model, case, option): the solver's wall time (compile
excluded, best of the repeats), its ratio to the default law, the steps and
the time per step with its ratio. The presets' own contact (continuous) has
the same events for every option; with ``--contact puddle`` the options change
the physics (a faster law empties the puddle more often, and every emptying
restarts the step size), so the run ratio there measures the physics too and
the per-step ratio is the cost of the law.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

OPTIONS = {
    "default": [],
    "beta=3": ['material.mobility_law="exponential"', "material.mobility_exponent=3"],
    "k_s=2e-7": ["material.surface_permeance=2e-7 m/s"],
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--models", default="fv1d,fv2d")
    parser.add_argument("--cases", default="seed-disc,seed-cylinder")
    parser.add_argument("--contact", default="continuous")
    parser.add_argument("--resolution", type=float, default=1.0,
                        help="numerics.resolution (fv1d runs take milliseconds at 1: use 8 for a measurable time)")
    args = parser.parse_args(argv)
    from hierarchy.case import read_case
    from reduced import fv1d, fv2d

    modules = {"fv1d": fv1d, "fv2d": fv2d}
    for model in args.models.split(","):
        module = modules[model]
        for name in args.cases.split(","):
            best, steps = {}, {}
            for _ in range(args.repeats):  # interleaved: the machine's load drifts alike for all three
                for option, overrides in OPTIONS.items():
                    result = module.solve(read_case(name, [f'train.contact="{args.contact}"',
                                                                  f"numerics.resolution={args.resolution:g}", *overrides]))
                    best[option] = min(best.get(option, float("inf")), result.wall_time_s)
                    steps[option] = result.steps
            per_step = {option: best[option] / max(steps[option], 1) for option in OPTIONS}
            for option in OPTIONS:
                print(f"{model:5s} {name:14s} {args.contact:10s} {option:9s} {best[option]:8.3f} s "
                      f"x{best[option] / best['default']:.2f}  steps {steps[option]:6d}  "
                      f"{per_step[option] * 1e6:8.1f} us/step x{per_step[option] / per_step['default']:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
