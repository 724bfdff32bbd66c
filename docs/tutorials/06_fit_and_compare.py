# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tutorial 6 — Fitting `D` to uptake data, and a simulation against an image
#
# Two jobs an experimentalist does with dropswell:
#
# 1. **Calibrate.** Weigh a free PDMS sheet in a hexane bath at a few times
#    and fit the diffusivity `D` with `dropswell fit-diffusivity`. Because `D`
#    enters the model only through `D t / L^2`, one forward run gives the
#    whole family of curves, and the fit is a one-parameter least-squares
#    problem with a 95% interval from the Gauss–Newton covariance.
# 2. **Compare.** Extract the swollen profile from a backlit side view with
#    `dropswell profile` (Otsu's threshold, substrate baseline, symmetry
#    axis) and measure its distance to a simulation with `dropswell compare`.
#
# Here the "measurements" are synthetic: made by the model itself with a
# known `D` and noise, so we can check that the tools recover what went in.
# Everything below uses the Python API (`import dropswell as ds`); the same
# steps on the command line are `dropswell fit-diffusivity`, `dropswell run`,
# `dropswell profile` and `dropswell compare`.

# %%
from pathlib import Path

import numpy as np

import dropswell as ds
from dropswell.imaging import compare, profiles as imaging
from dropswell.calibration import uptake_fit

work = Path("tutorial6_files")
work.mkdir(exist_ok=True)

# %% [markdown]
# ## 1. Uptake of a 1 mm sheet, fitted
#
# The calibrated material (chi fitted to the measured `J_eq = 2.71`), a sheet
# of radius 12.5 mm and thickness 1 mm; the "true" `D` is 4e-9 m^2/s.

# %%
case = ds.load_case("seed-disc", material="pdms33-hexane-calibrated",
                    **{"sample.radius": "12.5 mm", "sample.thickness": "1 mm"})
D_true = 4.0e-9
family = uptake_fit.forward_family(case, "free-sheet", tau_max=30.0)  # covers D t / delta^2 = 14 at 1 h
times = np.array([30, 60, 120, 240, 480, 900, 1800, 3600.0])
rng = np.random.default_rng(7)
clean = family.volume(times, D_true)
measured = clean * (1 + 0.02 * rng.standard_normal(times.size))  # 2% weighing noise
data_file = work / "uptake.csv"
data_file.write_text("time_s,absorbed_volume_m3\n" + "".join(f"{t},{float(v)!r}\n" for t, v in zip(times, measured)))

data = uptake_fit.read_uptake(data_file, case.material)
fit = uptake_fit.fit_uptake(case, data, "free-sheet")
low, high = fit["ci95"]
print(f"D = {fit['D']:.3e} m^2/s, 95% interval [{low:.3e}, {high:.3e}] (true {D_true:.1e})")
assert low <= D_true <= high, "the interval covers the true D"
assert abs(fit["D"] / D_true - 1) < 0.05

# %% [markdown]
# ## 2. A simulated experiment against a backlit image
#
# We run the disc experiment (case v) with level 2, render a backlit side view
# of its swollen profile at 3 min as a camera would see it (blur and noise),
# extract the profile again from the image, and compare it with (a) the same
# run and (b) a run with a 40% larger `D`. The tools should find (a) within a
# couple of pixels and (b) clearly off. A callback reports the runs' progress
# (it could also store values, or stop a run early by returning False).

# %%
disc = {"train.count": 12, "run.duration": "3 min", "run.output_times": ["3 min"]}
seen = []
run = ds.simulate(ds.load_case("seed-disc", **disc), model="fv2d", callback=seen.append)
run_fast = ds.simulate(ds.load_case("seed-disc", **disc, **{"material.diffusivity": "8.5e-9 m^2/s"}), model="fv2d")
print(f"the callback saw {len(seen)} states, the last at t = {seen[-1].time:g} s: {dict(seen[-1].values)}")

r_model, z_model = run.profiles[180.0]
pixel = 20e-6  # 20 um per pixel
image = imaging.render_backlit(r_model, z_model, pixel, (160, 1400), blur_px=1.5, noise=0.03)
extracted = imaging.extract_profile(image, pixel)


def rms_distance(result):
    r_line, z_line, _ = compare.model_profile_at(result.profiles, 180.0)
    return float(np.sqrt(np.mean(compare.distance_to_polyline(r_line, z_line, extracted.r_m, extracted.z_m) ** 2)))


rms_same, rms_other = rms_distance(run), rms_distance(run_fast)
print(f"RMS distance to the run it came from: {rms_same * 1e6:.1f} um ({rms_same / pixel:.2f} px); "
      f"to the run with D = 8.5e-9: {rms_other * 1e6:.1f} um")
assert rms_same < 2 * pixel, "profile extraction is good to about a pixel"
assert rms_other > 3 * rms_same, "a 40% change of D is visible in the profile"

# %%
if __name__ == "__main__":
    from matplotlib.figure import Figure  # a figure without pyplot: works in any backend

    fig = Figure(figsize=(12, 4), layout="constrained")
    ax_fit, ax_profile = fig.subplots(1, 2)
    t_fine = np.geomspace(10, 4000, 200)
    ax_fit.plot(times / 60, measured * 1e9, "ko", label="synthetic measurement (2% noise)")
    ax_fit.plot(t_fine / 60, family.volume(t_fine, fit["D"]) * 1e9, label=f"fit: D = {fit['D']:.2e} m²/s")
    ax_fit.fill_between(t_fine / 60, family.volume(t_fine, low) * 1e9, family.volume(t_fine, high) * 1e9, alpha=0.3,
                        label="95% interval of D")
    ax_fit.set_xscale("log")
    ax_fit.set_xlabel("time (min)")
    ax_fit.set_ylabel("absorbed volume (uL)")
    ax_fit.set_title("Free 1 mm sheet in hexane (calibrated material)")
    ax_fit.legend(fontsize=8)
    ds.plot.profiles(run, ax=ax_profile, reference=False)
    ds.plot.profiles(run_fast, ax=ax_profile, reference=False)
    ax_profile.plot(extracted.r_m * 1e3, extracted.z_m * 1e3, "k.", ms=2, label="extracted from the image")
    ax_profile.set_ylim(0.8, 1.5)
    ax_profile.legend(["fv2d, D = 6.1e-9 (rendered as the image)", "fv2d, D = 8.5e-9", "extracted from the image"],
                      fontsize=8)
    ax_profile.set_title(f"Disc at 3 min: RMS {rms_same * 1e6:.0f} um vs {rms_other * 1e6:.0f} um")
    fig.savefig("tutorial6_fit_and_compare.png", dpi=110)
    print("wrote tutorial6_fit_and_compare.png")
