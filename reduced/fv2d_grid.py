"""Structured graded grid of the level-2 model and the geometry its kernels need.

The reference (r, z) rectangle ``0 <= r <= R_s``, ``0 <= Z <= H`` (``Z`` the
reference depth below the top face, ``Z = 0`` the wetted top, as in level 1;
``z = H - Z`` is the height above the bottom used in the outputs).

* axial cells: geometric widths from the top, the same construction as level 1
  (``reduced.fv1d.graded_mesh``: nested refinement, resolution ``k`` gives ``k``
  times the cells with ratio ``ratio**(1/k)``);
* radial cells: a grid line exactly at the footprint edge ``r = a``, cells
  graded geometrically towards it from both sides (towards ``r = R_s`` when
  the footprint is the whole top: the wet-top / side-wall corner).

Cells are numbered so that the shorter grid direction runs fastest: the
half-bandwidth of the 5-point Jacobian is then ``min(nr, nz)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hierarchy.errors import InputError

from .fv2d_elastic import influence_matrix
from .fv2d_kernels import BoundaryFaces, ClosureModel, Faces, Geometry, closure_model


def graded_widths(length: float, cells: int, ratio: float) -> np.ndarray:
    """``cells`` widths growing by ``ratio`` from the first, summing to ``length``."""
    widths = ratio ** np.arange(cells, dtype=np.float64)
    return widths * (length / widths.sum())


def nested_count(base_cells: int, base_ratio: float, resolution: float) -> tuple[int, float]:
    if not (np.isfinite(resolution) and resolution > 0):
        raise InputError("numerics.resolution", resolution, "a positive refinement factor")
    cells = max(2, int(round(base_cells * resolution)))
    return cells, base_ratio ** (base_cells / cells)


def axial_faces(thickness: float, resolution: float, base_cells: int, base_ratio: float,
                top_cell: float | None = None) -> np.ndarray:
    """Depths ``Z`` of the axial faces, top (0) first: the construction of level 1's
    ``graded_mesh`` (more cells at the same ratio when the top cell at resolution 1
    must be no thicker than ``top_cell``)."""
    if top_cell is not None and top_cell > 0:
        needed = math.log1p(thickness * (base_ratio - 1.0) / top_cell) / math.log(base_ratio)
        base_cells = max(base_cells, int(math.ceil(needed - 1e-9)))
    cells, ratio = nested_count(base_cells, base_ratio, resolution)
    widths = graded_widths(thickness, cells, ratio)
    faces = np.concatenate([[0.0], np.cumsum(widths)])
    faces[-1] = thickness
    return faces


def radial_faces(radius: float, footprint: float, resolution: float, base_inner: int, base_outer: int,
                 base_ratio: float) -> np.ndarray:
    """Radii of the radial faces, axis (0) first, with a face at ``footprint``."""
    inner_cells, inner_ratio = nested_count(base_inner, base_ratio, resolution)
    inner = graded_widths(footprint, inner_cells, inner_ratio)[::-1]  # smallest at r = a
    parts = [inner]
    if radius - footprint > 1e-9 * radius:
        outer_cells, outer_ratio = nested_count(base_outer, base_ratio, resolution)
        parts.append(graded_widths(radius - footprint, outer_cells, outer_ratio))  # smallest at r = a
    faces = np.concatenate([[0.0], np.cumsum(np.concatenate(parts))])
    faces[inner_cells] = footprint
    faces[-1] = radius
    return faces


@dataclass
class Grid:
    """Geometry of the finite-volume grid (all SI, reference configuration)."""

    rf: np.ndarray  # radial faces (nr + 1)
    Zf: np.ndarray  # axial faces as depths below the top (nz + 1)
    rc: np.ndarray  # radial cell centres
    Zc: np.ndarray  # axial cell centres (depths)
    dz: np.ndarray  # axial cell heights, top first
    kmap: np.ndarray  # (nr, nz) cell number of cell (i, j)
    bandwidth: int
    V: np.ndarray  # cell volumes (2 pi included)
    # interior faces: the flux is counted from the cell on the axis / top side to the far one
    face_inner_cell: np.ndarray  # cell at smaller r (radial face) or smaller depth Z (axial face)
    face_outer_cell: np.ndarray  # cell at larger r or larger Z
    face_transmissibility: np.ndarray  # l0^2 area / centre distance
    face_direction: np.ndarray  # 0 radial, 1 axial (reduced.fv2d_kernels.RADIAL, AXIAL)
    # boundary faces that can be wet in this contact mode (with ``exposed``: every free face)
    boundary_cell: np.ndarray  # the cell behind the face
    boundary_transmissibility: np.ndarray  # l0^2 area / half-cell width
    boundary_direction: np.ndarray  # 0 radial (side wall), 1 axial (top)
    boundary_area: np.ndarray  # reference area of the face (m^2)
    W: np.ndarray  # (cells, nr * nz) closure influence matrix (reduced.fv2d_elastic)
    side: str = "free"  # the supports W was computed for
    bottom: str = "roller"
    # with the exchange faces (build_grid's ``exposed``: ambient vapour, a spreading wetted area,
    # overflow) the boundary lists every top face and, with a free side, every side face; then
    # ``boundary_contact`` is 1 where the contact wets the face (the footprint, a bath's faces),
    # ``boundary_radii`` the reference radii (r_in, r_out) of a top face (0, 0 on the side)
    boundary_contact: np.ndarray | None = None
    boundary_radii: np.ndarray | None = None

    def __getstate__(self):
        # checkpoints leave out W (10 MB on case-vi): it is rebuilt from the grid on load
        state = dict(self.__dict__)
        state["W"] = None
        state.pop("_closure_models", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        if self.W is None:
            self.W = influence_matrix(self.rf, self.Zf, self.kmap, self.side, self.bottom)

    def closure_model(self, side_code: int, J0: float, l0: float, single: bool = True) -> ClosureModel:
        """The kernels' :data:`reduced.fv2d_kernels.ClosureModel` (float32 ``W`` and its float64 layer
        sums unless ``single`` is false), built once per grid and precision."""
        models = self.__dict__.setdefault("_closure_models", {})
        if single not in models:
            models[single] = closure_model(self.kmap, self.rf, self.W, 0, 0.0, 1.0, single)
        return models[single]._replace(side_code=int(side_code), J0=float(J0), l0=float(l0))

    def faces(self) -> Faces:
        """The interior faces as the kernels' :data:`reduced.fv2d_kernels.Faces`."""
        return Faces(self.face_inner_cell, self.face_outer_cell, self.face_transmissibility, self.face_direction)

    def boundary_faces(self) -> BoundaryFaces:
        """The wettable boundary faces as the kernels' :data:`reduced.fv2d_kernels.BoundaryFaces`."""
        return BoundaryFaces(self.boundary_cell, self.boundary_transmissibility, self.boundary_direction)

    def geometry(self) -> Geometry:
        """Volumes, cell map, radial faces, cell heights, bandwidth: :data:`reduced.fv2d_kernels.Geometry`."""
        return Geometry(self.V, self.kmap, self.rf, self.dz, int(self.bandwidth))

    @property
    def shape(self) -> tuple[int, int]:
        return self.kmap.shape

    @property
    def cells(self) -> int:
        return int(self.V.size)


