"""``dropswell calibrate``: weighted least squares of material parameters against
observations of several kinds, with intervals, a status and held-out predictions.

Method (docs/parts/calibrate.md):

* residuals ``r_i = (model_i - value_i) / sigma_i``; ``scipy.optimize.least_squares``
  (trust region, bounds) in internal coordinates (ln for D, G, k_s);
* Jacobian by forward differences, each column one batch of forward runs in
  parallel (step :data:`STEP` in internal units);
* the sigmas are taken as known: covariance ``(J^T J)^-1`` (not rescaled by
  chi^2/dof), 95 % interval ``x +- 1.96 sd`` mapped back (asymmetric in ln); :func:`spread`
  and :func:`interval` are the one interval method (also of ``fit-diffusivity``, whose
  sigmas are estimated from the residuals);
* profile likelihood: for each parameter, ``chi^2`` minimised over the others; the
  interval's ends where ``chi^2 - chi^2_min = 3.84``, each found by a secant on
  ``sqrt(delta chi^2)`` (a few points per side, each a warm-started Gauss-Newton
  sub-fit with a Broyden-updated Jacobian; all sides advance in one batch);
* status (:func:`fit_status`, shared with ``fit-diffusivity``), the first that applies of:
  ``not converged`` when the optimiser gave up; ``at bound`` when a best value is on a
  bound; ``not identifiable`` when a profile stays below 3.84 up to both bounds or the
  Jacobian is rank deficient; ``poor fit`` when chi^2 rejects the fit (p < 0.05; then
  ``ci95_scaled``, the interval with the sigmas estimated from the residuals:
  ``sd`` widened by ``sqrt(chi^2/dof)`` and Student's ``t(0.975, dof)`` for 1.96,
  besides the known-sigma intervals).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .forward import MODEL_ERROR_FACTOR, REFINE_RESOLUTION, REFINE_TOLERANCE, Forward, start_values

STEP = 0.02  # forward-difference step in internal units (2 % in ln; the runs are deterministic)
Z95 = 1.959963984540054
DCHI2_95 = 3.841458820694124  # chi-square(1) quantile 0.95
PROFILE_TOL = 0.1  # |sqrt(delta chi^2) - 1.96| accepted at a crossing point (delta chi^2 3.46 .. 4.24)
PROFILE_POINTS = 6  # profile rounds (points per side besides the optimum)
SUBFIT_STEPS = 3  # Gauss-Newton steps of the other parameters at a profile point, at most
SUBFIT_TOL = 0.02  # predicted chi^2 decrease below which a sub-fit counts as converged
RANK_TOL = 1e-6  # singular value ratio below which a direction counts as undetermined
POOR_FIT_P = 0.05  # a chi-square p-value below this: status "poor fit" (the fit is rejected at the 5 % level)
BOUND_FRACTION = 1e-3  # a best value within this fraction of its range from a bound: "at bound"

# the statuses of a fit in their precedence: the first that applies is the status
STATUSES = ("not converged", "at bound", "not identifiable", "poor fit", "ok")


def at_bound(x, bounds, tolerance) -> list[int]:
    """The indices of the internal values ``x`` within ``tolerance`` (internal units, one per value
    or one for all) of a bound of ``bounds`` (``[(lo, hi), ...]``)."""
    x = np.asarray(x, float)
    tol = np.broadcast_to(np.asarray(tolerance, float), x.shape)
    return [i for i, ((lo, hi), t) in enumerate(zip(bounds, tol)) if min(x[i] - lo, hi - x[i]) <= t]


def fit_status(x, bounds, half_widths, converged: bool, *, bound_tolerance, max_half_width=math.inf,
               undetermined=(), p_value=math.nan, poor_fit_p=POOR_FIT_P) -> tuple[str, dict]:
    """The status of a fit at the internal values ``x`` and what found it: the first of
    :data:`STATUSES` that applies.

    * ``not converged``: the optimiser stopped without meeting its tolerances (nothing else is
      judged at a point that is not an optimum);
    * ``at bound``: a value within ``bound_tolerance`` of a bound of ``bounds`` (the best value is
      the search range's edge, not a stationary point: the intervals do not hold there);
    * ``not identifiable``: a 95 % half-width (internal units) not finite or above
      ``max_half_width`` (per value or one for all), or an index in ``undetermined`` (found by the
      caller: a flat profile, a rank-deficient Jacobian);
    * ``poor fit``: a chi-square ``p_value`` below ``poor_fit_p`` (nan, as for sigmas estimated
      from the residuals, never is);
    * ``ok``.

    Returns ``(status, findings)``: ``findings[status]`` for every status but ``ok`` (a bool, or the
    list of indices concerned), for the caller's messages."""
    half = np.asarray(half_widths, float)
    limit = np.broadcast_to(np.asarray(max_half_width, float), half.shape)
    wide = {i for i in range(half.size) if not (math.isfinite(half[i]) and half[i] <= limit[i])}
    findings = {"not converged": not converged, "at bound": at_bound(x, bounds, bound_tolerance),
                "not identifiable": sorted(wide | set(undetermined)),
                "poor fit": bool(p_value < poor_fit_p)}
    return next((s for s in STATUSES[:-1] if findings[s]), "ok"), findings


def _bounds(parameters) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper bounds (internal units) of ``parameters``."""
    return np.array([p.bounds[0] for p in parameters]), np.array([p.bounds[1] for p in parameters])


def _steps(forward: Forward, x):
    """The difference step of each parameter at ``x`` (internal units)."""
    stated = getattr(forward, "steps", None)
    if stated is not None:
        return np.asarray(stated, float) * np.ones(x.size)
    scale = np.array([1.0 if p.log else max(abs(p.to_value(v)), 0.05 * (p.upper - p.lower))
                      for p, v in zip(forward.parameters, x)])
    h = STEP * scale
    # step inwards at an upper bound
    return np.where(x + h > _bounds(forward.parameters)[1], -h, h)


class Problem:
    """The residual function and its Jacobian, memoised by parameter vector.

    A forward may state how it is differentiated and optimised (defaults tuned for expensive
    runs: forward differences of :data:`STEP`, loose tolerances): ``steps`` (internal units, per
    parameter), ``central`` (central differences: twice the runs, for a cheap, smooth forward
    such as a tabulated family) and ``least_squares_options`` (passed to
    ``scipy.optimize.least_squares`` over the defaults of :func:`minimise`)."""

    def __init__(self, forward: Forward):
        self.forward = forward
        self.cache: dict[tuple, np.ndarray] = {}
        self.evaluations = 0

    def batch(self, xs) -> list[np.ndarray]:
        keys = [tuple(np.round(np.asarray(x, float), 12)) for x in xs]
        todo = [x for x, k in zip(xs, keys) if k not in self.cache]
        if todo:
            for x, r in zip(todo, self.forward.residuals(todo)):
                self.cache[tuple(np.round(np.asarray(x, float), 12))] = r
            self.evaluations += len(todo)
        return [self.cache[k] for k in keys]

    def residual(self, x):
        return self.batch([x])[0]

    def jacobian(self, x, mask=None):
        x = np.asarray(x, float)
        h = _steps(self.forward, x)
        columns = [i for i in range(x.size) if mask is None or mask[i]]
        shifted = []
        for i in columns:
            y = x.copy()
            y[i] += h[i]
            shifted.append(y)
        if getattr(self.forward, "central", False):
            backward = []
            for i in columns:
                y = x.copy()
                y[i] -= h[i]
                backward.append(y)
            rs = self.batch(shifted + backward)
            plus, minus = rs[:len(columns)], rs[len(columns):]
            if not columns:
                return np.zeros((self.residual(x).size, 0))
            return np.column_stack([(a - b) / (2 * h[i]) for a, b, i in zip(plus, minus, columns)])
        r0, *rs = self.batch([x] + shifted)
        return np.column_stack([(r - r0) / h[i] for r, i in zip(rs, columns)]) if columns else np.zeros((r0.size, 0))


def minimise(problem: Problem, x0, free, fixed_jacobian=None, max_nfev=None):
    """Minimise over the ``free`` components (bool mask) starting at ``x0``."""
    from scipy.optimize import least_squares

    x0 = np.asarray(x0, float)
    lo, hi = _bounds(problem.forward.parameters)
    free = np.asarray(free, bool)
    if not free.any():
        return x0, problem.residual(x0), 1

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    def jac(z):
        if fixed_jacobian is not None:
            return fixed_jacobian
        return problem.jacobian(full(z), free)

    z0 = np.clip(x0[free], lo[free] + 1e-12, hi[free] - 1e-12)
    options = {"x_scale": "jac", "xtol": 1e-4, "ftol": 1e-6, "gtol": 1e-8, "max_nfev": max_nfev or 30 * (1 + free.sum())}
    options.update(getattr(problem.forward, "least_squares_options", {}))
    result = least_squares(lambda z: problem.residual(full(z)), z0, jac=jac, bounds=(lo[free], hi[free]),
                           method="trf", **options)
    return full(result.x), result.fun, result.status


def student_t(dof: int) -> float:
    """The 0.975 quantile of Student's t on ``dof`` degrees of freedom."""
    from scipy.stats import t as student

    return float(student.ppf(0.975, dof))


@dataclass(frozen=True)
class Spread:
    """The spread of the internal parameters at an optimum: covariance, standard deviations,
    correlation, whether the Jacobian is rank deficient, the 95 % quantile the half-widths take
    (``quantile * sd``) and the residual variance ``s^2`` the covariance was scaled by (1 with
    stated sigmas)."""

    cov: np.ndarray
    sd: np.ndarray
    corr: np.ndarray
    rank_deficient: bool
    quantile: float
    residual_variance: float = 1.0
    dof: int | None = None

    @property
    def half_widths(self) -> np.ndarray:
        return self.quantile * self.sd


def spread(jac: np.ndarray, residuals, sigmas: str = "stated", dof: int | None = None) -> Spread:
    """The one interval method of the calibration (``calibrate`` and ``fit-diffusivity``), from the
    Jacobian ``jac`` of the ``residuals`` at the optimum:

    * ``sigmas="stated"``: the residuals are divided by known sigmas; covariance ``(J^T J)^-1``,
      quantile 1.96 (normal);
    * ``sigmas="estimated"``: the noise is estimated from the residuals (an observation set without
      stated sigmas, or stated sigmas rescaled so that chi^2/dof = 1): ``s^2 = SSR/dof``
      (``dof`` default ``n - p``), covariance ``s^2 (J^T J)^-1``, quantile ``t(0.975, dof)``: the
      standard nonlinear-regression interval.

    A parameter along an undetermined direction has an infinite ``sd`` (:func:`_covariance`)."""
    cov, sd, corr, rank_deficient = _covariance(jac)
    if sigmas == "stated":
        return Spread(cov, sd, corr, rank_deficient, Z95)
    if sigmas != "estimated":
        raise ValueError(f"sigmas: 'stated' or 'estimated', not {sigmas!r}")
    residuals = np.asarray(residuals, float)
    dof = jac.shape[0] - jac.shape[1] if dof is None else int(dof)
    s2 = float(residuals @ residuals) / dof
    return Spread(s2 * cov, math.sqrt(s2) * sd, corr, rank_deficient, student_t(dof), s2, dof)


LARGEST_EXPONENT = 709.0  # exp() of more overflows a float: the interval end is infinite


def interval(p, x: float, half_width: float, clip: bool = True) -> list[float]:
    """The 95 % interval ``x +- half_width`` (internal units) of parameter ``p`` mapped back to its
    values (asymmetric in ln), clipped to its bounds unless ``clip`` is False; an infinite or
    undefined half-width gives the bounds (unclipped: ``[0, inf]`` for a log parameter)."""
    lo, hi = p.bounds if clip else (-math.inf, math.inf)
    if not math.isfinite(half_width):
        ends = (lo, hi)
    else:
        ends = (max(lo, x - half_width), min(hi, x + half_width))
    return [math.inf if p.log and e > LARGEST_EXPONENT else p.to_value(e) for e in ends]


class _Side:
    """One side of one parameter's profile: its points (t, delta chi^2, x, r), a Jacobian
    updated by Broyden's rule from every evaluated pair, and the 3.84 crossing once found."""

    def __init__(self, index, sign, x_best, r_best, jac, slope):
        self.index, self.sign = index, sign
        self.points = [(float(x_best[index]), 0.0, x_best.copy(), r_best)]
        self.jac = jac.copy()
        self.slope = slope  # d x / d t along the profile path (first guess: the covariance's)
        self.done = False
        self.end = None  # the crossing (internal units); None while open
        self.extrapolated = False

    def update(self, x0, r0, x1, r1):
        s = x1 - x0
        ss = float(s @ s)
        if ss > 0:
            self.jac += np.outer(r1 - r0 - self.jac @ s, s) / ss

    def _ordered(self, x_best):
        return sorted(self.points, key=lambda p: self.sign * (p[0] - x_best[self.index]))

    def _z_points(self, x_best):
        return [(t, math.sqrt(max(d, 0.0))) for t, d, _, _ in self._ordered(x_best)]

    def bracket(self, x_best):
        """The neighbouring points (inside, outside) whose z straddle 1.96, or None."""
        pts = self._z_points(x_best)
        for a, b in zip(pts, pts[1:]):
            if a[1] < Z95 <= b[1]:
                return a, b
        return None

    def crossing(self, x_best):
        """The crossing by linear interpolation in sqrt(delta chi^2) (linear for a quadratic
        profile) between the points that bracket 1.96, else extrapolated from the outer two."""
        pair = self.bracket(x_best)
        if pair:
            (ta, za), (tb, zb) = pair
            return ta + (Z95 - za) / (zb - za) * (tb - ta), False
        (ta, za), (tb, zb) = self._z_points(x_best)[-2:]
        if zb > za:
            return tb + (Z95 - zb) / (zb - za) * (tb - ta), True
        return None, True

    def propose(self, x_best, sd, lo, hi):
        """The next value of the parameter (a safeguarded secant on sqrt(delta chi^2) towards
        1.96), or None when this side is finished (open to its bound)."""
        i, x0 = self.index, x_best[self.index]
        bound = lo[i] if self.sign < 0 else hi[i]
        pts = self._ordered(x_best)
        t_last, d_last = pts[-1][0], pts[-1][1]
        pair = self.bracket(x_best)
        if len(pts) == 1:
            t = x0 + self.sign * (Z95 * sd if math.isfinite(sd) and sd > 0 else 0.5 * abs(bound - x0))
        elif pair:
            # the secant through the two points nearest to 1.96 in z (regula falsi alone stalls when
            # one end of a wide bracket stays put); bisection when it leaves the bracket
            (ta, za), (tb, zb) = sorted(self._z_points(x_best), key=lambda p: abs(p[1] - Z95))[:2]
            (t_in, _), (t_out, _) = pair
            t = 0.5 * (t_in + t_out)
            if zb != za:
                secant = ta + (Z95 - za) / (zb - za) * (tb - ta)
                if min(t_in, t_out) < secant < max(t_in, t_out):
                    t = secant
        else:
            t, _ = self.crossing(x_best)
            reach = abs(t_last - x0)
            if t is None:  # no rise yet: halfway to the bound
                t = t_last + 0.5 * (bound - t_last) if abs(bound - t_last) > 1e-12 else bound
            else:  # outwards, by at least 20 % and at most 3x of the reach so far
                t = x0 + self.sign * min(max(abs(t - x0), 1.2 * reach), 3.0 * reach)
        t = min(max(t, lo[i]), hi[i])
        if len(pts) > 1 and abs(t - t_last) <= 1e-9 * max(1.0, abs(t)) and d_last < DCHI2_95:
            return None  # at the bound below 3.84: open
        return t

    def start(self, t, x_best, lo, hi):
        """The others warm-started from the nearest point along the path's slope."""
        near = min(self.points, key=lambda p: abs(p[0] - t))
        x = np.clip(near[2] + (t - near[0]) * self.slope, lo, hi)
        x[self.index] = t
        return x, near

    def add(self, t, x, r, chi2_best, x_best):
        d = float(r @ r) - chi2_best
        previous = self._ordered(x_best)[-1]
        self.points.append((t, d, x, r))
        if abs(t - previous[0]) > 0:
            self.slope = (x - previous[2]) / (t - previous[0])
            self.slope[self.index] = 1.0
        z = math.sqrt(max(d, 0.0))
        if abs(z - Z95) <= PROFILE_TOL:
            self.end, _ = self.crossing(x_best)
            self.done = True


def _gauss_newton(side: _Side, x, r, lo, hi):
    """One Gauss-Newton step of the parameters other than ``side.index`` (None when its predicted
    decrease of chi^2 is below SUBFIT_TOL)."""
    free = np.ones(x.size, bool)
    free[side.index] = False
    if not free.any():
        return None
    j = side.jac[:, free]
    step = np.linalg.lstsq(j, -r, rcond=1e-10)[0]
    decrease = float(r @ r - (r + j @ step) @ (r + j @ step))
    if not decrease > SUBFIT_TOL:
        return None
    y = x.copy()
    y[free] = np.clip(x[free] + step, lo[free], hi[free])
    return y


def profile_likelihood(problem: Problem, x_best, r_best, jac, cov, sd):
    """chi^2 profiles of every parameter. Each side looks for the 95 % crossing
    (delta chi^2 = 3.84) by a secant on sqrt(delta chi^2), starting at the Jacobian's 1.96 sd
    (exact for a linear model); at each point the other parameters start from the neighbouring
    point moved along the profile path and take Gauss-Newton steps with a Broyden-updated
    Jacobian until the predicted decrease is below SUBFIT_TOL. All sides advance together, so
    each round is one batch of forward runs. Returns {index: (grid, delta chi^2, [lo, hi],
    extrapolated)} with None for a side open to its bound."""
    lo, hi = _bounds(problem.forward.parameters)
    chi2_best = float(r_best @ r_best)
    sides = []
    for i in range(x_best.size):
        slope = cov[:, i] / cov[i, i] if cov[i, i] > 0 and math.isfinite(sd[i]) else np.eye(x_best.size)[i]
        for sign in (-1.0, 1.0):
            sides.append(_Side(i, sign, x_best, r_best, jac, slope.copy()))
    for _ in range(PROFILE_POINTS):
        active, starts = [], []
        for side in sides:
            if side.done:
                continue
            t = side.propose(x_best, sd[side.index], lo, hi)
            if t is None:
                side.done = True
                continue
            x, near = side.start(t, x_best, lo, hi)
            active.append((side, t, near))
            starts.append(x)
        if not active:
            break
        states = []
        for (side, t, near), x, r in zip(active, starts, problem.batch(starts)):
            side.update(near[2], near[3], x, r)
            states.append([x, r])
        for _ in range(SUBFIT_STEPS):
            moves = [(k, _gauss_newton(side, *states[k], lo, hi)) for k, (side, _, _) in enumerate(active)]
            moves = [(k, y) for k, y in moves if y is not None]
            if not moves:
                break
            for (k, y), ry in zip(moves, problem.batch([y for _, y in moves])):
                side, (x, r) = active[k][0], states[k]
                side.update(x, r, y, ry)
                if ry @ ry < r @ r:
                    states[k] = [y, ry]
        for (side, t, _), (x, r) in zip(active, states):
            side.add(t, x, r, chi2_best, x_best)
    out = {}
    for i in range(x_best.size):
        pair = [s for s in sides if s.index == i]
        ends, extrapolated = [], False
        for side in pair:
            if not side.done:  # out of points: the best estimate of the crossing, flagged as approximate
                side.end, _ = side.crossing(x_best)
                side.extrapolated = side.end is not None
            ends.append(side.end)
            extrapolated |= side.extrapolated
        points = sorted({(t, d) for s in pair for t, d, _, _ in s.points})
        out[i] = (np.array([t for t, _ in points]), np.array([d for _, d in points]), ends, extrapolated)
    return out


def analyse(problem: Problem, x, fun, opt_status, do_profile=True) -> dict:
    """Intervals, correlation, status and the observation table at the optimum ``x``."""
    from scipy.stats import chi2 as chi2_dist

    forward = problem.forward
    params = forward.parameters
    jac = problem.jacobian(x)
    chi2 = float(fun @ fun)
    n, k = jac.shape
    known = spread(jac, fun)
    cov, sd, corr, rank_deficient = known.cov, known.sd, known.corr, known.rank_deficient
    warnings = []
    parameters, profiles, flat = _parameter_entries(problem, x, fun, jac, cov, sd, do_profile, warnings)
    if flat or rank_deficient:
        names = ", ".join(flat) or "a combination of " + ", ".join(p.name for p in params)
        warnings.append(f"not identifiable: {names} (the profile chi^2 stays within 3.84 of its minimum up to "
                        f"both bounds, or the Jacobian is rank deficient)")
    observations, inactive = _observation_rows(forward, x, fun)
    if forward.failed_runs:
        warnings.append(f"{len(forward.failed_runs)} forward run(s) failed (charged a residual of 30): "
                        + "; ".join(sorted(forward.failed_runs))[:300])
    n_data = n - inactive
    dof = max(n_data - k, 0)
    if n_data < k:
        warnings.append(f"fewer observed values ({n_data}) than parameters ({k}): no degrees of freedom, no p-value")
    p_value = float(chi2_dist.sf(chi2, dof)) if dof > 0 else math.nan
    undetermined = range(k) if rank_deficient else [i for i, p in enumerate(params) if p.name in flat]
    status, _ = fit_status(x, [p.bounds for p in params], known.half_widths, opt_status > 0,
                           bound_tolerance=_bound_tolerance(params), undetermined=undetermined, p_value=p_value)
    if dof > 0 and p_value < POOR_FIT_P:
        # the model does not describe the observations within their sigmas: the intervals (which take the
        # sigmas as right) are too narrow; ci95_scaled is the interval with the sigmas estimated from the
        # residuals instead (sd widened by sqrt(chi^2/dof), Student's t on dof)
        scaled = spread(jac, fun, "estimated", dof)
        scale = math.sqrt(scaled.residual_variance)
        for i, p in enumerate(params):
            parameters[p.name]["ci95_scaled"] = interval(p, x[i], scaled.half_widths[i])
        warnings.append(f"poor fit: chi-square {chi2:.4g} on {dof} dof, p = {p_value:.2g} < {POOR_FIT_P:g}: the "
                        f"model does not describe the observations within their sigmas; ci95 and ci95_profile "
                        f"take the sigmas as right and are too narrow, ci95_scaled is the Jacobian interval "
                        f"widened by sqrt(chi^2/dof) = {scale:.3g}, with t(0.975, {dof}) = {scaled.quantile:.4g} "
                        f"for 1.96 (docs/parts/calibrate.md, \"Method\": status)")
    return {
        "status": status,
        "parameters": parameters,
        "observations": observations,
        "chi_square": chi2,
        "dof": dof,
        "p_value": p_value,
        "n_data": n_data,
        "n_parameters": k,
        **information_criteria(chi2, n_data, k),
        "correlation": {a.name: {b.name: float(corr[i, j]) for j, b in enumerate(params)} for i, a in enumerate(params)},
        "profiles": profiles,
        "warnings": warnings,
        "_x": x, "_cov": cov, "_jac": jac,
    }


def _covariance(jac: np.ndarray):
    """(covariance, standard deviations, correlation, rank deficient) of the internal parameters from the
    Jacobian of the weighted residuals; an undetermined parameter has sd inf and no correlation."""
    n, k = jac.shape
    singular = np.linalg.svd(jac, compute_uv=False) if k else np.array([])
    rank_deficient = bool(k and (n < k or singular[-1] <= RANK_TOL * max(singular[0], 1e-300)))
    cov = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if rank_deficient:
        # parameters with a component along an undetermined direction have no finite interval
        _, s_full, vt = np.linalg.svd(jac, full_matrices=True)
        null = vt[int(np.sum(s_full > RANK_TOL * max(s_full[0], 1e-300))):]
        sd = np.where(np.max(np.abs(null), axis=0) > 1e-3, math.inf, sd)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    # a pair with an undetermined member has no correlation (cov / inf gave +0.000)
    undetermined = ~np.isfinite(sd) | (sd <= 0)
    corr[undetermined, :] = math.nan
    corr[:, undetermined] = math.nan
    return cov, sd, corr, rank_deficient


def _parameter_entries(problem: Problem, x, fun, jac, cov, sd, do_profile: bool, warnings: list):
    """Each parameter's value, Jacobian and profile intervals; (entries, profile curves, the names whose
    profile is flat to both bounds). Warnings are appended to ``warnings``."""
    params = problem.forward.parameters
    parameters, profiles = {}, {}
    flat = []
    bounded = at_bound(x, [p.bounds for p in params], _bound_tolerance(params))
    curves = profile_likelihood(problem, x, fun, jac, cov, sd) if do_profile else {}
    for i, p in enumerate(params):
        entry = {"value": p.to_value(x[i]), "ci95": interval(p, x[i], Z95 * sd[i]), "sd_internal": float(sd[i]),
                 "scale": "log" if p.log else "linear", "bounds": [p.lower, p.upper]}
        lo, hi = p.bounds
        if i in bounded:
            entry["at_bound"] = True
            warnings.append(f"{p.name} is at its bound ({p.to_value(x[i]):.4g})")
        if do_profile:
            grid, delta, ends, extrapolated = curves[i]
            ends = [None if e is None else p.to_value(min(max(e, lo), hi)) for e in ends]
            entry["ci95_profile"] = [ends[0] if ends[0] is not None else p.lower,
                                     ends[1] if ends[1] is not None else p.upper]
            entry["ci95_profile_open"] = [ends[0] is None, ends[1] is None]
            entry["ci95_profile_approximate"] = extrapolated
            if extrapolated:
                warnings.append(f"{p.name}: a profile crossing of 3.84 was not located to the tolerance within "
                                f"{PROFILE_POINTS} profile points (interpolated across a wide bracket or "
                                f"extrapolated): approximate")
            profiles[p.name] = {"values": [p.to_value(g) for g in grid], "delta_chi_square": delta.tolist()}
            if ends[0] is None and ends[1] is None:
                flat.append(p.name)
        parameters[p.name] = entry
    return parameters, profiles, flat


def _bound_tolerance(params) -> np.ndarray:
    return np.array([BOUND_FRACTION * (p.bounds[1] - p.bounds[0]) for p in params])


def _observation_rows(forward, x, fun):
    """The observation table at ``x`` (value, sigma, fitted, residual; a bound's activity) and the number
    of residuals of satisfied bounds, which carry no degree of freedom (docs/parts/calibrate.md, "Bounds")."""
    inactive = 0
    observations, offset = [], 0
    values = forward.values([x])[0]
    model_sigma = forward.model_sigma or [None] * len(forward.observations)
    for obs, model, extra in zip(forward.observations, values, model_sigma):
        m = obs.size
        r = fun[offset:offset + m]
        offset += m
        row = {"name": obs.name, "quantity": obs.quantity, "model": obs.model, "kind": obs.kind}
        if obs.kind != "value":
            row["active"] = bool(np.any(r != 0.0))
            inactive += 0 if row["active"] else m
        if m == 1:
            row |= {"value": float(obs.value[0]), "sigma": float(obs.sigma[0]), "fitted": float(model[0]),
                    "residual": float(r[0])}
        else:
            row |= {"value": obs.value.tolist(), "sigma": obs.sigma.tolist(), "fitted": model.tolist(),
                    "residual": float(np.sqrt(np.mean(r ** 2))), "residual_note": "RMS over the curve's points",
                    "times_s": obs.times.tolist()}
        if extra is not None:
            total = np.sqrt(obs.sigma ** 2 + extra ** 2)
            row |= ({"model_error": float(extra[0]), "sigma_total": float(total[0])} if m == 1
                    else {"model_error": extra.tolist(), "sigma_total": total.tolist()})
        observations.append(row)
    return observations, inactive


def information_criteria(chi2: float, n: int, k: int) -> dict:
    """AICc and BIC of a fit with known sigmas (``-2 ln L = chi^2`` up to a constant shared by
    every hypothesis fitted to the same data): ``AICc = chi^2 + 2k + 2k(k+1)/(n - k - 1)``
    (inf when ``n <= k + 1``), ``BIC = chi^2 + k ln n``. Lower is better; only differences
    between hypotheses fitted to the same observations mean anything."""
    aicc = chi2 + 2 * k + (2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0 else math.inf)
    return {"aicc": aicc, "bic": chi2 + k * math.log(n) if n > 0 else math.nan}


def fit(forward: Forward, x0=None, do_profile=True, model_error=False) -> dict:
    """Fit, intervals and status. ``model_error``: estimate each observation's forward-model error
    at the first optimum (:func:`dropswell.calibration.forward.model_error`), add it to the sigmas
    in quadrature and fit again from there (docs/parts/calibrate.md, "Model error")."""
    problem = Problem(forward)
    if x0 is None:
        x0 = start_values(forward.parameters, forward.observations[0].case)
    free = np.ones(len(forward.parameters), bool)
    x, fun, opt_status = minimise(problem, x0, free)
    estimate = None
    if model_error:
        from .forward import model_error as estimate_model_error

        estimate = [np.where(np.isfinite(e), e, 0.0) for e in estimate_model_error(forward, x)]
        forward.model_sigma = estimate
        problem = Problem(forward)  # the residuals change with the sigmas; the runs are kept
        x, fun, opt_status = minimise(problem, x, free)
    result = analyse(problem, x, fun, opt_status, do_profile)
    if estimate is not None:
        result["model_error"] = {
            "method": "MODEL_ERROR_FACTOR x |f(refined) - f| at the first optimum, added to sigma in quadrature",
            "factor": MODEL_ERROR_FACTOR, "refined_resolution_factor": REFINE_RESOLUTION,
            "refined_time_tolerance_factor": REFINE_TOLERANCE}
    result["forward_runs"] = {"computed": forward.computed, "reused": forward.reused,
                              "residual_evaluations": problem.evaluations}
    result["_problem"] = problem
    return result


# the re-runs at the linear interval's ends must land within this fraction of its half-width
# of those ends for the linear interval to be reported (else the re-run hull is)
LINEAR_PREDICTION_TOLERANCE = 0.5


def predict_held_out(fitted: dict, held: Forward) -> list[dict]:
    """Predictions of the held-out observations at the fitted optimum, with a linearised
    95 % interval, checked by re-running at the two ends of the interval (the parameter
    vectors x* +- 1.96 C g / sqrt(g C g), where the linear prediction is at its ends). ``ci95`` is
    the linear interval where the re-runs confirm it, else the hull of the prediction and the
    re-runs; the normalised error uses the interval reported."""
    x, cov = fitted["_x"], fitted["_cov"]
    h = _steps(held, x)
    shifted = []
    for i in range(x.size):
        y = x.copy()
        y[i] += h[i]
        shifted.append(y)
    rows = held.values([x] + shifted)
    base = rows[0]
    out = []
    for j, obs in enumerate(held.observations):
        if obs.size != 1:
            continue
        g = np.array([(rows[i + 1][j][0] - base[j][0]) / h[i] for i in range(x.size)])
        var = float(g @ cov @ g)
        sd = math.sqrt(max(var, 0.0))
        direction = cov @ g / sd if sd > 0 else np.zeros_like(x)
        lo_hi = [float(x_) for x_ in (base[j][0] - Z95 * sd, base[j][0] + Z95 * sd)]
        bounds = np.array([p.bounds for p in held.parameters])
        ends = [np.clip(x - Z95 * direction, bounds[:, 0], bounds[:, 1]),
                np.clip(x + Z95 * direction, bounds[:, 0], bounds[:, 1])]
        rerun = [float(v[j][0]) for v in held.values(ends)]
        value, sigma, pred = float(obs.value[0]), float(obs.sigma[0]), float(base[j][0])
        row = {"name": obs.name, "value": value, "sigma": sigma, "predicted": pred,
               "ci95_linear": lo_hi, "ci95_rerun": sorted(rerun)}
        out.append(row | prediction_interval(row))
    return out


def prediction_interval(row: dict) -> dict:
    """``ci95``, ``linearisation`` and ``normalised_error`` of a held-out prediction from its
    ``predicted``, ``ci95_linear``, ``ci95_rerun``, ``value`` and ``sigma``.

    The linearisation holds when the re-runs land near the linear interval's ends; where a
    weakly determined direction makes it fail (the linear interval then spans non-physical
    values), the interval is the hull of the prediction and the re-runs."""
    pred, (lo, hi), rerun = row["predicted"], row["ci95_linear"], sorted(row["ci95_rerun"])
    sd = (hi - lo) / (2 * Z95)
    holds = sd > 0 and all(abs(r - e) <= LINEAR_PREDICTION_TOLERANCE * Z95 * sd for r, e in zip(rerun, (lo, hi)))
    interval = [lo, hi] if holds else [min(pred, *rerun), max(pred, *rerun)]
    sd_used = sd if holds else (interval[1] - interval[0]) / (2 * Z95)
    return {"ci95": interval,
            "linearisation": "holds" if holds else "fails (interval: hull of the prediction and the re-runs)",
            "normalised_error": (pred - row["value"]) / math.sqrt(row["sigma"] ** 2 + sd_used ** 2)}


def check_model(fitted: dict, forward: Forward, model: str) -> dict:
    """Every run observation re-evaluated at the optimum with ``model`` instead of its own."""
    import dataclasses

    from .observations import RUN_MODELS

    swapped = [dataclasses.replace(o, model=model) if o.model in RUN_MODELS else o for o in forward.observations]
    checker = Forward(swapped, forward.parameters, forward.fixed, forward.store, forward.workers)
    values = checker.values([fitted["_x"]])[0]
    rows = []
    for obs, row, value in zip(swapped, fitted["observations"], values):
        if obs.size != 1 or obs.model not in RUN_MODELS:
            continue
        checked = float(value[0])
        rows.append({"name": obs.name, "fitted": row["fitted"], "checked": checked,
                     "change": checked - row["fitted"], "change_in_sigmas": (checked - row["fitted"]) / row["sigma"]})
    return {"model": model, "observations": rows}


def public(result: dict) -> dict:
    """The result without its private arrays (for JSON)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}
