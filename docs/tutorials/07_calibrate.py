# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tutorial 7 — Calibrating two parameters against observations of different kinds
#
# `dropswell calibrate OBS.toml --vary ...` fits material parameters to
# measurements of *different* kinds at once: here a free-swelling `J_eq`
# (closed form), the time the first droplet's puddle takes to disappear, and
# the stretch of a 1 mm disc after 3 minutes of continuous contact (both from
# level 1, `fv1d`). It reports 95 % intervals twice — from the Jacobian
# (linearised) and from the profile likelihood (the other parameters
# re-fitted at each point) — with the correlation, every observation's
# normalised residual and chi-square.
#
# The "measurements" are synthetic and made by an *independent* solver: level
# 1 at four times the mesh and a 100x tighter time tolerance than the forward
# model. So the recovery below tests the method, not the model against itself.

# %%
import json
import shutil
import textwrap
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

from dropswell.calibration.forward import evaluate
from dropswell.calibration.observations import load_observations, predict
import dropswell as ds
from dropswell.cli import main

TRUTH = {"material.diffusivity": 3.0e-9, "material.chi": 0.62}
FINE = ["numerics.resolution=4", "numerics.time_tolerance=1e-6"]
PUDDLE = '["train.contact=puddle", "train.count=1", "run.duration=40 s", "run.output_times=[\\"40 s\\"]"]'
DISC = '["run.duration=3 min", "run.output_times=[\\"3 min\\"]"]'

# %% [markdown]
# ## The observation file
#
# One `[[observation]]` table per measurement: a case (preset or file), `--set`
# overrides, the model, the quantity (and its time), the value, one standard
# deviation and its unit. We write it with placeholder values, then fill in the
# fine solver's numbers at the true parameters.

# %%
TEMPLATE = f"""
[[observation]]
name = "free-swelling J_eq"
case = "seed-disc"
model = "level0"
quantity = "J_eq_free"
value = {{J}}
sigma = 0.05

[[observation]]
name = "first-droplet absorption time"
case = "seed-disc"
set = {PUDDLE}
model = "fv1d"
quantity = "first_absorption_time"
value = {{t}}
sigma = 0.5
unit = "s"

[[observation]]
name = "disc stretch at 3 min"
case = "seed-disc"
set = {DISC}
model = "fv1d"
quantity = "max_stretch"
time = "3 min"
value = {{s}}
sigma = 0.01
"""
path = Path("observations.toml")
path.write_text(TEMPLATE.format(J=2.0, t=1.0, s=1.0))
truth = [f"{k}={v!r}" for k, v in TRUTH.items()]
values = []
for obs in load_observations(path):
    case = ds.load_case(obs.case_source, overrides=list(obs.overrides) + FINE + truth)
    values.append(predict(obs, case, None if obs.model == "level0" else evaluate(case, obs.model))[0])
path.write_text(TEMPLATE.format(J=values[0], t=values[1], s=values[2]))
print(textwrap.indent(path.read_text().strip()[:400], "  ") + "\n  ...")
print("fine-solver values:", [f"{v:.5g}" for v in values])

# %% [markdown]
# ## The fit
#
# `D` is fitted in ln (a scale parameter), `chi` linearly, within the bounds
# given after `=`. Forward runs are kept in `calibrate-out/points` under their
# content hash, so running the same command again reuses every run.

# %%
out = StringIO()
with redirect_stdout(out):
    status = main(["calibrate", str(path), "--vary", "material.diffusivity=1e-10:1e-7,material.chi=0:1.2",
                   "--out", "calibrate-out", "--json"])
assert status == 0
result = json.loads(out.getvalue())
for name, p in result["parameters"].items():
    print(f"{name}: {p['value']:.4g}, 95 % Jacobian {p['ci95'][0]:.4g} .. {p['ci95'][1]:.4g}, "
          f"profile {p['ci95_profile'][0]:.4g} .. {p['ci95_profile'][1]:.4g} (truth {TRUTH[name]:.4g})")
for row in result["observations"]:
    print(f"  {row['name']}: measured {row['value']:.4g}, fitted {row['fitted']:.4g}, residual {row['residual']:+.2f}")
print("chi-square", round(result["chi_square"], 3), "status", result["status"])
print("correlation D/chi", round(result["correlation"]["material.diffusivity"]["material.chi"], 3))

# %% [markdown]
# Both intervals contain the truth. They nearly agree because the problem is
# close to linear in (ln D, chi) over the interval; the profile curves
# (`calibrate_profiles.png`) are near-parabolas crossing 3.84 at the ends.
# The absorption time fixes `D` to a few per cent given `chi`; `J_eq` fixes
# `chi`. The residuals are small because the data are noise-free: what is
# left is the forward model's discretisation error, well inside the sigmas.

# %%
assert result["status"] == "ok"
for name, p in result["parameters"].items():
    assert p["ci95"][0] < TRUTH[name] < p["ci95"][1]
    assert p["ci95_profile"][0] < TRUTH[name] < p["ci95_profile"][1]
assert result["chi_square"] < 1.0  # noise-free data: only the mesh difference remains

for figure in ("calibrate_fit.png", "calibrate_profiles.png"):
    shutil.copy(Path("calibrate-out") / figure, figure)
print("figures:", "calibrate_fit.png", "calibrate_profiles.png")
