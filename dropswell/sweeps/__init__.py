"""Parameter sweeps: a grid of cases, run on local processes or Dask, resumable,
collected into one xarray Dataset.

Sweep file (docs/interface.md, "Sweep stores"; docs/cli.md)::

    base = "seed-disc"          # case preset or path to a case TOML (relative to the sweep file)
    model = "fv1d"              # a name of dropswell.run.runner.MODELS or of the "dropswell.models" entry points
    set = ["train.contact=puddle"]   # optional: --set overrides applied to the base first
    description = "..."         # optional
    [sweep]                     # the grid is the product of all axes, in file order
    "material.diffusivity" = ["2.6e-9 m^2/s", "6.1e-9 m^2/s", "7.0e-9 m^2/s"]
    "train.period" = {start = "5 s", stop = "60 s", num = 4}                 # linear
    "train.droplet_volume" = {start = "1 uL", stop = "100 uL", num = 5, spacing = "log"}

A custom model (any ``simulate(case, options) -> RunResult``) is never chosen
by the file alone: it is a name that an installed package registers in the
``dropswell.models`` entry-point group, or a ``"package.module:function"`` that
the caller allows (``dropswell sweep --allow-model package.module:function``;
``load_sweep(path, allow_models=...)``; :func:`make_sweep` allows the model
its caller names). A file received from someone else therefore runs only the
built-in models and what the user installed or named.

Axis values are exactly what a case file or ``--set`` accepts; every grid point
is the base case plus one ``--set`` override per axis, resolved by
:func:`hierarchy.case.apply_overrides` and :func:`hierarchy.case.build_case`
(there is no second case parser here). A range's ``start`` and ``stop`` are
resolved the same way (so their units are checked against the field's
dimension), converted to SI, spaced linearly (``spacing = "linear"``, the
default: ``numpy.linspace``) or geometrically (``"log"``: ``numpy.geomspace``,
positive ends only), and passed on as bare SI numbers. Integer fields
(``train.count``) are rounded; the values of an axis must be distinct.

Each point is keyed by :func:`dropswell.run.runner.case_hash` (a SHA-256 of the
full resolved ``case.to_dict()`` and the model's version number). The results
store is ``DIR/points/<key>.json``: one file per finished point, written
atomically (temporary file + ``os.replace``) by the coordinating process the
moment the point finishes, so a killed sweep loses at most the points in
flight, and a re-run with the same ``DIR`` skips every point whose file exists
(also points shared with *another* sweep in the same ``DIR``). The final
result is one dataset per sweep file, named by the file's stem:
``DIR/<stem>.nc`` with the sweep's description in ``DIR/<stem>.json``
(``sweep.toml`` -> ``sweep.nc``; programmatic sweeps: ``sweep.nc``), so
several sweep files can share one store (and its points) without one
dataset replacing another; two sweep files of the same stem in one store do
replace each other's dataset. A sweep holds the store's lock file
``DIR/.lock`` (:mod:`dropswell.run.locking`, the lock of a run directory too) while it runs: a second sweep into the same
store at the same time is refused (exit 2) instead of racing.

The coordinating process writes all files; workers only compute and return
plain dictionaries, so Dask workers on a cluster need no shared file system.
Models never write files (the core stays free of file formats): no per-point checkpoints are kept, a
point in flight when the sweep dies is recomputed from its start.
"""

from .spec import (  # noqa: F401 (the package's namespace)
    Axis,
    DATASET_NAME,
    EXECUTORS,
    LOCK_FILE,
    MAX_DATASET_BYTES,
    MAX_SWEEP_POINTS,
    MAX_UNION_TIMES,
    POINTS_DIR,
    Point,
    RANGE_KEYS,
    SCHEDULER_TIMEOUT_S,
    SERIES,
    SPACINGS,
    SWEEP_KEYS,
    Sweep,
    TIMING_VARIABLES,
    load_sweep,
    make_sweep,
    parse_sweep,
)
from .evaluate import (  # noqa: F401 (the package's namespace)
    MODEL_ENTRY_POINTS,
    check_model,
    flatten_summary,
    registered_models,
    series_record,
    evaluate_point,
    point_key,
)
from .store import (  # noqa: F401 (the package's namespace)
    Store,
)
from .executors import (  # noqa: F401 (the package's namespace)
    SweepStats,
    check_executor,
    compute,
    default_workers,
    run_sweep,
)
from .dataset import (  # noqa: F401 (the package's namespace)
    collect,
    open_dataset,
    write_netcdf,
)
from .plotting import (  # noqa: F401 (the package's namespace)
    plot_bands,
)
