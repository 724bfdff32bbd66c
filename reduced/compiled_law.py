"""The constitutive functions of :mod:`hierarchy.constitutive`, compiled by numba,
once, for every compiled model (levels 1 and 2, bath uptake).

No physics is re-derived here. The functions of ``hierarchy.constitutive``
call each other (``lateral_effective_diffusivity`` calls
``lateral_chemical_potential_dJ``, which calls ``mixing_potential_dJ``...), and
numba can only call compiled functions from compiled code. So each function is
re-bound to a namespace whose names point at the *compiled* versions of its
callees, and then compiled with ``numba.njit(cache=True)``: the bytecode
compiled is exactly that of ``hierarchy/constitutive.py`` (``__code__`` is
shared, not copied from source).

Compilation is lazy (on first call) and cached on disk next to
``hierarchy/constitutive.py`` (numba's ``__pycache__``), so a second process
does not recompile.
"""

from __future__ import annotations

import hashlib
import os
import types
from pathlib import Path

import numba
import numpy as np

from hierarchy import constitutive as _law

# callees before callers
_ORDER = (
    "mixing_potential",
    "mixing_potential_dJ",
    "chemical_potential",
    "lateral_pressure",
    "lateral_nominal_stress",
    "lateral_nominal_stress_dlna",
    "lateral_chemical_potential",
    "lateral_chemical_potential_dJ",
    "lateral_effective_diffusivity",
    "_lateral_kirchhoff_antiderivative",
    "lateral_kirchhoff_potential",
)


def _compile_law():
    namespace = {"np": np, "__name__": _law.__name__}
    compiled = {}
    for name in _ORDER:
        original = getattr(_law, name)
        rebound = types.FunctionType(original.__code__, namespace, name, original.__defaults__, original.__closure__)
        rebound.__qualname__ = original.__qualname__
        rebound.__doc__ = original.__doc__
        jitted = numba.njit(cache=True, fastmath=False)(rebound)
        namespace[name] = jitted
        compiled[name] = jitted
    return compiled


COMPILED = _compile_law()  # name -> compiled function

lateral_chemical_potential = COMPILED["lateral_chemical_potential"]
lateral_effective_diffusivity = COMPILED["lateral_effective_diffusivity"]
lateral_kirchhoff_potential = COMPILED["lateral_kirchhoff_potential"]


def invalidate_stale_cache(kernel_file: str, *depends: str) -> None:
    """Delete numba's cached kernels of ``kernel_file`` if ``hierarchy/constitutive.py``
    (or one of the other compiled modules ``depends`` the kernels call) changed
    since they were compiled.

    numba keys a cached function on its own source file only; kernels that call
    the constitutive functions inline them, so an edit of the law would
    otherwise leave stale physics in the cache. The source hash of the law (and
    of ``depends``) is kept in a stamp file next to the cache (default cache
    location only; with ``NUMBA_CACHE_DIR`` set the caller owns the cache).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    kernel = Path(kernel_file)
    cache_dir = kernel.parent / "__pycache__"
    try:
        sources = hashlib.sha256(Path(_law.__file__).read_bytes())
        for path in depends:
            sources.update(Path(path).read_bytes())
        digest = sources.hexdigest()[:20]
        stamp = cache_dir / f"{kernel.stem}.law-hash"
        if stamp.exists() and stamp.read_text().strip() == digest:
            return
        for cached in cache_dir.glob(f"{kernel.stem}.*.nb[ic]"):
            cached.unlink(missing_ok=True)
        cache_dir.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # read-only install: numba falls back to its user cache dir
        pass
