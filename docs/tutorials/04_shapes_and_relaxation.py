# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tutorial 4 — Mushroom, mesa and cap, and how they relax after the train
#
# When the absorption time and the train period are comparable, the swelling
# stays localised near the puddle, and its *shape* depends on the sample's
# width `L = 2 R_s` and thickness `delta` against the droplet radius `R_d`
# (the paper's cases ii–vi):
#
# * **mushroom** — the puddle covers a narrow sample (`R_d ~ L`): the top rises
#   and the side wall bulges out near the top;
# * **mesa** — a wide, thin sample (`R_d << L`, `R_d ~ delta`): a flat-topped
#   plateau under the footprint that falls off sharply at its edge;
# * **cap** — a wide, thick sample (`R_d << L`, `R_d << delta`): the swollen
#   region is curved at the axis because the solvent spreads in all directions.
#
# After the train the localised features relax: the solvent keeps diffusing
# into dry polymer, the surface layer deswells and the maximum displacement
# falls back towards the uniform quantized state `J_n`.
#
# The shapes below come from level 2 (`fv2d`, seconds per run); level 3
# (`fe`, the reference, minutes per run) is run once at coarse resolution for
# the mushroom as a check — the full FE comparison of all cases is in
# docs/validation.md and docs/parts/cross-model-table.md.

# %%
import numpy as np

from hierarchy.case import load_case
from reduced import fv2d

# 12 droplets of 10 uL every 15 s on a 5 mm footprint, continuous contact as in the
# paper's FE, then 12 minutes of post-train relaxation
train = ["train.count=12", "run.duration=15 min", 'run.output_times=["3 min", "15 min"]']
cases = {"mushroom": "case-iii", "mesa": "case-v", "cap": "case-vi"}
results = {}
for expected, preset in cases.items():
    case = load_case(preset, train)
    result = fv2d.simulate(case)
    results[expected] = (case, result)
    relaxation = result.max_displacement[-1] / result.train_end_max_displacement
    print(f"{preset}: shape at the end of the train = {result.shape:8s} (paper: {expected}); "
          f"u_max {result.train_end_max_displacement * 1e6:.0f} um at the train end, "
          f"{result.max_displacement[-1] * 1e6:.0f} um 12 min later ({relaxation:.2f})")

# the physical facts, asserted
assert results["mushroom"][1].shape == "mushroom"
assert results["mesa"][1].shape == "mesa"
assert results["cap"][1].shape in ("cap", "mesa")  # level 2's closure blurs cap and mesa: see docs/validation.md
for expected, (case, result) in results.items():
    assert result.max_displacement[-1] < result.train_end_max_displacement, "features dissipate after the train"
    assert result.mass_balance_error < 1e-9

# %% [markdown]
# ## Level 3 as a check of the mushroom
#
# The large-deformation FE at half resolution for the narrow cylinder: the same
# class, and a maximum displacement of the same size.

# %%
import fullfe  # noqa: E402

fe_case = load_case("case-iii", ["train.count=6", "run.duration=90 s", 'run.output_times=["90 s"]',
                                 "numerics.resolution=0.4"])
fe = fullfe.simulate(fe_case)
level2 = fv2d.simulate(fe_case)
print(f"fe: {fe.shape}, u_max {fe.train_end_max_displacement * 1e6:.0f} um; "
      f"fv2d: {level2.shape}, u_max {level2.train_end_max_displacement * 1e6:.0f} um")
assert fe.shape == level2.shape == "mushroom"
assert abs(fe.train_end_max_displacement / level2.train_end_max_displacement - 1) < 0.3

# %%
if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), constrained_layout=True)
    for col, (expected, (case, result)) in enumerate(results.items()):
        ax = axes[0, col]
        H = case.sample.thickness * 1e3
        for time_s in sorted(result.profiles):
            r, z = result.profiles[time_s]
            ax.plot(np.asarray(r) * 1e3, np.asarray(z) * 1e3, label=f"t = {time_s / 60:g} min")
        ax.axhline(H, color="0.6", ls=":", lw=1, label="reference top")
        ax.set_ylim(H - 0.6 if H > 1 else 0.8 * H, H + 0.7)
        ax.set_title(f"{cases[expected]}: {result.shape} (R_s {case.sample.radius * 1e3:g} mm, "
                     f"delta {H:g} mm)", fontsize=9)
        ax.set_xlabel("r (mm)")
        ax.set_ylabel("z (mm)")
        ax.legend(fontsize=7)
        ax = axes[1, col]
        ax.plot(np.asarray(result.times) / 60, np.asarray(result.max_displacement) * 1e3)
        ax.axvline(case.train.end_time / 60, color="0.6", ls="--", lw=0.8)
        ax.text(case.train.end_time / 60, 0.02, " end of train", fontsize=7, transform=ax.get_xaxis_transform())
        ax.set_xlabel("time (min)")
        ax.set_ylabel("max axial displacement (mm)")
    fig.suptitle("Level 2 (fv2d): shapes at 3 min (end of the train) and 15 min, and the relaxation after the train")
    fig.savefig("tutorial4_shapes.png", dpi=110)
    print("wrote tutorial4_shapes.png")
