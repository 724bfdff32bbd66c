"""The Python API: what a notebook needs, without the command line.

>>> import dropswell as ds
>>> case = ds.load_case("seed-disc", material="pdms33-hexane-calibrated", **{"train.count": 10})
>>> result = ds.simulate(case, model="fv1d")
>>> data = result.to_xarray()                      # doctest: +SKIP
>>> ds.plot.profiles(result, ax=ax)                # doctest: +SKIP

Cases are the same objects the command line builds (:mod:`hierarchy.case`);
models are selected by the names of ``dropswell run --model``. Quantities with
units are strings (``"2 mm"``) or bare SI numbers, exactly as in case files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from hierarchy.case import Case, apply_overrides, build_case, override_list, raw_case, toml_value
from hierarchy.results import RunOptions, RunResult, RunState

from .runner import DEFAULT_MODEL


def load_case(source: str = "seed-disc", *, material: str | None = None, overrides=(), **changes) -> Case:
    """A validated case from a preset name or a TOML file.

    Parameters
    ----------
    source
        Case preset (``dropswell presets`` lists them) or path to a case file.
    material
        Material preset replacing the case's material (e.g.
        ``"pdms33-hexane-calibrated"``); other material keys can still be set.
    overrides
        ``--set`` style strings, e.g. ``["sample.thickness=2 mm"]`` (one string: one override).
    **changes
        Dotted keys with values, e.g. ``**{"train.count": 10,
        "sample.thickness": "2 mm"}``; strings with units or bare SI numbers.

    Returns
    -------
    Case
        Raises :class:`hierarchy.errors.InputError` (field, value, what was
        expected) on bad input.
    """
    raw, name = raw_case(source)
    texts = []
    if material is not None:
        texts.append(f"material.preset={toml_value(material)}")
    texts.extend(override_list(overrides))  # one string is one override
    texts.extend(f"{key}={toml_value(value)}" for key, value in changes.items())
    if material is not None:
        # a material preset replaces the whole material table of the case
        raw = dict(raw)
        raw["material"] = {}
    return build_case(apply_overrides(raw, texts), name)


def simulate(case: Case | str | Path, model: str = DEFAULT_MODEL, *, callback: Callable[[RunState], bool | None] | None = None,
             options: RunOptions | None = None) -> RunResult:
    """Run ``case`` with ``model`` (``"fv1d"``, ``"fv2d"``, ``"fe"`` or ``"fipy1d"``).

    Parameters
    ----------
    case
        From :func:`load_case` (or :func:`hierarchy.case.read_case`); a preset name or a case file
        is loaded with :func:`load_case`.
    model
        Level 1 ``"fv1d"`` (milliseconds; the column under the footprint),
        level 2 ``"fv2d"`` (seconds; the default), level 3 ``"fe"`` (the
        reference; a minute), ``"fipy1d"`` (the FiPy twin of level 1).
    callback
        Called with a :class:`hierarchy.results.RunState` (simulated time, end
        time, latest observables) as the run advances: after every FE step, at
        every output stop of level 2, at the end of level 1. Return ``False``
        to stop early: the result then holds what was computed
        (``completed = False``, ``diagnostics["stopped_by_callback_s"]``).
        Use it for progress bars, for storing intermediate values, or to stop
        once a quantity crosses a threshold.
    options
        Checkpoint hooks etc. (:class:`hierarchy.results.RunOptions`); with
        ``callback`` given, the run uses a copy whose ``callback`` is that one
        (``options`` itself is never changed).

    Returns
    -------
    RunResult
        Time series, profiles, end-of-run numbers; ``result.to_xarray()`` turns
        it into a dataset. Raises :class:`hierarchy.errors.SolverError` (last
        good state in ``.state``) when the solver gives up.
    """
    from .runner import model_function

    if isinstance(case, (str, Path)):  # a preset name or a case file, as load_case takes them
        case = load_case(case)
    run = model_function(model)
    options = options if options is not None else RunOptions()
    if callback is not None:
        options = dataclasses.replace(options, callback=callback)
    return run(case, options)
