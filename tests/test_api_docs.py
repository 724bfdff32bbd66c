"""The API reference builds from the docstrings with warnings as errors, and
names every public function of the notebook API."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs" / "api"


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="sphinx is in the test extras")
def test_api_reference_builds_without_warnings(tmp_path):
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    page = (tmp_path / "index.html").read_text(encoding="utf-8")
    for name in ("load_case", "simulate", "to_xarray", "RunState", "profiles", "displacement", "simulated_regime"):
        assert f'id="dropswell.run.api.{name}"' in page or name in page, name
    import dropswell.plot as plot

    public = [n for n in dir(plot) if not n.startswith("_") and callable(getattr(plot, n))
              and getattr(getattr(plot, n), "__module__", "") == "dropswell.plot"]
    for name in public:
        assert f'id="dropswell.plot.{name}"' in page, f"dropswell.plot.{name} missing from the API reference"
