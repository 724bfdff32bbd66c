# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tutorial 8 — When does the swollen skin crease?
#
# A layer swelling on dry elastomer cannot expand sideways: the dry material
# holds its lateral stretch, so it swells only in thickness. An incompressible
# neo-Hookean surface creases when the ratio of its stretch normal to the
# surface to its most compressed in-plane stretch reaches **2.4** (Hong, Zhao
# & Suo 2009), whatever the stretch along the crease line. The models follow
# the smooth state; `hierarchy.crease` tells when and where that state reaches
# the threshold (docs/theory.md, "Crease onset of the swollen skin").
#
# For the laterally constrained layer, `F = diag(l0, l0, J/l0^2)`, the ratio is
# `J / l0^3`: the skin creases once its swelling passes `2.4 J0`. We compare the
# closed form with what level 1 evaluates on its top face, for both material
# presets.

# %%
import numpy as np
from matplotlib.figure import Figure

from hierarchy import crease
from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling
from reduced import fv1d

for preset in ("pdms33-hexane", "pdms33-hexane-calibrated"):
    material = read_case("seed-disc", [f"material.preset={preset}"]).material
    J_s = equilibrium_swelling(material, "lateral")  # the wet, laterally constrained surface
    ratio = crease.constrained_layer_ratio(J_s, material.reference_stretch)
    print(f"{preset:26s}: constrained surface J = {J_s:.4f}, ratio J/l0^3 = {ratio:.4f}, "
          f"margin {crease.crease_margin(ratio):+.2%}")
print(f"threshold: {crease.CREASE_RATIO} (plane-strain compressive strain {crease.plane_strain_critical_strain():.4f}); "
      f"Biot's linear instability: {crease.BIOT_RATIO:.3f} (stretch {crease.BIOT_STRETCH:.4f})")

# %% [markdown]
# The published material's surface jumps to `J = 3.84` at wetting: far past
# the threshold (and past Biot's wrinkling threshold too). The calibrated
# material's reaches `J = 2.389`, a ratio of 2.382: 0.75 % short.
#
# ## Level 1 on the film: when the first droplets crease the surface
#
# With a step wetting the published surface creases at the first droplet's
# arrival. A wetting ramp (here 0.2 s) makes the onset a time we can check:
# the surface `J` grows linearly from `J0` to `J_s` over the ramp, so the
# ratio reaches 2.4 at the fraction `(2.4 J0 - J0) / (J_s - J0)` of it. The
# pulsed droplets of the experiment (`phadnis-film`, puddle contact) then let
# the surface dry between droplets: is the crease temporary?

# %%
runs = {}
for preset in ("pdms33-hexane", "pdms33-hexane-calibrated"):
    case = read_case("phadnis-film", [f"material.preset={preset}", "numerics.wet_ramp_time=0.2 s",
                                      "train.count=4", "run.duration=60 s", "run.output_times=[]"])
    result = fv1d.solve(case)
    runs[preset] = (case, result)
    events = result.crease_events()
    print(f"{preset:26s}: onset {events['onset_s']}, creased intervals {events['intervals_s']}, "
          f"largest margin {events['max_margin']:+.2%}")

case, result = runs["pdms33-hexane"]
J0, J_s = case.material.reference_swelling, result.diagnostics["surface_swelling_J"]
fraction = (crease.CREASE_RATIO * case.material.reference_stretch ** 3 - J0) / (J_s - J0)
onset = result.crease_events()["onset_s"]
print(f"closed form: onset at {fraction:.4f} of the ramp = {0.2 * fraction:.5f} s; level 1: {onset:.5f} s")
assert abs(onset - 0.2 * fraction) < 1e-9
intervals = result.crease_events()["intervals_s"]
assert intervals[0][1] is not None, "the first crease closes while the surface dries"
calibrated = runs["pdms33-hexane-calibrated"][1].crease_events()
assert calibrated["onset_s"] is None and abs(calibrated["max_margin"] - (-0.0075)) < 1e-4

# %% [markdown]
# The first droplet creases the published film at once; when its puddle is
# used up the surface dries, solvent diffuses into the film and the surface
# ratio falls back below 2.4: the crease closes, until the next droplet wets
# the surface again. The calibrated film never reaches the threshold at level
# 1. Levels 2 and 3 evaluate the same criterion with the lateral stretches of
# their own mechanics (`dropswell run phadnis-film --model fv2d`, `--model fe`:
# `summary.json["crease_onset_s"]`, `timeseries.csv`'s `crease_margin`).

# %%
fig = Figure(figsize=(7.5, 3.4), layout="constrained")
ax = fig.subplots()
for preset, (case, result) in runs.items():
    ax.plot(result.times, result.crease_margin, label=preset)
ax.axhline(0.0, color="black", lw=0.8)
for t in case.train.arrival_times:
    ax.axvline(t, color="#999999", lw=0.6, ls=":")
ax.set_xlabel("time (s)")
ax.set_ylabel("crease margin  ratio / 2.4 - 1")
ax.set_title("phadnis-film, level 1: the top face against the crease criterion (dotted: arrivals)", fontsize=9)
ax.legend(fontsize=8)
fig.savefig("crease_margin.png", dpi=110)
print("wrote crease_margin.png;", "max margin", {k: round(float(np.max(r.crease_margin)), 4) for k, (c, r) in runs.items()})
