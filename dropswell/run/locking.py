"""Directory locks: one process at a time writes a run directory or a sweep store.

``DIR/.lock`` is held with :mod:`filelock` (``flock`` on POSIX, ``msvcrt``
locking on Windows; released by the operating system when the process ends,
however it ends, so a killed run never leaves a stale lock). The holder writes
``pid N`` to ``DIR/.lock.owner`` for the message of a process that is refused.
A run and a sweep lock the same file: they exclude each other too.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from hierarchy.errors import InputError

LOCK_FILE = ".lock"
OWNER_FILE = ".lock.owner"


@contextlib.contextmanager
def directory_lock(directory: Path | str, what: str = "a directory no other run is using", option: str = "--out"):
    """Hold ``directory/.lock`` for the block; :class:`InputError` (exit 2) naming the holder when another
    process holds it, or when the directory cannot be written."""
    from filelock import FileLock, Timeout

    directory = Path(directory)
    lock = FileLock(str(directory / LOCK_FILE))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise InputError(option, str(directory),
                         f"{what} (locked by {_holder(directory)}; wait for it or use another {option})") from None
    except OSError as error:
        raise InputError(option, str(directory), f"a writable directory ({error.strerror or error})") from None
    owner = directory / OWNER_FILE
    try:
        with contextlib.suppress(OSError):  # only for the message of another process
            owner.write_text(f"pid {os.getpid()}\n", encoding="utf-8")
        yield
    finally:
        with contextlib.suppress(OSError):
            owner.unlink()
        lock.release()


def _holder(directory: Path) -> str:
    try:
        text = (directory / OWNER_FILE).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        text = ""
    return text or "another process"
