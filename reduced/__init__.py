"""Levels 1-2: the numba finite volumes (fv1d column, fv2d axisymmetric) and the FiPy twin.

Importing the package makes sure numba can keep the compiled kernels
(``@numba.njit(cache=True)``): numba refuses to compile a cached function at
all ("no locator available") when neither ``reduced/__pycache__`` nor its
user-wide cache (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``) can be written
— a read-only install with a read-only or missing home, as in many containers.
Then ``NUMBA_CACHE_DIR`` is set to a private directory of this user under the
system's temporary directory (kept between runs, so the kernels compile once),
with one :class:`KernelCacheWarning`.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

from hierarchy.disk_cache import private_directory, unwritable

# the models (each ``solve(case, options=None) -> RunResult``) and the batched level 1 of the regime map,
# imported by name (``from reduced import fv1d``); importing the package imports none of them
__all__ = ["fv1d", "fv2d", "fipy_twin", "fv1d_batch", "bath_uptake", "KernelCacheWarning"]

KERNEL_CACHE_PREFIX = "dropswell-numba-"  # the fallback's name (reduced.compiled_law keeps its kernels fresh)


class KernelCacheWarning(UserWarning):
    """numba's usual cache directories cannot be written: the kernels are kept in a temporary one."""


def kernel_cache_fallback(in_tree, user_wide: Path, temporary: Path) -> Path | None:
    """The directory to give numba when one of the ``in_tree`` directories and ``user_wide`` cannot be
    written (None: numba's own choice works, or nothing can be written at all)."""
    if not any(unwritable(folder) for folder in in_tree) or not unwritable(user_wide):
        return None
    return private_directory(temporary, KERNEL_CACHE_PREFIX)


def _ensure_kernel_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return  # the user's choice (numba's first locator)
    user_wide = Path(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")) / "numba"
    # the kernels' own folder, and hierarchy's: reduced.compiled_law compiles hierarchy/constitutive.py
    here = Path(__file__).resolve().parent
    folder = kernel_cache_fallback((here / "__pycache__", here.parent / "hierarchy" / "__pycache__"), user_wide,
                                   Path(tempfile.gettempdir()))
    if folder is None:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(folder)  # read when numba is imported (and by child processes)
    import numba  # noqa: PLC0415

    numba.config.CACHE_DIR = str(folder)  # numba imported earlier reads its config, not the variable
    warnings.warn(KernelCacheWarning(
        f"numba cannot write its kernel cache beside the package or in {user_wide}: compiled kernels are "
        f"kept in {folder} (set NUMBA_CACHE_DIR to choose)"), stacklevel=2)


_ensure_kernel_cache()
