"""Regenerate the admissibility tables of docs/parts/calibrate.md from the literature file.

    python benchmarks/admissibility_table.py [--doc docs/parts/calibrate.md] [--check]

The block between the markers is :func:`dropswell.calibration.admissibility.doc_tables` (the material
presets and example gases evaluated against docs/data/pdms-hexane-literature.toml);
``--check`` exits 1 when the page differs from what would be written (the default test
``tests/test_admissibility.py`` asserts the same).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dropswell.calibration.admissibility import doc_tables
from dropswell.run.safe_io import write_text

ROOT = Path(__file__).resolve().parents[1]

START = "<!-- admissibility-table:start (python benchmarks/admissibility_table.py) -->"
END = "<!-- admissibility-table:end -->"


def regenerated(text: str) -> str:
    """``text`` with the block between the markers replaced by the current tables."""
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n\n{doc_tables()}\n\n{END}{tail}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "parts" / "calibrate.md")
    parser.add_argument("--check", action="store_true", help="only report whether the page is current")
    args = parser.parse_args()
    text = args.doc.read_text(encoding="utf-8")
    new = regenerated(text)
    if args.check:
        print("current" if new == text else f"{args.doc} is out of date: run {Path(__file__).name}")
        return 0 if new == text else 1
    write_text(args.doc, new)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
