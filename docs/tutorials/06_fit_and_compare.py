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

# %%
import json
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

import numpy as np

from dropswell.cli import main
from dropswell.calibration import forward_family
from hierarchy.case import load_case


def dropswell(*args):
    """Run a dropswell command in this process and return its JSON result."""
    buffer = StringIO()
    with redirect_stdout(buffer):
        code = main([*args, "--json"])
    assert code == 0, f"dropswell {' '.join(args)} exited {code}"
    return json.loads(buffer.getvalue())


work = Path("tutorial6_files")
work.mkdir(exist_ok=True)

# %% [markdown]
# ## 1. Uptake of a 1 mm sheet, fitted
#
# The calibrated material (chi fitted to the measured `J_eq = 2.71`), a sheet
# of radius 12.5 mm and thickness 1 mm; the "true" `D` is 4e-9 m^2/s.

# %%
sheet = ["material.preset=pdms33-hexane-calibrated", "sample.radius=12.5 mm", "sample.thickness=1 mm"]
case = load_case("seed-disc", sheet)
D_true = 4.0e-9
family = forward_family(case, "free-sheet", tau_max=30.0)  # covers D t / delta^2 = 14 at 1 h
times = np.array([30, 60, 120, 240, 480, 900, 1800, 3600.0])
rng = np.random.default_rng(7)
clean = family.volume(times, D_true)
measured = clean * (1 + 0.02 * rng.standard_normal(times.size))  # 2% weighing noise
data = work / "uptake.csv"
data.write_text("time_s,absorbed_volume_m3\n" + "".join(f"{t},{float(v)!r}\n" for t, v in zip(times, measured)))

fit = dropswell("fit-diffusivity", "seed-disc", str(data), *sum((["--set", s] for s in sheet), []),
                "--geometry", "free-sheet", "--figure", str(work / "fit.png"))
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
# couple of pixels and (b) clearly off.

# %%
from dropswell.imaging import render_backlit  # noqa: E402

disc = ["train.count=12", "run.duration=3 min", 'run.output_times=["3 min"]']
dropswell("run", "seed-disc", "--model", "fv2d", "--out", str(work / "run"), "--quiet", *sum((["--set", s] for s in disc), []))
dropswell("run", "seed-disc", "--model", "fv2d", "--out", str(work / "run-fastD"), "--quiet",
          *sum((["--set", s] for s in disc + ["material.diffusivity=8.5e-9 m^2/s"]), []))

rows = np.genfromtxt(work / "run" / "profiles.csv", delimiter=",", names=True)
pixel = 20e-6  # 20 um per pixel
image = render_backlit(rows["r_m"], rows["z_m"], pixel, (160, 1400), blur_px=1.5, noise=0.03)
import imageio.v3 as iio  # noqa: E402

iio.imwrite(work / "disc_180s.png", (np.clip(image, 0, 1) * 255).astype(np.uint8))
extracted = work / "extracted.csv"
dropswell("profile", str(work / "disc_180s.png"), "--pixel-size", "20 um", "--out", str(extracted),
          "--overlay-dir", str(work / "overlays"))
same = dropswell("compare", str(extracted), str(work / "run"), "--figure-dir", str(work / "compare-same"))
other = dropswell("compare", str(extracted), str(work / "run-fastD"), "--figure-dir", str(work / "compare-fastD"))
rms_same = same["times"][0]["rms_m"]
rms_other = other["times"][0]["rms_m"]
print(f"RMS distance to the run it came from: {rms_same * 1e6:.1f} um ({rms_same / pixel:.2f} px); "
      f"to the run with D = 8.5e-9: {rms_other * 1e6:.1f} um")
assert rms_same < 2 * pixel, "profile extraction is good to about a pixel"
assert rms_other > 3 * rms_same, "a 40% change of D is visible in the profile"

# %%
if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    ax = axes[0]
    t_fine = np.geomspace(10, 4000, 200)
    ax.plot(times / 60, measured * 1e9, "ko", label="synthetic measurement (2% noise)")
    ax.plot(t_fine / 60, family.volume(t_fine, fit["D"]) * 1e9, label=f"fit: D = {fit['D']:.2e} m²/s")
    ax.fill_between(t_fine / 60, family.volume(t_fine, low) * 1e9, family.volume(t_fine, high) * 1e9, alpha=0.3,
                    label="95% interval of D")
    ax.set_xscale("log")
    ax.set_xlabel("time (min)")
    ax.set_ylabel("absorbed volume (uL)")
    ax.set_title("Free 1 mm sheet in hexane (calibrated material)")
    ax.legend(fontsize=8)
    ax = axes[1]
    ex = np.genfromtxt(extracted, delimiter=",", names=True)
    fast = np.genfromtxt(work / "run-fastD" / "profiles.csv", delimiter=",", names=True)
    ax.plot(rows["r_m"] * 1e3, rows["z_m"] * 1e3, label="fv2d, D = 6.1e-9 (rendered as the image)")
    ax.plot(fast["r_m"] * 1e3, fast["z_m"] * 1e3, label="fv2d, D = 8.5e-9")
    ax.plot(ex["r_m"] * 1e3, ex["z_m"] * 1e3, "k.", ms=2, label="extracted from the image")
    ax.set_ylim(0.8, 1.5)
    ax.set_xlabel("r (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"Disc at 3 min: RMS {rms_same * 1e6:.0f} um vs {rms_other * 1e6:.0f} um")
    ax.legend(fontsize=8)
    fig.savefig("tutorial6_fit_and_compare.png", dpi=110)
    print("wrote tutorial6_fit_and_compare.png")
