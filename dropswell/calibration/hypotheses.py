"""Named hypotheses compared on one set of observations: ``dropswell calibrate OBS.toml
--hypotheses HYP.toml`` (file format and method in docs/parts/calibrate.md, "Hypotheses").

A hypothesis is a set of fixed settings (``--set`` overrides of any case section, for every
observation's case and per case preset) plus the parameters it varies. Each is fitted by the
one calibration engine (:func:`dropswell.calibration.engine.fit`), then compared by chi-square and its
p-value, AICc and BIC (with its own parameter count), its admissibility against the sourced
bounds of docs/data/pdms-hexane-literature.toml, and cross-prediction: fitted to the
observations of one experiment (plus the material-only ones), it predicts the other's.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from hierarchy.case import read_case
from hierarchy.errors import InputError

from .observations import RUN_MODELS, Observation, table_array

_KEYS = {"name", "title", "vary", "set", "cases", "reading"}


@dataclass(frozen=True)
class Hypothesis:
    name: str
    title: str
    vary: str  # as --vary: NAME[=lo:hi],...
    settings: tuple[str, ...] = ()  # --set overrides for every observation's case
    case_settings: dict[str, tuple[str, ...]] = field(default_factory=dict)  # case preset -> overrides
    reading: tuple[str, ...] = ()  # alternative observations used instead of those they read differently


def _error(index, name, key, value, expected):
    return InputError(f"hypothesis '{name}'.{key}" if name else f"hypothesis[{index}].{key}", value, expected)


def _strings(index, name, key, value):
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _error(index, name, key, value, "a list of 'section.key=value' strings")
    return tuple(value)


def parse_hypotheses(raw: dict) -> list[Hypothesis]:
    items = table_array(raw, "hypothesis")
    out = []
    for index, item in enumerate(items):
        if not isinstance(item, dict):
            raise InputError(f"hypothesis[{index}]", item, "a table")
        name = item.get("name")
        if not isinstance(name, str) or not name:
            raise _error(index, "", "name", name, "a non-empty string")
        bad = sorted(set(item) - _KEYS)
        if bad:
            raise _error(index, name, bad[0], item[bad[0]], "a known key: " + ", ".join(sorted(_KEYS)))
        vary = item.get("vary")
        if not isinstance(vary, str) or not vary.strip():
            raise _error(index, name, "vary", vary, "the varied parameters as for --vary: NAME[=lo:hi],...")
        cases = item.get("cases", {})
        if not isinstance(cases, dict):
            raise _error(index, name, "cases", cases, "a table of case preset -> {set = [...]}")
        case_settings = {}
        for case_name, table in cases.items():
            if not isinstance(table, dict) or set(table) - {"set"}:
                raise _error(index, name, f"cases.{case_name}", table, "a table with one key, set = [...]")
            case_settings[case_name] = _strings(index, name, f"cases.{case_name}.set", table.get("set", []))
        title = item.get("title", name)
        if not isinstance(title, str):
            raise _error(index, name, "title", title, "a string")
        out.append(Hypothesis(name, title, vary, _strings(index, name, "set", item.get("set", [])), case_settings,
                              _strings(index, name, "reading", item.get("reading", []))))
    names = [h.name for h in out]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"hypothesis '{name}'.name", name, "a name used once")
    return out


def load_hypotheses(path: Path | str) -> list[Hypothesis]:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError("--hypotheses", str(path), f"a readable file ({error.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError("--hypotheses", str(path), f"valid UTF-8 TOML ({error})") from None
    return parse_hypotheses(raw)


def observations_for(observations: list[Observation], hypothesis: Hypothesis) -> list[Observation]:
    """The observations of ``hypothesis``'s reading with its settings applied before each
    observation's own ``set`` (which wins: a first-droplet observation keeps its puddle)."""
    from .observations import reading

    known = {o.name for o in observations}
    for name in hypothesis.reading:
        if name not in known:
            raise InputError(f"hypothesis '{hypothesis.name}'.reading", name, "the name of an alternative observation")
    chosen = reading(observations, hypothesis.reading)
    out = []
    for obs in chosen:
        overrides = (*hypothesis.settings, *hypothesis.case_settings.get(obs.case_source, ()), *obs.overrides)
        try:
            case = read_case(obs.case_source, list(overrides))
        except InputError as error:
            raise InputError(f"hypothesis '{hypothesis.name}' on observation '{obs.name}': {error.field}",
                             error.value, error.expected) from None
        out.append(dataclasses.replace(obs, overrides=tuple(overrides), case=case))
    return out


