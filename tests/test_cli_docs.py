"""docs/cli.md is the CLI's own help: regenerate and compare."""

from pathlib import Path

from dropswell.cli_docs import generate


def test_cli_reference_matches_the_program():
    path = Path(__file__).resolve().parent.parent / "docs" / "cli.md"
    assert path.read_text() == generate(), "run: python -m dropswell.cli_docs > docs/cli.md"


def test_every_command_is_documented():
    text = (Path(__file__).resolve().parent.parent / "docs" / "cli.md").read_text()
    from dropswell.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name in subparsers.choices:
        assert f"## dropswell {name}\n" in text
