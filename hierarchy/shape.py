"""Shape class of a swollen top surface: ``mushroom | mesa | cap | uniform``.

One rule for every level, applied to the current coordinates of the top
surface (axis to edge) and the side wall (top to bottom), both measured in the
reference frame's axes (``r`` from the axis, ``z`` from the bottom).

The paper (section "Localized swelling deformations") distinguishes

* *mushroom* (cases ii, iii): the sides bulge outwards near the top, the
  swollen region spans the sample's width;
* *mesa* (iv, v): swelling localised under the footprint with a flat top —
  "the deformation is flat for most part of the swollen region";
* *cap* (vi): localised, but "the swollen region is curvilinear", i.e. curved
  at the axis.

Rule (thresholds chosen on that description and documented in docs/theory.md):

1. ``u_max`` = largest axial displacement of the top. If the top is flat to
   within ``uniform_tolerance`` of ``u_max`` and the side wall does not bulge
   more near the top than at the bottom (by more than that tolerance times
   ``u_max``): **uniform**.
2. ``bulge`` = outward radial displacement of the side wall near the top minus
   that at the bottom. If the swollen region spans the width (the radius where
   the top's displacement has fallen to half its axis value is at least
   ``SPAN_FRACTION`` of the top's outer radius: "R_d ~ L") and
   ``bulge > mushroom_bulge * u_max``: **mushroom**. A localised swelling in a
   wide sample also pushes the side wall out elastically (the FE shows 0.3
   ``u_max`` in case vi), which is not a mushroom; and the FE's mushroom has a
   domed top whose corner is pulled out and down, so the displacement at the
   corner itself is no measure of the span.
3. Otherwise the swelling is localised. ``plateau`` = radius out to which the
   top stays within ``plateau_drop`` (5%) of its axis value, relative to the
   radius where the displacement has fallen to half of it. Flat (``plateau >=
   mesa_plateau``): **mesa**; curved at the axis: **cap**.
"""

from __future__ import annotations

import numpy as np

UNIFORM_TOLERANCE = 0.05
MUSHROOM_BULGE = 0.25
SPAN_FRACTION = 0.6  # FE mushroom (case iii): 0.75; localised mesa/cap (a / R_s = 0.4): 0.4-0.5
PLATEAU_DROP = 0.05
MESA_PLATEAU = 0.5


def classify_shape(
    top_r: np.ndarray,
    top_z: np.ndarray,
    side_r: np.ndarray,
    side_z: np.ndarray,
    sample_radius: float,
    thickness: float,
) -> str:
    """Shape class from the deformed top surface and side wall.

    ``top_r, top_z``: current coordinates of the top surface, ordered from the
    axis outwards. ``side_r, side_z``: the side wall, ordered from top to
    bottom (may be empty for models without a side wall).
    """
    top_r = np.asarray(top_r, dtype=float)
    u_top = np.asarray(top_z, dtype=float) - thickness
    u_max = float(np.max(u_top))
    if not u_max > 0:
        return "uniform"
    side_r = np.asarray(side_r, dtype=float)
    bulge = 0.0
    if side_r.size >= 2:
        radial = side_r - sample_radius
        bulge = float(np.max(radial[: max(1, side_r.size // 3)]) - radial[-1])
    flat = (u_max - float(np.min(u_top))) <= UNIFORM_TOLERANCE * u_max
    if flat and abs(bulge) <= MUSHROOM_BULGE * u_max:
        return "uniform"
    u_axis = u_top[0]
    half = np.nonzero(u_top < 0.5 * max(u_axis, 0.0))[0] if u_axis > 0 else np.array([0])
    r_half = top_r[half[0]] if half.size else top_r[-1]
    spans_width = r_half >= SPAN_FRACTION * top_r[-1]
    if spans_width and bulge > MUSHROOM_BULGE * u_max:
        return "mushroom"
    if not u_axis > 0:
        return "cap"
    drop = np.nonzero(u_top < (1.0 - PLATEAU_DROP) * u_axis)[0]
    r_plateau = top_r[drop[0]] if drop.size else top_r[-1]
    return "mesa" if r_plateau >= MESA_PLATEAU * r_half else "cap"
