"""The installed distribution holds every module of the source tree (a
subpackage left out of the wheel breaks `pip install . && dropswell ...`
while the tests, run from the source tree, still pass)."""

from importlib.metadata import distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("hierarchy", "reduced", "fullfe", "dropswell")


def test_every_module_is_in_the_installed_distribution():
    # the installed distribution, not the build metadata (dropswell.egg-info) in the source tree
    installed = [d for d in distributions() if d.metadata["Name"] == "dropswell"
                 and Path(d.locate_file("")).resolve() != ROOT]
    if not installed:
        pytest.skip("dropswell is not installed outside the source tree")
    names = {str(f).replace("\\", "/") for f in installed[0].files or ()}
    if any(name.endswith(".pth") or "__editable__" in name for name in names) and not any(
            name.startswith("dropswell/") for name in names):
        pytest.skip("editable install: modules are served from the source tree")
    missing = [str(path.relative_to(ROOT)) for package in PACKAGES for path in (ROOT / package).rglob("*.py")
               if "__pycache__" not in path.parts and str(path.relative_to(ROOT)) not in names]
    assert not missing, f"not in the installed distribution: {missing}"
