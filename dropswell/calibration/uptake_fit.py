"""Fitting the diffusivity ``D`` to uptake and ATR-onset data (``dropswell fit-diffusivity``).

Forward models (one per ``--geometry``; the sample's dimensions come from the case)
------------------------------------------------------------------------------------
* ``free-sheet``: a disc of reference thickness ``delta`` and radius ``R_s``
  in a bath, both faces wetted, edges neglected (thin-sheet limit):
  :mod:`reduced.bath_uptake`, generalised plane strain.
* ``sphere``: a sphere of reference radius ``R_s`` (``sample.radius``) in a
  bath: :mod:`reduced.bath_uptake`, radial large deformation.
* ``bonded-film``: a layer of thickness ``delta`` bonded to an impermeable
  substrate, top face ``pi R_s^2`` wetted: ``reduced.fv1d.solve`` with
  ``contact = "bath"`` (the bonded film of :mod:`reduced.bath_uptake` is the
  same equations and is checked against it to 0.1 % in the tests).
* ``cylinder``: a finite cylinder (radius ``R_s``, thickness ``delta``) wetted
  on all faces, by the documented **product-rule surrogate**: the unabsorbed
  fractions multiply, ``1 - f = (1 - f_sheet(D t/delta^2)) (1 - f_long(D t/R_s^2))``,
  with the free sheet of thickness ``delta`` and the long cylinder of radius
  ``R_s`` of :mod:`reduced.bath_uptake` (both large-deformation, both ending at
  the free ``J_eq``). ``--cylinder-bottom substrate``: the bottom rests on a
  roller substrate and stays dry (as ``contact = "bath"`` of the run models);
  that plane is a symmetry plane, so the sheet factor is half of a free sheet of
  thickness ``2 delta``. The product rule is exact for linear (Fickian) diffusion
  (Crank 1975, section 5.3 / Newman's rule) and approximate otherwise; it was
  checked against the level-3 FE for one case only (seed cylinder in a bath,
  bottom on the substrate, the first minute: surrogate 0.5 % .. 1.7 % below the
  FE at resolution 0.5), and every cylinder result carries a warning saying so.

Scale invariance. ``D`` enters only through ``tau = D t / L^2`` (``L`` the
thickness or radius), so the fractional uptake ``f(tau) = V / V_eq`` of ONE
run at the case's other parameters gives the whole family
``V(t; D) = V_eq f(D t / L^2)``. ``V_eq`` is the closed-form equilibrium
uptake (free ``J_eq`` for sheet and sphere, lateral for the film) times the
sample's dry volume. ``f`` is tabulated on a geometric ``tau`` grid and
interpolated with a monotone cubic (PCHIP) in ``ln tau``; below the first grid
point ``f ~ sqrt(tau)`` (early sorption). Every fit evaluation after the one
forward run is an interpolation.

Least squares and the interval
------------------------------
Unweighted least squares in the data's unit (m^3) for ``theta = ln D``
(positive ``D``, and the model is closer to linear in ``ln D``), by the
calibration engine (:mod:`dropswell.calibration.engine`: :class:`UptakeForward`
is its forward, with central differences of 1e-5 in ``ln D`` (1e-4 in ``chi``)
and tight tolerances, as a cheap tabulated forward allows): a coarse scan over
``D0 * 10^[-3, 3]`` (``D0`` the case's value) for the start, then the engine's
``minimise``. The statistical 95 % half-width is the engine's interval with the
noise estimated from the residuals (``spread(..., "estimated")``):
``s^2 = SSR / (n - p)``, ``cov = s^2 (J^T J)^-1`` with ``J = dV/dtheta`` at the
optimum, ``h = t_{0.975, n-p} sqrt(cov)``.

Discretisation error (:func:`discretisation_error`). The forward family is
a numerical solution; its error shifts ``theta`` by a bias the statistical
interval does not see. The same data are fitted with the family one level
coarser (half the cells and steps; for fv1d half the resolution and 4x the
time tolerance): ``e = 1.25 |theta_fine - theta_coarse| / 3`` (Richardson for
second order, the safety factor of Roache's GCI). While ``e > h / 3`` the
family is refined (:data:`MAX_REFINEMENT` levels at most), and the interval
is ``theta +- (h + e)`` mapped back to ``D`` (asymmetric;
:func:`add_discretisation_error`, ``ci95_statistical`` is without ``e``).
Checked by coverage on data from an independent converged solver
(``benchmarks/fit_coverage.py``, docs/parts/calibration.md).

Status (:func:`fit_status`, the calibration engine's, first that applies):
``not converged``, ``at bound`` (optimum on the edge of the searched range),
``not identifiable`` (interval wider than a
factor 10 either way, or ``J^T J`` singular); the command prints the result
and exits 3 when it is not ``ok``.

``chi``: the fit uses the case's ``chi``; ``--J-eq X`` first sets
``chi = fit_chi(material, X, "free")`` (closed form), so that the model's
equilibrium uptake is the measured one; ``--fit-chi`` fits ``chi`` together
with ``D`` (p = 2; one forward run per trial ``chi``, central differences),
and then the interval of ``D`` is the Gauss–Newton one of the 2 x 2
covariance. The report gives the free (and lateral) ``J_eq`` the fitted
material implies.

ATR onset
---------
A film of reference thickness ``h`` bonded to the (impermeable) ATR crystal,
wetted on top from ``t = 0``; the onset is the first time the solvent volume
fraction at the crystal, ``phi = (J - 1)/J`` at ``Z = h``, exceeds the
threshold ``phi_on`` (default 0.02; the reference state has 0.003). By scale
invariance ``t_on = tau_on h^2 / D`` with ``tau_on`` from one run of the
bonded film (:mod:`reduced.bath_uptake`). Given onsets ``t_k`` for thicknesses
``h_k``, ``ln D`` is fitted by least squares on ``ln t_on`` (multiplicative
timing errors): ``ln D = mean(ln(tau_on h_k^2) - ln t_k)``, standard error
``s / sqrt(n)``, interval with Student's t on ``n - 1`` degrees of freedom
(at least two onsets), or, with a known relative timing uncertainty ``u``
(``--onset-uncertainty``), ``se = u / sqrt(n)`` and the normal quantile, which
also works for a single film: the engine's interval (``spread``) with the
sigmas estimated or stated, exact for this model linear in ``ln D``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hierarchy.case import Case
from hierarchy.equilibrium import equilibrium_swelling, fit_chi_in_range
from hierarchy.errors import InputError, SolverError
from hierarchy.material import Material

from .engine import STATUSES as ENGINE_STATUSES
from .forward import Parameter

GEOMETRIES = ("bonded-film", "free-sheet", "sphere", "cylinder")
CYLINDER_BOTTOMS = ("wetted", "substrate")
SCAN_DECADES = 3.0  # the fit searches D0 * 10^[-3, 3]
DEFAULT_ONSET_FRACTION = 0.02
TAU_PER_DECADE = 40
# the fitted parameters in the engine's terms (internal ln D, chi); the intervals here are not clipped
DIFFUSIVITY = Parameter("material.diffusivity", 0.0, math.inf, True)
CHI = Parameter("material.chi", -math.inf, math.inf, False)


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class UptakeData:
    times: np.ndarray  # s
    volumes: np.ndarray  # m^3 absorbed
    column: str  # which column the volumes came from
    path: str


def _read_csv(path, field_name="DATA.csv"):
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.DictReader(handle)
            header = [h.strip() for h in (reader.fieldnames or [])]
            rows = [{(k or "").strip(): v for k, v in row.items()} for row in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(field_name, str(path), f"a readable CSV file ({type(error).__name__})") from None
    return header, rows


def _column(rows, name, path):
    try:
        values = np.array([float(row[name]) for row in rows])
    except (TypeError, ValueError):
        raise InputError(f"DATA.csv:{name}", str(path), f"numbers in column {name}") from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"DATA.csv:{name}", str(path), f"finite numbers in column {name}")
    return values


def _check_times(times, path, column="time_s"):
    if np.any(times < 0):
        raise InputError(f"DATA.csv:{column}", float(times.min()), "non-negative times")
    if np.any(np.diff(times) <= 0):
        k = int(np.nonzero(np.diff(times) <= 0)[0][0])
        raise InputError(f"DATA.csv:{column}", f"{times[k]:g} then {times[k + 1]:g}", "strictly increasing times")


def read_uptake(path, material: Material) -> UptakeData:
    """Uptake CSV (docs/interface.md): ``time_s`` and one of ``mass_gain_g``,
    ``absorbed_volume_m3``. Masses become volumes with the solvent density."""
    header, rows = _read_csv(path)
    if "time_s" not in header:
        raise InputError("DATA.csv", str(path), "a CSV with a column time_s (and mass_gain_g or absorbed_volume_m3)")
    if "absorbed_volume_m3" in header:
        column = "absorbed_volume_m3"
    elif "mass_gain_g" in header:
        column = "mass_gain_g"
    else:
        raise InputError("DATA.csv", str(path), "a column mass_gain_g or absorbed_volume_m3 next to time_s")
    if not rows:
        raise InputError("DATA.csv", str(path), "at least one data row")
    times = _column(rows, "time_s", path)
    values = _column(rows, column, path)
    _check_times(times, path)
    volumes = values * 1e-3 / material.solvent_density if column == "mass_gain_g" else values
    return UptakeData(times=times, volumes=volumes, column=column, path=str(path))


def read_onsets(path):
    """ATR-onset CSV: ``thickness_m,onset_time_s`` (one row per film)."""
    header, rows = _read_csv(path)
    missing = [c for c in ("thickness_m", "onset_time_s") if c not in header]
    if missing:
        raise InputError("DATA.csv", str(path), "ATR onsets with columns thickness_m,onset_time_s (missing: " + ", ".join(missing) + ")")
    thickness = _column(rows, "thickness_m", path)
    onset = _column(rows, "onset_time_s", path)
    if np.any(thickness <= 0):
        raise InputError("DATA.csv:thickness_m", float(thickness.min()), "positive film thicknesses")
    if np.any(onset <= 0):
        raise InputError("DATA.csv:onset_time_s", float(onset.min()), "positive onset times")
    return thickness, onset


def is_onset_file(path) -> bool:
    header, _ = _read_csv(path)
    return "onset_time_s" in header


# --------------------------------------------------------------------------
# the forward family
# --------------------------------------------------------------------------
@dataclass
class UptakeFamily:
    """``V(t; D) = volume_eq * f(D t / length^2)`` from one forward run."""

    geometry: str
    material: Material
    length: float  # m, the L of tau = D t / L^2
    volume_eq: float  # m^3, closed-form equilibrium uptake
    J_eq: float
    tau: np.ndarray  # > 0, increasing
    fraction: np.ndarray
    model: str
    resolution: dict = field(default_factory=dict)  # cells / steps or fv1d resolution / tolerance of the run

    def __post_init__(self):
        self._table = _Tabulated(self.tau, self.fraction)
        self.tau, self.fraction = self._table.tau, self._table.fraction

    def fraction_at(self, tau):
        """PCHIP in ln tau; early sorption ~ sqrt(tau) below the first point."""
        return self._table(tau)

    def volume(self, t, D):
        return self.volume_eq * self.fraction_at(D * np.asarray(t, float) / self.length ** 2)


def _sample_length(case: Case, geometry: str) -> float:
    return case.sample.radius if geometry == "sphere" else case.sample.thickness


def _equilibrium_volume(case: Case, material: Material, geometry: str):
    J0 = material.reference_swelling
    constraint = "lateral" if geometry == "bonded-film" else "free"
    J_eq = equilibrium_swelling(material, constraint)
    if geometry == "sphere":
        reference_volume = 4.0 / 3.0 * math.pi * case.sample.radius ** 3
    else:
        reference_volume = case.sample.reference_volume
    return reference_volume * (J_eq - J0) / J0, J_eq


def bath_resolution(cells: int | None, refinement: int) -> dict:
    """Cells and BDF2 steps per decade of a :mod:`reduced.bath_uptake` forward
    run at ``refinement`` (0: ``cells`` or the model's 60 cells and 40 steps per
    decade; each level doubles both, each level below halves them)."""
    from reduced import bath_uptake

    base = bath_uptake.DEFAULT_CELLS if cells is None else int(cells)
    factor = 2.0 ** refinement
    return {"cells": max(4, round(base * factor)),
            "steps_per_decade": max(5, round(bath_uptake.DEFAULT_STEPS_PER_DECADE * factor))}


def fv1d_resolution(case: Case, refinement: int) -> tuple[float, float]:
    """``(numerics.resolution, time tolerance)`` of the bonded film's
    ``reduced.fv1d`` run at ``refinement``: each level doubles the cells and
    divides the TR-BDF2 tolerance by 4 (both errors are second order)."""
    from reduced import fv1d

    tolerance = float(case.numerics.time_tolerance or fv1d.DEFAULT_TOLERANCE)
    return float(case.numerics.resolution) * 2.0 ** refinement, tolerance / 4.0 ** refinement


def forward_family(case: Case, geometry: str, tau_max: float, material: Material | None = None, cells: int | None = None,
                   cylinder_bottom: str = "wetted", refinement: int = 0) -> UptakeFamily:
    """One forward run covering ``0 < tau <= tau_max``; see the module docstring.

    ``cylinder_bottom``: ``"wetted"`` (immersed sample, all faces wet) or
    ``"substrate"`` (the bottom rests on a roller substrate and stays dry, as
    in ``contact = "bath"`` of the run models). ``refinement``: the level of
    :func:`bath_resolution` / :func:`fv1d_resolution` (0 = the default
    resolution; -1 is the coarse run of the discretisation-error estimate)."""
    from reduced import bath_uptake

    material = case.material if material is None else material
    if geometry not in GEOMETRIES:
        raise InputError("--geometry", geometry, "one of: " + ", ".join(GEOMETRIES))
    length = _sample_length(case, geometry)
    volume_eq, J_eq = _equilibrium_volume(case, material, geometry)
    resolution = bath_resolution(cells, refinement)
    if geometry == "bonded-film":
        fv_resolution, tolerance = fv1d_resolution(case, refinement)
        tau, fraction = _fv1d_bath_fraction(case, material, length, volume_eq, tau_max, fv_resolution, tolerance)
        model = "reduced.fv1d.solve (contact = bath)"
        resolution = {"numerics.resolution": fv_resolution, "time_tolerance": tolerance}
    elif geometry == "cylinder":
        if cylinder_bottom not in CYLINDER_BOTTOMS:
            raise InputError("--cylinder-bottom", cylinder_bottom, "one of: " + ", ".join(CYLINDER_BOTTOMS))
        tau, fraction = _product_rule_fraction(case, material, tau_max, resolution, cylinder_bottom == "wetted")
        model = (f"product-rule surrogate (bottom {cylinder_bottom}): free sheet x long cylinder (R_s), "
                 "reduced.bath_uptake; exact in the linear limit, checked against the level-3 FE only for one case")
    else:
        unit = material.with_changes(diffusivity=1.0)
        solution = bath_uptake.simulate_uptake(unit, geometry, 1.0, tau_max, **resolution)
        tau, fraction = solution.times, solution.fraction
        model = f"reduced.bath_uptake ({geometry})"
    return UptakeFamily(geometry=geometry, material=material, length=length, volume_eq=volume_eq, J_eq=J_eq,
                        tau=np.asarray(tau, float), fraction=np.asarray(fraction, float), model=model,
                        resolution=resolution)


def _product_rule_fraction(case, material, tau_max, resolution, bottom_wetted=True):
    """``f(tau) = 1 - (1 - f_sheet(tau s)) (1 - f_long(tau delta^2 / R_s^2))``, ``tau = D t / delta^2``.

    The sheet factor is the free sheet of thickness ``delta`` wetted on both
    faces (``s = 1``), or, for a bottom on a roller substrate (dry, flat,
    free to slide: a symmetry plane), half of a free sheet of thickness
    ``2 delta`` (``s = 1/4``)."""
    from reduced import bath_uptake

    unit = material.with_changes(diffusivity=1.0)
    ratio = (case.sample.thickness / case.sample.radius) ** 2
    sheet_scale = 1.0 if bottom_wetted else 0.25
    sheet = bath_uptake.simulate_uptake(unit, "free-sheet", 1.0, tau_max * sheet_scale, **resolution)
    long_cylinder = bath_uptake.simulate_uptake(unit, "long-cylinder", 1.0, tau_max * ratio, **resolution)
    sheet_f = _Tabulated(sheet.times, sheet.fraction)
    cylinder_f = _Tabulated(long_cylinder.times, long_cylinder.fraction)
    tau = np.unique(np.concatenate([sheet.times / sheet_scale, long_cylinder.times / ratio]))
    tau = tau[(tau > 0) & (tau <= tau_max)]
    return tau, 1.0 - (1.0 - sheet_f(tau * sheet_scale)) * (1.0 - cylinder_f(tau * ratio))


TABLE_RELATIVE_SPACING = 1e-9  # tau points closer than this (relative) are one point


def _strictly_increasing(tau, fraction):
    """Positive ``tau`` with points closer than :data:`TABLE_RELATIVE_SPACING`
    merged (the first kept): two output times one rounding apart (e.g. a
    geometric grid's last point and the run's end) must not reach PCHIP, which
    needs strictly increasing abscissae and would take their ulp difference
    as a slope."""
    tau, fraction = np.asarray(tau, float), np.asarray(fraction, float)
    keep = np.isfinite(tau) & np.isfinite(fraction) & (tau > 0)
    tau, fraction = tau[keep], fraction[keep]
    order = np.argsort(tau, kind="stable")
    tau, fraction = tau[order], fraction[order]
    kept = [0] if tau.size else []
    for k in range(1, tau.size):
        if tau[k] > tau[kept[-1]] * (1.0 + TABLE_RELATIVE_SPACING):
            kept.append(k)
    return tau[kept], fraction[kept]


class _Tabulated:
    """PCHIP in ln tau; ~sqrt(tau) below the first point; constant beyond the last."""

    def __init__(self, tau, fraction):
        from scipy.interpolate import PchipInterpolator

        self.tau, self.fraction = _strictly_increasing(tau, fraction)
        if self.tau.size < 2:
            raise SolverError(f"forward model: {self.tau.size} usable output time(s), need at least 2")
        self._interp = PchipInterpolator(np.log(self.tau), self.fraction, extrapolate=False)

    def __call__(self, tau):
        tau = np.asarray(tau, float)
        out = np.empty_like(tau)
        low, high = tau < self.tau[0], tau > self.tau[-1]
        mid = ~(low | high)
        out[mid] = self._interp(np.log(tau[mid]))
        out[low] = self.fraction[0] * np.sqrt(np.maximum(tau[low], 0.0) / self.tau[0])
        out[high] = self.fraction[-1]
        return out


def _fv1d_bath_fraction(case, material, length, volume_eq, tau_max, resolution=None, tolerance=None):
    """Fractional uptake of the bonded film from ``reduced.fv1d`` (contact = bath)
    with output times on a geometric tau grid, 40 per decade (``resolution``,
    ``tolerance``: ``numerics.resolution`` and ``numerics.time_tolerance`` of the
    run, default the case's).

    The geometric grid stops short of ``t_end`` (fv1d always outputs its
    duration): ``10**log10(t_end)`` differs from ``t_end`` by a rounding, and
    the two times became one ``tau`` after scaling, which PCHIP refused."""
    from hierarchy.case import Run
    from reduced import fv1d

    D = material.diffusivity
    t_end = tau_max * length ** 2 / D
    t_first = 1e-8 * length ** 2 / D
    outputs = np.logspace(math.log10(t_first), math.log10(t_end), int(TAU_PER_DECADE * math.log10(t_end / t_first)) + 1)
    outputs = tuple(float(t) for t in outputs if 0 < t < t_end * (1.0 - 1e-6))
    numerics = case.numerics
    if resolution is not None:
        numerics = replace(numerics, resolution=float(resolution))
    if tolerance is not None:
        numerics = replace(numerics, time_tolerance=float(tolerance))
    run_case = replace(case, material=material, train=replace(case.train, contact="bath"), numerics=numerics,
                       run=Run(duration=t_end, output_times=outputs))
    result = fv1d.solve(run_case)
    times = np.asarray(result.times, float)
    volumes = np.asarray(result.absorbed_volume, float)
    return _strictly_increasing(times * D / length ** 2, volumes / volume_eq)


# --------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------
PLAUSIBLE_UPTAKE = 1e3  # |volume| above this many V_eq is a unit or sample-size error (bad input), not a fit
# the engine's statuses but "poor fit": with the noise estimated from the residuals chi-square cannot reject a fit
STATUSES = tuple(s for s in ENGINE_STATUSES if s != "poor fit")
BOUND_TOLERANCE = 1e-3  # |ln D - ln bound| below this: the optimum is on the search edge
IDENTIFIABLE_HALF_WIDTH = math.log(10.0)  # a 95 % interval wider than a factor 10 either way says nothing
RICHARDSON_RATIO = 4.0  # error ratio of one refinement level (second order in space and time)
RICHARDSON_SAFETY = 1.25  # the safety factor of Roache's grid-convergence index
NEGLIGIBLE_FRACTION = 1.0 / 3.0  # refine until the discretisation error is below this part of the half-width
MAX_REFINEMENT = {"bonded-film": 3, "free-sheet": 1, "sphere": 1, "cylinder": 1}  # fv1d is cheap, bath_uptake O(N^3)


class UptakeForward:
    """The calibration engine's forward (:class:`dropswell.calibration.engine.Problem`) for the
    tabulated uptake family: residuals ``(V(t; D, chi) - data) / V_eq`` (``least_squares``' tolerances
    are absolute: in units of ``V_eq``) at internal ``x = [ln D]`` or ``[ln D, chi]``.

    ``family_for(chi)`` gives the family (``chi`` None for a fit of D alone). The forward is cheap
    and smooth, so it states central differences of ``steps`` (1e-5 in ln D, 1e-4 in chi) and tight
    tolerances instead of the engine's defaults for expensive runs."""

    central = True

    def __init__(self, family_for, times, volumes, parameters, scale: float, steps, least_squares_options: dict):
        self.family_for = family_for
        self.times, self.volumes = np.asarray(times, float), np.asarray(volumes, float)
        self.parameters, self.scale = parameters, scale
        self.steps = np.asarray(steps, float)
        self.least_squares_options = least_squares_options

    def model(self, x):
        family = self.family_for(x[1] if len(x) > 1 else None)
        return family.volume(self.times, math.exp(x[0]))

    def residuals(self, xs):
        return [(self.model(x) - self.volumes) / self.scale for x in xs]


def _search_range(D0: float) -> tuple[float, float]:
    """``ln D`` of ``D0 * 10^[-3, 3]``."""
    return math.log(D0) - SCAN_DECADES * math.log(10), math.log(D0) + SCAN_DECADES * math.log(10)


def fit_family(family: UptakeFamily, times, volumes, D0: float) -> dict:
    """Least-squares ``ln D`` for one family (p = 1) by the calibration engine (a coarse scan of
    the search range for the start, then :func:`~dropswell.calibration.engine.minimise`);
    Gauss–Newton interval (statistical only) and a ``status`` (see :func:`fit_status`)."""
    from .engine import Problem, minimise

    times, volumes = np.asarray(times, float), np.asarray(volumes, float)
    n = times.size
    if n <= 1:
        raise InputError("DATA.csv", n, "more data points than fitted parameters (1: D), to estimate the noise")
    lo, hi = _search_range(D0)
    parameters = [replace(DIFFUSIVITY, lower=math.exp(lo), upper=math.exp(hi))]
    forward = UptakeForward(lambda chi: family, times, volumes, parameters, family.volume_eq, [1e-5],
                            {"x_scale": 1.0, "xtol": 1e-12, "ftol": 1e-14, "gtol": 1e-14, "max_nfev": 100})
    problem = Problem(forward)
    scan = np.linspace(lo, hi, 121)
    ssr = [float(r @ r) for r in problem.batch([np.array([th]) for th in scan])]
    x, fun, opt_status = minimise(problem, np.array([scan[int(np.argmin(ssr))]]), np.ones(1, bool))
    summary = _summary(x, fun * forward.scale, problem.jacobian(x) * forward.scale, parameters)
    summary["optimizer_converged"] = bool(opt_status > 0)
    summary["status"], summary["status_reason"] = fit_status(summary, lo, hi, opt_status > 0, family.volume_eq, volumes)
    return summary


def fit_status(summary: dict, lo: float, hi: float, converged: bool, volume_eq: float | None = None,
               volumes=None) -> tuple[str, str]:
    """``(status, reason)`` of a fit of ``ln D`` searched on ``[lo, hi]``, by the
    calibration engine's :func:`~dropswell.calibration.engine.fit_status` (the first
    that applies, in this order):

    * ``"not converged"``: the optimiser stopped without meeting its tolerances;
    * ``"at bound"``: the optimum is within :data:`BOUND_TOLERANCE` of the edge
      of the searched range (the data want a D outside ``D0 * 10^[-3, 3]``, or
      no D fits them: negative uptake, data above the model's equilibrium);
    * ``"not identifiable"``: the 95 % interval of D spans more than a factor
      10 either way (or ``J^T J`` is singular: the model does not change with D
      at these times);
    * ``"ok"`` otherwise. ``reason`` says why in one sentence ("" for ok)."""
    from .engine import fit_status as engine_status

    theta = summary["ln_D"]
    half_width = summary.get("ln_D_half_width", summary["student_t_0975"] * summary["ln_D_standard_error"])
    status, _ = engine_status([theta], [(lo, hi)], [half_width], converged, bound_tolerance=BOUND_TOLERANCE,
                              max_half_width=IDENTIFIABLE_HALF_WIDTH)
    return status, _status_reason(status, lo, hi, volume_eq, volumes)


def _status_reason(status: str, lo: float, hi: float, volume_eq=None, volumes=None) -> str:
    """One sentence saying why a fit of ``ln D`` searched on ``[lo, hi]`` has ``status`` ("" for ok),
    with what the data show when they are outside what the model can reach."""
    hint = ""
    if volumes is not None and volume_eq:
        volumes = np.asarray(volumes, float)
        if volumes.size and float(np.max(volumes)) > 1.05 * volume_eq:
            hint = (f"; the data reach {float(np.max(volumes)) / volume_eq:.3g} x the model's equilibrium uptake "
                    f"{volume_eq:.4g} m^3 (check the sample size, geometry and chi / --J-eq)")
        elif volumes.size and float(np.median(volumes)) <= 0:
            hint = "; the uptake data are mostly zero or negative"
    return {"ok": "",
            "at bound": ("the best D is at the edge of the searched range D0 * 10^[-3, 3] "
                         f"(D0 = {math.exp(0.5 * (lo + hi)):.4g} m^2/s): no D in it fits the data" + hint),
            "not converged": "the least-squares optimiser stopped before meeting its tolerances" + hint,
            "not identifiable": ("the data do not determine D: the 95 % interval spans more than a factor 10 "
                                 "either way" + hint)}[status]


def _summary(x, res, jac, parameters, index=0):
    """The fit's numbers at the optimum ``x`` (internal units) from the residuals (m^3) and their
    Jacobian: the calibration engine's interval with the noise estimated from the residuals
    (:func:`dropswell.calibration.engine.spread`, ``s^2 = SSR/(n-p)``, Student's t), unclipped."""
    from .engine import interval, spread

    res = np.asarray(res, float)
    fit = spread(jac, res, "estimated")
    # an undetermined parameter (the model does not change with D here) has no finite covariance
    cov = np.where(np.isfinite(np.outer(fit.sd, fit.sd)), fit.cov, math.inf)
    se = float(fit.sd[index])
    half_width = fit.quantile * se
    return {
        "ln_D": float(x[index]), "ln_D_standard_error": se, "D": math.exp(x[index]),
        "ci95": interval(parameters[index], x[index], half_width, clip=False), "ln_D_half_width": half_width,
        "student_t_0975": fit.quantile, "degrees_of_freedom": fit.dof, "residual_rms": math.sqrt(float(res @ res) / res.size),
        "residual_std": math.sqrt(fit.residual_variance), "residuals": res.tolist(), "covariance": cov.tolist(),
        "warnings": [],
    }


def discretisation_error(ln_D_fine: float, ln_D_coarse: float) -> float:
    """Richardson estimate of the error in ``ln D`` of the fit with the finer
    forward run, from the same data fitted with the run one level coarser
    (half the cells and steps): ``safety |ln D_fine - ln D_coarse| / (ratio - 1)``
    with the second-order ratio 4 and the safety factor 1.25 (Roache's GCI)."""
    return RICHARDSON_SAFETY * abs(ln_D_fine - ln_D_coarse) / (RICHARDSON_RATIO - 1.0)


def add_discretisation_error(summary: dict, error: float, resolutions: list) -> dict:
    """Widen the statistical 95 % interval of ``ln D`` by the estimated
    discretisation ``error`` (added to the half-width: a bias, not a random
    error, so not in quadrature) and record both parts."""
    from .engine import interval

    theta, statistical = summary["ln_D"], summary["ln_D_half_width"]
    summary["ci95_statistical"] = summary["ci95"]
    summary["ln_D_statistical_half_width"] = statistical
    summary["ln_D_discretisation_error"] = error
    summary["ln_D_half_width"] = statistical + error
    summary["ci95"] = interval(DIFFUSIVITY, theta, statistical + error, clip=False)
    summary["forward_resolutions"] = resolutions
    return summary


def _check_uptake_data(case: Case, data: UptakeData, geometry: str, material, p: int) -> float:
    """Bad input before any forward run (no positive time, too few points, volumes no sample of this size
    takes up); returns the largest dimensionless time ``tau`` the forward family must cover."""
    length = _sample_length(case, geometry)
    t_pos = data.times[data.times > 0]
    if t_pos.size == 0:
        raise InputError("DATA.csv:time_s", 0.0, "some positive times")
    tau_max = 10 ** SCAN_DECADES * material.diffusivity * float(data.times.max()) / length ** 2 * 1.01
    n = data.times.size
    if n <= p:
        raise InputError("DATA.csv", f"{n} points", f"more data points than fitted parameters ({p}), to estimate the noise")
    if geometry in GEOMETRIES:
        volume_eq, _ = _equilibrium_volume(case, material, geometry)
        largest = float(np.max(np.abs(data.volumes)))
        if largest > PLAUSIBLE_UPTAKE * volume_eq:
            raise InputError(f"DATA.csv:{data.column}", f"{largest:.4g} m^3",
                             f"uptake volumes up to {PLAUSIBLE_UPTAKE:g} x the equilibrium uptake {volume_eq:.4g} m^3 of "
                             "this sample (wrong unit or sample size?)")
    return tau_max


def _refined_fit(family_at, data: UptakeData, D0: float, top: int):
    """D fitted with the forward family refined until the Richardson error estimate is below
    :data:`NEGLIGIBLE_FRACTION` of the half-width (or ``top`` refinements): (family, summary, error,
    the resolutions of the families fitted)."""
    level = 0
    family = family_at(0)
    used = [family.resolution]
    summary = fit_family(family, data.times, data.volumes, D0)
    coarse = fit_family(family_at(-1), data.times, data.volumes, D0)
    error = discretisation_error(summary["ln_D"], coarse["ln_D"])
    while summary["status"] == "ok" and error > NEGLIGIBLE_FRACTION * summary["ln_D_half_width"] and level < top:
        level += 1
        previous = summary
        family = family_at(level)
        summary = fit_family(family, data.times, data.volumes, D0)
        error = discretisation_error(summary["ln_D"], previous["ln_D"])
        used.append(family.resolution)
    return family, summary, error, used


def _result_fields(family: UptakeFamily, data: UptakeData, geometry: str, chi_source: str, p: int, fitted_D: float) -> dict:
    """What the result reports besides the fit itself: the forward model, the material it implies, the data
    against the fitted curve, the interval method."""
    material = family.material
    J_free = equilibrium_swelling(material, "free")
    J_lateral = equilibrium_swelling(material, "lateral")
    return {
        "geometry": geometry, "forward_model": family.model, "forward_resolution": family.resolution,
        "n_points": int(data.times.size), "parameters": p,
        "chi": material.chi, "chi_source": chi_source, "J_eq_free_implied": J_free, "J_eq_lateral_implied": J_lateral,
        "equilibrium_volume_m3": family.volume_eq, "length_m": family.length, "data_column": data.column,
        "times_s": data.times.tolist(), "data_volume_m3": data.volumes.tolist(),
        "fitted_volume_m3": family.volume(data.times, fitted_D).tolist(),
        "ci_method": ("Gauss-Newton covariance of ln D, s^2 = SSR/(n-p), Student t(0.975, n-p), plus the Richardson "
                      "estimate of the forward model's discretisation error; interval mapped to D"),
    }


def fit_uptake(case: Case, data: UptakeData, geometry: str, *, J_eq: float | None = None, fit_chi_too: bool = False,
               cells: int | None = None, cylinder_bottom: str = "wetted", max_refinement: int | None = None) -> dict:
    """Fit ``D`` (and optionally ``chi``) to an uptake curve; see the module docstring.

    The forward family is refined (``refinement`` 0, 1, ... of
    :func:`forward_family`, at most ``max_refinement``, default
    :data:`MAX_REFINEMENT`) until the Richardson estimate of its error in
    ``ln D`` (:func:`discretisation_error`) is below a third of the statistical
    half-width; the estimate left is added to the interval
    (:func:`add_discretisation_error`). ``result["status"]`` is one of
    :data:`STATUSES`; when it is not ``"ok"`` the reason is also the first
    warning."""
    material = case.material
    chi_source = "case"
    if J_eq is not None:
        material = material.with_changes(chi=fit_chi_in_range(material, J_eq, "free", field="--J-eq"))
        chi_source = f"fit_chi to the measured free J_eq = {J_eq:g}"
    D0 = material.diffusivity
    p = 2 if fit_chi_too else 1
    tau_max = _check_uptake_data(case, data, geometry, material, p)
    top = MAX_REFINEMENT.get(geometry, 0) if max_refinement is None else int(max_refinement)

    def family_at(level, chosen=material):
        return forward_family(case, geometry, tau_max, chosen, cells, cylinder_bottom, refinement=level)

    if not fit_chi_too:
        family, summary, error, used = _refined_fit(family_at, data, D0, top)
        resolutions = [family_at_resolution(geometry, case, cells, -1), *used]
    else:
        family, summary = _fit_with_chi(case, data, geometry, material, tau_max, cells, cylinder_bottom)
        chi_source = "fitted together with D"
        # Richardson on D at the fitted chi: the same data, the family one level coarser, chi held
        fixed = fit_family(family, data.times, data.volumes, D0)
        coarse = fit_family(family_at(-1, family.material), data.times, data.volumes, D0)
        error = discretisation_error(fixed["ln_D"], coarse["ln_D"])
        resolutions = [family_at_resolution(geometry, case, cells, -1), family.resolution]
    if summary["status"] == "ok":
        add_discretisation_error(summary, error, resolutions)
        summary["status"], summary["status_reason"] = fit_status(summary, -math.inf, math.inf, True)
        if error > NEGLIGIBLE_FRACTION * summary["ln_D_statistical_half_width"]:
            summary["warnings"].append(
                f"the forward model's estimated discretisation error in D ({math.expm1(error):.2%}) is not negligible "
                f"against the statistical half-width ({math.expm1(summary['ln_D_statistical_half_width']):.2%}); it is "
                "added to the interval (a finer --cells, or numerics.resolution for bonded-film, shrinks it)")
    if summary["status"] != "ok":
        summary["warnings"].insert(0, f"fit status '{summary['status']}': {summary['status_reason']}")
    if geometry == "cylinder":
        summary["warnings"].append(
            "cylinder: product-rule surrogate (sheet x long cylinder), exact only in the linear limit; checked "
            "against the level-3 FE for one case only (seed cylinder, bottom on substrate, first minute: 2 %)")
        summary["cylinder_bottom"] = cylinder_bottom
    summary.update(_result_fields(family, data, geometry, chi_source, p, summary["D"]))
    summary["_family"] = family
    return summary


def family_at_resolution(geometry: str, case: Case, cells: int | None, refinement: int) -> dict:
    """The resolution :func:`forward_family` uses at ``refinement`` (for the report)."""
    if geometry == "bonded-film":
        resolution, tolerance = fv1d_resolution(case, refinement)
        return {"numerics.resolution": resolution, "time_tolerance": tolerance}
    return bath_resolution(cells, refinement)


def _fit_with_chi(case, data, geometry, material, tau_max, cells, cylinder_bottom="wetted"):
    """Joint least squares in (ln D, chi) by the calibration engine; one forward run per trial chi."""
    from .engine import Problem, fit_status as engine_status, minimise

    cache = {}

    def family_for(chi):
        key = round(float(chi), 10)
        if key not in cache:
            cache[key] = forward_family(case, geometry, tau_max, material.with_changes(chi=key), cells, cylinder_bottom)
        return cache[key]

    first = fit_family(family_for(material.chi), data.times, data.volumes, material.diffusivity)
    lo, hi = _search_range(material.diffusivity)
    parameters = [replace(DIFFUSIVITY, lower=math.exp(lo), upper=math.exp(hi)),
                  replace(CHI, lower=material.chi - 0.3, upper=material.chi + 0.3)]
    forward = UptakeForward(family_for, data.times, data.volumes, parameters, family_for(material.chi).volume_eq,
                            [1e-5, 1e-4], {"x_scale": 1.0, "xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-8, "max_nfev": 200})
    problem = Problem(forward)
    x, fun, opt_status = minimise(problem, np.array([first["ln_D"], material.chi]), np.ones(2, bool))
    summary = _summary(x, fun * forward.scale, problem.jacobian(x) * forward.scale, parameters)
    cov = np.array(summary["covariance"])
    tq = summary["student_t_0975"]
    chi = float(x[1])
    summary["chi_standard_error"] = math.sqrt(max(cov[1, 1], 0.0))
    summary["chi_ci95"] = [chi - tq * summary["chi_standard_error"], chi + tq * summary["chi_standard_error"]]
    summary["forward_runs"] = len(cache)
    summary["optimizer_converged"] = bool(opt_status > 0)
    status, findings = engine_status(x, [p.bounds for p in parameters], [summary["ln_D_half_width"], 0.0],
                                     opt_status > 0, bound_tolerance=[BOUND_TOLERANCE, 1e-6],
                                     max_half_width=[IDENTIFIABLE_HALF_WIDTH, math.inf])
    reason = _status_reason(status, lo, hi, forward.scale, data.volumes)
    if status == "at bound" and 0 not in findings["at bound"]:
        reason = f"the best chi is at the edge of the searched range chi0 +- 0.3 ({chi:.4g})"
    summary["status"], summary["status_reason"] = status, reason
    return family_for(chi), summary


def converged_uptake(case: Case, geometry: str, D: float, times, *, cells: int = 160, steps_per_decade: int = 120) -> np.ndarray:
    """A converged absorbed volume (m^3) at ``times`` for diffusivity ``D``,
    independent of the fit's forward family at its working resolution: for
    checking fits (tests, ``benchmarks/fit_coverage.py``), not used by them.

    bonded-film: ``reduced.fv1d`` at 8x the case's ``numerics.resolution`` and a
    time tolerance of 1e-9; free-sheet, sphere: ``reduced.bath_uptake`` at
    ``cells`` and ``steps_per_decade`` with a first step of 1e-10 diffusion
    times, output exactly at the data's ``tau`` (no interpolation)."""
    from hierarchy.case import Run
    from reduced import bath_uptake, fv1d

    times = np.asarray(times, float)
    if geometry == "bonded-film":
        numerics = replace(case.numerics, resolution=8.0 * float(case.numerics.resolution), time_tolerance=1e-9)
        run_case = replace(case, material=case.material.with_changes(diffusivity=D), numerics=numerics,
                           train=replace(case.train, contact="bath"),
                           run=Run(duration=float(times[-1]), output_times=tuple(float(t) for t in times)))
        result = fv1d.solve(run_case)
        return np.interp(times, result.times, result.absorbed_volume)
    if geometry not in ("free-sheet", "sphere"):
        raise InputError("geometry", geometry, "bonded-film, free-sheet or sphere")
    tau = D * times / _sample_length(case, geometry) ** 2
    unit = case.material.with_changes(diffusivity=1.0)
    solution = bath_uptake.simulate_uptake(unit, geometry, 1.0, float(tau[-1]), cells=cells,
                                           steps_per_decade=steps_per_decade, first_step=1e-10, output_times=tau)
    volume_eq, _ = _equilibrium_volume(case, case.material, geometry)
    return volume_eq * np.interp(tau, solution.times, solution.fraction)  # tau are grid points: exact


# --------------------------------------------------------------------------
# ATR onset
# --------------------------------------------------------------------------
def onset_tau(case: Case, threshold: float, material: Material | None = None, cells: int = 80, tau_max: float = 2.0) -> float:
    """Dimensionless onset ``tau_on = D t_on / h^2`` of the bonded film: the first
    time the solvent fraction at the crystal exceeds ``threshold``."""
    from reduced import bath_uptake

    material = case.material if material is None else material
    J0 = material.reference_swelling
    J_lat = equilibrium_swelling(material, "lateral")
    phi0, phi_eq = 1 - 1 / J0, 1 - 1 / J_lat
    if not (phi0 < threshold < phi_eq):
        raise InputError("--onset-fraction", threshold, f"a solvent fraction between the reference {phi0:.4g} and the equilibrium {phi_eq:.4g}")
    unit = material.with_changes(diffusivity=1.0)
    solution = bath_uptake.simulate_uptake(unit, "bonded-film", 1.0, tau_max, cells=cells, steps_per_decade=80)
    phi = 1 - 1 / solution.centre_swelling
    above = np.nonzero(phi >= threshold)[0]
    if above.size == 0 and tau_max < 100.0:  # a slow material or a high threshold: go on longer
        return onset_tau(case, threshold, material, cells, 100.0)
    if above.size == 0:
        raise InputError("--onset-fraction", threshold, "a threshold the crystal reaches")
    k = int(above[0])
    # linear in ln tau between the grid points that bracket the crossing
    t1, t2 = solution.times[k - 1], solution.times[k]
    w = (threshold - phi[k - 1]) / (phi[k] - phi[k - 1])
    if t1 <= 0:
        return float(t2)
    return float(math.exp(math.log(t1) + w * (math.log(t2) - math.log(t1))))


def fit_onsets(case: Case, thickness, onset, threshold: float = DEFAULT_ONSET_FRACTION, *, J_eq=None, cells: int = 80,
               tau_on: float | None = None, onset_uncertainty: float | None = None) -> dict:
    """``D`` from ATR onset times of films of reference thickness ``thickness``
    (``tau_on``: a precomputed :func:`onset_tau` for this material and threshold).

    ``onset_uncertainty``: a known relative standard uncertainty of each onset
    time (e.g. 0.1); then ``se(ln D) = u / sqrt(n)`` with the normal quantile
    1.96, which also gives an interval for a single onset. Without it the
    noise is estimated from the residuals (at least 2 onsets)."""
    from .engine import interval, spread

    thickness, onset = np.asarray(thickness, float), np.asarray(onset, float)
    n = thickness.size
    if onset_uncertainty is not None and not (np.isfinite(onset_uncertainty) and onset_uncertainty > 0):
        raise InputError("--onset-uncertainty", onset_uncertainty, "a positive relative uncertainty such as 0.1")
    if n < 1 or (n < 2 and onset_uncertainty is None):
        raise InputError("DATA.csv", f"{n} onset", "at least 2 onsets (more points than the 1 fitted parameter) "
                         "for an interval, or --onset-uncertainty")
    material = case.material
    chi_source = "case"
    if J_eq is not None:
        material = material.with_changes(chi=fit_chi_in_range(material, J_eq, "free", field="--J-eq"))
        chi_source = f"fit_chi to the measured free J_eq = {J_eq:g}"
    if tau_on is None:
        tau_on = onset_tau(case, threshold, material, cells)
    estimates = np.log(tau_on * thickness ** 2) - np.log(onset)  # ln D from each film
    theta = float(np.mean(estimates))
    res = np.log(tau_on * thickness ** 2 / math.exp(theta)) - np.log(onset)  # residuals in ln t
    # the residuals are linear in ln D (d res / d ln D = -1): the engine's interval is exact here
    jac = -np.ones((n, 1))
    if onset_uncertainty is None:
        fit = spread(jac, res, "estimated")
        ci_method = "least squares on ln t_on; s^2 = SSR/(n-1), se(ln D) = s/sqrt(n), Student t(0.975, n-1)"
    else:
        fit = spread(jac / onset_uncertainty, res / onset_uncertainty, "stated")
        ci_method = "least squares on ln t_on; known relative onset uncertainty u: se(ln D) = u/sqrt(n), normal 1.96"
    se, tq = float(fit.sd[0]), fit.quantile
    return {
        "geometry": "bonded-film (ATR onset)", "forward_model": "reduced.bath_uptake (bonded-film), onset at the crystal",
        "D": math.exp(theta), "ci95": interval(DIFFUSIVITY, theta, tq * se, clip=False), "ln_D": theta,
        "ln_D_standard_error": se, "student_t_0975": tq, "degrees_of_freedom": n - 1 if onset_uncertainty is None else None,
        "onset_fraction": threshold, "tau_onset": tau_on, "n_points": int(n), "parameters": 1,
        "thickness_m": thickness.tolist(), "onset_time_s": onset.tolist(),
        "fitted_onset_time_s": (tau_on * thickness ** 2 / math.exp(theta)).tolist(),
        "residuals": res.tolist(), "residual_kind": "ln(model onset) - ln(measured onset)",
        "residual_rms": float(np.sqrt(np.mean(res ** 2))), "chi": material.chi, "chi_source": chi_source,
        "J_eq_free_implied": equilibrium_swelling(material, "free"),
        "J_eq_lateral_implied": equilibrium_swelling(material, "lateral"),
        "ci_method": ci_method, "onset_uncertainty": onset_uncertainty,
        "warnings": [], **_onset_status(theta, tq * se),
    }


def _onset_status(theta, half_width):
    summary = {"ln_D": theta, "ln_D_half_width": half_width, "student_t_0975": 1.0, "ln_D_standard_error": half_width}
    status, reason = fit_status(summary, -math.inf, math.inf, True)
    return {"status": status, "status_reason": reason}


# --------------------------------------------------------------------------
# figure
# --------------------------------------------------------------------------
def fit_figure(result: dict, path, file_format: str | None = None) -> None:
    """Data against the fitted curve, with the curves at the interval's ends
    (``file_format``: matplotlib's format name when ``path`` has no telling suffix)."""
    from ..plot import subplots

    fig, (ax, ax_res) = subplots(2, 1, figsize=(6.4, 5.6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    if "onset_time_s" in result:
        h = np.asarray(result["thickness_m"])
        hh = np.linspace(0, h.max() * 1.1, 100)
        for D, style, label in ((result["D"], "-", f"fit D = {result['D']:.3g} m^2/s"),
                                (result["ci95"][0], ":", "95 % interval"), (result["ci95"][1], ":", None)):
            ax.plot(hh * 1e3, result["tau_onset"] * hh ** 2 / D, style, color="tab:blue", label=label)
        ax.plot(h * 1e3, result["onset_time_s"], "o", color="tab:red", label="ATR onsets")
        ax_res.plot(h * 1e3, result["residuals"], "o", color="tab:red")
        ax_res.set_xlabel("film thickness (mm)")
        ax.set_ylabel("onset time (s)")
        ax_res.set_ylabel("ln residual")
    else:
        family = result["_family"]
        t = np.asarray(result["times_s"])
        tt = np.linspace(0, t.max() * 1.05, 300)
        for D, style, label in ((result["D"], "-", f"fit D = {result['D']:.3g} m^2/s"),
                                (result["ci95"][0], ":", "95 % interval"), (result["ci95"][1], ":", None)):
            if 0 < D < math.inf:  # a not-identifiable fit has no finite interval end
                ax.plot(tt, family.volume(tt, D) * 1e9, style, color="tab:blue", label=label)
        ax.plot(t, np.asarray(result["data_volume_m3"]) * 1e9, "o", ms=4, color="tab:red", label="data")
        ax_res.plot(t, np.asarray(result["residuals"]) * 1e9, "o", ms=4, color="tab:red")
        ax_res.set_xlabel("time (s)")
        ax.set_ylabel("absorbed volume (uL)")
        ax_res.set_ylabel("model - data (uL)")
    ax_res.axhline(0, color="gray", lw=0.8)
    ax.set_title(f"{result['geometry']}: D = {result['D']:.3g} [{result['ci95'][0]:.3g}, {result['ci95'][1]:.3g}] m^2/s", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=file_format)