class GridSpacing(NamedTuple):
    """How fine :func:`build_grid` makes the grid: the refinement factor ``resolution``
    (:func:`nested_count`), the axial cells at resolution 1 and their growth ratio
    (:func:`axial_faces`), the radial cells inside and outside the footprint at resolution 1
    and their ratio (:func:`radial_faces`), the thickest top cell at resolution 1 (None: no
    limit), and the axial cell widths in the order of ``Z`` (None: graded), which replace the
    axial grading when given."""
    resolution: float = 1.0
    base_axial: int = 20
    axial_ratio: float = 1.2
    base_inner: int = 16
    base_outer: int = 16
    radial_ratio: float = 1.15
    top_cell: float | None = None
    axial_widths: np.ndarray | None = None


def build_grid(radius: float, thickness: float, footprint: float, l0: float, wet_parts: str, *,
               spacing: GridSpacing = GridSpacing(), side: str = "free", bottom: str = "roller",
               exposed: bool = False) -> Grid:
    """Grid, face lists and the closure's influence matrix, as fine as ``spacing``. ``wet_parts``:
    ``"footprint"`` (top faces with ``r <= a``), ``"top+side"`` (bath with a
    free side), ``"top"`` (bath with a roller side); ``side`` (free | roller)
    and ``bottom`` (roller | bonded) are the mechanical supports. ``exposed``:
    the boundary lists every free face (the whole top, the side if free), the
    ones ``wet_parts`` names marked in ``boundary_contact``."""
    rf = radial_faces(radius, footprint, spacing.resolution, spacing.base_inner, spacing.base_outer,
                      spacing.radial_ratio)
    if spacing.axial_widths is not None:
        Zf = np.concatenate([[0.0], np.cumsum(np.asarray(spacing.axial_widths, dtype=np.float64))])
        Zf[-1] = thickness
    else:
        Zf = axial_faces(thickness, spacing.resolution, spacing.base_axial, spacing.axial_ratio, spacing.top_cell)
    nr, nz = rf.size - 1, Zf.size - 1
    rc = 0.5 * (rf[:-1] + rf[1:])
    Zc = 0.5 * (Zf[:-1] + Zf[1:])
    dz = np.diff(Zf)
    ii, jj = np.meshgrid(np.arange(nr), np.arange(nz), indexing="ij")
    kmap = (ii * nz + jj) if nz <= nr else (jj * nr + ii)
    kmap = np.ascontiguousarray(kmap.astype(np.int64))
    ring = math.pi * (rf[1:] ** 2 - rf[:-1] ** 2)
    V = np.empty(nr * nz)
    V[kmap] = ring[:, None] * dz[None, :]
    l0sq = l0 * l0
    inner, outer, transmissibility, direction = [], [], [], []
    for i in range(nr - 1):  # radial faces at rf[i + 1]
        for j in range(nz):
            inner.append(kmap[i, j]); outer.append(kmap[i + 1, j])
            transmissibility.append(l0sq * 2.0 * math.pi * rf[i + 1] * dz[j] / (rc[i + 1] - rc[i]))
            direction.append(0)
    for i in range(nr):  # axial faces at Zf[j + 1]
        for j in range(nz - 1):
            inner.append(kmap[i, j]); outer.append(kmap[i, j + 1])
            transmissibility.append(l0sq * ring[i] / (Zc[j + 1] - Zc[j]))
            direction.append(1)
    wet_cell, wet_transmissibility, wet_direction, wet_area, contact, radii = [], [], [], [], [], []
    for i in range(nr):
        wet = wet_parts != "footprint" or rf[i + 1] <= footprint * (1.0 + 1e-12)
        if wet or exposed:
            wet_cell.append(kmap[i, 0]); wet_transmissibility.append(l0sq * ring[i] / (0.5 * dz[0]))
            wet_direction.append(1); wet_area.append(ring[i]); contact.append(1.0 if wet else 0.0)
            radii.append((rf[i], rf[i + 1]))
    if wet_parts == "top+side" or (exposed and side == "free"):
        for j in range(nz):
            area = 2.0 * math.pi * radius * dz[j]
            wet_cell.append(kmap[nr - 1, j]); wet_transmissibility.append(l0sq * area / (radius - rc[-1]))
            wet_direction.append(0); wet_area.append(area); contact.append(1.0 if wet_parts == "top+side" else 0.0)
            radii.append((0.0, 0.0))
    inner = np.array(inner, dtype=np.int64)
    outer = np.array(outer, dtype=np.int64)
    bandwidth = int(np.max(np.abs(inner - outer))) if inner.size else 0
    return Grid(
        rf=rf, Zf=Zf, rc=rc, Zc=Zc, dz=dz, kmap=kmap, bandwidth=max(bandwidth, 1), V=V,
        face_inner_cell=inner, face_outer_cell=outer, face_transmissibility=np.array(transmissibility),
        face_direction=np.array(direction, dtype=np.int64),
        boundary_cell=np.array(wet_cell, dtype=np.int64), boundary_transmissibility=np.array(wet_transmissibility),
        boundary_direction=np.array(wet_direction, dtype=np.int64), boundary_area=np.array(wet_area),
        W=influence_matrix(rf, Zf, kmap, side, bottom), side=side, bottom=bottom,
        boundary_contact=np.array(contact), boundary_radii=np.array(radii).reshape(-1, 2),
    )
