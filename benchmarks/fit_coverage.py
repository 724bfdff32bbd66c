"""Coverage of ``dropswell fit-diffusivity``'s 95 % interval on data from an
independent converged solver (issue 14, defect 8; results in
docs/parts/calibration.md, "Coverage on independent data").

Data (``uptake_fit.converged_uptake``): bonded film from ``reduced.fv1d`` at 8x the cells and a time tolerance
of 1e-9 (the fit's family runs 0.5x .. 8x and 8e-4 .. 3e-6); free sheet and
sphere from ``reduced.bath_uptake`` at 2.7x the cells and 3x the steps per
decade (160 cells, 120 steps per decade, first step 1e-10 diffusion times;
the fit's family: 30 .. 120 cells, 20 .. 80 steps per decade), one run per
geometry at D = 1, L = 1 with output times exactly at the data's tau (scale
invariance), so no interpolation enters the data. Noise: Gaussian, additive,
a fixed fraction of V_eq. Each draw goes through ``uptake_fit.fit_uptake``
with its defaults (refinement and the added discretisation error); identical
forward runs are computed once (memoised: the same arguments give the same
family).

    python benchmarks/fit_coverage.py [--draws 10] [--out benchmarks/fit_coverage.json]
"""

from __future__ import annotations

import argparse
import functools
import math
import time

import numpy as np

from dropswell.calibration import uptake_fit as cal
from hierarchy.case import read_case

GEOMETRIES = {  # times (s), noise as a fraction of V_eq
    "bonded-film": (np.geomspace(5.0, 600.0, 20), 0.001),
    "free-sheet": (np.geomspace(5.0, 600.0, 20), 0.001),
    "sphere": (np.geomspace(30.0, 6000.0, 20), 0.001),
}
D_VALUES = (2.0e-9, 8.0e-9)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=7, help="noisy draws per geometry and D")
    parser.add_argument("--seed", type=int, default=14)
    parser.add_argument("--out", default=None, help="JSON with every draw")
    args = parser.parse_args(argv)
    case = read_case("seed-disc", ['sample.thickness="0.5 mm"', 'sample.radius="5 mm"'])
    original = cal.forward_family
    cal.forward_family = functools.lru_cache(maxsize=None)(original)  # same arguments, same run

    rng = np.random.default_rng(args.seed)
    rows, hits, total = [], 0, 0
    for geometry, (times, noise) in GEOMETRIES.items():
        for D in D_VALUES:
            start = time.perf_counter()
            clean = cal.converged_uptake(case, geometry, D, times)
            reference_s = time.perf_counter() - start
            volume_eq, _ = cal._equilibrium_volume(case, case.material, geometry)
            covered, half_widths, errors, statistical, levels = 0, [], [], [], []
            for _ in range(args.draws):
                noisy = clean + noise * volume_eq * rng.standard_normal(times.size)
                result = cal.fit_uptake(case, cal.UptakeData(times, noisy, "absorbed_volume_m3", "-"), geometry)
                inside = result["status"] == "ok" and result["ci95"][0] < D < result["ci95"][1]
                covered += inside
                covered_statistical = result["ci95_statistical"][0] < D < result["ci95_statistical"][1]
                statistical.append(bool(covered_statistical))
                half_widths.append(result["ln_D_half_width"])
                errors.append(result.get("ln_D_discretisation_error", math.nan))
                levels.append(len(result["forward_resolutions"]) - 2)  # refinements used
            # the forward model's own error at the resolution the draws used: the fit of the noise-free data
            level = int(np.median(levels))
            exact = cal.fit_uptake(case, cal.UptakeData(times, clean, "absorbed_volume_m3", "-"), geometry,
                                   max_refinement=level)
            bias = exact["ln_D"] - math.log(D)
            hits, total = hits + covered, total + args.draws
            row = {"geometry": geometry, "D": D, "draws": args.draws, "covered": covered,
                   "covered_without_discretisation_term": int(sum(statistical)), "refinements": levels,
                   "forward_bias_ln_D": bias, "median_half_width_ln_D": float(np.median(half_widths)),
                   "median_estimated_discretisation_error_ln_D": float(np.median(errors)),
                   "bias_over_half_width": abs(bias) / float(np.median(half_widths)),
                   "forward_resolution": exact["forward_resolution"], "reference_s": reference_s}
            rows.append(row)
            print(f"{geometry:12s} D={D:.1e}: {covered}/{args.draws} covered ({sum(statistical)} by the statistical "
                  f"part alone), refinements {levels}; bias {bias:+.2e} in ln D, "
                  f"half-width {row['median_half_width_ln_D']:.2e} (ratio {row['bias_over_half_width']:.2f}), "
                  f"estimated error {row['median_estimated_discretisation_error_ln_D']:.2e}; "
                  f"resolution {exact['forward_resolution']}", flush=True)
    rate = hits / total
    sd = math.sqrt(0.95 * 0.05 / total)
    print(f"coverage {hits}/{total} = {rate:.3f} (binomial sd at 0.95: {sd:.3f})")
    cal.forward_family = original
    if args.out:
        from dropswell.run.safe_io import write_json

        write_json(args.out, {"draws": total, "covered": hits, "coverage": rate, "rows": rows})
    return rate


if __name__ == "__main__":
    main()
