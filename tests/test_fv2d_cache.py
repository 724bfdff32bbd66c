"""The on-disk cache of the level-2 influence matrix (reduced.fv2d_elastic)."""

from __future__ import annotations

import numpy as np
import pytest

from reduced import fv2d_elastic as elastic


def _small_grid():
    # a 4 x 3 graded section (one FE solve takes ~0.05 s)
    rf = np.array([0.0, 1e-3, 2.5e-3, 4e-3, 5e-3])
    Zf = np.array([0.0, 0.1e-3, 0.4e-3, 1e-3])
    nr, nz = rf.size - 1, Zf.size - 1
    kmap = np.arange(nr * nz).reshape(nr, nz)
    return rf, Zf, kmap


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv(elastic.CACHE_ENV, str(tmp_path))
    elastic._cached.cache_clear()
    yield tmp_path
    elastic._cached.cache_clear()


def test_disk_cache_returns_the_computed_matrix(cache_dir):
    rf, Zf, kmap = _small_grid()
    first = elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
    files = list(cache_dir.glob("*.npz"))
    assert len(files) == 1
    elastic._cached.cache_clear()  # a new process: only the disk copy is left
    second = elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
    # the stored float64 matrix is read back bit for bit
    assert np.array_equal(first, second)
    # another support is another matrix (and another file)
    elastic.influence_matrix(rf, Zf, kmap, "roller", "roller")
    assert len(list(cache_dir.glob("*.npz"))) == 2


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign"])
def test_damaged_or_foreign_cache_file_is_rebuilt(cache_dir, damage):
    rf, Zf, kmap = _small_grid()
    good = elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
    (path,) = cache_dir.glob("*.npz")
    if damage == "garbage":
        path.write_bytes(b"not a matrix")
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    else:  # a valid file of another grid under this name
        with open(path, "wb") as handle:
            np.savez(handle, digest=np.array("another grid"), matrix=np.zeros_like(good))
    elastic._cached.cache_clear()
    rebuilt = elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
    # recomputed by the same FE solve: identical to the first computation
    assert np.array_equal(rebuilt, good)
    elastic._cached.cache_clear()
    # ... and the file was replaced by a good one
    assert elastic._load(path, elastic._digest(_key(rf, Zf)), good.shape) is not None


def _key(rf, Zf, side="free", bottom="roller"):
    scale = float(Zf[-1])
    return (np.round(rf / scale, 12).tobytes(), np.round(Zf / scale, 12).tobytes(), side, bottom)


def test_empty_cache_variable_disables_the_disk_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(elastic.CACHE_ENV, "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    elastic._cached.cache_clear()
    try:
        rf, Zf, kmap = _small_grid()
        elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
        assert elastic.cache_directory() is None
        assert not list(tmp_path.rglob("*.npz"))
    finally:
        elastic._cached.cache_clear()


def test_cache_is_pruned_to_its_limit(cache_dir, monkeypatch):
    rf, Zf, kmap = _small_grid()
    elastic.influence_matrix(rf, Zf, kmap, "free", "roller")
    (first,) = cache_dir.glob("*.npz")
    # a limit below two files: writing the second removes the older one, never the one just written
    monkeypatch.setattr(elastic, "CACHE_LIMIT_BYTES", int(1.5 * first.stat().st_size))
    elastic.influence_matrix(rf, Zf, kmap, "roller", "roller")
    remaining = list(cache_dir.glob("*.npz"))
    assert len(remaining) == 1 and remaining[0] != first
