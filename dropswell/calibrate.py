"""``dropswell calibrate``: weighted least squares of material parameters against
observations of several kinds, with intervals, a status and held-out predictions.

Method (docs/parts/calibrate.md):

* residuals ``r_i = (model_i - value_i) / sigma_i``; ``scipy.optimize.least_squares``
  (trust region, bounds) in internal coordinates (ln for D, G, k_s);
* Jacobian by forward differences, each column one batch of forward runs in
  parallel (step :data:`STEP` in internal units);
* the sigmas are taken as known: covariance ``(J^T J)^-1`` (not rescaled by
  chi^2/dof), 95 % interval ``x +- 1.96 sd`` mapped back (asymmetric in ln);
* profile likelihood: for each parameter, ``chi^2`` minimised over the others on a
  grid, interval where ``chi^2 - chi^2_min <= 3.84`` (the other parameters
  re-fitted with the Jacobian of the optimum, and with fresh Jacobians where that
  leaves a point beyond 3.84: a frozen Jacobian overestimates the profile);
* status ``not identifiable`` when a profile stays below 3.84 up to both bounds
  or the Jacobian is rank deficient; ``at bound`` when a best value is on a bound;
  ``not converged`` when the optimiser gave up.
"""

from __future__ import annotations

import math

import numpy as np

from .calibrate_forward import Forward, start_values

STEP = 0.02  # forward-difference step in internal units (2 % in ln; the runs are deterministic)
Z95 = 1.959963984540054
DCHI2_95 = 3.841458820694124  # chi-square(1) quantile 0.95
REFINE = 3  # bisections of a profile step that jumps far past 3.84
RANK_TOL = 1e-6  # singular value ratio below which a direction counts as undetermined


def _steps(forward: Forward, x):
    lo = np.array([p.bounds[0] for p in forward.parameters])
    hi = np.array([p.bounds[1] for p in forward.parameters])
    scale = np.array([1.0 if p.log else max(abs(p.to_value(v)), 0.05 * (p.upper - p.lower))
                      for p, v in zip(forward.parameters, x)])
    h = STEP * scale
    # step inwards at an upper bound
    return np.where(x + h > hi, -h, h), lo, hi


class Problem:
    """The residual function and its Jacobian, memoised by parameter vector."""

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
        h, _, _ = _steps(self.forward, x)
        columns = [i for i in range(x.size) if mask is None or mask[i]]
        shifted = []
        for i in columns:
            y = x.copy()
            y[i] += h[i]
            shifted.append(y)
        r0, *rs = self.batch([x] + shifted)
        return np.column_stack([(r - r0) / h[i] for r, i in zip(rs, columns)]) if columns else np.zeros((r0.size, 0))


def _least_squares(problem: Problem, x0, free, fixed_jacobian=None, max_nfev=None):
    """Minimise over the ``free`` components (bool mask) starting at ``x0``."""
    from scipy.optimize import least_squares

    x0 = np.asarray(x0, float)
    lo = np.array([p.bounds[0] for p in problem.forward.parameters])
    hi = np.array([p.bounds[1] for p in problem.forward.parameters])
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
    result = least_squares(lambda z: problem.residual(full(z)), z0, jac=jac, bounds=(lo[free], hi[free]),
                           method="trf", x_scale="jac", xtol=1e-4, ftol=1e-6, gtol=1e-8,
                           max_nfev=max_nfev or 30 * (1 + free.sum()))
    return full(result.x), result.fun, result.status


def _interval(p, x, sd):
    lo, hi = p.bounds
    return [p.to_value(max(lo, x - Z95 * sd)), p.to_value(min(hi, x + Z95 * sd))]


def profile(problem: Problem, x_best, chi2_best, index, sd, jacobian, points_per_side=4):
    """chi^2 profile of parameter ``index``: (grid in internal units, delta chi^2), and the
    95 % profile interval (None for a side that never reaches 3.84 before the bound)."""
    p = problem.forward.parameters[index]
    lo, hi = p.bounds
    half = Z95 * sd if math.isfinite(sd) and sd > 0 else (hi - lo)
    step = min(half / 2.0, (hi - lo) / 4.0)  # an undetermined parameter: quarters of its range
    free = np.ones(x_best.size, bool)
    free[index] = False
    fixed_j = jacobian[:, free] if free.any() else None
    grid, delta = [x_best[index]], [0.0]
    ends = []

    def refit(x, value):
        """The others re-fitted at parameter ``index`` = ``value``: cheaply with the optimum's Jacobian,
        and, where that leaves the point beyond 3.84, again with fresh Jacobians (a frozen Jacobian
        overestimates the profile where the problem is curved, which would shorten the interval)."""
        x = x.copy()
        x[index] = value
        x, r, _ = _least_squares(problem, x, free, fixed_j, max_nfev=6)
        d = float(r @ r) - chi2_best
        if d >= DCHI2_95 and free.any():
            x2, r2, _ = _least_squares(problem, x, free, None, max_nfev=8)
            if float(r2 @ r2) - chi2_best < d:
                x, d = x2, float(r2 @ r2) - chi2_best
        return x, d

    for sign in (-1.0, 1.0):
        x = x_best.copy()
        end = None
        previous = (x_best[index], 0.0)
        for k in range(1, points_per_side + 2):
            # the last point is the bound itself: a side that never reaches 3.84 is open to the bound
            target = x_best[index] + sign * (k * step if k <= points_per_side else math.inf)
            at_bound = target <= lo or target >= hi
            target = min(max(target, lo), hi)
            x, d = refit(x, target)
            grid.append(target)
            delta.append(d)
            if d >= DCHI2_95:
                # a large jump past 3.84 (a coarse step, or a failed run): bisect before interpolating
                inside, outside = previous, (target, d)
                for _ in range(REFINE):
                    if outside[1] <= 3 * DCHI2_95:
                        break
                    mid = 0.5 * (inside[0] + outside[0])
                    x, dm = refit(x, mid)
                    grid.append(mid)
                    delta.append(dm)
                    if dm >= DCHI2_95:
                        outside = (mid, dm)
                    else:
                        inside = (mid, dm)
                w = (DCHI2_95 - inside[1]) / (outside[1] - inside[1]) if outside[1] > inside[1] else 1.0
                end = inside[0] + w * (outside[0] - inside[0])
                break
            previous = (target, d)
            if at_bound:
                break
        ends.append(end)
    order = np.argsort(grid)
    interval = [p.to_value(e) if e is not None else None for e in ends]
    return np.asarray(grid)[order], np.asarray(delta)[order], interval


