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


# a fresh interpreter without fcntl (as on Windows): every module of the packages imports, and the run/sweep
# directory lock works (filelock falls back to its portable lock); prints the modules imported
_NO_FCNTL = """
import importlib, pathlib, sys, tempfile, warnings
sys.modules["fcntl"] = None  # `import fcntl` now raises ImportError
root = pathlib.Path(sys.argv[1])
names = []
for package in sys.argv[2:]:
    for path in sorted((root / package).rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = path.relative_to(root).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # filelock says it falls back to a soft lock
    for name in names:
        importlib.import_module(name)
    from dropswell.run.locking import directory_lock
    with tempfile.TemporaryDirectory() as tmp, directory_lock(tmp):
        pass
assert "fcntl" not in sys.modules or sys.modules["fcntl"] is None
print(len(names))
"""


def test_every_module_imports_without_fcntl():
    """The sweep store and run directories lock with filelock, never fcntl directly (which breaks sweep,
    calibrate, regime-map and report on Windows): with fcntl unavailable every module still imports."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _NO_FCNTL, str(ROOT), *PACKAGES], capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    expected = sum(1 for package in PACKAGES for path in (ROOT / package).rglob("*.py") if "__pycache__" not in path.parts)
    assert int(proc.stdout.split()[-1]) == expected
