"""The figure of docs/theory.md, "Model forms": seed-disc maximum stretch at
7 min and first-droplet absorption time against beta and against k_s (level 2,
fv2d, calibrated material), from a small sweep.

    python benchmarks/model_forms_figure.py [--out docs/figures/model_forms.png]

Stretch: ``1 + u_max / delta`` at the end of the preset's 7 min run
(continuous contact, as the report's statement); first-droplet time: the
instant the first puddle empties (puddle contact, one droplet). The numbers
are printed and written next to the figure as JSON (``*.json``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BETAS = [0.0, 1.0, 2.0, 3.0, 4.0]
PERMEANCES = [math.inf, 1e-4, 2e-5, 5e-6, 2e-6]
BASE = ['material.preset="pdms33-hexane-calibrated"']


def first_emptying(result) -> float:
    wet = np.asarray(result.wet, dtype=bool)
    drop = np.nonzero(wet[:-1] & ~wet[1:])[0]
    return float(result.times[drop[0] + 1]) if drop.size else math.nan


def point(overrides):
    from hierarchy.case import read_case
    from reduced import fv2d

    run = fv2d.solve(read_case("seed-disc", BASE + overrides))
    stretch = 1.0 + run.max_displacement[-1] / run.case.sample.thickness
    first = fv2d.solve(read_case("seed-disc", BASE + overrides + [
        'train.contact="puddle"', "train.count=1", 'run.duration="400 s"', "run.output_times=[]"]))
    return float(stretch), first_emptying(first)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "figures" / "model_forms.png"))
    args = parser.parse_args(argv)
    from dropswell.run.safe_io import write_json

    rows = []
    for beta in BETAS:
        law = [] if beta == 0 else ['material.mobility_law="exponential"', f"material.mobility_exponent={beta:g}"]
        rows.append({"beta": beta, "k_s": math.inf, **dict(zip(("stretch", "first_droplet_s"), point(law)))})
        print(rows[-1], flush=True)
    for ks in PERMEANCES[1:]:
        rows.append({"beta": 0.0, "k_s": ks, **dict(zip(("stretch", "first_droplet_s"),
                                                        point([f"material.surface_permeance={ks:g}"])))})
        print(rows[-1], flush=True)
    out = Path(args.out)
    write_json(out.with_suffix(".json"), {"rows": rows, "model": "fv2d", "case": "seed-disc", "material": BASE[0]})
    import matplotlib
    from matplotlib.figure import Figure

    del matplotlib
    fig = Figure(figsize=(8, 3.2))
    ax1, ax2 = fig.subplots(1, 2)
    b = [r for r in rows if math.isinf(r["k_s"])]
    k = [r for r in rows if r["beta"] == 0.0]
    for ax, xs, sel, label, logx in ((ax1, [r["beta"] for r in b], b, "beta (exponential mobility)", False),
                                     (ax2, [r["k_s"] if math.isfinite(r["k_s"]) else 1e-3 for r in k], k,
                                      "k_s (m/s; rightmost point: drained)", True)):
        ax.plot(xs, [r["stretch"] for r in sel], "o-", color="C0")
        ax.set_xlabel(label)
        ax.set_ylabel("max stretch at 7 min", color="C0")
        ax.axhspan(1.4, 1.6, color="C0", alpha=0.1)
        twin = ax.twinx()
        twin.plot(xs, [r["first_droplet_s"] for r in sel], "s--", color="C3")
        twin.axhspan(12, 15, color="C3", alpha=0.1)
        twin.set_ylabel("first-droplet time (s)", color="C3")
        if logx:
            ax.set_xscale("log")
    fig.suptitle("seed-disc, calibrated material, fv2d (bands: measured 1.5 +/- 0.1 and 12-15 s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
