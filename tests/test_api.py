"""The Python API (docs/api.md): the notebook snippet as written, callbacks,
results as xarray datasets, figures on a given axis."""

import math

import matplotlib
import numpy as np
import pytest

import dropswell as ds
from hierarchy.errors import InputError


def _snippet(model, callback):
    """The snippet of docs/api.md, as written (``callback`` and ``ax`` supplied)."""
    from matplotlib.figure import Figure

    case = ds.load_case("seed-disc", material="pdms33-hexane-calibrated", **{"train.count": 10})
    result = ds.simulate(case, model=model, callback=callback)
    data = result.to_xarray()
    ax = Figure().add_subplot()
    artists = ds.plot.profiles(result, ax=ax)
    return case, result, data, artists


@pytest.mark.parametrize("model", ["fv1d", "fv2d"])
def test_notebook_snippet_reduced_models(model):
    states = []
    backend = matplotlib.get_backend()
    case, result, data, artists = _snippet(model, states.append)
    assert case.material.name == "pdms33-hexane-calibrated" and case.train.count == 10
    assert result.completed and result.model == model
    # the callback saw the run advance to its end, with observables named like timeseries.csv
    assert states and math.isclose(states[-1].time, case.run.duration)
    assert states[-1].fraction == 1.0
    assert math.isclose(states[-1].values["absorbed_volume_m3"], result.absorbed_volume[-1], rel_tol=1e-12)
    # dataset: sweep names, SI units, the same numbers as the summary
    assert float(data["absorbed_volume_m3"]) == pytest.approx(result.absorbed_volume[-1], rel=1e-15)
    assert data["series_center_displacement_m"].attrs["units"] == "m"
    assert data["absorbed_volume_m3"].attrs["units"] == "m^3"
    assert data.sizes["time"] == len(result.times)
    # a profile at every output time and at the end of the run
    assert sorted(result.profiles) == sorted(set(case.run.output_times) | {case.run.duration})
    assert data.sizes["output_time"] == len(result.profiles)
    # one line per output time and the reference outline
    assert len(artists) == len(result.profiles) + 1
    assert matplotlib.get_backend() == backend


def test_notebook_snippet_fe_stops_early_on_request():
    """The FE reports after every step: a callback that returns False after
    one simulated minute stops it there with a partial, marked result."""
    stop_after_s = 60.0
    states = []

    def callback(state):
        states.append(state)
        return state.time < stop_after_s

    case, result, data, artists = _snippet("fe", callback)
    assert not result.completed
    stopped = result.diagnostics["stopped_by_callback_s"]
    assert stop_after_s <= stopped < case.run.duration
    assert result.times[-1] == pytest.approx(stopped)
    # every state between: strictly increasing times, with the FE's observables
    times = [s.time for s in states]
    assert np.all(np.diff(times) > 0) and len(times) > 5
    assert all("center_displacement_m" in s.values for s in states)
    assert data.attrs["completed"] == 0


def test_fv2d_stops_at_the_stop_after_the_request():
    case = ds.load_case("seed-disc", **{"train.count": 4})
    result = ds.simulate(case, model="fv2d", callback=lambda state: False)
    first_stop = min(case.run.output_times)
    assert not result.completed
    assert result.diagnostics["stopped_by_callback_s"] == pytest.approx(first_stop)


def test_load_case_validates_and_takes_units():
    case = ds.load_case("seed-cylinder", **{"sample.thickness": "2 mm", "train.period": 30})
    assert case.sample.thickness == pytest.approx(2e-3) and case.train.period == 30.0
    with pytest.raises(InputError, match="sample.thickness"):
        ds.load_case("seed-disc", **{"sample.thickness": "2 kg"})
    with pytest.raises(InputError, match="material.preset"):
        ds.load_case("seed-disc", material="no-such-material")


def test_plot_functions_draw_on_the_given_axis():
    from matplotlib.figure import Figure

    case = ds.load_case("seed-disc", **{"train.count": 3})
    result = ds.simulate(case, model="fv1d")
    fig = Figure()
    ax_u, ax_q, ax_p, ax_t = fig.subplots(1, 4)
    assert len(ds.plot.displacement(result, ax=ax_u)) == 3  # two lines and the arrival marks
    assert len(ds.plot.volumes(result, ax=ax_q)) == 3
    assert len(ds.plot.profiles(result, ax=ax_p)) == len(result.profiles) + 1
    assert len(ds.plot.thickness_profiles(result, ax=ax_t)) == len(result.thickness_profiles)
    assert all(ax.figure is fig for ax in (ax_u, ax_q, ax_p, ax_t))


def test_simulate_does_not_change_the_callers_options():
    """``ds.simulate(callback=...)`` runs with a copy of ``options`` (5a182e7 set ``options.callback`` on the
    caller's object, so a second run with the same options called the first run's callback too)."""
    first, second = [], []
    options = ds.RunOptions(checkpoint_interval_s=12.0)
    case = ds.load_case("seed-disc", **{"train.count": 2, "run.duration": "20 s", "run.output_times": ["20 s"]})
    ds.simulate(case, model="fv1d", callback=first.append, options=options)
    assert options.callback is None and options.checkpoint_interval_s == 12.0
    ds.simulate(case, model="fv1d", callback=second.append, options=options)
    assert len(first) == len(second) >= 1


def test_models_are_functions_of_one_registry_with_options_none():
    """``ds.simulate`` takes a model from one registry of plain functions; each model's ``options``
    defaults to None (no RunOptions object shared between calls)."""
    import inspect

    from dropswell.run.runner import MODELS
    from fullfe import solve as fe
    from reduced.fipy_twin import solve as fipy1d
    from reduced.fv1d import solve as fv1d
    from reduced.fv2d import solve as fv2d

    assert set(MODELS) == {"fv1d", "fv2d", "fe", "fipy1d"} and all(inspect.isfunction(f) for f in MODELS.values())
    for function in (fv1d, fv2d, fe, fipy1d, *MODELS.values()):
        assert inspect.signature(function).parameters["options"].default is None, function
    with pytest.raises(InputError, match="one of: fv1d, fv2d, fe, fipy1d"):
        ds.simulate("seed-disc", model="fv3d")


@pytest.mark.parametrize("package", ["hierarchy", "reduced", "fullfe"])
def test_packages_name_their_public_modules(package):
    import importlib

    module = importlib.import_module(package)
    assert module.__all__
    for name in module.__all__:
        assert hasattr(module, name) or importlib.util.find_spec(f"{package}.{name}") is not None, name
