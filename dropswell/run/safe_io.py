"""Atomic writes and the JSON cleaner for the commands: the functions of
:mod:`hierarchy.safe_io` (kept at the bottom of the layers so that the solvers'
caches write through the same helper), and the check of an output directory
that every command makes before it computes anything."""

from hierarchy.safe_io import (  # noqa: F401 (re-exported)
    OutputPathError,
    atomic_files,
    atomic_path,
    UntrustedPickleError,
    json_safe,
    read_pickle,
    temporary_owner,
    write_json,
    write_pickle,
    write_text,
)


def check_output_directory(path, option: str = "--out"):
    """Create ``path`` and check that files can be written in it, before anything is computed: a
    read-only or full directory, or a file in its place, is bad input (exit 2) naming ``option``."""
    from pathlib import Path

    from hierarchy.disk_cache import unwritable
    from hierarchy.errors import InputError

    error = unwritable(Path(path))
    if error is not None:
        raise InputError(option, str(path), f"a writable directory ({error.strerror or error})") from None
    return Path(path)
