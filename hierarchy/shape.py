"""Shape class of a swollen top surface: ``mushroom | mesa | cap | uniform``.

One rule for every level, applied to the current coordinates of the top
surface (axis to edge) and the side wall (top to bottom), both measured in the
reference frame's axes (``r`` from the axis, ``z`` from the bottom). The rule
and the reasons for its numbers are in docs/theory.md ("Shape classes"); the
labelled level-3 gallery that it must reproduce is ``tests/data/shapes``
(``benchmarks/shape_gallery.py``, docs/parts/shapes.md).

The paper (section "Localized swelling deformations", Fig. 5) distinguishes

* *uniform* (case i, and the quasi-uniform limits of the temporal regimes): the
  sample swells nearly homogeneously, a flat top and a straight side;
* *mushroom* (cases ii, iii): "a spherical cap in the center of the sample,
  while the sides of the cylinder swell outwards radially": the swollen region
  spans the sample's width and is wider at the top than its stem;
* *mesa* (iv, v): swelling localised under the footprint with a flat top —
  "the deformation is flat for most part of the swollen region";
* *cap* (vi): localised, but "the swollen region is curvilinear": "the subtle
  difference between the cap and the mesa ... the curvature of the swollen
  front at the axis of symmetry".

Measures (``u(r)`` = axial displacement of the top, ``u_max`` its maximum,
``H`` the thickness, ``R_top`` the top's current outer radius):

* ``bulge``: outward radial displacement of the side wall in its top third
  minus that at the bottom (how much wider the top is than the stem);
* ``interior_relief``: ``(max u - min u) / max u`` over the top without an
  edge layer of ``EDGE_LAYER`` thicknesses at the rim (a free edge disturbs a
  film only within a few thicknesses, Saint-Venant); when that layer would
  take more than half the top (thick samples) the whole top is used;
* ``r_half``: radius where ``u`` has fallen to half its axis value;
  ``r_plateau``: radius where it has fallen by ``PLATEAU_DROP`` (5%);
  ``flatness = r_plateau / r_half``.

Rule:

1. **uniform** if ``interior_relief <= UNIFORM_TOLERANCE`` and
   ``|bulge| <= UNIFORM_BULGE * min(H, R_s)``: the side's bulge is compared
   with the sample's smaller dimension (the thickness of a film), not with
   ``u_max``: a fully wetted 0.09 mm film swells by 0.09 mm and its rim bulges
   by 0.02 mm early in the train (0.3 ``u_max``, invisible on a 10 mm wide
   sample), which the old comparison with ``u_max`` called a mushroom.
2. **mushroom** if the swollen region spans the width (``r_half >=
   SPAN_FRACTION R_top``) and ``bulge > MUSHROOM_BULGE * u_max``.
3. Otherwise localised: **mesa** if ``flatness >= MESA_PLATEAU``, **cap** if
   the top is curved at the axis (``flatness`` below it, or the axis not
   raised at all).

``MESA_PLATEAU`` = 0.5 is the paper's mesa quantified: "flat for most part of
the swollen region" = the plateau covers more than half of the swollen
region's radius. It separates the two kinds of tops the paper contrasts: in
the family ``u = u0 (1 - (r/w)^n)``, ``flatness = 0.1^(1/n)`` is 0.32 for a
parabola (``n = 2``, non-zero curvature at the axis: a cap; a Gaussian gives
0.27, a spherical segment 0.36) and 0.56 for ``n = 4`` (zero curvature at the
axis). ``EDGE_LAYER`` = 5: the rim disturbance of the FE film (bump and
drop) is confined to ~3 thicknesses of the edge. ``UNIFORM_BULGE`` = 0.5: a
side wall that leans out by half the film's thickness over its height (~27
degrees) is the least that reads as an overhang; the FE film reaches 0.27
while still swelling and 0 at saturation (level 2's film on the regime map:
0.36), the FE mushrooms bulge by
0.25-1.5 ``u_max`` on samples whose ``min(H, R_s)`` is 4-5 mm, and their tops
are not flat (relief > 5%), so neither test alone decides them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHAPES = ("mushroom", "mesa", "cap", "uniform")

UNIFORM_TOLERANCE = 0.05  # interior relief of a uniform top, fraction of u_max
UNIFORM_BULGE = 0.5  # side bulge of a uniform sample, fraction of min(H, R_s) (wall tilt < ~27 deg)
EDGE_LAYER = 5.0  # rim layer left out of the uniform top test, in thicknesses
MUSHROOM_BULGE = 0.25  # side bulge of a mushroom, fraction of u_max
SPAN_FRACTION = 0.6  # r_half / R_top of a swelling that spans the width
PLATEAU_DROP = 0.05  # u within 5% of its axis value = plateau
MESA_PLATEAU = 0.5  # r_plateau / r_half of a flat top: "flat for most part" (parabola 0.32, quartic 0.56)


@dataclass(frozen=True)
class ShapeMeasures:
    """The numbers the rule compares (lengths in m)."""

    u_max: float
    u_axis: float
    bulge: float
    interior_relief: float
    r_half: float
    r_plateau: float
    top_radius: float
    thickness: float
    sample_radius: float

    @property
    def flatness(self) -> float:
        return self.r_plateau / self.r_half if self.r_half > 0 else 0.0

    @property
    def spans_width(self) -> bool:
        return self.r_half >= SPAN_FRACTION * self.top_radius


def _first_radius_below(top_r: np.ndarray, u: np.ndarray, level: float) -> float:
    """First radius (from the axis) where ``u`` drops below ``level``, linearly
    interpolated between nodes; the top's outer radius if it never does."""
    below = np.nonzero(u < level)[0]
    if not below.size:
        return float(top_r[-1])
    k = int(below[0])
    if k == 0:
        return float(top_r[0])
    u0, u1 = u[k - 1], u[k]
    w = (u0 - level) / (u0 - u1)
    return float(top_r[k - 1] + w * (top_r[k] - top_r[k - 1]))


