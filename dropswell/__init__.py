"""dropswell: droplet-train induced swelling of elastomers, from closed forms
to large-deformation FE.

Import packages: ``hierarchy`` (constitutive law, case description, level 0),
``reduced`` (levels 1-2, numba finite volumes, FiPy twin), ``fullfe``
(level 3, scikit-fem), and this package on top (runner, sweeps, CLI).

The Python API (docs/api.md)::

    import dropswell as ds
    case = ds.load_case("seed-disc", material="pdms33-hexane-calibrated", **{"train.count": 10})
    result = ds.simulate(case, model="fv2d", callback=lambda state: print(state.time))
    data = result.to_xarray()
    ds.plot.profiles(result, ax=ax)

Names are resolved on first use, so ``import dropswell`` stays cheap (the
command line starts in well under a second).
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("dropswell")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

# public name -> (module, attribute); attribute None = the module itself
_EXPORTS = {
    "load_case": ("dropswell.run.api", "load_case"),
    "simulate": ("dropswell.run.api", "simulate"),
    "Case": ("hierarchy.case", "Case"),
    "Material": ("hierarchy.material", "Material"),
    "Sample": ("hierarchy.case", "Sample"),
    "Train": ("hierarchy.case", "Train"),
    "RunResult": ("hierarchy.results", "RunResult"),
    "RunState": ("hierarchy.results", "RunState"),
    "RunOptions": ("hierarchy.results", "RunOptions"),
    "InputError": ("hierarchy.errors", "InputError"),
    "SolverError": ("hierarchy.errors", "SolverError"),
    "classify": ("hierarchy.classify", "classify"),
    "plot": ("dropswell.plot", None),
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    try:
        module_name, attribute = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'dropswell' has no attribute {name!r}") from None
    module = import_module(module_name)
    value = module if attribute is None else getattr(module, attribute)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
