"""Exceptions that carry what the user must fix (bad input) or what failed (solver)."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the field, the value received and what was expected.

    The command-line layer prints ``str(error)`` as one line and exits with
    status 2; library users catch it like any ``ValueError``.
    """

    def __init__(self, field: str, value, expected: str):
        self.field = field
        self.value = value
        self.expected = expected
        # one line whatever the input holds: text with a newline, tab or other control character
        # (an override "\n", a TOML key with one) is shown as its repr
        shown = value if isinstance(value, str) and value.isprintable() else repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        name = field if not isinstance(field, str) or field.isprintable() else repr(field)
        super().__init__(f"{name}: got {shown}; expected {expected}")


class SolverError(RuntimeError):
    """A solver gave up after its documented retries (exit status 3).

    ``time_reached`` is the last time with a converged state; ``state`` holds
    whatever the solver could keep of it (written out by the runner).
    """

    def __init__(self, message: str, time_reached: float | None = None, state=None):
        self.time_reached = time_reached
        self.state = state
        super().__init__(message)


class CheckpointError(InputError):
    """A stored checkpoint of another format version (or not a checkpoint of
    this model): refused rather than resumed from a state of another layout.

    ``found``: the version found (an int) or what the stored object is (a
    phrase). ``source`` names the file when the caller knows it (:meth:`for_file`: the
    runner does); the model that reads the checkpoint only knows the versions.
    """

    def __init__(self, found, expected: int, source: str = "the checkpoint"):
        self.found, self.expected_version, self.source = found, expected, source
        found_text = f"a checkpoint of format version {found}" if isinstance(found, int) else str(found)
        ValueError.__init__(self, f"--resume: {source} is {found_text}; this dropswell reads format version "
                                  f"{expected}: delete it or run without --resume")
        self.field, self.value = "--resume", source
        self.expected = f"a checkpoint of format version {expected}"

    def for_file(self, path) -> CheckpointError:
        """The same refusal naming the checkpoint file."""
        return CheckpointError(self.found, self.expected_version, str(path))
