"""The sweep store: one JSON file per finished point, a lock, the datasets beside them.

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from hierarchy.errors import InputError

from ..run.locking import directory_lock
from ..run.safe_io import write_json
from .spec import POINTS_DIR


class Store:
    """``DIR/points/<key>.json`` per finished point."""

    FINAL = ("ok", "solver_error", "input_error")

    def __init__(self, out_dir: Path | str):
        self.root = Path(out_dir)
        self.points_dir = self.root / POINTS_DIR
        try:
            self.points_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise InputError("--out", str(self.root), f"a writable directory ({error.strerror})") from None

    def path(self, key: str) -> Path:
        return self.points_dir / f"{key}.json"

    def load(self, key: str) -> dict | None:
        try:
            with open(self.path(key), encoding="utf-8") as handle:
                return json.load(handle)
        except (OSError, ValueError):  # missing, torn, or not UTF-8 JSON at all: not finished
            return None

    def finished(self, key: str, retry_failed: bool = False) -> bool:
        record = self.load(key)
        if record is None:
            return False
        final = ("ok",) if retry_failed else self.FINAL
        return record.get("status") in final

    def save(self, key: str, record: dict) -> None:
        write_json(self.path(key), record, indent=None)

    def write_json(self, name: str, content: dict) -> None:
        write_json(self.root / name, content)

    @contextlib.contextmanager
    def lock(self):
        """Hold ``DIR/.lock`` for the block (:func:`dropswell.run.locking.directory_lock`, the lock of a run
        directory too); InputError if another sweep or run holds it."""
        with directory_lock(self.root, what="a store no other sweep is using"):
            yield self