def shape_measures(top_r, top_z, side_r, side_z, sample_radius: float, thickness: float) -> ShapeMeasures:
    """The measures of the module docstring from the deformed top and side."""
    top_r = np.asarray(top_r, dtype=float)
    u = np.asarray(top_z, dtype=float) - thickness
    u_max = float(np.max(u))
    side_r = np.asarray(side_r, dtype=float)
    bulge = 0.0
    if side_r.size >= 2:
        radial = side_r - sample_radius
        bulge = float(np.max(radial[: max(1, side_r.size // 3)]) - radial[-1])
    top_radius = float(top_r[-1])
    interior = top_r <= top_radius - EDGE_LAYER * thickness
    if top_r[interior].size == 0 or top_r[interior][-1] < 0.5 * top_radius:
        interior = np.ones_like(top_r, dtype=bool)
    relief = float((np.max(u[interior]) - np.min(u[interior])) / u_max) if u_max > 0 else 0.0
    u_axis = float(u[0])
    if u_axis > 0:
        r_half = _first_radius_below(top_r, u, 0.5 * u_axis)
        r_plateau = _first_radius_below(top_r, u, (1.0 - PLATEAU_DROP) * u_axis)
    else:
        r_half = r_plateau = 0.0
    return ShapeMeasures(u_max=u_max, u_axis=u_axis, bulge=bulge, interior_relief=relief, r_half=r_half,
                         r_plateau=r_plateau, top_radius=top_radius, thickness=float(thickness),
                         sample_radius=float(sample_radius))


def classify_measures(m: ShapeMeasures) -> str:
    """The rule of the module docstring on precomputed measures."""
    if not m.u_max > 0:
        return "uniform"
    if (m.interior_relief <= UNIFORM_TOLERANCE
            and abs(m.bulge) <= UNIFORM_BULGE * min(m.thickness, m.sample_radius)):
        return "uniform"
    if m.spans_width and m.bulge > MUSHROOM_BULGE * m.u_max:
        return "mushroom"
    if not m.u_axis > 0:
        return "cap"
    return "mesa" if m.flatness >= MESA_PLATEAU else "cap"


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
    return classify_measures(shape_measures(top_r, top_z, side_r, side_z, sample_radius, thickness))


# Where level 3 gives a cap (docs/parts/shapes.md): the FE scan of thick wide
# samples (R_s = delta = 12.5 mm, footprint a = 1, 2, 3, 5 mm, published
# material) gives a flat top (mesa) while the top is wet as long as the
# footprint is wider than CAP_FOOTPRINT_RATIO diffusion lengths sqrt(D t), and a
# cap below (the flatness crosses MESA_PLATEAU at a / sqrt(D t) = 1.73 for
# a = 2 mm and 1.80 for a = 3 mm); after the wet period it relaxes into a cap.
CAP_FOOTPRINT_RATIO = 1.7


def cap_footprint_limit(diffusivity: float, time: float) -> float:
    """Largest footprint radius (m) whose swelling is a cap at ``time`` (s) of
    the wet period: ``CAP_FOOTPRINT_RATIO * sqrt(D t)``."""
    return CAP_FOOTPRINT_RATIO * float(np.sqrt(diffusivity * time))


def cap_region(footprint_radius, diffusivity: float, time: float, geometric_case):
    """True where level 3 is expected to form a cap at ``time`` (the end of the
    train for the regime map): the level-0 geometric case is vi (thick and wide,
    :func:`hierarchy.classify.geometric_case`) and the footprint is below
    :func:`cap_footprint_limit`. Broadcasts over arrays (footprint, case)."""
    limit = cap_footprint_limit(diffusivity, time)
    return np.logical_and(np.asarray(geometric_case) == "vi", np.asarray(footprint_radius, dtype=float) < limit)