def groups(observations: list[Observation]) -> dict[str, list[Observation]]:
    """Run observations by case (one experiment each); the others (closed forms, priors) are shared."""
    out: dict[str, list[Observation]] = {}
    for obs in observations:
        if obs.model in RUN_MODELS:
            out.setdefault(obs.case_source, []).append(obs)
    return out


def assess(hypothesis: Hypothesis, observations: list[Observation], store, workers: int, profile: bool = True,
           cross: bool = True, admissibility=None) -> dict:
    """Fit one hypothesis, then its cross-predictions and admissibility (a JSON-ready dict)."""
    from . import engine as calibrate
    from .forward import Forward, parse_vary

    obs = observations_for(observations, hypothesis)
    params = parse_vary(hypothesis.vary)
    forward = Forward(obs, params, (), store, workers)
    fitted = calibrate.fit(forward, do_profile=profile)
    result = calibrate.public(fitted) | {"name": hypothesis.name, "title": hypothesis.title, "vary": hypothesis.vary,
                                         "settings": list(hypothesis.settings),
                                         "case_settings": {k: list(v) for k, v in hypothesis.case_settings.items()},
                                         "reading": list(hypothesis.reading)}
    if admissibility is not None:
        best = forward.cases(fitted["_x"])
        result["admissibility"] = admissibility(best[0])
    result["cross_predictions"] = cross_predictions(obs, params, store, workers) if cross else []
    return result


def cross_predictions(observations: list[Observation], params, store, workers: int) -> list[dict]:
    """For each experiment (case) with run observations: fit to its observations plus the shared
    ones, predict the other experiments' observations (linearised 95 % interval checked by
    re-runs, :func:`dropswell.calibration.engine.predict_held_out`)."""
    from . import engine as calibrate
    from .forward import Forward

    by_case = groups(observations)
    shared = [o for o in observations if o.model not in RUN_MODELS]
    out = []
    if len(by_case) < 2:
        return out
    for case_name, own in by_case.items():
        others = [o for name, group in by_case.items() if name != case_name for o in group]
        used = shared + own
        entry = {"fitted_on": case_name, "observations_used": [o.name for o in used]}
        n_values = sum(o.size for o in used if o.kind == "value")
        if n_values < len(params):
            entry["note"] = (f"not predicted: {n_values} measured values for {len(params)} parameters "
                             "(the fit on this experiment alone is not determined)")
            out.append(entry)
            continue
        fitted = calibrate.fit(Forward(used, params, (), store, workers), do_profile=False)
        entry |= {"status": fitted["status"], "chi_square": fitted["chi_square"], "dof": fitted["dof"],
                  "parameters": {k: v["value"] for k, v in fitted["parameters"].items()},
                  "predictions": calibrate.predict_held_out(fitted, Forward(others, params, (), store, workers))}
        out.append(entry)
    return out


def compare(observations: list[Observation], hypotheses: list[Hypothesis], store, workers: int,
            profile: bool = True, cross: bool = True, admissibility=None, progress=None) -> dict:
    """Every hypothesis assessed; the table ranks them by AICc (differences to the best)."""
    results = []
    for hypothesis in hypotheses:
        results.append(assess(hypothesis, observations, store, workers, profile, cross, admissibility))
        if progress is not None:
            progress(results[-1])
    comparable = [r for r in results if math.isfinite(r["aicc"])]
    best = min((r["aicc"] for r in comparable), default=math.nan)
    for r in results:
        r["delta_aicc"] = r["aicc"] - best if math.isfinite(r["aicc"]) else math.inf
    return {"hypotheses": results, "best_aicc": best}
