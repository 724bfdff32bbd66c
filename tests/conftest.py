"""Test-session settings: the suite keeps its caches to itself."""

import os
import tempfile

import pytest


@pytest.fixture(scope="session", autouse=True)
def private_influence_cache():
    """The level-2 influence matrices go to a session directory, not to the
    user's ~/.cache/dropswell (shared by every test and every subprocess the
    tests start, so the suite still reuses them)."""
    previous = os.environ.get("DROPSWELL_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="dropswell-test-cache-") as directory:
        os.environ["DROPSWELL_CACHE_DIR"] = directory
        yield directory
    if previous is None:
        os.environ.pop("DROPSWELL_CACHE_DIR", None)
    else:
        os.environ["DROPSWELL_CACHE_DIR"] = previous
