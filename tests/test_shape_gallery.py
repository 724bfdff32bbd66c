"""The shape gallery: every labelled level-3 profile gets its label.

The profiles (``tests/data/shapes/*.csv``) are FE top surfaces and side walls
written by ``benchmarks/shape_gallery.py``; the labels and their one-line
justifications (``labels.toml``) were written by hand from the profiles and
the paper's definitions (docs/theory.md, "Shape classes"), not by the rule.
Reading ~60 small CSVs takes well under a second.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hierarchy.shape import SHAPES, classify_shape

DATA = Path(__file__).parent / "data" / "shapes"
MANIFEST = {e["id"]: e for e in json.loads((DATA / "manifest.json").read_text())["profiles"]}
LABELS = tomllib.loads((DATA / "labels.toml").read_text())["profile"]


def read_profile(path: Path):
    """(top_r, top_z, side_r, side_z) of one gallery CSV (part, r_m, z_m)."""
    rows = [line.split(",") for line in path.read_text().splitlines()[1:] if line]
    top = np.array([(float(r), float(z)) for part, r, z in rows if part == "top"])
    side = np.array([(float(r), float(z)) for part, r, z in rows if part == "side"]).reshape(-1, 2)
    return top[:, 0], top[:, 1], side[:, 0], side[:, 1]


def test_gallery_is_complete_and_small():
    # every stored profile is labelled (none skipped because it did not fit) and
    # the coverage: the seven presets, a fully wetted film, >= 3 footprints
    assert set(LABELS) == set(MANIFEST)
    runs = {e["run"] for e in MANIFEST.values()}
    assert {"seed-cylinder", "seed-disc", "case-ii", "case-iii", "case-iv", "case-v", "case-vi",
            "case-i-film"} <= runs
    assert len({e["footprint_radius_m"] for e in MANIFEST.values() if e["preset"] == "case-vi"}) >= 3
    assert {LABELS[k]["label"] for k in LABELS} == set(SHAPES)  # all four classes are exercised
    # the test data stays small (issue: < 1 MB)
    assert sum(p.stat().st_size for p in DATA.iterdir()) < 1_000_000


@pytest.mark.parametrize("pid", sorted(LABELS))
def test_every_labelled_profile_gets_its_label(pid):
    entry, label = MANIFEST[pid], LABELS[pid]
    assert label["label"] in SHAPES and label["why"].strip()
    shape = classify_shape(*read_profile(DATA / entry["file"]), entry["sample_radius_m"], entry["thickness_m"])
    # a class is exact: no tolerance
    assert shape == label["label"], f"{pid}: {label['why']}"
