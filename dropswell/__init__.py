"""dropswell: orchestration on top of the model hierarchy (runner, sweeps, CLI).

Import packages: ``hierarchy`` (constitutive law, case description, level 0),
``reduced`` (levels 1-2, numba finite volumes, FiPy twin), ``fullfe``
(level 3, scikit-fem), and this package on top.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("dropswell")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