def analyse(problem: Problem, x, fun, opt_status, do_profile=True) -> dict:
    """Intervals, correlation, status and the observation table at the optimum ``x``."""
    from scipy.stats import chi2 as chi2_dist

    forward = problem.forward
    params = forward.parameters
    jac = problem.jacobian(x)
    chi2 = float(fun @ fun)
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
    warnings = []
    status = "ok"
    if opt_status <= 0:
        status = "not converged"
    parameters, profiles = {}, {}
    flat = []
    for i, p in enumerate(params):
        entry = {"value": p.to_value(x[i]), "ci95": _interval(p, x[i], sd[i]), "sd_internal": float(sd[i]),
                 "scale": "log" if p.log else "linear", "bounds": [p.lower, p.upper]}
        lo, hi = p.bounds
        if min(x[i] - lo, hi - x[i]) <= 1e-3 * (hi - lo):
            entry["at_bound"] = True
            if status == "ok":
                status = "at bound"
            warnings.append(f"{p.name} is at its bound ({p.to_value(x[i]):.4g})")
        if do_profile:
            grid, delta, interval = profile(problem, x, chi2, i, sd[i], jac)
            entry["ci95_profile"] = [interval[0] if interval[0] is not None else p.lower,
                                     interval[1] if interval[1] is not None else p.upper]
            entry["ci95_profile_open"] = [interval[0] is None, interval[1] is None]
            profiles[p.name] = {"values": [p.to_value(g) for g in grid], "delta_chi_square": delta.tolist()}
            if interval[0] is None and interval[1] is None:
                flat.append(p.name)
        parameters[p.name] = entry
    if flat or rank_deficient:
        status = "not identifiable" if status in ("ok", "at bound") else status
        names = ", ".join(flat) or "a combination of " + ", ".join(p.name for p in params)
        warnings.append(f"not identifiable: {names} (the profile chi^2 stays within 3.84 of its minimum up to "
                        f"both bounds, or the Jacobian is rank deficient)")
    dof = n - k
    observations, offset = [], 0
    values = forward.values([x])[0]
    for obs, model in zip(forward.observations, values):
        m = obs.size
        r = fun[offset:offset + m]
        offset += m
        row = {"name": obs.name, "quantity": obs.quantity, "model": obs.model}
        if m == 1:
            row |= {"value": float(obs.value[0]), "sigma": float(obs.sigma[0]), "fitted": float(model[0]),
                    "residual": float(r[0])}
        else:
            row |= {"value": obs.value.tolist(), "sigma": obs.sigma.tolist(), "fitted": model.tolist(),
                    "residual": float(np.sqrt(np.mean(r ** 2))), "residual_note": "RMS over the curve's points",
                    "times_s": obs.times.tolist()}
        observations.append(row)
    if forward.failed_runs:
        warnings.append(f"{len(forward.failed_runs)} forward run(s) failed (charged a residual of 30): "
                        + "; ".join(sorted(forward.failed_runs))[:300])
    return {
        "status": status,
        "parameters": parameters,
        "observations": observations,
        "chi_square": chi2,
        "dof": dof,
        "p_value": float(chi2_dist.sf(chi2, dof)) if dof > 0 else math.nan,
        "correlation": {a.name: {b.name: float(corr[i, j]) for j, b in enumerate(params)} for i, a in enumerate(params)},
        "profiles": profiles,
        "warnings": warnings,
        "_x": x, "_cov": cov, "_jac": jac,
    }


def fit(forward: Forward, x0=None, do_profile=True) -> dict:
    problem = Problem(forward)
    if x0 is None:
        x0 = start_values(forward.parameters, forward.observations[0].case)
    x, fun, opt_status = _least_squares(problem, x0, np.ones(len(forward.parameters), bool))
    result = analyse(problem, x, fun, opt_status, do_profile)
    result["forward_runs"] = {"computed": forward.computed, "reused": forward.reused,
                              "residual_evaluations": problem.evaluations}
    result["_problem"] = problem
    return result


def predict_held_out(fitted: dict, held: Forward) -> list[dict]:
    """Predictions of the held-out observations at the fitted optimum, with a linearised
    95 % interval, checked by re-running at the two ends of the interval (the parameter
    vectors x* +- 1.96 C g / sqrt(g C g), where the linear prediction is at its ends)."""
    x, cov = fitted["_x"], fitted["_cov"]
    h, _, _ = _steps(held, x)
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
        out.append({"name": obs.name, "value": value, "sigma": sigma, "predicted": pred,
                    "ci95_linear": lo_hi, "ci95_rerun": sorted(rerun),
                    "normalised_error": (pred - value) / math.sqrt(sigma ** 2 + var)})
    return out


def check_model(fitted: dict, forward: Forward, model: str) -> dict:
    """Every run observation re-evaluated at the optimum with ``model`` instead of its own."""
    import dataclasses

    from .calibrate_obs import RUN_MODELS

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
