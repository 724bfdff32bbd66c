"""Level 1: bath uptake of a free sheet, a bonded film and a sphere.

Forward models of ``dropswell fit-diffusivity`` (free-sheet, sphere; the
bonded film here is the ATR geometry and a cross-check of ``reduced.fv1d``).
The physics is docs/theory.md, "Constitutive law" reduced to one dimension; the numerics are
in :mod:`reduced.bath_uptake_kernels`. All three start from the stress-free
reference state ``J0`` and have every wetted surface at ``mu = mu_b`` (0 for
pure solvent) from ``t = 0`` on (the wetting step is resolved by tiny first
time steps that grow geometrically, not by a ramp).

Free-standing sheet (generalised plane strain)
----------------------------------------------
Dry thickness coordinate ``X`` (0 = mid-plane, ``Xs`` = wetted face; the
sheet is symmetric, both faces wetted). ``F = diag(lam, lam, lam_z(X))`` with a
*uniform* lateral stretch ``lam(t)``; ``J = lam^2 lam_z``. Through-thickness
equilibrium and traction-free faces give ``P_zz = 0`` everywhere, hence
``p = G (lam_z - 1/lam_z) / lam^2``: exactly the laterally constrained layer
with ``l0`` replaced by ``lam``, so ``mu = lateral_chemical_potential(J; lam)``,
``D_eff = lateral_effective_diffusivity(J; lam)``,
``Phi = lateral_kirchhoff_potential(J; lam)``. Zero net lateral force
``int P_xx dX = 0`` with ``P_xx = G (lam - 1/lam) - p lam lam_z`` gives, after
multiplying by ``lam``, ``int (lam^2 - lam_z^2) dX = 0``:

    lam^6 = <J^2>   (average over the dry thickness).

Uniform ``J`` gives ``lam = J^(1/3)`` and ``mu`` = the free-swelling potential,
so the long-time state is the closed-form free equilibrium. The flux
``-(c D/RT) lam_z^-2 dmu/dX = -dPhi(J; lam)/dX`` (``lam`` is uniform in ``X``).
Absorbed volume ``A_ref / l0^2 * 2 int_0^Xs (J - J0) dX`` (both halves;
``A_ref`` the reference area: the sheet's edges are ignored, thin-sheet limit).

Bonded film (ATR geometry)
--------------------------
The same with ``lam = l0`` held (bonded to a rigid, impermeable substrate at
``X = 0``, wetted on top): the equations of ``reduced.fv1d``.

Sphere (radial large deformation)
---------------------------------
Dry radius ``X``, current radius ``r(X)``: incompressibility gives
``r^3 = int_0^X 3 J X'^2 dX'``; ``lam_t = r/X``, ``lam_r = J/lam_t^2``. Cauchy
stresses ``sigma_rr = (G/J)(lam_r^2 - 1) - p``, ``sigma_tt = (G/J)(lam_t^2 - 1) - p``;
radial equilibrium ``d sigma_rr/dr + 2 (sigma_rr - sigma_tt)/r = 0`` with
``sigma_rr - sigma_tt = G (lam_r^2 - lam_t^2)/J`` (free of ``p``) and
``sigma_rr(surface) = 0`` integrate to

    sigma_rr(X) = int_X^Xs 2 G (lam_r^2 - lam_t^2) lam_r / (J r) dX',

so ``p = (G/J)(lam_r^2 - 1) - sigma_rr`` and
``mu = RT[ln(1-1/J) + 1/J + chi/J^2] + Omega p = mu_lat(J; lam_t) - Omega sigma_rr``
(``mu_lat`` with ``l0 -> lam_t``). Transport:
``dJ/dt = -(1/X^2) d/dX (X^2 F)``, ``F = -((J-1) D / (RT lam_r^2)) dmu/dX``.
Uniform ``J`` gives ``lam_r = lam_t``, ``sigma_rr = 0`` and the free
equilibrium. Absorbed volume ``4 pi int (J - J0) X^2 dX``.

Long cylinder (generalised plane strain)
---------------------------------------
As the sphere with one hoop direction and a uniform axial stretch ``lam_z``:
``r^2 = int_0^X 2 J X' / lam_z dX'``, ``lam_t = r/X``, ``lam_r = J/(lam_t lam_z)``;
``d sigma_rr/dr + (sigma_rr - sigma_tt)/r = 0`` gives
``sigma_rr(X) = int_X^Xs G (lam_r^2 - lam_t^2) lam_r / (J r) dX'``; ``lam_z`` makes the
axial force vanish, ``int sigma_zz r dr = 0`` with
``sigma_zz = G (lam_z^2 - lam_r^2)/J + sigma_rr`` (an extra unknown of the Newton
system); ``mu = mu_lat(J; sqrt(lam_t lam_z)) - Omega sigma_rr``. Flux as the sphere
with face area ``X``. It is one factor of the finite-cylinder surrogate of
``dropswell.calibration.uptake_fit``.

Verification (tests/test_bath_uptake.py): the closed-form free ``J_eq`` at
long times, the linear small-step limit against Crank's series (sheet and
sphere), conservation (absorbed = time integral of the inflow), measured
orders of convergence in space and time, the compiled kernel against its
Python original, the bonded film against ``reduced.fv1d``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import InputError, SolverError
from hierarchy.material import Material
from hierarchy.sorption import check_positive_diffusivity

from .compiled_law import model_constants, permeance_coefficient
from . import bath_uptake_kernels as kernels

GEOMETRIES = {"free-sheet": kernels.SHEET_FREE, "bonded-film": kernels.SHEET_BONDED, "sphere": kernels.SPHERE,
              "long-cylinder": kernels.CYLINDER}
DEFAULT_CELLS = 60
DEFAULT_GRADING = 30.0  # largest / smallest cell (smallest at the wetted surface)
DEFAULT_STEPS_PER_DECADE = 40
DEFAULT_FIRST_STEP = 1e-9  # in units of the diffusion time Xs^2 / D
NEWTON_TOLERANCE = 1e-11  # max |dJ| of the last Newton update
MAX_NEWTON = 30
MAX_HALVINGS = 40
DEFAULT_ORDER = 2  # variable-step BDF2 (1: backward Euler)


@dataclass
class UptakeSolution:
    geometry: str
    material: Material
    size_m: float  # reference thickness (sheets) or radius (sphere)
    area_m2: float  # reference area of the sheet / film (sphere: its surface area)
    times: np.ndarray  # s
    absorbed_volume: np.ndarray  # m^3
    inflow_volume: np.ndarray  # m^3, time integral of the surface inflow
    surface_swelling: np.ndarray  # J at the wetted surface
    stretch: np.ndarray  # sheet: lateral stretch; sphere: hoop stretch at the surface
    centre_swelling: np.ndarray  # J at the mid-plane / substrate / centre
    min_swelling: np.ndarray
    max_swelling: np.ndarray
    final_J: np.ndarray  # cell values at the end
    cell_centres_dry: np.ndarray  # X of the cells (dry coordinate, m)
    equilibrium_swelling: float  # closed form at mu_b: free (sheet, sphere) or lateral (film)
    equilibrium_volume: float  # m^3, absorbed volume at that equilibrium
    steps: int
    newton_iterations: int
    rejected_steps: int
    wall_time_s: float
    compile_time_s: float
    diagnostics: dict = field(default_factory=dict)

    @property
    def fraction(self) -> np.ndarray:
        """``M_t / M_inf``: absorbed volume over its closed-form equilibrium value."""
        return self.absorbed_volume / self.equilibrium_volume

    @property
    def mass_balance_error(self) -> float:
        scale = max(abs(self.inflow_volume[-1]), abs(self.absorbed_volume[-1]), 1e-300)
        return abs(self.absorbed_volume[-1] - self.inflow_volume[-1]) / scale


def graded_faces(length: float, cells: int, grading: float) -> np.ndarray:
    """Faces ``0 = X_0 < ... < X_N = length``, a smooth map of a uniform grid
    (so the scheme keeps its order under refinement) with cell widths shrinking
    towards ``length`` by the factor ``grading`` overall."""
    if cells < 4:
        raise InputError("cells", cells, "at least 4 cells")
    s = np.linspace(0.0, 1.0, cells + 1)
    if grading == 1.0:
        return length * s
    beta = math.log(grading)
    faces = length * (1.0 - np.expm1(beta * (1.0 - s)) / math.expm1(beta))
    faces[0], faces[-1] = 0.0, length
    return faces


def time_grid(t_end: float, diffusion_time: float, first_step: float, steps_per_decade: int, extra=()) -> np.ndarray:
    """Geometric steps from ``first_step * diffusion_time`` to ``t_end``, plus ``extra`` times."""
    t_first = first_step * diffusion_time
    if t_end <= t_first:
        grid = np.array([t_end])
    else:
        decades = math.log10(t_end / t_first)
        grid = np.logspace(math.log10(t_first), math.log10(t_end), max(2, int(math.ceil(decades * steps_per_decade)) + 1))
    grid = np.concatenate([[0.0], grid, np.asarray(extra, float)])
    grid = np.unique(grid[(grid >= 0) & (grid <= t_end * (1 + 1e-12))])
    grid[-1] = t_end
    return grid


_COMPILE_TIME = {"done": False, "seconds": 0.0}


def compile_kernels() -> float:
    """Compile (or load from cache) the kernels on a tiny problem; seconds spent."""
    if _COMPILE_TIME["done"]:
        return 0.0
    start = time.perf_counter()
    material = Material(shear_modulus=75e3, chi=0.4, diffusivity=1.0, molar_volume=1.316e-4,
                        molar_mass=0.08618, temperature=298.15, reference_swelling=1.003)
    for geometry in GEOMETRIES:
        _solve(material, geometry, 1.0, 1e-3, cells=4, steps_per_decade=2, first_step=1e-3)
    _COMPILE_TIME["done"] = True
    _COMPILE_TIME["seconds"] = time.perf_counter() - start
    return _COMPILE_TIME["seconds"]


def _solve(material: Material, geometry: str, size: float, t_end: float, *, cells: int,
           grading: float = DEFAULT_GRADING, steps_per_decade: int = DEFAULT_STEPS_PER_DECADE,
           first_step: float = DEFAULT_FIRST_STEP, surface_potential: float = 0.0, output_times=(),
           grid: np.ndarray | None = None, order: int = DEFAULT_ORDER) -> tuple:
    """One compiled run: ``(status, last row, times, records, counters, J, faces, centres, wall time)``."""
    code = GEOMETRIES[geometry]
    l0 = material.reference_stretch
    J0 = material.reference_swelling
    # dry extent of the 1-D domain: half the sheet, the film, the sphere radius
    length_ref = 0.5 * size if geometry == "free-sheet" else size
    Xs = length_ref / l0
    xf = graded_faces(Xs, cells, grading)
    xc = 0.5 * (xf[1:] + xf[:-1])
    if grid is None:
        grid = time_grid(t_end, Xs ** 2 / material.diffusivity, first_step, steps_per_decade, output_times)
    records = np.zeros((grid.size, kernels.N_REC))
    counters = np.zeros(kernels.N_CNT, dtype=np.int64)
    # unknowns: the cell values of J (and, for the long cylinder, its axial stretch)
    J = np.full(cells + 1, J0) if geometry == "long-cylinder" else np.full(cells, J0)
    if geometry == "long-cylinder":
        J[-1] = l0
    # the model forms in the compiled layout: beta, and k_s / RT per dry area (the unknowns are dry-frame)
    consts = model_constants(material.constants(), material.mobility_exponent,
                             permeance_coefficient(1.0, material.surface_permeance, material.RT))
    start = time.perf_counter()
    solver = kernels.SolverControl(MAX_NEWTON, NEWTON_TOLERANCE, MAX_HALVINGS, int(order))
    status, last = kernels.run(code, J, grid, xf, xc, consts, float(surface_potential), J0, solver, records, counters)
    wall = time.perf_counter() - start
    return status, last, grid, records, counters, J, xf, xc, wall


def simulate_uptake(
    material: Material, geometry: str, size: float, duration: float, *, area: float | None = None,
    cells: int = DEFAULT_CELLS, grading: float = DEFAULT_GRADING, steps_per_decade: int = DEFAULT_STEPS_PER_DECADE,
    first_step: float = DEFAULT_FIRST_STEP, surface_potential: float = 0.0, output_times=(), grid=None,
    order: int = DEFAULT_ORDER, length: float | None = None,
) -> UptakeSolution:
    """Bath uptake of ``geometry`` (free-sheet: reference thickness ``size``,
    both faces wetted; bonded-film: thickness ``size`` wetted on top; sphere:
    reference radius ``size``) for ``duration`` seconds.

    ``area``: reference area of a sheet or film (default 1 m^2, i.e. results
    per unit area). long-cylinder: reference radius ``size``, results for the
    reference ``length`` (default 1 m). ``surface_potential``: ``mu_b`` of the bath (J/mol), 0 for
    pure solvent; a small value above ``mu0`` gives the linear limit.
    Raises InputError for bad arguments or a spinodal material (D_eff <= 0 on
    the swelling range) and SolverError (partial solution in ``.state``) when
    a step cannot be completed after MAX_HALVINGS halvings.
    """
    if geometry not in GEOMETRIES:
        raise InputError("geometry", geometry, "one of: " + ", ".join(GEOMETRIES))
    for name, value in (("size", size), ("duration", duration)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(name, value, "a positive number (SI)")
    if not (grading >= 1.0):
        raise InputError("grading", grading, "a cell-size ratio >= 1")
    constraint = "lateral" if geometry == "bonded-film" else "free"
    J0 = material.reference_swelling
    if length is not None and not (np.isfinite(length) and length > 0):
        raise InputError("length", length, "a positive length (SI)")
    if surface_potential <= material.reference_chemical_potential:
        raise InputError("surface_potential", surface_potential, f"a bath potential above mu0 = {material.reference_chemical_potential:.6g} J/mol (uptake)")
    J_eq = equilibrium_swelling(material, constraint, surface_potential)
    # the transient passes through the laterally constrained states (surface of a
    # dry core) and the free ones: D_eff must stay positive on both ranges
    J_top = max(J_eq, equilibrium_swelling(material, "lateral", surface_potential))
    check_positive_diffusivity(material, J0, J_top, field="material")
    compile_time = compile_kernels()
    status, last, grid, records, counters, J, xf, xc, wall = _solve(
        material, geometry, size, duration, cells=cells, grading=grading, steps_per_decade=steps_per_decade,
        first_step=first_step, surface_potential=surface_potential, output_times=output_times, grid=grid, order=order,
    )
    l0 = material.reference_stretch
    if geometry == "sphere":
        area_ref = 4.0 * math.pi * size ** 2
        to_volume = 4.0 * math.pi
        equilibrium_volume = 4.0 / 3.0 * math.pi * size ** 3 * (J_eq - J0) / J0
    elif geometry == "long-cylinder":
        reference_length = 1.0 if length is None else float(length)
        area_ref = 2.0 * math.pi * size * reference_length  # lateral surface
        to_volume = 2.0 * math.pi * reference_length / l0  # dry length per reference length: 1/l0
        equilibrium_volume = math.pi * size ** 2 * reference_length * (J_eq - J0) / J0
    else:
        area_ref = 1.0 if area is None else float(area)
        halves = 2.0 if geometry == "free-sheet" else 1.0
        to_volume = halves * area_ref / l0 ** 2
        equilibrium_volume = area_ref * size * (J_eq - J0) / J0
    rows = slice(0, last + 1)
    solution = UptakeSolution(
        geometry=geometry, material=material, size_m=size, area_m2=area_ref, times=grid[rows].copy(),
        absorbed_volume=to_volume * records[rows, kernels.REC_ABSORBED],
        inflow_volume=to_volume * records[rows, kernels.REC_INFLOW],
        surface_swelling=records[rows, kernels.REC_SURFACE_J].copy(), stretch=records[rows, kernels.REC_STRETCH].copy(),
        centre_swelling=records[rows, kernels.REC_CENTRE_J].copy(), min_swelling=records[rows, kernels.REC_MIN_J].copy(),
        max_swelling=records[rows, kernels.REC_MAX_J].copy(), final_J=J[:cells].copy(), cell_centres_dry=xc,
        equilibrium_swelling=J_eq, equilibrium_volume=equilibrium_volume, steps=int(counters[kernels.CNT_STEPS]),
        newton_iterations=int(counters[kernels.CNT_NEWTON]), rejected_steps=int(counters[kernels.CNT_REJECTED]),
        wall_time_s=wall, compile_time_s=compile_time,
        diagnostics={"cells": cells, "grading": grading, "steps_per_decade": steps_per_decade,
                     "first_step_diffusion_times": first_step, "time_scheme": "variable-step BDF2" if order == 2 else "backward Euler",
                     "space_scheme": "cell-centred FV, Kirchhoff mean mobility, dense finite-difference Newton"},
    )
    if status != kernels.OK:
        raise SolverError(
            f"bath uptake ({geometry}): Newton failed after {MAX_HALVINGS} step halvings at t = {grid[last]:.6g} s",
            time_reached=float(grid[last]), state=solution,
        )
    return solution
